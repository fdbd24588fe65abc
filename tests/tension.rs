//! Direct tension: on a bonded hexagonal lattice patch (only the bonds carry load, pairs 5 um
//! apart, so the law is linear in tension and in compression alike), the tensile E from the
//! grips is the E of the same patch compressed between capped frictionless platens, within
//! 2 %; a run of the small disks to failure reports its tensile strength, E, fracture energy
//! and characteristic length; and `grip_band_mm` is refused outside direct tension.
use itzdem::analysis::analyze_log;
use itzdem::analysis::brazilian::Strength;
use itzdem::config::LoadedPipeline;
use itzdem::experiment::{run_to_log, uniaxial::RunOptions};
use itzdem::material::ContactClass;
use itzdem::proto::StressSample;
use itzdem::record::{LogReader, RecorderOptions};
use itzdem::specimen::{self, Bonds, Particles, Phase, Specimen};
use std::path::PathBuf;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("itzdem-tension-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const R: f64 = 0.5e-3;
const GAP: f64 = 5e-6;

/// A `cols` x `rows` hexagonal patch of disks of radius R, GAP apart, nearest neighbours
/// bonded with mortar bonds, in its own box.
fn lattice(cols: usize, rows: usize) -> Specimen {
    let l = 2.0 * R + GAP;
    let h = l * 3f64.sqrt() / 2.0;
    let mut xy = Vec::new();
    for row in 0..rows {
        let shift = if row % 2 == 1 { 0.5 * l } else { 0.0 };
        for c in 0..cols {
            xy.push((R + c as f64 * l + shift, R + row as f64 * h));
        }
    }
    let (mut bi, mut bj) = (Vec::new(), Vec::new());
    for i in 0..xy.len() {
        // Neighbours are in this row or the next: at most cols + 1 entries on.
        for j in i + 1..(i + cols + 2).min(xy.len()) {
            let d = (xy[j].0 - xy[i].0).hypot(xy[j].1 - xy[i].1);
            if d < 1.01 * l {
                bi.push(i as u32);
                bj.push(j as u32);
            }
        }
    }
    let n = xy.len();
    Specimen {
        width: (cols as f64 - 0.5) * l + 2.0 * R,
        height: (rows - 1) as f64 * h + 2.0 * R,
        seed: 0,
        pipeline_toml: String::new(),
        particles: Particles {
            x: xy.iter().map(|p| p.0).collect(),
            y: xy.iter().map(|p| p.1).collect(),
            radius: vec![R; n],
            phase: vec![Phase::Mortar; n],
            itz_layer: vec![4; n],
            aggregate_id: vec![-1; n],
        },
        bonds: Bonds {
            class: vec![ContactClass::Mortar; bi.len()],
            i: bi,
            j: bj,
        },
        aggregates: Vec::new(),
    }
}

/// tiny.toml's materials (ITZ none: the patch is mortar) on a `w` x `h` mm box, no
/// aggregates, with the `[experiment]` lines `experiment`.
fn pipeline(w: f64, h: f64, experiment: &str) -> LoadedPipeline {
    let text = std::fs::read_to_string("pipelines/tiny.toml").unwrap();
    let a = text.find("[experiment]").unwrap();
    let b = text.find("[solver]").unwrap();
    let text = format!("{}[experiment]\n{experiment}\n{}", &text[..a], &text[b..])
        .replace("width_mm = 30.0", &format!("width_mm = {w}"))
        .replace("height_mm = 60.0", &format!("height_mm = {h}"))
        .replace("area_fraction = 0.30", "area_fraction = 0.0")
        .replace(
            "class_radius_mm = [[4.0, 6.0], [3.0, 4.0], [1.5, 3.0]]",
            "class_radius_mm = [[1.5, 2.0]]",
        )
        .replace("class_shares = [0.4, 0.3, 0.3]", "class_shares = [1.0]")
        .replace("preset = \"table2\"", "preset = \"none\"")
        .replace("viz = true", "viz = false");
    LoadedPipeline::from_text(&text, "tension test pipeline").unwrap()
}

/// Least-squares slope (GPa) of the stress picked by `stress` (MPa) against the strain over
/// strains in [lo, hi].
fn modulus(samples: &[StressSample], stress: fn(&StressSample) -> f64, lo: f64, hi: f64) -> f64 {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| (lo..=hi).contains(&s.axial_strain))
        .map(|s| (s.axial_strain, stress(s)))
        .collect();
    assert!(pts.len() > 20, "{} samples in the window", pts.len());
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    sxy / sxx * 1e-3
}

