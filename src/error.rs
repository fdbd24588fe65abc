//! The library's error type. Messages carry the file, key and value at fault so the binaries
//! can print them as one line.
use std::path::PathBuf;

/// Every failure the library reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A pipeline value out of range or inconsistent with another.
    #[error("{file}: `{key}` = {got}: {allowed}")]
    Config {
        file: String,
        key: String,
        got: String,
        allowed: String,
    },
    /// A pipeline file that does not parse (syntax, type, unknown key).
    #[error("{file}: {message}")]
    ConfigParse { file: String, message: String },
    /// Reading or writing a file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Specimen generation could not reach what the pipeline asks.
    #[error("specimen: {0}")]
    Specimen(String),
    /// The solver stopped: NaN, escaping particle, runaway energy.
    #[error("solver stopped at step {step}: {message}")]
    Diverged { step: u64, message: String },
    /// A log that is not a readable itzdem MCAP file.
    #[error("{path}: {message}")]
    Log { path: PathBuf, message: String },
    /// A checkpoint that cannot be written, read, or used for this run (`run --resume`).
    #[error("{path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    /// A calibration setting (an `itzdem calibrate` flag) out of range or inconsistent with
    /// another, or with the pipeline it names.
    #[error("calibrate: {setting} = {got}: {allowed}")]
    Calibrate {
        setting: String,
        got: String,
        allowed: String,
    },
    /// A setting a run over several ranks does not support (`mpirun -n N itzdem run`).
    #[error("a run on {ranks} ranks: `{key}` = {got}: {allowed}")]
    Ranks {
        ranks: usize,
        key: String,
        got: String,
        allowed: String,
    },
    /// Anything else, with context.
    #[error("{0}")]
    Other(String),
}

/// Library result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
