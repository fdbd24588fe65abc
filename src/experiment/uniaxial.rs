//! The uniaxial compression test: settle the bonded specimen, install the platens, load at
//! the pipeline's platen velocity (ramped from zero), record the run, and stop when the
//! post-peak stress has fallen below a fraction of the peak, at the maximum strain, or when
//! interrupted. The recorder is always left finishable: every error path returns after the
//! last complete step so the caller can close the log. The other kinds run this loop with
//! their own boundary condition and stress: the Brazilian test ([`super::brazilian`]), direct
//! tension ([`super::tension`]) and the biaxial test ([`super::biaxial`]).
//!
//! Checkpoints (`recording.checkpoint_every_*`, and on interrupt) are taken in the loading
//! phase only (settling is short), after a complete step and its messages: the solver state
//! plus the loop state below (`Loading`, outcome counts, recorder counters). [`resume`]
//! rebuilds both and enters the same loop, so the continuation is bitwise the same run.
use super::biaxial;
use super::brazilian::splitting_stress;
use super::checkpoint;
use super::measure::{LateralGauge, axial_strain, axial_stress};
use super::tension::Grips;
use crate::config::{ExperimentKind, LoadedPipeline, Pipeline};
use crate::engine::{BreakEvent, Engine, EngineParams, FailureMode, Kernel, THICKNESS};
use crate::error::{Error, Result};
use crate::material::N_CLASSES;
use crate::progress::{Progress, Status};
use crate::proto;
use crate::ranks::World;
use crate::record::Recorder;
use crate::specimen::Specimen;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum EndReason {
    /// Post-peak stress fell below `stop_post_peak_fraction` of the peak.
    Failed,
    /// Reached `experiment.max_strain`.
    MaxStrain,
    /// Ctrl-C / SIGTERM.
    Interrupted,
    /// The solver diverged; the message says where and why.
    Diverged(String),
}

impl EndReason {
    /// The string stored in the log's RunInfo.
    pub fn label(&self) -> String {
        match self {
            EndReason::Failed => "completed".into(),
            EndReason::MaxStrain => "max_strain".into(),
            EndReason::Interrupted => "interrupted".into(),
            EndReason::Diverged(m) => format!("diverged: {m}"),
        }
    }
}

/// What the run reports back.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    pub steps: u64,
    /// Wall-clock seconds of the whole run, earlier segments of a resumed run included.
    pub wall_seconds: f64,
    pub timestep: f64,
    /// The build of the contact loop that ran.
    pub kernel: &'static str,
    /// Selective mass scaling: aggregate particles made heavier, and the mass added as a
    /// fraction of the free aggregate particles' (`solver.selective_mass_scaling`).
    pub selective_mass: (usize, f64),
    pub peak_stress_mpa: f64,
    pub peak_strain: f64,
    pub cracks: u64,
    pub end: EndReason,
    pub stress_samples: u64,
    pub particle_frames: u64,
    pub bond_frames: u64,
    /// Checkpoints written by this process, the size of the last one (bytes on disk) and the
    /// seconds spent writing them.
    pub checkpoints: u64,
    pub checkpoint_bytes: u64,
    pub checkpoint_seconds: f64,
    /// Where this process's time went: wall seconds in neighbour rebuilds, contact forces,
    /// platens and breaks, gather and integration ([`Engine::stage_seconds`]), and its wall
    /// seconds from the solver's set-up to the end (the rest is set-up, sampling and
    /// recording).
    pub stage_seconds: [f64; 4],
    pub segment_seconds: f64,
    /// Neighbour-list rebuilds of the whole run, earlier segments included.
    pub rebuilds: u64,
}

impl RunOutcome {
    fn new(engine: &Engine) -> RunOutcome {
        RunOutcome {
            steps: 0,
            wall_seconds: 0.0,
            timestep: engine.dt(),
            kernel: engine.kernel(),
            selective_mass: engine.selective_mass(),
            peak_stress_mpa: 0.0,
            peak_strain: 0.0,
            cracks: 0,
            end: EndReason::MaxStrain,
            stress_samples: 0,
            particle_frames: 0,
            bond_frames: 0,
            checkpoints: 0,
            checkpoint_bytes: 0,
            checkpoint_seconds: 0.0,
            stage_seconds: [0.0; 4],
            segment_seconds: 0.0,
            rebuilds: 0,
        }
    }
}

/// Steps between the unbalanced-ratio checks of the relaxed specimen's settling.
const EQUILIBRIUM_CHECK_EVERY: u64 = 100;

/// Steps `engine` until its unbalanced-force ratio is at most `ratio` (checked every
/// `EQUILIBRIUM_CHECK_EVERY` steps), `max_steps` pass, or `interrupt` is set; returns the
/// steps run. The relaxed specimen's settling before the platens.
pub fn settle_to_ratio(
    engine: &mut Engine,
    ratio: f64,
    max_steps: u64,
    interrupt: &std::sync::atomic::AtomicBool,
) -> Result<u64> {
    let mut n = 0u64;
    loop {
        engine.synchronize_particles();
        if n >= max_steps || engine.unbalanced_force_ratio() <= ratio {
            break;
        }
        for _ in 0..EQUILIBRIUM_CHECK_EVERY {
            engine.step()?;
        }
        n += EQUILIBRIUM_CHECK_EVERY;
        if interrupted(engine, interrupt) {
            break;
        }
    }
    Ok(n)
}

