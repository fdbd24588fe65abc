//! The adaptive loading rate (loading.adaptive): faster while nothing breaks, back to the base
//! velocity while cracks grow, never above max_factor x base.
use itzdem::config::LoadedPipeline;
use itzdem::experiment::run_to_log;
use itzdem::experiment::uniaxial::RunOptions;
use itzdem::record::{LogReader, RecorderOptions};
use std::path::Path;

#[test]
fn adaptive_rate_speeds_up_quiet_loading_and_falls_back_when_cracking() {
    let mut lp = LoadedPipeline::load(Some(Path::new("pipelines/tiny.toml"))).unwrap();
    lp.pipeline.loading.adaptive.enabled = true;
    lp.pipeline.loading.adaptive.max_factor = 4.0;
    assert_eq!(lp.pipeline.levers().len(), 2, "{:?}", lp.pipeline.levers());
    let base = lp.pipeline.loading.platen_velocity_m_s;
    let (spec, _) = itzdem::specimen::build(&lp).unwrap();
    let dir = std::env::temp_dir().join(format!("itzdem-adaptive-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let opts = RunOptions::quiet();
    let (o, _) = run_to_log(
        &spec,
        &lp,
        &path,
        RecorderOptions {
            viz: false,
            ..Default::default()
        },
        &opts,
    )
    .unwrap();

    let stress = LogReader::open(&path).unwrap().stress().unwrap();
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
    let faithful = LogReader::open(Path::new("data-samples/tiny/run.mcap"))
        .unwrap()
        .run_info()
        .unwrap();
    assert!(
        o.steps < faithful.steps,
        "{} vs {}",
        o.steps,
        faithful.steps
    );
    let _ = std::fs::remove_dir_all(&dir);
}
