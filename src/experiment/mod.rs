//! Stage 3, the scenario: what is done to a specimen. Plain functions over the engine and the
//! recorder; the engine knows nothing of logging, the recorder nothing of physics.
pub mod biaxial;
pub mod brazilian;
pub mod checkpoint;
pub mod measure;
mod params;
pub mod tension;
pub mod uniaxial;

use crate::config::LoadedPipeline;
use crate::error::Result;
use crate::record::{Recorder, RecorderOptions};
use crate::specimen::Specimen;
use std::path::Path;

/// A whole recorded test: create the log at `path`, write `/specimen` (with the pipeline text
/// and seed), run, write `/run` and finish the file, also when the run ends early or
/// diverges. Returns the outcome and the log's size in bytes.
pub fn run_to_log(
    specimen: &Specimen,
    lp: &LoadedPipeline,
    path: &Path,
    rec_opts: RecorderOptions,
    opts: &uniaxial::RunOptions,
) -> Result<(uniaxial::RunOutcome, u64)> {
    let mut rec = recorder(path, rec_opts, opts)?;
    rec.write_specimen(&specimen_message(specimen, lp))?;
    let outcome = uniaxial::run(specimen, lp, &mut rec, opts);
    close(rec, lp, opts, outcome)
}

/// The run's log at `path`; on several ranks, rank 0's only (the others take the same steps
/// and write nothing).
fn recorder(
    path: &Path,
    rec_opts: RecorderOptions,
    opts: &uniaxial::RunOptions,
) -> Result<Recorder> {
    match &opts.ranks {
        Some(c) if c.rank() != 0 => Recorder::discard(rec_opts),
        _ => Recorder::create(path, rec_opts),
    }
}

/// The `/specimen` message of a run: the specimen with the run's pipeline text and seed.
pub fn specimen_message(specimen: &Specimen, lp: &LoadedPipeline) -> crate::proto::Specimen {
    let props = crate::material::class_properties(&lp.pipeline);
    let mut msg = crate::specimen::io::to_proto(specimen, &props);
    // With strength scatter each bond carries its own strengths, as the engine draws them.
    let factors = crate::material::bond_strength_factors(&lp.pipeline, &specimen.bonds.class);
    for (k, (f, c)) in factors.iter().zip(&specimen.bonds.class).enumerate() {
        let p = &props[*c as usize];
        msg.bond_tensile[k] = (p.tensile_strength * f) as f32;
        msg.bond_cohesion[k] = (p.cohesion * f) as f32;
    }
    msg.pipeline_toml.clone_from(&lp.text);
    msg.seed = lp.pipeline.seed;
    msg
}

/// `itzdem run --resume`: continue the run of `r` (from [`checkpoint::prepare_resume`]) into
/// the new log segment `r.segment_path`, which starts with `/specimen` and `/segment` and is
/// closed like a first segment. Checkpoints go where `opts.checkpoint` says.
pub fn resume_to_log(
    r: &checkpoint::Resume,
    rec_opts: RecorderOptions,
    opts: &uniaxial::RunOptions,
) -> Result<(uniaxial::RunOutcome, u64)> {
    let mut rec = recorder(&r.segment_path, rec_opts, opts)?;
    rec.write_specimen(&specimen_message(&r.specimen, &r.pipeline))?;
    redraw_shown_cracks(&mut rec, r)?;
    let outcome = uniaxial::resume(
        &r.specimen,
        &r.pipeline,
        &mut rec,
        opts,
        &r.checkpoint,
        r.segment,
    );
    close(rec, &r.pipeline, opts, outcome)
}

/// A checkpoint written before the recorder saved the cracks drawn in `/viz/cracks` (its
/// `viz_drawn` is false): draws the ones the earlier segments had shown, i.e. every crack up
/// to the checkpoint but the pending batch, from their `/cracks`.
fn redraw_shown_cracks(rec: &mut Recorder, r: &checkpoint::Resume) -> Result<()> {
    let Some(saved) = &r.checkpoint.run else {
        return Ok(());
    };
    if !rec.viz_enabled() || saved.recorder.as_ref().is_some_and(|s| s.viz_drawn) {
        return Ok(());
    }
    let step = r.checkpoint.engine.as_ref().map_or(0, |e| e.step);
    let earlier = &r.chain[..r.chain.len().saturating_sub(1)];
    let shown = (saved.cracks_total as usize).saturating_sub(saved.crack_batch.len());
    let cracks = crate::record::LogChain::open(earlier)?.cracks()?;
    let drawn: Vec<_> = cracks
        .into_iter()
        .filter(|c| c.step <= step)
        .take(shown)
        .collect();
    rec.draw_cracks(&drawn);
    Ok(())
}

/// Writes `/run` when the run got to an end, and finishes the log in any case.
fn close(
    mut rec: Recorder,
    lp: &LoadedPipeline,
    opts: &uniaxial::RunOptions,
    outcome: Result<uniaxial::RunOutcome>,
) -> Result<(uniaxial::RunOutcome, u64)> {
    let info = match &outcome {
        Ok(o) => rec.write_run_info(&crate::proto::RunInfo {
            steps: o.steps,
            wall_seconds: o.wall_seconds,
            threads: rayon::current_num_threads() as u32,
            approximations: lp.pipeline.approximations(),
            end_reason: o.end.label(),
            timestep: o.timestep,
            version: env!("CARGO_PKG_VERSION").into(),
            ranks: Some(opts.ranks.as_ref().map_or(1, |c| c.size() as u32)),
            kernel: Some(o.kernel.into()),
        }),
        Err(_) => Ok(()),
    };
    // The log is closed whatever happened, so everything up to the last step stays readable.
    // When the run itself failed (a full disk, say), finishing usually fails for the same
    // reason: the first error is the one to report.
    let finished = rec.finish();
    let outcome = outcome?;
    info?;
    Ok((outcome, finished?))
}
