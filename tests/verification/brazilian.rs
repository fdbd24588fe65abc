//! The elastic stress at the centre of a diametrally loaded disc (Hertz; Timoshenko & Goodier
//! sec. 41): sigma_x = 2P/(pi D t) (tension, horizontal) and sigma_y = -6P/(pi D t)
//! (compression, vertical), whatever the elastic constants. A homogeneous bonded disc (all
//! mortar, no aggregates, bonds too strong to break) built by the specimen stages with
//! `shape = "disc"` is loaded through narrow bearing strips, held until it is at rest, and
//! the stress over a central circle is taken from the contact forces
//! (`Engine::region_stress`, Love-Weber: sum of force x branch vector over the area).
//! Tolerance 5 % of the point values. Two small, known biases are inside it: the closed
//! form's mean over a circle of radius a is (1 - (a/R)^2) and (1 - (a/R)^2 / 3) of the
//! centre values (quadrature of the point-load field, 1 % and 0.3 % at a = 0.1 R), and a
//! strip of half-width b lowers them by about (4/3)(b/R)^2 and (4/9)(b/R)^2 (Hondros 1959;
//! 0.6 % and 0.2 % here).
use crate::common::specimen;
use itzdem::config::{LoadedPipeline, Pipeline};
use itzdem::engine::{Engine, EngineParams, THICKNESS};
use itzdem::specimen::{self as stages, Specimen};
use std::collections::HashMap;

const D_MM: f64 = 30.0;

fn disc_pipeline() -> LoadedPipeline {
    let text = std::fs::read_to_string("pipelines/brazilian-small.toml").unwrap();
    let mut p = Pipeline::from_toml(&text, "brazilian-small.toml").unwrap();
    p.specimen.diameter_mm = Some(D_MM);
    p.specimen.width_mm = D_MM;
    p.specimen.height_mm = D_MM;
    p.particles.radius_min_mm = 0.2;
    p.particles.radius_max_mm = 0.25;
    p.aggregates.area_fraction = 0.0;
    p.aggregates.class_radius_mm = vec![[2.0, 3.0]];
    p.aggregates.class_shares = vec![1.0];
    for m in [&mut p.materials.mortar, &mut p.materials.aggregate] {
        m.tensile_strength_mpa = 1000.0;
        m.cohesion_mpa = 1000.0;
    }
    p.experiment.bearing_strip_mm = 2.0;
    p.experiment.platen_cap_mm = 0.25;
    let text = toml::to_string(&p).unwrap();
    LoadedPipeline::from_text(&text, "brazilian closed form").unwrap()
}

/// A hexagonal lattice of disks of radius `r` clipped to the disc, every nearest-neighbour
/// pair bonded with mortar bonds: homogeneous and, in 2D, elastically isotropic, so free of a
/// random packing's force chains. The pairs are `gap` apart so that only the bonds carry load
/// (linear): the linear part of a touching pair adds its stiffness in compression only, and
/// that bimodular material has a different closed form.
fn lattice_disc(r: f64, gap: f64) -> Specimen {
    let (d, l) = (D_MM * 1e-3, 2.0 * r + gap);
    let h = l * 3f64.sqrt() / 2.0;
    let mut xy = Vec::new();
    let rows = (d / h) as usize + 1;
    for row in 0..rows {
        let shift = if row % 2 == 1 { 0.5 * l } else { 0.0 };
        for c in 0..(d / l) as usize + 1 {
            let (x, y) = (c as f64 * l + shift, row as f64 * h);
            if (x - 0.5 * d).hypot(y - 0.5 * d) + r <= 0.5 * d {
                xy.push((x, y));
            }
        }
    }
    let cell = |p: &(f64, f64)| ((p.0 / l) as i64, (p.1 / l) as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
    for (k, p) in xy.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(k as u32);
    }
    let mut bonds = Vec::new();
    for (i, p) in xy.iter().enumerate() {
        let (cx, cy) = cell(p);
        for gx in cx - 1..=cx + 1 {
            for gy in cy - 1..=cy + 1 {
                for &j in grid.get(&(gx, gy)).map_or(&[][..], |v| &v[..]) {
                    let q = xy[j as usize];
                    if (j as usize) > i && (q.0 - p.0).hypot(q.1 - p.1) < 1.01 * l {
                        bonds.push((i as u32, j));
                    }
                }
            }
        }
    }
    bonds.sort_unstable();
    let mut s = specimen(&xy, &vec![r; xy.len()], &bonds);
    s.width = d;
    s.height = d;
    s
}

