//! The uniaxial compression test: settle the bonded specimen, install the platens, load at
//! the pipeline's platen velocity (ramped from zero), record the run, and stop when the
//! post-peak stress has fallen below a fraction of the peak, at the maximum strain, or when
//! interrupted. The recorder is always left finishable: every error path returns after the
//! last complete step so the caller can close the log.
use super::measure::{LateralGauge, axial_strain, axial_stress};
use crate::config::LoadedPipeline;
use crate::engine::{BreakEvent, Engine, FailureMode};
use crate::error::Result;
use crate::material::N_CLASSES;
use crate::progress::{Progress, Status};
use crate::proto;
use crate::record::Recorder;
use crate::specimen::Specimen;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum EndReason {
    /// Post-peak stress fell below `stop_post_peak_fraction` of the peak.
    Failed,
    /// Reached `loading.max_strain`.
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
    pub wall_seconds: f64,
    pub timestep: f64,
    pub peak_stress_mpa: f64,
    pub peak_strain: f64,
    pub cracks: u64,
    pub end: EndReason,
    pub stress_samples: u64,
    pub particle_frames: u64,
    pub bond_frames: u64,
}

/// Run options that are not part of the pipeline.
pub struct RunOptions {
    pub quiet: bool,
    /// Set by the signal handler; checked after every step.
    pub interrupt: Arc<AtomicBool>,
}

impl RunOptions {
    /// No progress output and no interrupt source: for tests and embedded use.
    pub fn quiet() -> RunOptions {
        RunOptions {
            quiet: true,
            interrupt: Arc::new(AtomicBool::new(false)),
        }
    }
}

struct Counters {
    total: u64,
    tensile: u64,
    shear: u64,
    by_class: [u64; N_CLASSES],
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
    let load = &p.loading;
    let recording = &p.recording;
    let started = Instant::now();
    let mut engine = Engine::new(specimen, p)?;
    let n = specimen.particles.len();
    let thickness = 1.0;
    let mut outcome = RunOutcome {
        steps: 0,
        wall_seconds: 0.0,
        timestep: engine.dt(),
        peak_stress_mpa: 0.0,
        peak_strain: 0.0,
        cracks: 0,
        end: EndReason::MaxStrain,
        stress_samples: 0,
        particle_frames: 0,
        bond_frames: 0,
    };

    let mut breaks: Vec<BreakEvent> = Vec::new();
    let mut progress = Progress::new(opts.quiet, load.max_strain);

    // Settle: the locked-in contact forces relax against the new bonds.
    for _ in 0..load.settle_steps {
        if let Err(e) = engine.step() {
            return finish_diverged(outcome, e, started, &progress);
        }
        if opts.interrupt.load(Ordering::Relaxed) {
            outcome.end = EndReason::Interrupted;
            return Ok(finish(outcome, &engine, started, &progress));
        }
    }
    // Bonds that break while settling are part of the specimen, not of the test; drop them
    // from the crack stream but keep them out of the loading counts.
    engine.drain_breaks(&mut breaks);
    let settle_breaks = breaks.len();
    breaks.clear();
    if settle_breaks > 0 {
        progress.println(&format!("{settle_breaks} bonds broke while settling"));
    }

    engine.install_platens();
    let (b0, t0) = engine.platen_positions();
    let h0 = t0 - b0;
    let x_ref = engine.x().to_vec();
    let y_ref = engine.y().to_vec();
    let rot_ref = engine.rotation().to_vec();
    let gauge = LateralGauge::new(&x_ref, &y_ref, &specimen.particles.radius, 5, 3);
    let start_step = engine.step_count();

    let mut counters = Counters {
        total: 0,
        tensile: 0,
        shear: 0,
        by_class: [0; N_CLASSES],
    };
    let mut frame = proto::ParticleFrame::default();
    let mut bond_frame = proto::BondFrame::default();
    let n_bonds = specimen.bonds.len();
    let mut bf_normal = vec![0f32; n_bonds];
    let mut bf_shear = vec![0f32; n_bonds];
    let mut bf_moment = vec![0f32; n_bonds];
    let mut damage = vec![0f32; n];
    let mut dmg: Vec<f32> = Vec::with_capacity(n);
    let mut bonds_per_particle = vec![0u32; n];
    for (&i, &j) in specimen.bonds.i.iter().zip(&specimen.bonds.j) {
        bonds_per_particle[i as usize] += 1;
        bonds_per_particle[j as usize] += 1;
    }
    let phase_u8: Vec<u8> = specimen
        .particles
        .phase
        .iter()
        .map(|&ph| ph as u8)
        .collect();
    let mut crack_batch: Vec<proto::Crack> = Vec::new();
    let mut peak = 0.0f64;
    let mut last_rate_t = Instant::now();
    let mut last_rate_step = 0u64;
    let mut steps_per_second = 0.0;

