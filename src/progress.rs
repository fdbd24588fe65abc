//! Run progress for people: an indicatif bar on a terminal, plain periodic lines when the
//! output is a file or a pipe (CI, Slurm), nothing with `--quiet`.
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// What the run loop reports.
#[derive(Debug, Clone, Copy, Default)]
pub struct Status {
    pub step: u64,
    pub strain: f64,
    pub stress_mpa: f64,
    pub peak_mpa: f64,
    pub cracks: u64,
    pub steps_per_second: f64,
}

enum Mode {
    Bar(ProgressBar),
    Plain { last: Instant, every: Duration },
    Quiet,
}

/// Progress display; the bar's length is the maximum strain in micro-strain.
pub struct Progress {
    mode: Mode,
}

impl Progress {
    /// `max_strain` sets the bar length; `quiet` silences everything.
    pub fn new(quiet: bool, max_strain: f64) -> Progress {
        let mode = if quiet {
            Mode::Quiet
        } else if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new((max_strain * 1e6).ceil() as u64);
            bar.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:30} strain {pos}e-6 {msg} ETA {eta}",
                )
                .expect("static template is valid"),
            );
            Mode::Bar(bar)
        } else {
            Mode::Plain {
                last: Instant::now(),
                every: Duration::from_secs(10),
            }
        };
        Progress { mode }
    }

    /// Report the current state (cheap; call it every few hundred steps).
    pub fn update(&mut self, s: &Status) {
        let msg = format!(
            "stress {:.2} MPa (peak {:.2}) cracks {} | {:.0} steps/s",
            s.stress_mpa, s.peak_mpa, s.cracks, s.steps_per_second
        );
        match &mut self.mode {
            Mode::Bar(bar) => {
                bar.set_position((s.strain.max(0.0) * 1e6) as u64);
                bar.set_message(msg);
            }
            Mode::Plain { last, every } => {
                if last.elapsed() >= *every {
                    *last = Instant::now();
                    eprintln!("step {} strain {:.3e} {}", s.step, s.strain, msg);
                }
            }
            Mode::Quiet => {}
        }
    }

    /// Print a line without breaking the bar.
    pub fn println(&self, line: &str) {
        match &self.mode {
            Mode::Bar(bar) => bar.println(line),
            Mode::Plain { .. } => eprintln!("{line}"),
            Mode::Quiet => {}
        }
    }

    /// Remove the bar.
    pub fn finish(&self) {
        if let Mode::Bar(bar) = &self.mode {
            bar.finish_and_clear();
        }
    }
}
