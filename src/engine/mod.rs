//! The solver: SoA particle and contact state and one deterministic explicit step.
//!
//! `Engine::step` is a flat list of stages: neighbour rebuild (only when particle motion plus
//! platen travel since the last rebuild exceeds half the Verlet skin) -> contact forces (rayon
//! over fixed particle chunks; each chunk owns the contacts whose first particle it holds and
//! sums both reactions of a contact whose second particle is in the same chunk into a local
//! array, in contact order; a contact reaching into a later chunk writes the force on its
//! second particle into a "cross" slot) -> platen contacts (serial, few) -> bond-break
//! bookkeeping -> gather, damping and integration (rayon over the same chunks; each particle
//! adds the cross and platen slots it receives over a CSR adjacency in a fixed order) -> guard
//! -> platen motion. Where every particle has the step's time step and there are no
//! aggregate bodies, the step fuses the integration into the contact pass instead: the platen
//! contacts first, then each chunk's particles gathered and advanced right after its
//! contacts, while their state is in cache, but for those an earlier chunk still has to read
//! (deferred to the pass's end; `integrate::Finisher`). No floating-point sum depends on the
//! thread count, so the state is
//! bitwise identical for any number of threads.
//!
//! Time integration is the PFC centred-difference scheme (physics reference 3.1): contact
//! increments use the half-step velocities, `v(t+dt/2) = v(t-dt/2) + dt (F + F_d)/m`,
//! `x(t+dt) = x(t) + dt v(t+dt/2)`, with local non-viscous damping `F_d = -alpha |F| sign(v)`
//! per component (3.2). Disks have thickness `t = 1`: `m = rho pi R^2 t`, `I = m R^2 / 2`.

mod checkpoint;
mod energy;
mod forces;
mod integrate;
mod locked;
mod memory;
mod neighbors;
mod params;
mod rigid;
mod split;
pub use split::ExchangeStats;
pub(crate) use split::energy_refused;
mod stress;
mod timestep;

use crate::contact::{self, BOND_INTACT, BondForces, BondGeometry};
use crate::error::{Error, Result};
use crate::material::{ContactClass, ContactProps, N_CLASSES};
use crate::specimen::{Phase, Specimen};
use split::Over;
use std::time::Instant;

pub use crate::contact::FailureMode;
pub use energy::{EnergyReport, EnergyTotals};
pub use locked::BondStressState;
pub use memory::Memory;
pub use params::EngineParams;

/// Disk thickness (m): PFC2D's unit thickness.
pub const THICKNESS: f64 = 1.0;
/// Particles per parallel work item (and the contacts whose first particle is among them);
/// fixed so chunking never depends on the thread count.
const PARTICLE_CHUNK: usize = 2048;
/// A particle that moves more than this fraction of its radius in one step is unstable.
const MAX_STEP_FRACTION: f64 = 0.05;

/// Contact flag: the contact carries an intact parallel bond.
const FLAG_BONDED: u8 = 1;
/// Packed per-contact word of the hot loop: j in the low 27 bits, the contact class in the
/// next 3, the intact-bond flag in the top bit (one 4-byte stream instead of pair, class,
/// flags).
const J_INDEX: u32 = (1 << 27) - 1;
/// The most particles the engine takes (j must fit `J_INDEX`).
pub const MAX_PARTICLES: usize = J_INDEX as usize;
const J_CLASS_SHIFT: u32 = 27;
const J_BONDED: u32 = 1 << 31;
/// Marker for "no bond" in `bond_of`.
const NO_BOND: u32 = u32::MAX;

/// One bond failure, with what the crack log needs.
#[derive(Debug, Clone, PartialEq)]
pub struct BreakEvent {
    pub step: u64,
    pub time: f64,
    /// Index into `specimen.bonds`.
    pub bond: u32,
    /// Particle ids (specimen order).
    pub i: u32,
    pub j: u32,
    pub class: ContactClass,
    pub mode: FailureMode,
    /// Contact point (m).
    pub x: f64,
    pub y: f64,
    /// Angle of the contact normal n from +x (rad).
    pub normal_angle: f64,
    /// Bond width 2 R_bar (m).
    pub width: f64,
    /// Peripheral normal stress (tension positive) and shear stress at the break (Pa).
    pub sigma: f64,
    pub tau: f64,
}

/// Contact history carried across neighbour rebuilds (with the contact's reference gap,
/// `Engine::g0`, which the step only reads and so is kept apart).
/// `repr(C)`: the contact loop's lanes (`forces::lanes`) read it as four f64 in this order.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
struct History {
    /// Linear-part shear force.
    fs: f64,
    /// Bond forces (zero unless bonded).
    bond: BondForces,
}

/// A particle-platen contact.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WallContact {
    particle: u32,
    /// 0 bottom, 1 top.
    side: u8,
    fs: f64,
    fn_: f64,
    /// Reference gap: the contact closes at this surface gap (0 unless the particle is capped).
    cap: f64,
}

/// A particle the platen cap touches from the start, its gap to that platen at installation;
/// or one that entered a bearing strip inside the platen, its gap then.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PlatenCap {
    /// 0 bottom, 1 top.
    side: u8,
    particle: u32,
    gap: f64,
}

/// A break found in the contact phase, resolved into a `BreakEvent` serially afterwards.
#[derive(Debug, Clone, Copy)]
struct RawBreak {
    contact: u32,
    failure: contact::Failure,
    /// Contact point (x, y) and normal angle, from the state the contact loop read (the
    /// fused pass moves the particles before the breaks are resolved).
    at: [f64; 3],
}

/// What [`Engine::side_contact_motion`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideContactMotion {
    /// Loaded contacts on both lateral walls.
    pub count: usize,
    /// Stiffness-weighted mean speed of their particles away from their wall (m/s).
    pub contact_velocity: f64,
    /// Each wall's inward speed during the last step (m/s).
    pub wall_velocity: f64,
}

/// Surface gap between a particle at height `y` with radius `r` and platen `side`.
fn platen_gap(p: &Platens, side: u8, y: f64, r: f64) -> f64 {
    if side == 0 {
        y - r - p.bottom
    } else {
        p.top - y - r
    }
}

/// Surface gap between a particle at `x` with radius `r` and lateral wall `side` (2 left, 3
/// right).
fn side_gap(s: &SideWalls, side: u8, x: f64, r: f64) -> f64 {
    if side == 2 {
        x - r - s.left
    } else {
        s.right - x - r
    }
}

/// The reference gap of particle `k`'s contact with platen `side` in `caps` (0 if absent).
fn cap_gap(caps: &[PlatenCap], side: u8, k: u32) -> f64 {
    caps.binary_search_by_key(&(side, k), |c| (c.side, c.particle))
        .map_or(0.0, |i| caps[i].gap)
}

