//! How damage starts: the distribution of every intact bond's failure index, by contact class,
//! at each `/bonds` frame before the peak (`report.json` "failure_index", a table in
//! report.md, `failure_index.png`).
//!
//! The index is the engine's own criterion ([`parallel_bond::loads`], the test the engine
//! applies after every bond update): the larger of `sigma / sigma_c` (peripheral tensile stress
//! over tensile strength) and `tau / tau_c` (shear stress over the Mohr-Coulomb shear strength
//! at the bond's average normal stress), with the class strengths times the bond's strength
//! factor, so a bond breaks in the step its index reaches 1. Geometry, class properties and
//! strength factors come from the specimen and the pipeline stored in the log, as the engine
//! derives them; forces and moments from the frame, recorded as f32 (relative rounding 6e-8).
use super::curve::Curve;
use crate::contact::parallel_bond::{self, BondForces, BondGeometry};
use crate::error::{Error, Result};
use crate::material::{ContactClass, ContactProps, N_CLASSES, bond_strength_factors};
use crate::proto;
use serde::{Deserialize, Serialize};

/// Quantiles reported per class.
pub const QUANTILES: [f64; 4] = [0.5, 0.9, 0.99, 0.999];
/// Index levels whose exceedance share is reported.
pub const LEVELS: [f64; 3] = [0.5, 0.8, 0.9];
/// PFC pb_state of an intact bond in `BondFrame::state`.
const INTACT: u8 = 3;

/// What the engine knows of each bond to test it.
pub struct BondModel {
    props: [ContactProps; N_CLASSES],
    class: Vec<ContactClass>,
    geometry: Vec<BondGeometry>,
    /// Strength factor per bond, empty without scatter.
    strength: Vec<f64>,
}

impl BondModel {
    /// From a `/specimen` message and its stored pipeline.
    pub fn of_specimen(sp: &proto::Specimen) -> Result<BondModel> {
        let p = crate::config::Pipeline::from_stored_toml(&sp.pipeline_toml, "stored pipeline")?;
        BondModel::new(&p, sp)
    }

    /// From a `/specimen` message and the pipeline `p` it was run with.
    pub fn new(p: &crate::config::Pipeline, sp: &proto::Specimen) -> Result<BondModel> {
        let props = crate::material::class_properties(p);
        let n = sp.bond_i.len();
        if sp.bond_j.len() != n || sp.bond_class.len() != n {
            return Err(Error::Other(format!(
                "failure index: {n} bond_i but {} bond_j and {} bond_class",
                sp.bond_j.len(),
                sp.bond_class.len()
            )));
        }
        let mut class = Vec::with_capacity(n);
        let mut geometry = Vec::with_capacity(n);
        for k in 0..n {
            let c = ContactClass::from_index(sp.bond_class[k]).ok_or_else(|| {
                Error::Other(format!(
                    "failure index: bond {k} has class {}",
                    sp.bond_class[k]
                ))
            })?;
            let (i, j) = (sp.bond_i[k] as usize, sp.bond_j[k] as usize);
            let (Some(&ri), Some(&rj)) = (sp.radius.get(i), sp.radius.get(j)) else {
                return Err(Error::Other(format!(
                    "failure index: bond {k} joins particles {i}-{j} of {}",
                    sp.radius.len()
                )));
            };
            class.push(c);
            geometry.push(BondGeometry::new(&props[c as usize], sp.thickness, ri, rj));
        }
        let strength = bond_strength_factors(p, &class);
        Ok(BondModel {
            props,
            class,
            geometry,
            strength,
        })
    }

    pub fn len(&self) -> usize {
        self.class.len()
    }

    pub fn is_empty(&self) -> bool {
        self.class.is_empty()
    }

    /// Failure index of bond `b` carrying `f` (the engine's test, [`parallel_bond::loads`]).
    pub fn index(&self, b: usize, f: &BondForces) -> f64 {
        let s = self.strength.get(b).copied().unwrap_or(1.0);
        parallel_bond::failure_index(&self.props[self.class[b] as usize], &self.geometry[b], s, f)
    }

    /// The indices of the intact bonds of `frame`, per class (index order), each sorted.
    pub fn frame_indices(&self, frame: &proto::BondFrame) -> Result<Vec<Vec<f64>>> {
        let n = self.len();
        let lens = [
            frame.state.len(),
            frame.normal_force.len(),
            frame.shear_force.len(),
            frame.moment.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(Error::Other(format!(
                "failure index: /bonds frame at step {} has {lens:?} entries for {n} bonds",
                frame.step
            )));
        }
        let mut out = vec![Vec::new(); N_CLASSES];
        for b in 0..n {
            if frame.state[b] != INTACT {
                continue;
            }
            let f = BondForces {
                fn_: frame.normal_force[b] as f64,
                fs: frame.shear_force[b] as f64,
                m: frame.moment[b] as f64,
            };
            out[self.class[b] as usize].push(self.index(b, &f));
        }
        for v in &mut out {
            v.sort_by(f64::total_cmp);
        }
        Ok(out)
    }
}

/// The distribution of one class at one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassIndex {
    /// `aggregate`, `itz1`..`itz5`, `mortar`.
    pub class: String,
    pub intact_bonds: u64,
    /// Index at [`QUANTILES`] (nearest rank), then the maximum; empty without bonds.
    pub quantiles: Vec<f64>,
    pub max: Option<f64>,
    /// Share of the intact bonds with an index above each of [`LEVELS`].
    pub share_above: Vec<f64>,
}

