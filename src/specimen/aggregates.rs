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

/// Draws and places the aggregates in a `width` x `height` (m) specimen.
pub fn generate(
    cfg: &AggregateConfig,
    width: f64,
    height: f64,
    rng: &mut ChaCha8Rng,
) -> Result<(Vec<Aggregate>, Vec<ClassReport>)> {
    let area = width * height;
    let shares = class_shares(cfg);
    let d_max = 2e-3 * cfg.class_radius_mm.iter().map(|c| c[1]).fold(0.0, f64::max);
    // Draw shapes and sizes class by class; a deficit or excess carries into the next class
    // so the total lands within half a fine aggregate of the target.
    struct Todo {
        class: u32,
        r: f64,
        unit: Vec<[f64; 2]>,
        area: f64,
    }
    let mut todo: Vec<Todo> = Vec::new();
    let mut cum_target = 0.0;
    let mut cum_drawn = 0.0;
    for (k, ([lo, hi], share)) in cfg.class_radius_mm.iter().zip(&shares).enumerate() {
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
    // Largest first; ties keep drawing order.
    todo.sort_by(|a, b| b.r.total_cmp(&a.r));

    let clear = cfg.boundary_clearance_mm * 1e-3;
    let k = cfg.spacing_k;
    let r_top = todo.first().map_or(1.0, |t| t.r);
    // Cells of 2 k r_max hold every circle that can violate the spacing of any pair.
    let cell = (2.0 * k * r_top).max(1e-9);
    let mut hash: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let key = |x: f64, y: f64| ((x / cell).floor() as i64, (y / cell).floor() as i64);
    let mut placed: Vec<Aggregate> = Vec::with_capacity(todo.len());
    let mut placed_area = vec![0.0; shares.len()];
    let mut placed_count = vec![0usize; shares.len()];
    for t in &todo {
        let (x_lo, x_hi) = (t.r + clear, width - t.r - clear);
        let (y_lo, y_hi) = (t.r + clear, height - t.r - clear);
        let mut spot = None;
        if x_hi >= x_lo && y_hi >= y_lo {
            for _ in 0..cfg.max_attempts {
                let x = x_lo + (x_hi - x_lo) * rng.random::<f64>();
                let y = y_lo + (y_hi - y_lo) * rng.random::<f64>();
                let (cx, cy) = key(x, y);
                let mut ok = true;
                'scan: for gx in cx - 1..=cx + 1 {
                    for gy in cy - 1..=cy + 1 {
                        for &q in hash.get(&(gx, gy)).map_or(&[][..], |v| &v[..]) {
                            let o = &placed[q];
                            let dist = (o.centre[0] - x).hypot(o.centre[1] - y);
                            if dist <= k * (o.radius + t.r) {
                                ok = false;
                                break 'scan;
                            }
                        }
                    }
                }
                if ok {
                    spot = Some([x, y]);
                    break;
                }
            }
        }
        let Some(c) = spot else {
            let reached: Vec<String> = cfg
                .class_radius_mm
                .iter()
                .enumerate()
                .map(|(s, [lo, hi])| {
                    format!(
                        "class {s} (r {lo}-{hi} mm): {} placed, {:.4} of {:.4}",
                        placed_count[s],
                        placed_area[s] / area,
                        cfg.area_fraction * shares[s]
                    )
                })
                .collect();
            return Err(Error::Specimen(format!(
                "aggregate area fraction {} not reachable: no free spot for an aggregate of \
                 radius {:.2} mm after {} attempts; reached {:.4} ({})",
                cfg.area_fraction,
                t.r * 1e3,
                cfg.max_attempts,
                placed_area.iter().sum::<f64>() / area,
                reached.join("; ")
            )));
        };
        let id = placed.len();
        hash.entry(key(c[0], c[1])).or_default().push(id);
        placed_area[t.class as usize] += t.area;
        placed_count[t.class as usize] += 1;
        placed.push(Aggregate {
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
    let report = cfg
        .class_radius_mm
        .iter()
        .enumerate()
        .map(|(s, r)| ClassReport {
            class: s as u32,
            radius_mm: *r,
            count: placed_count[s],
            target_fraction: cfg.area_fraction * shares[s],
            area_fraction: placed_area[s] / area,
        })
        .collect();
    Ok((placed, report))
}
