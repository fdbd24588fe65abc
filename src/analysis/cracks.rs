//! Crack statistics: counts by mode and contact class, location zones, orientation relative to
//! the loading axis (y), and clustering of adjacent cracks into macro-cracks.
//!
//! A crack runs along the tangent of its contact normal, so its line makes the angle
//! `acos(|cos(normal_angle)|)` with the y axis: 0 deg = parallel to the load (the lateral-tension
//! cracks of stage I), 90 deg = perpendicular.
use super::grid::Grid;
use crate::proto::{Crack, CrackMode};
use serde::{Deserialize, Serialize};

/// Crack counts by mode and contact class. `total` counts every crack, including ones whose
/// mode or class a foreign log left unspecified or out of range.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CrackCounts {
    pub total: u64,
    pub tensile: u64,
    pub shear: u64,
    pub aggregate: u64,
    pub itz1: u64,
    pub itz2: u64,
    pub itz3: u64,
    pub itz4: u64,
    pub itz5: u64,
    pub mortar: u64,
}

impl CrackCounts {
    /// Count one crack.
    pub fn add(&mut self, c: &Crack) {
        self.total += 1;
        match CrackMode::try_from(c.mode) {
            Ok(CrackMode::Tensile) => self.tensile += 1,
            Ok(CrackMode::Shear) => self.shear += 1,
            _ => {}
        }
        match c.contact_class {
            0 => self.aggregate += 1,
            1 => self.itz1 += 1,
            2 => self.itz2 += 1,
            3 => self.itz3 += 1,
            4 => self.itz4 += 1,
            5 => self.itz5 += 1,
            6 => self.mortar += 1,
            _ => {}
        }
    }

    /// All ITZ layers together.
    pub fn itz(&self) -> u64 {
        self.itz1 + self.itz2 + self.itz3 + self.itz4 + self.itz5
    }

    /// Counts of a set of cracks.
    pub fn of<'a>(cracks: impl IntoIterator<Item = &'a Crack>) -> CrackCounts {
        let mut c = CrackCounts::default();
        for k in cracks {
            c.add(k);
        }
        c
    }
}

/// The specimen's initial bounding box (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extent {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Extent {
    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }
    pub fn centre(&self) -> [f64; 2] {
        [0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1)]
    }
}

/// Location zone of a crack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Zone {
    Centre,
    NearPlatens,
    Elsewhere,
}

/// Which zone `(x, y)` lies in. Near-platen bands take precedence over the centre box.
pub fn zone(e: &Extent, x: f64, y: f64, platen_band: f64, centre_frac: f64) -> Zone {
    let h = e.height();
    if y <= e.y0 + platen_band * h || y >= e.y1 - platen_band * h {
        return Zone::NearPlatens;
    }
    let [cx, cy] = e.centre();
    if (x - cx).abs() <= 0.5 * centre_frac * e.width() && (y - cy).abs() <= 0.5 * centre_frac * h {
        Zone::Centre
    } else {
        Zone::Elsewhere
    }
}

/// Counts per zone.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ZoneCounts {
    pub centre: u64,
    pub near_platens: u64,
    pub elsewhere: u64,
}

impl ZoneCounts {
    pub fn add(&mut self, z: Zone) {
        match z {
            Zone::Centre => self.centre += 1,
            Zone::NearPlatens => self.near_platens += 1,
            Zone::Elsewhere => self.elsewhere += 1,
        }
    }
}

/// Acute angle (deg, 0..=90) between a crack line and the loading (y) axis.
pub fn angle_to_load_axis_deg(normal_angle: f64) -> f64 {
    normal_angle.cos().abs().min(1.0).acos().to_degrees()
}

/// Direction angle (rad) of the crack line (the tangent of the contact normal), in [0, pi).
pub fn tangent_angle(normal_angle: f64) -> f64 {
    (normal_angle + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI)
}

/// Orientation summary of a set of cracks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Orientation {
    /// Mean acute angle between crack lines and the loading axis (deg); isotropic gives 45.
    pub mean_angle_to_load_deg: Option<f64>,
    /// Share of cracks within 30 deg of the loading axis (isotropic gives 1/3).
    pub fraction_within_30deg_of_load: Option<f64>,
}

pub fn orientation<'a>(cracks: impl IntoIterator<Item = &'a Crack>) -> Orientation {
    let (mut n, mut sum, mut near) = (0u64, 0.0, 0u64);
    for c in cracks {
        if !c.normal_angle.is_finite() {
            continue;
        }
        let a = angle_to_load_axis_deg(c.normal_angle);
        n += 1;
        sum += a;
        if a <= 30.0 {
            near += 1;
        }
    }
    if n == 0 {
        return Orientation::default();
    }
    Orientation {
        mean_angle_to_load_deg: Some(sum / n as f64),
        fraction_within_30deg_of_load: Some(near as f64 / n as f64),
    }
}

/// Union-find with path halving.
struct Dsu(Vec<u32>);

impl Dsu {
    fn find(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let p = self.0[i as usize];
            self.0[i as usize] = self.0[p as usize];
            i = p;
        }
        i
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            // Smaller root wins so labels do not depend on visiting order.
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.0[hi as usize] = lo;
        }
    }
}

