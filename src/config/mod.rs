//! Pipeline files: what a run is made of, read from TOML with `deny_unknown_fields`.
//!
//! Units in the file are the ones a concrete modeller thinks in (mm, GPa, MPa, m/s); the
//! `*_si()` accessors convert once, and everything downstream of this module is SI.
//! `validate` checks every range and cross-field rule before any work is done, and every
//! error names the file, the key, the value and what is allowed.

mod itz;
pub mod legacy;
pub(crate) mod overrides;
mod validate;

pub use itz::ItzPreset;
pub use overrides::display_value;

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The embedded default pipeline (`pipelines/small.toml`).
pub const SMALL_PIPELINE: &str = include_str!("../../pipelines/small.toml");
/// The name used in messages for the embedded pipeline.
pub const EMBEDDED_NAME: &str = "<embedded pipelines/small.toml>";

/// A whole pipeline: specimen recipe, materials, experiment, solver and recording.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pipeline {
    /// Free-form name, used in reports.
    #[serde(default = "default_name")]
    pub name: String,
    /// Master seed: the same pipeline and seed give the same specimen and run, bit for bit.
    #[serde(default)]
    pub seed: u64,
    pub specimen: SpecimenConfig,
    pub particles: ParticleConfig,
    /// How the disk assembly is made (`[packing]`); absent: the constructive packing.
    #[serde(default, skip_serializing_if = "PackingConfig::is_default")]
    pub packing: PackingConfig,
    pub aggregates: AggregateConfig,
    pub materials: Materials,
    #[serde(default)]
    pub itz: ItzConfig,
    #[serde(default)]
    pub experiment: ExperimentConfig,
    #[serde(default)]
    pub solver: SolverConfig,
    #[serde(default)]
    pub recording: RecordingConfig,
    /// Optional `[analysis.*]` settings (the format of `pipelines/analysis.toml`), used by
    /// `analyze` when it reads a log of this pipeline; `analyze --config` overrides them.
    /// Validated by the analysis module, which owns their meaning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analysis: Option<toml::Table>,
}

fn default_name() -> String {
    "unnamed".into()
}

/// Specimen outline.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpecimenConfig {
    /// Width (mm), along x. Paper: 150.
    pub width_mm: f64,
    /// Height (mm), along y, the loading axis. Paper: 300.
    pub height_mm: f64,
    /// Outline: the `width` x `height` rectangle (the default) or a disc cut from it.
    #[serde(default, skip_serializing_if = "SpecimenShape::is_rectangle")]
    pub shape: SpecimenShape,
    /// Disc diameter (mm), with `shape = "disc"` only; the box must be diameter x diameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diameter_mm: Option<f64>,
}

/// The specimen outline.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SpecimenShape {
    /// The whole `width` x `height` box (uniaxial compression prisms).
    #[default]
    Rectangle,
    /// A disc of `diameter_mm` centred in its box (Brazilian splitting test): aggregates are
    /// placed inside it and the particles the disc does not hold entirely are dropped.
    Disc,
}

impl SpecimenShape {
    fn is_rectangle(&self) -> bool {
        *self == SpecimenShape::Rectangle
    }
}

/// The disk assembly.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParticleConfig {
    /// Smallest disk radius (mm). Paper: 0.20.
    pub radius_min_mm: f64,
    /// Largest disk radius (mm). Paper: 0.25. Radii are uniform in [min, max] by number.
    pub radius_max_mm: f64,
    /// Target sum(pi r^2)/A after densification. The paper's counts imply 0.919
    /// (overlapping disks); a non-overlapping dense packing gives about 0.84.
    #[serde(default = "default_solid_fraction")]
    pub target_solid_fraction: f64,
    /// Pairs whose surface gap is at most this are bonded (mm); 0 bonds touching pairs only.
    #[serde(default = "default_bond_gap")]
    pub bond_gap_mm: f64,
    /// Densification by overlap, [0, 0.1): disks are packed at (1 - overlap) times their
    /// radii and grown back in place, so there are 1/(1 - overlap)^2 times as many and
    /// touching pairs overlap by about overlap x (r1 + r2). Bonded pairs take their installed
    /// overlap as the force-free state of the linear part (PFC's reference gap), so nothing
    /// is locked in. 0 (the default) packs without overlap.
    #[serde(default)]
    pub overlap: f64,
    /// How the particles are numbered (the solver's memory order); see [`ParticleOrder`].
    #[serde(default)]
    pub order: ParticleOrder,
}

