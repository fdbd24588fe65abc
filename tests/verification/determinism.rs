//! Thread-count independence: 1,000 loaded steps of a synthetic specimen in which bonds break
//! give bitwise-identical particle state, bond states and break events on 1 and 2 threads,
//! with deformable and rigid aggregates, with selectively scaled aggregate masses, and with
//! scattered bond strengths; and the same with every build of the contact loop and the
//! integration (the lanes builds, also fused and unfused on 1, 2 and 4 threads).
use crate::common::pipeline;
use itzdem::bench::bench_specimen;
use itzdem::config::ItzPreset;
use itzdem::engine::{BreakEvent, Engine, EngineParams, Kernel};
use itzdem::material::ContactClass;
use itzdem::specimen::{Phase, Specimen};

/// Marks the particles within 2.5 mm of a few centres as aggregates (one id each), with
/// aggregate bonds inside and ITZ-1 bonds across their boundary.
fn with_aggregates(s: &mut Specimen) {
    let (w, h) = (s.width, s.height);
    let centres = [(0.3 * w, 0.3 * h), (0.7 * w, 0.5 * h), (0.4 * w, 0.75 * h)];
    let p = &mut s.particles;
    for k in 0..p.len() {
        for (id, &(cx, cy)) in centres.iter().enumerate() {
            if (p.x[k] - cx).hypot(p.y[k] - cy) < 2.5e-3 {
                p.phase[k] = Phase::Aggregate;
                p.aggregate_id[k] = id as i32;
                p.itz_layer[k] = 0;
            }
        }
    }
    for b in 0..s.bonds.len() {
        let (i, j) = (s.bonds.i[b] as usize, s.bonds.j[b] as usize);
        let agg = [i, j].map(|k| p.phase[k] == Phase::Aggregate);
        s.bonds.class[b] = match agg {
            [true, true] => ContactClass::Aggregate,
            [false, false] => ContactClass::Mortar,
            _ => ContactClass::Itz1,
        };
    }
}

type State = (Vec<u64>, Vec<u8>, Vec<BreakEvent>);

/// How the aggregates of [`with_aggregates`] move (none without them).
#[derive(Clone, Copy, PartialEq)]
enum Aggregates {
    None,
    Rigid,
    /// Deformable, true masses, with selective mass scaling to the mortar's step.
    Selective,
}

fn run(threads: usize, agg: Aggregates, scatter: f64) -> State {
    run_with(threads, agg, scatter, Kernel::Auto)
}

fn run_with(threads: usize, agg: Aggregates, scatter: f64, kernel: Kernel) -> State {
    run_opts(threads, agg, scatter, kernel, true)
}

/// `fuse`: the integration fused into the contact pass where the step allows it (the
/// default), or always its own pass.
fn run_opts(threads: usize, agg: Aggregates, scatter: f64, kernel: Kernel, fuse: bool) -> State {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut p = pipeline();
        p.itz.preset = ItzPreset::Table2;
        p.solver.damping = 0.7;
        p.materials.mortar.tensile_strength_mpa = 0.5;
        p.materials.mortar.cohesion_mpa = 0.5;
        p.materials.mortar.strength_cov = scatter;
        let mut s = bench_specimen(9000, 3);
        if agg != Aggregates::None {
            with_aggregates(&mut s);
            p.solver.rigid_aggregates = agg == Aggregates::Rigid;
            if agg == Aggregates::Selective {
                // True aggregate masses, so the aggregate's bonds would set a smaller step.
                p.solver.aggregate_mass_scaling = 1.0;
                p.solver.selective_mass_scaling = true;
            }
        }
        let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
        e.set_kernel(kernel);
        e.set_fuse(fuse);
        assert_eq!(e.selective_mass().0 > 0, agg == Aggregates::Selective);
        e.install_platens();
        e.set_platen_velocity(2.0);
        let mut events = Vec::new();
        for _ in 0..1000 {
            e.step().unwrap();
            e.drain_breaks(&mut events);
        }
        let mut bits = Vec::new();
        for v in [e.x(), e.y(), e.rotation(), e.vx(), e.vy(), e.omega()] {
            bits.extend(v.iter().map(|f| f.to_bits()));
        }
        let (fb, ft) = e.platen_forces();
        bits.extend([fb.to_bits(), ft.to_bits(), e.kinetic_energy().to_bits()]);
        // A sum in parallel over the contacts, which the adaptive rate reads.
        bits.push(e.unbalanced_force_ratio().to_bits());
        (bits, e.bond_states().to_vec(), events)
    })
}

/// Runs 1 and 2 threads and asserts that bonds broke and that state, bond states and break
/// events are bitwise identical; returns the one-thread break events.
fn assert_thread_count_independent(agg: Aggregates, scatter: f64) -> Vec<BreakEvent> {
    let a = run(1, agg, scatter);
    let b = run(2, agg, scatter);
    assert!(a.2.len() > 10, "bonds must break: {} breaks", a.2.len());
    assert!(a.0 == b.0, "particle state differs");
    assert_eq!(a.1, b.1, "bond states differ");
    assert_eq!(a.2, b.2, "break events differ");
    a.2
}

