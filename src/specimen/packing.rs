//! Dense random disk assembly: a closed advancing front (Feng, Han & Owen 2003) followed by
//! void insertion (physics reference, section 7).
//!
//! The front is a closed counter-clockwise chain of disks that grows outward from three
//! mutually tangent seed disks at the box centre, always from the front disk nearest the
//! centre (`A`): a new disk is placed tangent to `A` and its successor `B`; a front disk it
//! would overlap moves `A` or `B` along the front and the disks in between leave the front
//! (they are enclosed). Every disk is therefore born touching two earlier ones, with no
//! overlap and no locked-in force. Of a small pool of radii drawn ahead, each placement uses
//! the one that fits its pocket most snugly, which raises the fraction from 0.818 to 0.825
//! without changing the radius distribution. Disks that would cross the box boundary are
//! kept as "ghosts" on the front so growth stops there, and are dropped at the end; the
//! boundary gaps they leave are then partly filled by inserting disks tangent to two
//! neighbours (or a neighbour and a wall) wherever one fits. This reaches about 0.825 without
//! overlap. Denser assemblies (the paper's counts imply 0.919) come from `overlap`: the
//! disks are packed shrunk and grown back in place, and the engine installs each bond with its
//! overlap as the linear part's force-free reference, so nothing is locked in. Squeezing a
//! packed box and relaxing the overlaps away by projection was tried instead: at 0.5 % area
//! compaction it had not relaxed after 20,000 sweeps (the front's packing is nearly rigid).
//! Everything is sequential and seeded, so the result is bit-identical for a given seed.

use crate::error::{Error, Result};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Relative tolerance below which two disks count as touching, not overlapping. Tangent
/// placements are exact up to rounding (about 1e-16 relative), so this is far above rounding
/// and far below any physically meaningful overlap.
const TOUCH_TOL: f64 = 1e-9;
/// How far along the front (in disks) an overlapped disk is looked for before the placement
/// is abandoned; overlaps are almost always within a few disks of `A` and `B`.
const FRONT_WALK: usize = 256;

/// The generated disks (SI units), in generation order.
#[derive(Debug, Clone, Default)]
pub struct Disks {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub r: Vec<f64>,
}

impl Disks {
    fn push(&mut self, x: f64, y: f64, r: f64) -> u32 {
        self.x.push(x);
        self.y.push(y);
        self.r.push(r);
        (self.x.len() - 1) as u32
    }
    /// Sum of disk areas over the box area.
    pub fn solid_fraction(&self, width: f64, height: f64) -> f64 {
        self.r
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / (width * height)
    }
}

/// Uniform bucket grid over a rectangle (with a margin), cell size >= the largest
/// interaction distance, so a 3 x 3 block of cells holds every candidate neighbour.
pub(crate) struct Grid {
    x0: f64,
    y0: f64,
    inv_cs: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    pub(crate) fn new(x0: f64, y0: f64, w: f64, h: f64, cs: f64) -> Result<Grid> {
        let nx = (w / cs).ceil().max(1.0) as usize + 1;
        let ny = (h / cs).ceil().max(1.0) as usize + 1;
        if nx.saturating_mul(ny) > 200_000_000 {
            return Err(Error::Specimen(format!(
                "neighbour grid of {nx} x {ny} cells is too large"
            )));
        }
        Ok(Grid {
            x0,
            y0,
            inv_cs: 1.0 / cs,
            nx,
            ny,
            cells: vec![Vec::new(); nx * ny],
        })
    }
    fn cell(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = ((x - self.x0) * self.inv_cs).floor().max(0.0) as usize;
        let cy = ((y - self.y0) * self.inv_cs).floor().max(0.0) as usize;
        (cx.min(self.nx - 1), cy.min(self.ny - 1))
    }
    pub(crate) fn insert(&mut self, id: u32, x: f64, y: f64) {
        let (cx, cy) = self.cell(x, y);
        self.cells[cy * self.nx + cx].push(id);
    }
    /// Calls `f` for every id in the 3 x 3 cells around (x, y).
    pub(crate) fn for_near(&self, x: f64, y: f64, mut f: impl FnMut(u32)) {
        let (cx, cy) = self.cell(x, y);
        for gy in cy.saturating_sub(1)..=(cy + 1).min(self.ny - 1) {
            for gx in cx.saturating_sub(1)..=(cx + 1).min(self.nx - 1) {
                for &id in &self.cells[gy * self.nx + gx] {
                    f(id);
                }
            }
        }
    }
}