/// Whether any rank's signal handler has set its flag: every rank gets the same answer at the
/// same step (on one rank, the flag).
fn interrupted(engine: &mut Engine, interrupt: &AtomicBool) -> bool {
    let [any] = engine.agree([interrupt.load(Ordering::Relaxed)]);
    any
}

/// The ranks the run spans where it spans several; refused for the direct tension test,
/// whose grips read particles every step that a rank does not hold, and with energy tracking.
fn run_ranks(p: &Pipeline, opts: &RunOptions) -> Result<World> {
    let Some(comm) = &opts.ranks else {
        return Ok(None);
    };
    if p.experiment.kind == ExperimentKind::DirectTension {
        return Err(Error::Ranks {
            ranks: comm.size(),
            key: "experiment.kind".into(),
            got: "\"direct_tension\"".into(),
            allowed: "the grips run on one rank only".into(),
        });
    }
    if p.recording.energy {
        return Err(crate::engine::energy_refused(comm.size()));
    }
    Ok(Some(comm.clone()))
}

/// A new run's engine, split over the ranks from its first neighbour search where it spans
/// several.
fn new_engine(specimen: &Specimen, p: &Pipeline, opts: &RunOptions) -> Result<Engine> {
    let params = EngineParams::from_pipeline(p);
    match run_ranks(p, opts)? {
        Some(comm) => Engine::new_split(specimen, &params, comm),
        None => Engine::new(specimen, &params),
    }
}

/// Run options that are not part of the pipeline.
pub struct RunOptions {
    pub quiet: bool,
    /// Set by the signal handler; checked after every step.
    pub interrupt: Arc<AtomicBool>,
    /// Where to write the checkpoint (`recording.checkpoint_every_*` say when, and on
    /// interrupt); `None` writes none whatever the pipeline says (on several ranks, all but
    /// rank 0: its checkpoint holds the whole state).
    pub checkpoint: Option<PathBuf>,
    /// The ranks the run spans (`mpirun -n N`); `None` on one process.
    pub ranks: World,
    /// The build of the contact loop ([`Kernel::Auto`]: the fastest the CPU has); the results
    /// are the same bits with any.
    pub kernel: Kernel,
}

impl RunOptions {
    /// No progress output, no interrupt source, no checkpoints: for tests and embedded use.
    pub fn quiet() -> RunOptions {
        RunOptions {
            quiet: true,
            interrupt: Arc::new(AtomicBool::new(false)),
            checkpoint: None,
            ranks: None,
            kernel: Kernel::Auto,
        }
    }
}

struct Counters {
    total: u64,
    tensile: u64,
    shear: u64,
    by_class: [u64; N_CLASSES],
}

/// The loading loop's state carried from one step to the next (what a checkpoint saves
/// besides the solver).
struct Loading {
    start_step: u64,
    h0: f64,
    /// Positions and rotations at the start of loading (frames store displacements).
    x_ref: Vec<f64>,
    y_ref: Vec<f64>,
    rot_ref: Vec<f64>,
    /// Derived from `x_ref`, `y_ref` and the radii, so not saved.
    gauge: LateralGauge,
    /// Direct tension: the particles the grips carry (derived from `y_ref`, not saved).
    grips: Option<Grips>,
    counters: Counters,
    /// Broken bonds per particle, for the viz damage field.
    damage: Vec<f32>,
    /// Cracks since the last `/viz/cracks` message.
    crack_batch: Vec<proto::Crack>,
    peak: f64,
    rate_factor: f64,
    cracks_at_window_start: u64,
}

impl Loading {
    /// The state at the first loading step: references from the settled specimen.
    fn start(engine: &Engine, specimen: &Specimen, p: &Pipeline) -> Loading {
        let (b0, t0) = engine.platen_positions();
        let x_ref = engine.x().to_vec();
        let y_ref = engine.y().to_vec();
        let gauge = LateralGauge::new(&x_ref, &y_ref, &specimen.particles.radius, 5, 3);
        let grips = grips_of(p, &y_ref, specimen);
        Loading {
            start_step: engine.step_count(),
            // Direct tension: the strain is the grips' separation change over the free
            // length between them.
            h0: grips.as_ref().map_or(t0 - b0, |g| g.free_length(&y_ref)),
            grips,
            rot_ref: engine.rotation().to_vec(),
            x_ref,
            y_ref,
            gauge,
            counters: Counters {
                total: 0,
                tensile: 0,
                shear: 0,
                by_class: [0; N_CLASSES],
            },
            damage: vec![0f32; specimen.particles.len()],
            crack_batch: Vec::new(),
            peak: 0.0,
            rate_factor: 1.0,
            cracks_at_window_start: 0,
        }
    }

    fn save(&self, o: &RunOutcome, wall_seconds: f64, rec: &Recorder) -> proto::LoopState {
        proto::LoopState {
            start_step: self.start_step,
            h0: self.h0,
            x_ref: self.x_ref.clone(),
            y_ref: self.y_ref.clone(),
            rot_ref: self.rot_ref.clone(),
            cracks_total: self.counters.total,
            cracks_tensile: self.counters.tensile,
            cracks_shear: self.counters.shear,
            cracks_by_class: self.counters.by_class.to_vec(),
            damage: self.damage.clone(),
            crack_batch: self.crack_batch.clone(),
            peak_stress_mpa: self.peak,
            peak_strain: o.peak_strain,
            rate_factor: self.rate_factor,
            cracks_at_window_start: self.cracks_at_window_start,
            stress_samples: o.stress_samples,
            particle_frames: o.particle_frames,
            bond_frames: o.bond_frames,
            wall_seconds,
            recorder: Some(rec.state()),
        }
    }

