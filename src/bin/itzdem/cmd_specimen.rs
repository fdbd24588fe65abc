//! `itzdem specimen [PIPELINE] --out DIR`: build the specimen, write `specimen.json`,
//! `specimen.png` and the reloadable `specimen.pb.zst`, print a short summary.
use itzdem::config::LoadedPipeline;
use itzdem::{Error, Result, specimen};
use std::io::Write;
use std::path::Path;

pub fn run(pipeline: Option<&Path>, set: &[String], out: &Path) -> Result<()> {
    let lp = LoadedPipeline::load(pipeline)?.with_overrides(set)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let (spec, summary) = specimen::build(&lp)?;
    let render_s = specimen::write_outputs(&spec, &summary, out)?;
    let b = &summary.bonds_by_phase;
    // A closed stdout (e.g. piped into `head`) must not turn a finished build into a panic.
    let mut out_txt = std::io::stdout().lock();
    let _ = writeln!(
        out_txt,
        "{}: {} particles, {} bonds (aggregate {}, itz1..5 {} {} {} {} {}, mortar {}), {} aggregates",
        lp.source,
        summary.particles,
        summary.contacts,
        b.aggregate,
        b.itz1,
        b.itz2,
        b.itz3,
        b.itz4,
        b.itz5,
        b.mortar,
        summary.aggregates
    );
    let _ = writeln!(
        out_txt,
        "solid fraction {:.4} (target {}), aggregate area fraction {:.4}, coordination {:.3}, \
         mean overlap/R {:.2e}, locked-in stress {:.2e} of mortar strength",
        summary.solid_fraction,
        summary.target_solid_fraction,
        summary.aggregate_area_fraction,
        summary.mean_coordination,
        summary.mean_overlap_ratio,
        summary.locked_in_stress_ratio
    );
    let _ = writeln!(
        out_txt,
        "{} packing: locked-in contact force {:.3e} +- {:.3e} N, |psi6| mean {:.3}, global {:.3}",
        summary.packing_method,
        summary.locked_in_force_mean_n,
        summary.locked_in_force_sd_n,
        summary.psi6_mean,
        summary.psi6_global
    );
    if let Some(g) = &summary.genesis {
        let _ = writeln!(
            out_txt,
            "genesis: {} cycles, stress {:.4} MPa (xx {:.4}, yy {:.4}; installed {}), \
             unbalanced ratio {:.2e}, radius scale {:.4}, {} placed, {} floaters enlarged (at most {:.3}x), {} removed",
            g.cycles,
            g.isotropic_stress_pa * 1e-6,
            g.stress_xx_pa * 1e-6,
            g.stress_yy_pa * 1e-6,
            g.installed_stress_pa * 1e-6,
            g.unbalanced_ratio,
            g.radius_scale,
            g.particles_placed,
            g.floaters_enlarged,
            g.max_enlargement,
            g.floaters_removed
        );
    }
    let _ = writeln!(
        out_txt,
        "built in {:.2} s, rendered in {:.2} s; wrote {}/specimen.{{json,png,pb.zst}}",
        summary.seconds,
        render_s,
        out.display()
    );
    Ok(())
}
