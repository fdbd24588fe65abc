//! The contact law: the PFC linear parallel-bond model ("linearpbond") in 2D, as pure kernels.
//!
//! Pieces (physics reference, section 1):
//! * [`linear`]: the linear component. Normal force in absolute mode (no tension), incremental
//!   shear force with Coulomb slip at `mu F_n`, zero while the contact is open.
//! * [`parallel_bond`]: the bond. Incremental normal force, shear force and bending moment,
//!   peripheral stresses and the tensile / Mohr-Coulomb failure test.
//! * [`wall`]: the particle-platen contact (linear, optionally frictional, never bonded).
//!
//! Everything here is allocation-free, `#[inline]`, and a function of its arguments only, so the
//! engine can call it from any thread in any order. Sign conventions: normal forces are
//! compression-positive, the normal increment `dn` is opening-positive, the contact frame is
//! `n` (from particle 1 to 2) and `t = (-n_y, n_x)`; bond stresses are tension-positive.
//!
//! # Changing a contact law
//!
//! The particle-particle law runs in two places, which must stay the same IEEE operations in
//! the same order:
//! 1. the scalar law: [`linear`] and [`parallel_bond`] here, as the scalar contact loop calls
//!    them (`contact_pair` in `src/engine/forces.rs`);
//! 2. its batched twin, the lanes core `batch` in `src/engine/forces/lanes.rs`, written once
//!    over the vector operations of its `Simd` trait (the AVX-512, AVX2 and portable shells
//!    in `src/engine/forces/lanes/` only map those operations to instructions; a new
//!    operation needs a method in each shell).
//!
//! The unit test `engine::forces::lanes::tests::every_lanes_build_gives_the_scalar_laws_bits`
//! (`cargo test --lib lanes`) ties them: it feeds random contact states to every lanes build
//! the CPU runs and to the scalar loop and requires the same bits of forces, torques, new
//! histories and break records; `tests/verification/determinism.rs` checks whole steps of
//! every build. A change made in one place only fails it.

pub mod linear;
pub mod parallel_bond;
pub mod wall;

pub use parallel_bond::{BondForces, BondGeometry, Failure};

/// How a bond failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureMode {
    /// Peripheral normal stress reached the tensile strength.
    Tensile,
    /// Shear stress reached the Mohr-Coulomb shear strength.
    Shear,
}

impl FailureMode {
    /// PFC `pb_state` code of a bond broken this way (1 tension, 2 shear).
    pub fn state_code(self) -> u8 {
        match self {
            FailureMode::Tensile => 1,
            FailureMode::Shear => 2,
        }
    }
}

/// PFC `pb_state` of an intact bond.
pub const BOND_INTACT: u8 = 3;

/// Relative kinematic increments of one contact over one step, in the contact frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Increments {
    /// Normal increment (opening positive), m.
    pub dn: f64,
    /// Shear increment along `t`, m.
    pub ds: f64,
    /// Relative rotation (particle 2 minus particle 1), rad.
    pub dtheta: f64,
}