/// Sets particle `k`'s reference gap with platen `side` in `caps`, kept sorted.
fn set_cap_gap(caps: &mut Vec<PlatenCap>, side: u8, k: u32, gap: f64) {
    match caps.binary_search_by_key(&(side, k), |c| (c.side, c.particle)) {
        Ok(i) => caps[i].gap = gap,
        Err(i) => caps.insert(
            i,
            PlatenCap {
                side,
                particle: k,
                gap,
            },
        ),
    }
}

/// Rigid top and bottom walls.
#[derive(Debug, Clone, Copy, Default)]
struct Platens {
    installed: bool,
    bottom: f64,
    top: f64,
    velocity: f64,
    /// Sum of normal forces on (bottom, top), compression positive.
    force: (f64, f64),
    /// Wall travel since the last neighbour rebuild.
    travel: f64,
}

/// Rigid lateral walls (the biaxial test's), moving inward at `velocity` each.
#[derive(Debug, Clone, Copy, Default)]
struct SideWalls {
    left: f64,
    right: f64,
    velocity: f64,
    /// Sum of normal forces on (left, right), compression positive.
    force: (f64, f64),
}

/// The solver state and its scratch buffers.
pub struct Engine {
    // Particles (specimen order).
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    omega: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    torque: Vec<f64>,
    mass: Vec<f64>,
    inv_mass: Vec<f64>,
    inv_inertia: Vec<f64>,
    radius: Vec<f64>,
    /// Contact class of the particle's own material (wall contacts): aggregate or mortar.
    particle_class: Vec<u8>,
    x_ref: Vec<f64>,
    y_ref: Vec<f64>,

    // Contacts, sorted by (i, j), i < j; the arrays hold contacts `cbase..` (below).
    pairs: Vec<[u32; 2]>,
    class: Vec<u8>,
    flags: Vec<u8>,
    bond_of: Vec<u32>,
    hist: Vec<History>,
    /// Per contact: the reference gap of the linear part (m, <= 0), the surface gap at which
    /// it is force-free. A bond installed across an overlap (`particles.overlap`) takes that
    /// overlap as its reference (PFC's `rgap`), so nothing is locked in; 0 otherwise. Carried
    /// across rebuilds with the history.
    g0: Vec<f64>,
    /// Per contact: j, class and the bond flag packed (see `J_INDEX`); the hot loop's copy.
    cj: Vec<u32>,
    /// Per contact: its bond's strength factor (1 if unbonded); empty without scatter.
    contact_strength: Vec<f64>,
    /// Contacts whose first particle is p: `contact_start[p]..contact_start[p + 1]`, in the
    /// whole specimen's numbering.
    contact_start: Vec<u32>,
    /// The first contact the contact arrays hold (contact c at `c - cbase`): 0 on one process
    /// and on rank 0, the first of the own chunks' contacts on the other ranks, which hold
    /// their own chunks' contacts only.
    cbase: usize,
    /// Cross slots (contacts whose j lies in a later chunk than i) of chunk q:
    /// `cross_start[q]..cross_start[q + 1]`, in contact order.
    cross_start: Vec<u32>,
    n_cross: usize,
    /// Per slot: force (x, y) and torque on j of a cross contact. Wall contacts follow the
    /// cross slots (force and torque on the particle).
    out: Vec<[f64; 3]>,
    walls: Vec<WallContact>,
    /// CSR particle -> the cross slots it receives as j (and its wall slots), increasing order.
    adj_start: Vec<u32>,
    adj: Vec<u32>,
    /// The particles with a slot in `adj`, increasing (a few per cent of them).
    slotted: Vec<u32>,
    /// Whether the step may fuse the integration into the contact pass (default on).
    fuse: bool,
    /// The particles a contact of an earlier chunk reads, increasing, each with the earliest
    /// such chunk: the fused pass advances them only once those chunks are done.
    deferred: Vec<[u32; 2]>,
    /// Per deferred particle: advanced in the fused pass by its chunk.
    deferred_done: Vec<std::sync::atomic::AtomicBool>,
    /// Per chunk: its contacts are done (fused pass).
    chunk_done: Vec<std::sync::atomic::AtomicBool>,

    // Bonds in specimen order.
    bond_pairs: Vec<[u32; 2]>,
    bond_class: Vec<ContactClass>,
    bond_state: Vec<u8>,
    /// Per bond: its strength factor (`materials.*.strength_cov`); empty without scatter.
    bond_strength: Vec<f64>,
    bond_contact: Vec<u32>,
    /// Bond ids sorted by (i, j), for merging.
    bond_sorted: Vec<u32>,
    /// Per bond: inside one rigid aggregate, so never a contact (empty when none are rigid).
    bond_rigid: Vec<bool>,
    /// Rigid aggregates (`solver.rigid_aggregates`).
    bodies: Option<rigid::Bodies>,
    /// Selective mass scaling: particles scaled, mass added over the free aggregate's.
    selective_mass: (usize, f64),

    props: [ContactProps; N_CLASSES],
    /// Per class 1/kappa* and 1/kappa_bar (0 where a ratio is 0: no shear stiffness).
    inv_kappa: [[f64; 2]; N_CLASSES],
    damping: f64,
    /// Which build of the contact loop and the integration runs (see [`Kernel`]).
    kernel: Kernel,
    /// Whether the contact loop prefetches the j-side particle state (default on).
    prefetch: bool,
    platen_friction: f64,
    /// Platen cap depth (m, 0 = bare platens) and the capped particles, sorted by (side,
    /// particle); set when the platens are installed.
    platen_cap: f64,
    caps: Vec<PlatenCap>,
    /// Bearing strips: the platens touch only particles whose centre x is within the half
    /// width of the centre x, `(centre, half width)` (m); `None` = the whole platen.
    strip: Option<(f64, f64)>,
    dt: f64,
    dt_critical: f64,
    time: f64,
    step: u64,
    skin: f64,
    max_radius: f64,
    /// Bounding box a particle must stay in (xmin, xmax, ymin, ymax).
    domain: [f64; 4],
    platens: Platens,
    /// Lateral walls (biaxial test), `None` unless installed.
    sides: Option<SideWalls>,
    /// Largest displacement since the last rebuild (from the last integration pass).
    max_disp: f64,
    rebuilds: u64,
    stage_seconds: [f64; 4],