/// Centre of a disk of radius `r` touching disks a and b, on the right of the line a -> b.
fn tangent_right(ax: f64, ay: f64, ra: f64, bx: f64, by: f64, rb: f64, r: f64) -> Option<[f64; 2]> {
    let (dx, dy) = (bx - ax, by - ay);
    let d = (dx * dx + dy * dy).sqrt();
    let (a, b) = (ra + r, rb + r);
    if d <= 0.0 || d > a + b || d < (a - b).abs() {
        return None;
    }
    let l = (a * a - b * b + d * d) / (2.0 * d);
    let h = (a * a - l * l).max(0.0).sqrt();
    let (ex, ey) = (dx / d, dy / d);
    Some([ax + l * ex + h * ey, ay + l * ey - h * ex])
}

/// Box, radius range and the seeded stream for one packing.
#[derive(Debug, Clone, Copy)]
pub struct PackingSpec {
    pub width: f64,
    pub height: f64,
    pub r_min: f64,
    pub r_max: f64,
    /// Void insertion stops once this solid fraction is reached.
    pub target_solid_fraction: f64,
    /// Densification by overlap `eps` in [0, 0.1): the disks are packed at `(1 - eps)` times
    /// their radii and then grown back, so the assembly holds `1/(1 - eps)^2` as many disks
    /// and touching pairs overlap by about `eps (r1 + r2)`. 0 packs without overlap.
    pub overlap: f64,
}

/// A placement: the front edge (a, b) the new disk closes, and its centre.
type Placement = (u32, u32, [f64; 2]);

struct Front {
    disks: Disks,
    next: Vec<u32>,
    prev: Vec<u32>,
    on_front: Vec<bool>,
    grid: Grid,
}

impl Front {
    fn overlaps(&self, c: [f64; 2], r: f64, skip: [u32; 2], out: &mut Vec<u32>) {
        out.clear();
        let d = &self.disks;
        self.grid.for_near(c[0], c[1], |j| {
            if j == skip[0] || j == skip[1] {
                return;
            }
            let (dx, dy) = (d.x[j as usize] - c[0], d.y[j as usize] - c[1]);
            let s = (r + d.r[j as usize]) * (1.0 - TOUCH_TOL);
            if dx * dx + dy * dy < s * s {
                out.push(j);
            }
        });
    }

    /// Smallest surface gap between a disk (c, r) and any disk other than `skip`, relative
    /// to r (capped at 1): 0 means it touches a third disk and fills a pocket exactly.
    fn snug(&self, c: [f64; 2], r: f64, skip: [u32; 2]) -> f64 {
        let d = &self.disks;
        let mut g = r;
        self.grid.for_near(c[0], c[1], |j| {
            if j == skip[0] || j == skip[1] {
                return;
            }
            let ju = j as usize;
            let gap = (d.x[ju] - c[0]).hypot(d.y[ju] - c[1]) - r - d.r[ju];
            g = g.min(gap.max(0.0));
        });
        g / r
    }

