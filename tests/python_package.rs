//! The Python package (`python/`, `import itzdem`) against fresh runs: `itzdem run
//! pipelines/tiny.toml` once left alone and once interrupted (SIGINT) and resumed, so that its
//! folder holds `run.mcap` and `run.1.mcap`. The Rust reader writes what it read into
//! `expected.json` next to each log, and `python/tests/test_run.py` (pytest) checks every table
//! and frame against it and against `report.json`.
//!
//! The worked example `examples/python/stress_strain.py` then runs on the fresh log.
//!
//! Interpreter: `ITZDEM_PYTHON` if set, else `target/pyenv/bin/python` (created with
//! `python3 -m venv` if missing); the package with its plotting extra and pytest are installed
//! into it with `pip install "./python[plot]" pytest` when `import itzdem, pytest, matplotlib`
//! fails (needs PyPI once).
use itzdem::record::LogChain;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?} failed:\n{text}");
    text
}

fn python() -> PathBuf {
    let py = match std::env::var_os("ITZDEM_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => {
            let venv = Path::new(ROOT).join("target").join("pyenv");
            if !venv.join("bin").join("python").exists() {
                ok(Command::new("python3").arg("-m").arg("venv").arg(&venv));
            }
            venv.join("bin").join("python")
        }
    };
    let importable = Command::new(&py)
        .args(["-c", "import itzdem, pytest, matplotlib"])
        .current_dir(std::env::temp_dir())
        .status()
        .is_ok_and(|s| s.success());
    if !importable {
        ok(Command::new(&py)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .arg(format!(
                "{}[plot]",
                Path::new(ROOT).join("python").display()
            ))
            .arg("pytest"));
    }
    py
}

fn itzdem() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_itzdem"));
    c.current_dir(ROOT);
    c
}

/// The tiny pipeline, with a checkpoint every 3000 steps (no wall-clock ones) so a run can
/// be interrupted and resumed; the same settings for the run left alone.
const SETS: [&str; 4] = [
    "--set",
    "recording.checkpoint_every_steps=3000",
    "--set",
    "recording.checkpoint_every_seconds=0",
];

/// What the Rust reader sees in the run (one log or a chain), for the Python test.
fn write_expected(dir: &Path) {
    let chain = LogChain::open_dir(dir).unwrap();
    let spec = chain.specimen().unwrap();
    let stress = chain.stress().unwrap();
    let cracks = chain.cracks().unwrap();
    let frames = chain.particle_frame_index();
    let (k, last) = frames.last().copied().expect("particle frames");
    let last_frame = chain.particle_frame(k, &last).unwrap();
    let s = stress.last().unwrap();
    let e = json!({
        "cracks": cracks.len(),
        "stress": stress.len(),
        "particles": spec.x.len(),
        "bonds": spec.bond_i.len(),
        "x0": spec.x[0],
        "radius_last": spec.radius.last(),
        "bond_i_last": spec.bond_i.last(),
        "bond_j_last": spec.bond_j.last(),
        "pipeline_toml": spec.pipeline_toml,
        "particle_steps": frames.iter().map(|(_, f)| f.step).collect::<Vec<_>>(),
        "bond_steps": chain.bond_frame_index().iter().map(|(_, f)| f.step).collect::<Vec<_>>(),
        "last_stress": {
            "step": s.step,
            "axial_strain": s.axial_strain,
            "axial_stress_mpa": s.axial_stress_mpa,
            "cracks_total": s.cracks_total,
        },
        "first_crack": cracks.first().map(|c| json!({
            "step": c.step, "bond": c.bond, "x": c.x, "y": c.y, "mode": c.mode,
        })),
        "last_frame": {
            "step": last_frame.step,
            "ux_last": f64::from(*last_frame.ux.last().unwrap()),
        },
    });
    std::fs::write(
        dir.join("expected.json"),
        serde_json::to_string_pretty(&e).unwrap(),
    )
    .unwrap();
}

/// Runs tiny to the end in `dir`.
fn fresh_run(dir: &Path) {
    ok(itzdem()
        .args(["run", "pipelines/tiny.toml", "--quiet", "--out"])
        .arg(dir)
        .args(SETS));
    write_expected(dir);
}

/// Runs tiny in `dir`, interrupts it after its first checkpoint and resumes it.
fn resumed_run(dir: &Path) {
    let mut child = itzdem()
        .args([
            "run",
            "pipelines/tiny.toml",
            "--quiet",
            "--no-analyze",
            "--out",
        ])
        .arg(dir)
        .args(SETS)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ck = dir.join("checkpoint.pb.zst");
    let t = Instant::now();
    while !ck.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its first checkpoint");
        }
        assert!(t.elapsed() < Duration::from_secs(300), "no checkpoint");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    assert_eq!(child.wait().unwrap().code(), Some(130), "interrupted");
    ok(itzdem().args(["run", "--quiet", "--resume"]).arg(dir));
    assert!(dir.join("run.1.mcap").is_file());
    write_expected(dir);
}

#[test]
fn python_package_reads_fresh_runs() {
    let base = std::env::temp_dir().join(format!("itzdem-pypkg-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let py = python();
    let (fresh, resumed) = (base.join("fresh"), base.join("resumed"));
    fresh_run(&fresh);
    resumed_run(&resumed);
    let out = ok(Command::new(&py)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(Path::new(ROOT).join("python/tests"))
        .env("ITZDEM_TEST_RUN", &fresh)
        .env("ITZDEM_TEST_RESUMED", &resumed)
        .current_dir(&base));
    eprintln!("{out}");
    assert!(
        out.contains(" passed") && !out.contains("skipped") && !out.contains("failed"),
        "{out}"
    );
    let figures = base.join("figures");
    std::fs::create_dir_all(&figures).unwrap();
    ok(Command::new(&py)
        .arg(Path::new(ROOT).join("examples/python/stress_strain.py"))
        .arg(&fresh)
        .arg(&figures)
        .current_dir(&base));
    for name in ["py_stress_strain.png", "py_crack_map.png"] {
        let png = std::fs::read(figures.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            png.len() > 10_000 && png.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{name}: not a PNG figure ({} bytes)",
            png.len()
        );
    }
    let _ = std::fs::remove_dir_all(&base);
}