    /// Energy accounting (`[recording] energy`), off by default.
    energy: Option<Box<energy::Tracker>>,
    /// The run's split over several ranks ([`Engine::distribute`]); `None` on one.
    split: Option<Box<split::Split>>,
    /// The run's signals (interrupt, checkpoint due) posted for the next step, and after it
    /// OR-ed over the ranks by the step's own reduction.
    signals: [bool; 2],
    /// Particles every rank keeps current every step (the lateral gauge's), increasing.
    watched: Vec<u32>,

    // Scratch.
    break_bufs: Vec<Vec<RawBreak>>,
    partials: Vec<integrate::Partial>,
    pending: Vec<BreakEvent>,
    grid: neighbors::Grid,
}

/// Which machine code the contact loop and the integration run. Every build computes the same
/// operations in the same order and none may fuse a multiply and an add (Rust never contracts
/// them), so they give bit-identical results (`tests/verification/determinism.rs`). A `lanes`
/// build runs the contact law on several contacts per vector (`forces::lanes`: eight in
/// AVX-512, four in AVX2, plain arrays in the portable one), a `scalar` build the scalar loop
/// (`forces::contact_pair`) in the encoding named; the integration runs four particles per
/// vector in AVX2 under every build with AVX2 or wider. A build the CPU lacks runs as the
/// next narrower one of its kind (see [`Kernel::resolved`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernel {
    /// The fastest build the CPU has (checked at run time): `lanes-avx512` where it has
    /// AVX-512 F and VL, else `lanes-avx2` where it has AVX2, else `scalar-portable`.
    #[default]
    Auto,
    /// The lanes loop in AVX-512, eight contacts per vector.
    LanesAvx512,
    /// The lanes loop in AVX2, four contacts per vector.
    LanesAvx2,
    /// The lanes loop on plain arrays (any target).
    LanesPortable,
    /// The scalar loop in AVX-512 encoding (32 vector registers).
    ScalarAvx512,
    /// The scalar loop in AVX2 encoding.
    ScalarAvx2,
    /// The scalar loop in the baseline encoding (SSE2 on x86-64).
    ScalarPortable,
}

/// The instruction set a [`Kernel`] choice runs on this CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Isa {
    Portable,
    Avx2,
    Avx512,
}

impl Kernel {
    /// Every choice, `auto` first.
    pub const ALL: [Kernel; 7] = [
        Kernel::Auto,
        Kernel::LanesAvx512,
        Kernel::LanesAvx2,
        Kernel::LanesPortable,
        Kernel::ScalarAvx512,
        Kernel::ScalarAvx2,
        Kernel::ScalarPortable,
    ];

    /// The choice's name, as `--kernel` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Auto => "auto",
            Kernel::LanesAvx512 => "lanes-avx512",
            Kernel::LanesAvx2 => "lanes-avx2",
            Kernel::LanesPortable => "lanes-portable",
            Kernel::ScalarAvx512 => "scalar-avx512",
            Kernel::ScalarAvx2 => "scalar-avx2",
            Kernel::ScalarPortable => "scalar-portable",
        }
    }

    /// The build that runs on this CPU for this choice (never `Auto`): the one named where
    /// the CPU has its instructions, else the next narrower one of its kind.
    pub fn build(self) -> Kernel {
        let (avx512, avx2) = forces::isa_available();
        let isa = match self {
            Kernel::Auto | Kernel::LanesAvx512 | Kernel::ScalarAvx512 if avx512 => Isa::Avx512,
            Kernel::LanesPortable | Kernel::ScalarPortable => Isa::Portable,
            _ if avx2 => Isa::Avx2,
            _ => Isa::Portable,
        };
        let lanes = match self {
            Kernel::Auto => isa != Isa::Portable,
            Kernel::LanesAvx512 | Kernel::LanesAvx2 | Kernel::LanesPortable => true,
            _ => false,
        };
        match (isa, lanes) {
            (Isa::Avx512, true) => Kernel::LanesAvx512,
            (Isa::Avx2, true) => Kernel::LanesAvx2,
            (Isa::Portable, true) => Kernel::LanesPortable,
            (Isa::Avx512, false) => Kernel::ScalarAvx512,
            (Isa::Avx2, false) => Kernel::ScalarAvx2,
            (Isa::Portable, false) => Kernel::ScalarPortable,
        }
    }

    /// Whether this CPU runs this choice as named (`Auto` always).
    pub fn runs_here(self) -> bool {
        self == Kernel::Auto || self.build() == self
    }

    /// The instruction set the build runs on this CPU.
    pub(crate) fn isa(self) -> Isa {
        match self.build() {
            Kernel::LanesAvx512 | Kernel::ScalarAvx512 => Isa::Avx512,
            Kernel::LanesAvx2 | Kernel::ScalarAvx2 => Isa::Avx2,
            _ => Isa::Portable,
        }
    }

    /// Whether the build runs the lanes loop (`forces::lanes`).
    pub(crate) fn lanes(self) -> bool {
        matches!(
            self.build(),
            Kernel::LanesAvx512 | Kernel::LanesAvx2 | Kernel::LanesPortable
        )
    }

    /// The name of the build that runs on this CPU, e.g. "lanes-avx2".
    pub fn resolved(self) -> &'static str {
        self.build().name()
    }
}

