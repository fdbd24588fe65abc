//! What the solver is built from: the contact properties by class, the particle densities,
//! the bond-strength scatter, damping, the time step's safety factor, the approximations that
//! change the motion, and the platens, all in SI. The engine reads nothing else; the pipeline
//! file is turned into these in one place (`EngineParams::from_pipeline`, in `experiment`).
use crate::material::{ContactProps, N_CLASSES, StrengthScatter};

/// The solver's parameters (SI).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineParams {
    /// Contact and bond properties of every class, indexed by `ContactClass as usize`.
    pub props: [ContactProps; N_CLASSES],
    /// Particle density of mortar and of aggregate (kg/m^3), before any scaling.
    pub density_mortar: f64,
    pub density_aggregate: f64,
    /// Uniform density scaling factor (1 = off).
    pub density_scaling: f64,
    /// Mass scaling of aggregate particles only (1 = off).
    pub aggregate_mass_scaling: f64,
    /// Per-bond strength scatter (what the bond-strength factors are drawn from).
    pub strength_scatter: StrengthScatter,
    /// Local non-viscous damping coefficient alpha.
    pub damping: f64,
    /// Safety factor on the critical time step.
    pub timestep_safety: f64,
    /// Selective mass scaling of the aggregate particles to the mortar's step.
    pub selective_mass_scaling: bool,
    /// Aggregates move as rigid bodies (PFC clumps).
    pub rigid_aggregates: bool,
    /// Particle-platen friction coefficient.
    pub platen_friction: f64,
    /// Platen cap depth (m, 0 = bare platens).
    pub platen_cap: f64,
    /// Bearing strips, `(centre x, half width)` (m): the platens touch only the particles
    /// whose centre lies within the strip (checked at each contact-list rebuild; one that
    /// enters it inside the platen starts force-free at its gap then, as a capped one); `None`,
    /// the default, is the whole platen.
    pub bearing_strip: Option<(f64, f64)>,
    /// The specimen was packed with overlap: bonds take their installed overlap as the
    /// force-free state of the linear part.
    pub packed_with_overlap: bool,
}

impl EngineParams {
    /// Particle densities (kg/m^3) by phase, (mortar, aggregate), with the uniform density
    /// scaling and the aggregate-only mass scaling applied.
    pub fn densities(&self) -> (f64, f64) {
        let s = self.density_scaling;
        (
            self.density_mortar * s,
            self.density_aggregate * s * self.aggregate_mass_scaling,
        )
    }
}
