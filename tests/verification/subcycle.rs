//! Subcycled aggregates (`loading.subcycle_aggregates`: the aggregate particles take substeps
//! of their own stable time step within each step of the mortar's).
//!
//! * Bond law through the substeps: aggregate disks A0-A1 (aggregate bond) and a mortar disk
//!   M2 bonded to A1 (ITZ-1 bond), A0 and A1 held, M2 pulled at constant v. The ITZ-1 bond
//!   elongates at v whether it is computed in a step's first pass or in a substep (against M2
//!   on its straight path), so it breaks in tension at `F = sigma_c 2 R t` (within 0.5 %) at
//!   the time `F / (k_n A v)` (within one substep, with the half-step offset of the leapfrog).
//!   A substep that counted the whole step's displacement, or a contact computed only once per
//!   step, would break it about m times too early or too late.
//! * Undamped dynamics: a randomly excited two-phase hexagonal patch (one half aggregate, 10x
//!   stiffer bonds) keeps its energy: the mean of `KE + U` over the last 500 of 10,000 steps
//!   within 1 % of that over the first 500, at a step 2.5x the faithful one and 3 substeps.
//!   With the aggregate particles 4x heavier (`loading.aggregate_mass_scaling`) their stable
//!   step doubles, so the same step takes ceil(r / 2) = 2 substeps instead of 3, with the
//!   energy kept as well.
//! * Selective mass scaling (`loading.selective_mass_substeps = 2`) on that patch: only
//!   aggregate particles get heavier, the stiffest by exactly `(r / 2)^2` (r the ratio of the
//!   mortar's estimate to the aggregate's, within 1e-6), the softer ones (patch edge, ITZ
//!   side) less, none at N = 3 (r < 3); 3 substeps become 2 of the same step, the energy is
//!   kept within 1 % over 10,000 undamped steps; at N = 1 without the subcycling the whole runs
//!   at the mortar's step (within 1e-8).
//! * Particle numbering (`particles.order`): the tiny specimen (enlarged) numbered along one Hilbert curve
//!   and with the aggregate particles first gives the same undamped subcycled run, within
//!   rounding (platen forces within 1e-8 relative, positions within 1e-13 m, over 4,000 steps);
//!   the second visits one block of chunks per substep.
//! * Affine cores in a subcycled shell (`loading.aggregate_shell_layers`): on a hex patch
//!   whose left columns are one aggregate, the shell is exactly the aggregate particles within
//!   the given number of bond hops of the mortar (column c of 24 is hop 24 - c); a core too
//!   small for the mortar's step stays deformable, and the run is then the subcycled one bit
//!   for bit; the undamped, randomly excited patch with a core keeps its energy within 1 % over
//!   10,000 steps at the subcycled step; a saved state restores and runs on bit for bit.
//! * Thread-count independence: `determinism.rs`; checkpoints: `src/engine/checkpoint.rs`.
use crate::common::{excite_randomly, hex_patch, mortar, pipeline, rel, specimen};
use itzdem::engine::{Engine, FailureMode};
use itzdem::material::ContactClass;
use itzdem::specimen::{Phase, Specimen};

const R: f64 = 0.2e-3;

/// Marks particle `k` of `s` as a member of aggregate 0.
fn make_aggregate(s: &mut Specimen, k: usize) {
    s.particles.phase[k] = Phase::Aggregate;
    s.particles.itz_layer[k] = 0;
    s.particles.aggregate_id[k] = 0;
}

/// Bond classes from the phases: aggregate inside, ITZ-1 across, mortar elsewhere.
fn classify(s: &mut Specimen) {
    for b in 0..s.bonds.len() {
        let agg =
            [s.bonds.i[b], s.bonds.j[b]].map(|k| s.particles.phase[k as usize] == Phase::Aggregate);
        s.bonds.class[b] = match agg {
            [true, true] => ContactClass::Aggregate,
            [false, false] => ContactClass::Mortar,
            _ => ContactClass::Itz1,
        };
    }
}