impl std::str::FromStr for Kernel {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Kernel, String> {
        Kernel::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Kernel::ALL.iter().map(|k| k.name()).collect();
                format!("unknown kernel {s:?}: one of {}", names.join(", "))
            })
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Engine {
    /// Builds the solver state from a specimen. Particle order = specimen order. Properties,
    /// densities, damping, the time step's safety and the approximations come from `p`.
    pub fn new(specimen: &Specimen, p: &EngineParams) -> Result<Engine> {
        Engine::build(specimen, p, None)
    }

    /// The engine of `specimen` split over the ranks of `comm` from its first neighbour
    /// search: each rank finds its own chunks' contacts only, so no rank builds the whole
    /// contact list (as [`Engine::new`] then [`Engine::distribute`] would), and the state is
    /// the same bits as theirs. Every rank must call it with the same specimen and parameters.
    /// Refused for rigid aggregates, which the split does not carry.
    pub fn new_split(
        specimen: &Specimen,
        p: &EngineParams,
        comm: std::sync::Arc<dyn crate::ranks::Comm>,
    ) -> Result<Engine> {
        Engine::build(specimen, p, Some(comm))
    }

    fn build(
        specimen: &Specimen,
        p: &EngineParams,
        comm: Option<std::sync::Arc<dyn crate::ranks::Comm>>,
    ) -> Result<Engine> {
        check_particles(specimen)?;
        let (bond_pairs, bond_sorted) = check_bonds(specimen)?;
        let (mass, particle_class) = particle_masses(specimen, p);
        let bodies = p
            .rigid_aggregates
            .then(|| rigid::Bodies::new(specimen, &mass))
            .filter(|bd| bd.len() > 0);
        let mut e = Engine::allocate(specimen, p, mass, particle_class, bond_pairs, bond_sorted);
        e.set_bodies(bodies);
        if let Some(comm) = comm {
            e.split_before_search(comm)?;
        }
        e.rebuild();
        if p.packed_with_overlap {
            e.reference_installed_overlaps();
        }
        e.set_initial_timestep(p)?;
        Ok(e)
    }

    /// The engine at rest before its first neighbour search: particles where the specimen
    /// has them, every bond intact, no contacts, no bodies, no time step.
    fn allocate(
        specimen: &Specimen,
        p: &EngineParams,
        mass: Vec<f64>,
        particle_class: Vec<u8>,
        bond_pairs: Vec<[u32; 2]>,
        bond_sorted: Vec<u32>,
    ) -> Engine {
        let parts = &specimen.particles;
        let b = &specimen.bonds;
        let n = parts.len();
        let props = p.props;
        let max_radius = parts.radius.iter().fold(0.0f64, |a, &r| a.max(r));
        let min_radius = parts.radius.iter().fold(f64::INFINITY, |a, &r| a.min(r));
        let (mut xmin, mut xmax, mut ymin, mut ymax) = bbox(&parts.x, &parts.y, &parts.radius);
        // A particle this far outside the specimen has certainly escaped.
        let reach = (xmax - xmin).max(ymax - ymin).max(10.0 * max_radius);
        xmin -= reach;
        xmax += reach;
        ymin -= reach;
        ymax += reach;
        Engine {
            x: parts.x.clone(),
            y: parts.y.clone(),
            theta: vec![0.0; n],
            vx: vec![0.0; n],
            vy: vec![0.0; n],
            omega: vec![0.0; n],
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            torque: vec![0.0; n],
            mass,
            inv_mass: Vec::new(),
            inv_inertia: Vec::new(),
            radius: parts.radius.clone(),
            particle_class,
            x_ref: parts.x.clone(),
            y_ref: parts.y.clone(),
            pairs: Vec::new(),
            class: Vec::new(),
            flags: Vec::new(),
            bond_of: Vec::new(),
            hist: Vec::new(),
            g0: Vec::new(),
            cj: Vec::new(),
            contact_strength: Vec::new(),
            // The empty old list of the first rebuild: no contact before any particle.
            contact_start: vec![0; parts.x.len() + 1],
            cbase: 0,
            cross_start: Vec::new(),
            n_cross: 0,
            out: Vec::new(),
            walls: Vec::new(),
            adj_start: Vec::new(),
            slotted: Vec::new(),
            fuse: true,
            deferred: Vec::new(),
            deferred_done: Vec::new(),
            chunk_done: Vec::new(),
            adj: Vec::new(),
            bond_class: b.class.clone(),
            bond_state: vec![BOND_INTACT; b.len()],
            bond_strength: p.strength_scatter.factors(&b.class),
            bond_contact: vec![0; b.len()],
            bond_pairs,
            bond_sorted,
            bond_rigid: Vec::new(),
            bodies: None,
            selective_mass: (0, 0.0),
            inv_kappa: props.map(|p| {
                [
                    contact::linear::shear_stiffness(1.0, p.linear_stiffness_ratio),
                    contact::linear::shear_stiffness(1.0, p.bond_stiffness_ratio),
                ]
            }),
            props,
            damping: p.damping,
            kernel: Kernel::Auto,
            prefetch: true,
            platen_friction: p.platen_friction,
            platen_cap: p.platen_cap,
            caps: Vec::new(),
            strip: p.bearing_strip,
            dt: 0.0,
            dt_critical: 0.0,
            time: 0.0,
            step: 0,
            // A tenth of the smallest radius: rebuilds stay rare and the contact list small.
            skin: 0.1 * min_radius,
            max_radius,
            domain: [xmin, xmax, ymin, ymax],
            platens: Platens::default(),
            sides: None,
            max_disp: 0.0,
            rebuilds: 0,
            stage_seconds: [0.0; 4],
            energy: None,
            split: None,
            signals: [false; 2],
            watched: Vec::new(),
            break_bufs: Vec::new(),
            partials: Vec::new(),
            pending: Vec::new(),
            grid: neighbors::Grid::default(),
        }
    }

    /// Every bond installed across an overlap takes that overlap as the reference gap of its
    /// contact's linear part (PFC's `rgap`), so nothing is locked in.
    fn reference_installed_overlaps(&mut self) {
        for c in 0..self.pairs.len() {
            if self.bond_of[c] != NO_BOND {
                let [i, j] = self.pairs[c];
                self.g0[c] = self.gap(i as usize, j as usize).min(0.0);
            }
        }
    }

    /// The critical time step (after selective mass scaling, where it is on) and the step
    /// `p.timestep_safety` times it.
    fn set_initial_timestep(&mut self, p: &EngineParams) -> Result<()> {
        let [dt_mortar, mut dt_aggregate] = self.critical_timesteps();
        if p.selective_mass_scaling && dt_mortar.is_finite() && dt_aggregate < dt_mortar {
            self.selective_mass = self.scale_aggregate_masses(dt_mortar);
            dt_aggregate = self.critical_timesteps()[1];
        }
        self.dt_critical = dt_mortar.min(dt_aggregate);
        if !(self.dt_critical > 0.0 && self.dt_critical.is_finite()) {
            return Err(Error::Specimen(format!(
                "critical time step {} is not positive: check the moduli and densities",
                self.dt_critical
            )));
        }
        self.set_dt(p.timestep_safety * self.dt_critical);
        Ok(())
    }

    /// Installs the aggregate bodies: their members are moved by their body, not by their
    /// own forces (zero inverse mass), and a rigid body's internal bonds are never computed.
    fn set_bodies(&mut self, bodies: Option<rigid::Bodies>) {
        let n = self.x.len();
        self.inv_mass.resize(n, 0.0);
        self.inv_inertia.resize(n, 0.0);
        for k in 0..n {
            let member = bodies
                .as_ref()
                .is_some_and(|bd| bd.body_of[k] != rigid::NO_BODY);
            (self.inv_mass[k], self.inv_inertia[k]) = if member {
                (0.0, 0.0)
            } else {
                self.free_inverse(k)
            };
        }
        self.bond_rigid = match &bodies {
            Some(bd) => self
                .bond_pairs
                .iter()
                .map(|&[i, j]| bd.same(i as usize, j as usize))
                .collect(),
            _ => Vec::new(),
        };
        self.bodies = bodies;
    }

    /// Chooses the build of the contact loop (default [`Kernel::Auto`]); results do not
    /// depend on it.
    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.kernel = kernel;
    }

    /// The name of the contact loop's build this engine runs (what [`Engine::set_kernel`]'s
    /// choice resolves to on this CPU).
    pub fn kernel(&self) -> &'static str {
        self.kernel.resolved()
    }

    /// Switches the contact loop's j-side prefetch (default on); results do not depend on it,
    /// only the time does (README, "Prefetching the j side").
    pub fn set_prefetch(&mut self, on: bool) {
        self.prefetch = on;
    }

    /// Switches the fused pass (default on: each chunk's particles are advanced right after
    /// its contacts, where the step allows it); results do not depend on it, only the time
    /// does (README, "The fused pass and a 32-byte history").
    pub fn set_fuse(&mut self, on: bool) {
        self.fuse = on;
    }

    /// Whether the steps fuse the integration into the contact pass: switched on and no
    /// aggregate bodies (then `stage_seconds`' contact stage holds most of the integration,
    /// and its integration stage the deferred particles).
    pub fn integration_fused(&self) -> bool {
        self.fuse && self.bodies.is_none() && self.split.is_none()
    }

    /// Time step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Critical time step estimate before the safety factor (s).
    pub fn critical_dt(&self) -> f64 {
        self.dt_critical
    }
    /// Overrides the time step (s). For experiments and tests; the safety factor is bypassed.
    pub fn set_dt(&mut self, dt: f64) {
        self.dt = dt;
    }
    /// Sets particle `k`'s half-step velocities (m/s, rad/s). Used to drive particles
    /// kinematically (tests, experiments): the next step's contact increments use exactly these.
    pub fn set_velocity(&mut self, k: usize, vx: f64, vy: f64, omega: f64) {
        self.vx[k] = vx;
        self.vy[k] = vy;
        self.omega[k] = omega;
    }
    /// Drives particle `k` kinematically at the given velocity (PFC `ball fix`): contact forces
    /// no longer change its motion until [`Engine::release`]. Used by tests and experiments.
    pub fn fix_velocity(&mut self, k: usize, vx: f64, vy: f64, omega: f64) {
        self.set_velocity(k, vx, vy, omega);
        self.inv_mass[k] = 0.0;
        self.inv_inertia[k] = 0.0;
    }
    /// Makes a fixed particle free again (its velocity is kept). A member of a rigid
    /// aggregate stays driven by its body.
    pub fn release(&mut self, k: usize) {
        if self
            .bodies
            .as_ref()
            .is_some_and(|b| b.body_of[k] != rigid::NO_BODY)
        {
            return;
        }
        (self.inv_mass[k], self.inv_inertia[k]) = self.free_inverse(k);
    }
    /// Selective mass scaling (`solver.selective_mass_scaling`): how many aggregate
    /// particles were made heavier, and the mass added as a fraction of the free aggregate
    /// particles' mass ((0, 0) when off or not needed).
    pub fn selective_mass(&self) -> (usize, f64) {
        self.selective_mass
    }
    /// The inverse mass and moment of inertia of particle `k` moving on its own (a disk).
    fn free_inverse(&self, k: usize) -> (f64, f64) {
        let (m, r) = (self.mass[k], self.radius[k]);
        (1.0 / m, 2.0 / (m * r * r))
    }
    /// Model time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }
    /// Number of particles.
    pub fn num_particles(&self) -> usize {
        self.x.len()
    }
    /// Contacts in the current list (particle pairs within the skin, plus intact bonds).
    pub fn num_contacts(&self) -> usize {
        self.contact_start[self.x.len()] as usize
    }
    /// Contact computations per step: every contact once.
    pub fn contact_updates_per_step(&self) -> usize {
        self.num_contacts()
    }
    /// Wall-clock seconds spent so far in (neighbour rebuilds, contact forces, platen contacts
    /// and break bookkeeping, gather and integration).
    pub fn stage_seconds(&self) -> [f64; 4] {
        self.stage_seconds
    }
    /// Number of rigid aggregate bodies (0 when `solver.rigid_aggregates` is off).
    pub fn num_rigid_bodies(&self) -> usize {
        self.bodies.as_ref().map_or(0, |b| b.len())
    }
    /// The rigid aggregate body particle `k` moves with, if any (every aggregate particle
    /// with `solver.rigid_aggregates`).
    pub fn aggregate_body(&self, k: usize) -> Option<usize> {
        self.bodies
            .as_ref()
            .map(|bd| bd.body_of[k])
            .filter(|&b| b != rigid::NO_BODY)
            .map(|b| b as usize)
    }
    /// Neighbour-list rebuilds so far (the first one at construction included).
    pub fn rebuild_count(&self) -> u64 {
        self.rebuilds
    }

    /// One explicit step: contacts -> forces -> gather -> damping -> integrate -> platens.
    pub fn step(&mut self) -> Result<()> {
        let t0 = Instant::now();
        if self.max_disp + self.platens.travel > 0.5 * self.skin {
            self.rebuild();
        }
        if self.energy.is_some() {
            self.energy_before();
        }
        let t1 = Instant::now();
        // Seconds in the contacts, platens and breaks, and integration stages.
        let [contacts, platens, integration] = if self.integration_fused() {
            // The platen slots first: the fused pass reads them as it advances the particles.
            self.wall_forces();
            let t2 = Instant::now();
            self.contact_pass_fused();
            let t3 = Instant::now();
            self.resolve_breaks();
            let t4 = Instant::now();
            self.finish_deferred()?;
            [t3 - t2, (t2 - t1) + (t4 - t3), t4.elapsed()]
        } else {
            self.contact_forces();
            self.exchange_slots();
            let t2 = Instant::now();
            self.wall_forces();
            if self.split.is_none() {
                // On several ranks the breaks travel with the exchange after the integration.
                self.resolve_breaks();
            }
            let t3 = Instant::now();
            self.gather_integrate()?;
            if self.bodies.is_some() {
                let members_max2 = self.integrate_bodies();
                self.max_disp = self.max_disp.max(members_max2.sqrt());
            }
            [t2 - t1, t3 - t2, t3.elapsed()]
        };
        for (acc, d) in self
            .stage_seconds
            .iter_mut()
            .zip([t1 - t0, contacts, platens, integration])
        {
            *acc += d.as_secs_f64();
        }
        if self.energy.is_some() {
            self.energy_after();
        }
        if self.platens.installed {
            let d = self.platens.velocity * self.dt;
            self.platens.bottom += d;
            self.platens.top -= d;
            self.platens.travel += d.abs();
        }
        if let Some(sw) = &mut self.sides {
            let d = sw.velocity * self.dt;
            sw.left += d;
            sw.right -= d;
            self.platens.travel += d.abs();
        }
        self.time += self.dt;
        self.step += 1;
        Ok(())
    }

    /// Installs rigid walls at `y = min(y - r)` and `y = max(y + r)` of the current particles.
    pub fn install_platens(&mut self) {
        self.synchronize_particles();
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for k in 0..self.x.len() {
            lo = lo.min(self.y[k] - self.radius[k]);
            hi = hi.max(self.y[k] + self.radius[k]);
        }
        self.platens = Platens {
            installed: true,
            bottom: lo,
            top: hi,
            velocity: self.platens.velocity,
            force: (0.0, 0.0),
            travel: 0.0,
        };
        self.caps.clear();
        if self.platen_cap > 0.0 {
            for side in 0..2u8 {
                for k in 0..self.x.len() {
                    let gap = self.platen_gap(side, k);
                    if gap < self.platen_cap {
                        self.caps.push(PlatenCap {
                            side,
                            particle: k as u32,
                            gap,
                        });
                    }
                }
            }
        }
        self.rebuild();
    }

    /// Installs rigid lateral walls at `x = min(x - r)` and `x = max(x + r)` of the current
    /// particles (frictionless as the platens are `platen_friction`), for the biaxial test.
    pub fn install_side_walls(&mut self) {
        self.synchronize_particles();
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for k in 0..self.x.len() {
            lo = lo.min(self.x[k] - self.radius[k]);
            hi = hi.max(self.x[k] + self.radius[k]);
        }
        self.sides = Some(SideWalls {
            left: lo,
            right: hi,
            ..SideWalls::default()
        });
        self.rebuild();
    }

    /// Each lateral wall moves inward at `v` (m/s; negative: outward). No-op without them.
    pub fn set_side_velocity(&mut self, v: f64) {
        if let Some(s) = &mut self.sides {
            s.velocity = v;
        }
    }

    /// (left x, right x) of the lateral walls (m), if installed.
    pub fn side_positions(&self) -> Option<(f64, f64)> {
        self.sides.map(|s| (s.left, s.right))
    }

    /// x-force the particles exert on the (left, right) wall (N), compression positive, and
    /// the sum of the normal stiffnesses of their contacts (N/m), for a servo's gain.
    pub fn side_forces(&self) -> ((f64, f64), f64) {
        let force = self.sides.map_or((0.0, 0.0), |s| s.force);
        let k: f64 = self
            .walls
            .iter()
            .filter(|w| w.side >= 2 && w.fn_ > 0.0)
            .map(|w| {
                let p = &self.props[self.particle_class[w.particle as usize] as usize];
                contact::wall::normal_stiffness(p.linear_modulus, THICKNESS)
            })
            .sum();
        (force, k)
    }

    /// The lateral walls' loaded contacts for a servo: their count, and the stiffness-weighted
    /// mean speed (m/s) at which their particles move away from their wall (the inward wall
    /// speed that keeps the walls' force), with the walls' own inward speed.
    pub fn side_contact_motion(&self) -> SideContactMotion {
        let (mut kv, mut ks, mut count) = (0.0, 0.0, 0);
        for w in self.walls.iter().filter(|w| w.side >= 2 && w.fn_ > 0.0) {
            let p = &self.props[self.particle_class[w.particle as usize] as usize];
            let k = contact::wall::normal_stiffness(p.linear_modulus, THICKNESS);
            let vx = self.vx[w.particle as usize];
            // Away from the left wall is +x, from the right one -x.
            kv += k * if w.side == 2 { vx } else { -vx };
            ks += k;
            count += 1;
        }
        SideContactMotion {
            count,
            contact_velocity: if ks > 0.0 { kv / ks } else { 0.0 },
            wall_velocity: self.sides.map_or(0.0, |s| s.velocity),
        }
    }

    /// The sum of the normal stiffnesses of both platens' loaded contacts (N/m), for a servo.
    pub fn platen_stiffness(&self) -> f64 {
        self.walls
            .iter()
            .filter(|w| w.side < 2 && w.fn_ > 0.0)
            .map(|w| {
                let p = &self.props[self.particle_class[w.particle as usize] as usize];
                contact::wall::normal_stiffness(p.linear_modulus, THICKNESS)
            })
            .sum()
    }

    /// Surface gap between particle `k` and the bottom (side 0) or top (side 1) platen.
    fn platen_gap(&self, side: u8, k: usize) -> f64 {
        platen_gap(&self.platens, side, self.y[k], self.radius[k])
    }

    /// Particles the platen cap touches from the start (0 with bare platens).
    pub fn capped_particles(&self) -> usize {
        self.caps.len()
    }

    /// Each platen moves towards the other at `v` (m/s).
    pub fn set_platen_velocity(&mut self, v: f64) {
        self.platens.velocity = v;
    }

    /// (bottom y, top y) of the platens (m).
    pub fn platen_positions(&self) -> (f64, f64) {
        (self.platens.bottom, self.platens.top)
    }

    /// y-force the particles exert on (bottom, top) platen (N), compression positive.
    pub fn platen_forces(&self) -> (f64, f64) {
        self.platens.force
    }

    /// Moves the bond-break events since the last call into `out`, in (step, i, j) order.
    pub fn drain_breaks(&mut self, out: &mut Vec<BreakEvent>) {
        out.append(&mut self.pending);
    }

    pub fn x(&self) -> &[f64] {
        self.assert_synced();
        &self.x
    }
    pub fn y(&self) -> &[f64] {
        self.assert_synced();
        &self.y
    }
    pub fn rotation(&self) -> &[f64] {
        self.assert_synced();
        &self.theta
    }
    /// Half-step velocities v(t - dt/2) of the last step.
    pub fn vx(&self) -> &[f64] {
        self.assert_synced();
        &self.vx
    }
    pub fn vy(&self) -> &[f64] {
        self.assert_synced();
        &self.vy
    }
    pub fn omega(&self) -> &[f64] {
        self.assert_synced();
        &self.omega
    }
    pub fn radius(&self) -> &[f64] {
        &self.radius
    }
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }
    /// Unbalanced (undamped) force and moment on each particle in the last step.
    pub fn forces(&self) -> (&[f64], &[f64], &[f64]) {
        self.assert_synced();
        (&self.fx, &self.fy, &self.torque)
    }

    /// Per specimen bond: 3 intact, 1 broken in tension, 2 broken in shear.
    pub fn bond_states(&self) -> &[u8] {
        &self.bond_state
    }

    /// Per specimen bond: normal force (compression +), shear force, moment; zeros if broken.
    /// Each slice must have one entry per bond (shorter slices are filled as far as they go).
    /// On several ranks a collective that fills them on rank 0 from each bond's owner (the
    /// other ranks' are zeros) without gathering the contact list.
    pub fn bond_forces(&mut self, normal: &mut [f32], shear: &mut [f32], moment: &mut [f32]) {
        for v in [&mut *normal, &mut *shear, &mut *moment] {
            v.fill(0.0);
        }
        self.visit_bond_forces(|k, f| {
            if let Some(v) = normal.get_mut(k) {
                *v = f.fn_ as f32;
            }
            if let Some(v) = shear.get_mut(k) {
                *v = f.fs as f32;
            }
            if let Some(v) = moment.get_mut(k) {
                *v = f.m as f32;
            }
        });
    }

    /// Bond `k`'s forces in f64 (zeros if broken).
    pub fn bond_force(&self, k: usize) -> BondForces {
        self.assert_contacts_here();
        if self.bond_state[k] == BOND_INTACT && !is_rigid_bond(&self.bond_rigid, k) {
            self.hist[self.bond_contact[k] as usize].bond
        } else {
            BondForces::default()
        }
    }

    /// Kinetic energy from the half-step velocities (J for thickness t).
    /// Summed in fixed chunks in chunk order, so that several ranks form it from their own
    /// particles with the same bits, without a synchronisation.
    pub fn kinetic_energy(&self) -> f64 {
        let term = |k: usize| {
            let r = self.radius[k];
            let inertia = 0.5 * self.mass[k] * r * r;
            0.5 * self.mass[k] * (self.vx[k] * self.vx[k] + self.vy[k] * self.vy[k])
                + 0.5 * inertia * self.omega[k] * self.omega[k]
        };
        if let Some([(e, _)]) = self.split_sums([(Over::Particles, &term)]) {
            return e;
        }
        self.in_order_sum(Over::Particles, term).0
    }

    /// Strain energy in all contact springs: linear parts, bonds and platen contacts (J).
    pub fn strain_energy(&self) -> f64 {
        self.assert_contacts_here();
        let mut e = 0.0;
        for c in 0..self.pairs.len() {
            let [i, j] = self.pairs[c];
            let (ri, rj) = (self.radius[i as usize], self.radius[j as usize]);
            let p = &self.props[self.class[c] as usize];
            let kn = contact::linear::normal_stiffness(p.linear_modulus, THICKNESS, ri, rj);
            let ks = contact::linear::shear_stiffness(kn, p.linear_stiffness_ratio);
            let gap = self.linear_gap(c);
            let fn_ = if gap < 0.0 { -kn * gap } else { 0.0 };
            e += contact::linear::energy(kn, ks, fn_, self.hist[c].fs);
            if self.flags[c] & FLAG_BONDED != 0 {
                let g = BondGeometry::new(p, THICKNESS, ri, rj);
                e += contact::parallel_bond::energy(&g, &self.hist[c].bond);
            }
        }
        for w in &self.walls {
            let p = &self.props[self.particle_class[w.particle as usize] as usize];
            let kn = contact::wall::normal_stiffness(p.linear_modulus, THICKNESS);
            let ks = contact::linear::shear_stiffness(kn, p.linear_stiffness_ratio);
            e += contact::linear::energy(kn, ks, w.fn_, w.fs);
        }
        e
    }

    /// Mean |unbalanced force| over particles / mean |contact force| over loaded contacts
    /// (PFC's mechanical ratio); 0 when no contact carries force. Contact forces are the
    /// stored bond and shear forces with the linear normal force at the current gap.
    /// On several ranks each forms its own particles' and contacts' part, with the same bits.
    pub fn unbalanced_force_ratio(&self) -> f64 {
        let n = self.x.len();
        let force = |k: usize| norm(self.fx[k], self.fy[k]);
        let contact_force = |c: usize| {
            let (fn_, fs) = self.contact_force_now(c);
            // Only loaded contacts count (a NaN force is left out, as before).
            let f = norm(fn_, fs);
            if f > 0.0 { f } else { 0.0 }
        };
        let split = self.split_sums([(Over::Particles, &force), (Over::Contacts, &contact_force)]);
        // A rigid aggregate counts once, with its net force; its members' own forces are not
        // out of balance.
        let unbalanced: f64 = match &self.bodies {
            None => {
                split.map_or_else(|| self.in_order_sum(Over::Particles, force).0, |s| s[0].0)
                    / n as f64
            }
            Some(bd) => {
                let free: f64 = (0..n)
                    .filter(|&k| bd.body_of[k] == rigid::NO_BODY)
                    .map(|k| self.fx[k].hypot(self.fy[k]))
                    .sum();
                let bodies: f64 = (0..bd.len()).map(|b| bd.fx[b].hypot(bd.fy[b])).sum();
                let n_free = bd.body_of.iter().filter(|&&b| b == rigid::NO_BODY).count();
                (free + bodies) / (n_free + bd.len()).max(1) as f64
            }
        };
        let (mut sum, mut count) = split.map_or_else(
            || self.in_order_sum(Over::Contacts, contact_force),
            |s| s[1],
        );
        for w in &self.walls {
            let f = w.fn_.hypot(w.fs);
            if f > 0.0 {
                sum += f;
                count += 1;
            }
        }
        if count == 0 || sum == 0.0 {
            0.0
        } else {
            unbalanced / (sum / count as f64)
        }
    }

    /// Surface gap of particles i and j (m).
    fn gap(&self, i: usize, j: usize) -> f64 {
        (self.x[j] - self.x[i]).hypot(self.y[j] - self.y[i]) - self.radius[i] - self.radius[j]
    }

    /// Gap of contact `c`'s linear part: the surface gap from its reference (m; the hot loop
    /// in `forces.rs` computes the same inline).
    fn linear_gap(&self, c: usize) -> f64 {
        let [i, j] = self.pairs[c];
        self.gap(i as usize, j as usize) - self.g0[c]
    }
}

