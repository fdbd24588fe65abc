//! Random polygon aggregates (paper Eqs. 1-3) placed largest first with the spacing rule of
//! Eq. 2 (physics reference, sections 6.2-6.4).
//!
//! Vertices sit on the circumcircle at jittered angles; a polygon is accepted iff every edge
//! L satisfies alpha_min r < L < alpha_max r. Class targets are polygon areas (never pi r^2).
//! The list of aggregates is drawn class by class until each class's area target is met,
//! then all are sorted by radius (largest first) and each gets up to `max_attempts` random
//! centres, tested against placed circles through a spatial hash.

use super::Aggregate;
use super::grading::{ClassSampler, walraven_class_split};
use crate::config::{AggregateConfig, Gradation};
use crate::error::{Error, Result};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::HashMap;
use std::f64::consts::TAU;

/// Shape redraws allowed per aggregate before the edge rule is declared unsatisfiable.
const SHAPE_TRIES: u32 = 10_000;

/// What one size class asked for and got (areas in m^2, fractions of the specimen area).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ClassReport {
    pub class: u32,
    pub radius_mm: [f64; 2],
    pub count: usize,
    pub target_fraction: f64,
    pub area_fraction: f64,
}

/// Polygon area (shoelace, counter-clockwise positive).
pub fn polygon_area(v: &[[f64; 2]]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| {
            let (a, b) = (v[i], v[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(p: [f64; 2], v: &[[f64; 2]]) -> bool {
    let n = v.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (v[i], v[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Shortest and longest edge of a closed polygon.
pub fn edge_range(v: &[[f64; 2]]) -> (f64, f64) {
    let n = v.len();
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for i in 0..n {
        let (a, b) = (v[i], v[(i + 1) % n]);
        let l = (b[0] - a[0]).hypot(b[1] - a[1]);
        lo = lo.min(l);
        hi = hi.max(l);
    }
    (lo, hi)
}

/// A polygon with vertices on the unit circle about the origin (scaled by `r` later),
/// accepted by the edge rule of Eq. 3.
fn random_shape(cfg: &AggregateConfig, rng: &mut ChaCha8Rng) -> Result<Vec<[f64; 2]>> {
    let [vmin, vmax] = cfg.vertices;
    // Angular gap limits the edge rule implies (chord = 2 r sin(gap / 2)).
    let gap_min = 2.0 * (0.5 * cfg.alpha_min).clamp(0.0, 1.0).asin();
    let gap_max = 2.0 * (0.5 * cfg.alpha_max).clamp(0.0, 1.0).asin();
    for _ in 0..SHAPE_TRIES {
        let n = rng.random_range(vmin..=vmax) as usize;
        let mean = TAU / n as f64;
        // Jitter u in (-j, j) makes gaps mean * [1 - 2j, 1 + 2j]; keep that inside the
        // edge limits so acceptance is high for any vertex count.
        let j_lo = (1.0 - gap_min / mean) / 2.0;
        let j_hi = (gap_max / mean - 1.0) / 2.0;
        let jitter = (0.9 * j_lo.min(j_hi)).clamp(0.0, 0.3);
        let phi0 = rng.random::<f64>() * TAU;
        let v: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let u = if jitter > 0.0 {
                    rng.random_range(-jitter..jitter)
                } else {
                    0.0
                };
                let a = phi0 + mean * (i as f64 + u);
                [a.cos(), a.sin()]
            })
            .collect();
        let (lo, hi) = edge_range(&v);
        if lo > cfg.alpha_min && hi < cfg.alpha_max {
            return Ok(v);
        }
    }
    Err(Error::Specimen(format!(
        "no polygon with {vmin}..{vmax} vertices satisfies alpha_min = {} < L/r < alpha_max = {} \
         after {SHAPE_TRIES} draws",
        cfg.alpha_min, cfg.alpha_max
    )))
}

/// Area share of each class for the configured gradation.
pub fn class_shares(cfg: &AggregateConfig) -> Vec<f64> {
    match cfg.gradation {
        Gradation::Paper => cfg.class_shares.clone(),
        Gradation::Walraven => {
            let d: Vec<[f64; 2]> = cfg
                .class_radius_mm
                .iter()
                .map(|[lo, hi]| [2.0 * lo, 2.0 * hi])
                .collect();
            walraven_class_split(&d)
        }
    }
}

/// One drawn aggregate waiting for a centre: size class, radius (m), unit-circle shape and
/// polygon area (m^2).
struct Todo {
    class: u32,
    r: f64,
    unit: Vec<[f64; 2]>,
    area: f64,
}

/// Draws shapes and sizes class by class; a deficit or excess carries into the next class so
/// the total lands within half a fine aggregate of the target. Sorted largest first; ties keep
/// drawing order.
fn draw_sizes(
    cfg: &AggregateConfig,
    shares: &[f64],
    area: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Todo>> {
    let d_max = 2e-3 * cfg.class_radius_mm.iter().map(|c| c[1]).fold(0.0, f64::max);
    let mut todo: Vec<Todo> = Vec::new();
    let mut cum_target = 0.0;
    let mut cum_drawn = 0.0;
    for (k, ([lo, hi], share)) in cfg.class_radius_mm.iter().zip(shares).enumerate() {
        cum_target += cfg.area_fraction * share * area;
        let sampler = ClassSampler::new(2e-3 * lo, 2e-3 * hi, d_max);
        loop {
            let r = 0.5 * sampler.sample(rng);
            let unit = random_shape(cfg, rng)?;
            let a = polygon_area(&unit) * r * r;
            if cum_drawn + 0.5 * a >= cum_target {
                break;
            }
            cum_drawn += a;
            todo.push(Todo {
                class: k as u32,
                r,
                unit,
                area: a,
            });
        }
    }
    todo.sort_by(|a, b| b.r.total_cmp(&a.r));
    Ok(todo)
}

/// The aggregates placed so far, hashed into cells of `2 k r_max` so that every circle that
/// can violate the spacing of a new one lies in the 3 x 3 cells around its centre.
struct Placed {
    k: f64,
    cell: f64,
    hash: HashMap<(i64, i64), Vec<usize>>,
    list: Vec<Aggregate>,
    /// Placed polygon area and count per size class.
    area: Vec<f64>,
    count: Vec<usize>,
}

impl Placed {
    fn new(k: f64, r_top: f64, n_todo: usize, n_classes: usize) -> Self {
        Self {
            k,
            cell: (2.0 * k * r_top).max(1e-9),
            hash: HashMap::new(),
            list: Vec::with_capacity(n_todo),
            area: vec![0.0; n_classes],
            count: vec![0usize; n_classes],
        }
    }

    fn key(&self, x: f64, y: f64) -> (i64, i64) {
        (
            (x / self.cell).floor() as i64,
            (y / self.cell).floor() as i64,
        )
    }

    /// Whether a circle of radius `r` at `(x, y)` keeps the spacing rule with every placed one.
    fn is_free(&self, x: f64, y: f64, r: f64) -> bool {
        let (cx, cy) = self.key(x, y);
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                for &q in self.hash.get(&(gx, gy)).map_or(&[][..], |v| &v[..]) {
                    let o = &self.list[q];
                    let dist = (o.centre[0] - x).hypot(o.centre[1] - y);
                    if dist <= self.k * (o.radius + r) {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Up to `max_attempts` uniform centres at least `clear` plus the radius from the edges;
    /// the first free one.
    fn find_spot(
        &self,
        cfg: &AggregateConfig,
        t: &Todo,
        (width, height, clear): (f64, f64, f64),
        disc: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> Option<[f64; 2]> {
        let (x_lo, x_hi) = (t.r + clear, width - t.r - clear);
        let (y_lo, y_hi) = (t.r + clear, height - t.r - clear);
        if x_hi >= x_lo && y_hi >= y_lo {
            for _ in 0..cfg.max_attempts {
                let x = x_lo + (x_hi - x_lo) * rng.random::<f64>();
                let y = y_lo + (y_hi - y_lo) * rng.random::<f64>();
                if disc.is_some_and(|d| !super::shape::circle_in_disc(d, x, y, t.r + clear)) {
                    continue;
                }
                if self.is_free(x, y, t.r) {
                    return Some([x, y]);
                }
            }
        }
        None
    }

    fn place(&mut self, t: &Todo, c: [f64; 2]) {
        let id = self.list.len();
        let key = self.key(c[0], c[1]);
        self.hash.entry(key).or_default().push(id);
        self.area[t.class as usize] += t.area;
        self.count[t.class as usize] += 1;
        self.list.push(Aggregate {
            id: id as u32,
            size_class: t.class,
            centre: c,
            radius: t.r,
            vertices: t
                .unit
                .iter()
                .map(|u| [c[0] + t.r * u[0], c[1] + t.r * u[1]])
                .collect(),
        });
    }

    /// The error for aggregate `t` finding no free spot, with what each class reached.
    fn unreachable(&self, cfg: &AggregateConfig, shares: &[f64], area: f64, t: &Todo) -> Error {
        let reached: Vec<String> = cfg
            .class_radius_mm
            .iter()
            .enumerate()
            .map(|(s, [lo, hi])| {
                format!(
                    "class {s} (r {lo}-{hi} mm): {} placed, {:.4} of {:.4}",
                    self.count[s],
                    self.area[s] / area,
                    cfg.area_fraction * shares[s]
                )
            })
            .collect();
        Error::Specimen(format!(
            "aggregate area fraction {} not reachable: no free spot for an aggregate of \
             radius {:.2} mm after {} attempts; reached {:.4} ({})",
            cfg.area_fraction,
            t.r * 1e3,
            cfg.max_attempts,
            self.area.iter().sum::<f64>() / area,
            reached.join("; ")
        ))
    }

    fn report(&self, cfg: &AggregateConfig, shares: &[f64], area: f64) -> Vec<ClassReport> {
        cfg.class_radius_mm
            .iter()
            .enumerate()
            .map(|(s, r)| ClassReport {
                class: s as u32,
                radius_mm: *r,
                count: self.count[s],
                target_fraction: cfg.area_fraction * shares[s],
                area_fraction: self.area[s] / area,
            })
            .collect()
    }
}

/// Draws and places the aggregates in a `width` x `height` (m) specimen.
pub fn generate(
    cfg: &AggregateConfig,
    width: f64,
    height: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<Aggregate>, Vec<ClassReport>)> {
    generate_in(cfg, width, height, None, rng)
}

/// [`generate`], in the disc of diameter `disc` (m) centred in the box when given: the area
/// fraction is of the disc's area, and every aggregate's circle keeps the clearance from
/// the disc's rim.
pub fn generate_in(
    cfg: &AggregateConfig,
    width: f64,
    height: f64,
    disc: Option<f64>,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<Aggregate>, Vec<ClassReport>)> {
    let area = disc.map_or(width * height, super::shape::disc_area);
    let shares = class_shares(cfg);
    let todo = draw_sizes(cfg, &shares, area, rng)?;
    let clear = cfg.boundary_clearance_mm * 1e-3;
    let r_top = todo.first().map_or(1.0, |t| t.r);
    let mut placed = Placed::new(cfg.spacing_k, r_top, todo.len(), shares.len());
    for t in &todo {
        let Some(c) = placed.find_spot(cfg, t, (width, height, clear), disc, rng) else {
            return Err(placed.unreachable(cfg, &shares, area, t));
        };
        placed.place(t, c);
    }
    let report = placed.report(cfg, &shares, area);
    Ok((placed.list, report))
}
