//! Selective mass scaling (`solver.selective_mass_scaling`): every free aggregate particle
//! whose own stable step is below the mortar's is made heavier, just enough.
//!
//! On a 10 x 10 hexagonal patch whose left half is one aggregate (10x stiffer bonds): only
//! aggregate particles get heavier, none lighter; the stiffest by exactly `r^2` (r the ratio
//! of the mortar's estimate to the aggregate's, within 1e-6), the softer ones (patch edge, ITZ
//! side) less; the reported count and added mass fraction are those of the masses; the whole
//! then runs at the mortar's critical step (within 1e-8); and the patch, undamped and randomly
//! excited, keeps its energy: the mean of `KE + U` over the last 500 of 10,000 steps within 1 %
//! of that over the first 500.
use crate::common::{excite_randomly, hex_patch, pipeline, rel};
use itzdem::engine::{Engine, EngineParams};
use itzdem::material::ContactClass;
use itzdem::specimen::{Phase, Specimen};

const R: f64 = 0.2e-3;

/// A 10 x 10 hex patch whose left half is one aggregate (aggregate bonds inside, ITZ-1
/// across, mortar elsewhere), and its engine under `p`.
fn two_phase_patch(p: &itzdem::config::Pipeline) -> (Specimen, Engine) {
    let (cols, rows) = (10, 10);
    let mut s = hex_patch(cols, rows, R, 2.0 * R * (1.0 + 1e-3));
    for k in 0..s.particles.len() {
        if k % cols < cols / 2 {
            s.particles.phase[k] = Phase::Aggregate;
            s.particles.itz_layer[k] = 0;
            s.particles.aggregate_id[k] = 0;
        }
    }
    for b in 0..s.bonds.len() {
        let agg =
            [s.bonds.i[b], s.bonds.j[b]].map(|k| s.particles.phase[k as usize] == Phase::Aggregate);
        s.bonds.class[b] = match agg {
            [true, true] => ContactClass::Aggregate,
            [false, false] => ContactClass::Mortar,
            _ => ContactClass::Itz1,
        };
    }
    let e = Engine::new(&s, &EngineParams::from_pipeline(p)).unwrap();
    (s, e)
}

/// Excites `e` randomly, runs `steps` steps and returns the mean of `KE + U` over the first and
/// over the last `window` of them.
fn excited_energy(e: &mut Engine, steps: usize, window: usize) -> (f64, f64) {
    excite_randomly(e);
    let (mut first, mut last) = (0.0, 0.0);
    for step in 0..steps {
        e.step().unwrap();
        let en = e.kinetic_energy() + e.strain_energy();
        if step < window {
            first += en / window as f64;
        } else if step >= steps - window {
            last += en / window as f64;
        }
    }
    (first, last)
}

#[test]
fn selective_mass_scaling_makes_only_the_stiff_aggregate_particles_heavier_just_enough() {
    let mut p = pipeline();
    p.solver.aggregate_mass_scaling = 1.0;
    let (s, plain) = two_phase_patch(&p);
    p.solver.selective_mass_scaling = true;
    let (_, mut sel) = two_phase_patch(&p);
    // The mortar alone (the aggregate made mortar) gives the mortar's estimate.
    let mut soft = p.clone();
    soft.solver.selective_mass_scaling = false;
    soft.materials.aggregate = soft.materials.mortar.clone();
    let (_, mortar_only) = two_phase_patch(&soft);
    let n = s.particles.len();
    let factors: Vec<f64> = (0..n).map(|k| sel.mass()[k] / plain.mass()[k]).collect();
    let agg: Vec<bool> = (0..n)
        .map(|k| s.particles.phase[k] == Phase::Aggregate)
        .collect();
    let scaled = factors.iter().filter(|&&f| f > 1.0).count();
    let max = factors.iter().copied().fold(0.0, f64::max);
    // The ratio r of the whole's step with scaling to the one without: the stiffest
    // aggregate particle's factor is r^2.
    let r = sel.critical_dt() / plain.critical_dt();
    let (n_sel, added) = sel.selective_mass();
    let agg_mass: f64 = (0..n).filter(|&k| agg[k]).map(|k| plain.mass()[k]).sum();
    let added_mass: f64 = (0..n).map(|k| sel.mass()[k] - plain.mass()[k]).sum();
    println!(
        "r {r:.4}: {scaled} of {} aggregate particles heavier, largest factor {max:.6}, mass \
         +{:.2} %",
        agg.iter().filter(|&&a| a).count(),
        100.0 * added
    );
    assert!(r > 2.0, "ratio {r}");
    for k in 0..n {
        assert!(factors[k] >= 1.0, "particle {k}: factor {}", factors[k]);
        assert!(agg[k] || factors[k] == 1.0, "mortar particle {k} scaled");
    }
    assert!(
        rel(max, r * r) < 1e-6,
        "largest factor {max} against {}",
        r * r
    );
    assert_eq!(n_sel, scaled);
    assert!(rel(added, added_mass / agg_mass) < 1e-9, "{added}");
    // Selective: the patch's edge and ITZ-side particles have softer springs, so they need
    // less, and the whole less than every aggregate particle scaled by the largest factor.
    let min = factors
        .iter()
        .copied()
        .filter(|&f| f > 1.0)
        .fold(f64::MAX, f64::min);
    assert!(min < 0.8 * max, "factors {min} to {max}");
    assert!(added < 0.9 * (max - 1.0), "{added} against {}", max - 1.0);
    // The whole runs at the mortar particles' step: that of the mortar half, which the
    // mortar-only patch bounds from below (its aggregate half is as soft).
    assert!(
        sel.critical_dt() >= mortar_only.critical_dt() * (1.0 - 1e-8),
        "{:.6e} against {:.6e} s",
        sel.critical_dt(),
        mortar_only.critical_dt()
    );
    // Scaling off: every mass as the specimen gives it.
    assert_eq!(plain.selective_mass(), (0, 0.0));
    // The scaled patch undamped and randomly excited keeps its energy.
    let (first, last) = excited_energy(&mut sel, 10_000, 500);
    assert!(sel.bond_states().iter().all(|&b| b == 3));
    println!("energy {first:.5e} -> {last:.5e} J over 10,000 steps");
    assert!(
        rel(last, first) < 0.01,
        "energy {first:.4e} -> {last:.4e} J"
    );
}
