//! Checkpoint and resume at the process boundary: a run killed mid-way (SIGKILL, so only the
//! periodic checkpoint and a log without summary are left) or interrupted (SIGINT) and then
//! continued with `itzdem run --resume DIR` gives bitwise the cracks, stress samples,
//! particle and bond frames of the same run left alone, and the same report; a resume with a missing,
//! damaged or foreign checkpoint is a one-line error, never a panic.
mod common;

use itzdem::config::LoadedPipeline;
use itzdem::experiment::{checkpoint, run_to_log, uniaxial::RunOptions};
use itzdem::record::{LogChain, LogReader, RecorderOptions};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn itzdem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_itzdem"))
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-resume-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// pipelines/tiny.toml loaded faster (fewer steps to failure) with a checkpoint every 3000
/// loading steps; particle frames every 2000 and bond frames every 2500 steps, so frames and
/// checkpoints interleave.
fn pipeline_text() -> String {
    let text = std::fs::read_to_string("pipelines/tiny.toml").unwrap();
    let out = text
        .replace("platen_velocity_m_s = 0.02", "platen_velocity_m_s = 0.05")
        .replace("ramp_steps = 2000", "ramp_steps = 1000")
        .replace("bonds_every = 10000", "bonds_every = 2500")
        .replace(
            "viz = true ",
            "checkpoint_every_steps = 3000\ncheckpoint_every_seconds = 0.0\nviz = true ",
        );
    assert!(
        out.contains("checkpoint_every_steps")
            && out.contains("= 0.05")
            && out.contains("bonds_every = 2500")
    );
    out
}

fn write_pipeline(dir: &Path) -> PathBuf {
    let p = dir.join("pipeline.toml");
    std::fs::write(&p, pipeline_text()).unwrap();
    p
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{:?}: {err}", out.status);
    err
}

/// What the runs share (`common::runs`), with the last `/viz/cracks` message of the last
/// segment: every crack the run drew.
struct Recorded {
    run: common::runs::Recorded,
    viz_cracks_last: Vec<u8>,
}

fn recorded(chain: &LogChain, report_dir: &Path) -> Recorded {
    Recorded {
        run: common::runs::recorded(chain, report_dir),
        viz_cracks_last: last_viz_cracks(chain.segments().last().unwrap().path()),
    }
}

fn last_viz_cracks(log: &Path) -> Vec<u8> {
    let bytes = std::fs::read(log).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/viz/cracks")
        .last()
        .expect("a /viz/cracks message")
        .data
        .into_owned()
}

/// The same pipeline run to the end without interruption (computed once per test binary).
fn uninterrupted() -> &'static Recorded {
    static R: OnceLock<Recorded> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempdir("whole");
        let p = write_pipeline(&dir);
        let out = dir.join("run");
        run_ok(
            itzdem()
                .arg("run")
                .arg(&p)
                .arg("--quiet")
                .arg("--out")
                .arg(&out),
        );
        assert!(
            !out.join(checkpoint::FILE_NAME).exists(),
            "a finished run removes its checkpoint"
        );
        let r = recorded(&LogChain::open_dir(&out).unwrap(), &out);
        assert_eq!(r.run.end, "completed");
        assert!(r.run.cracks.len() > 20, "the test run must crack");
        assert!(
            r.run.bond_frames.len() > 5 && r.run.frames.len() > 5,
            "frames"
        );
        r
    })
}

