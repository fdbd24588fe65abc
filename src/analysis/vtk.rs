//! ParaView output (`analyze LOG --vtk DIR`): a `.pvd` time series of VTK XML PolyData files,
//! one `.vtp` per particle frame, with every data array inline as base64 binary.
//!
//! Each frame file holds one point per particle at its position (the `/specimen` position plus
//! the frame's displacement since the start of loading) and these cells, in VTK's order:
//! a vertex per particle, then a line per crack so far (between the centres of the two
//! particles of the broken bond), then, with [`VtkOptions::bonds`], a line per intact bond.
//! Point data: `radius`, `phase` (0 mortar, 1 aggregate), `itz_layer`, `aggregate_id`,
//! `displacement`, `velocity` (3 components, z = 0), `rotation`, `damage` (the broken fraction
//! of the particle's bonds, from the cracks so far). Cell data: `kind` (0 particle, 1 crack,
//! 2 intact bond), `mode` (crack mode: 1 tensile, 2 shear; 0 for other cells), `class` (contact
//! class 0-6 of cracks and bonds, -1 for particles), `step` (the crack's step, 0 for other
//! cells). Field data: `step`, `time`, `axial_strain` of the frame. The `.pvd` time value is the
//! simulation time in seconds.
use crate::error::{Error, Result};
use crate::proto;
use crate::record::LogChain;
use base64::engine::general_purpose::STANDARD;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// What `--vtk` writes.
#[derive(Debug, Clone, Default)]
pub struct VtkOptions {
    /// Also write the intact bonds as line cells (`--vtk-bonds`).
    pub bonds: bool,
    /// At most this many frames, evenly spread over the run, the first and last included
    /// (`--vtk-frames`); `None` = every frame.
    pub max_frames: Option<usize>,
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct VtkExport {
    /// The collection file (`DIR/run.pvd`).
    pub pvd: PathBuf,
    /// Frame files written, and the frames the log has.
    pub frames: usize,
    pub frames_in_log: usize,
    /// Bytes of every file written.
    pub bytes: u64,
}

/// Indices of at most `max` of `n` frames, evenly spread, first and last included.
pub fn pick_frames(n: usize, max: Option<usize>) -> Vec<usize> {
    match max {
        Some(m) if m < n => {
            if m == 0 {
                return Vec::new();
            }
            if m == 1 {
                return vec![n - 1];
            }
            let mut v: Vec<usize> = (0..m).map(|k| k * (n - 1) / (m - 1)).collect();
            v.dedup();
            v
        }
        _ => (0..n).collect(),
    }
}

/// Writes `DIR/run.pvd` and `DIR/frame_<step>.vtp` for the particle frames of `chain`.
pub fn export_vtk(chain: &LogChain, dir: &Path, opts: &VtkOptions) -> Result<VtkExport> {
    let specimen = chain.specimen()?;
    let log = chain.segments()[0].path().to_path_buf();
    let statics = Statics::of(&specimen).map_err(|m| log_error(&log, m))?;
    let cracks = chain.cracks()?;
    let index = chain.particle_frame_index();
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let picked = pick_frames(index.len(), opts.max_frames);
    let mut entries = Vec::with_capacity(picked.len());
    let mut bytes = 0;
    let mut scratch = Scratch::default();
    for &k in &picked {
        let (seg, r) = &index[k];
        let frame = chain.particle_frame(*seg, r)?;
        let n = statics.n;
        if [&frame.ux, &frame.uy, &frame.rot, &frame.vx, &frame.vy]
            .iter()
            .any(|a| a.len() != n)
        {
            return Err(log_error(
                &log,
                format!(
                    "particle frame at step {}: arrays do not have one entry per particle ({n})",
                    frame.step
                ),
            ));
        }
        let so_far = cracks.partition_point(|c| c.step <= frame.step);
        let name = format!("frame_{:09}.vtp", frame.step);
        let path = dir.join(&name);
        let cells = Cells::of(&statics, &cracks[..so_far], opts.bonds, &mut scratch)
            .map_err(|m| log_error(&log, m))?;
        bytes += write_vtp(&path, &statics, &frame, &cells)?;
        entries.push((frame.time, name));
    }
    let pvd = dir.join("run.pvd");
    bytes += write_pvd(&pvd, &entries)?;
    Ok(VtkExport {
        pvd,
        frames: entries.len(),
        frames_in_log: index.len(),
        bytes,
    })
}

fn log_error(log: &Path, message: String) -> Error {
    Error::Log {
        path: log.to_path_buf(),
        message: format!("--vtk: {message}"),
    }
}

/// Per-particle and per-bond arrays that every frame shares.
struct Statics<'a> {
    n: usize,
    specimen: &'a proto::Specimen,
    phase: Vec<u8>,
    layer: Vec<u8>,
    radius: Vec<f32>,
    /// Bonds of each particle, for the damage fraction.
    bonds_of: Vec<u32>,
}