    /// The saved state, checked against the specimen; fills the outcome's running counts.
    fn restore(
        s: &proto::LoopState,
        specimen: &Specimen,
        p: &Pipeline,
        o: &mut RunOutcome,
    ) -> Result<Loading> {
        let n = specimen.particles.len();
        for (name, len) in [
            ("x_ref", s.x_ref.len()),
            ("y_ref", s.y_ref.len()),
            ("rot_ref", s.rot_ref.len()),
            ("damage", s.damage.len()),
        ] {
            if len != n {
                return Err(Error::Other(format!(
                    "saved loop state does not fit the specimen: `{name}` has {len} entries, \
                     the specimen {n} particles"
                )));
            }
        }
        let by_class: [u64; N_CLASSES] = s.cracks_by_class.as_slice().try_into().map_err(|_| {
            Error::Other(format!(
                "saved loop state: {} crack classes, expected {N_CLASSES}",
                s.cracks_by_class.len()
            ))
        })?;
        o.peak_stress_mpa = s.peak_stress_mpa;
        o.peak_strain = s.peak_strain;
        o.cracks = s.cracks_total;
        o.stress_samples = s.stress_samples;
        o.particle_frames = s.particle_frames;
        o.bond_frames = s.bond_frames;
        Ok(Loading {
            start_step: s.start_step,
            h0: s.h0,
            gauge: LateralGauge::new(&s.x_ref, &s.y_ref, &specimen.particles.radius, 5, 3),
            grips: grips_of(p, &s.y_ref, specimen),
            x_ref: s.x_ref.clone(),
            y_ref: s.y_ref.clone(),
            rot_ref: s.rot_ref.clone(),
            counters: Counters {
                total: s.cracks_total,
                tensile: s.cracks_tensile,
                shear: s.cracks_shear,
                by_class,
            },
            damage: s.damage.clone(),
            crack_batch: s.crack_batch.clone(),
            peak: s.peak_stress_mpa,
            rate_factor: s.rate_factor,
            cracks_at_window_start: s.cracks_at_window_start,
        })
    }
}

/// Most steps of a biaxial test's isotropic confinement before its loading.
const CONFINE_STEPS: u64 = 50_000;

/// A biaxial test's confining stress (Pa) and its walls' largest servo velocity (m/s): ten
/// times the platen velocity.
fn biaxial_servo(p: &Pipeline) -> (f64, f64) {
    let e = &p.experiment;
    (e.confining_stress_mpa * 1e6, 10.0 * e.platen_velocity_m_s)
}

/// The grips of a direct tension test on `specimen` with reference heights `y_ref`.
fn grips_of(p: &Pipeline, y_ref: &[f64], specimen: &Specimen) -> Option<Grips> {
    (p.experiment.kind == ExperimentKind::DirectTension).then(|| {
        Grips::new(
            y_ref,
            &specimen.particles.radius,
            p.experiment.grip_band_mm * 1e-3,
        )
    })
}

/// When and where checkpoints go, and what identifies the run.
struct Checkpointer {
    path: PathBuf,
    identity: u64,
    segment: u32,
    every_steps: u64,
    every: Option<Duration>,
    last: Instant,
}

impl Checkpointer {
    fn new(opts: &RunOptions, lp: &LoadedPipeline, identity: u64, segment: u32) -> Option<Self> {
        let r = &lp.pipeline.recording;
        let path = opts.checkpoint.clone()?;
        Some(Checkpointer {
            path,
            identity,
            segment,
            every_steps: r.checkpoint_every_steps,
            every: (r.checkpoint_every_seconds > 0.0)
                .then(|| Duration::from_secs_f64(r.checkpoint_every_seconds)),
            last: Instant::now(),
        })
    }

    /// Whether a checkpoint is due after `done` loading steps.
    fn due(&self, done: u64) -> bool {
        (self.every_steps > 0 && done.is_multiple_of(self.every_steps))
            || self.every.is_some_and(|d| self.last.elapsed() >= d)
    }
}

/// The parts of a run that do not change from step to step.
struct Ctx<'a> {
    specimen: &'a Specimen,
    lp: &'a LoadedPipeline,
    opts: &'a RunOptions,
    started: Instant,
    /// Wall-clock seconds of earlier segments.
    prior_wall: f64,
}

impl Ctx<'_> {
    fn wall_seconds(&self) -> f64 {
        self.prior_wall + self.started.elapsed().as_secs_f64()
    }
}

/// The identity of the run a checkpoint belongs to: the hash of its `/specimen` message.
fn run_identity(specimen: &Specimen, lp: &LoadedPipeline) -> u64 {
    use prost::Message;
    crate::record::chain::identity(&super::specimen_message(specimen, lp).encode_to_vec())
}