#[test]
fn itz_bond_breaks_at_the_predicted_force_and_time_through_the_substeps() {
    let mut p = pipeline();
    p.loading.subcycle_aggregates = true;
    p.loading.aggregate_mass_scaling = 1.0;
    let m = mortar(&p); // ITZ preset `none`: the ITZ-1 bond has the mortar's properties
    let mut s = specimen(
        &[(0.0, 0.0), (2.0 * R, 0.0), (4.0 * R, 0.0)],
        &[R, R, R],
        &[(0, 1), (1, 2)],
    );
    make_aggregate(&mut s, 0);
    make_aggregate(&mut s, 1);
    classify(&mut s);
    let mut e = Engine::new(&s, &p).unwrap();
    let substeps = e.substeps();
    assert!(substeps >= 3, "{substeps} substeps");
    let sub_dt = e.dt() / substeps as f64;
    let area = 2.0 * R;
    let f_t = m.tensile_strength * area;
    let kn_a = m.bond_modulus / (2.0 * R) * area;
    let stretch = f_t / kn_a; // elongation at the break
    // About 2,000 substeps to the break.
    let v = stretch / (2000.0 * sub_dt);
    e.fix_velocity(0, 0.0, 0.0, 0.0);
    e.fix_velocity(1, 0.0, 0.0, 0.0);
    e.fix_velocity(2, v, 0.0, 0.0);
    let mut events = Vec::new();
    let mut before = e.bond_force(1);
    for _ in 0..10_000 {
        e.step().unwrap();
        e.drain_breaks(&mut events);
        if !events.is_empty() {
            break;
        }
        before = e.bond_force(1);
    }
    let ev = events.first().expect("the ITZ-1 bond breaks");
    assert_eq!(ev.bond, 1);
    assert_eq!(ev.class, ContactClass::Itz1);
    assert_eq!(ev.mode, FailureMode::Tensile);
    assert!(
        rel(ev.sigma, m.tensile_strength) < 5e-3,
        "sigma {}",
        ev.sigma
    );
    // The last force seen at a step's end, at most one step before the break.
    assert!(
        -before.fn_ < f_t && rel(-before.fn_, f_t) < 5e-3 * substeps as f64,
        "force before the break {} against {f_t}",
        -before.fn_
    );
    // A contact computed at time tau has taken the increments up to tau + dt_sub (the
    // half-step velocities of the leapfrog): it breaks at the first substep with
    // v (tau + dt_sub) >= F / (k_n A).
    let expected = stretch / v - sub_dt;
    println!(
        "{substeps} substeps; break at {:.6e} s against {expected:.6e} s (substep {sub_dt:.3e} \
         s), sigma {:.6e} against {:.6e} Pa",
        ev.time, ev.sigma, m.tensile_strength
    );
    assert!(
        (ev.time - expected).abs() <= 1.0001 * sub_dt,
        "break at {:.6e} s, expected {expected:.6e} s (substep {sub_dt:.3e} s)",
        ev.time
    );
    // Not at a step boundary only: the substeps' times are reported.
    assert!(e.bond_states()[0] == 3, "the aggregate bond holds");
}

/// Mean of `KE + U` over the first and the last `window` of `steps` steps of a randomly
/// excited, undamped two-phase hex patch at time-step safety `safety`, with or without the
/// subcycling; also the engine's step and substeps.
fn two_phase_energy(subcycle: bool, safety: f64, steps: usize) -> (f64, f64, f64, u32) {
    two_phase_energy_scaled(subcycle, safety, 1.0, steps)
}