impl<'a> Statics<'a> {
    fn of(sp: &'a proto::Specimen) -> std::result::Result<Statics<'a>, String> {
        let n = sp.x.len();
        let per_particle = [
            sp.y.len(),
            sp.radius.len(),
            sp.phase.len(),
            sp.itz_layer.len(),
            sp.aggregate_id.len(),
        ];
        if per_particle.iter().any(|&l| l != n) || sp.bond_j.len() != sp.bond_i.len() {
            return Err("/specimen arrays do not agree in length".into());
        }
        let mut bonds_of = vec![0u32; n];
        for (&i, &j) in sp.bond_i.iter().zip(&sp.bond_j) {
            if i as usize >= n || j as usize >= n {
                return Err(format!("/specimen bond ({i}, {j}) names a particle >= {n}"));
            }
            bonds_of[i as usize] += 1;
            bonds_of[j as usize] += 1;
        }
        Ok(Statics {
            n,
            specimen: sp,
            phase: sp.phase.iter().map(|&p| p as u8).collect(),
            layer: sp.itz_layer.iter().map(|&l| l as u8).collect(),
            radius: sp.radius.iter().map(|&r| r as f32).collect(),
            bonds_of,
        })
    }
}

/// Buffers reused between frames.
#[derive(Default)]
struct Scratch {
    broken: Vec<bool>,
}

/// The line cells of a frame and the damage field.
struct Cells {
    /// Particle pairs of the line cells: cracks first, then intact bonds.
    pairs: Vec<[i32; 2]>,
    kind: Vec<u8>,
    mode: Vec<u8>,
    class: Vec<i8>,
    step: Vec<u64>,
    damage: Vec<f32>,
}

impl Cells {
    fn of(
        st: &Statics,
        cracks: &[proto::Crack],
        bonds: bool,
        sc: &mut Scratch,
    ) -> std::result::Result<Cells, String> {
        let sp = st.specimen;
        let mut c = Cells {
            pairs: Vec::with_capacity(cracks.len()),
            kind: Vec::new(),
            mode: Vec::new(),
            class: Vec::new(),
            step: Vec::new(),
            damage: vec![0.0; st.n],
        };
        sc.broken.clear();
        sc.broken.resize(sp.bond_i.len(), false);
        for cr in cracks {
            let (i, j) = (cr.particle_i as usize, cr.particle_j as usize);
            if i >= st.n || j >= st.n {
                return Err(format!(
                    "crack at step {} names particle {} of {}",
                    cr.step,
                    i.max(j),
                    st.n
                ));
            }
            if let Some(b) = sc.broken.get_mut(cr.bond as usize) {
                *b = true;
            }
            c.damage[i] += 1.0;
            c.damage[j] += 1.0;
            c.push(
                [i as i32, j as i32],
                1,
                cr.mode as u8,
                cr.contact_class as i8,
                cr.step,
            );
        }
        for (d, &b) in c.damage.iter_mut().zip(&st.bonds_of) {
            *d = if b == 0 { 0.0 } else { *d / b as f32 };
        }
        if bonds {
            for (b, (&i, &j)) in sp.bond_i.iter().zip(&sp.bond_j).enumerate() {
                if !sc.broken[b] {
                    let class = sp.bond_class.get(b).map_or(-1, |&k| k as i8);
                    c.push([i as i32, j as i32], 2, 0, class, 0);
                }
            }
        }
        Ok(c)
    }

