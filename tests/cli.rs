//! The process boundary: exit codes, one-line errors naming the file/key/value, an interrupted
//! run that still leaves a complete, analysable log.
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn itzdem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_itzdem"))
}
fn analyze() -> Command {
    Command::new(env!("CARGO_BIN_EXE_analyze"))
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr_of(cmd: &mut Command) -> (i32, String) {
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_pipeline_value_is_one_line_naming_file_and_key() {
    let dir = tempdir("badval");
    let text = std::fs::read_to_string("pipelines/tiny.toml")
        .unwrap()
        .replace("platen_velocity_m_s = 0.02", "platen_velocity_m_s = -1.0");
    let p = dir.join("bad.toml");
    std::fs::write(&p, text).unwrap();
    let (code, err) = stderr_of(itzdem().arg("run").arg(&p).arg("--out").arg(dir.join("o")));
    rejected_before_work(code, &err, "bad.toml", &dir.join("o"));
}

/// A run refused in one line naming `source`, the platen velocity key and its value -1,
/// before it wrote anything to `out`.
fn rejected_before_work(code: i32, err: &str, source: &str, out: &Path) {
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains(source)
            && err.contains("experiment.platen_velocity_m_s")
            && err.contains("-1"),
        "{err}"
    );
    assert!(!out.join("run.mcap").exists(), "no work before validation");
}

#[test]
fn set_overrides_are_validated_like_the_file() {
    let dir = tempdir("set");
    let (code, err) = stderr_of(
        itzdem()
            .args([
                "run",
                "pipelines/tiny.toml",
                "--set",
                "experiment.platen_velocity_m_s=0.01",
                "--set",
                "experiment.platen_velocity_m_s=-1",
                "--out",
            ])
            .arg(dir.join("o")),
    );
    rejected_before_work(code, &err, "pipelines/tiny.toml with --set", &dir.join("o"));
    let (code, err) = stderr_of(itzdem().args(["check", "--set", "experiment.platen_speed=1"]));
    assert_eq!(code, 1);
    assert!(err.contains("platen_speed"), "{err}");
    let out = itzdem()
        .args([
            "check",
            "pipelines/tiny.toml",
            "--set",
            "itz.preset=u-shape",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("tiny.toml with --set: ok"));
    let (code, err) = stderr_of(itzdem().args(["run", "--resume", "x", "--set", "seed=2"]));
    assert_eq!(
        code, 2,
        "a resumed run takes its pipeline from the checkpoint: {err}"
    );
}

#[test]
fn missing_pipeline_file_is_reported() {
    let (code, err) = stderr_of(itzdem().args(["check", "no/such.toml"]));
    assert_eq!(code, 1);
    assert!(err.contains("no/such.toml"), "{err}");
}

#[test]
fn unwritable_output_is_reported_before_work() {
    let dir = tempdir("unwritable");
    // A regular file where the output folder should be: not writable as a folder, even as root.
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"x").unwrap();
    let t = Instant::now();
    let (code, err) = stderr_of(
        itzdem()
            .args(["run", "pipelines/tiny.toml", "--quiet", "--out"])
            .arg(blocker.join("out")),
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("file/out") || err.contains("file"), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "error must come before the run"
    );
}

#[test]
fn analyze_rejects_non_mcap_and_missing_files_in_one_line() {
    let dir = tempdir("notmcap");
    let p = dir.join("x.mcap");
    std::fs::write(&p, b"this is not an mcap file at all").unwrap();
    let (code, err) = stderr_of(analyze().arg(&p).arg("--out").arg(&dir));
    assert_eq!(code, 1, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("x.mcap"), "{err}");
    let (code, err) = stderr_of(analyze().arg(dir.join("none.mcap")));
    assert_eq!(code, 1);
    assert!(err.contains("none.mcap"), "{err}");
}

#[test]
fn analyze_reads_a_log_cut_short_and_says_so() {
    let dir = tempdir("cut");
    let full = std::fs::read("data-samples/golden/tiny/run.mcap").unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() * 6 / 10]).unwrap();
    let out = analyze().arg(&cut).arg("--out").arg(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning"), "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert!(
        report["truncated"].is_string(),
        "report must say the log is truncated"
    );
}