/// P and the stress over central circles of radius k x R, for each k in `radii`, at rest
/// after the platens approached by `strain` x D.
fn loaded(s: &Specimen, p: &Pipeline, strain: f64, radii: &[f64]) -> (f64, Vec<[f64; 3]>) {
    let mut e = Engine::new(s, &EngineParams::from_pipeline(p)).unwrap();
    e.install_platens();
    let d = D_MM * 1e-3;
    // Each platen travels half the approach, at a constant velocity, then both stop.
    let load_steps = 4000;
    let v = 0.5 * strain * d / (load_steps as f64 * e.dt());
    e.set_platen_velocity(v);
    for _ in 0..load_steps {
        e.step().unwrap();
    }
    e.set_platen_velocity(0.0);
    for _ in 0..20_000 {
        e.step().unwrap();
        if e.unbalanced_force_ratio() < 1e-5 {
            break;
        }
    }
    let (fb, ft) = e.platen_forces();
    assert!(
        (fb - ft).abs() < 0.01 * fb,
        "platen forces {fb} and {ft} N differ: not at rest"
    );
    let (bot, top) = e.platen_positions();
    let (cx, cy) = (0.5 * d, 0.5 * (bot + top));
    let st = radii
        .iter()
        .map(|k| e.region_stress(cx, cy, k * 0.5 * d))
        .collect();
    (0.5 * (fb + ft), st)
}

/// The stresses over the radii as multiples of 2P/(pi D t) and 6P/(pi D t) (printed).
fn ratios(what: &str, radii: &[f64], (p, st): (f64, Vec<[f64; 3]>)) -> Vec<[f64; 3]> {
    let d = D_MM * 1e-3;
    let unit = 2.0 * p / (std::f64::consts::PI * d * THICKNESS);
    radii
        .iter()
        .zip(&st)
        .map(|(k, s)| {
            let r = [s[0] / unit, s[1] / (-3.0 * unit), s[2] / unit];
            eprintln!(
                "{what}, a = {k} R: sigma_xx = {:.4} x 2P/(pi D t), sigma_yy = {:.4} x \
                 -6P/(pi D t), sigma_xy = {:.4} x 2P/(pi D t) (P = {p:.1} N/m)",
                r[0], r[1], r[2]
            );
            r
        })
        .collect()
}

#[test]
fn centre_stress_of_a_diametrally_loaded_lattice_disc_matches_the_closed_form() {
    let mut p = disc_pipeline().pipeline;
    p.itz.preset = itzdem::config::ItzPreset::None;
    let s = lattice_disc(0.2e-3, 5e-6);
    let radii = [0.1, 0.15, 0.2];
    let r = ratios("lattice", &radii, loaded(&s, &p, 2e-4, &radii));
    let [sx, sy, _] = r[0];
    assert!(
        (sx - 1.0).abs() <= 0.05,
        "horizontal centre stress {sx:.4} x 2P/(pi D t) (tension), closed form 1"
    );
    assert!(
        (sy - 1.0).abs() <= 0.05,
        "vertical centre stress {sy:.4} x -6P/(pi D t) (compression), closed form 1"
    );
}

#[test]
fn centre_stress_of_a_random_packing_disc() {
    let lp = disc_pipeline();
    let (s, _) = stages::build(&lp).unwrap();
    let radii = [0.1, 0.2, 0.3];
    let r = ratios(
        "random packing",
        &radii,
        loaded(&s, &lp.pipeline, 2e-4, &radii),
    );
    let [sx, sy, _] = r[2];
    // The closed form's mean over a = 0.3 R is 0.910 and 0.970 of the centre values.
    assert!((sx / 0.910 - 1.0).abs() <= 0.10, "sigma_xx {sx:.4}");
    assert!((sy / 0.970 - 1.0).abs() <= 0.10, "sigma_yy {sy:.4}");
}