/// Run the test on `specimen`, writing every channel into `rec` (the caller writes
/// `/specimen` before and finishes the recorder after).
pub fn run(
    specimen: &Specimen,
    lp: &LoadedPipeline,
    rec: &mut Recorder,
    opts: &RunOptions,
) -> Result<RunOutcome> {
    let p = &lp.pipeline;
    let load = &p.experiment;
    let started = Instant::now();
    let mut engine = new_engine(specimen, p, opts)?;
    engine.set_kernel(opts.kernel);
    engine.set_energy_tracking(p.recording.energy)?;
    let mut outcome = RunOutcome::new(&engine);
    let ctx = Ctx {
        specimen,
        lp,
        opts,
        started,
        prior_wall: 0.0,
    };

    let mut breaks: Vec<BreakEvent> = Vec::new();
    let mut progress = Progress::new(opts.quiet, load.max_strain);

    // Settle: the locked-in contact forces relax against the new bonds.
    for _ in 0..load.settle_steps {
        if let Err(e) = engine.step() {
            return finish_diverged(outcome, e, &ctx, &progress, None);
        }
        if interrupted(&mut engine, &opts.interrupt) {
            outcome.end = EndReason::Interrupted;
            return Ok(finish(outcome, &engine, &ctx, &progress));
        }
    }
    if p.packing.relaxed() {
        // The relaxed genesis leaves locked-in forces the released specimen has to settle
        // against: on to equilibrium before the platens (`packing.unbalanced_ratio`).
        let extra = match settle_to_ratio(
            &mut engine,
            p.packing.unbalanced_ratio,
            p.packing.max_cycles,
            &opts.interrupt,
        ) {
            Ok(n) => n,
            Err(e) => return finish_diverged(outcome, e, &ctx, &progress, None),
        };
        if interrupted(&mut engine, &opts.interrupt) {
            outcome.end = EndReason::Interrupted;
            return Ok(finish(outcome, &engine, &ctx, &progress));
        }
        progress.println(&format!(
            "settled {} steps more to an unbalanced ratio of {:.2e}",
            extra,
            engine.unbalanced_force_ratio()
        ));
    }
    engine.synchronize_particles();
    let ratio = engine.unbalanced_force_ratio();
    // On several ranks every rank sends rank 0 its bonds' forces, and rank 0 alone speaks.
    let locked = engine.bond_stress_state();
    progress.println(&format!(
        "load start: unbalanced ratio {:.2e}; bond sigma {:.3} +- {:.3} MPa (mortar \
         sigma_c {} MPa); failure index mean {:.3e} sd {:.3e} max {:.3e}, {} of {} bonds \
         >= 0.5",
        ratio,
        locked.sigma_mean_pa * 1e-6,
        locked.sigma_sd_pa * 1e-6,
        p.materials.mortar.tensile_strength_mpa,
        locked.index_mean,
        locked.index_sd,
        locked.index_max,
        locked.index_above_half,
        locked.intact_bonds
    ));
    // Bonds that break while settling are part of the specimen, not of the test; drop them
    // from the crack stream but keep them out of the loading counts.
    engine.drain_breaks(&mut breaks);
    let settle_breaks = breaks.len();
    breaks.clear();
    if settle_breaks > 0 {
        progress.println(&format!("{settle_breaks} bonds broke while settling"));
    }

    // Direct tension pulls on grips instead of pushing with platens.
    if load.kind != ExperimentKind::DirectTension {
        engine.install_platens();
    }
    if load.kind == ExperimentKind::Biaxial {
        engine.install_side_walls();
        let (sigma3, v_max) = biaxial_servo(p);
        match biaxial::confine(&mut engine, sigma3, specimen.width, v_max, CONFINE_STEPS) {
            Ok(n) => progress.println(&format!("confined to {} MPa in {n} steps", sigma3 * 1e-6)),
            Err(e) => return finish_diverged(outcome, e, &ctx, &progress, None),
        }
    }
    engine.synchronize_particles();
    let mut st = Loading::start(&engine, specimen, p);
    // Its particles are read every stress sample, which needs no synchronisation.
    engine.watch(st.gauge.particles());
    let identity = if opts.checkpoint.is_some() {
        run_identity(specimen, lp)
    } else {
        0
    };
    let ck = Checkpointer::new(opts, lp, identity, 0);
    loading(&mut engine, &mut st, outcome, &ctx, rec, &mut progress, ck)
}

/// Continue the run saved in `ck` (from `checkpoint::prepare_resume`) in the recorder `rec`
/// of segment `segment`, whose `/specimen` the caller has written. The continuation's states,
/// cracks and samples are bitwise those of the run that was not interrupted.
pub fn resume(
    specimen: &Specimen,
    lp: &LoadedPipeline,
    rec: &mut Recorder,
    opts: &RunOptions,
    ck: &proto::Checkpoint,
    segment: u32,
) -> Result<RunOutcome> {
    let started = Instant::now();
    let p = &lp.pipeline;
    let (Some(saved_engine), Some(saved_loop)) = (&ck.engine, &ck.run) else {
        return Err(Error::Other(
            "checkpoint without solver or loop state".into(),
        ));
    };
    let mut engine = Engine::restore(specimen, &EngineParams::from_pipeline(p), saved_engine)?;
    engine.set_kernel(opts.kernel);
    // The cumulative terms start again at the resume (they are not in the checkpoint).
    engine.set_energy_tracking(p.recording.energy)?;
    // Any rank count: every rank restores the whole state, then takes its share.
    if let Some(comm) = run_ranks(p, opts)? {
        engine.distribute(comm)?;
    }
    let mut outcome = RunOutcome::new(&engine);
    let mut st = Loading::restore(saved_loop, specimen, p, &mut outcome)?;
    engine.watch(st.gauge.particles());
    let step = engine.step_count();
    if step <= st.start_step {
        return Err(Error::Other(format!(
            "checkpoint at step {step} is not in the loading phase (which starts after step {})",
            st.start_step
        )));
    }
    if let Some(r) = &saved_loop.recorder {
        rec.continue_from(r);
    }
    // The frame the checkpointed step wrote periodically (its k is the loading step index
    // before that step); any other frame of that step in the earlier segment is its end frame.
    let k = step - 1 - st.start_step;
    rec.write_segment(&proto::Segment {
        index: segment,
        checkpoint_step: step,
        particle_frames_at_checkpoint: u32::from(k.is_multiple_of(p.recording.particles_every)),
        identity: ck.identity,
    })?;
    let ctx = Ctx {
        specimen,
        lp,
        opts,
        started,
        prior_wall: saved_loop.wall_seconds,
    };
    let mut progress = Progress::new(opts.quiet, p.experiment.max_strain);
    progress.println(&format!("resuming at step {step} (segment {segment})"));
    let ckp = Checkpointer::new(opts, lp, ck.identity, segment);
    loading(&mut engine, &mut st, outcome, &ctx, rec, &mut progress, ckp)
}

