//! The relaxed (PFC-style) genesis, `packing.method = "relaxed"`: it reaches the installed
//! isotropic stress, leaves no floaters, its locked-in contact forces survive into the
//! engine and the saved specimen, and the released specimen settles to the set unbalanced
//! ratio before loading.

use itzdem::config::LoadedPipeline;
use itzdem::engine::{Engine, EngineParams};
use itzdem::experiment::uniaxial::settle_to_ratio;
use itzdem::specimen::{self, io};
use std::sync::atomic::AtomicBool;

/// A 20 x 30 mm specimen with small aggregates, relaxed to `stress_mpa`.
fn relaxed(stress_mpa: f64) -> LoadedPipeline {
    let text = itzdem::config::SMALL_PIPELINE
        .replace("width_mm = 75.0", "width_mm = 20.0")
        .replace("height_mm = 150.0", "height_mm = 30.0")
        .replace(
            "class_radius_mm = [[10.0, 15.0], [7.5, 10.0], [2.5, 7.5]]",
            "class_radius_mm = [[3.0, 4.0], [2.0, 3.0], [1.2, 2.0]]",
        )
        .replace("area_fraction = 0.40", "area_fraction = 0.25")
        + &format!(
            "\n[packing]\nmethod = \"relaxed\"\ninstalled_stress_mpa = {stress_mpa}\n\
             stress_tolerance = 0.02\nunbalanced_ratio = 1e-3\nmax_cycles = 400000\n"
        );
    LoadedPipeline::from_text(&text, "<relaxed>").expect("relaxed pipeline is valid")
}