/// Particle numbering: it keeps neighbours near in memory (only the floating-point summation
/// order, so the bits of a run, depends on it).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ParticleOrder {
    /// All particles along one Hilbert curve over the box (the default and only choice).
    #[default]
    Hilbert,
}

/// Specimen genesis (`[packing]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PackingConfig {
    /// `constructive` (default) or `relaxed`; see [`PackingMethod`].
    #[serde(default)]
    pub method: PackingMethod,
    /// Relaxed: the isotropic stress installed before bonding (MPa), PFC's sigma_0.
    #[serde(default = "default_installed_stress")]
    pub installed_stress_mpa: f64,
    /// Relaxed: relative tolerance on the installed stress.
    #[serde(default = "default_stress_tolerance")]
    pub stress_tolerance: f64,
    /// Relaxed: equilibrium is a mean unbalanced-force ratio (mean net force over mean
    /// contact force) below this, in the genesis and again before loading.
    #[serde(default = "default_unbalanced_ratio")]
    pub unbalanced_ratio: f64,
    /// Relaxed: cycle limit of the genesis, and of the settling before loading.
    #[serde(default = "default_max_cycles")]
    pub max_cycles: u64,
    /// Relaxed: Coulomb friction of the disk contacts while the assembly is cycled (0, the
    /// default: frictionless, which densifies; near-monodisperse disks then order as they
    /// relax). The shear forces it leaves are not kept: the linear parts start from the
    /// normal forces only, and the settling before loading takes up the difference.
    #[serde(default)]
    pub friction: f64,
    /// Relaxed: `true` (default) installs the bonds force-free while the linear parts keep
    /// the packing's contact forces (PFC's `linearpbond`); `false` takes each bonded
    /// contact's relaxed overlap as its force-free reference, as the constructive packing
    /// does, so the same packing carries nothing locked in.
    #[serde(default = "default_true")]
    pub lock_in: bool,
}

/// How the disk assembly is made.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PackingMethod {
    /// Closed advancing front and void insertion (`specimen::packing`): no overlap, nothing
    /// locked in.
    #[default]
    Constructive,
    /// PFC-style genesis (`specimen::genesis`): a random assembly relaxed by radius expansion
    /// in a frictionless box to `installed_stress_mpa`, floaters removed; the bonds are
    /// installed force-free and the linear parts keep the contact forces (locked in).
    Relaxed,
}

impl Default for PackingConfig {
    fn default() -> PackingConfig {
        PackingConfig {
            method: PackingMethod::Constructive,
            installed_stress_mpa: default_installed_stress(),
            stress_tolerance: default_stress_tolerance(),
            unbalanced_ratio: default_unbalanced_ratio(),
            max_cycles: default_max_cycles(),
            friction: 0.0,
            lock_in: true,
        }
    }
}

impl PackingConfig {
    /// True when nothing differs from the defaults (then it is not serialised).
    pub fn is_default(&self) -> bool {
        *self == PackingConfig::default()
    }
    /// True for the relaxed genesis.
    pub fn relaxed(&self) -> bool {
        self.method == PackingMethod::Relaxed
    }
}

fn default_installed_stress() -> f64 {
    1.0
}
fn default_stress_tolerance() -> f64 {
    0.02
}
fn default_unbalanced_ratio() -> f64 {
    1e-3
}
fn default_max_cycles() -> u64 {
    200_000
}
fn default_true() -> bool {
    true
}

fn default_solid_fraction() -> f64 {
    0.90
}
fn default_bond_gap() -> f64 {
    0.01
}

/// How aggregate sizes are split between classes.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Gradation {
    /// The paper's stated split (`class_shares`, 4:3:3 by area) over the class radius ranges;
    /// sizes inside a class follow the Walraven density.
    Paper,
    /// The class split that Walraven's Eq. 4 gives for the class limits.
    Walraven,
}