#[test]
fn one_and_two_threads_are_bitwise_identical() {
    assert_thread_count_independent(Aggregates::None, 0.0);
}

#[test]
fn one_and_two_threads_are_bitwise_identical_with_rigid_aggregates() {
    assert_thread_count_independent(Aggregates::Rigid, 0.0);
}

#[test]
fn one_and_two_threads_are_bitwise_identical_with_selective_mass_scaling() {
    let events = assert_thread_count_independent(Aggregates::Selective, 0.0);
    assert!(events.iter().any(|e| e.class == ContactClass::Itz1));
}

#[test]
fn one_and_two_threads_are_bitwise_identical_with_strength_scatter() {
    let scattered = assert_thread_count_independent(Aggregates::None, 0.3);
    // The scatter changes which bonds break.
    assert_ne!(scattered, run(1, Aggregates::None, 0.0).2);
}

#[test]
fn every_build_is_bitwise_identical() {
    // Every build against the portable scalar loop. On a CPU without AVX2 (or AVX-512) those
    // builds run as the next narrower one of their kind; the resolved names say which ran.
    let portable = run_with(2, Aggregates::None, 0.3, Kernel::ScalarPortable);
    assert!(
        portable.2.len() > 10,
        "bonds must break: {} breaks",
        portable.2.len()
    );
    for kernel in Kernel::ALL {
        println!("{kernel} runs the {} build", kernel.resolved());
        let other = run_with(2, Aggregates::None, 0.3, kernel);
        assert!(other.0 == portable.0, "{kernel}: particle state differs");
        assert_eq!(other.1, portable.1, "{kernel}: bond states differ");
        assert_eq!(other.2, portable.2, "{kernel}: break events differ");
    }
}

/// The lanes builds this CPU runs as named (`lanes-portable` everywhere, `lanes-avx2` and
/// `lanes-avx512` where the CPU has them).
fn lanes_builds() -> Vec<Kernel> {
    let v: Vec<Kernel> = [
        Kernel::LanesAvx512,
        Kernel::LanesAvx2,
        Kernel::LanesPortable,
    ]
    .into_iter()
    .filter(|k| k.runs_here())
    .collect();
    println!("lanes builds run here: {v:?}");
    v
}

#[test]
fn lanes_loops_match_the_portable_build_without_scatter_and_with_rigid_aggregates() {
    // Every lanes build's contact loop against the portable scalar loop: uniform strengths
    // (no per-bond factor read), rigid aggregates (their bodies' contacts go through the same
    // loop) and selectively scaled masses.
    println!("Kernel::Auto runs the {} build", Kernel::Auto.resolved());
    for agg in [Aggregates::None, Aggregates::Rigid, Aggregates::Selective] {
        let portable = run_with(2, agg, 0.0, Kernel::ScalarPortable);
        assert!(
            portable.2.len() > 10,
            "bonds must break: {}",
            portable.2.len()
        );
        for kernel in lanes_builds() {
            let lanes = run_with(2, agg, 0.0, kernel);
            assert!(lanes.0 == portable.0, "{kernel}: particle state differs");
            assert_eq!(lanes.1, portable.1, "{kernel}: bond states differ");
            assert_eq!(lanes.2, portable.2, "{kernel}: break events differ");
        }
    }
}

#[test]
fn the_fused_pass_matches_the_separate_integration_on_any_thread_count() {
    // Each chunk's particles advanced right after its contacts, those that an earlier chunk
    // reads once it is done (4 threads on the specimen's 5 chunks make the schedule vary
    // most), against the integration as its own pass, in the default build, every lanes
    // build and the portable scalar loop. The break events' positions are taken before the
    // chunk's particles move.
    let mut kernels = vec![Kernel::Auto, Kernel::ScalarPortable];
    kernels.extend(lanes_builds());
    let mut reference = None;
    for kernel in kernels {
        let separate = run_opts(1, Aggregates::None, 0.3, kernel, false);
        assert!(
            separate.2.len() > 10,
            "bonds must break: {}",
            separate.2.len()
        );
        for threads in [1, 2, 4] {
            let fused = run_opts(threads, Aggregates::None, 0.3, kernel, true);
            assert!(
                fused.0 == separate.0,
                "{kernel}, {threads} threads: state differs"
            );
            assert_eq!(
                fused.1, separate.1,
                "{kernel}, {threads} threads: bond states"
            );
            assert_eq!(
                fused.2, separate.2,
                "{kernel}, {threads} threads: break events"
            );
        }
        let reference = reference.get_or_insert_with(|| separate.clone());
        assert!(separate == *reference, "{kernel}: differs from auto");
    }
}