fn run(s: &Specimen, lp: &LoadedPipeline, dir: &std::path::Path, name: &str) -> Vec<StressSample> {
    let log = dir.join(format!("{name}.mcap"));
    run_to_log(
        s,
        lp,
        &log,
        RecorderOptions::default(),
        &RunOptions::quiet(),
    )
    .unwrap();
    LogReader::open(&log).unwrap().stress().unwrap()
}

#[test]
fn tensile_e_of_a_lattice_patch_is_its_compressive_e() {
    let dir = tempdir("e");
    let s = lattice(14, 66);
    let (w, h) = (s.width * 1e3, s.height * 1e3);
    let common =
        "platen_velocity_m_s = 0.02\nramp_steps = 2000\nsettle_steps = 500\nmax_strain = 0.0004";
    let c = pipeline(w, h, &format!("{common}\nplaten_cap_mm = 0.6"));
    let t = pipeline(
        w,
        h,
        &format!("{common}\nkind = \"direct_tension\"\ngrip_band_mm = 1.0"),
    );
    let ec = modulus(
        &run(&s, &c, &dir, "c"),
        |s| s.axial_stress_mpa,
        1e-4,
        3.5e-4,
    );
    let st = run(&s, &t, &dir, "t");
    for x in &st {
        assert_eq!(x.tensile_stress_mpa, -x.axial_stress_mpa);
    }
    let et = modulus(&st, |s| s.tensile_stress_mpa, 1e-4, 3.5e-4);
    eprintln!("lattice patch: E in compression {ec:.4} GPa, in tension {et:.4} GPa");
    assert!(
        (et / ec - 1.0).abs() <= 0.02,
        "E tension {et} vs compression {ec} GPa"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_tension_run_reports_strength_modulus_and_fracture_energy() {
    let dir = tempdir("run");
    let sets = [
        "experiment.kind=direct_tension",
        "experiment.grip_band_mm=2.0",
        "experiment.stop_post_peak_fraction=0.1",
    ]
    .map(String::from);
    let lp = LoadedPipeline::load(Some(std::path::Path::new("pipelines/tiny.toml")))
        .unwrap()
        .with_overrides(&sets)
        .unwrap();
    let (s, _) = specimen::build(&lp).unwrap();
    let log = dir.join("run.mcap");
    let (outcome, _) = run_to_log(
        &s,
        &lp,
        &log,
        RecorderOptions::default(),
        &RunOptions::quiet(),
    )
    .unwrap();
    assert_eq!(outcome.end.label(), "completed", "{:?}", outcome.end);
    let report = analyze_log(&log, None, &dir).unwrap();
    assert_eq!(report.kind.as_deref(), Some("direct_tension"));
    let Some(Strength::Tension(t)) = &report.strength else {
        panic!("no tension strength: {:?}", report.strength);
    };
    assert_eq!(t.tensile_strength_mpa, report.peak_stress_mpa);
    assert!(t.tensile_strength_mpa > 0.5 && t.tensile_strength_mpa < 30.0);
    // The run stops below 0.1 of the peak; the last /stress sample is up to 20 steps earlier.
    assert!(
        t.final_fraction_of_peak < 0.3,
        "{}",
        t.final_fraction_of_peak
    );
    assert!(t.fracture_energy_n_per_m > t.post_peak_energy_n_per_m);
    assert!(t.post_peak_energy_n_per_m > 0.0);
    let e = t.tensile_modulus_gpa.unwrap() * 1e9;
    let ft = t.tensile_strength_mpa * 1e6;
    let lch = t.characteristic_length_m.unwrap();
    assert!((lch - e * t.fracture_energy_n_per_m / (ft * ft)).abs() <= 1e-12 * lch);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn grip_bands_belong_to_direct_tension() {
    let text = std::fs::read_to_string("pipelines/tension-small.toml").unwrap();
    let e = LoadedPipeline::from_text(
        &text.replace(
            "kind = \"direct_tension\"",
            "kind = \"uniaxial_compression\"",
        ),
        "p.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("experiment.grip_band_mm") && e.contains("p.toml"),
        "{e}"
    );
    let e = LoadedPipeline::from_text(
        &text.replace("grip_band_mm = 3.0", "grip_band_mm = 0.0"),
        "p.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("experiment.grip_band_mm"), "{e}");
}
