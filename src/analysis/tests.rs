//! End-to-end checks of `analyze` on a synthetic run: a square lattice specimen, the piecewise
//! linear curve of `curve::tests::synthetic`, a hand-made crack list and frames carrying
//! homogeneous compression plus sliding on a vertical crack line.
use super::*;
use crate::proto::{Crack, CrackMode, ParticleFrame, Specimen, StressSample};

const D: f64 = 1e-3;
/// Columns and rows of the lattice; the crack line is at x = 20.5 D (between columns 20, 21).
const NX: usize = 41;
const NY: usize = 81;

fn specimen() -> Specimen {
    let mut s = Specimen {
        width: NX as f64 * D,
        height: NY as f64 * D,
        thickness: 1.0,
        ..Default::default()
    };
    for j in 0..NY {
        for i in 0..NX {
            s.x.push((i as f64 + 0.5) * D);
            s.y.push((j as f64 + 0.5) * D);
            s.radius.push(0.5 * D);
            s.phase.push(0);
            s.itz_layer.push(4);
            s.aggregate_id.push(-1);
        }
    }
    s.aggregates.push(proto::Polygon {
        vx: vec![0.005, 0.012, 0.008],
        vy: vec![0.010, 0.012, 0.020],
        ..Default::default()
    });
    s
}

fn idx(i: usize, j: usize) -> u32 {
    (j * NX + i) as u32
}

/// Cracks on the vertical line x = 21 D, rows `j`, at the given steps/classes/modes.
fn cracks() -> Vec<Crack> {
    let spec: [(u64, u32, CrackMode); 9] = [
        (5000, 1, CrackMode::Tensile),
        (12000, 2, CrackMode::Tensile),
        (15000, 3, CrackMode::Shear),
        (18000, 6, CrackMode::Tensile),
        (20000, 0, CrackMode::Shear),
        (25000, 6, CrackMode::Shear),
        (30000, 5, CrackMode::Tensile),
        (35000, 6, CrackMode::Tensile),
        (45000, 4, CrackMode::Tensile),
    ];
    spec.iter()
        .enumerate()
        .map(|(k, &(step, class, mode))| {
            let j = 36 + k;
            Crack {
                step,
                axial_strain: step as f64 / 1e7,
                x: 21.0 * D,
                y: (j as f64 + 0.5) * D,
                normal_angle: 0.0,
                width: D,
                mode: mode as i32,
                contact_class: class,
                particle_i: idx(20, j),
                particle_j: idx(21, j),
                ..Default::default()
            }
        })
        .collect()
}

/// Frame at `step`: compression eps_a = step/1e7 about the bottom edge, lateral 0.2 eps_a about
/// the left edge, and sliding +-s (s = 50 eps_a D) of the right/left halves along y.
fn frame(step: u64) -> ParticleFrame {
    let sp = specimen();
    let ea = step as f64 / 1e7;
    let s = 50.0 * ea * D;
    let mut f = ParticleFrame {
        step,
        axial_strain: ea,
        ..Default::default()
    };
    for i in 0..sp.x.len() {
        let (x, y) = (sp.x[i], sp.y[i]);
        let slide = if x > 21.0 * D { s } else { -s };
        f.ux.push((0.2 * ea * x) as f32);
        f.uy.push((-ea * y + slide) as f32);
    }
    f
}

fn frames() -> MemoryFrames {
    MemoryFrames((0..=20).map(|k| frame(k * 2000)).collect())
}

fn run_with(stress: &[StressSample], frames: &mut dyn FrameSource) -> Report {
    let sp = specimen();
    let cr = cracks();
    let data = RunData {
        specimen: &sp,
        stress,
        cracks: &cr,
        run: None,
        truncated: None,
    };
    analyze(&data, frames, &AnalysisConfig::default()).unwrap()
}