impl ClassIndex {
    fn of(class: ContactClass, sorted: &[f64]) -> ClassIndex {
        let n = sorted.len();
        let rank = |q: f64| sorted[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
        ClassIndex {
            class: class.key().to_string(),
            intact_bonds: n as u64,
            quantiles: if n == 0 {
                Vec::new()
            } else {
                QUANTILES.iter().map(|&q| rank(q)).collect()
            },
            max: sorted.last().copied(),
            share_above: LEVELS
                .iter()
                .map(|&l| {
                    let above = n - sorted.partition_point(|&x| x <= l);
                    if n == 0 { 0.0 } else { above as f64 / n as f64 }
                })
                .collect(),
        }
    }
}

/// One `/bonds` frame before the peak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameIndex {
    pub step: u64,
    pub stress_mpa: f64,
    /// `sigma / sigma_peak` at the frame's step (stress curve interpolated).
    pub fraction_of_peak: f64,
    pub classes: Vec<ClassIndex>,
}

/// `report.json` "failure_index".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureIndexReport {
    pub definition: String,
    pub quantiles: Vec<f64>,
    pub levels: Vec<f64>,
    /// Every `/bonds` frame at or before the peak step, in step order.
    pub frames: Vec<FrameIndex>,
}

/// Sorted indices per class of the frames drawn in `failure_index.png`.
pub struct Survival {
    pub step: u64,
    pub fraction_of_peak: f64,
    pub sorted: Vec<Vec<f64>>,
}

/// Frames drawn: the ones nearest 50 % and 80 % of the peak, and the last before it.
pub const PLOT_FRACTIONS: [f64; 3] = [0.5, 0.8, 1.0];

fn definition() -> String {
    "failure index of each intact bond = max(sigma / sigma_c, tau / tau_c): the engine's own \
     break test (contact::parallel_bond::loads; sigma peripheral tensile stress incl. the \
     moment, tau shear stress, tau_c = c - min(sigma_avg, sigma_c) tan(phi), strengths times \
     the bond's strength factor), from the f32 forces of each /bonds frame at or before the \
     peak; quantiles by nearest rank"
        .to_string()
}

/// The report over the frames `steps` (sorted) loaded by `load`, on the curve `c`; the
/// frames to plot ([`PLOT_FRACTIONS`]) keep their sorted indices.
pub fn failure_index(
    model: &BondModel,
    c: &Curve,
    steps: &[u64],
    mut load: impl FnMut(u64) -> Result<proto::BondFrame>,
) -> Result<(FailureIndexReport, Vec<Survival>)> {
    let pk = c.peak_point();
    let pre: Vec<(u64, f64, f64)> = steps
        .iter()
        .filter(|&&s| s as f64 <= pk.step)
        .map(|&s| {
            let st = c.at_step(s as f64).stress_mpa;
            (s, st, st / pk.stress_mpa)
        })
        .collect();
    let mut plot: Vec<u64> = PLOT_FRACTIONS
        .iter()
        .filter_map(|&f| {
            pre.iter()
                .min_by(|a, b| (a.2 - f).abs().total_cmp(&(b.2 - f).abs()))
                .map(|x| x.0)
        })
        .collect();
    plot.dedup();
    let mut frames = Vec::with_capacity(pre.len());
    let mut survival = Vec::new();
    for &(step, stress_mpa, fraction_of_peak) in &pre {
        let sorted = model.frame_indices(&load(step)?)?;
        frames.push(FrameIndex {
            step,
            stress_mpa,
            fraction_of_peak,
            classes: ContactClass::ALL
                .iter()
                .map(|&k| ClassIndex::of(k, &sorted[k as usize]))
                .collect(),
        });
        if plot.contains(&step) {
            survival.push(Survival {
                step,
                fraction_of_peak,
                sorted,
            });
        }
    }
    Ok((
        FailureIndexReport {
            definition: definition(),
            quantiles: QUANTILES.to_vec(),
            levels: LEVELS.to_vec(),
            frames,
        },
        survival,
    ))
}

/// Frames shown in report.md: the last at or below and the first above each of 50 % and
/// 80 % of the peak, and the last before the peak (indices into `r.frames`, sorted).
pub fn table_frames(r: &FailureIndexReport) -> Vec<usize> {
    let mut k: Vec<usize> = Vec::new();
    for target in [0.5, 0.8] {
        let below = r.frames.iter().rposition(|f| f.fraction_of_peak <= target);
        let above = r.frames.iter().position(|f| f.fraction_of_peak > target);
        k.extend(below.into_iter().chain(above));
    }
    k.extend(r.frames.len().checked_sub(1));
    k.sort_unstable();
    k.dedup();
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_and_shares_by_nearest_rank() {
        let v: Vec<f64> = (1..=1000).map(|k| k as f64 / 1000.0).collect();
        let c = ClassIndex::of(ContactClass::Mortar, &v);
        assert_eq!(c.intact_bonds, 1000);
        assert_eq!(c.quantiles, vec![0.5, 0.9, 0.99, 0.999]);
        assert_eq!(c.max, Some(1.0));
        // Above 0.5: 0.501 .. 1.0 = 500 of 1000.
        assert!((c.share_above[0] - 0.5).abs() < 1e-12);
        assert!((c.share_above[1] - 0.2).abs() < 1e-12);
        assert!((c.share_above[2] - 0.1).abs() < 1e-12);
        let e = ClassIndex::of(ContactClass::Itz1, &[]);
        assert!(e.quantiles.is_empty() && e.max.is_none());
        assert_eq!(e.share_above, vec![0.0; 3]);
    }
}