/// Aggregate generation (paper Eqs. 1-4).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AggregateConfig {
    /// Aggregate area fraction, counted on the polygons' own areas. Paper: 0.40.
    pub area_fraction: f64,
    /// `paper` (4:3:3 as stated) or `walraven` (Eq. 4's own class split).
    #[serde(default = "default_gradation")]
    pub gradation: Gradation,
    /// Circumradius range per class, coarse to fine (mm). Paper means 12.5 / 8.75 / 5.
    pub class_radius_mm: Vec<[f64; 2]>,
    /// Area share per class (used by `paper` gradation); must sum to 1. Paper: 4:3:3.
    pub class_shares: Vec<f64>,
    /// Spacing coefficient k of Eq. 2: centre distance > k (r1 + r2). Paper: 1.1.
    #[serde(default = "default_k")]
    pub spacing_k: f64,
    /// Shortest edge must exceed alpha_min r (Eq. 3). Paper: 0.333.
    #[serde(default = "default_alpha_min")]
    pub alpha_min: f64,
    /// Longest edge must stay below alpha_max r (Eq. 3). Paper: 1.8.
    #[serde(default = "default_alpha_max")]
    pub alpha_max: f64,
    /// Vertex count range [min, max] per polygon.
    #[serde(default = "default_vertices")]
    pub vertices: [u32; 2],
    /// Minimum distance from a polygon's circumcircle to the specimen boundary (mm).
    #[serde(default = "default_clearance")]
    pub boundary_clearance_mm: f64,
    /// Random centre trials per aggregate before placement of that aggregate gives up.
    #[serde(default = "default_attempts")]
    pub max_attempts: u32,
}

fn default_gradation() -> Gradation {
    Gradation::Paper
}
fn default_k() -> f64 {
    1.1
}
fn default_alpha_min() -> f64 {
    0.333
}
fn default_alpha_max() -> f64 {
    1.8
}
fn default_vertices() -> [u32; 2] {
    [5, 10]
}
fn default_clearance() -> f64 {
    1.0
}
fn default_attempts() -> u32 {
    20_000
}

/// Contact and bond parameters of one material (paper Table 1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Bond effective modulus E_c (GPa).
    pub bond_modulus_gpa: f64,
    /// Linear-component effective modulus E* (GPa); defaults to the bond modulus.
    #[serde(default)]
    pub linear_modulus_gpa: Option<f64>,
    /// Normal-to-shear stiffness ratio kappa (bond and linear).
    pub stiffness_ratio: f64,
    /// Friction coefficient mu of the linear component.
    pub friction: f64,
    /// Bond radius multiplier lambda.
    #[serde(default = "one")]
    pub radius_multiplier: f64,
    /// Bond tensile strength sigma_t (MPa).
    pub tensile_strength_mpa: f64,
    /// Bond cohesion c (MPa).
    pub cohesion_mpa: f64,
    /// Bond friction angle phi (degrees), in [0, 90).
    pub friction_angle_deg: f64,
    /// Scatter of the bond strengths, [0, 0.5]: each bond's tensile strength and cohesion
    /// are multiplied by one factor drawn from a Gaussian of mean 1 and this standard
    /// deviation (redrawn below 0.1), as in Potyondy & Cundall 2004 (175 +- 40 MPa, 0.23).
    /// ITZ bonds take the mortar's. 0 (the default, and the paper): every bond of a class
    /// has the class strength. Not written when 0, so the pipelines that sweeps and
    /// `calibrate` write stay as they were before the key existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub strength_cov: f64,
    /// Moment contribution factor beta in [0, 1].
    #[serde(default = "one")]
    pub moment_factor: f64,
    /// Particle density (kg/m^3).
    pub density_kg_m3: f64,
}