#[test]
fn hand_made_cracks_give_known_counts_per_stage() {
    let r = run_with(&curve::tests::synthetic(200, 200), &mut NoFrames);
    assert!(r.peak_reached);
    assert!(r.truncated.is_none());
    let cum: Vec<u64> = r.stages.iter().map(|s| s.cracks.total).collect();
    assert_eq!(cum, vec![1, 3, 5, 7, 9]);
    let new: Vec<u64> = r.stages.iter().map(|s| s.new_cracks.total).collect();
    assert_eq!(new, vec![1, 2, 2, 2, 2]);
    let s2 = &r.stages[1].new_cracks;
    assert_eq!((s2.itz2, s2.itz3, s2.tensile, s2.shear), (1, 1, 1, 1));
    let s3 = &r.stages[2].new_cracks;
    assert_eq!(
        (s3.mortar, s3.aggregate, s3.tensile, s3.shear),
        (1, 1, 1, 1)
    );
    let s5 = &r.stages[4].cracks;
    assert_eq!((s5.mortar, s5.itz(), s5.aggregate), (3, 5, 1));
    // All cracks are vertical (parallel to the load) and in the centre zone.
    assert_eq!(
        r.stages[0].new_orientation.mean_angle_to_load_deg,
        Some(0.0)
    );
    assert_eq!(r.stages[4].new_by_zone.centre, 2);
    assert!(r.stages.iter().all(|s| s.reached && s.complete));
    assert!((r.youngs_modulus_gpa.unwrap() - 20.0).abs() < 1e-9);
    assert!((r.poisson_ratio.unwrap() - 0.2).abs() < 1e-9);
    assert!(r.warnings.iter().any(|w| w.contains("no particle frames")));
}

#[test]
fn curve_cut_short_before_peak_is_reported() {
    let r = run_with(&curve::tests::synthetic(200, 0), &mut NoFrames);
    assert!(!r.peak_reached);
    let t = r.truncated.as_deref().unwrap();
    assert!(t.contains("before a confirmed peak"), "{t}");
    assert!(r.stages[0].complete && r.stages[1].complete);
    assert!(r.stages[2].reached && !r.stages[2].complete);
    assert!(!r.stages[3].reached && !r.stages[4].reached);
    // The open stage III collects every later crack.
    assert_eq!(r.stages[2].cracks.total, 9);
    assert_eq!(r.stages[3].cracks.total, 0);
    assert!(r.states.iter().all(|s| !s.reached));
}

#[test]
fn sliding_crack_is_shear_opposite_at_every_state() {
    let r = run_with(&curve::tests::synthetic(200, 200), &mut frames());
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    for st in &r.states {
        assert!(st.reached, "{}", st.label);
        // Frames every 2000 steps: the nearest one is within 1000 steps.
        assert!((st.frame_step.unwrap() as f64 - st.step.unwrap()).abs() <= 1000.0);
        assert!(st.clusters >= 1, "{}", st.label);
        assert_eq!(
            st.patterns.shear_opposite, st.segments,
            "{}: {:?}",
            st.label, st.patterns
        );
        assert_eq!(st.patterns_affine.shear_opposite, st.segments);
        assert!(st.mean_mode_angle_deg.unwrap() > 89.0);
        let pc = st.per_crack.unwrap();
        assert_eq!(pc.patterns.shear_opposite, st.cracks);
        // The cracks span at most 8 rows (one window): one cluster, one segment.
        assert_eq!((st.clusters, st.segments), (1, 1));
        assert_eq!(st.representative.len(), 1);
    }
    // State E (0.5 post-peak, step 33333, frame 34000) sees 7 cracks, in one vertical cluster.
    let e = &r.states[4];
    assert_eq!(e.frame_step, Some(34000));
    assert_eq!(e.cracks, 7);
    assert_eq!(e.clusters, 1);
    let m = e.representative[0].measurement;
    assert!((m.tangent_deg - 90.0).abs() < 1e-6);
    // Jump = 2 s = 100 eps_a D along the crack.
    let ea = e.frame_strain.unwrap();
    assert!(
        (m.sliding.abs() - 100.0 * ea * D).abs() < 1e-3 * 100.0 * ea * D,
        "{m:?}"
    );
}

