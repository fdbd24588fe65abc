//! The failure index of `analysis::failure` is the engine's own break test: a bond whose
//! index reaches 1 breaks in that step, and not before.
//!
//! Two bonded disks with a scattered strength factor are driven kinematically (fixed
//! velocities) past their strength twice: tension with bending (a tensile break) and shear
//! with a little opening (a shear break). A twin engine with strengths 1e6 times higher moves
//! identically and never breaks, so its bond forces at every step are the ones the real bond
//! was tested with. The index of those forces (the real strengths) must stay below 1 up to
//! the step before the break and reach 1 in the step the real bond breaks, for every contact
//! kernel that runs here. The index the analysis computes from the f32 `/bonds` frame agrees
//! with the f64 one within 1e-6.
use crate::common::{mortar, pair, pipeline};
use itzdem::analysis::failure::BondModel;
use itzdem::engine::{BreakEvent, Engine, EngineParams, FailureMode, Kernel};
use itzdem::material::class_properties;

const R: f64 = 0.2e-3;

/// The `/bonds` frame the recorder would write of `e`.
fn frame(e: &mut Engine) -> itzdem::proto::BondFrame {
    let n = e.bond_states().len();
    let (mut fnv, mut fsv, mut mv) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    e.bond_forces(&mut fnv, &mut fsv, &mut mv);
    itzdem::proto::BondFrame {
        state: e.bond_states().to_vec(),
        normal_force: fnv,
        shear_force: fsv,
        moment: mv,
        ..Default::default()
    }
}

/// Drives the pair with velocities `v` (per step: particle 0, particle 1) until it breaks;
/// returns the break and the step it happened in, checking the index on the way.
fn drive(kernel: Kernel, v: [(f64, f64, f64); 2], max: usize) -> (BreakEvent, usize) {
    let mut p = pipeline();
    p.materials.mortar.strength_cov = 0.3;
    let spec = pair(R, R, 0.0);
    let model = BondModel::new(
        &p,
        &itzdem::specimen::io::to_proto(&spec, &class_properties(&p)),
    )
    .unwrap();
    let mut strong = p.clone();
    strong.materials.mortar.tensile_strength_mpa *= 1e6;
    strong.materials.mortar.cohesion_mpa *= 1e6;
    let mut e = Engine::new(&spec, &EngineParams::from_pipeline(&p)).unwrap();
    let mut twin = Engine::new(&spec, &EngineParams::from_pipeline(&strong)).unwrap();
    e.set_kernel(kernel);
    twin.set_kernel(kernel);
    assert_eq!(e.dt(), twin.dt(), "strengths do not change the time step");
    let mut events = Vec::new();
    for step in 0..max {
        for eng in [&mut e, &mut twin] {
            for (k, (vx, vy, w)) in v.iter().enumerate() {
                eng.fix_velocity(k, *vx, *vy, *w);
            }
            eng.step().unwrap();
        }
        e.drain_breaks(&mut events);
        let index = model.index(0, &twin.bond_force(0));
        if let Some(ev) = events.first() {
            assert!(
                index >= 1.0,
                "{kernel:?}: broke at step {step} with index {index}"
            );
            return (ev.clone(), step);
        }
        assert!(
            index < 1.0,
            "{kernel:?}: intact at step {step} with index {index}"
        );
        assert_eq!(e.bond_force(0), twin.bond_force(0), "twins move alike");
        let from_frame = model.frame_indices(&frame(&mut e)).unwrap();
        let rec = from_frame.iter().flatten().copied().next().unwrap();
        assert!(
            (rec - index).abs() <= 1e-6 * index.max(1e-3),
            "frame {rec} vs {index}"
        );
    }
    panic!("{kernel:?}: no break within {max} steps");
}

#[test]
fn a_bond_breaks_in_the_step_its_failure_index_reaches_one() {
    let p = pipeline();
    let m = mortar(&p);
    let dt = Engine::new(&pair(R, R, 0.0), &EngineParams::from_pipeline(&p))
        .unwrap()
        .dt();
    // Opening and bending rates that each give about half sigma_c in 1,000 steps.
    let kn = m.bond_modulus / (2.0 * R);
    let open = 0.5 * m.tensile_strength / kn / 1000.0 / dt;
    let inertia = 2.0 / 3.0 * R * R * R;
    let bend = 0.5 * m.tensile_strength * inertia / R / (kn * inertia) / 1000.0 / dt / 2.0;
    // Shear reaching the cohesion in about 700 steps, with a tenth of the opening.
    let ks = kn / m.bond_stiffness_ratio;
    let slide = m.cohesion / ks / 700.0 / dt;
    let kernels = [
        Kernel::Auto,
        Kernel::LanesAvx2,
        Kernel::LanesPortable,
        Kernel::ScalarAvx2,
        Kernel::ScalarPortable,
    ];
    for k in kernels.into_iter().filter(|k| k.runs_here()) {
        let (ev, step) = drive(
            k,
            [(-0.5 * open, 0.0, -bend), (0.5 * open, 0.0, bend)],
            5000,
        );
        assert_eq!(ev.mode, FailureMode::Tensile, "{k:?}");
        assert!(
            (300..3000).contains(&step),
            "{k:?}: tensile break at step {step}"
        );
        let (ev, step) = drive(
            k,
            [
                (-0.05 * open, -0.5 * slide, 0.0),
                (0.05 * open, 0.5 * slide, 0.0),
            ],
            5000,
        );
        assert_eq!(ev.mode, FailureMode::Shear, "{k:?}");
        assert!(
            (300..3000).contains(&step),
            "{k:?}: shear break at step {step}"
        );
    }
}