/// A disk that fills up mid-run (here: a file-size limit, with SIGXFSZ ignored so the write
/// fails with EFBIG as it would with ENOSPC) stops the run with a one-line error naming the
/// log and the cause, non-zero, and what was written reads back as a cut log.
#[cfg(target_os = "linux")]
#[test]
fn full_disk_mid_run_is_reported_and_leaves_a_readable_log() {
    let dir = tempdir("full");
    let out = dir.join("run");
    // The tiny log is 2.4 MB; the specimen files written before it are under 0.6 MB each.
    let limit = 1_500_000;
    let cmd = format!(
        "trap '' XFSZ; exec prlimit --fsize={limit} '{}' run pipelines/tiny.toml --quiet \
         --no-analyze --out '{}'",
        env!("CARGO_BIN_EXE_itzdem"),
        out.display()
    );
    let (code, err) = stderr_of(Command::new("sh").arg("-c").arg(&cmd));
    assert_ne!(code, 0, "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.contains("run.mcap"), "names the log: {err}");
    assert!(err.contains("too large"), "says why: {err}");
    let log = out.join("run.mcap");
    let len = std::fs::metadata(&log).unwrap().len();
    assert!(len > 100_000 && len <= limit, "cut at the limit: {len}");
    let a = analyze().arg(&log).arg("--out").arg(&out).output().unwrap();
    let aerr = String::from_utf8_lossy(&a.stderr);
    assert!(a.status.success(), "{aerr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert!(
        report["truncated"].is_string(),
        "report says the log is cut"
    );
}

fn wait_for(p: &Path, timeout: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        if p.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn interrupted_run_closes_its_log_and_exits_non_zero() {
    let dir = tempdir("interrupt");
    let out = dir.join("run");
    // Settling cut to 10 steps, so a signal 1.5 s after the log appears lands in loading even
    // on a busy machine (a run stopped while settling has no /stress sample yet).
    let small = std::fs::read_to_string("pipelines/small.toml").unwrap();
    let text = small.replacen("settle_steps = 500 ", "settle_steps = 10  ", 1);
    assert_ne!(text, small, "test bug: settle_steps line not found");
    let pipeline = dir.join("small-quick-settle.toml");
    std::fs::write(&pipeline, text).unwrap();
    let child = itzdem()
        .arg("run")
        .arg(&pipeline)
        .args(["--quiet", "--no-analyze", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The log exists once the specimen is built and the run has started.
    assert!(wait_for(&out.join("run.mcap"), Duration::from_secs(60)));
    std::thread::sleep(Duration::from_millis(1500));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let t = Instant::now();
    let output = child.wait_with_output().unwrap();
    assert!(
        t.elapsed() < Duration::from_secs(20),
        "must stop after the current step"
    );
    assert_eq!(
        output.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let r = itzdem::record::LogReader::open(&out.join("run.mcap")).unwrap();
    assert!(
        r.is_indexed() && r.truncated().is_none(),
        "summary must be written"
    );
    assert_eq!(r.run_info().unwrap().end_reason, "interrupted");
    let a = analyze()
        .arg(out.join("run.mcap"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
}

/// `itzdem bench --json` on tiny.toml for `steps` steps with `extra` flags.
/// `itzdem bench` on the tiny specimen for `steps` steps, with `extra` arguments.
fn bench(steps: &str, extra: &[&str]) -> std::process::Output {
    itzdem()
        .args([
            "bench",
            "--pipeline",
            "pipelines/tiny.toml",
            "--steps",
            steps,
        ])
        .args(extra)
        .output()
        .unwrap()
}

fn bench_json(steps: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["--json"];
    args.extend_from_slice(extra);
    let out = bench(steps, &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `itzdem bench --json` on the tiny specimen with every `--kernel`: all report the same
/// state digest, and each names the build that ran (the one asked for, or the next narrower
/// one of its kind where the CPU lacks it).
#[test]
fn bench_json_reports_the_same_state_with_every_kernel() {
    let run = |kernel: &str| bench_json("40", &["--kernel", kernel]);
    let portable = run("scalar-portable");
    assert_eq!(portable["kernel"], "scalar-portable");
    let digest = portable["state_digest"].as_str().unwrap();
    assert_eq!(digest.len(), 16);
    assert!(portable["particles"].as_u64().unwrap() > 1000);
    let ran: &[(&str, &[&str])] = &[
        ("auto", &["lanes-avx512", "lanes-avx2", "scalar-portable"]),
        (
            "lanes-avx512",
            &["lanes-avx512", "lanes-avx2", "lanes-portable"],
        ),
        ("lanes-avx2", &["lanes-avx2", "lanes-portable"]),
        ("lanes-portable", &["lanes-portable"]),
        (
            "scalar-avx512",
            &["scalar-avx512", "scalar-avx2", "scalar-portable"],
        ),
        ("scalar-avx2", &["scalar-avx2", "scalar-portable"]),
    ];
    for (kernel, builds) in ran {
        let r = run(kernel);
        let build = r["kernel"].as_str().unwrap();
        assert!(builds.contains(&build), "--kernel {kernel} ran {build}");
        assert_eq!(r["state_digest"], digest, "--kernel {kernel}");
    }
    let plain = bench_json("40", &[]);
    assert_eq!(plain["kernel"], run("auto")["kernel"]);
}

/// `itzdem run --kernel` reaches the solver: a short run with the scalar loop records what the
/// default build records, bit for bit, and the log's `/run`, the report and the console name
/// the build that ran.
#[test]
fn run_with_a_forced_kernel_records_the_same_run_and_names_the_kernel() {
    let dir = tempdir("run-kernel");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut c = itzdem();
        c.args(["run", "pipelines/tiny.toml", "--out"]).arg(&out);
        for s in [
            "specimen.width_mm=40",
            "specimen.height_mm=80",
            "experiment.platen_velocity_m_s=2",
            "experiment.ramp_steps=100",
            "experiment.max_strain=0.002",
        ] {
            c.args(["--set", s]);
        }
        let o = c.args(extra).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let chain = itzdem::record::LogChain::open_dir(&out).unwrap();
        let info = chain.run_info().unwrap();
        let report = std::fs::read_to_string(out.join("report.json")).unwrap();
        let report: serde_json::Value = serde_json::from_str(&report).unwrap();
        assert_eq!(report["run"]["kernel"].as_str(), info.kernel.as_deref());
        let r = common::runs::recorded(&chain, &out);
        (
            r,
            info.kernel,
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (scalar, kernel, console) = run("scalar", &["--kernel", "scalar-portable"]);
    assert_eq!(kernel.as_deref(), Some("scalar-portable"));
    assert!(console.contains("time (scalar-portable):"), "{console}");
    let (auto, kernel, _) = run("auto", &[]);
    assert_eq!(
        kernel.as_deref(),
        Some(itzdem::engine::Kernel::Auto.resolved())
    );
    assert!(scalar.cracks.len() > 10, "the test run must crack");
    common::runs::assert_same(&scalar, &auto, "scalar-portable against auto");
    let (code, err) = stderr_of(itzdem().args(["run", "--kernel", "lanes-sve"]));
    assert_eq!(code, 2);
    assert!(err.contains("unknown kernel \"lanes-sve\""), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `itzdem bench --json` reports what the engine's arrays hold: the parts add up to the total,
/// and each holds at least what the state needs (15 f64 per particle; per contact the pair,
/// class, flags, bond id, history, reference gap and packed word).
#[test]
fn bench_json_reports_the_engine_memory_by_part() {
    let r = bench_json("20", &[]);
    let m = &r["engine_bytes"];
    let part = |k: &str| {
        m[k].as_u64()
            .unwrap_or_else(|| panic!("engine_bytes.{k}: {m}"))
    };
    let parts = ["particles", "contacts", "slots", "bonds", "scratch"];
    assert_eq!(parts.iter().map(|k| part(k)).sum::<u64>(), part("total"));
    let (n, nc) = (
        r["particles"].as_u64().unwrap(),
        r["contacts"].as_u64().unwrap(),
    );
    assert!(part("particles") >= 15 * 8 * n, "{m}");
    assert!(part("contacts") >= (8 + 1 + 1 + 4 + 32 + 8 + 4) * nc, "{m}");
    assert!(part("bonds") > 0 && part("scratch") > 0, "{m}");
    let per = m["per_particle"].as_f64().unwrap();
    assert!((part("total") as f64 / n as f64 - per).abs() < 1e-9, "{m}");
}

/// Too few steps for every variant to get a turn is refused, not reported as 0 ms/step.
#[test]
fn bench_compare_refuses_steps_that_leave_a_variant_without_a_turn() {
    let out = bench("20", &["--compare"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--steps 20") && err.contains("give at least"),
        "{err}"
    );
}

#[test]
fn bench_compare_times_the_variants_on_one_run_with_the_same_state() {
    // 170 steps: every one of the at most eight variants (an AVX-512 CPU's) gets a round.
    let run = |extra: &[&str]| bench_json("170", extra);
    let compare = run(&["--compare"]);
    let plain = run(&[]);
    let no_prefetch = run(&["--no-prefetch"]);
    let no_fuse = run(&["--no-fuse"]);
    assert_eq!(plain["prefetch"], true);
    assert_eq!(no_prefetch["prefetch"], false);
    assert_eq!(plain["fused"], true);
    assert_eq!(no_fuse["fused"], false);
    assert_eq!(compare["round_steps"], 20);
    let variants = compare["variants"].as_array().unwrap();
    let labels: Vec<&str> = variants
        .iter()
        .map(|v| v["variant"].as_str().unwrap())
        .collect();
    let build = plain["kernel"].as_str().unwrap();
    // The default, then the same unfused with and without prefetch, then unfused every other
    // build the CPU runs: lanes ones, then scalar ones.
    let mut expected = vec![
        build.to_string(),
        format!("{build}-unfused"),
        format!("{build}-noprefetch-unfused"),
    ];
    let others: &[&str] = match build {
        "lanes-avx512" => &[
            "lanes-avx2",
            "lanes-portable",
            "scalar-avx512",
            "scalar-avx2",
            "scalar-portable",
        ],
        "lanes-avx2" => &["lanes-portable", "scalar-avx2", "scalar-portable"],
        _ => &["lanes-portable"],
    };
    expected.extend(others.iter().map(|k| format!("{k}-unfused")));
    assert_eq!(labels, expected);
    // 170 steps in rounds of 20, turn by turn; the last round is 10 steps.
    let steps: Vec<u64> = variants
        .iter()
        .map(|v| v["steps"].as_u64().unwrap())
        .collect();
    let mut want = vec![0u64; variants.len()];
    let mut left = 170;
    for turn in (0..variants.len()).cycle() {
        if left == 0 {
            break;
        }
        want[turn] += left.min(20);
        left -= left.min(20);
    }
    assert_eq!(steps, want);
    for v in variants {
        assert!(v["ms_per_step"].as_f64().unwrap() > 0.0);
        assert!(v["contact_ms_per_step"].as_f64().unwrap() > 0.0);
    }
    // Switching the build, the prefetch and the fusion every 20 steps leaves the run as it
    // was.
    assert_eq!(compare["state_digest"], plain["state_digest"]);
    assert_eq!(no_prefetch["state_digest"], plain["state_digest"]);
    assert_eq!(no_fuse["state_digest"], plain["state_digest"]);
    assert!(plain.get("variants").is_none());
}