fn spawn_run(p: &Path, out: &Path) -> Child {
    itzdem()
        .arg("run")
        .arg(p)
        .args(["--quiet", "--no-analyze", "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Waits for `p` to exist (the run's first checkpoint), failing if the child ends first.
fn wait_for_checkpoint(child: &mut Child, p: &Path) {
    let t = Instant::now();
    while !p.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its first checkpoint");
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig}");
}

fn assert_same(whole_a: &Recorded, whole_b: &Recorded) {
    let (a, b) = (&whole_a.run, &whole_b.run);
    assert_eq!(a.steps, b.steps, "steps");
    assert_eq!(a.end, b.end, "end reason");
    assert_eq!(a.cracks.len(), b.cracks.len(), "crack count");
    for (k, (x, y)) in a.cracks.iter().zip(&b.cracks).enumerate() {
        assert!(x == y, "crack {k} differs");
    }
    assert_eq!(a.stress.len(), b.stress.len(), "stress sample count");
    for (k, (x, y)) in a.stress.iter().zip(&b.stress).enumerate() {
        assert!(x == y, "stress sample {k} differs");
    }
    assert_eq!(a.frames.len(), b.frames.len(), "particle frame count");
    for (k, (x, y)) in a.frames.iter().zip(&b.frames).enumerate() {
        assert!(x == y, "particle frame {k} differs");
    }
    assert_eq!(a.bond_frames.len(), b.bond_frames.len(), "bond frame count");
    for (k, (x, y)) in a.bond_frames.iter().zip(&b.bond_frames).enumerate() {
        assert!(x == y, "bond frame {k} differs");
    }
    assert!(
        whole_a.viz_cracks_last == whole_b.viz_cracks_last,
        "the last /viz/cracks differs"
    );
    assert_eq!(a.report, b.report, "report.json (wall_seconds aside)");
}

#[test]
fn run_killed_with_sigkill_resumes_bitwise() {
    let dir = tempdir("kill");
    let p = write_pipeline(&dir);
    let out = dir.join("run");
    let ck = out.join(checkpoint::FILE_NAME);
    let mut child = spawn_run(&p, &out);
    wait_for_checkpoint(&mut child, &ck);
    // Let it run on past the checkpoint, so that the log holds steps a resume recomputes.
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run finished before it could be killed"
    );
    signal(&child, "-KILL");
    child.wait().unwrap();
    let first = LogReader::open(&out.join("run.mcap")).unwrap();
    assert!(
        first.truncated().is_some(),
        "a killed run leaves a log without summary"
    );
    let ck_step = checkpoint::read(&ck).unwrap().engine.unwrap().step;
    let logged = first.stress().unwrap().last().unwrap().step;
    eprintln!("killed: checkpoint at step {ck_step}, log reaches step {logged}");

    let err = run_ok(itzdem().arg("run").arg("--resume").arg(&out));
    assert!(err.contains("resum"), "{err}");
    assert!(out.join("run.1.mcap").is_file());
    let chain = LogChain::open_dir(&out).unwrap();
    assert_eq!(chain.segments().len(), 2);
    assert_same(uninterrupted(), &recorded(&chain, &out));
    // `analyze DIR` finds the segments and gives the same report.
    let again = dir.join("again");
    let a = Command::new(env!("CARGO_BIN_EXE_analyze"))
        .arg(&out)
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert_eq!(
        uninterrupted().run.report,
        recorded(&chain, &again).run.report,
        "analyze DIR"
    );
}

/// A checkpoint written before the recorder saved the cracks drawn in `/viz/cracks` (as
/// one with them cleared): the resume redraws them from the earlier segment's `/cracks`.
#[test]
fn checkpoint_without_drawn_cracks_resumes_with_them_redrawn() {
    let dir = tempdir("redraw");
    let p = write_pipeline(&dir);
    let out = dir.join("run");
    let ck = out.join(checkpoint::FILE_NAME);
    let mut child = spawn_run(&p, &out);
    wait_for_checkpoint(&mut child, &ck);
    // Wait for a checkpoint taken after cracks were drawn (checkpoints are renamed into place).
    let t = Instant::now();
    loop {
        let drawn = checkpoint::read(&ck).ok().and_then(|c| {
            let rs = c.run?.recorder?;
            Some(rs.viz_tensile_xy.len() + rs.viz_shear_xy.len())
        });
        if drawn.is_some_and(|d| d > 0) {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "the run ended first");
        assert!(t.elapsed() < Duration::from_secs(120), "no cracks drawn");
        std::thread::sleep(Duration::from_millis(20));
    }
    signal(&child, "-KILL");
    child.wait().unwrap();
    let mut old = checkpoint::read(&ck).unwrap();
    let rs = old.run.as_mut().unwrap().recorder.as_mut().unwrap();
    assert!(rs.viz_drawn);
    rs.viz_drawn = false;
    rs.viz_tensile_xy.clear();
    rs.viz_shear_xy.clear();
    checkpoint::write(&ck, &old).unwrap();
    run_ok(itzdem().arg("run").arg("--resume").arg(&out).arg("--quiet"));
    let chain = LogChain::open_dir(&out).unwrap();
    assert_same(uninterrupted(), &recorded(&chain, &out));
}

#[test]
fn interrupted_run_resumes_bitwise_and_drops_its_end_frame() {
    let dir = tempdir("int");
    let p = write_pipeline(&dir);
    let out = dir.join("run");
    let mut child = spawn_run(&p, &out);
    wait_for_checkpoint(&mut child, &out.join(checkpoint::FILE_NAME));
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, "-INT");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let first = LogReader::open(&out.join("run.mcap")).unwrap();
    assert_eq!(first.run_info().unwrap().end_reason, "interrupted");
    // The checkpoint is of the interrupted step itself.
    let ck_step = checkpoint::read(&out.join(checkpoint::FILE_NAME))
        .unwrap()
        .engine
        .unwrap()
        .step;
    assert_eq!(first.run_info().unwrap().steps, ck_step);

    // `analyze DIR` reads the chain too; here the resume runs the analysis itself.
    run_ok(itzdem().arg("run").arg("--resume").arg(&out).arg("--quiet"));
    let chain = LogChain::open(&[out.join("run.mcap"), out.join("run.1.mcap")]).unwrap();
    assert_same(uninterrupted(), &recorded(&chain, &out));
}