#[test]
fn incremental_windows_start_where_configured() {
    let sp = specimen();
    let cr = cracks();
    let stress = curve::tests::synthetic(200, 200);
    let data = RunData {
        specimen: &sp,
        stress: &stress,
        cracks: &cr,
        run: None,
        truncated: None,
    };
    let mut cfg = AnalysisConfig::default();
    cfg.patterns.window = DisplacementWindow::SincePreviousState;
    let r = analyze(&data, &mut frames(), &cfg).unwrap();
    assert_eq!(r.states[0].window_start_step, None);
    for k in 1..5 {
        assert_eq!(r.states[k].window_start_step, r.states[k - 1].frame_step);
    }
    cfg.patterns.window = DisplacementWindow::LastFrames(2);
    let r = analyze(&data, &mut frames(), &cfg).unwrap();
    for st in &r.states {
        // Frames every 2000 steps: two frames back is 4000 steps earlier.
        assert_eq!(st.window_start_step, Some(st.frame_step.unwrap() - 4000));
        // Sliding grows with strain, so every increment still slides: shear opposite after
        // the affine correction, and the jump is 100 D x the strain increment.
        assert_eq!(
            st.patterns_affine.shear_opposite, st.segments,
            "{}",
            st.label
        );
        let m = st.representative[0].measurement;
        assert!(
            (m.sliding.abs() - 100.0 * 4000.0 / 1e7 * D).abs() < 1e-3 * 4e-5,
            "{m:?}"
        );
    }
}

#[test]
fn mismatched_frame_lengths_are_a_warning_not_a_panic() {
    let mut f = frames();
    for fr in &mut f.0 {
        fr.ux.pop();
    }
    let r = run_with(&curve::tests::synthetic(200, 200), &mut f);
    assert!(
        r.warnings.iter().any(|w| w.contains("displacements for")),
        "{:?}",
        r.warnings
    );
    assert!(r.states.iter().all(|s| s.patterns.classified() == 0));
    // A crack pointing at particles that do not exist falls back to its recorded position.
    let sp = specimen();
    let mut cr = cracks();
    cr[0].particle_i = u32::MAX;
    cr[1].contact_class = 42;
    let data = RunData {
        specimen: &sp,
        stress: &curve::tests::synthetic(200, 200),
        cracks: &cr,
        run: None,
        truncated: Some("no summary section".into()),
    };
    let r = analyze(&data, &mut frames(), &AnalysisConfig::default()).unwrap();
    assert!(r.truncated.as_deref().unwrap().contains("no summary"));
    assert!(r.warnings.iter().any(|w| w.contains("class > 6")));
    assert_eq!(r.cracks.total, 9);
    // Absurd radii (D ~ specimen size) skip the patterns instead of crawling.
    let mut big = specimen();
    big.radius.iter_mut().for_each(|r| *r = 0.01);
    let data = RunData {
        specimen: &big,
        stress: &curve::tests::synthetic(200, 200),
        cracks: &cr,
        run: None,
        truncated: None,
    };
    let r = analyze(&data, &mut frames(), &AnalysisConfig::default()).unwrap();
    assert!(
        r.warnings.iter().any(|w| w.contains("exceeds 5 %")),
        "{:?}",
        r.warnings
    );
    assert!(r.states.iter().all(|s| s.segments == 0));
    // No stress at all is the one hard error.
    let data = RunData {
        specimen: &sp,
        stress: &[],
        cracks: &cr,
        run: None,
        truncated: None,
    };
    assert!(analyze(&data, &mut NoFrames, &AnalysisConfig::default()).is_err());
}