/// Cluster cracks: two are linked when their centres are within `dist` and their crack lines
/// (direction angles in [0, pi)) differ by less than `angle_tol` (rad); clusters are the
/// connected components. Returns a label per crack, labels 0..k numbered by first member.
pub fn cluster(xs: &[f64], ys: &[f64], tangent: &[f64], dist: f64, angle_tol: f64) -> Vec<u32> {
    let n = xs.len().min(ys.len()).min(tangent.len());
    let grid = Grid::new(&xs[..n], &ys[..n], dist);
    let mut dsu = Dsu((0..n as u32).collect());
    let d2 = dist * dist;
    for i in 0..n {
        let (x, y) = (xs[i], ys[i]);
        grid.for_each_in_box(x - dist, y - dist, x + dist, y + dist, |j| {
            if j <= i {
                return;
            }
            let (dx, dy) = (xs[j] - x, ys[j] - y);
            if dx * dx + dy * dy > d2 {
                return;
            }
            let mut da = (tangent[i] - tangent[j]).rem_euclid(std::f64::consts::PI);
            da = da.min(std::f64::consts::PI - da);
            if da < angle_tol {
                dsu.union(i as u32, j as u32);
            }
        });
    }
    let mut label = vec![u32::MAX; n];
    let mut root_label = vec![u32::MAX; n];
    let mut next = 0;
    for (i, l) in label.iter_mut().enumerate() {
        let r = dsu.find(i as u32) as usize;
        if root_label[r] == u32::MAX {
            root_label[r] = next;
            next += 1;
        }
        *l = root_label[r];
    }
    label
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crack(step: u64, class: u32, mode: CrackMode, x: f64, y: f64, na: f64) -> Crack {
        Crack {
            step,
            contact_class: class,
            mode: mode as i32,
            x,
            y,
            normal_angle: na,
            ..Default::default()
        }
    }

    #[test]
    fn counts_by_class_and_mode() {
        let cs = vec![
            crack(1, 1, CrackMode::Tensile, 0.0, 0.0, 0.0),
            crack(2, 1, CrackMode::Shear, 0.0, 0.0, 0.0),
            crack(3, 6, CrackMode::Tensile, 0.0, 0.0, 0.0),
            crack(4, 0, CrackMode::Shear, 0.0, 0.0, 0.0),
            crack(5, 5, CrackMode::Tensile, 0.0, 0.0, 0.0),
            crack(6, 9, CrackMode::Unspecified, 0.0, 0.0, 0.0),
        ];
        let c = CrackCounts::of(&cs);
        assert_eq!(c.total, 6);
        assert_eq!((c.tensile, c.shear), (3, 2));
        assert_eq!(
            (c.aggregate, c.itz1, c.itz5, c.mortar, c.itz()),
            (1, 2, 1, 1, 3)
        );
    }

    #[test]
    fn zones_and_orientation() {
        let e = Extent {
            x0: 0.0,
            y0: 0.0,
            x1: 1.0,
            y1: 2.0,
        };
        assert_eq!(zone(&e, 0.5, 1.0, 0.15, 0.5), Zone::Centre);
        assert_eq!(zone(&e, 0.5, 0.2, 0.15, 0.5), Zone::NearPlatens);
        assert_eq!(zone(&e, 0.5, 1.9, 0.15, 0.5), Zone::NearPlatens);
        assert_eq!(zone(&e, 0.1, 1.0, 0.15, 0.5), Zone::Elsewhere);
        // Normal along x -> crack along y -> parallel to the load.
        assert!(angle_to_load_axis_deg(0.0).abs() < 1e-12);
        assert!((angle_to_load_axis_deg(std::f64::consts::FRAC_PI_2) - 90.0).abs() < 1e-9);
        assert!((angle_to_load_axis_deg(std::f64::consts::PI) - 0.0).abs() < 1e-6);
        assert!((angle_to_load_axis_deg(-std::f64::consts::FRAC_PI_4 * 3.0) - 45.0).abs() < 1e-9);
        let cs = [
            crack(1, 1, CrackMode::Tensile, 0.0, 0.0, 0.0),
            crack(
                1,
                1,
                CrackMode::Tensile,
                0.0,
                0.0,
                std::f64::consts::FRAC_PI_2,
            ),
        ];
        let o = orientation(&cs);
        assert!((o.mean_angle_to_load_deg.unwrap() - 45.0).abs() < 1e-9);
        assert_eq!(o.fraction_within_30deg_of_load, Some(0.5));
    }

    #[test]
    fn clustering_links_near_aligned_cracks_only() {
        // A vertical chain of 5 cracks 1 apart, a far one, and one near the chain but crossing it.
        let xs = [0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 0.5];
        let ys = [0.0, 1.0, 2.0, 3.0, 4.0, 0.0, 2.0];
        let v = std::f64::consts::FRAC_PI_2;
        // pi - 0.05 is within 0.1 rad of 0.05 across the wrap.
        let t = [v, v + 0.1, v - 0.1, v, v, v, 0.0];
        let l = cluster(&xs, &ys, &t, 1.5, 30f64.to_radians());
        assert_eq!(&l[..5], &[0, 0, 0, 0, 0]);
        assert_eq!(l[5], 1);
        assert_eq!(l[6], 2);
        let l = cluster(
            &[0.0, 0.5],
            &[0.0, 0.0],
            &[0.05, std::f64::consts::PI - 0.05],
            1.0,
            0.2,
        );
        assert_eq!(l, vec![0, 0]);
    }
}
