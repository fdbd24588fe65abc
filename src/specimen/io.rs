//! The reloadable specimen file: the `itzdem.Specimen` protobuf message, zstd-compressed
//! (`specimen.pb.zst`), the same message the recorder writes on `/specimen`.
//!
//! `from_proto` validates everything (lengths, ranges, indices), because the message may
//! come from a foreign or damaged log; it returns an error, never panics.

use super::{Aggregate, Bonds, Particles, Phase, Specimen};
use crate::error::{Error, Result};
use crate::material::{ContactClass, ContactProps, N_CLASSES, class_properties};
use crate::proto;
use prost::Message;
use std::path::Path;

/// Version written in `Specimen.version`.
pub const FORMAT_VERSION: u32 = 1;
/// zstd level: fast, and the file is small anyway.
const ZSTD_LEVEL: i32 = 3;

/// The message for `s`, with per-bond strengths from `props` (indexed by contact class).
pub fn to_proto(s: &Specimen, props: &[ContactProps; N_CLASSES]) -> proto::Specimen {
    let p = &s.particles;
    proto::Specimen {
        version: FORMAT_VERSION,
        seed: s.seed,
        pipeline_toml: s.pipeline_toml.clone(),
        width: s.width,
        height: s.height,
        thickness: 1.0,
        x: p.x.clone(),
        y: p.y.clone(),
        radius: p.radius.clone(),
        phase: p.phase.iter().map(|&f| f as u32).collect(),
        itz_layer: p.itz_layer.iter().map(|&l| u32::from(l)).collect(),
        aggregate_id: p.aggregate_id.clone(),
        bond_i: s.bonds.i.clone(),
        bond_j: s.bonds.j.clone(),
        bond_class: s.bonds.class.iter().map(|&c| c as u32).collect(),
        bond_tensile: s
            .bonds
            .class
            .iter()
            .map(|&c| props[c as usize].tensile_strength as f32)
            .collect(),
        bond_cohesion: s
            .bonds
            .class
            .iter()
            .map(|&c| props[c as usize].cohesion as f32)
            .collect(),
        aggregates: s
            .aggregates
            .iter()
            .map(|a| proto::Polygon {
                id: a.id,
                size_class: a.size_class,
                centre_x: a.centre[0],
                centre_y: a.centre[1],
                radius: a.radius,
                vx: a.vertices.iter().map(|v| v[0]).collect(),
                vy: a.vertices.iter().map(|v| v[1]).collect(),
            })
            .collect(),
    }
}

fn bad(what: impl std::fmt::Display) -> Error {
    Error::Specimen(format!("invalid specimen message: {what}"))
}

fn finite(name: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(k) => Err(bad(format!("{name}[{k}] = {} is not finite", v[k]))),
        None => Ok(()),
    }
}

/// The format version and the box.
fn check_header(m: &proto::Specimen) -> Result<()> {
    if m.version != FORMAT_VERSION {
        return Err(bad(format!(
            "version {} (this build reads {FORMAT_VERSION})",
            m.version
        )));
    }
    if !(m.width.is_finite() && m.width > 0.0 && m.height.is_finite() && m.height > 0.0) {
        return Err(bad(format!("box {} x {}", m.width, m.height)));
    }
    Ok(())
}

/// The per-particle arrays: equal lengths, finite coordinates, positive radii.
fn check_particle_arrays(m: &proto::Specimen) -> Result<()> {
    let n = m.x.len();
    for (name, len) in [
        ("y", m.y.len()),
        ("radius", m.radius.len()),
        ("phase", m.phase.len()),
        ("itz_layer", m.itz_layer.len()),
        ("aggregate_id", m.aggregate_id.len()),
    ] {
        if len != n {
            return Err(bad(format!("{name} has {len} entries, x has {n}")));
        }
    }
    if n > u32::MAX as usize {
        return Err(bad("too many particles"));
    }
    finite("x", &m.x)?;
    finite("y", &m.y)?;
    finite("radius", &m.radius)?;
    if let Some(k) = m.radius.iter().position(|&r| r <= 0.0) {
        return Err(bad(format!("radius[{k}] = {} <= 0", m.radius[k])));
    }
    Ok(())
}

fn decode_phases(m: &proto::Specimen) -> Result<Vec<Phase>> {
    m.phase
        .iter()
        .enumerate()
        .map(|(k, &f)| match f {
            0 => Ok(Phase::Mortar),
            1 => Ok(Phase::Aggregate),
            _ => Err(bad(format!("phase[{k}] = {f}"))),
        })
        .collect::<Result<Vec<_>>>()
}

fn decode_itz_layers(m: &proto::Specimen) -> Result<Vec<u8>> {
    m.itz_layer
        .iter()
        .enumerate()
        .map(|(k, &l)| {
            if l <= 4 {
                Ok(l as u8)
            } else {
                Err(bad(format!("itz_layer[{k}] = {l} > 4")))
            }
        })
        .collect::<Result<Vec<_>>>()
}

/// Every particle's aggregate id is -1 (mortar) or one of the message's aggregates.
fn check_aggregate_ids(m: &proto::Specimen) -> Result<()> {
    let n_agg = m.aggregates.len();
    if let Some(k) = m
        .aggregate_id
        .iter()
        .position(|&a| a < -1 || a >= 0 && a as usize >= n_agg)
    {
        return Err(bad(format!(
            "aggregate_id[{k}] = {} with {n_agg} aggregates",
            m.aggregate_id[k]
        )));
    }
    Ok(())
}

