//! The stress in a region from the contact forces (Love-Weber): sigma = -(1/A) sum over the
//! contacts in the region of f (x) l, f the force on the second particle, l the branch
//! vector from the first to the second. Read-only; the step never calls it.
use super::{Engine, FLAG_BONDED, THICKNESS, norm};
use crate::contact;

impl Engine {
    /// Contact `c`'s normal and shear force now (N; compression positive): the linear part's
    /// at the current gap with its stored shear force, plus the bond's stored forces. The
    /// unbalanced-force ratio and [`Engine::region_stress`] read contacts this way.
    pub(super) fn contact_force_now(&self, c: usize) -> (f64, f64) {
        let [i, j] = self.pairs[c];
        let (iu, ju) = (i as usize, j as usize);
        let h = &self.hist[c];
        let gap = norm(self.x[ju] - self.x[iu], self.y[ju] - self.y[iu])
            - self.radius[iu]
            - self.radius[ju]
            - self.g0[c];
        let (mut fn_, mut fs) = (0.0, 0.0);
        if gap < 0.0 {
            let p = &self.props[self.class[c] as usize];
            let kn = contact::linear::normal_stiffness(
                p.linear_modulus,
                THICKNESS,
                self.radius[iu],
                self.radius[ju],
            );
            fn_ = -kn * gap;
            fs = h.fs;
        }
        if self.flags[c] & FLAG_BONDED != 0 {
            fn_ += h.bond.fn_;
            fs += h.bond.fs;
        }
        (fn_, fs)
    }

    /// The mean stress (Pa, tension positive) `[xx, yy, xy]` over the circle of radius `a`
    /// (m) about `(cx, cy)`: every particle-particle contact whose midpoint of the two
    /// centres lies inside counts, over the circle's area times the thickness. The forces
    /// are the linear part's at the current gap and the stored shear and bond forces, as
    /// [`Engine::unbalanced_force_ratio`] takes them.
    pub fn region_stress(&self, cx: f64, cy: f64, a: f64) -> [f64; 3] {
        self.assert_contacts_here();
        let mut s = [0.0f64; 4];
        for c in 0..self.pairs.len() {
            let [i, j] = self.pairs[c];
            let (iu, ju) = (i as usize, j as usize);
            let (mx, my) = (
                0.5 * (self.x[iu] + self.x[ju]),
                0.5 * (self.y[iu] + self.y[ju]),
            );
            if (mx - cx).hypot(my - cy) > a {
                continue;
            }
            let (lx, ly) = (self.x[ju] - self.x[iu], self.y[ju] - self.y[iu]);
            let d = norm(lx, ly);
            let (nx, ny) = (lx / d, ly / d);
            let (fn_, fs) = self.contact_force_now(c);
            // Force on j: fn n + fs t, t = (-ny, nx); compression positive fn.
            let (fx, fy) = (fn_ * nx - fs * ny, fn_ * ny + fs * nx);
            s[0] += fx * lx;
            s[1] += fy * ly;
            s[2] += fx * ly;
            s[3] += fy * lx;
        }
        let area = std::f64::consts::PI * a * a * THICKNESS;
        [-s[0] / area, -s[1] / area, -0.5 * (s[2] + s[3]) / area]
    }
}