    fn push(&mut self, pair: [i32; 2], kind: u8, mode: u8, class: i8, step: u64) {
        self.pairs.push(pair);
        self.kind.push(kind);
        self.mode.push(mode);
        self.class.push(class);
        self.step.push(step);
    }
}

/// Little-endian bytes of a slice of numbers.
fn le_bytes<T: Copy, const N: usize>(v: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * N);
    for &x in v {
        out.extend_from_slice(&f(x));
    }
    out
}

/// Interleaved (a, b, 0) triples as f32 bytes.
fn vec3_bytes(a: impl Iterator<Item = f32>, b: impl Iterator<Item = f32>, n: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n * 12);
    for (x, y) in a.zip(b) {
        out.extend_from_slice(&x.to_le_bytes());
        out.extend_from_slice(&y.to_le_bytes());
        out.extend_from_slice(&0f32.to_le_bytes());
    }
    out
}

/// A VTK XML file being written: inline binary data arrays (a UInt64 byte count, then the
/// data, base64-encoded as one stream).
struct Xml {
    path: PathBuf,
    out: BufWriter<File>,
}

impl Xml {
    fn create(path: &Path) -> Result<Xml> {
        let f = File::create(path).map_err(|e| Error::io(path, e))?;
        Ok(Xml {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(1 << 20, f),
        })
    }

    fn text(&mut self, s: &str) -> Result<()> {
        self.out
            .write_all(s.as_bytes())
            .map_err(|e| Error::io(&self.path, e))
    }

    fn array(&mut self, ty: &str, name: &str, comps: usize, data: &[u8]) -> Result<()> {
        let name = if name.is_empty() {
            String::new()
        } else {
            format!(" Name=\"{name}\"")
        };
        self.open_array(
            &format!(
                "<DataArray type=\"{ty}\"{name} NumberOfComponents=\"{comps}\" format=\"binary\">"
            ),
            data,
        )
    }

    /// A one-value field data array (VTK needs its tuple count).
    fn field(&mut self, ty: &str, name: &str, data: &[u8]) -> Result<()> {
        self.open_array(
            &format!(
                "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfTuples=\"1\" format=\"binary\">"
            ),
            data,
        )
    }

    fn open_array(&mut self, tag: &str, data: &[u8]) -> Result<()> {
        self.text(tag)?;
        let io = {
            let mut enc = base64::write::EncoderWriter::new(&mut self.out, &STANDARD);
            enc.write_all(&(data.len() as u64).to_le_bytes())
                .and_then(|_| enc.write_all(data))
                .and_then(|_| enc.finish().map(|_| ()))
        };
        io.map_err(|e| Error::io(&self.path, e))?;
        self.text("</DataArray>\n")
    }

    /// Flushes and returns the file's size.
    fn finish(mut self) -> Result<u64> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))?;
        let f = self.out.get_ref();
        Ok(f.metadata().map_err(|e| Error::io(&self.path, e))?.len())
    }
}