    /// Where a disk of radius `r` goes when placed tangent to front edge a -> b, and the
    /// front edge it then closes (a, b move along the front past overlapped front disks).
    /// `None` when the placement has to be abandoned. Does not change the front.
    fn resolve(&self, a0: u32, b0: u32, r: f64, hits: &mut Vec<u32>) -> Option<Placement> {
        let (mut a, mut b) = (a0, b0);
        loop {
            if a == b || self.next[b as usize] == a {
                return None;
            }
            let d = &self.disks;
            let (ai, bi) = (a as usize, b as usize);
            let c = tangent_right(d.x[ai], d.y[ai], d.r[ai], d.x[bi], d.y[bi], d.r[bi], r)?;
            self.overlaps(c, r, [a, b], hits);
            if hits.is_empty() {
                return Some((a, b, c));
            }
            // Resolve the overlapped front disk nearest along the front; anything else
            // (an enclosed disk, or one far along a front that closed on itself) abandons.
            let mut best: Option<(i64, u32)> = None;
            for &dj in hits.iter() {
                let k = self.offset(a, b, dj)?;
                if best.is_none_or(|(bk, bd)| (k.abs(), -k, dj) < (bk.abs(), -bk, bd)) {
                    best = Some((k, dj));
                }
            }
            let (k, dj) = best?;
            if k > 0 {
                b = dj;
            } else {
                a = dj;
            }
        }
    }

    /// Signed position of `d` along the front: +k if it is k steps after `b`'s predecessor
    /// (so `b` itself is +1), -k if k steps before `a` (a's predecessor is -1).
    fn offset(&self, a: u32, b: u32, d: u32) -> Option<i64> {
        if !self.on_front[d as usize] {
            return None;
        }
        let (mut f, mut bk) = (b, a);
        for k in 1..=FRONT_WALK as i64 {
            if f == d {
                return Some(k);
            }
            f = self.next[f as usize];
            bk = self.prev[bk as usize];
            if bk == d {
                return Some(-k);
            }
            if f == a || bk == b {
                return None;
            }
        }
        None
    }
}

/// Radii drawn ahead; each placement uses the one of them that fits its pocket most snugly
/// and replaces it with a fresh draw, so every drawn radius is eventually placed and the
/// radius distribution stays the drawn (uniform) one. Measured at full scale: 1 -> solid
/// fraction 0.818, 4 -> 0.824, 16 -> 0.825, 64 -> 0.825.
const RADIUS_POOL: usize = 16;

