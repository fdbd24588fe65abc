//! # itzdem
//!
//! A 2D discrete-element simulator of concrete at the meso-scale: random polygon aggregates,
//! a dense disk assembly, a three-particle-layer / five-contact-layer interfacial transition
//! zone (ITZ), the linear parallel-bond contact model, uniaxial compression between rigid
//! platens, MCAP run logs and their analysis (Gao, Jia, Zhao, Wang 2024).
//!
//! Data flows one way:
//!
//! ```text
//! pipelines/*.toml -> config::Pipeline -> specimen::Specimen -> engine (SoA state, step)
//!     -> experiment (uniaxial run) -> record (run.mcap) -> analysis (report, figures)
//! ```
//!
//! Lower modules never import higher ones: `material` and `config` know nothing of the
//! solver; `contact` is the pure contact law; `analysis` reads logs through `record`'s
//! message types only, never the engine.

pub mod analysis;
pub mod bench;
pub mod calibrate;
pub mod config;
pub mod contact;
pub mod engine;
pub mod error;
pub mod experiment;
pub mod material;
pub mod plot;
pub mod progress;
pub mod proto;
pub mod ranks;
pub mod record;
pub mod specimen;
pub mod sweep;

pub use error::{Error, Result};