fn write_vtp(path: &Path, st: &Statics, f: &proto::ParticleFrame, c: &Cells) -> Result<u64> {
    let (n, sp) = (st.n, st.specimen);
    let m = c.pairs.len();
    let mut x = Xml::create(path)?;
    x.text(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" \
         byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PolyData>\n",
    )?;
    x.text("<FieldData>\n")?;
    x.field("UInt64", "step", &f.step.to_le_bytes())?;
    x.field("Float64", "time", &f.time.to_le_bytes())?;
    x.field("Float64", "axial_strain", &f.axial_strain.to_le_bytes())?;
    x.text("</FieldData>\n")?;
    x.text(&format!(
        "<Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"{m}\" \
         NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n<PointData Scalars=\"damage\">\n"
    ))?;
    x.array(
        "Float32",
        "radius",
        1,
        &le_bytes(&st.radius, f32::to_le_bytes),
    )?;
    x.array("UInt8", "phase", 1, &st.phase)?;
    x.array("UInt8", "itz_layer", 1, &st.layer)?;
    let agg = le_bytes(&sp.aggregate_id, i32::to_le_bytes);
    x.array("Int32", "aggregate_id", 1, &agg)?;
    let disp = vec3_bytes(f.ux.iter().copied(), f.uy.iter().copied(), n);
    x.array("Float32", "displacement", 3, &disp)?;
    let vel = vec3_bytes(f.vx.iter().copied(), f.vy.iter().copied(), n);
    x.array("Float32", "velocity", 3, &vel)?;
    x.array(
        "Float32",
        "rotation",
        1,
        &le_bytes(&f.rot, f32::to_le_bytes),
    )?;
    x.array(
        "Float32",
        "damage",
        1,
        &le_bytes(&c.damage, f32::to_le_bytes),
    )?;
    x.text("</PointData>\n<CellData>\n")?;
    let with_verts = |v: &[u8], fill: u8| {
        let mut out = vec![fill; n];
        out.extend_from_slice(v);
        out
    };
    x.array("UInt8", "kind", 1, &with_verts(&c.kind, 0))?;
    x.array("UInt8", "mode", 1, &with_verts(&c.mode, 0))?;
    let class: Vec<u8> = c.class.iter().map(|&k| k as u8).collect();
    x.array("Int8", "class", 1, &with_verts(&class, -1i8 as u8))?;
    let mut step = vec![0u8; n * 8];
    step.extend(le_bytes(&c.step, u64::to_le_bytes));
    x.array("UInt64", "step", 1, &step)?;
    x.text("</CellData>\n<Points>\n")?;
    let px =
        sp.x.iter()
            .zip(&f.ux)
            .map(|(&p, &u)| (p + f64::from(u)) as f32);
    let py =
        sp.y.iter()
            .zip(&f.uy)
            .map(|(&p, &u)| (p + f64::from(u)) as f32);
    x.array("Float32", "", 3, &vec3_bytes(px, py, n))?;
    x.text("</Points>\n<Verts>\n")?;
    let verts: Vec<i32> = (0..n as i32).collect();
    x.array(
        "Int32",
        "connectivity",
        1,
        &le_bytes(&verts, i32::to_le_bytes),
    )?;
    let offsets: Vec<i32> = (1..=n as i32).collect();
    x.array("Int32", "offsets", 1, &le_bytes(&offsets, i32::to_le_bytes))?;
    x.text("</Verts>\n<Lines>\n")?;
    let conn: Vec<i32> = c.pairs.iter().flatten().copied().collect();
    x.array(
        "Int32",
        "connectivity",
        1,
        &le_bytes(&conn, i32::to_le_bytes),
    )?;
    let offsets: Vec<i32> = (1..=m as i32).map(|k| 2 * k).collect();
    x.array("Int32", "offsets", 1, &le_bytes(&offsets, i32::to_le_bytes))?;
    x.text("</Lines>\n</Piece>\n</PolyData>\n</VTKFile>\n")?;
    x.finish()
}

fn write_pvd(path: &Path, entries: &[(f64, String)]) -> Result<u64> {
    let mut x = Xml::create(path)?;
    x.text(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" \
         byte_order=\"LittleEndian\">\n<Collection>\n",
    )?;
    for (t, file) in entries {
        x.text(&format!(
            "<DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{file}\"/>\n"
        ))?;
    }
    x.text("</Collection>\n</VTKFile>\n")?;
    x.finish()
}

#[cfg(test)]
mod tests {
    use super::pick_frames;

    #[test]
    fn frames_are_spread_with_the_first_and_last() {
        assert_eq!(pick_frames(5, None), vec![0, 1, 2, 3, 4]);
        assert_eq!(pick_frames(5, Some(9)), vec![0, 1, 2, 3, 4]);
        assert_eq!(pick_frames(24, Some(20)).len(), 20);
        assert_eq!(pick_frames(24, Some(20))[19], 23);
        assert_eq!(pick_frames(10, Some(3)), vec![0, 4, 9]);
        assert_eq!(pick_frames(10, Some(1)), vec![9]);
        assert!(pick_frames(10, Some(0)).is_empty());
    }
}