#[test]
fn long_cluster_is_cut_into_window_segments_along_its_line() {
    // 41 cracks on a line at 30 deg, 1 mm apart, window 8 mm: seeds every >= 8 mm from the
    // middle outwards -> the middle one and 2 on each side (at 8 and 16 mm; 20 mm ends are
    // within 8 mm of the 16 mm seeds).
    let phi = 30f64.to_radians();
    let xs: Vec<f64> = (0..41)
        .map(|k| (k as f64 - 20.0) * 1e-3 * phi.cos())
        .collect();
    let ys: Vec<f64> = (0..41)
        .map(|k| (k as f64 - 20.0) * 1e-3 * phi.sin())
        .collect();
    // Crack lines scattered +-20 deg about the chain: PCA of the centres must win.
    let tang: Vec<f64> = (0..41)
        .map(|k| phi + if k % 2 == 0 { 0.35 } else { -0.2 })
        .collect();
    let m: Vec<usize> = (0..41).collect();
    let sites = cluster_sites(&m, &xs, &ys, &tang, 4e-3);
    assert_eq!(sites.len(), 5);
    assert!(sites[0].0.centre[0].abs() < 1e-12 && sites[0].0.centre[1].abs() < 1e-12);
    assert_eq!(sites[0].1, 9);
    for (s, _) in &sites {
        let d = (s.tangent - phi).rem_euclid(std::f64::consts::PI);
        assert!(d.min(std::f64::consts::PI - d) < 1e-9, "{s:?}");
    }
    // A single crack is its own site with its own line.
    let one = cluster_sites(&[3], &xs, &ys, &tang, 4e-3);
    assert_eq!(one.len(), 1);
    assert!((one[0].0.tangent - (phi - 0.2)).abs() < 1e-12);
}

/// Every key the schema marks required is present in a serialised report.
#[test]
fn report_json_matches_schema_required_keys() {
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../schemas/report.schema.json")).unwrap();
    let r = run_with(&curve::tests::synthetic(200, 200), &mut frames());
    let v = serde_json::to_value(&r).unwrap();
    fn check(
        schema: &serde_json::Value,
        v: &serde_json::Value,
        root: &serde_json::Value,
        path: &str,
    ) {
        let schema = match schema.get("$ref").and_then(|r| r.as_str()) {
            Some(rf) => {
                let name = rf.trim_start_matches("#/$defs/");
                &root["$defs"][name]
            }
            None => schema,
        };
        if let Some(req) = schema.get("required").and_then(|r| r.as_array()) {
            for k in req {
                let k = k.as_str().unwrap();
                assert!(v.get(k).is_some(), "{path}: missing required `{k}`");
            }
        }
        if let (Some(props), Some(obj)) = (
            schema.get("properties").and_then(|p| p.as_object()),
            v.as_object(),
        ) {
            for (k, sub) in props {
                if let Some(val) = obj.get(k) {
                    check(sub, val, root, &format!("{path}.{k}"));
                }
            }
            if schema.get("additionalProperties") == Some(&serde_json::Value::Bool(false)) {
                for k in obj.keys() {
                    assert!(props.contains_key(k), "{path}: `{k}` not in schema");
                }
            }
        }
        if let (Some(items), Some(arr)) = (schema.get("items"), v.as_array()) {
            for (i, val) in arr.iter().enumerate() {
                check(items, val, root, &format!("{path}[{i}]"));
            }
        }
    }
    check(&schema, &v, &schema, "report");
    // Round trip.
    let back: Report = serde_json::from_value(v).unwrap();
    assert_eq!(back, r);
}

