//! Verification of the contact law and the solver against closed forms. Each module states its
//! formula and tolerance at the top. Numeric tests are small (a few hundred particles at most)
//! so the suite stays fast; run them with `cargo test --release --test verification`.
#[path = "../common/builders.rs"]
mod common;

mod bond_failure;
mod brazilian;
mod checkpoint;
mod contacts;
mod determinism;
mod divergence;
mod dynamics;
mod energy;
mod failure_index;
mod installed_overlap;
mod lattice;
mod platen_cap;
mod rigid;
mod selective_mass;
mod stiffness;