/// The specimen's particles: some, not too many for the packed contact word, every array of
/// one length, every disk of positive finite radius at a finite place.
fn check_particles(specimen: &Specimen) -> Result<()> {
    let parts = &specimen.particles;
    let n = parts.len();
    if n == 0 {
        return Err(Error::Specimen("no particles".into()));
    }
    if n > J_INDEX as usize {
        return Err(Error::Specimen(format!("{n} particles is too many")));
    }
    for (k, field) in [
        ("x", parts.x.len()),
        ("y", parts.y.len()),
        ("radius", parts.radius.len()),
        ("phase", parts.phase.len()),
    ] {
        if field != n {
            return Err(Error::Specimen(format!(
                "particle arrays differ in length: {k} has {field}, x has {n}"
            )));
        }
    }
    for k in 0..n {
        let r = parts.radius[k];
        if !(r > 0.0 && r.is_finite() && parts.x[k].is_finite() && parts.y[k].is_finite()) {
            return Err(Error::Specimen(format!(
                "particle {k}: radius {r} at ({}, {}) is not a positive finite disk",
                parts.x[k], parts.y[k]
            )));
        }
    }
    Ok(())
}

/// The specimen's bonds as (lower, higher) particle pairs, and the bond ids sorted by pair;
/// refused when a bond joins a particle to itself or to one that does not exist, or two bonds
/// join the same pair.
fn check_bonds(specimen: &Specimen) -> Result<(Vec<[u32; 2]>, Vec<u32>)> {
    let n = specimen.particles.len();
    let b = &specimen.bonds;
    if b.j.len() != b.i.len() || b.class.len() != b.i.len() {
        return Err(Error::Specimen("bond arrays differ in length".into()));
    }
    let mut bond_pairs = Vec::with_capacity(b.len());
    for k in 0..b.len() {
        let (i, j) = (b.i[k], b.j[k]);
        if i == j || i as usize >= n || j as usize >= n {
            return Err(Error::Specimen(format!(
                "bond {k} joins particles {i} and {j} of {n}"
            )));
        }
        bond_pairs.push([i.min(j), i.max(j)]);
    }
    let mut bond_sorted: Vec<u32> = (0..b.len() as u32).collect();
    bond_sorted.sort_by_key(|&k| bond_pairs[k as usize]);
    for w in bond_sorted.windows(2) {
        if bond_pairs[w[0] as usize] == bond_pairs[w[1] as usize] {
            return Err(Error::Specimen(format!(
                "bonds {} and {} join the same pair {:?}",
                w[0], w[1], bond_pairs[w[0] as usize]
            )));
        }
    }
    Ok((bond_pairs, bond_sorted))
}