/// The closed-front packing (radii uniform in [rmin, rmax]). The front grows outward from
/// three seed disks at the centre, nearest-to-the-centre disk first (distance scaled by the
/// box's aspect, so all four walls are reached together). A disk that would cross a wall is
/// kept as a ghost on the front, so growth stops there, and dropped at the end.
///
/// An inward front started from a chain of wall-touching disks was tried too: it packs the
/// boundary layer better (0.8267 against 0.8250 at full scale) but leaves a low-density,
/// low-coordination seam where the fronts meet (a 150 mm vertical line down the middle,
/// Z = 3.9 against 4.5), a weak plane along the loading axis, so it is not used.
fn front_pack(w: f64, h: f64, rmin: f64, rmax: f64, rng: &mut ChaCha8Rng) -> Result<Disks> {
    let draw = |rng: &mut ChaCha8Rng| {
        if rmax > rmin {
            rng.random_range(rmin..=rmax)
        } else {
            rmin
        }
    };
    let margin = 6.0 * rmax;
    let grid = Grid::new(
        -margin,
        -margin,
        w + 2.0 * margin,
        h + 2.0 * margin,
        2.0 * rmax,
    )?;
    let est = (w * h / (std::f64::consts::PI * rmin * rmin)) as usize + 1024;
    let mut f = Front {
        disks: Disks {
            x: Vec::with_capacity(est),
            y: Vec::with_capacity(est),
            r: Vec::with_capacity(est),
        },
        next: Vec::with_capacity(est),
        prev: Vec::with_capacity(est),
        on_front: Vec::with_capacity(est),
        grid,
    };
    let mut ghost: Vec<bool> = Vec::with_capacity(est);
    let (cx, cy) = (0.5 * w, 0.5 * h);
    let key = |x: f64, y: f64| {
        let (u, v) = ((x - cx) / w, (y - cy) / h);
        (u * u + v * v).to_bits()
    };
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    let mut active: Vec<bool> = Vec::with_capacity(est);

    // Seed: three mutually tangent disks, 0 and 1 side by side, 2 on top.
    let (r0, r1, r2) = (draw(rng), draw(rng), draw(rng));
    let p0 = [cx - 0.5 * (r0 + r1), cy];
    let p1 = [cx + 0.5 * (r0 + r1), cy];
    let p2 = tangent_right(p1[0], p1[1], r1, p0[0], p0[1], r0, r2)
        .ok_or_else(|| Error::Specimen("seed disks do not touch".into()))?;
    for (p, r) in [(p0, r0), (p1, r1), (p2, r2)] {
        let id = f.disks.push(p[0], p[1], r);
        ghost.push(false);
        f.on_front.push(true);
        active.push(true);
        f.grid.insert(id, p[0], p[1]);
        heap.push(Reverse((key(p[0], p[1]), id)));
    }
    // 0 -> 1 -> 2 -> 0 runs counter-clockwise: the outside is on the right of each edge,
    // where new disks are placed.
    f.next.extend([1, 2, 0]);
    f.prev.extend([2, 0, 1]);

    let mut pool: Vec<f64> = (0..RADIUS_POOL).map(|_| draw(rng)).collect();
    let mut hits = Vec::new();
    while let Some(&Reverse((_, a0))) = heap.peek() {
        if !f.on_front[a0 as usize] || !active[a0 as usize] {
            heap.pop();
            continue;
        }
        let mut best: Option<(f64, usize, Placement)> = None;
        for (k, &rk) in pool.iter().enumerate() {
            if let Some(cand) = f.resolve(a0, f.next[a0 as usize], rk, &mut hits) {
                let sn = f.snug(cand.2, rk, [cand.0, cand.1]);
                if best.as_ref().is_none_or(|(bs, _, _)| sn < *bs) {
                    best = Some((sn, k, cand));
                }
            }
        }
        let Some((_, k, (a, b, c))) = best else {
            active[a0 as usize] = false;
            heap.pop();
            continue;
        };
        let r = pool[k];
        pool[k] = draw(rng);
        // Commit: disks strictly between a and b leave the front.
        let mut e = f.next[a as usize];
        while e != b {
            f.on_front[e as usize] = false;
            e = f.next[e as usize];
        }
        let is_ghost = c[0] - r < 0.0 || c[0] + r > w || c[1] - r < 0.0 || c[1] + r > h;
        let id = f.disks.push(c[0], c[1], r);
        ghost.push(is_ghost);
        f.on_front.push(true);
        f.next.push(b);
        f.prev.push(a);
        active.push(!is_ghost);
        f.next[a as usize] = id;
        f.prev[b as usize] = id;
        f.grid.insert(id, c[0], c[1]);
        if !is_ghost {
            heap.push(Reverse((key(c[0], c[1]), id)));
        }
    }
    let mut out = Disks::default();
    for (i, g) in ghost.iter().enumerate() {
        if !g {
            out.push(f.disks.x[i], f.disks.y[i], f.disks.r[i]);
        }
    }
    Ok(out)
}