/// [`two_phase_energy`] with the aggregate particles' mass scaled by `mass_factor`.
fn two_phase_energy_scaled(
    subcycle: bool,
    safety: f64,
    mass_factor: f64,
    steps: usize,
) -> (f64, f64, f64, u32) {
    let mut p = pipeline();
    p.loading.timestep_safety = safety;
    p.loading.subcycle_aggregates = subcycle;
    p.loading.aggregate_mass_scaling = mass_factor;
    let (_, mut e) = two_phase_patch(&p);
    let (first, last) = excited_energy(&mut e, steps, 500);
    assert!(e.bond_states().iter().all(|&b| b == 3));
    (first, last, e.dt(), e.substeps())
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
fn undamped_two_phase_patch_keeps_its_energy_when_subcycled() {
    let (first, last, dt, substeps) = two_phase_energy(true, 0.8, 10_000);
    let (f0, l0, dt0, one) = two_phase_energy(false, 0.8, 10_000);
    println!(
        "subcycled: step {dt:.3e} s, {substeps} substeps, energy {first:.5e} -> {last:.5e} J; \
         faithful: step {dt0:.3e} s, {f0:.5e} -> {l0:.5e} J"
    );
    assert_eq!(one, 1);
    assert_eq!(substeps, 3, "substeps");
    assert!(dt > 2.5 * dt0, "step {dt:.3e} against {dt0:.3e} s");
    assert!(
        rel(last, first) < 0.01,
        "energy {first:.4e} -> {last:.4e} J"
    );
    // The faithful scheme for scale (same measure, same start).
    assert!(rel(l0, f0) < 0.01, "faithful energy {f0:.4e} -> {l0:.4e} J");
    assert!(rel(first, f0) < 0.02, "{first:.4e} against {f0:.4e} J");
}

#[test]
fn heavier_aggregate_particles_take_fewer_substeps_of_the_same_step() {
    // The aggregate's stable step grows with the square root of its mass, the mortar's (the
    // step) not at all: 3 substeps (a ratio r in (2, 3]) become ceil(r / 2) = 2 at 4x the
    // mass (2.1x is enough for the paper's specimen: data-samples/levers-sub2/).
    let (first, last, dt, substeps) = two_phase_energy_scaled(true, 0.8, 4.0, 10_000);
    let mut p = pipeline();
    p.loading.timestep_safety = 0.8;
    p.loading.subcycle_aggregates = true;
    p.loading.aggregate_mass_scaling = 1.0;
    let (_, plain) = two_phase_patch(&p);
    let (dt1, three) = (plain.dt(), plain.substeps());
    println!(
        "4x aggregate mass: step {dt:.3e} s, {substeps} substeps, energy {first:.5e} -> \
         {last:.5e} J; 1x: step {dt1:.3e} s, {three} substeps"
    );
    assert_eq!((three, substeps), (3, 2), "substeps");
    assert_eq!(dt, dt1, "the step is the mortar's");
    assert!(
        rel(last, first) < 0.01,
        "energy {first:.4e} -> {last:.4e} J"
    );
}

/// A 10 x 10 hex patch whose left half is one aggregate (aggregate bonds inside, ITZ-1
/// across, mortar elsewhere), and its engine under `p`.
fn two_phase_patch(p: &itzdem::config::Pipeline) -> (Specimen, Engine) {
    let (cols, rows) = (10, 10);
    let mut s = hex_patch(cols, rows, R, 2.0 * R * (1.0 + 1e-3));
    for k in 0..s.particles.len() {
        if k % cols < cols / 2 {
            make_aggregate(&mut s, k);
        }
    }
    classify(&mut s);
    let e = Engine::new(&s, p).unwrap();
    (s, e)
}

#[test]
fn selective_mass_scaling_makes_only_the_stiff_aggregate_particles_heavier_just_enough() {
    let mut p = pipeline();
    p.loading.subcycle_aggregates = true;
    p.loading.aggregate_mass_scaling = 1.0;
    let (s, plain) = two_phase_patch(&p);
    p.loading.selective_mass_substeps = 2;
    let (_, mut sel) = two_phase_patch(&p);
    // The ratio r of the mortar's estimate to the aggregate's: the plain engine without the
    // subcycling runs at the aggregate's.
    let mut q = p.clone();
    q.loading.subcycle_aggregates = false;
    q.loading.selective_mass_substeps = 0;
    let (_, unsub) = two_phase_patch(&q);
    let r = plain.critical_dt() / unsub.critical_dt();
    let factors: Vec<f64> = (0..s.particles.len())
        .map(|k| sel.mass()[k] / plain.mass()[k])
        .collect();
    let agg: Vec<bool> = (0..s.particles.len())
        .map(|k| s.particles.phase[k] == Phase::Aggregate)
        .collect();
    let scaled = factors.iter().filter(|&&f| f > 1.0).count();
    let max = factors.iter().copied().fold(0.0, f64::max);
    let (n_sel, added) = sel.selective_mass();
    let agg_mass: f64 = (0..agg.len())
        .filter(|&k| agg[k])
        .map(|k| plain.mass()[k])
        .sum();
    let added_mass: f64 = (0..agg.len())
        .map(|k| sel.mass()[k] - plain.mass()[k])
        .sum();
    println!(
        "r {r:.4}: {} -> {} substeps, {scaled} of {} aggregate particles heavier, largest \
         factor {max:.6} against (r / 2)^2 = {:.6}, mass +{:.2} %",
        plain.substeps(),
        sel.substeps(),
        agg.iter().filter(|&&a| a).count(),
        (r / 2.0).powi(2),
        100.0 * added
    );
    assert!(r > 2.0 && r <= 3.0, "ratio {r}");
    assert_eq!((plain.substeps(), sel.substeps()), (3, 2), "substeps");
    assert_eq!(sel.dt(), plain.dt(), "the step is the mortar's");
    // Only aggregate particles get heavier, none lighter; the stiffest just enough.
    for k in 0..agg.len() {
        assert!(factors[k] >= 1.0, "particle {k}: factor {}", factors[k]);
        assert!(agg[k] || factors[k] == 1.0, "mortar particle {k} scaled");
    }
    assert!(
        rel(max, (r / 2.0).powi(2)) < 1e-6,
        "largest factor {max} against {}",
        (r / 2.0).powi(2)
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
    assert!(added < 0.8 * (max - 1.0), "{added} against {}", max - 1.0);
    // At 3 substeps (r <= 3) nothing needs scaling.
    p.loading.selective_mass_substeps = 3;
    let (_, three) = two_phase_patch(&p);
    assert_eq!(three.selective_mass(), (0, 0.0));
    assert_eq!(three.mass(), plain.mass());
    assert_eq!(three.substeps(), 3);
    // N = 1 without the subcycling: the whole runs at the mortar's step.
    q.loading.selective_mass_substeps = 1;
    let (_, one) = two_phase_patch(&q);
    assert_eq!(one.substeps(), 1);
    assert!(
        rel(one.critical_dt(), plain.critical_dt()) < 1e-8,
        "{:.6e} against {:.6e} s",
        one.critical_dt(),
        plain.critical_dt()
    );
    // The scaled, subcycled patch undamped and randomly excited keeps its energy.
    let (first, last) = excited_energy(&mut sel, 10_000, 500);
    assert!(sel.bond_states().iter().all(|&b| b == 3));
    println!("energy {first:.5e} -> {last:.5e} J over 10,000 steps");
    assert!(
        rel(last, first) < 0.01,
        "energy {first:.4e} -> {last:.4e} J"
    );
}

/// What [`tiny_subcycled_run`] gives.
struct TinyRun {
    /// Bottom and top platen force every 50 steps.
    forces: Vec<(f64, f64)>,
    breaks: usize,
    specimen: Specimen,
    x: Vec<f64>,
    y: Vec<f64>,
}

/// The tiny pipeline's specimen in the given particle order, subcycled and undamped, loaded
/// for `steps`: the platen forces every 50 steps, the break count, the specimen and the final
/// positions.
fn tiny_subcycled_run(order: itzdem::config::ParticleOrder, steps: usize) -> TinyRun {
    // Widened to about 10,000 particles, so that a substep visits some chunks (of 2,048
    // particles) and not others, and with the aggregate first, one chunk of aggregate only.
    let text = include_str!("../../pipelines/tiny.toml")
        .replace("width_mm = 30.0", "width_mm = 90.0")
        .replace("height_mm = 60.0", "height_mm = 120.0");
    let mut lp =
        itzdem::config::LoadedPipeline::from_text(&text, "<tiny.toml, 90 x 120 mm>").unwrap();
    lp.pipeline.particles.order = order;
    lp.pipeline.loading.aggregate_mass_scaling = 1.0;
    lp.pipeline.loading.subcycle_aggregates = true;
    lp.pipeline.loading.damping = 0.0;
    let (s, _) = itzdem::specimen::build(&lp).unwrap();
    let mut e = Engine::new(&s, &lp.pipeline).unwrap();
    assert_eq!(e.substeps(), 3);
    let aggregate = s
        .particles
        .phase
        .iter()
        .filter(|&&p| p == Phase::Aggregate)
        .count();
    assert!(
        aggregate > 2048 && s.particles.len() > 4 * 2048,
        "{aggregate} aggregate particles of {}",
        s.particles.len()
    );
    e.install_platens();
    e.set_platen_velocity(0.05);
    let (mut forces, mut events) = (Vec::new(), Vec::new());
    for k in 1..=steps {
        e.step().unwrap();
        e.drain_breaks(&mut events);
        if k % 50 == 0 {
            forces.push(e.platen_forces());
        }
    }
    TinyRun {
        forces,
        breaks: events.len(),
        x: e.x().to_vec(),
        y: e.y().to_vec(),
        specimen: s,
    }
}

#[test]
fn numbering_the_aggregate_first_keeps_the_subcycled_run() {
    use itzdem::config::ParticleOrder;
    let steps = 4000;
    let TinyRun {
        forces: fh,
        breaks: bh,
        specimen: sh,
        x: xh,
        y: yh,
    } = tiny_subcycled_run(ParticleOrder::Hilbert, steps);
    let TinyRun {
        forces: fa,
        breaks: ba,
        x: xa,
        y: ya,
        ..
    } = tiny_subcycled_run(ParticleOrder::AggregatesFirst, steps);
    // Undamped: the local damping's sign(v) flips on rounding-size velocities, so with it any
    // two summation orders part within a few hundred steps (as any two builds would); without
    // it the run is smooth and the rounding differences stay at rounding size. Loaded into
    // the elastic range, before the first crack.
    let (_, top) = *fh.last().unwrap();
    let stress = top.abs() / sh.width;
    println!(
        "platen stress {:.3} MPa after {steps} steps, breaks {bh} / {ba}",
        stress * 1e-6
    );
    assert!(stress > 1e6, "stress {stress} Pa: not loaded");
    assert_eq!(bh, ba);
    let worst = fh
        .iter()
        .zip(&fa)
        .map(|(h, a)| rel(h.0, a.0).max(rel(h.1, a.1)))
        .fold(0.0, f64::max);
    println!("largest relative platen-force difference {worst:.2e}");
    assert!(worst < 1e-8, "platen forces differ by {worst:.2e}");
    // Particle k of the Hilbert order is particle `new` of the other one.
    let p = &sh.particles;
    let n = p.len();
    let perm: Vec<usize> = (0..n)
        .filter(|&k| p.phase[k] == Phase::Aggregate)
        .chain((0..n).filter(|&k| p.phase[k] != Phase::Aggregate))
        .collect();
    let moved = perm
        .iter()
        .enumerate()
        .map(|(new, &old)| (xh[old] - xa[new]).abs().max((yh[old] - ya[new]).abs()))
        .fold(0.0, f64::max);
    println!("largest position difference {moved:.2e} m");
    assert!(moved < 1e-13, "positions differ by {moved:.2e} m");
}

/// A `cols` x `rows` hex patch whose columns below `agg_cols` are one aggregate (aggregate
/// bonds inside, ITZ-1 across), the rest mortar; undamped, true masses, and with affine cores
/// in a subcycled shell of `shell` bond hops when `shell` > 0 (else plainly subcycled).
fn patch_with_core(cols: usize, rows: usize, agg_cols: usize, shell: u32) -> Engine {
    patch_and_engine(cols, rows, agg_cols, shell).1
}

/// The pipeline of [`patch_with_core`].
fn core_pipeline(shell: u32) -> itzdem::config::Pipeline {
    let mut p = pipeline();
    p.loading.damping = 0.0;
    p.loading.timestep_safety = 0.8;
    p.loading.subcycle_aggregates = true;
    p.loading.aggregate_mass_scaling = 1.0;
    p.loading.affine_aggregates = shell > 0;
    p.loading.aggregate_shell_layers = shell;
    p
}

/// [`patch_with_core`] and its specimen.
fn patch_and_engine(cols: usize, rows: usize, agg_cols: usize, shell: u32) -> (Specimen, Engine) {
    let p = core_pipeline(shell);
    let mut s = hex_patch(cols, rows, R, 2.0 * R * (1.0 + 1e-3));
    for k in 0..s.particles.len() {
        if k % cols < agg_cols {
            make_aggregate(&mut s, k);
        }
    }
    classify(&mut s);
    let e = Engine::new(&s, &p).unwrap();
    (s, e)
}

#[test]
fn the_shell_is_the_aggregate_particles_within_its_hops_of_the_mortar() {
    let (cols, rows, agg) = (32, 12, 24);
    for shell in [1, 2, 4] {
        let (s, e) = patch_and_engine(cols, rows, agg, shell);
        assert_eq!(e.num_rigid_bodies(), 1, "shell {shell}: one core");
        assert!(
            e.substeps() >= 3,
            "shell {shell}: {} substeps",
            e.substeps()
        );
        // The contacts are the bonds (the next neighbours lie beyond the skin); a substep
        // computes those with a free aggregate particle in them, not the core's own.
        let free_aggregate = |k: u32| {
            let k = k as usize;
            s.particles.phase[k] == Phase::Aggregate && e.aggregate_body(k).is_none()
        };
        let subcycled = (0..s.bonds.len())
            .filter(|&b| free_aggregate(s.bonds.i[b]) || free_aggregate(s.bonds.j[b]))
            .count();
        assert_eq!(e.num_contacts(), s.bonds.len());
        assert_eq!(
            e.contact_updates_per_step(),
            s.bonds.len() + (e.substeps() as usize - 1) * subcycled,
            "shell {shell}"
        );
        for k in 0..e.num_particles() {
            // Column agg - 1 is bonded to the mortar (hop 1); each column further in adds one.
            let col = k % cols;
            let core = col < agg && agg - col > shell as usize;
            assert_eq!(
                e.aggregate_body(k).is_some(),
                core,
                "shell {shell}: particle {k} in column {col}"
            );
        }
    }
}

#[test]
fn a_core_too_stiff_for_the_mortar_step_stays_deformable() {
    // Two columns of core against the shell's stiff bonds: stable only below the mortar's
    // step, so there is no body, and the run is the plainly subcycled one.
    let mut a = patch_with_core(24, 12, 4, 2);
    let mut b = patch_with_core(24, 12, 4, 0);
    assert_eq!(a.num_rigid_bodies(), 0);
    assert_eq!((a.dt(), a.substeps()), (b.dt(), b.substeps()));
    excite_randomly(&mut a);
    excite_randomly(&mut b);
    for _ in 0..500 {
        a.step().unwrap();
        b.step().unwrap();
    }
    let bits = |e: &Engine| {
        [e.x(), e.y(), e.vx(), e.vy(), e.omega()]
            .iter()
            .flat_map(|v| v.iter().map(|f| f.to_bits()))
            .collect::<Vec<_>>()
    };
    assert!(bits(&a) == bits(&b), "not the subcycled run");
}

#[test]
fn undamped_patch_with_an_affine_core_keeps_its_energy_when_subcycled() {
    let mut e = patch_with_core(24, 12, 16, 2);
    let plain = patch_with_core(24, 12, 16, 0);
    assert_eq!(e.num_rigid_bodies(), 1);
    assert_eq!(e.substeps(), plain.substeps());
    assert!(
        e.dt() >= plain.dt(),
        "step {} against {}",
        e.dt(),
        plain.dt()
    );
    let (first, last) = excited_energy(&mut e, 10_000, 500);
    println!(
        "affine core, subcycled shell: step {:.3e} s, {} substeps, energy {first:.5e} -> \
         {last:.5e} J",
        e.dt(),
        e.substeps()
    );
    assert!(e.bond_states().iter().all(|&b| b == 3));
    assert!(
        rel(last, first) < 0.01,
        "energy {first:.4e} -> {last:.4e} J"
    );
}

#[test]
fn a_restored_patch_with_an_affine_core_runs_on_bit_for_bit() {
    let (s, mut a) = patch_and_engine(24, 12, 16, 2);
    let p = core_pipeline(2);
    excite_randomly(&mut a);
    for _ in 0..300 {
        a.step().unwrap();
    }
    let state = a.save_state();
    assert_eq!(state.body_exx.len(), 1);
    assert!(state.body_exx.iter().any(|&e| e != 0.0), "the core strains");
    let mut b = Engine::restore(&s, &p, &state).unwrap();
    assert_eq!((b.num_rigid_bodies(), b.substeps()), (1, a.substeps()));
    for _ in 0..500 {
        a.step().unwrap();
        b.step().unwrap();
    }
    assert_eq!(a.save_state(), b.save_state());
}