/// Saves the solver and loop state after the current step (the log flushed first, so that
/// everything up to this step survives a kill).
fn write_checkpoint(
    c: &mut Checkpointer,
    engine: &Engine,
    st: &Loading,
    outcome: &mut RunOutcome,
    ctx: &Ctx,
    rec: &mut Recorder,
    progress: &Progress,
) -> Result<()> {
    rec.flush_to_disk()?;
    let ck = proto::Checkpoint {
        version: checkpoint::FORMAT_VERSION,
        itzdem_version: env!("CARGO_PKG_VERSION").into(),
        identity: c.identity,
        pipeline_toml: ctx.lp.text.clone(),
        seed: ctx.lp.pipeline.seed,
        segment: c.segment,
        engine: Some(engine.save_state()),
        run: Some(st.save(outcome, ctx.wall_seconds(), rec)),
    };
    let w = checkpoint::write(&c.path, &ck)?;
    c.last = Instant::now();
    outcome.checkpoints += 1;
    outcome.checkpoint_bytes = w.bytes;
    outcome.checkpoint_seconds += w.seconds;
    progress.println(&format!(
        "checkpoint at step {}: {:.1} MB in {:.2} s",
        engine.step_count(),
        w.bytes as f64 / 1e6,
        w.seconds
    ));
    Ok(())
}

/// The buffers the loading loop reuses from step to step, and what it derives once from the
/// specimen for the viz channels.
struct Scratch {
    breaks: Vec<BreakEvent>,
    frame: proto::ParticleFrame,
    bond_frame: proto::BondFrame,
    bf_normal: Vec<f32>,
    bf_shear: Vec<f32>,
    bf_moment: Vec<f32>,
    /// Broken fraction of each particle's bonds (the viz damage field).
    dmg: Vec<f32>,
    bonds_per_particle: Vec<u32>,
    phase_u8: Vec<u8>,
}

impl Scratch {
    /// `writes`: this process writes the log (the bond frames' buffers are empty where it
    /// does not: the other ranks only send their bonds' forces).
    fn new(specimen: &Specimen, writes: bool) -> Scratch {
        let n = specimen.particles.len();
        let n_bonds = if writes { specimen.bonds.len() } else { 0 };
        let mut bonds_per_particle = vec![0u32; n];
        for (&i, &j) in specimen.bonds.i.iter().zip(&specimen.bonds.j) {
            bonds_per_particle[i as usize] += 1;
            bonds_per_particle[j as usize] += 1;
        }
        Scratch {
            breaks: Vec::new(),
            frame: proto::ParticleFrame::default(),
            bond_frame: proto::BondFrame::default(),
            bf_normal: vec![0f32; n_bonds],
            bf_shear: vec![0f32; n_bonds],
            bf_moment: vec![0f32; n_bonds],
            dmg: Vec::with_capacity(n),
            bonds_per_particle,
            phase_u8: specimen
                .particles
                .phase
                .iter()
                .map(|&ph| ph as u8)
                .collect(),
        }
    }
}

/// Steps per wall-clock second for the progress line, measured over at least a second.
struct StepRate {
    since: Instant,
    since_step: u64,
    per_second: f64,
}

impl StepRate {
    fn new(step: u64) -> StepRate {
        StepRate {
            since: Instant::now(),
            since_step: step,
            per_second: 0.0,
        }
    }

    /// The rate at `step`, renewed when more than a second has passed.
    fn at(&mut self, step: u64) -> f64 {
        let dt_wall = self.since.elapsed().as_secs_f64();
        if dt_wall > 1.0 {
            self.per_second = (step - self.since_step) as f64 / dt_wall;
            self.since = Instant::now();
            self.since_step = step;
        }
        self.per_second
    }
}

/// What one loading step measured, after the step.
struct Sample {
    step: u64,
    time: f64,
    strain: f64,
    /// Axial stress (Pa), the stress the loop follows (MPa; see [`measure`]), the axial and
    /// the splitting stress (MPa, 0 but in the Brazilian test), and the platen forces
    /// (bottom, top).
    stress: f64,
    stress_mpa: f64,
    axial_mpa: f64,
    splitting_mpa: f64,
    tensile_mpa: f64,
    confining_mpa: f64,
    forces: (f64, f64),
    velocity: f64,
}