    let adaptive = &load.adaptive;
    let mut rate_factor = 1.0f64;
    let mut cracks_at_window_start = 0u64;
    loop {
        let k = engine.step_count() - start_step;
        let ramp = if load.ramp_steps == 0 {
            1.0
        } else {
            ((k + 1) as f64 / load.ramp_steps as f64).min(1.0)
        };
        if adaptive.enabled && k > load.ramp_steps && k % adaptive.window_steps == 0 {
            let quiet = counters.total == cracks_at_window_start;
            rate_factor = if !quiet {
                1.0
            } else if engine.unbalanced_force_ratio() < adaptive.unbalanced_max {
                (rate_factor * adaptive.growth).min(adaptive.max_factor)
            } else {
                rate_factor
            };
            cracks_at_window_start = counters.total;
        }
        let velocity = load.platen_velocity_m_s * ramp * rate_factor;
        engine.set_platen_velocity(velocity);
        if let Err(e) = engine.step() {
            outcome.steps = engine.step_count();
            return finish_diverged(outcome, e, started, &progress);
        }
        let step = engine.step_count();
        let (bot, top) = engine.platen_positions();
        let strain = axial_strain(h0, top - bot);
        let (fb, ft) = engine.platen_forces();
        let stress = axial_stress(fb, ft, specimen.width, thickness);
        let stress_mpa = stress * 1e-6;
        if stress_mpa > peak {
            peak = stress_mpa;
            outcome.peak_stress_mpa = peak;
            outcome.peak_strain = strain;
        }

        engine.drain_breaks(&mut breaks);
        for b in breaks.drain(..) {
            counters.total += 1;
            match b.mode {
                FailureMode::Tensile => counters.tensile += 1,
                FailureMode::Shear => counters.shear += 1,
            }
            counters.by_class[b.class as usize] += 1;
            let crack = proto::Crack {
                step: b.step,
                time: b.time,
                axial_strain: strain,
                axial_stress: stress,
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
            damage[b.i as usize] += 1.0;
            damage[b.j as usize] += 1.0;
            if recording.viz {
                crack_batch.push(crack);
            }
        }

        let time = engine.time();
        if k % recording.stress_every == 0 {
            rec.write_stress(&proto::StressSample {
                step,
                time,
                axial_strain: strain,
                axial_stress_mpa: stress_mpa,
                top_force: ft,
                bottom_force: fb,
                lateral_strain: gauge.strain(engine.x()),
                cracks_total: counters.total,
                cracks_tensile: counters.tensile,
                cracks_shear: counters.shear,
                cracks_by_class: counters.by_class.to_vec(),
                kinetic_energy: engine.kinetic_energy(),
                unbalanced_force_ratio: engine.unbalanced_force_ratio(),
                platen_velocity: velocity,
            })?;
            outcome.stress_samples += 1;
            let dt_wall = last_rate_t.elapsed().as_secs_f64();
            if dt_wall > 1.0 {
                steps_per_second = (step - last_rate_step) as f64 / dt_wall;
                last_rate_t = Instant::now();
                last_rate_step = step;
            }
            progress.update(&Status {
                step,
                strain,
                stress_mpa,
                peak_mpa: peak,
                cracks: counters.total,
                steps_per_second,
            });
        }
        if k % recording.particles_every == 0 {
            fill_particle_frame(
                &mut frame, &engine, &x_ref, &y_ref, &rot_ref, step, time, strain,
            );
            rec.write_particles(&frame, time)?;
            outcome.particle_frames += 1;
            if recording.viz {
                dmg.clear();
                dmg.extend(
                    damage
                        .iter()
                        .zip(&bonds_per_particle)
                        .map(|(&b, &t)| if t == 0 { 0.0 } else { b / t as f32 }),
                );
                rec.write_viz_particles(engine.x(), engine.y(), &phase_u8, &dmg, time)?;
                rec.write_viz_cracks(&crack_batch, time)?;
                crack_batch.clear();
            }
        }
        if k % recording.bonds_every == 0 {
            engine.bond_forces(&mut bf_normal, &mut bf_shear, &mut bf_moment);
            bond_frame.step = step;
            bond_frame.time = time;
            bond_frame.state.clear();
            bond_frame.state.extend_from_slice(engine.bond_states());
            bond_frame.normal_force.clone_from(&bf_normal);
            bond_frame.shear_force.clone_from(&bf_shear);
            bond_frame.moment.clone_from(&bf_moment);
            rec.write_bonds(&bond_frame, time)?;
            outcome.bond_frames += 1;
        }

        let post_peak_failed = counters.total > 0
            && strain > outcome.peak_strain
            && stress_mpa < load.stop_post_peak_fraction * peak;
        let end = if post_peak_failed {
            Some(EndReason::Failed)
        } else if strain >= load.max_strain {
            Some(EndReason::MaxStrain)
        } else if opts.interrupt.load(Ordering::Relaxed) {
            Some(EndReason::Interrupted)
        } else {
            None
        };
        if let Some(end) = end {
            // The last state is always in the log, whatever the periods are.
            fill_particle_frame(
                &mut frame, &engine, &x_ref, &y_ref, &rot_ref, step, time, strain,
            );
            rec.write_particles(&frame, time)?;
            outcome.particle_frames += 1;
            outcome.end = end;
            outcome.cracks = counters.total;
            return Ok(finish(outcome, &engine, started, &progress));
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn fill_particle_frame(
    frame: &mut proto::ParticleFrame,
    engine: &Engine,
    x_ref: &[f64],
    y_ref: &[f64],
    rot_ref: &[f64],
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
    fill(&mut frame.ux, engine.x(), Some(x_ref));
    fill(&mut frame.uy, engine.y(), Some(y_ref));
    fill(&mut frame.rot, engine.rotation(), Some(rot_ref));
    fill(&mut frame.vx, engine.vx(), None);
    fill(&mut frame.vy, engine.vy(), None);
}

fn finish(mut o: RunOutcome, engine: &Engine, started: Instant, progress: &Progress) -> RunOutcome {
    progress.finish();
    o.steps = engine.step_count();
    o.wall_seconds = started.elapsed().as_secs_f64();
    o
}

fn finish_diverged(
    mut o: RunOutcome,
    e: crate::Error,
    started: Instant,
    progress: &Progress,
) -> Result<RunOutcome> {
    progress.finish();
    o.wall_seconds = started.elapsed().as_secs_f64();
    match e {
        crate::Error::Diverged { step, message } => {
            o.steps = step;
            o.end = EndReason::Diverged(format!("step {step}: {message}"));
            Ok(o)
        }
        other => Err(other),
    }
}
