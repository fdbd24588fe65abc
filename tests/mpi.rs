//! One run over several MPI ranks (`--features mpi`, launched with `mpirun`): on 2, 3 and 4
//! ranks (oversubscribed on a 2-core machine) the state, the crack stream, the stress samples,
//! the particle and bond frames and the report are bitwise those of the single process; a
//! 2-rank run stopped by SIGTERM to one of its ranks resumes on one process with the same bits.
//!
//!   cargo test --release --features mpi --test mpi
#![cfg(feature = "mpi")]

mod common;

use common::runs::{Recorded, assert_same};
use itzdem::record::LogChain;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_itzdem");

/// pipelines/tiny.toml at four times the area (about 6,100 disks: three full particle chunks
/// and a part, so that four ranks each own some), loaded fast so that it cracks within 1,700
/// steps, with frames and checkpoints every few hundred steps.
const SETTINGS: [&str; 10] = [
    "specimen.width_mm=60",
    "specimen.height_mm=120",
    "experiment.platen_velocity_m_s=2",
    "experiment.ramp_steps=100",
    "experiment.max_strain=0.003",
    "recording.particles_every=300",
    "recording.bonds_every=400",
    "recording.stress_every=20",
    "recording.checkpoint_every_steps=500",
    "recording.checkpoint_every_seconds=0",
];

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-mpi-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `itzdem ARGS` on one process (`ranks` = 1) or under `mpirun -n ranks`, one thread each.
fn itzdem(ranks: usize) -> Command {
    let mut c = if ranks == 1 {
        Command::new(EXE)
    } else {
        let mut c = Command::new("mpirun");
        c.args(["-n", &ranks.to_string(), EXE]);
        c
    };
    c.env("RAYON_NUM_THREADS", "1");
    c
}

fn with_settings(c: &mut Command) -> &mut Command {
    for s in SETTINGS {
        c.args(["--set", s]);
    }
    c
}

/// [`SETTINGS`] loaded four times slower (about 6,600 steps), so that a run signalled at its
/// first checkpoint has thousands of steps left.
fn with_slow_settings(c: &mut Command) -> &mut Command {
    with_settings(c).args(["--set", "experiment.platen_velocity_m_s=0.5"])
}

fn output_ok(c: &mut Command) -> String {
    let out = c
        .output()
        .expect("mpirun (MPICH's or Open MPI's) must be on PATH for the mpi tests");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The bench report's JSON line.
fn bench(ranks: usize) -> serde_json::Value {
    let mut c = itzdem(ranks);
    c.args([
        "bench",
        "--pipeline",
        "pipelines/tiny.toml",
        "--steps",
        "120",
    ]);
    c.args(["--json", "--set", "solver.adaptive_rate.enabled=false"]);
    let out = output_ok(with_settings(&mut c));
    let line = out
        .lines()
        .find(|l| l.starts_with('{'))
        .expect("a JSON line");
    serde_json::from_str(line).unwrap()
}

#[test]
fn bench_state_is_the_same_bits_on_one_to_four_ranks() {
    let one = bench(1);
    assert_eq!(one["ranks"], 1);
    for ranks in 2..=4 {
        let r = bench(ranks);
        assert_eq!(r["ranks"], ranks, "the bench ran on {ranks} ranks");
        assert!(
            r["exchange_bytes_per_step"].as_u64().unwrap() > 0,
            "{ranks} ranks exchange a halo"
        );
        assert_eq!(
            r["state_digest"], one["state_digest"],
            "state digest on {ranks} ranks"
        );
    }
}

/// The state digest of 40 bench steps on the default pipeline scaled to 60,000 particles, on
/// `ranks` ranks. Its platen particles make messages large enough for the MPI library to
/// take other algorithms than the tiny specimen's (one of them, in MPICH 4.0.2 on 4 ranks,
/// did not keep the owner's bits in a u64 maximum of values with the top bit set).
fn bench_60k(ranks: usize) -> serde_json::Value {
    let mut c = itzdem(ranks);
    c.args(["bench", "--particles", "60000", "--steps", "40", "--json"]);
    let out = output_ok(&mut c);
    let line = out
        .lines()
        .find(|l| l.starts_with('{'))
        .expect("a JSON line");
    serde_json::from_str::<serde_json::Value>(line).unwrap()["state_digest"].clone()
}

#[test]
fn a_larger_bench_is_the_same_bits_on_one_three_and_four_ranks() {
    let one = bench_60k(1);
    for ranks in [3, 4] {
        assert_eq!(bench_60k(ranks), one, "state digest on {ranks} ranks");
    }
}

/// `out`'s log chain and report (`common::runs`).
fn recorded(out: &Path) -> Recorded {
    common::runs::recorded(&LogChain::open_dir(out).unwrap(), out)
}

fn run(ranks: usize, out: &Path) -> Recorded {
    let mut c = itzdem(ranks);
    c.args(["run", "pipelines/tiny.toml", "--quiet", "--out"])
        .arg(out);
    output_ok(with_settings(&mut c));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["run"]["ranks"], ranks, "report.json run.ranks");
    recorded(out)
}

/// The single-process run (computed once per test binary).
fn single() -> &'static Recorded {
    static R: OnceLock<Recorded> = OnceLock::new();
    R.get_or_init(|| {
        let r = run(1, &tempdir("single").join("run"));
        assert_eq!(r.end, "max_strain");
        assert!(r.cracks.len() > 100, "the test run must crack");
        let n = (r.frames.len(), r.bond_frames.len());
        assert!(n.0 >= 4 && n.1 >= 3, "frames: {n:?}");
        r
    })
}