/// Generates the assembly: closed-front packing, then void insertion. Errors only on
/// impossible geometry (box too small for the disks).
pub fn pack(spec: &PackingSpec, rng: &mut ChaCha8Rng) -> Result<Disks> {
    let (w, h) = (spec.width, spec.height);
    let (rmin, rmax) = (spec.r_min, spec.r_max);
    if !(rmin > 0.0 && rmax >= rmin && w > 8.0 * rmax && h > 8.0 * rmax) {
        return Err(Error::Specimen(format!(
            "box {w} x {h} m is too small for disks of radius {rmin}..{rmax} m"
        )));
    }
    if spec.overlap > 0.0 {
        // The overlap-free packing of the shrunk disks, grown back in place. Growing pushes a
        // disk at a side up to eps r across it; it is moved back inside.
        let f = 1.0 - spec.overlap;
        let shrunk = PackingSpec {
            r_min: rmin * f,
            r_max: rmax * f,
            target_solid_fraction: spec.target_solid_fraction * f * f,
            overlap: 0.0,
            ..*spec
        };
        let mut d = pack(&shrunk, rng)?;
        for i in 0..d.r.len() {
            let r = (d.r[i] / f).clamp(rmin, rmax);
            d.r[i] = r;
            d.x[i] = d.x[i].clamp(r, w - r);
            d.y[i] = d.y[i].clamp(r, h - r);
        }
        return Ok(d);
    }
    let mut d = front_pack(w, h, rmin, rmax, rng)?;
    let cs = 2.0 * rmax * (1.0 + 1e-9);
    let mut grid = Grid::new(0.0, 0.0, w, h, cs)?;
    for i in 0..d.x.len() {
        grid.insert(i as u32, d.x[i], d.y[i]);
    }
    fill_voids(&mut d, &mut grid, spec, rng);
    Ok(d)
}

fn fits(d: &Disks, grid: &Grid, c: [f64; 2], r: f64, w: f64, h: f64) -> bool {
    if c[0] - r < 0.0 || c[0] + r > w || c[1] - r < 0.0 || c[1] + r > h {
        return false;
    }
    let mut ok = true;
    grid.for_near(c[0], c[1], |j| {
        let j = j as usize;
        let (dx, dy) = (d.x[j] - c[0], d.y[j] - c[1]);
        let s = (r + d.r[j]) * (1.0 - TOUCH_TOL);
        if dx * dx + dy * dy < s * s {
            ok = false;
        }
    });
    ok
}

