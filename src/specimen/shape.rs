//! Specimen outlines other than the packing box: a disc (Brazilian splitting test) is cut
//! from its diameter x diameter box. The aggregates are placed inside the disc
//! (`aggregates::generate_in`); the packing fills the box and [`clip_to_disc`] keeps the
//! particles the disc holds entirely, before the particles are numbered and bonded.
use super::packing::Disks;

/// Area (m^2) of a disc of diameter `d` (m).
pub fn disc_area(d: f64) -> f64 {
    0.25 * std::f64::consts::PI * d * d
}

/// Whether the circle of radius `r` at `(x, y)` lies inside the disc of diameter `d` centred
/// in its `d` x `d` box.
pub fn circle_in_disc(d: f64, x: f64, y: f64, r: f64) -> bool {
    let c = 0.5 * d;
    (x - c).hypot(y - c) + r <= c
}

/// The disks of `disks` inside the disc of diameter `d` centred in the `d` x `d` box, in
/// their order.
pub fn clip_to_disc(disks: &Disks, d: f64) -> Disks {
    let keep: Vec<usize> = (0..disks.x.len())
        .filter(|&k| circle_in_disc(d, disks.x[k], disks.y[k], disks.r[k]))
        .collect();
    let pick = |v: &[f64]| keep.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    Disks {
        x: pick(&disks.x),
        y: pick(&disks.y),
        r: pick(&disks.r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_only_disks_wholly_inside() {
        let d = 0.01;
        let disks = Disks {
            x: vec![0.005, 0.0005, 0.005, 0.0099],
            y: vec![0.005, 0.0005, 0.0095, 0.005],
            r: vec![0.001, 0.0004, 0.0004, 0.0002],
        };
        let c = clip_to_disc(&disks, d);
        // The centre disk and the one just inside the top of the rim stay; the corner one
        // and the one crossing the rim at the right go.
        assert_eq!(c.x, vec![0.005, 0.005]);
        assert_eq!(c.y, vec![0.005, 0.0095]);
        assert!((disc_area(2.0) - std::f64::consts::PI).abs() < 1e-15);
    }
}
