//! Stage 1: pipeline -> specimen. Aggregates (paper Eqs. 1-4), a dense random disk assembly,
//! phases, ITZ particle layers and the bonded contacts with their classes.
//!
//! `Specimen` is the single hand-off to the run stage; it is saved and reloaded so a run never
//! has to regenerate it. Everything here is seeded and single-valued: the same pipeline and
//! seed give the same specimen bit for bit.

use crate::material::ContactClass;

/// Particle phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    Mortar = 0,
    Aggregate = 1,
}

/// One aggregate polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregate {
    pub id: u32,
    /// Size class (0 = coarse).
    pub size_class: u32,
    /// Circle centre (m).
    pub centre: [f64; 2],
    /// Circumradius (m).
    pub radius: f64,
    /// Vertices, counter-clockwise (m).
    pub vertices: Vec<[f64; 2]>,
}

/// Particles as structure of arrays (SI units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub radius: Vec<f64>,
    pub phase: Vec<Phase>,
    /// 0 aggregate, 1..3 ITZ particle layers, 4 bulk mortar.
    pub itz_layer: Vec<u8>,
    /// Aggregate id, or -1 for mortar.
    pub aggregate_id: Vec<i32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Bonded contacts at installation, `i < j`, sorted by (i, j).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bonds {
    pub i: Vec<u32>,
    pub j: Vec<u32>,
    pub class: Vec<ContactClass>,
}

impl Bonds {
    /// Number of bonds.
    pub fn len(&self) -> usize {
        self.i.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.i.is_empty()
    }
}

/// A generated specimen: geometry, phases and bonds. Materials come from the pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Specimen {
    /// Width and height of the specimen box (m).
    pub width: f64,
    pub height: f64,
    pub seed: u64,
    /// The pipeline text it was built from.
    pub pipeline_toml: String,
    pub particles: Particles,
    pub bonds: Bonds,
    pub aggregates: Vec<Aggregate>,
}
