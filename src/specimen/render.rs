//! `specimen.png`: the whole specimen with particles coloured by ITZ layer, and a zoomed inset
//! around the largest aggregate with every bond drawn as a segment coloured by contact class.
//!
//! The main panel is rasterised directly into the pixel buffer (a quarter of a million disks
//! through the generic drawing API would take far longer); plotters draws the inset, the text
//! and the legend on top of it.

use super::Specimen;
use crate::error::{Error, Result};
use crate::material::ContactClass;
use plotters::prelude::*;
use std::path::Path;

/// Particle colours by ITZ layer: aggregate, ITZ particle layers 1..3, bulk mortar.
pub const LAYER_COLOURS: [(u8, u8, u8); 5] = [
    (125, 125, 135),
    (215, 48, 39),
    (250, 150, 60),
    (240, 215, 90),
    (190, 215, 235),
];
/// Bond colours by contact class (aggregate, ITZ 1..5, mortar).
pub const CLASS_COLOURS: [(u8, u8, u8); 7] = [
    (70, 70, 70),
    (228, 26, 28),
    (255, 127, 0),
    (200, 170, 0),
    (77, 175, 74),
    (152, 78, 163),
    (55, 126, 184),
];
const LAYER_NAMES: [&str; 5] = [
    "aggregate particle",
    "ITZ particle layer 1",
    "ITZ particle layer 2",
    "ITZ particle layer 3",
    "bulk mortar particle",
];
const CLASS_NAMES: [&str; 7] = [
    "aggregate contact",
    "ITZ contact layer 1",
    "ITZ contact layer 2",
    "ITZ contact layer 3",
    "ITZ contact layer 4",
    "ITZ contact layer 5",
    "mortar contact",
];

const MAIN_HEIGHT: u32 = 1200;
const MARGIN: u32 = 20;
const TITLE: u32 = 30;
const SIDE: u32 = 520;
const INSET: u32 = 500;

fn err(e: impl std::fmt::Display) -> Error {
    Error::Other(format!("specimen.png: {e}"))
}

fn rgb(c: (u8, u8, u8)) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn register_fonts() {
    // A font that fails to parse only loses the labels; the picture is still drawn.
    crate::plot::ensure_font();
}

/// Fills a disk in an RGB buffer of width `w`.
fn fill_disk(buf: &mut [u8], w: u32, h: u32, cx: f64, cy: f64, r: f64, c: (u8, u8, u8)) {
    let r = r.max(0.5);
    let (x0, x1) = ((cx - r).floor().max(0.0) as i64, (cx + r).ceil() as i64);
    let (y0, y1) = ((cy - r).floor().max(0.0) as i64, (cy + r).ceil() as i64);
    for py in y0..=y1.min(h as i64 - 1) {
        for px in x0..=x1.min(w as i64 - 1) {
            let (dx, dy) = (px as f64 + 0.5 - cx, py as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                let k = 3 * (py as usize * w as usize + px as usize);
                buf[k] = c.0;
                buf[k + 1] = c.1;
                buf[k + 2] = c.2;
            }
        }
    }
}