/// Per particle: its mass (`rho pi r^2 t`, the phase's scaled density) and the contact class
/// of its own material (aggregate or mortar).
fn particle_masses(specimen: &Specimen, p: &EngineParams) -> (Vec<f64>, Vec<u8>) {
    let parts = &specimen.particles;
    let n = parts.len();
    let (rho_mortar, rho_aggregate) = p.densities();
    let mut mass = Vec::with_capacity(n);
    let mut particle_class = Vec::with_capacity(n);
    for k in 0..n {
        let r = parts.radius[k];
        let (rho, cls) = match parts.phase[k] {
            Phase::Mortar => (rho_mortar, ContactClass::Mortar),
            Phase::Aggregate => (rho_aggregate, ContactClass::Aggregate),
        };
        let m = rho * std::f64::consts::PI * r * r * THICKNESS;
        mass.push(m);
        particle_class.push(cls as u8);
    }
    (mass, particle_class)
}

/// Bond `k` lies inside one rigid aggregate, so it is never a contact (`bond_rigid` is empty
/// when aggregates are deformable).
fn is_rigid_bond(bond_rigid: &[bool], k: usize) -> bool {
    bond_rigid.get(k).copied().unwrap_or(false)
}

/// |(a, b)| without `hypot`'s guard against overflow, which forces and lengths here never
/// come near; `hypot` is a library call that took most of the ratio's time.
#[inline]
fn norm(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

impl Engine {
    /// The terms a sum over `over` takes from particle chunk `q`: its particles, or the
    /// contacts whose i lies in it.
    fn sum_items(&self, over: Over, q: usize) -> std::ops::Range<usize> {
        let n = self.x.len();
        let (a, b) = (q * PARTICLE_CHUNK, ((q + 1) * PARTICLE_CHUNK).min(n));
        match over {
            Over::Particles => a..b,
            Over::Contacts => self.contacts_from(a)..self.contacts_from(b),
        }
    }

    /// Where particle p's contacts start in this rank's contact arrays.
    fn contacts_from(&self, p: usize) -> usize {
        self.contact_start[p] as usize - self.cbase
    }

    /// The own chunks' contacts, in the whole specimen's numbering.
    fn own_contacts(&self) -> [usize; 2] {
        self.own_particles().map(|p| self.contact_start[p] as usize)
    }

    /// Each chunk's partial of `f` over `over` (its sum and how many terms are positive) for
    /// particle chunks `q0..q1`, in chunk order, formed in parallel.
    fn chunk_partials<F: Fn(usize) -> f64 + Sync + ?Sized>(
        &self,
        over: Over,
        [q0, q1]: [usize; 2],
        f: &F,
        out: &mut Vec<(f64, usize)>,
    ) {
        use rayon::prelude::*;
        debug_assert!(
            q0 == q1 || self.sum_items(Over::Contacts, q1 - 1).end <= self.pairs.len(),
            "the chunks' contacts lie in the arrays"
        );
        out.clear();
        out.par_extend(
            (q0..q1)
                .into_par_iter()
                .map(|q| chunk_sum(self.sum_items(over, q).map(f))),
        );
    }

    /// The sum of `f` over every particle or contact and how many terms are positive: each
    /// particle chunk's terms (its particles, or the contacts whose i lies in it) added in
    /// order from zero, then the chunks' sums in chunk order. The same bits whatever the
    /// thread count, and on several ranks, which hold whole chunks, each forms its own
    /// chunks' partials ([`Engine::split_sums`]).
    fn in_order_sum(&self, over: Over, f: impl Fn(usize) -> f64 + Sync) -> (f64, usize) {
        let mut partials = Vec::new();
        let chunks = self.x.len().div_ceil(PARTICLE_CHUNK);
        self.chunk_partials(over, [0, chunks], &f, &mut partials);
        fold_partials(&partials)
    }
}

/// Chunk partials added in order from zero.
fn fold_partials(partials: &[(f64, usize)]) -> (f64, usize) {
    partials
        .iter()
        .fold((0.0, 0), |(s, c), &(ps, pc)| (s + ps, c + pc))
}

/// One chunk's sum in order from zero and how many of its values are positive: the partial
/// of [`Engine::in_order_sum`].
fn chunk_sum(values: impl Iterator<Item = f64>) -> (f64, usize) {
    values.fold((0.0, 0), |(s, c), v| (s + v, c + usize::from(v > 0.0)))
}

/// Bounding box of the disks (xmin, xmax, ymin, ymax).
fn bbox(x: &[f64], y: &[f64], r: &[f64]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for k in 0..x.len() {
        b.0 = b.0.min(x[k] - r[k]);
        b.1 = b.1.max(x[k] + r[k]);
        b.2 = b.2.min(y[k] - r[k]);
        b.3 = b.3.max(y[k] + r[k]);
    }
    b
}