fn one() -> f64 {
    1.0
}
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Aggregate and mortar materials; ITZ layers derive from mortar (see [`ItzConfig`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Materials {
    pub aggregate: Material,
    pub mortar: Material,
}

/// ITZ strength distribution over the five contact layers (paper Table 2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ItzConfig {
    /// `table2`, `linear`, `u-shape`, `uniform`, `none` or `explicit`.
    #[serde(default)]
    pub preset: ItzPreset,
    /// Five ratios (layer 1 at the aggregate first), only with `preset = "explicit"`.
    #[serde(default)]
    pub ratios: Option<Vec<f64>>,
}

impl Default for ItzConfig {
    fn default() -> Self {
        ItzConfig {
            preset: ItzPreset::Table2,
            ratios: None,
        }
    }
}

/// What is done to the specimen.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    /// Uniaxial compression between rigid platens (the default).
    #[default]
    UniaxialCompression,
    /// Brazilian splitting test: a disc specimen (`specimen.shape = "disc"`) compressed
    /// along its vertical diameter between the platens, optionally through bearing strips.
    Brazilian,
    /// Direct tension: the prism's end bands (`grip_band_mm`) carried by the grips and pulled
    /// apart at the platen velocity each.
    DirectTension,
    /// Biaxial compression: the prism between the platens and two lateral walls whose servo
    /// holds `confining_stress_mpa`, loaded axially by the platens.
    Biaxial,
}

impl ExperimentKind {
    /// The name used in pipelines and reports.
    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::UniaxialCompression => "uniaxial_compression",
            ExperimentKind::Brazilian => "brazilian",
            ExperimentKind::DirectTension => "direct_tension",
            ExperimentKind::Biaxial => "biaxial",
        }
    }
}

/// The experiment: uniaxial compression between rigid platens, and when it stops.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// What is done to the specimen.
    #[serde(default)]
    pub kind: ExperimentKind,
    /// Velocity of each platen towards the other (m/s).
    #[serde(default = "default_velocity")]
    pub platen_velocity_m_s: f64,
    /// Steps over which the platen velocity ramps up from zero.
    #[serde(default = "default_ramp")]
    pub ramp_steps: u64,
    /// Free relaxation steps after bonding, before the platens are installed.
    #[serde(default = "default_settle")]
    pub settle_steps: u64,
    /// Particle-platen friction coefficient (0 = frictionless, the usual PFC UCS choice).
    #[serde(default)]
    pub platen_friction: f64,
    /// Platen cap depth (mm, 0 = bare platens): particles whose gap to a platen is below this
    /// when the platens are installed touch it from the start, force-free (the contact's
    /// reference gap is their initial gap), as a capped or ground lab specimen end carries
    /// the load on all its end grains. With bare platens the few lowest particles carry it
    /// alone at first and crack there.
    #[serde(default)]
    pub platen_cap_mm: f64,
    /// Stop when the post-peak stress falls below this fraction of the peak.
    #[serde(default = "default_stop")]
    pub stop_post_peak_fraction: f64,
    /// Stop at this axial strain in any case.
    #[serde(default = "default_max_strain")]
    pub max_strain: f64,
    /// Bearing strip width (mm, 0 = the whole platen): each platen touches only particles
    /// whose centre lies within this width about the specimen's vertical centre line, as
    /// the strips of a Brazilian test. Not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bearing_strip_mm: f64,
    /// Direct tension: the depth (mm) of the end bands the grips carry, the particles whose
    /// edge is within it of the bottom or the top. Not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub grip_band_mm: f64,
    /// Biaxial: the confining stress the lateral walls' servo holds (MPa), applied to all
    /// four walls before the axial loading. Not written when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub confining_stress_mpa: f64,
}

