//! The direct tension test: the prism's end bands (the particles within `grip_band_mm` of the
//! bottom and the top at the start of loading) are carried by the grips, moved rigidly with
//! them (fixed velocity: no rotation, no lateral motion, as glued steel plates), and pulled
//! apart at the platen velocity each. It runs the loop of [`super::uniaxial`] (no platens are
//! installed); what differs is the measurement: the tensile stress is the mean of the two
//! grips' pulls over width x t, the strain the grips' separation change over the free length
//! between the bands, [`free_length`] (elongation positive), and the run stops when the softening branch falls below
//! `stop_post_peak_fraction` of the peak.
use crate::config::Pipeline;
use crate::engine::Engine;

/// The free length between the grips (m) of the particles at `y` with radii `r` under the
/// pipeline's bands: from the highest centre of the bottom grip to the lowest of the top
/// grip, the length of the bonds the pull stretches.
pub fn free_length(y: &[f64], r: &[f64], p: &Pipeline) -> f64 {
    Grips::new(y, r, p.experiment.grip_band_mm * 1e-3).free_length(y)
}

/// The particles the grips carry.
#[derive(Debug, Clone)]
pub struct Grips {
    bottom: Vec<u32>,
    top: Vec<u32>,
}

impl Grips {
    /// The particles whose lower (upper) edge is within `band` (m) of the lowest (highest)
    /// particle edge in the reference configuration `y`, `r`.
    pub fn new(y: &[f64], r: &[f64], band: f64) -> Grips {
        let lo = y
            .iter()
            .zip(r)
            .map(|(y, r)| y - r)
            .fold(f64::INFINITY, f64::min);
        let hi = y
            .iter()
            .zip(r)
            .map(|(y, r)| y + r)
            .fold(f64::NEG_INFINITY, f64::max);
        let pick = |f: &dyn Fn(usize) -> bool| -> Vec<u32> {
            (0..y.len()).filter(|&k| f(k)).map(|k| k as u32).collect()
        };
        Grips {
            bottom: pick(&|k| y[k] - r[k] < lo + band),
            top: pick(&|k| y[k] + r[k] > hi - band),
        }
    }

    /// Sets the grips' particles moving apart at `v` (m/s) each, fixed otherwise.
    pub fn drive(&self, engine: &mut Engine, v: f64) {
        for &k in &self.bottom {
            engine.fix_velocity(k as usize, 0.0, -v, 0.0);
        }
        for &k in &self.top {
            engine.fix_velocity(k as usize, 0.0, v, 0.0);
        }
    }

    /// The pull of the specimen on the (bottom, top) grip (N, tension positive): minus the
    /// resultant contact force on its particles along its own outward direction.
    pub fn forces(&self, engine: &Engine) -> (f64, f64) {
        let (_, fy, _) = engine.forces();
        let sum = |ks: &[u32]| ks.iter().map(|&k| fy[k as usize]).sum::<f64>();
        (sum(&self.bottom), -sum(&self.top))
    }

    /// The grips' separation change (m): mean y displacement of the top grip minus the
    /// bottom's, from the reference `y_ref`.
    pub fn elongation(&self, engine: &Engine, y_ref: &[f64]) -> f64 {
        let y = engine.y();
        let mean = |ks: &[u32]| {
            ks.iter()
                .map(|&k| y[k as usize] - y_ref[k as usize])
                .sum::<f64>()
                / ks.len().max(1) as f64
        };
        mean(&self.top) - mean(&self.bottom)
    }

    /// The free length between the grips in the configuration `y` (see [`free_length`]).
    pub fn free_length(&self, y: &[f64]) -> f64 {
        let top = self
            .top
            .iter()
            .map(|&k| y[k as usize])
            .fold(f64::INFINITY, f64::min);
        let bottom = self
            .bottom
            .iter()
            .map(|&k| y[k as usize])
            .fold(f64::NEG_INFINITY, f64::max);
        top - bottom
    }

    /// Particles in the (bottom, top) grip.
    pub fn sizes(&self) -> (usize, usize) {
        (self.bottom.len(), self.top.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bands_take_the_end_particles() {
        let y = [0.001, 0.005, 0.009, 0.0195];
        let r = [0.001; 4];
        let g = Grips::new(&y, &r, 0.0045);
        assert_eq!(g.bottom, vec![0, 1]);
        assert_eq!(g.top, vec![3]);
    }
}
