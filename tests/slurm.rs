//! `itzdem sweep --slurm --submit` against a real Slurm (bring one up with .ci/slurm-up.sh).
//! Every test here is `#[ignore]`d: run them with
//!
//! ```text
//! .ci/slurm-up.sh && ITZDEM_SLURM=1 cargo test --release --test slurm -- --ignored
//! ```
//!
//! The `fake_*` tests use the test double for `itzdem run` (tests/sweep_support) and check
//! the scheduler plumbing only; the `real_*` tests run the simulator itself on
//! pipelines/sweep-tiny.toml and need `itzdem run`.
mod sweep_support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use sweep_support::*;

/// Longest wait for one job array.
const ARRAY_TIMEOUT: Duration = Duration::from_secs(600);

fn require_slurm() {
    assert_eq!(
        std::env::var("ITZDEM_SLURM").as_deref(),
        Ok("1"),
        "set ITZDEM_SLURM=1 after .ci/slurm-up.sh to run the Slurm tests"
    );
}

/// Submit OUT's array via `itzdem sweep --slurm --submit`, return the job id.
fn submit(spec: &Path, out: &Path, exe: Option<&Path>) -> String {
    let (s, o) = (spec.to_str().unwrap(), out.to_str().unwrap());
    let mut args = vec![s, "--out", o, "--slurm", "--submit"];
    if let Some(e) = exe {
        args.extend(["--exe", e.to_str().unwrap()]);
    }
    let r = sweep(&args);
    assert!(r.status.success());
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    let job = stdout.lines().last().unwrap_or("").trim().to_string();
    assert!(
        !job.is_empty() && job.chars().all(|c| c.is_ascii_digit()),
        "no job id in {stdout:?}"
    );
    job
}

