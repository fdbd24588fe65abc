//! Stage 3, the scenario: what is done to a specimen. Plain functions over the engine and the
//! recorder; the engine knows nothing of logging, the recorder nothing of physics.
pub mod measure;
pub mod uniaxial;