#[test]
fn runs_on_two_to_four_ranks_record_the_single_process_run() {
    let one = single();
    for ranks in 2..=4 {
        let dir = tempdir(&format!("run{ranks}"));
        let r = run(ranks, &dir.join("run"));
        assert_same(one, &r, &format!("{ranks} ranks"));
        // Only rank 0 writes: one log, no stray files of the other ranks.
        let names: Vec<String> = std::fs::read_dir(dir.join("run"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".mcap"))
            .collect();
        assert_eq!(names, ["run.mcap"], "{ranks} ranks");
    }
}

#[test]
fn interrupted_two_rank_run_resumes_on_one_bitwise() {
    let dir = tempdir("resume");
    let whole = dir.join("whole");
    let mut c = itzdem(1);
    c.args(["run", "pipelines/tiny.toml", "--quiet", "--out"])
        .arg(&whole);
    output_ok(with_slow_settings(&mut c));
    let reference = recorded(&whole);
    let out = dir.join("run");
    let mut c = itzdem(2);
    c.args([
        "run",
        "pipelines/tiny.toml",
        "--quiet",
        "--no-analyze",
        "--out",
    ])
    .arg(&out);
    let mut child = with_slow_settings(&mut c)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("mpirun");
    let ck = out.join("checkpoint.pb.zst");
    let t = Instant::now();
    while !ck.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its first checkpoint");
        }
        assert!(t.elapsed() < Duration::from_secs(120), "no checkpoint");
        std::thread::sleep(Duration::from_millis(10));
    }
    // SIGTERM to one rank's process only (not to mpirun): the ranks agree every step on any
    // rank's signal, so all stop at the same step with the log closed.
    let ranks = Command::new("pgrep")
        .args(["-f", out.to_str().unwrap()])
        .output()
        .expect("pgrep");
    let pids: Vec<u32> = String::from_utf8_lossy(&ranks.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .filter(|&p| p != child.id())
        .collect();
    assert_eq!(pids.len(), 2, "two rank processes: {pids:?}");
    let ok = Command::new("kill")
        .args(["-TERM", &pids.iter().max().unwrap().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -TERM");
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "an interrupted run exits non-zero (checkpoint seen after {:?})",
        t.elapsed()
    );
    let mut resume = itzdem(1);
    resume.args(["run", "--quiet", "--resume"]).arg(&out);
    output_ok(&mut resume);
    let chain = LogChain::open_dir(&out).unwrap();
    assert!(
        chain.segments().len() >= 2,
        "the resumed run is a second segment"
    );
    assert_same(
        &reference,
        &recorded(&out),
        "2 ranks, then 1 after the interrupt",
    );
}

/// `itzdem sweep --slurm --submit` of the same run as one array task of 2 ranks (`[slurm]
/// ntasks = 2`, launched by `srun`) under the real single-node Slurm of .ci/slurm-up.sh:
///   bash .ci/slurm-up.sh && ITZDEM_SLURM=1 cargo test --release --features mpi --test mpi -- --ignored
#[test]
#[ignore = "needs a running Slurm (.ci/slurm-up.sh) and ITZDEM_SLURM=1"]
fn slurm_array_task_of_two_ranks_records_the_single_process_run() {
    assert_eq!(
        std::env::var("ITZDEM_SLURM").as_deref(),
        Ok("1"),
        "set ITZDEM_SLURM=1 after .ci/slurm-up.sh to run the Slurm tests"
    );
    let dir = tempdir("slurm");
    let base = std::fs::canonicalize("pipelines/tiny.toml").unwrap();
    let sets: Vec<String> = SETTINGS
        .iter()
        .map(|kv| {
            let (k, v) = kv.split_once('=').unwrap();
            format!("\"{k}\" = {v}")
        })
        .collect();
    let spec = dir.join("sweep.toml");
    std::fs::write(
        &spec,
        format!(
            "base = {base:?}\n[axes]\nseeds = [1]\n[[axes.mode]]\nname = \"fast\"\nset = {{ {} }}\n\
             [slurm]\nntasks = 2\ncpus_per_task = 1\ntime = \"00:10:00\"\n",
            sets.join(", ")
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let submitted = output_ok(
        Command::new(EXE)
            .args(["sweep", "--slurm", "--submit", "--out"])
            .arg(&out)
            .arg(&spec),
    );
    let job = submitted.lines().last().unwrap_or("").trim().to_string();
    assert!(
        job.chars().all(|c| c.is_ascii_digit()) && !job.is_empty(),
        "{submitted}"
    );
    let t = Instant::now();
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", &job, "-o", "%T"])
            .output()
            .expect("squeue");
        if q.status.success() && q.stdout.iter().all(u8::is_ascii_whitespace) {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(600),
            "job {job} still queued"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let id = std::fs::read_to_string(out.join("runs.txt")).unwrap();
    let run_dir = out.join(id.lines().next().unwrap().trim());
    let log = std::fs::read_to_string(run_dir.join("run.log")).unwrap_or_default();
    let r = recorded(&run_dir);
    let one = single();
    assert_eq!((r.steps, &r.end), (one.steps, &one.end), "{log}");
    assert!(r.cracks == one.cracks, "the crack stream differs");
    assert!(r.stress == one.stress, "the stress samples differ");
    assert!(r.frames == one.frames, "the particle frames differ");
    assert!(r.bond_frames == one.bond_frames, "the bond frames differ");
}
