//! The one place a pipeline becomes the solver's parameters.
use crate::config::Pipeline;
use crate::engine::EngineParams;
use crate::material::{StrengthScatter, class_properties};

impl EngineParams {
    /// The solver's parameters of pipeline `p`: `class_properties(p)`, the materials'
    /// densities and strength scatter, `[solver]`, and the platens of `[experiment]` in SI.
    pub fn from_pipeline(p: &Pipeline) -> EngineParams {
        let (s, e) = (&p.solver, &p.experiment);
        EngineParams {
            props: class_properties(p),
            density_mortar: p.materials.mortar.density_kg_m3,
            density_aggregate: p.materials.aggregate.density_kg_m3,
            density_scaling: s.density_scaling,
            aggregate_mass_scaling: s.aggregate_mass_scaling,
            strength_scatter: StrengthScatter::of(p),
            damping: s.damping,
            timestep_safety: s.timestep_safety,
            selective_mass_scaling: s.selective_mass_scaling,
            rigid_aggregates: s.rigid_aggregates,
            platen_friction: e.platen_friction,
            platen_cap: e.platen_cap_mm * 1e-3,
            bearing_strip: (e.bearing_strip_mm > 0.0)
                .then_some((0.5e-3 * p.specimen.width_mm, 0.5e-3 * e.bearing_strip_mm)),
            packed_with_overlap: p.overlaps_force_free(),
        }
    }
}