/// The platen velocity of loading step `k`: the ramp, and the adaptive rate's factor, which
/// is updated at each window boundary after the ramp.
fn platen_velocity(
    engine: &mut Engine,
    st: &mut Loading,
    p: &crate::config::Pipeline,
    k: u64,
) -> f64 {
    let load = &p.experiment;
    let adaptive = &p.solver.adaptive_rate;
    let ramp = if load.ramp_steps == 0 {
        1.0
    } else {
        ((k + 1) as f64 / load.ramp_steps as f64).min(1.0)
    };
    if adaptive.enabled && k > load.ramp_steps && k.is_multiple_of(adaptive.window_steps) {
        let quiet = st.counters.total == st.cracks_at_window_start;
        let settled =
            adaptive.base_after_breaks > 0 && st.counters.total >= adaptive.base_after_breaks;
        st.rate_factor = if !quiet || settled {
            1.0
        } else if engine.unbalanced_force_ratio() < adaptive.unbalanced_max {
            (st.rate_factor * adaptive.growth).min(adaptive.max_factor)
        } else {
            st.rate_factor
        };
        st.cracks_at_window_start = st.counters.total;
    }
    load.platen_velocity_m_s * ramp * st.rate_factor
}

/// Strain, stress and the peak after the step just taken. The stress the loop follows (peak,
/// stop rule, progress) is the axial stress, for the Brazilian test the splitting stress, in
/// direct tension the tensile stress (with the elongation as the strain).
fn measure(
    engine: &Engine,
    st: &mut Loading,
    outcome: &mut RunOutcome,
    (width, kind): (f64, ExperimentKind),
    velocity: f64,
) -> Sample {
    let thickness = THICKNESS;
    let (strain, (fb, ft)) = match &st.grips {
        Some(g) => (g.elongation(engine, &st.y_ref) / st.h0, g.forces(engine)),
        None => {
            let (bot, top) = engine.platen_positions();
            (axial_strain(st.h0, top - bot), engine.platen_forces())
        }
    };
    let stress = match kind {
        ExperimentKind::DirectTension => -0.5 * (fb + ft) / (width * thickness),
        _ => axial_stress(fb, ft, width, thickness),
    };
    let axial_mpa = stress * 1e-6;
    let splitting_mpa = match kind {
        ExperimentKind::Brazilian => splitting_stress(fb, ft, width, thickness) * 1e-6,
        _ => 0.0,
    };
    let tensile_mpa = match kind {
        ExperimentKind::DirectTension => -axial_mpa,
        _ => 0.0,
    };
    let confining_mpa = match kind {
        ExperimentKind::Biaxial => biaxial::confinement(engine).1 * 1e-6,
        _ => 0.0,
    };
    let stress_mpa = match kind {
        ExperimentKind::Brazilian => splitting_mpa,
        ExperimentKind::DirectTension => tensile_mpa,
        ExperimentKind::UniaxialCompression | ExperimentKind::Biaxial => axial_mpa,
    };
    if stress_mpa > st.peak {
        st.peak = stress_mpa;
        outcome.peak_stress_mpa = st.peak;
        outcome.peak_strain = strain;
    }
    Sample {
        step: engine.step_count(),
        time: engine.time(),
        strain,
        stress,
        stress_mpa,
        axial_mpa,
        splitting_mpa,
        tensile_mpa,
        confining_mpa,
        forces: (fb, ft),
        velocity,
    }
}

/// The step's bond breaks: counted, written to `/cracks`, added to the damage field and, with
/// the viz channels, to the next `/viz/cracks` batch.
fn record_breaks(
    engine: &mut Engine,
    st: &mut Loading,
    rec: &mut Recorder,
    breaks: &mut Vec<BreakEvent>,
    s: &Sample,
    viz: bool,
) -> Result<()> {
    engine.drain_breaks(breaks);
    for b in breaks.drain(..) {
        let counters = &mut st.counters;
        counters.total += 1;
        match b.mode {
            FailureMode::Tensile => counters.tensile += 1,
            FailureMode::Shear => counters.shear += 1,
        }
        counters.by_class[b.class as usize] += 1;
        let crack = proto::Crack {
            step: b.step,
            time: b.time,
            axial_strain: s.strain,
            axial_stress: s.stress,
            x: b.x,
            y: b.y,
            normal_angle: b.normal_angle,
            width: b.width,
            mode: match b.mode {
                FailureMode::Tensile => proto::CrackMode::Tensile as i32,
                FailureMode::Shear => proto::CrackMode::Shear as i32,
            },
            contact_class: b.class as u32,
            particle_i: b.i,
            particle_j: b.j,
            bond: b.bond,
            sigma: b.sigma,
            tau: b.tau,
        };
        rec.write_crack(&crack)?;
        st.damage[b.i as usize] += 1.0;
        st.damage[b.j as usize] += 1.0;
        if viz {
            st.crack_batch.push(crack);
        }
    }
    Ok(())
}

