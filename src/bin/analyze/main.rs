//! `analyze`: replay an itzdem MCAP log into a report and figures.
use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("analyze: not built yet");
    ExitCode::FAILURE
}