/// How the motion is integrated: damping, the time step and the approximations that buy
/// speed (all off by default, the faithful model).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Local non-viscous damping coefficient alpha.
    #[serde(default = "default_damping")]
    pub damping: f64,
    /// Safety factor on the estimated critical time step, (0, `MAX_TIMESTEP_SAFETY`].
    #[serde(default = "default_safety")]
    pub timestep_safety: f64,
    /// Uniform density scaling factor (1 = off). Raises dt by sqrt(s); check quasi-staticity.
    #[serde(default = "one")]
    pub density_scaling: f64,
    /// Mass scaling of aggregate particles only (1 = off). The 100 GPa aggregate bonds set a
    /// time step about 3x smaller than the mortar's; a factor of about
    /// E_aggregate / E_mortar makes both stable at the mortar's dt. Changes inertia only.
    #[serde(default = "one")]
    pub aggregate_mass_scaling: f64,
    /// Selective mass scaling to the mortar's step: every free aggregate particle whose own
    /// stable step is below the mortar's is made heavier (mass and moment of inertia by one
    /// factor), each just enough, so the whole runs at the mortar's step. Particles already
    /// stable at that step keep their mass. Off by default.
    #[serde(default)]
    pub selective_mass_scaling: bool,
    /// Rigid aggregates (PFC clumps): each aggregate moves as one rigid body, the bonds
    /// inside it are not computed (so aggregate cracks cannot occur) and the time step comes
    /// from the mortar and ITZ contacts. Off by default.
    #[serde(default)]
    pub rigid_aggregates: bool,
    /// Adaptive loading rate (off by default); see [`AdaptiveRate`].
    #[serde(default)]
    pub adaptive_rate: AdaptiveRate,
}

fn default_velocity() -> f64 {
    0.02
}
fn default_ramp() -> u64 {
    2000
}
fn default_settle() -> u64 {
    500
}
fn default_damping() -> f64 {
    0.7
}
fn default_safety() -> f64 {
    0.8
}
fn default_stop() -> f64 {
    0.3
}
fn default_max_strain() -> f64 {
    0.01
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            kind: ExperimentKind::UniaxialCompression,
            platen_velocity_m_s: default_velocity(),
            ramp_steps: default_ramp(),
            settle_steps: default_settle(),
            platen_friction: 0.0,
            platen_cap_mm: 0.0,
            stop_post_peak_fraction: default_stop(),
            max_strain: default_max_strain(),
            bearing_strip_mm: 0.0,
            grip_band_mm: 0.0,
            confining_stress_mpa: 0.0,
        }
    }
}

impl Default for SolverConfig {
    fn default() -> Self {
        SolverConfig {
            damping: default_damping(),
            timestep_safety: default_safety(),
            density_scaling: 1.0,
            aggregate_mass_scaling: 1.0,
            selective_mass_scaling: false,
            rigid_aggregates: false,
            adaptive_rate: AdaptiveRate::default(),
        }
    }
}

/// Adaptive loading rate (`[solver.adaptive_rate]`). Every `window_steps` steps (after the ramp): if no bond broke in
/// the window and the unbalanced-force ratio is below `unbalanced_max`, the platen velocity
/// grows by the factor `growth`, up to `max_factor` x the base velocity; as soon as a window
/// has a break, it returns to the base velocity. Stage I (elastic, no cracks) then runs fast
/// and every stage with cracking runs at the base, verified-quasi-static, velocity. With
/// `base_after_breaks` = N > 0 the rate stays at the base for good from the first window
/// boundary at which N bonds have broken in all, instead of growing again in quiet windows
/// between sparse early breaks.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveRate {
    /// Switch.
    #[serde(default)]
    pub enabled: bool,
    /// Largest velocity as a multiple of `platen_velocity_m_s`, [1, 100].
    #[serde(default = "default_adaptive_max")]
    pub max_factor: f64,
    /// Velocity growth per quiet window, (1, 2].
    #[serde(default = "default_adaptive_growth")]
    pub growth: f64,
    /// Window length in steps, >= 1.
    #[serde(default = "default_adaptive_window")]
    pub window_steps: u64,
    /// Largest unbalanced-force ratio for which the velocity may grow, (0, 1].
    #[serde(default = "default_adaptive_unbalanced")]
    pub unbalanced_max: f64,
    /// Broken bonds after which the velocity stays at the base; 0: never (it grows again in
    /// every quiet window).
    #[serde(default)]
    pub base_after_breaks: u64,
}

fn default_adaptive_max() -> f64 {
    4.0
}
fn default_adaptive_growth() -> f64 {
    1.05
}
fn default_adaptive_window() -> u64 {
    500
}
fn default_adaptive_unbalanced() -> f64 {
    0.01
}

