//! `specimen.png`: the whole specimen with particles coloured by ITZ layer, and a zoomed inset
//! around the largest aggregate with every bond drawn as a segment coloured by contact class.
//!
//! The main panel is rasterised directly into the pixel buffer (a quarter of a million disks
//! through the generic drawing API would take far longer); plotters draws the inset, the text
//! and the legend on top of it.

use super::{Aggregate, Specimen};
use crate::error::{Error, Result};
use crate::material::ContactClass;
use plotters::coord::Shift;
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

/// Where the panels sit: the main panel's scale (px per metre) and size, the image size.
struct Layout {
    scale: f64,
    main_w: u32,
    w: u32,
    h: u32,
    /// Top-left corner of the main panel, px.
    ox: f64,
    oy: f64,
    /// Specimen height, m (y grows upwards in the specimen, downwards in the image).
    height: f64,
}

impl Layout {
    fn new(s: &Specimen) -> Self {
        let scale = f64::from(MAIN_HEIGHT) / s.height; // px per metre
        let main_w = (s.width * scale).ceil() as u32;
        let w = MARGIN * 3 + main_w + SIDE;
        let h = (MARGIN * 2 + TITLE + MAIN_HEIGHT).max(MARGIN * 2 + TITLE + INSET + 420);
        let (ox, oy) = (f64::from(MARGIN), f64::from(MARGIN + TITLE));
        Self {
            scale,
            main_w,
            w,
            h,
            ox,
            oy,
            height: s.height,
        }
    }