/// A `/stress` sample, and the progress line.
fn record_stress(
    engine: &Engine,
    st: &Loading,
    rec: &mut Recorder,
    outcome: &mut RunOutcome,
    s: &Sample,
    rate: &mut StepRate,
    progress: &mut Progress,
) -> Result<()> {
    let counters = &st.counters;
    let (fb, ft) = s.forces;
    rec.write_stress(&proto::StressSample {
        step: s.step,
        time: s.time,
        axial_strain: s.strain,
        axial_stress_mpa: s.axial_mpa,
        top_force: ft,
        bottom_force: fb,
        lateral_strain: st.gauge.strain(engine.x_watched()),
        cracks_total: counters.total,
        cracks_tensile: counters.tensile,
        cracks_shear: counters.shear,
        cracks_by_class: counters.by_class.to_vec(),
        kinetic_energy: engine.kinetic_energy(),
        unbalanced_force_ratio: engine.unbalanced_force_ratio(),
        platen_velocity: s.velocity,
        splitting_stress_mpa: s.splitting_mpa,
        tensile_stress_mpa: s.tensile_mpa,
        confining_stress_mpa: s.confining_mpa,
        ..energy_fields(engine)
    })?;
    outcome.stress_samples += 1;
    progress.update(&Status {
        step: s.step,
        strain: s.strain,
        stress_mpa: s.stress_mpa,
        peak_mpa: st.peak,
        cracks: counters.total,
        steps_per_second: rate.at(s.step),
    });
    Ok(())
}

/// The energy fields of a `/stress` sample (all zero without tracking).
fn energy_fields(engine: &Engine) -> proto::StressSample {
    let Some(e) = engine.energy() else {
        return proto::StressSample::default();
    };
    proto::StressSample {
        energy_tracked: true,
        boundary_work: e.totals.boundary_work,
        strain_energy_linear: e.strain_linear,
        strain_energy_bond: e.strain_bond,
        kinetic_translational: e.kinetic_translational,
        kinetic_rotational: e.kinetic_rotational,
        damping_dissipation: e.totals.damping,
        friction_dissipation: e.totals.friction,
        bond_break_energy: e.totals.released,
        energy_initial: e.initial,
        ..Default::default()
    }
}

/// A `/particles` frame and, with the viz channels, the viz particles and the crack batch.
fn record_particles(
    engine: &Engine,
    st: &mut Loading,
    rec: &mut Recorder,
    outcome: &mut RunOutcome,
    sc: &mut Scratch,
    s: &Sample,
    viz: bool,
) -> Result<()> {
    fill_particle_frame(&mut sc.frame, engine, st, s.step, s.time, s.strain);
    rec.write_particles(&sc.frame, s.time)?;
    outcome.particle_frames += 1;
    if viz {
        record_viz(engine, st, rec, sc, s)?;
    }
    Ok(())
}

/// The viz frame of a particle frame: the point cloud with the damage field, and every crack
/// so far.
fn record_viz(
    engine: &Engine,
    st: &mut Loading,
    rec: &mut Recorder,
    sc: &mut Scratch,
    s: &Sample,
) -> Result<()> {
    sc.dmg.clear();
    sc.dmg.extend(
        st.damage
            .iter()
            .zip(&sc.bonds_per_particle)
            .map(|(&b, &t)| if t == 0 { 0.0 } else { b / t as f32 }),
    );
    rec.write_viz_particles(engine.x(), engine.y(), &sc.phase_u8, &sc.dmg, s.time)?;
    rec.write_viz_cracks(&st.crack_batch, s.time)?;
    st.crack_batch.clear();
    Ok(())
}

/// A `/bonds` frame.
fn record_bonds(
    engine: &mut Engine,
    rec: &mut Recorder,
    outcome: &mut RunOutcome,
    sc: &mut Scratch,
    s: &Sample,
) -> Result<()> {
    outcome.bond_frames += 1;
    // On several ranks every rank sends rank 0 its bonds' forces, and rank 0 alone writes.
    engine.bond_forces(&mut sc.bf_normal, &mut sc.bf_shear, &mut sc.bf_moment);
    if !rec.writes() {
        return Ok(());
    }
    let bf = &mut sc.bond_frame;
    bf.step = s.step;
    bf.time = s.time;
    bf.state.clear();
    bf.state.extend_from_slice(engine.bond_states());
    bf.normal_force.clone_from(&sc.bf_normal);
    bf.shear_force.clone_from(&sc.bf_shear);
    bf.moment.clone_from(&sc.bf_moment);
    rec.write_bonds(bf, s.time)?;
    Ok(())
}

/// Why the run ends after this step, if it does: failed past the peak, the strain limit, or
/// an interrupt.
fn end_reason(
    st: &Loading,
    outcome: &RunOutcome,
    s: &Sample,
    ctx: &Ctx,
    interrupted: bool,
) -> Option<EndReason> {
    let load = &ctx.lp.pipeline.experiment;
    let post_peak_failed = st.counters.total > 0
        && s.strain > outcome.peak_strain
        && s.stress_mpa < load.stop_post_peak_fraction * st.peak;
    if post_peak_failed {
        Some(EndReason::Failed)
    } else if s.strain >= load.max_strain {
        Some(EndReason::MaxStrain)
    } else if interrupted {
        Some(EndReason::Interrupted)
    } else {
        None
    }
}