fn stderr_of(cmd: &mut Command) -> (i32, String) {
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn assert_one_line_error(dir: &Path, fragments: &[&str]) {
    let (code, err) = stderr_of(itzdem().arg("run").arg("--resume").arg(dir));
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for f in fragments {
        assert!(err.contains(f), "`{f}` missing from: {err}");
    }
}

/// A valid checkpoint in seconds: no settling, interrupted at once, so the first loading
/// step is checkpointed (through the library, as `itzdem run` does).
fn quick_checkpoint(dir: &Path) -> PathBuf {
    let text = pipeline_text().replace("settle_steps = 500", "settle_steps = 0");
    let lp = LoadedPipeline::from_text(&text, "quick.toml").unwrap();
    let (spec, _) = itzdem::specimen::build(&lp).unwrap();
    let ck = dir.join(checkpoint::FILE_NAME);
    let opts = RunOptions {
        checkpoint: Some(ck.clone()),
        ..RunOptions::quiet()
    };
    opts.interrupt
        .store(true, std::sync::atomic::Ordering::SeqCst);
    let (o, _) = run_to_log(
        &spec,
        &lp,
        &dir.join("run.mcap"),
        RecorderOptions::default(),
        &opts,
    )
    .unwrap();
    assert_eq!((o.steps, o.checkpoints), (1, 1));
    ck
}

#[test]
fn resume_without_a_usable_checkpoint_is_a_one_line_error() {
    let base = tempdir("errors");
    // No such folder.
    assert_one_line_error(&base.join("none"), &["none", "not a run folder"]);
    // A folder without checkpoint.
    let empty = base.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_one_line_error(&empty, &[checkpoint::FILE_NAME, "no checkpoint"]);
    // A damaged checkpoint.
    let good = base.join("good");
    std::fs::create_dir_all(&good).unwrap();
    let ck = quick_checkpoint(&good);
    let damaged = base.join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    let mut bytes = std::fs::read(&ck).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    std::fs::write(damaged.join(checkpoint::FILE_NAME), &bytes).unwrap();
    std::fs::copy(good.join("run.mcap"), damaged.join("run.mcap")).unwrap();
    assert_one_line_error(&damaged, &[checkpoint::FILE_NAME, "damaged"]);
    // Cut short (a copy that stopped half way).
    std::fs::write(damaged.join(checkpoint::FILE_NAME), &bytes[..n / 2]).unwrap();
    assert_one_line_error(&damaged, &[checkpoint::FILE_NAME, "damaged"]);
    // A checkpoint next to the log of another run (the committed sample).
    let foreign = base.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::copy(&ck, foreign.join(checkpoint::FILE_NAME)).unwrap();
    std::fs::copy(
        "data-samples/golden/tiny/run.mcap",
        foreign.join("run.mcap"),
    )
    .unwrap();
    assert_one_line_error(&foreign, &["another run", "run.mcap"]);
    // A checkpoint without the run's first log segment.
    let alone = base.join("alone");
    std::fs::create_dir_all(&alone).unwrap();
    std::fs::copy(&ck, alone.join(checkpoint::FILE_NAME)).unwrap();
    assert_one_line_error(&alone, &["run.mcap"]);
    // Nothing was written into the refused folders.
    assert!(!foreign.join("run.1.mcap").exists() && !damaged.join("run.1.mcap").exists());
}

#[test]
fn wall_clock_checkpoints_are_taken_and_removed_when_the_run_ends() {
    let dir = tempdir("wall");
    let text = pipeline_text()
        .replace("settle_steps = 500", "settle_steps = 0")
        .replace("max_strain = 0.01", "max_strain = 0.0005")
        .replace(
            "checkpoint_every_steps = 3000\ncheckpoint_every_seconds = 0.0",
            "checkpoint_every_steps = 0\ncheckpoint_every_seconds = 0.02",
        );
    assert!(text.contains("checkpoint_every_seconds = 0.02") && text.contains("0.0005"));
    let lp = LoadedPipeline::from_text(&text, "wall.toml").unwrap();
    let (spec, _) = itzdem::specimen::build(&lp).unwrap();
    let ck = dir.join(checkpoint::FILE_NAME);
    let opts = RunOptions {
        checkpoint: Some(ck.clone()),
        ..RunOptions::quiet()
    };
    let t = Instant::now();
    let (o, _) = run_to_log(
        &spec,
        &lp,
        &dir.join("run.mcap"),
        RecorderOptions::default(),
        &opts,
    )
    .unwrap();
    let seconds = t.elapsed().as_secs_f64();
    assert_eq!(o.end.label(), "max_strain");
    // About one per 0.02 s of the run, never more.
    assert!(
        o.checkpoints >= 2 && (o.checkpoints as f64) <= seconds / 0.02 + 1.0,
        "{} checkpoints in {seconds:.2} s",
        o.checkpoints
    );
    assert!(o.checkpoint_bytes > 0 && o.checkpoint_seconds > 0.0);
    assert!(!ck.exists(), "a finished run removes its checkpoint");
}

/// A real checkpoint of the format before this one (`tests/fixtures/checkpoint-v1.pb.zst`,
/// written by itzdem at a4f1ba2 from pipelines/tiny.toml of then, with its `[loading]`
/// section) is refused in one line that names the file, says it is of an older format and
/// which versions, and that the run must be started again; nothing is written.
#[test]
fn checkpoint_of_an_older_format_is_refused_in_one_line() {
    let dir = tempdir("old-format");
    std::fs::copy(
        "tests/fixtures/checkpoint-v1.pb.zst",
        dir.join(checkpoint::FILE_NAME),
    )
    .unwrap();
    let reads = format!("this build reads version {}", checkpoint::FORMAT_VERSION);
    assert_one_line_error(
        &dir,
        &[
            checkpoint::FILE_NAME,
            "older format",
            "version 1,",
            &reads,
            "start the run again",
        ],
    );
    // The library refuses it the same way.
    let e = checkpoint::read(&dir.join(checkpoint::FILE_NAME)).unwrap_err();
    assert!(e.to_string().contains("older format"), "{e}");
    assert!(!dir.join("run.1.mcap").exists());
}
