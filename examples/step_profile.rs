//! Reproducible step cost and result identity, for profiling on a busy machine:
//! `cargo run --release --example step_profile -- N S` builds the paper specimen scaled to ~N
//! particles, takes 20 warm-up and then S loaded steps, and prints a hash of the final state.
//! Instructions per step under load: run it under `valgrind --tool=callgrind` with S = 0 and
//! S = 40 and divide the difference of the totals by 40. Equal hashes = bit-identical results.
use itzdem::bench::paper_specimen;
use itzdem::engine::{Engine, EngineParams};
use std::hash::Hasher;
#[inline(never)]
fn timed(e: &mut Engine, s: usize) {
    for _ in 0..s {
        e.step().unwrap();
    }
}
fn main() {
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect();
    let (s, lp) = paper_specimen(Some(a[0])).unwrap();
    let p = &lp.pipeline;
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(p)).unwrap();
    e.install_platens();
    e.set_platen_velocity(p.experiment.platen_velocity_m_s);
    for _ in 0..20 {
        e.step().unwrap();
    }
    timed(&mut e, a[1]);
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for v in [e.x(), e.y(), e.rotation(), e.vx(), e.vy(), e.omega()] {
        for f in v {
            h.write_u64(f.to_bits());
        }
    }
    for f in e.bond_states() {
        h.write_u8(*f);
    }
    let (fx, _, _) = e.forces();
    println!(
        "{} particles {} contacts state hash {:016x} fx[0] {:e} ubr {:e}",
        e.num_particles(),
        e.num_contacts(),
        h.finish(),
        fx[0],
        e.unbalanced_force_ratio()
    );
}
