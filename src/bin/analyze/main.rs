//! `analyze`: replay an itzdem MCAP run log into the paper's Section 4 results: curve, crack
//! stages I-V, states A-E and displacement patterns, as report.json, report.md and figures.
//! It reads only the log, so any archived run can be re-analysed with new settings.
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "analyze", version, about = "Analyse an itzdem run log (MCAP)")]
struct Cli {
    /// The run log (run.mcap); several segments of a resumed run in order (run.mcap
    /// run.1.mcap ...); or a run folder, whose segments are found and read as one run.
    #[arg(required_unless_present = "sweep")]
    log: Vec<PathBuf>,
    /// Collect every run of a sweep output folder into sweep.csv, sweep.json, sweep.md and
    /// sweep.png instead of analysing one log.
    #[arg(long, conflicts_with_all = ["log", "config", "out"])]
    sweep: Option<PathBuf>,
    /// Analysis settings (format of pipelines/analysis.toml); overrides those stored in the log.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (default: the log's folder).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write ParaView files instead of the analysis: DIR/run.pvd and one VTK PolyData file
    /// per particle frame (particles with their fields, the cracks so far as lines).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "out"])]
    vtk: Option<PathBuf>,
    /// With --vtk: also write the intact bonds as lines.
    #[arg(long, requires = "vtk")]
    vtk_bonds: bool,
    /// With --vtk: at most N frames, evenly spread over the run (first and last included).
    #[arg(long, value_name = "N", requires = "vtk")]
    vtk_frames: Option<usize>,
}

/// `analyze LOG --vtk DIR`: the ParaView export of the run.
fn export_vtk(cli: &Cli, dir: &std::path::Path) -> ExitCode {
    let opts = itzdem::analysis::vtk::VtkOptions {
        bonds: cli.vtk_bonds,
        max_frames: cli.vtk_frames,
    };
    let started = std::time::Instant::now();
    let chain = match cli.log.as_slice() {
        [one] if one.is_dir() => itzdem::record::LogChain::open_dir(one),
        logs => itzdem::record::LogChain::open(logs),
    };
    match chain.and_then(|c| itzdem::analysis::vtk::export_vtk(&c, dir, &opts)) {
        Ok(x) => {
            println!(
                "vtk: {} of {} frames, {:.1} MB, {} ({:.1} s)",
                x.frames,
                x.frames_in_log,
                x.bytes as f64 / 1e6,
                x.pvd.display(),
                started.elapsed().as_secs_f64()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("analyze: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(dir) = &cli.sweep {
        return match itzdem::sweep::collect(dir) {
            Ok(table) => {
                print!("{}", table.summary());
                if table.missing.is_empty() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(2)
                }
            }
            Err(e) => {
                eprintln!("analyze: error: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let Some(log) = cli.log.first().cloned() else {
        eprintln!("analyze: error: give a run log or --sweep DIR");
        return ExitCode::FAILURE;
    };
    if let Some(dir) = &cli.vtk {
        return export_vtk(&cli, dir);
    }
    let out = cli.out.clone().unwrap_or_else(|| {
        if log.is_dir() {
            return log.clone();
        }
        log.parent()
            .map(|p| p.to_path_buf())
            .unwrap_or_else(|| PathBuf::from("."))
    });
    let result = if cli.log.len() == 1 {
        itzdem::analysis::analyze_log(&log, cli.config.as_deref(), &out)
    } else {
        itzdem::analysis::analyze_logs(&cli.log, cli.config.as_deref(), &out)
    };
    match result {
        Ok(report) => {
            if let Some(t) = &report.truncated {
                eprintln!("analyze: warning: {t}");
            }
            let opt = |v: Option<f64>, digits: usize| {
                v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.digits$}"))
            };
            println!(
                "peak {:.2} MPa at strain {:.3e}, E {} GPa, nu {}",
                report.peak_stress_mpa,
                report.peak_strain,
                opt(report.youngs_modulus_gpa, 1),
                opt(report.poisson_ratio, 3)
            );
            println!("report: {}", out.join("report.md").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("analyze: error: {e}");
            ExitCode::FAILURE
        }
    }
}