/// Inserts disks tangent to two neighbours, or to one neighbour and a wall, wherever one fits
/// without overlap, in a fixed order, until no void is left or the target fraction is reached.
fn fill_voids(d: &mut Disks, grid: &mut Grid, spec: &PackingSpec, rng: &mut ChaCha8Rng) {
    let (w, h, rmin, rmax) = (spec.width, spec.height, spec.r_min, spec.r_max);
    let area = w * h;
    let mut solid: f64 = d.r.iter().map(|r| std::f64::consts::PI * r * r).sum();
    let target = spec.target_solid_fraction * area;
    let mut near = Vec::new();
    for _pass in 0..3 {
        let mut inserted = 0usize;
        let n0 = d.x.len();
        for i in 0..n0 {
            if solid >= target {
                return;
            }
            let (xi, yi, ri) = (d.x[i], d.y[i], d.r[i]);
            near.clear();
            grid.for_near(xi, yi, |j| {
                if j as usize != i {
                    near.push(j)
                }
            });
            near.sort_unstable();
            let mut cands: Vec<([f64; 2], f64)> = Vec::new();
            let r_draw = if rmax > rmin {
                rng.random_range(rmin..=rmax)
            } else {
                rmin
            };
            for r in [r_draw, rmin] {
                for &j in &near {
                    let j = j as usize;
                    for (p, q) in [(i, j), (j, i)] {
                        if let Some(c) =
                            tangent_right(d.x[p], d.y[p], d.r[p], d.x[q], d.y[q], d.r[q], r)
                        {
                            cands.push((c, r));
                        }
                    }
                }
                // Walls: tangent to disk i and one side of the box.
                let reach = ri + r;
                for (wall_is_x, at) in [(true, r), (true, w - r), (false, r), (false, h - r)] {
                    let gap = if wall_is_x { at - xi } else { at - yi };
                    if gap.abs() > reach {
                        continue;
                    }
                    let s = (reach * reach - gap * gap).sqrt();
                    for sgn in [1.0, -1.0] {
                        let c = if wall_is_x {
                            [at, yi + sgn * s]
                        } else {
                            [xi + sgn * s, at]
                        };
                        cands.push((c, r));
                    }
                }
            }
            for (c, r) in cands {
                if fits(d, grid, c, r, w, h) {
                    let id = d.push(c[0], c[1], r);
                    grid.insert(id, c[0], c[1]);
                    solid += std::f64::consts::PI * r * r;
                    inserted += 1;
                    if solid >= target {
                        return;
                    }
                }
            }
        }
        if inserted == 0 {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn tangent_right_touches_both() {
        let c = tangent_right(0.0, 0.0, 1.0, 2.5, 0.0, 1.0, 0.5).unwrap();
        assert!(((c[0]).hypot(c[1]) - 1.5).abs() < 1e-12);
        assert!(((c[0] - 2.5).hypot(c[1]) - 1.5).abs() < 1e-12);
        assert!(c[1] < 0.0, "right of a->b along +x is -y");
    }

    #[test]
    fn overlap_densifies_by_the_area_factor_with_bounded_overlaps() {
        let base = PackingSpec {
            width: 0.03,
            height: 0.03,
            r_min: 4e-4,
            r_max: 5e-4,
            target_solid_fraction: 0.95,
            overlap: 0.0,
        };
        let eps = 0.05;
        let dense = PackingSpec {
            overlap: eps,
            ..base
        };
        let n0 = pack(&base, &mut ChaCha8Rng::seed_from_u64(5))
            .unwrap()
            .x
            .len() as f64;
        let d = pack(&dense, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
        let ratio = d.x.len() as f64 / n0;
        let expect = 1.0 / ((1.0 - eps) * (1.0 - eps));
        assert!(
            (ratio / expect - 1.0).abs() < 0.03,
            "count ratio {ratio}, expected {expect}"
        );
        let mut worst = 0.0f64;
        for i in 0..d.x.len() {
            assert!(
                (base.r_min..=base.r_max).contains(&d.r[i]),
                "radius {}",
                d.r[i]
            );
            assert!(d.x[i] - d.r[i] >= 0.0 && d.x[i] + d.r[i] <= base.width);
            assert!(d.y[i] - d.r[i] >= 0.0 && d.y[i] + d.r[i] <= base.height);
            for j in i + 1..d.x.len() {
                let ov = d.r[i] + d.r[j] - (d.x[i] - d.x[j]).hypot(d.y[i] - d.y[j]);
                worst = worst.max(ov / (d.r[i] + d.r[j]));
            }
        }
        // Grown by 1/(1 - eps): touching pairs overlap by eps/(1 - eps) of the radius sum;
        // a disk pushed back inside a side adds at most eps r more.
        let bound = eps / (1.0 - eps) + eps;
        assert!(
            worst > 0.5 * eps && worst <= bound,
            "largest overlap {worst} of r1 + r2"
        );
    }

    #[test]
    fn small_box_packs_dense_without_overlap() {
        let spec = PackingSpec {
            width: 0.02,
            height: 0.03,
            r_min: 4e-4,
            r_max: 5e-4,
            target_solid_fraction: 0.95,
            overlap: 0.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let d = pack(&spec, &mut rng).unwrap();
        let phi = d.solid_fraction(spec.width, spec.height);
        assert!(phi > 0.78, "solid fraction {phi}");
        for i in 0..d.x.len() {
            assert!(d.x[i] - d.r[i] >= 0.0 && d.x[i] + d.r[i] <= spec.width);
            assert!(d.y[i] - d.r[i] >= 0.0 && d.y[i] + d.r[i] <= spec.height);
            for j in i + 1..d.x.len() {
                let g = (d.x[i] - d.x[j]).hypot(d.y[i] - d.y[j]) - d.r[i] - d.r[j];
                assert!(g > -1e-8 * d.r[i], "overlap {g} between {i} and {j}");
            }
        }
    }
}
