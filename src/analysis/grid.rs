//! A uniform cell grid over 2D points for neighbour queries (counting sort, one pass to build,
//! no per-cell allocation). Non-finite points are left out, so queries never see them.

/// Points bucketed into square cells.
#[derive(Debug, Clone)]
pub struct Grid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// `start[c]..start[c+1]` indexes `items` for cell `c`.
    start: Vec<u32>,
    items: Vec<u32>,
}

/// Cells per axis are capped so a stray far point cannot blow up memory.
const MAX_CELLS_PER_AXIS: usize = 4096;

impl Grid {
    /// Bucket points `(xs[i], ys[i])` into cells of side `cell` (grown if the box would need
    /// more than 4096 cells per axis).
    pub fn new(xs: &[f64], ys: &[f64], cell: f64) -> Grid {
        let n = xs.len().min(ys.len());
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for i in 0..n {
            let (x, y) = (xs[i], ys[i]);
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
        if x0 > x1 {
            return Grid {
                x0: 0.0,
                y0: 0.0,
                cell: 1.0,
                nx: 1,
                ny: 1,
                start: vec![0, 0],
                items: Vec::new(),
            };
        }
        let span = (x1 - x0).max(y1 - y0);
        let mut cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            span.max(1e-12)
        };
        if span / cell > MAX_CELLS_PER_AXIS as f64 - 1.0 {
            cell = span / (MAX_CELLS_PER_AXIS as f64 - 1.0);
        }
        let nx = (((x1 - x0) / cell) as usize + 1).min(MAX_CELLS_PER_AXIS);
        let ny = (((y1 - y0) / cell) as usize + 1).min(MAX_CELLS_PER_AXIS);
        let mut g = Grid {
            x0,
            y0,
            cell,
            nx,
            ny,
            start: vec![0; nx * ny + 1],
            items: Vec::new(),
        };
        let mut cell_of = vec![u32::MAX; n];
        for i in 0..n {
            if let Some(c) = g.cell_index(xs[i], ys[i]) {
                cell_of[i] = c as u32;
                g.start[c + 1] += 1;
            }
        }
        for c in 0..nx * ny {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        g.items = vec![0; g.start[nx * ny] as usize];
        for (i, &c) in cell_of.iter().enumerate() {
            if c != u32::MAX {
                let slot = &mut fill[c as usize];
                g.items[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        g
    }

    fn cell_index(&self, x: f64, y: f64) -> Option<usize> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let cx = ((x - self.x0) / self.cell).floor();
        let cy = ((y - self.y0) / self.cell).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.nx as f64 || cy >= self.ny as f64 {
            return None;
        }
        Some(cy as usize * self.nx + cx as usize)
    }

    /// Calls `f(i)` for every point whose cell overlaps the box `[x0, x1] x [y0, y1]`
    /// (a superset of the points inside; callers test exactly).
    pub fn for_each_in_box(&self, x0: f64, y0: f64, x1: f64, y1: f64, mut f: impl FnMut(usize)) {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64 - 1.0) as usize;
        let (ax, bx) = ((x0 - self.x0) / self.cell, (x1 - self.x0) / self.cell);
        let (ay, by) = ((y0 - self.y0) / self.cell, (y1 - self.y0) / self.cell);
        if bx < 0.0 || by < 0.0 || ax >= self.nx as f64 || ay >= self.ny as f64 {
            return;
        }
        let (cx0, cx1) = (clamp(ax, self.nx), clamp(bx, self.nx));
        let (cy0, cy1) = (clamp(ay, self.ny), clamp(by, self.ny));
        for cy in cy0..=cy1 {
            for cx in cx0..=cx1 {
                let c = cy * self.nx + cx;
                let (s, e) = (self.start[c] as usize, self.start[c + 1] as usize);
                for &i in &self.items[s..e] {
                    f(i as usize);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_query_matches_brute_force() {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for k in 0..2000u32 {
            // Deterministic scatter.
            let a = (k as f64 * 0.618_033_988_7).fract();
            let b = (k as f64 * 0.414_213_562_3).fract();
            xs.push(a * 10.0);
            ys.push(b * 20.0);
        }
        xs.push(f64::NAN);
        ys.push(1.0);
        let g = Grid::new(&xs, &ys, 0.7);
        for (bx, by) in [(1.0, 2.0), (0.0, 0.0), (9.5, 19.5), (-3.0, 5.0)] {
            let (x0, y0, x1, y1) = (bx - 0.9, by - 1.3, bx + 0.9, by + 1.3);
            let mut got: Vec<usize> = Vec::new();
            g.for_each_in_box(x0, y0, x1, y1, |i| {
                if xs[i] >= x0 && xs[i] <= x1 && ys[i] >= y0 && ys[i] <= y1 {
                    got.push(i)
                }
            });
            got.sort();
            let want: Vec<usize> = (0..xs.len())
                .filter(|&i| xs[i] >= x0 && xs[i] <= x1 && ys[i] >= y0 && ys[i] <= y1)
                .collect();
            assert_eq!(got, want);
        }
        // Empty and degenerate inputs.
        let e = Grid::new(&[], &[], 1.0);
        e.for_each_in_box(0.0, 0.0, 1.0, 1.0, |_| panic!("empty grid"));
    }
}