/// The bond arrays have one length and every bond joins two particles `i < j < n`.
fn check_bonds(m: &proto::Specimen, n: usize) -> Result<()> {
    let nb = m.bond_i.len();
    if m.bond_j.len() != nb || m.bond_class.len() != nb {
        return Err(bad(format!(
            "bond arrays differ in length: i {nb}, j {}, class {}",
            m.bond_j.len(),
            m.bond_class.len()
        )));
    }
    for k in 0..nb {
        let (i, j) = (m.bond_i[k], m.bond_j[k]);
        if i >= j || j as usize >= n {
            return Err(bad(format!("bond {k} joins {i} and {j} of {n} particles")));
        }
    }
    Ok(())
}

fn decode_bond_classes(m: &proto::Specimen) -> Result<Vec<ContactClass>> {
    m.bond_class
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            ContactClass::from_index(c).ok_or_else(|| bad(format!("bond_class[{k}] = {c}")))
        })
        .collect::<Result<Vec<_>>>()
}

/// Aggregate `k`: at least three finite vertices and a finite circumscribing circle.
fn decode_aggregate(k: usize, a: &proto::Polygon) -> Result<Aggregate> {
    if a.vx.len() != a.vy.len() || a.vx.len() < 3 {
        return Err(bad(format!(
            "aggregate {k} has {} x and {} y vertices",
            a.vx.len(),
            a.vy.len()
        )));
    }
    finite("aggregate vertex x", &a.vx)?;
    finite("aggregate vertex y", &a.vy)?;
    if !(a.radius.is_finite() && a.radius > 0.0 && a.centre_x.is_finite() && a.centre_y.is_finite())
    {
        return Err(bad(format!("aggregate {k} circle")));
    }
    Ok(Aggregate {
        id: a.id,
        size_class: a.size_class,
        centre: [a.centre_x, a.centre_y],
        radius: a.radius,
        vertices: a.vx.iter().zip(&a.vy).map(|(&x, &y)| [x, y]).collect(),
    })
}

/// The specimen in a message, after checking it is self-consistent.
pub fn from_proto(m: &proto::Specimen) -> Result<Specimen> {
    check_header(m)?;
    check_particle_arrays(m)?;
    let phase = decode_phases(m)?;
    let itz_layer = decode_itz_layers(m)?;
    check_aggregate_ids(m)?;
    check_bonds(m, m.x.len())?;
    let class = decode_bond_classes(m)?;
    let aggregates = m
        .aggregates
        .iter()
        .enumerate()
        .map(|(k, a)| decode_aggregate(k, a))
        .collect::<Result<Vec<_>>>()?;
    Ok(Specimen {
        width: m.width,
        height: m.height,
        seed: m.seed,
        pipeline_toml: m.pipeline_toml.clone(),
        particles: Particles {
            x: m.x.clone(),
            y: m.y.clone(),
            radius: m.radius.clone(),
            phase,
            itz_layer,
            aggregate_id: m.aggregate_id.clone(),
        },
        bonds: Bonds {
            i: m.bond_i.clone(),
            j: m.bond_j.clone(),
            class,
        },
        aggregates,
    })
}

/// Which of the pipeline parts that make a specimen (`seed`, `[specimen]`, `[particles]`,
/// `[aggregates]`) differ between the pipeline stored in `s` and `p`. Reusing a specimen with
/// other materials, ITZ strengths or loading is what `--specimen` is for; with another
/// geometry recipe the run still uses the file's geometry, which callers should say.
pub fn recipe_differences(s: &Specimen, p: &crate::config::Pipeline) -> Vec<&'static str> {
    let Ok(own) =
        crate::config::Pipeline::from_stored_toml(&s.pipeline_toml, "<specimen pipeline>")
    else {
        return vec!["pipeline (the file's does not parse)"];
    };
    let mut d = Vec::new();
    if own.seed != p.seed {
        d.push("seed");
    }
    if own.specimen != p.specimen {
        d.push("[specimen]");
    }
    if own.particles != p.particles {
        d.push("[particles]");
    }
    if own.aggregates != p.aggregates {
        d.push("[aggregates]");
    }
    d
}

/// Writes `s` to `path` (zstd-compressed protobuf). Bond strengths come from the pipeline
/// text stored in the specimen.
pub fn save(s: &Specimen, path: &Path) -> Result<()> {
    let pipeline =
        crate::config::Pipeline::from_stored_toml(&s.pipeline_toml, "<specimen pipeline>")?;
    let bytes = to_proto(s, &class_properties(&pipeline)).encode_to_vec();
    let z = zstd::encode_all(&bytes[..], ZSTD_LEVEL).map_err(|e| Error::io(path, e))?;
    std::fs::write(path, z).map_err(|e| Error::io(path, e))
}

/// Reads a specimen written by [`save`].
pub fn load(path: &Path) -> Result<Specimen> {
    let z = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bytes = zstd::decode_all(&z[..]).map_err(|e| Error::io(path, e))?;
    let m = proto::Specimen::decode(&bytes[..]).map_err(|e| {
        Error::Specimen(format!(
            "{}: not an itzdem.Specimen message: {e}",
            path.display()
        ))
    })?;
    from_proto(&m)
}