/// The loading loop, from the state `st` to the end of the run.
fn loading(
    engine: &mut Engine,
    st: &mut Loading,
    mut outcome: RunOutcome,
    ctx: &Ctx,
    rec: &mut Recorder,
    progress: &mut Progress,
    mut ck: Option<Checkpointer>,
) -> Result<RunOutcome> {
    let p = &ctx.lp.pipeline;
    let recording = &p.recording;
    let mut sc = Scratch::new(ctx.specimen, rec.writes());
    let mut rate = StepRate::new(engine.step_count());
    loop {
        let k = engine.step_count() - st.start_step;
        let velocity = platen_velocity(engine, st, p, k);
        engine.set_platen_velocity(velocity);
        if let Some(g) = &st.grips {
            g.drive(engine, velocity);
        }
        if p.experiment.kind == ExperimentKind::Biaxial {
            let (sigma3, v_max) = biaxial_servo(p);
            biaxial::servo_sides(engine, sigma3, v_max);
        }
        // Agreed over the ranks by the step's own reduction.
        let local_due = ck.as_ref().is_some_and(|c| c.due(k + 1));
        engine.post_signals([ctx.opts.interrupt.load(Ordering::Relaxed), local_due]);
        if let Err(e) = engine.step() {
            outcome.steps = engine.step_count();
            return finish_diverged(outcome, e, ctx, progress, ck.as_ref());
        }
        let s = measure(
            engine,
            st,
            &mut outcome,
            (ctx.specimen.width, p.experiment.kind),
            velocity,
        );
        record_breaks(engine, st, rec, &mut sc.breaks, &s, recording.viz)?;
        let [stress_due, particles_due, bonds_due] = [
            recording.stress_every,
            recording.particles_every,
            recording.bonds_every,
        ]
        .map(|every| k.is_multiple_of(every));
        // A stress sample reads only the watched gauge particles and sums each rank forms.
        if particles_due || bonds_due {
            engine.synchronize_particles();
        }
        if stress_due {
            record_stress(engine, st, rec, &mut outcome, &s, &mut rate, progress)?;
        }
        if particles_due {
            record_particles(engine, st, rec, &mut outcome, &mut sc, &s, recording.viz)?;
        }
        if bonds_due {
            record_bonds(engine, rec, &mut outcome, &mut sc, &s)?;
        }
        let [interrupt, checkpoint_due] = engine.signals();
        if let Some(end) = end_reason(st, &outcome, &s, ctx, interrupt) {
            // The whole contact list only for the checkpoint an interrupt writes (rank 0).
            if end == EndReason::Interrupted {
                engine.synchronize();
            } else {
                engine.synchronize_particles();
            }
            if let Some(c) = &mut ck {
                if end == EndReason::Interrupted {
                    // Saved before the end frame below, which the continuation does not have.
                    write_checkpoint(c, engine, st, &mut outcome, ctx, rec, progress)?;
                } else {
                    // A finished run has nothing to resume.
                    checkpoint::remove(&c.path)?;
                }
            }
            // The last state is always in the log, whatever the periods are; so is the curve's
            // last point, where the stop rule ended the run (an interrupted run goes on).
            if end != EndReason::Interrupted && !stress_due {
                record_stress(engine, st, rec, &mut outcome, &s, &mut rate, progress)?;
            }
            fill_particle_frame(&mut sc.frame, engine, st, s.step, s.time, s.strain);
            rec.write_particles(&sc.frame, s.time)?;
            outcome.particle_frames += 1;
            if recording.viz {
                record_viz(engine, st, rec, &mut sc, &s)?;
            }
            outcome.end = end;
            outcome.cracks = st.counters.total;
            return Ok(finish(outcome, engine, ctx, progress));
        }
        if checkpoint_due {
            // On several ranks only rank 0 has a checkpointer; all hold the state it saves.
            engine.synchronize();
            if let Some(c) = &mut ck {
                write_checkpoint(c, engine, st, &mut outcome, ctx, rec, progress)?;
            }
        }
    }
}

fn fill_particle_frame(
    frame: &mut proto::ParticleFrame,
    engine: &Engine,
    st: &Loading,
    step: u64,
    time: f64,
    strain: f64,
) {
    frame.step = step;
    frame.time = time;
    frame.axial_strain = strain;
    let fill = |dst: &mut Vec<f32>, cur: &[f64], reference: Option<&[f64]>| {
        dst.clear();
        match reference {
            Some(r) => dst.extend(cur.iter().zip(r).map(|(c, r)| (c - r) as f32)),
            None => dst.extend(cur.iter().map(|&c| c as f32)),
        }
    };
    fill(&mut frame.ux, engine.x(), Some(&st.x_ref));
    fill(&mut frame.uy, engine.y(), Some(&st.y_ref));
    fill(&mut frame.rot, engine.rotation(), Some(&st.rot_ref));
    fill(&mut frame.vx, engine.vx(), None);
    fill(&mut frame.vy, engine.vy(), None);
}

fn finish(mut o: RunOutcome, engine: &Engine, ctx: &Ctx, progress: &Progress) -> RunOutcome {
    progress.finish();
    o.steps = engine.step_count();
    o.wall_seconds = ctx.wall_seconds();
    o.stage_seconds = engine.stage_seconds();
    o.segment_seconds = ctx.started.elapsed().as_secs_f64();
    o.rebuilds = engine.rebuild_count();
    o
}

fn finish_diverged(
    mut o: RunOutcome,
    e: crate::Error,
    ctx: &Ctx,
    progress: &Progress,
    ck: Option<&Checkpointer>,
) -> Result<RunOutcome> {
    progress.finish();
    o.wall_seconds = ctx.wall_seconds();
    match e {
        crate::Error::Diverged { step, message } => {
            // Resuming would diverge again at the same step.
            if let Some(c) = ck {
                checkpoint::remove(&c.path)?;
            }
            o.steps = step;
            o.end = EndReason::Diverged(format!("step {step}: {message}"));
            Ok(o)
        }
        other => Err(other),
    }
}
