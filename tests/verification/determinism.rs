//! Thread-count independence: 1,000 loaded steps of a synthetic specimen in which bonds break
//! give bitwise-identical particle state, bond states and break events on 1 and 2 threads.
use crate::common::pipeline;
use itzdem::config::ItzPreset;
use itzdem::engine::{BreakEvent, Engine, bench::bench_specimen};

fn run(threads: usize) -> (Vec<u64>, Vec<u8>, Vec<BreakEvent>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut p = pipeline();
        p.itz.preset = ItzPreset::Table2;
        p.loading.damping = 0.7;
        p.materials.mortar.tensile_strength_mpa = 0.5;
        p.materials.mortar.cohesion_mpa = 0.5;
        let s = bench_specimen(9000, 3);
        let mut e = Engine::new(&s, &p).unwrap();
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
        (bits, e.bond_states().to_vec(), events)
    })
}

#[test]
fn one_and_two_threads_are_bitwise_identical() {
    let a = run(1);
    let b = run(2);
    assert!(a.2.len() > 10, "bonds must break: {} breaks", a.2.len());
    assert!(a.0 == b.0, "particle state differs");
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
}