/// Liang-Barsky: the part of segment p0-p1 inside the square [o, o + side]^2.
fn clip(o: [f64; 2], side: f64, p0: [f64; 2], p1: [f64; 2]) -> Option<([f64; 2], [f64; 2])> {
    let d = [p1[0] - p0[0], p1[1] - p0[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (pk, qk) in [
        (-d[0], p0[0] - o[0]),
        (d[0], o[0] + side - p0[0]),
        (-d[1], p0[1] - o[1]),
        (d[1], o[1] + side - p0[1]),
    ] {
        if pk == 0.0 {
            if qk < 0.0 {
                return None;
            }
        } else {
            let t = qk / pk;
            if pk < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then(|| {
        (
            [p0[0] + t0 * d[0], p0[1] + t0 * d[1]],
            [p0[0] + t1 * d[0], p0[1] + t1 * d[1]],
        )
    })
}

/// Draws `s` into a PNG at `path`.
pub fn render_png(s: &Specimen, path: &Path) -> Result<()> {
    register_fonts();
    let scale = f64::from(MAIN_HEIGHT) / s.height; // px per metre
    let main_w = (s.width * scale).ceil() as u32;
    let w = MARGIN * 3 + main_w + SIDE;
    let h = (MARGIN * 2 + TITLE + MAIN_HEIGHT).max(MARGIN * 2 + TITLE + INSET + 420);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let (ox, oy) = (f64::from(MARGIN), f64::from(MARGIN + TITLE));
    let p = &s.particles;
    let to_px = |x: f64, y: f64| (ox + x * scale, oy + (s.height - y) * scale);
    for i in 0..p.len() {
        let (cx, cy) = to_px(p.x[i], p.y[i]);
        let c = LAYER_COLOURS[(p.itz_layer[i] as usize).min(4)];
        fill_disk(&mut buf, w, h, cx, cy, p.radius[i] * scale, c);
    }

    let mut backend = BitMapBackend::new(path, (w, h));
    backend.blit_bitmap((0, 0), (w, h), &buf).map_err(err)?;
    let root = backend.into_drawing_area();
    let font = ("sans-serif", 18).into_font();
    let small = ("sans-serif", 15).into_font();
    root.draw(&Text::new(
        format!(
            "{} x {} mm, {} particles, {} bonds, {} aggregates (seed {})",
            s.width * 1e3,
            s.height * 1e3,
            p.len(),
            s.bonds.len(),
            s.aggregates.len(),
            s.seed
        ),
        (MARGIN as i32, 6),
        font.clone(),
    ))
    .map_err(err)?;
    let frame = [
        (MARGIN as i32, (MARGIN + TITLE) as i32),
        (
            (MARGIN + main_w) as i32,
            (MARGIN + TITLE + MAIN_HEIGHT) as i32,
        ),
    ];
    root.draw(&Rectangle::new(frame, BLACK.stroke_width(1)))
        .map_err(err)?;

    // Inset: a window about 24 particle diameters wide on the boundary of the largest
    // aggregate, so the single-particle ITZ layers are visible at any specimen size.
    let sx = (2 * MARGIN + main_w) as i32;
    let sy = (MARGIN + TITLE) as i32;
    if let Some(a) = s
        .aggregates
        .iter()
        .max_by(|a, b| a.radius.total_cmp(&b.radius))
    {
        let d_mean = 2.0 * p.radius.iter().sum::<f64>() / p.len().max(1) as f64;
        let half = (12.0 * d_mean).min(1.3 * a.radius);
        let focus = if half < 1.3 * a.radius && a.vertices.len() >= 2 {
            let (v0, v1) = (a.vertices[0], a.vertices[1]);
            [0.5 * (v0[0] + v1[0]), 0.5 * (v0[1] + v1[1])]
        } else {
            a.centre
        };
        let (wx0, wy0) = (focus[0] - half, focus[1] - half);
        let iscale = f64::from(INSET) / (2.0 * half);
        let ipx = |x: f64, y: f64| {
            (
                sx + ((x - wx0) * iscale) as i32,
                sy + ((wy0 + 2.0 * half - y) * iscale) as i32,
            )
        };
        let inside_r = |x: f64, y: f64, r: f64| {
            x - r >= wx0 && x + r <= wx0 + 2.0 * half && y - r >= wy0 && y + r <= wy0 + 2.0 * half
        };
        let inside = |x: f64, y: f64| inside_r(x, y, 0.0);
        let (m0, m1) = (to_px(wx0, wy0 + 2.0 * half), to_px(wx0 + 2.0 * half, wy0));
        root.draw(&Rectangle::new(
            [(m0.0 as i32, m0.1 as i32), (m1.0 as i32, m1.1 as i32)],
            BLACK.stroke_width(2),
        ))
        .map_err(err)?;
        let inset = root.clone().shrink((sx as u32, sy as u32), (INSET, INSET));
        inset.fill(&WHITE).map_err(err)?;
        for i in 0..p.len() {
            if inside_r(p.x[i], p.y[i], p.radius[i]) {
                let c = LAYER_COLOURS[(p.itz_layer[i] as usize).min(4)];
                let light = (
                    (u16::from(c.0) + 2 * 255) as f64 / 3.0,
                    (u16::from(c.1) + 2 * 255) as f64 / 3.0,
                    (u16::from(c.2) + 2 * 255) as f64 / 3.0,
                );
                root.draw(&Circle::new(
                    ipx(p.x[i], p.y[i]),
                    (p.radius[i] * iscale) as i32,
                    RGBColor(light.0 as u8, light.1 as u8, light.2 as u8).filled(),
                ))
                .map_err(err)?;
            }
        }
        for k in 0..s.bonds.len() {
            let (i, j) = (s.bonds.i[k] as usize, s.bonds.j[k] as usize);
            if inside(p.x[i], p.y[i]) && inside(p.x[j], p.y[j]) {
                let c = CLASS_COLOURS[s.bonds.class[k] as usize];
                root.draw(&PathElement::new(
                    vec![ipx(p.x[i], p.y[i]), ipx(p.x[j], p.y[j])],
                    rgb(c).stroke_width(2),
                ))
                .map_err(err)?;
            }
        }
        let n = a.vertices.len();
        for k in 0..n {
            let (v0, v1) = (a.vertices[k], a.vertices[(k + 1) % n]);
            if let Some((q0, q1)) = clip([wx0, wy0], 2.0 * half, v0, v1) {
                root.draw(&PathElement::new(
                    vec![ipx(q0[0], q0[1]), ipx(q1[0], q1[1])],
                    BLACK.stroke_width(1),
                ))
                .map_err(err)?;
            }
        }
        root.draw(&Rectangle::new(
            [(sx, sy), (sx + INSET as i32, sy + INSET as i32)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
        root.draw(&Text::new(
            format!(
                "zoom: aggregate {} (r = {:.1} mm), {:.1} mm wide",
                a.id,
                a.radius * 1e3,
                2.0 * half * 1e3
            ),
            (sx, sy + INSET as i32 + 6),
            small.clone(),
        ))
        .map_err(err)?;
    }

    // Legend.
    let mut ly = sy + INSET as i32 + 36;
    root.draw(&Text::new(
        "particles (both panels)",
        (sx, ly),
        font.clone(),
    ))
    .map_err(err)?;
    ly += 24;
    for (c, name) in LAYER_COLOURS.iter().zip(LAYER_NAMES) {
        root.draw(&Circle::new((sx + 8, ly + 8), 7, rgb(*c).filled()))
            .map_err(err)?;
        root.draw(&Text::new(name, (sx + 24, ly), small.clone()))
            .map_err(err)?;
        ly += 22;
    }
    ly += 10;
    root.draw(&Text::new("bonds (zoom)", (sx, ly), font))
        .map_err(err)?;
    ly += 24;
    for c in ContactClass::ALL {
        let n = s.bonds.class.iter().filter(|&&k| k == c).count();
        root.draw(&PathElement::new(
            vec![(sx, ly + 8), (sx + 18, ly + 8)],
            rgb(CLASS_COLOURS[c as usize]).stroke_width(4),
        ))
        .map_err(err)?;
        root.draw(&Text::new(
            format!("{} ({n})", CLASS_NAMES[c as usize]),
            (sx + 24, ly),
            small.clone(),
        ))
        .map_err(err)?;
        ly += 22;
    }
    root.present().map_err(err)?;
    Ok(())
}
