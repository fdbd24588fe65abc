//! The adaptive loading rate (solver.adaptive_rate): faster while nothing breaks, back to the base
//! velocity while cracks grow, never above max_factor x base.
use itzdem::config::LoadedPipeline;
use itzdem::experiment::run_to_log;
use itzdem::experiment::uniaxial::RunOptions;
use itzdem::record::{LogReader, RecorderOptions};
use std::path::Path;

/// Runs `lp` on its own specimen; the outcome's steps and the log's stress samples.
fn run(lp: &LoadedPipeline, tag: &str) -> (u64, Vec<itzdem::proto::StressSample>) {
    let (spec, _) = itzdem::specimen::build(lp).unwrap();
    let dir = std::env::temp_dir().join(format!("itzdem-adaptive-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let (o, _) = run_to_log(
        &spec,
        lp,
        &path,
        RecorderOptions {
            viz: false,
            ..Default::default()
        },
        &RunOptions::quiet(),
    )
    .unwrap();
    let stress = LogReader::open(&path).unwrap().stress().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (o.steps, stress)
}

#[test]
fn adaptive_rate_speeds_up_quiet_loading_and_falls_back_when_cracking() {
    let mut lp = LoadedPipeline::load(Some(Path::new("pipelines/tiny.toml"))).unwrap();
    lp.pipeline.solver.adaptive_rate.enabled = true;
    lp.pipeline.solver.adaptive_rate.max_factor = 4.0;
    assert_eq!(
        lp.pipeline.approximations().len(),
        2,
        "{:?}",
        lp.pipeline.approximations()
    );
    let base = lp.pipeline.experiment.platen_velocity_m_s;
    let (steps, stress) = run(&lp, "regrow");
    let vmax = stress.iter().map(|s| s.platen_velocity).fold(0.0, f64::max);
    assert!(vmax <= 4.0 * base * (1.0 + 1e-12), "{vmax}");
    let before_first_crack = stress.iter().take_while(|s| s.cracks_total == 0);
    assert!(
        before_first_crack
            .map(|s| s.platen_velocity)
            .fold(0.0, f64::max)
            > 2.0 * base,
        "the quiet elastic stage must run faster than the base velocity"
    );
    // Post-peak, bonds break all the time: the run ends at the base velocity.
    let last = stress.last().unwrap();
    assert!(
        (last.platen_velocity - base).abs() < 1e-12 * base,
        "{}",
        last.platen_velocity
    );
    // And the whole test needs fewer steps than the faithful sample run of the same pipeline.
    let faithful = LogReader::open(Path::new("data-samples/golden/tiny/run.mcap"))
        .unwrap()
        .run_info()
        .unwrap();
    assert!(steps < faithful.steps, "{} vs {}", steps, faithful.steps);
}

#[test]
fn base_after_breaks_keeps_the_base_velocity_once_that_many_bonds_broke() {
    let mut lp = LoadedPipeline::load(Some(Path::new("pipelines/tiny.toml"))).unwrap();
    let a = &mut lp.pipeline.solver.adaptive_rate;
    a.enabled = true;
    a.max_factor = 4.0;
    let window = a.window_steps;
    let base = lp.pipeline.experiment.platen_velocity_m_s;
    let n = 3;
    // After the first window boundary with n breaks, every sample is at the base velocity.
    let settled = |stress: &[itzdem::proto::StressSample]| {
        let s_n = stress.iter().find(|s| s.cracks_total >= n).unwrap().step;
        stress
            .iter()
            .filter(|s| s.step > s_n + window)
            .map(|s| s.platen_velocity)
            .fold(0.0, f64::max)
    };
    // Without the setting the rate grows again in quiet windows between the early breaks,
    // which is what the setting removes (else this test could not fail).
    let (_, regrow) = run(&lp, "unsettled");
    assert!(settled(&regrow) > 1.2 * base, "{}", settled(&regrow));

    lp.pipeline.solver.adaptive_rate.base_after_breaks = n;
    assert!(
        lp.pipeline
            .approximations()
            .iter()
            .any(|l| l.contains("base_after_breaks=3"))
    );
    let (_, stress) = run(&lp, "settled");
    assert!(
        (settled(&stress) - base).abs() < 1e-12 * base,
        "{}",
        settled(&stress)
    );
    // Before the n-th break it is the same rule as without the setting: fast while quiet.
    let before = stress.iter().take_while(|s| s.cracks_total == 0);
    assert!(before.map(|s| s.platen_velocity).fold(0.0, f64::max) > 2.0 * base);
}