/// A version 1 report (`report_version`, `run.levers`) reads as this version's; one of a newer
/// version, or with a version that is not a number, is refused naming its file.
#[test]
fn report_json_of_older_versions_reads_and_newer_is_refused() {
    let mut r = run_with(&curve::tests::synthetic(200, 200), &mut frames());
    r.run = Some(RunSummary {
        steps: 7,
        wall_seconds: 1.5,
        threads: 2,
        approximations: vec!["rigid_aggregates".into()],
        end_reason: "completed".into(),
        timestep: 1e-8,
        version: "test".into(),
        ranks: Some(2),
        kernel: Some("lanes-avx2".into()),
    });
    let v2 = serde_json::to_value(&r).unwrap();
    assert_eq!(v2["schema_version"], 2);
    assert_eq!(v2["run"]["kernel"], "lanes-avx2");
    assert_eq!(v2["run"]["approximations"][0], "rigid_aggregates");
    assert!(v2.get("report_version").is_none() && v2["run"].get("levers").is_none());
    let dir = std::env::temp_dir().join(format!("itzdem-report-versions-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, v: &serde_json::Value| {
        let p = dir.join(name);
        std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
        p
    };
    assert_eq!(report::read_report(&write("v2.json", &v2)).unwrap(), r);

    let mut v1 = v2.clone();
    let o = v1.as_object_mut().unwrap();
    o.remove("schema_version");
    o.insert("report_version".into(), 1.into());
    let run = o["run"].as_object_mut().unwrap();
    let a = run.remove("approximations").unwrap();
    run.insert("levers".into(), a);
    let old = report::read_report(&write("v1.json", &v1)).unwrap();
    assert_eq!(old.schema_version, 1);
    assert_eq!(
        Report {
            schema_version: 2,
            ..old
        },
        r
    );
    // Without any version key: 1.
    v1.as_object_mut().unwrap().remove("report_version");
    assert_eq!(
        report::read_report(&write("v0.json", &v1))
            .unwrap()
            .schema_version,
        1
    );

    for (name, version) in [("v3.json", serde_json::json!(3)), ("vx.json", "2".into())] {
        let mut v = v2.clone();
        v["schema_version"] = version;
        let p = write(name, &v);
        let e = report::read_report(&p).unwrap_err().to_string();
        assert!(e.starts_with(&p.display().to_string()), "{e}");
        assert!(e.contains("schema_version") && !e.contains('\n'), "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn write_outputs_writes_report_and_figures() {
    let sp = specimen();
    let cr = cracks();
    let stress = curve::tests::synthetic(200, 200);
    let data = RunData {
        specimen: &sp,
        stress: &stress,
        cracks: &cr,
        run: None,
        truncated: None,
    };
    let r = analyze(&data, &mut frames(), &AnalysisConfig::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("itzdem-analysis-test-{}", std::process::id()));
    write_outputs(&r, &data, &dir).unwrap();
    let mut names = vec![
        "report.json",
        "report.md",
        "stress_strain.png",
        "angles.png",
    ];
    names.extend([
        "cracks_I.png",
        "cracks_II.png",
        "cracks_III.png",
        "cracks_IV.png",
        "cracks_V.png",
    ]);
    names.extend([
        "patterns_A.png",
        "patterns_B.png",
        "patterns_C.png",
        "patterns_D.png",
        "patterns_E.png",
    ]);
    for n in names {
        let p = dir.join(n);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{n}: {len} bytes");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("![stress_strain.png](stress_strain.png)"));
    assert!(md.contains("| III |"));
    // Every table row has as many cells as its header.
    let mut cols = None;
    for line in md.lines() {
        if line.starts_with('|') {
            let n = line.matches('|').count();
            assert_eq!(*cols.get_or_insert(n), n, "{line}");
        } else {
            cols = None;
        }
    }
    // Set ITZDEM_KEEP_FIGURES to look at the figures.
    if std::env::var_os("ITZDEM_KEEP_FIGURES").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        eprintln!("figures kept in {}", dir.display());
    }
}

/// Full-scale timing (run with `cargo test --release --lib full_scale -- --ignored --nocapture`):
/// 255k particles, 10^5 cracks, 1000 stress samples, 40 frames. Cracks sit on aggregate
/// rims (ITZ) before the peak and on two crossing diagonal bands after it; frames carry
/// compression plus sliding across the first band.
#[test]
#[ignore]
fn full_scale_synthetic_run_is_fast() {
    let t0 = std::time::Instant::now();
    let run = FullScaleRun::build();
    let t_build = t0.elapsed();
    run.check_fast(t_build);
}

/// Box width, height and lattice spacing of the full-scale synthetic run (m).
const FULL_W: f64 = 0.150;
const FULL_H: f64 = 0.300;
const FULL_A: f64 = 0.42e-3;

/// The synthetic run of [`full_scale_synthetic_run_is_fast`].
struct FullScaleRun {
    specimen: Specimen,
    stress: Vec<StressSample>,
    cracks: Vec<Crack>,
    frames: Vec<ParticleFrame>,
}

impl FullScaleRun {
    /// Lattice columns and rows.
    fn grid() -> (usize, usize) {
        ((FULL_W / FULL_A) as usize, (FULL_H / FULL_A) as usize)
    }

    fn build() -> Self {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (specimen, aggs) = Self::specimen(&mut rng);
        let stress = Self::stress();
        let cracks = Self::cracks(&mut rng, &aggs);
        let frames = Self::frames(&specimen);
        FullScaleRun {
            specimen,
            stress,
            cracks,
            frames,
        }
    }

    /// A jittered square lattice and 120 polygonal aggregates, also given as (centre x,
    /// centre y, radius).
    fn specimen(rng: &mut rand_chacha::ChaCha8Rng) -> (Specimen, Vec<(f64, f64, f64)>) {
        use rand::Rng;
        let (w, h, a) = (FULL_W, FULL_H, FULL_A);
        let (nx, ny) = Self::grid();
        let mut sp = Specimen {
            width: w,
            height: h,
            thickness: 1.0,
            ..Default::default()
        };
        for j in 0..ny {
            for i in 0..nx {
                sp.x.push((i as f64 + 0.5 + 0.1 * rng.random::<f64>()) * a);
                sp.y.push((j as f64 + 0.5 + 0.1 * rng.random::<f64>()) * a);
                sp.radius.push(0.2e-3 + 0.05e-3 * rng.random::<f64>());
            }
        }
        let mut aggs = Vec::new();
        for _ in 0..120 {
            let (cx, cy, r) = (
                0.015 + 0.12 * rng.random::<f64>(),
                0.015 + 0.27 * rng.random::<f64>(),
                0.004 + 0.008 * rng.random::<f64>(),
            );
            let k = 6 + (rng.random::<u32>() % 4) as usize;
            let mut p = proto::Polygon {
                centre_x: cx,
                centre_y: cy,
                radius: r,
                ..Default::default()
            };
            for v in 0..k {
                let th = v as f64 / k as f64 * std::f64::consts::TAU;
                p.vx.push(cx + r * th.cos());
                p.vy.push(cy + r * th.sin());
            }
            aggs.push((cx, cy, r));
            sp.aggregates.push(p);
        }
        (sp, aggs)
    }

    /// 1000 samples: a parabola to 40 MPa at strain 0.0025, then exponential softening.
    fn stress() -> Vec<StressSample> {
        (0..1000)
            .map(|k| {
                let e = k as f64 * 5e-6;
                let s = if e <= 0.0025 {
                    40.0 * (1.0 - (1.0 - e / 0.0025).powi(2))
                } else {
                    40.0 * (-(e - 0.0025) / 0.0012).exp().max(0.1)
                };
                StressSample {
                    step: k * 1000,
                    axial_strain: e,
                    axial_stress_mpa: s,
                    lateral_strain: 0.18 * e,
                    ..Default::default()
                }
            })
            .collect()
    }

    /// 10^5 cracks: on aggregate rims before the peak (and 30 % after it), otherwise on two
    /// crossing diagonal bands.
    fn cracks(rng: &mut rand_chacha::ChaCha8Rng, aggs: &[(f64, f64, f64)]) -> Vec<Crack> {
        use rand::Rng;
        let (w, h, a) = (FULL_W, FULL_H, FULL_A);
        let (nx, ny) = Self::grid();
        let nearest = |x: f64, y: f64| -> u32 {
            let i = ((x / a) as usize).min(nx - 1);
            let j = ((y / a) as usize).min(ny - 1);
            (j * nx + i) as u32
        };
        let mut cr = Vec::with_capacity(100_000);
        for k in 0..100_000u64 {
            // 3000 cracks before the peak (step 500k), the rest spread over the softening branch.
            let step = if k < 3000 {
                k * 166
            } else {
                500_000 + (k - 3000) * 499_000 / 97_000
            };
            let (x, y, na, class) = if k < 3000 || rng.random::<f64>() < 0.3 {
                let (cx, cy, r) = aggs[(rng.random::<u32>() % aggs.len() as u32) as usize];
                let th = rng.random::<f64>() * std::f64::consts::TAU;
                (
                    cx + r * th.cos(),
                    cy + r * th.sin(),
                    th,
                    1 + rng.random::<u32>() % 5,
                )
            } else {
                // Two diagonal bands, top-left to bottom-right and top-right to bottom-left.
                let s = rng.random::<f64>();
                let off = 0.004 * (rng.random::<f64>() - 0.5);
                // Crack lines follow their band (normal perpendicular to it), +-8.6 deg.
                let jitter = 0.3 * (rng.random::<f64>() - 0.5);
                let (x, y, na) = if rng.random::<f64>() < 0.6 {
                    (s * w + off, h - s * h, 1.0f64.atan2(2.0) + jitter)
                } else {
                    (s * w + off, s * h, (-1.0f64).atan2(2.0) + jitter)
                };
                (x, y, na, 6)
            };
            let mode = if rng.random::<f64>() < 0.8 {
                CrackMode::Tensile
            } else {
                CrackMode::Shear
            };
            let p = nearest(x, y);
            cr.push(Crack {
                step,
                axial_strain: step as f64 * 5e-9,
                x,
                y,
                normal_angle: na,
                width: 0.45e-3,
                mode: mode as i32,
                contact_class: class,
                particle_i: p,
                particle_j: p + 1,
                ..Default::default()
            });
        }
        cr
    }

    /// 40 frames of compression plus sliding across the first band after the peak.
    fn frames(sp: &Specimen) -> Vec<ParticleFrame> {
        let (w, h) = (FULL_W, FULL_H);
        (0..40u64)
            .map(|k| {
                let step = k * 25_000;
                let ea = step as f64 * 5e-9;
                let post = (ea - 0.0025).max(0.0);
                let mut f = ParticleFrame {
                    step,
                    axial_strain: ea,
                    ..Default::default()
                };
                for i in 0..sp.x.len() {
                    let (x, y) = (sp.x[i], sp.y[i]);
                    // Signed side of the band y = h - x h / w.
                    let side = (y - (h - x * h / w)).signum();
                    let slide = 0.5 * side * post * h;
                    f.ux.push((0.18 * ea * (x - w / 2.0) + slide * 0.447) as f32);
                    f.uy.push((-ea * y - slide * 0.894) as f32);
                }
                f
            })
            .collect()
    }

    /// Analyze and write the outputs, print the times and the states, and check that every
    /// state is reached and the analysis takes under 30 s.
    fn check_fast(self, t_build: std::time::Duration) {
        let n_frames = self.frames.len();
        let mut frames = MemoryFrames(self.frames);
        let data = RunData {
            specimen: &self.specimen,
            stress: &self.stress,
            cracks: &self.cracks,
            run: None,
            truncated: None,
        };
        let t1 = std::time::Instant::now();
        let r = analyze(&data, &mut frames, &AnalysisConfig::default()).unwrap();
        let t_an = t1.elapsed();
        let dir = std::env::temp_dir().join("itzdem-analysis-full-scale");
        let t2 = std::time::Instant::now();
        write_outputs(&r, &data, &dir).unwrap();
        let t_out = t2.elapsed();
        eprintln!(
            "particles {}, cracks {}, samples {}, frames {}: build {:.2?}, analyze {:.2?}, outputs {:.2?} ({})",
            self.specimen.x.len(),
            self.cracks.len(),
            self.stress.len(),
            n_frames,
            t_build,
            t_an,
            t_out,
            dir.display()
        );
        for st in &r.states {
            eprintln!(
                "{} clusters {} patterns {:?}",
                st.label, st.segments, st.patterns
            );
        }
        assert!(r.states.iter().all(|s| s.reached));
        assert!(t_an.as_secs_f64() < 30.0);
    }
}