    /// Specimen coordinates to main-panel pixels.
    fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.ox + x * self.scale,
            self.oy + (self.height - y) * self.scale,
        )
    }

    /// Top-left corner of the side column (inset, then legend), px.
    fn side_origin(&self) -> (i32, i32) {
        ((2 * MARGIN + self.main_w) as i32, (MARGIN + TITLE) as i32)
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// The main panel: every particle as a disk coloured by ITZ layer, straight into the pixels.
fn rasterise_main(s: &Specimen, l: &Layout) -> Vec<u8> {
    let (w, h) = (l.w, l.h);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let p = &s.particles;
    for i in 0..p.len() {
        let (cx, cy) = l.to_px(p.x[i], p.y[i]);
        let c = LAYER_COLOURS[(p.itz_layer[i] as usize).min(4)];
        fill_disk(&mut buf, w, h, cx, cy, p.radius[i] * l.scale, c);
    }
    buf
}

fn draw_title_and_frame(root: &Area, s: &Specimen, l: &Layout, font: &FontDesc) -> Result<()> {
    root.draw(&Text::new(
        format!(
            "{} x {} mm, {} particles, {} bonds, {} aggregates (seed {})",
            s.width * 1e3,
            s.height * 1e3,
            s.particles.len(),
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
            (MARGIN + l.main_w) as i32,
            (MARGIN + TITLE + MAIN_HEIGHT) as i32,
        ),
    ];
    root.draw(&Rectangle::new(frame, BLACK.stroke_width(1)))
        .map_err(err)?;
    Ok(())
}

/// The zoomed window: a square `[wx0, wx0 + 2 half] x [wy0, wy0 + 2 half]` of the specimen
/// drawn `INSET` px wide with its top-left corner at `(sx, sy)`.
struct InsetWindow {
    wx0: f64,
    wy0: f64,
    half: f64,
    iscale: f64,
    sx: i32,
    sy: i32,
}

impl InsetWindow {
    /// About 24 particle diameters wide on the boundary of aggregate `a` (or the whole
    /// aggregate when it is smaller than that).
    fn around(s: &Specimen, a: &Aggregate, (sx, sy): (i32, i32)) -> Self {
        let p = &s.particles;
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
        Self {
            wx0,
            wy0,
            half,
            iscale,
            sx,
            sy,
        }
    }

    /// Specimen coordinates to inset pixels.
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        (
            self.sx + ((x - self.wx0) * self.iscale) as i32,
            self.sy + ((self.wy0 + 2.0 * self.half - y) * self.iscale) as i32,
        )
    }

    /// Whether the disk of radius `r` at `(x, y)` lies wholly inside the window.
    fn holds_disk(&self, x: f64, y: f64, r: f64) -> bool {
        let (wx0, wy0, half) = (self.wx0, self.wy0, self.half);
        x - r >= wx0 && x + r <= wx0 + 2.0 * half && y - r >= wy0 && y + r <= wy0 + 2.0 * half
    }

    fn holds(&self, x: f64, y: f64) -> bool {
        self.holds_disk(x, y, 0.0)
    }
}

/// The layer colour mixed two parts white to one, so the bonds stand out on it.
fn light(c: (u8, u8, u8)) -> RGBColor {
    let light = (
        (u16::from(c.0) + 2 * 255) as f64 / 3.0,
        (u16::from(c.1) + 2 * 255) as f64 / 3.0,
        (u16::from(c.2) + 2 * 255) as f64 / 3.0,
    );
    RGBColor(light.0 as u8, light.1 as u8, light.2 as u8)
}

/// The inset around aggregate `a`: its outline on the main panel, then the particles, the
/// bonds and the aggregate's boundary inside the window, a frame and a caption.
fn draw_inset(
    root: &Area,
    s: &Specimen,
    a: &Aggregate,
    l: &Layout,
    small: &FontDesc,
) -> Result<()> {
    let win = InsetWindow::around(s, a, l.side_origin());
    let (wx0, wy0, half) = (win.wx0, win.wy0, win.half);
    let (sx, sy) = (win.sx, win.sy);
    let (m0, m1) = (
        l.to_px(wx0, wy0 + 2.0 * half),
        l.to_px(wx0 + 2.0 * half, wy0),
    );
    root.draw(&Rectangle::new(
        [(m0.0 as i32, m0.1 as i32), (m1.0 as i32, m1.1 as i32)],
        BLACK.stroke_width(2),
    ))
    .map_err(err)?;
    let inset = root.clone().shrink((sx as u32, sy as u32), (INSET, INSET));
    inset.fill(&WHITE).map_err(err)?;
    draw_inset_particles(root, s, &win)?;
    draw_inset_bonds(root, s, &win)?;
    draw_inset_outline(root, a, &win)?;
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
    Ok(())
}

fn draw_inset_particles(root: &Area, s: &Specimen, win: &InsetWindow) -> Result<()> {
    let p = &s.particles;
    for i in 0..p.len() {
        if win.holds_disk(p.x[i], p.y[i], p.radius[i]) {
            let c = LAYER_COLOURS[(p.itz_layer[i] as usize).min(4)];
            root.draw(&Circle::new(
                win.px(p.x[i], p.y[i]),
                (p.radius[i] * win.iscale) as i32,
                light(c).filled(),
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

fn draw_inset_bonds(root: &Area, s: &Specimen, win: &InsetWindow) -> Result<()> {
    let p = &s.particles;
    for k in 0..s.bonds.len() {
        let (i, j) = (s.bonds.i[k] as usize, s.bonds.j[k] as usize);
        if win.holds(p.x[i], p.y[i]) && win.holds(p.x[j], p.y[j]) {
            let c = CLASS_COLOURS[s.bonds.class[k] as usize];
            root.draw(&PathElement::new(
                vec![win.px(p.x[i], p.y[i]), win.px(p.x[j], p.y[j])],
                rgb(c).stroke_width(2),
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

/// The aggregate's polygon, clipped to the window.
fn draw_inset_outline(root: &Area, a: &Aggregate, win: &InsetWindow) -> Result<()> {
    let n = a.vertices.len();
    for k in 0..n {
        let (v0, v1) = (a.vertices[k], a.vertices[(k + 1) % n]);
        if let Some((q0, q1)) = clip([win.wx0, win.wy0], 2.0 * win.half, v0, v1) {
            root.draw(&PathElement::new(
                vec![win.px(q0[0], q0[1]), win.px(q1[0], q1[1])],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

/// The legend under the inset: particle colours by layer, bond colours by class with counts.
fn draw_legend(
    root: &Area,
    s: &Specimen,
    (sx, sy): (i32, i32),
    font: &FontDesc,
    small: &FontDesc,
) -> Result<()> {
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
    root.draw(&Text::new("bonds (zoom)", (sx, ly), font.clone()))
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
    Ok(())
}

/// Draws `s` into a PNG at `path`.
pub fn render_png(s: &Specimen, path: &Path) -> Result<()> {
    register_fonts();
    let l = Layout::new(s);
    let buf = rasterise_main(s, &l);
    let mut backend = BitMapBackend::new(path, (l.w, l.h));
    backend.blit_bitmap((0, 0), (l.w, l.h), &buf).map_err(err)?;
    let root = backend.into_drawing_area();
    let font = ("sans-serif", 18).into_font();
    let small = ("sans-serif", 15).into_font();
    draw_title_and_frame(&root, s, &l, &font)?;
    if let Some(a) = s
        .aggregates
        .iter()
        .max_by(|a, b| a.radius.total_cmp(&b.radius))
    {
        draw_inset(&root, s, a, &l, &small)?;
    }
    draw_legend(&root, s, l.side_origin(), &font, &small)?;
    root.present().map_err(err)?;
    Ok(())
}
