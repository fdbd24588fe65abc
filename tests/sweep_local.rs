//! `itzdem sweep --local` end to end with a test double for `itzdem run` (the plumbing:
//! child processes, logs, skipping finished runs, failure reports, collection).
mod sweep_support;

use sweep_support::*;

#[test]
fn local_sweep_runs_skips_and_collects() {
    let tmp = tempdir("local");
    let exe = fake_run_exe(&tmp);
    let spec = tiny_sweep(&tmp);
    let out = tmp.join("out");
    let (s, o, e) = (
        spec.to_str().unwrap(),
        out.to_str().unwrap(),
        exe.to_str().unwrap(),
    );
    let r = sweep(&[s, "--out", o, "--local", "--jobs", "2", "--exe", e]);
    assert!(r.status.success());
    let stdout = String::from_utf8_lossy(&r.stdout);
    let ids = ids(&out);
    assert_eq!(ids.len(), 4);
    for id in &ids {
        assert!(stdout.contains(&format!("{id} started")), "{stdout}");
        assert!(
            stdout
                .lines()
                .any(|l| l.contains(id) && l.contains("finished in")),
            "{stdout}"
        );
        let log = std::fs::read_to_string(out.join(id).join("run.log")).unwrap();
        // Two jobs share the cores: each gets cores / 2 threads (at least 1).
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = (cores / 2.min(cores)).max(1);
        assert!(
            log.contains(&format!("RAYON_NUM_THREADS={threads}")),
            "{log}"
        );
    }
    let mut sorted = ids.clone();
    sorted.sort();
    assert_eq!(calls(&out), sorted);

    let t = collect_ok(&out);
    assert_eq!(t.rows.len(), 4);
    assert!(t.missing.is_empty());
    assert_eq!(t.axes, ["seed", "itz.preset"]);
    for row in &t.rows {
        let seed: u64 = row.values[0].parse().unwrap();
        assert_eq!(
            row.metrics[0],
            Some(fake_peak(seed, &row.values[1])),
            "{row:?}"
        );
    }
    // Groups over seeds: table2 and none, each mean of seeds 1 and 2.
    assert_eq!(t.groups.len(), 2);
    let g = &t.groups[0];
    assert_eq!(g.label(), "itz.preset=table2");
    let m = (fake_peak(1, "table2") + fake_peak(2, "table2")) / 2.0;
    assert!((g.mean[0].unwrap() - m).abs() < 1e-12);
    // Two values 1.25 apart: sample std 1.25 / sqrt(2).
    assert!((g.std[0].unwrap() - 1.25 / 2f64.sqrt()).abs() < 1e-12);

    // Started again: nothing runs.
    let r = sweep(&[s, "--out", o, "--local", "--exe", e]);
    assert!(r.status.success());
    assert!(String::from_utf8_lossy(&r.stdout).contains("4 finished already, 0 to run"));
    assert_eq!(calls(&out).len(), 4);
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn failed_run_reported_with_log_and_only_it_reruns() {
    let tmp = tempdir("local-fail");
    let exe = fake_run_exe(&tmp);
    let spec = tiny_sweep(&tmp);
    let out = tmp.join("out");
    let (s, o, e) = (
        spec.to_str().unwrap(),
        out.to_str().unwrap(),
        exe.to_str().unwrap(),
    );
    // Lay out only, then plant the trap: run.mcap is a folder, so writing it fails.
    assert!(sweep(&[s, "--out", o]).status.success());
    let ids = ids(&out);
    let bad = &ids[2];
    std::fs::create_dir_all(out.join(bad).join("run.mcap")).unwrap();
    let r = sweep(&[s, "--out", o, "--local", "--jobs", "2", "--exe", e]);
    assert!(!r.status.success());
    let log = out.join(bad).join("run.log");
    let stdout = String::from_utf8_lossy(&r.stdout);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stdout.contains(&format!("{bad} failed: exit code 1; see {}", log.display())),
        "{stdout}"
    );
    assert!(
        stderr.contains("1 of 4 runs failed") && stderr.contains(bad.as_str()),
        "{stderr}"
    );
    assert!(
        std::fs::read_to_string(&log)
            .unwrap()
            .contains("Is a directory")
    );
    let t = collect_ok(&out);
    assert_eq!(t.rows.len(), 3);
    assert_eq!(t.missing.len(), 1);
    assert_eq!(&t.missing[0].id, bad);
    assert_eq!(t.missing[0].log.as_deref(), Some(log.as_path()));

    std::fs::remove_dir(out.join(bad).join("run.mcap")).unwrap();
    std::fs::remove_file(out.join("calls.log")).unwrap();
    let r = sweep(&[s, "--out", o, "--local", "--exe", e]);
    assert!(r.status.success());
    assert_eq!(calls(&out), std::slice::from_ref(bad));
    assert!(collect_ok(&out).missing.is_empty());
    std::fs::remove_dir_all(&tmp).unwrap();
}