/// Poll squeue until the job has left the queue (no accounting needed).
fn wait_for(job: &str) {
    let t0 = Instant::now();
    loop {
        let q = Command::new("squeue")
            .args(["-h", "-j", job, "-o", "%i %T"])
            .output()
            .expect("squeue");
        // squeue fails with "Invalid job id" once the job is purged: gone as well. Any other
        // failure (a controller too busy to answer, on a loaded machine) says nothing about
        // the job, so ask again.
        if !q.status.success() {
            if String::from_utf8_lossy(&q.stderr).contains("Invalid job id") {
                return;
            }
        } else if q.stdout.iter().all(u8::is_ascii_whitespace) {
            return;
        }
        assert!(
            t0.elapsed() < ARRAY_TIMEOUT,
            "job {job} still queued after {ARRAY_TIMEOUT:?}: {}{}",
            String::from_utf8_lossy(&q.stdout),
            String::from_utf8_lossy(&q.stderr)
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// The Slurm folders hold what the local ones hold, each with its task's slurm-*.out.
fn check_array_output(out: &Path, job: &str) {
    for (i, id) in ids(out).iter().enumerate() {
        let dir = out.join(id);
        let task_out = dir.join(format!("slurm-{job}_{i}.out"));
        let text = std::fs::read_to_string(&task_out)
            .unwrap_or_else(|e| panic!("{}: {e}", task_out.display()));
        assert!(text.contains(&format!("run {id} exit code 0")), "{text}");
        assert!(dir.join("run.log").is_file());
    }
}

/// The real tests need the simulator's `run` subcommand.
fn require_run_subcommand() {
    let ok = Command::new(itzdem())
        .args(["run", "--help"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(ok, "`itzdem run` is not available in this build");
}

fn array_matches_local(tag: &str, fake: bool) {
    require_slurm();
    if !fake {
        require_run_subcommand();
    }
    let tmp = tempdir(tag);
    let exe = fake.then(|| fake_run_exe(&tmp));
    let spec = tiny_sweep(&tmp);
    let x = tmp.join("slurm");
    let y = tmp.join("local");
    let job = submit(&spec, &x, exe.as_deref());
    wait_for(&job);
    check_array_output(&x, &job);
    let a = collect_ok(&x);
    assert!(a.missing.is_empty(), "{}", a.summary());
    assert_eq!(a.rows.len(), 4);

    let (s, o) = (spec.to_str().unwrap(), y.to_str().unwrap());
    let mut args = vec![s, "--out", o, "--local", "--jobs", "2"];
    if let Some(e) = &exe {
        args.extend(["--exe", e.to_str().unwrap()]);
    }
    assert!(sweep(&args).status.success());
    let b = collect_ok(&y);
    assert_same_bits(&a, &b);
    if fake {
        for row in &a.rows {
            let seed: u64 = row.values[0].parse().unwrap();
            assert_eq!(row.metrics[0], Some(fake_peak(seed, &row.values[1])));
        }
    }
    // Submitting again with everything finished submits nothing.
    let r = sweep(&[s, "--out", x.to_str().unwrap(), "--slurm", "--submit"]);
    assert!(r.status.success());
    assert!(String::from_utf8_lossy(&r.stdout).contains("nothing to submit"));
    std::fs::remove_dir_all(&tmp).unwrap();
}

fn failed_task_reported_then_rerun(tag: &str, fake: bool) {
    require_slurm();
    if !fake {
        require_run_subcommand();
    }
    let tmp = tempdir(tag);
    let exe = fake.then(|| fake_run_exe(&tmp));
    let spec = tiny_sweep(&tmp);
    let x = tmp.join("slurm");
    // Lay out, then make run 1 fail: its run.mcap is a folder, so the run cannot write it.
    assert!(
        sweep(&[spec.to_str().unwrap(), "--out", x.to_str().unwrap()])
            .status
            .success()
    );
    let ids = ids(&x);
    let bad = &ids[1];
    std::fs::create_dir_all(x.join(bad).join("run.mcap")).unwrap();
    let job = submit(&spec, &x, exe.as_deref());
    wait_for(&job);
    let t = collect_ok(&x);
    assert_eq!(t.rows.len(), 3, "{}", t.summary());
    assert_eq!(t.missing.len(), 1);
    assert_eq!(&t.missing[0].id, bad);
    let log = t.missing[0].log.clone().expect("a log for the failed run");
    assert!(log.starts_with(x.join(bad)));
    let task_out = x.join(bad).join(format!("slurm-{job}_1.out"));
    let text = std::fs::read_to_string(&task_out).unwrap();
    assert!(text.contains(&format!("run {bad} exit code")), "{text}");
    assert!(!text.contains("exit code 0"), "{text}");
    assert!(t.summary().contains(&format!("missing {bad}")));

    // Re-run: the script covers only the missing run.
    std::fs::remove_dir(x.join(bad).join("run.mcap")).unwrap();
    let _ = std::fs::remove_file(x.join("calls.log"));
    let job2 = submit(&spec, &x, exe.as_deref());
    let script = std::fs::read_to_string(x.join("sweep.sbatch")).unwrap();
    assert!(script.lines().any(|l| l == "#SBATCH --array=1"), "{script}");
    wait_for(&job2);
    if fake {
        assert_eq!(calls(&x), std::slice::from_ref(bad));
    }
    let t = collect_ok(&x);
    assert!(t.missing.is_empty(), "{}", t.summary());
    assert_eq!(t.rows.len(), 4);
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
#[ignore = "needs Slurm: .ci/slurm-up.sh, then ITZDEM_SLURM=1 ... -- --ignored"]
fn fake_array_matches_local_bitwise() {
    array_matches_local("slurm-fake", true);
}

#[test]
#[ignore = "needs Slurm: .ci/slurm-up.sh, then ITZDEM_SLURM=1 ... -- --ignored"]
fn fake_failed_task_reported_and_only_missing_rerun() {
    failed_task_reported_then_rerun("slurm-fake-fail", true);
}

#[test]
#[ignore = "needs Slurm and `itzdem run`: .ci/slurm-up.sh, then ITZDEM_SLURM=1 ... -- --ignored"]
fn real_array_matches_local_bitwise() {
    array_matches_local("slurm-real", false);
}

#[test]
#[ignore = "needs Slurm and `itzdem run`: .ci/slurm-up.sh, then ITZDEM_SLURM=1 ... -- --ignored"]
fn real_failed_task_reported_and_only_missing_rerun() {
    failed_task_reported_then_rerun("slurm-real-fail", false);
}