impl Default for AdaptiveRate {
    fn default() -> Self {
        AdaptiveRate {
            enabled: false,
            max_factor: default_adaptive_max(),
            growth: default_adaptive_growth(),
            window_steps: default_adaptive_window(),
            unbalanced_max: default_adaptive_unbalanced(),
            base_after_breaks: 0,
        }
    }
}

/// What the MCAP log records, and how often.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RecordingConfig {
    /// `/particles` every N steps.
    #[serde(default = "default_particles_every")]
    pub particles_every: u64,
    /// `/bonds` every M steps.
    #[serde(default = "default_bonds_every")]
    pub bonds_every: u64,
    /// `/stress` every K steps.
    #[serde(default = "default_stress_every")]
    pub stress_every: u64,
    /// Write the Foxglove `/viz/*` channels.
    #[serde(default = "yes")]
    pub viz: bool,
    /// Write `checkpoint.pb.zst` (for `itzdem run --resume`) every this many wall-clock
    /// seconds of the loading phase; 0 = off.
    #[serde(default = "default_checkpoint_seconds")]
    pub checkpoint_every_seconds: f64,
    /// Also write it every this many loading steps (reproducible; for tests); 0 = off.
    #[serde(default)]
    pub checkpoint_every_steps: u64,
    /// Track the energy terms (boundary work, strain, kinetic, damping, friction, bond
    /// breaks) into `/stress`; accounting only, the run's bits do not change.
    #[serde(default)]
    pub energy: bool,
}

fn default_particles_every() -> u64 {
    5000
}
fn default_bonds_every() -> u64 {
    20000
}
fn default_stress_every() -> u64 {
    100
}
fn yes() -> bool {
    true
}
fn default_checkpoint_seconds() -> f64 {
    300.0
}

impl Default for RecordingConfig {
    fn default() -> Self {
        RecordingConfig {
            particles_every: default_particles_every(),
            bonds_every: default_bonds_every(),
            stress_every: default_stress_every(),
            viz: true,
            checkpoint_every_seconds: default_checkpoint_seconds(),
            checkpoint_every_steps: 0,
            energy: false,
        }
    }
}

/// A pipeline together with where it came from and its verbatim text.
#[derive(Debug, Clone)]
pub struct LoadedPipeline {
    pub pipeline: Pipeline,
    /// Path or `<embedded ...>`, for messages.
    pub source: String,
    /// The TOML text as read (stored in logs and specimen files).
    pub text: String,
}

impl Pipeline {
    /// Whether each bond's installed overlap is its linear part's force-free reference (the
    /// constructive packing with `particles.overlap`, or a relaxed packing with
    /// `packing.lock_in = false`), so the specimen starts with no locked-in force.
    pub fn overlaps_force_free(&self) -> bool {
        self.particles.overlap > 0.0 || (self.packing.relaxed() && !self.packing.lock_in)
    }

    /// About how many disks the box packs: the target solid fraction of the box over the mean
    /// disk area of the uniform radius distribution (258,811 for `paper.toml` against 259,300
    /// from this).
    pub fn estimated_particles(&self) -> f64 {
        let (a, b) = (self.particles.radius_min_mm, self.particles.radius_max_mm);
        let mean_r2 = (a * a + a * b + b * b) / 3.0;
        self.particles.target_solid_fraction * self.specimen.width_mm * self.specimen.height_mm
            / (std::f64::consts::PI * mean_r2)
    }