#[test]
fn relaxed_genesis_reaches_the_installed_stress_and_locks_it_in() {
    let lp = relaxed(1.0);
    let (spec, summary) = specimen::build(&lp).unwrap();
    let g = summary.genesis.as_ref().expect("relaxed genesis report");
    assert!(
        (g.isotropic_stress_pa / 1e6 - 1.0).abs() <= 0.02,
        "isotropic stress {} Pa",
        g.isotropic_stress_pa
    );
    assert!(g.unbalanced_ratio <= 1e-3, "ratio {}", g.unbalanced_ratio);
    assert!(
        (0.9..1.1).contains(&g.radius_scale),
        "scale {}",
        g.radius_scale
    );
    // The locked-in linear forces carry the installed stress: on the bond area 2 R t the
    // mean is of the order of sigma_0 (contact forces scatter widely in a jammed packing).
    let mean = summary.locked_in_stress_pa;
    assert!(
        (0.3e6..3e6).contains(&mean),
        "mean locked-in stress {mean} Pa"
    );
    assert!(summary.locked_in_stress_sd_pa > 0.2 * mean);
    // The constructive packing of the same box carries none.
    let constructive = LoadedPipeline::from_text(
        &lp.text
            .replace("method = \"relaxed\"", "method = \"constructive\""),
        "<constructive>",
    )
    .unwrap();
    let (_, cs) = specimen::build(&constructive).unwrap();
    assert!(
        cs.locked_in_stress_pa < 1e-6 * mean,
        "{}",
        cs.locked_in_stress_pa
    );
    // Saved and reloaded, bit for bit: the overlaps (so the forces) survive.
    let path = std::env::temp_dir().join(format!("itzdem-genesis-{}.pb.zst", std::process::id()));
    io::save(&spec, &path).unwrap();
    let back = io::load(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(back, spec);

    // In the engine the linear parts start with those forces: settled without platens, the
    // released specimen reaches the set ratio with its bonds loaded.
    let p = &lp.pipeline;
    let mut e = Engine::new(&spec, &EngineParams::from_pipeline(p)).unwrap();
    for _ in 0..p.experiment.settle_steps {
        e.step().unwrap();
    }
    let steps = settle_to_ratio(&mut e, 1e-3, 400_000, &AtomicBool::new(false)).unwrap();
    let ratio = e.unbalanced_force_ratio();
    assert!(ratio <= 1e-3, "ratio {ratio} after {steps} more steps");
    let st = e.bond_stress_state();
    assert!(st.sigma_sd_pa > 0.0 && st.index_max > 0.0, "{st:?}");
    assert!(st.index_max < 1.0, "a bond at failure at rest: {st:?}");
}

/// `lock_in = false` keeps the same relaxed packing but takes each bonded overlap as the
/// linear part's force-free state: nothing is locked in, in the summary or in the engine.
#[test]
fn released_relaxed_packing_is_the_same_packing_with_no_locked_in_force() {
    let locked = relaxed(1.0);
    let released =
        LoadedPipeline::from_text(&(locked.text.clone() + "lock_in = false\n"), "<released>")
            .unwrap();
    let (a, sa) = specimen::build(&locked).unwrap();
    let (b, sb) = specimen::build(&released).unwrap();
    assert_eq!(
        a.particles, b.particles,
        "the genesis does not depend on lock_in"
    );
    assert_eq!(a.bonds, b.bonds);
    assert!(sa.locked_in_stress_pa > 0.3e6, "{}", sa.locked_in_stress_pa);
    assert_eq!(sb.locked_in_stress_pa, 0.0);
    let p = &released.pipeline;
    let mut e = Engine::new(&b, &EngineParams::from_pipeline(p)).unwrap();
    let st = e.bond_stress_state();
    assert!(st.index_max < 1e-9, "released bonds loaded at rest: {st:?}");
    for _ in 0..100 {
        e.step().unwrap();
    }
    // Nothing to release: the linear parts' forces are zero at the start, so the bonds stay
    // (to rounding) unloaded.
    let st = e.bond_stress_state();
    assert!(st.index_max < 1e-9, "{st:?}");
}

/// With friction the genesis reaches the installed stress in equilibrium as well, and its
/// floaters are enlarged: every disk ends with at least 3 bonds (walls touched counted), but
/// for the neighbours of the few removed at the end.
#[test]
fn frictional_genesis_reaches_the_installed_stress_without_floaters() {
    let lp = LoadedPipeline::from_text(&(relaxed(1.0).text + "friction = 0.3\n"), "<frictional>")
        .unwrap();
    let (spec, summary) = specimen::build(&lp).unwrap();
    let g = summary.genesis.as_ref().expect("relaxed genesis report");
    assert!(
        (g.isotropic_stress_pa / 1e6 - 1.0).abs() <= 0.02,
        "isotropic stress {} Pa",
        g.isotropic_stress_pa
    );
    assert!(g.unbalanced_ratio <= 1e-3, "ratio {}", g.unbalanced_ratio);
    assert!(
        g.floaters_enlarged > 0 && g.max_enlargement <= 1.2 + 1e-12,
        "{g:?}"
    );
    let pt = &spec.particles;
    let mut bonds = vec![0usize; pt.len()];
    for k in 0..spec.bonds.len() {
        bonds[spec.bonds.i[k] as usize] += 1;
        bonds[spec.bonds.j[k] as usize] += 1;
    }
    let short = (0..pt.len())
        .filter(|&k| {
            let r = pt.radius[k];
            let wall = pt.x[k] <= r
                || pt.x[k] + r >= spec.width
                || pt.y[k] <= r
                || pt.y[k] + r >= spec.height;
            bonds[k] + usize::from(wall) < 3
        })
        .count();
    assert!(
        short <= 3 * g.floaters_removed,
        "{short} disks with fewer than 3 bonds, {} floaters removed",
        g.floaters_removed
    );
}

#[test]
fn genesis_settings_of_the_constructive_packing_are_refused_by_name() {
    for (line, key) in [
        ("lock_in = false", "packing.lock_in"),
        ("friction = 0.3", "packing.friction"),
    ] {
        let text = format!("{}\n[packing]\n{line}\n", itzdem::config::SMALL_PIPELINE);
        let msg = LoadedPipeline::from_text(&text, "<constructive>")
            .unwrap_err()
            .to_string();
        assert!(msg.contains(key) && msg.contains("relaxed"), "{msg}");
    }
    let text = relaxed(1.0).text + "friction = -0.1\n";
    let msg = LoadedPipeline::from_text(&text, "<relaxed>")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("packing.friction") && msg.contains("[0, 10]"),
        "{msg}"
    );
}