#[test]
fn run_finished_elsewhere_after_the_start_is_skipped() {
    let tmp = tempdir("elsewhere");
    let exe = fake_run_exe(&tmp);
    // A double whose first call also finishes every other run, as a second sweep over the
    // same folder would.
    let text = std::fs::read_to_string(&exe).unwrap();
    let text = text.replacen(
        "set -euo pipefail\n",
        "set -euo pipefail\nif [ -z \"${NESTED:-}\" ]; then for d in \"$(dirname \"$4\")\"/*/; do \
         d=${d%/}; [ \"$d\" = \"$4\" ] || [ -f \"$d/report.json\" ] || NESTED=1 \"$0\" run \
         \"$d/pipeline.toml\" --out \"$d\" --quiet > /dev/null; done; fi\n",
        1,
    );
    assert!(text.contains("NESTED=1"));
    let elsewhere = tmp.join("fake-elsewhere.sh");
    std::fs::write(&elsewhere, text).unwrap();
    assert!(
        std::process::Command::new("chmod")
            .arg("+x")
            .arg(&elsewhere)
            .status()
            .unwrap()
            .success()
    );
    let spec = tiny_sweep(&tmp);
    let out = tmp.join("out");
    let (s, o, e) = (
        spec.to_str().unwrap(),
        out.to_str().unwrap(),
        elsewhere.to_str().unwrap(),
    );
    let r = sweep(&[s, "--out", o, "--local", "--jobs", "1", "--exe", e]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stdout = String::from_utf8_lossy(&r.stdout);
    // Each run once: the first by the sweep, the other three by the double, not again.
    let mut sorted = ids(&out);
    sorted.sort();
    assert_eq!(calls(&out), sorted);
    assert_eq!(stdout.matches(" started").count(), 1, "{stdout}");
    assert_eq!(stdout.matches(" skipped").count(), 3, "{stdout}");
    assert_eq!(collect_ok(&out).rows.len(), 4);
}

#[test]
fn bad_sweep_rejected_up_front() {
    let tmp = tempdir("local-bad");
    let base = repo().join("pipelines/tiny.toml");
    let spec = tmp.join("bad.toml");
    std::fs::write(
        &spec,
        format!(
            "base = \"{}\"\n[[axes.param]]\nkey = \"experiment.platen_velocity_m_s\"\nvalues = [0.02, -1.0]\n",
            base.display()
        ),
    )
    .unwrap();
    let out = tmp.join("out");
    let r = sweep(&[
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--local",
    ]);
    assert!(!r.status.success());
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains(&spec.display().to_string())
            && stderr.contains("experiment.platen_velocity_m_s"),
        "{stderr}"
    );
    assert!(!out.exists(), "nothing is written for an invalid sweep");
    std::fs::remove_dir_all(&tmp).unwrap();
}