    /// Parse and validate TOML text; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Pipeline> {
        let parse_err = |message: String| Error::ConfigParse {
            file: source.to_string(),
            message,
        };
        // A pipeline of the old layout is refused before serde names its first unknown key.
        if let Ok(table) = text.parse::<toml::Table>() {
            legacy::refuse(&table, source)?;
        }
        let de =
            toml::Deserializer::parse(text).map_err(|e| parse_err(one_line(&e.to_string())))?;
        let p: Pipeline = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = one_line(&e.into_inner().to_string());
            parse_err(if path.is_empty() || path == "." {
                inner
            } else {
                format!("`{path}`: {inner}")
            })
        })?;
        validate::validate(&p, source)?;
        Ok(p)
    }

    /// Parse and validate pipeline text stored by an earlier run (inside a log, a specimen
    /// file or a run folder): a pipeline of the old layout is migrated first
    /// ([`legacy::migrate`]), so archived runs stay readable.
    pub fn from_stored_toml(text: &str, source: &str) -> Result<Pipeline> {
        let Ok(mut table) = text.parse::<toml::Table>() else {
            return Pipeline::from_toml(text, source);
        };
        if !table.contains_key("loading") {
            return Pipeline::from_toml(text, source);
        }
        legacy::migrate(&mut table, source)?;
        let migrated =
            toml::to_string(&table).map_err(|e| Error::Other(format!("{source}: {e}")))?;
        Pipeline::from_toml(&migrated, source)
    }

    /// The five ITZ strength ratios (layer 1 at the aggregate first).
    pub fn itz_ratios(&self) -> [f64; 5] {
        self.itz.preset.ratios(self.itz.ratios.as_deref())
    }

    /// The approximations this pipeline switches on, as stored in the run log's `/run` record
    /// and reported by `analyze` (empty for the faithful model).
    pub fn approximations(&self) -> Vec<String> {
        let l = &self.solver;
        let mut v = Vec::new();
        // A larger time step than PFC's default margin (docs/approximations.md).
        if l.timestep_safety > default_safety() {
            v.push(format!("timestep_safety={}", l.timestep_safety));
        }
        if l.density_scaling != 1.0 {
            v.push(format!("density_scaling={}", l.density_scaling));
        }
        if l.aggregate_mass_scaling != 1.0 {
            v.push(format!(
                "aggregate_mass_scaling={}",
                l.aggregate_mass_scaling
            ));
        }
        if l.rigid_aggregates {
            v.push("rigid_aggregates".to_string());
        }
        if l.selective_mass_scaling {
            v.push("selective_mass_scaling".to_string());
        }
        let a = &l.adaptive_rate;
        if a.enabled {
            v.push(if a.base_after_breaks > 0 {
                format!(
                    "adaptive_loading(max_factor={}, base_after_breaks={})",
                    a.max_factor, a.base_after_breaks
                )
            } else {
                format!("adaptive_loading(max_factor={})", a.max_factor)
            });
        }
        v
    }

    /// Disc diameter (m) of a disc specimen, `None` for a rectangle.
    pub fn disc_diameter_si(&self) -> Option<f64> {
        match self.specimen.shape {
            SpecimenShape::Rectangle => None,
            SpecimenShape::Disc => self.specimen.diameter_mm.map(|d| d * 1e-3),
        }
    }

    /// Mean particle radius (m).
    pub fn mean_radius_si(&self) -> f64 {
        0.5e-3 * (self.particles.radius_min_mm + self.particles.radius_max_mm)
    }
}

impl LoadedPipeline {
    /// Load `path`, or the embedded small pipeline when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<LoadedPipeline> {
        match path {
            None => Self::from_text(SMALL_PIPELINE, EMBEDDED_NAME),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
                Self::from_text(&text, &p.display().to_string())
            }
        }
    }

    /// Parse and validate text.
    pub fn from_text(text: &str, source: &str) -> Result<LoadedPipeline> {
        Ok(LoadedPipeline {
            pipeline: Pipeline::from_toml(text, source)?,
            source: source.to_string(),
            text: text.to_string(),
        })
    }

    /// Parse and validate pipeline text stored by an earlier run, migrating the old layout
    /// ([`Pipeline::from_stored_toml`]); the text is kept as stored.
    pub fn from_stored_text(text: &str, source: &str) -> Result<LoadedPipeline> {
        Ok(LoadedPipeline {
            pipeline: Pipeline::from_stored_toml(text, source)?,
            source: source.to_string(),
            text: text.to_string(),
        })
    }
}

/// toml's messages span several lines with a source excerpt; keep the binaries' one-line rule.
fn one_line(s: &str) -> String {
    let is_excerpt = |l: &str| {
        l.starts_with('|')
            || l.chars().all(|c| c == '^' || c == ' ')
            || l.split_once(" |")
                .is_some_and(|(n, _)| n.trim().parse::<u32>().is_ok())
    };
    s.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty() && !is_excerpt(l))
        .collect::<Vec<_>>()
        .join(": ")
}
