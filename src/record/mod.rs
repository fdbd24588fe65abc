//! The run log: an MCAP file of protobuf messages (schema encoding `protobuf`, one Schema record
//! per message type holding the FileDescriptorSet with its imports, zstd-compressed chunks).
//!
//! [`Recorder`] is the only writer of the format; [`reader::LogReader`] reads it back, treating
//! the file as untrusted. Topics and schema names live in [`channels`].
//!
//! Log time of every message = simulation time in ns, forced non-decreasing over the whole file
//! so that a tiny dt (or a crack reported with the time of its step) never goes backwards;
//! `step` is inside every message so readers never depend on time arithmetic.
//!
//! Public API (everything a run or `analyze` needs):
//!
//! ```text
//! Recorder::create(path: &Path, opts: RecorderOptions) -> Result<Recorder>
//! rec.write_specimen(&proto::Specimen) -> Result<()>                        /specimen (t = 0)
//! rec.write_particles(&proto::ParticleFrame, time_s: f64) -> Result<()>     /particles, flushed
//! rec.write_bonds(&proto::BondFrame, time_s: f64) -> Result<()>             /bonds, flushed
//! rec.write_crack(&proto::Crack) -> Result<()>                              /cracks (t = crack.time)
//! rec.write_stress(&proto::StressSample) -> Result<()>                      /stress (t = sample.time)
//! rec.write_viz_particles(x: &[f64], y: &[f64], phase: &[u8], damage: &[f32], time_s) -> Result<()>
//! rec.write_viz_cracks(new: &[proto::Crack], time_s: f64) -> Result<()>     /viz/cracks (all so far)
//! rec.draw_cracks(&[proto::Crack])   adds cracks to the /viz/cracks scene without writing it
//! rec.write_run_info(&proto::RunInfo) -> Result<()>                         /run
//! rec.write_segment(&proto::Segment) -> Result<()>                          /segment (resumed segments)
//! rec.state() -> proto::RecorderState;  rec.continue_from(&proto::RecorderState);  rec.flush_to_disk()
//! rec.finish(self) -> Result<u64>                                           file size in bytes
//!
//! LogReader::open(path: &Path) -> Result<LogReader>
//! r.truncated() -> Option<&str>;  r.is_indexed() -> bool;  r.message_counts() -> &BTreeMap<String, u64>
//! r.specimen() -> Result<Specimen>;  r.stress() -> Result<Vec<StressSample>>;  r.cracks() -> Result<Vec<Crack>>
//! r.run_info() -> Option<RunInfo>
//! r.particle_frame_index() -> Vec<FrameRef>;  r.particle_frame(&FrameRef) -> Result<ParticleFrame>
//! r.bond_frame_index() -> Vec<FrameRef>;      r.bond_frame(&FrameRef) -> Result<BondFrame>
//! ```
//!
//! Crash safety: the recorder closes the current chunk and flushes the file after every
//! particle, bond and point-cloud frame, so a killed process leaves every message up to the last
//! large frame readable by a streaming reader ([`reader::LogReader`] falls back to one).
//! A run that checkpoints also flushes at every checkpoint, so a resumed run's segments
//! ([`chain::LogChain`]) lose nothing up to the step the next segment continues from.

pub mod chain;
pub mod channels;
pub mod reader;

pub use chain::LogChain;
pub use reader::{FrameRef, LogReader};

use crate::proto::{self, foxglove};
use crate::{Error, Result};
use channels::ChannelSpec;
use prost::Message;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Options of a [`Recorder`].
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    /// Write the `/viz/particles` and `/viz/cracks` channels (they roughly double the file).
    /// When false the `write_viz_*` calls do nothing and the channels are not declared.
    pub viz: bool,
    /// Target uncompressed chunk size in bytes (a chunk is also closed after each large frame).
    pub chunk_size: u64,
    /// zstd level; 0 = library default (3). Higher levels gain almost nothing on float data.
    pub zstd_level: u32,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            viz: true,
            chunk_size: 8 * 1024 * 1024,
            zstd_level: 0,
        }
    }
}

/// Per-channel state: MCAP channel id and the next sequence number.
#[derive(Debug, Clone, Copy)]
struct Chan {
    id: u16,
    sequence: u32,
}

/// Writes one run log. Create it with [`Recorder::create`], call the `write_*` methods in any
/// order, then [`Recorder::finish`] (dropping it also finishes the file but hides errors).
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<Sink>>,
    /// The log goes to `path` (else nowhere, see [`Recorder::discard`]).
    to_file: bool,
    chans: BTreeMap<&'static str, Chan>,
    viz: bool,
    last_log_time: u64,
    /// Encoded message bytes, reused for every message so large frames do not reallocate.
    buf: Vec<u8>,
    /// The point cloud message; its `data` buffer is reused between frames.
    cloud: foxglove::PointCloud,
    /// `/viz/cracks` messages written (kept in the checkpoint's recorder state).
    crack_batches: u64,
    /// LINE_LIST end points of every crack drawn so far, tensile and shear: each `/viz/cracks`
    /// message carries all of them, since viewers rebuild the scene after a seek from the
    /// latest message of the topic.
    viz_tensile: Vec<foxglove::Point3>,
    viz_shear: Vec<foxglove::Point3>,
    messages: u64,
}

/// Where a recorder's bytes go: its log file, or nowhere (every rank of a run but rank 0: they
/// take the same steps, and rank 0 writes the log).
enum Sink {
    File(File),
    Discard { at: u64, len: u64 },
}

impl std::io::Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::File(f) => f.write(buf),
            Sink::Discard { at, len } => {
                *at += buf.len() as u64;
                *len = (*len).max(*at);
                Ok(buf.len())
            }
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::File(f) => f.flush(),
            Sink::Discard { .. } => Ok(()),
        }
    }
}

impl std::io::Seek for Sink {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        use std::io::SeekFrom;
        match self {
            Sink::File(f) => f.seek(pos),
            Sink::Discard { at, len } => {
                let to = match pos {
                    SeekFrom::Start(n) => Some(n),
                    SeekFrom::Current(d) => at.checked_add_signed(d),
                    SeekFrom::End(d) => len.checked_add_signed(d),
                };
                *at = to.ok_or_else(|| {
                    std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before the start")
                })?;
                Ok(*at)
            }
        }
    }
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

/// `viz/particles` point layout: x, y, damage as FLOAT32 at 0, 4, 8 and phase as UINT8 at 12.
/// The stride is padded to 16 so every f32 stays 4-byte aligned for typed-array readers; the
/// padding compresses to nothing.
const CLOUD_STRIDE: usize = 16;

fn log_error(path: &Path, what: &str, e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(io) => Error::io(path, io),
        other => Error::Log {
            path: path.to_path_buf(),
            message: one_line(&format!("{what}: {other}")),
        },
    }
}

/// `s` with its control characters escaped: a message quotes names read from a foreign or
/// damaged log, and must stay one line.
fn one_line(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return s.to_string();
    }
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

fn timestamp(ns: u64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: (ns / 1_000_000_000) as i64,
        nanos: (ns % 1_000_000_000) as i32,
    }
}

impl Recorder {
    /// Creates (truncates) the log at `path` and declares every channel. Fails at once, naming
    /// the path, if the file cannot be created (missing or read-only folder).
    pub fn create(path: &Path, opts: RecorderOptions) -> Result<Recorder> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        Recorder::with_sink(path, Sink::File(file), opts)
    }

    /// A recorder that writes nothing: the same calls, for the ranks of a run but rank 0.
    pub fn discard(opts: RecorderOptions) -> Result<Recorder> {
        let sink = Sink::Discard { at: 0, len: 0 };
        Recorder::with_sink(Path::new("(not written on this rank)"), sink, opts)
    }

    /// Whether the log goes to a file (not on the ranks of a run but rank 0).
    pub fn writes(&self) -> bool {
        self.to_file
    }

    fn with_sink(path: &Path, file: Sink, opts: RecorderOptions) -> Result<Recorder> {
        let to_file = matches!(file, Sink::File(_));
        let write_opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(opts.zstd_level)
            .chunk_size(Some(opts.chunk_size.max(1024)))
            .profile("")
            .library(concat!("itzdem ", env!("CARGO_PKG_VERSION")));
        let mut writer = write_opts
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| log_error(path, "starting the log", e))?;
        let mut chans = BTreeMap::new();
        for spec in channels::ALL {
            if spec == channels::SEGMENT {
                continue;
            }
            let is_viz = spec.schema.starts_with("foxglove.");
            if is_viz && !opts.viz {
                continue;
            }
            let data = if is_viz {
                proto::FOXGLOVE_DESCRIPTOR_SET
            } else {
                proto::DESCRIPTOR_SET
            };
            let schema_id = writer
                .add_schema(spec.schema, channels::ENCODING, data)
                .map_err(|e| log_error(path, "adding a schema", e))?;
            let id = writer
                .add_channel(schema_id, spec.topic, channels::ENCODING, &BTreeMap::new())
                .map_err(|e| log_error(path, "adding a channel", e))?;
            chans.insert(spec.topic, Chan { id, sequence: 0 });
        }
        let cloud = foxglove::PointCloud {
            timestamp: None,
            frame_id: channels::VIZ_FRAME_ID.to_string(),
            pose: Some(foxglove::Pose {
                position: Some(foxglove::Vector3::default()),
                orientation: Some(foxglove::Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            point_stride: CLOUD_STRIDE as u32,
            fields: cloud_fields(),
            data: Vec::new(),
        };
        Ok(Recorder {
            path: path.to_path_buf(),
            writer,
            to_file,
            chans,
            viz: opts.viz,
            last_log_time: 0,
            buf: Vec::new(),
            cloud,
            crack_batches: 0,
            viz_tensile: Vec::new(),
            viz_shear: Vec::new(),
            messages: 0,
        })
    }

    /// Path of the log being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the `/viz/*` channels are written.
    pub fn viz_enabled(&self) -> bool {
        self.viz
    }

    /// Messages written so far, all channels.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Non-decreasing log time for a simulation time.
    fn log_time(&mut self, time_s: f64) -> u64 {
        self.last_log_time = self.last_log_time.max(channels::time_to_ns(time_s));
        self.last_log_time
    }

    /// Writes the encoded message in `self.buf` to `spec`'s channel.
    fn emit(&mut self, spec: ChannelSpec, log_time: u64) -> Result<()> {
        let Some(chan) = self.chans.get_mut(spec.topic) else {
            return Ok(());
        };
        let header = mcap::records::MessageHeader {
            channel_id: chan.id,
            sequence: chan.sequence,
            log_time,
            publish_time: log_time,
        };
        chan.sequence = chan.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| log_error(&self.path, spec.topic, e))?;
        self.messages += 1;
        Ok(())
    }

    fn encode<M: Message>(&mut self, msg: &M) {
        self.buf.clear();
        self.buf.reserve(msg.encoded_len());
        // Cannot fail: the buffer was just grown to the encoded length.
        let _ = msg.encode(&mut self.buf);
    }

    /// Closes the current chunk and flushes it to disk (crash safety after large frames).
    fn flush(&mut self) -> Result<()> {
        self.writer
            .flush()
            .map_err(|e| log_error(&self.path, "flushing", e))
    }

    /// The counters a resumed segment continues from (log time, sequence numbers, crack
    /// batches, the cracks drawn so far), so a chain of segments reads as one stream.
    pub fn state(&self) -> proto::RecorderState {
        let flat = |pts: &[foxglove::Point3]| pts.iter().flat_map(|p| [p.x, p.y]).collect();
        proto::RecorderState {
            last_log_time: self.last_log_time,
            crack_batches: self.crack_batches,
            topics: self.chans.keys().map(|t| t.to_string()).collect(),
            sequences: self.chans.values().map(|c| c.sequence).collect(),
            viz_drawn: true,
            viz_tensile_xy: flat(&self.viz_tensile),
            viz_shear_xy: flat(&self.viz_shear),
        }
    }

    /// Continues the counters of [`Recorder::state`] (unknown topics are ignored). The drawn
    /// cracks are taken only from a state that has them (`viz_drawn`); a checkpoint written
    /// before they were saved leaves them to [`Recorder::draw_cracks`].
    pub fn continue_from(&mut self, s: &proto::RecorderState) {
        self.last_log_time = s.last_log_time;
        self.crack_batches = s.crack_batches;
        for (topic, &seq) in s.topics.iter().zip(&s.sequences) {
            if let Some(c) = self.chans.get_mut(topic.as_str()) {
                c.sequence = seq;
            }
        }
        if s.viz_drawn && self.viz {
            let points = |xy: &[f64]| {
                xy.chunks_exact(2)
                    .map(|p| foxglove::Point3 {
                        x: p[0],
                        y: p[1],
                        z: 0.0,
                    })
                    .collect()
            };
            self.viz_tensile = points(&s.viz_tensile_xy);
            self.viz_shear = points(&s.viz_shear_xy);
        }
    }

    /// Closes the current chunk, hands everything written so far to the operating system (a
    /// killed process loses nothing before this point) and asks it to put the file on disk
    /// (called at each checkpoint). The writer owns the file, so the sync goes through a
    /// second handle; it is best effort, as not every platform syncs a read-only handle.
    pub fn flush_to_disk(&mut self) -> Result<()> {
        self.flush()?;
        if !self.to_file {
            return Ok(());
        }
        if let Ok(f) = File::open(&self.path) {
            let _ = f.sync_data();
        }
        Ok(())
    }

    /// `/segment` (declared on first use), at log time 0: marks a resumed log segment.
    /// Write it once, right after `/specimen`.
    pub fn write_segment(&mut self, segment: &proto::Segment) -> Result<()> {
        let spec = channels::SEGMENT;
        if !self.chans.contains_key(spec.topic) {
            let schema_id = self
                .writer
                .add_schema(spec.schema, channels::ENCODING, proto::DESCRIPTOR_SET)
                .map_err(|e| log_error(&self.path, "adding a schema", e))?;
            let id = self
                .writer
                .add_channel(schema_id, spec.topic, channels::ENCODING, &BTreeMap::new())
                .map_err(|e| log_error(&self.path, "adding a channel", e))?;
            self.chans.insert(spec.topic, Chan { id, sequence: 0 });
        }
        self.encode(segment);
        self.emit(spec, 0)?;
        self.flush()
    }

    /// `/specimen`, at log time 0. Write it once, first.
    pub fn write_specimen(&mut self, specimen: &proto::Specimen) -> Result<()> {
        self.encode(specimen);
        self.emit(channels::SPECIMEN, 0)?;
        self.flush()
    }

    /// `/particles` at simulation time `time_s`; flushed.
    pub fn write_particles(&mut self, frame: &proto::ParticleFrame, time_s: f64) -> Result<()> {
        let t = self.log_time(time_s);
        self.encode(frame);
        self.emit(channels::PARTICLES, t)?;
        self.flush()
    }

    /// `/bonds` at simulation time `time_s`; flushed.
    pub fn write_bonds(&mut self, frame: &proto::BondFrame, time_s: f64) -> Result<()> {
        let t = self.log_time(time_s);
        self.encode(frame);
        self.emit(channels::BONDS, t)?;
        self.flush()
    }

    /// `/cracks`: one message per break, at `crack.time`.
    pub fn write_crack(&mut self, crack: &proto::Crack) -> Result<()> {
        let t = self.log_time(crack.time);
        self.encode(crack);
        self.emit(channels::CRACKS, t)
    }

    /// `/stress` at `sample.time`.
    pub fn write_stress(&mut self, sample: &proto::StressSample) -> Result<()> {
        let t = self.log_time(sample.time);
        self.encode(sample);
        self.emit(channels::STRESS, t)
    }

    /// `/run`, at the latest log time written. Write it once, at the end.
    pub fn write_run_info(&mut self, info: &proto::RunInfo) -> Result<()> {
        let t = self.last_log_time;
        self.encode(info);
        self.emit(channels::RUN, t)
    }

    /// `/viz/particles`: a `foxglove.PointCloud` with fields x, y, damage (FLOAT32) and phase
    /// (UINT8) in frame "specimen"; flushed. No-op when viz is off. The four slices must have
    /// the same length.
    pub fn write_viz_particles(
        &mut self,
        x: &[f64],
        y: &[f64],
        phase: &[u8],
        damage: &[f32],
        time_s: f64,
    ) -> Result<()> {
        if !self.viz {
            return Ok(());
        }
        let n = x.len();
        if y.len() != n || phase.len() != n || damage.len() != n {
            return Err(Error::Other(format!(
                "write_viz_particles: lengths differ (x {n}, y {}, phase {}, damage {})",
                y.len(),
                phase.len(),
                damage.len()
            )));
        }
        let t = self.log_time(time_s);
        let data = &mut self.cloud.data;
        data.clear();
        data.reserve(n * CLOUD_STRIDE);
        for i in 0..n {
            data.extend_from_slice(&(x[i] as f32).to_le_bytes());
            data.extend_from_slice(&(y[i] as f32).to_le_bytes());
            data.extend_from_slice(&damage[i].to_le_bytes());
            data.extend_from_slice(&[phase[i], 0, 0, 0]);
        }
        self.cloud.timestamp = Some(timestamp(t));
        self.buf.clear();
        self.buf.reserve(self.cloud.encoded_len());
        let _ = self.cloud.encode(&mut self.buf);
        self.emit(channels::VIZ_PARTICLES, t)?;
        self.flush()
    }

    /// Adds `cracks` to the `/viz/cracks` scene (written at the next [`Recorder::write_viz_cracks`])
    /// as LINE_LIST segments of length `width` along the crack, i.e. perpendicular to the
    /// contact normal. No-op when viz is off.
    pub fn draw_cracks(&mut self, cracks: &[proto::Crack]) {
        if !self.viz {
            return;
        }
        for c in cracks {
            let (s, co) = c.normal_angle.sin_cos();
            let h = 0.5 * c.width;
            // Tangent of the contact plane = normal rotated by +90 degrees.
            let (tx, ty) = (-s * h, co * h);
            let seg = [
                foxglove::Point3 {
                    x: c.x - tx,
                    y: c.y - ty,
                    z: 0.0,
                },
                foxglove::Point3 {
                    x: c.x + tx,
                    y: c.y + ty,
                    z: 0.0,
                },
            ];
            if c.mode == proto::CrackMode::Shear as i32 {
                self.viz_shear.extend(seg);
            } else {
                self.viz_tensile.extend(seg);
            }
        }
    }

    /// `/viz/cracks`: draws `new` (see [`Recorder::draw_cracks`]), then writes a
    /// `foxglove.SceneUpdate` holding one entity, id [`channels::VIZ_CRACKS_ENTITY`], with
    /// every crack drawn so far: a LINE_LIST of the tensile ones (red) and one of the shear ones
    /// (blue), each omitted while empty. Each message replaces the entity, so a viewer that
    /// shows only the latest message after a seek shows the same cracks as playing to that
    /// point. Call it at every particle frame. No-op when viz is off.
    pub fn write_viz_cracks(&mut self, new: &[proto::Crack], time_s: f64) -> Result<()> {
        if !self.viz {
            return Ok(());
        }
        self.draw_cracks(new);
        let t = self.log_time(time_s);
        let line = |points: Vec<foxglove::Point3>, r: f64, b: f64| foxglove::LinePrimitive {
            r#type: foxglove::line_primitive::Type::LineList as i32,
            pose: None,
            thickness: 2.0,
            scale_invariant: true,
            points,
            color: Some(foxglove::Color {
                r,
                g: 0.1,
                b,
                a: 1.0,
            }),
            colors: Vec::new(),
            indices: Vec::new(),
        };
        // The point lists move into the message and back, so a frame copies nothing.
        let mut lines = Vec::new();
        let tensile = !self.viz_tensile.is_empty();
        if tensile {
            lines.push(line(std::mem::take(&mut self.viz_tensile), 0.9, 0.1));
        }
        if !self.viz_shear.is_empty() {
            lines.push(line(std::mem::take(&mut self.viz_shear), 0.1, 0.9));
        }
        let mut update = foxglove::SceneUpdate {
            deletions: Vec::new(),
            entities: vec![foxglove::SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: channels::VIZ_FRAME_ID.to_string(),
                id: channels::VIZ_CRACKS_ENTITY.to_string(),
                lifetime: None,
                frame_locked: false,
                metadata: Vec::new(),
                lines,
                ..Default::default()
            }],
        };
        self.crack_batches += 1;
        self.encode(&update);
        let mut lines = std::mem::take(&mut update.entities[0].lines).into_iter();
        if tensile {
            self.viz_tensile = lines.next().map(|l| l.points).unwrap_or_default();
        }
        if let Some(l) = lines.next() {
            self.viz_shear = l.points;
        }
        self.emit(channels::VIZ_CRACKS, t)
    }

    /// Writes the summary (chunk indexes, statistics), footer and end magic, and returns the
    /// file size in bytes.
    pub fn finish(mut self) -> Result<u64> {
        self.writer
            .finish()
            .map_err(|e| log_error(&self.path, "finishing the log", e))?;
        let Recorder { path, writer, .. } = self;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| Error::io(&path, e.into_error()))?;
        match file {
            Sink::File(file) => {
                file.sync_all().map_err(|e| Error::io(&path, e))?;
                Ok(file.metadata().map_err(|e| Error::io(&path, e))?.len())
            }
            Sink::Discard { len, .. } => Ok(len),
        }
    }
}

fn cloud_fields() -> Vec<foxglove::PackedElementField> {
    use foxglove::packed_element_field::NumericType;
    let f = |name: &str, offset: u32, t: NumericType| foxglove::PackedElementField {
        name: name.to_string(),
        offset,
        r#type: t as i32,
    };
    vec![
        f("x", 0, NumericType::Float32),
        f("y", 4, NumericType::Float32),
        f("damage", 8, NumericType::Float32),
        f("phase", 12, NumericType::Uint8),
    ]
}

#[cfg(test)]
mod tests {
    #[test]
    fn foreign_names_stay_on_one_line() {
        assert_eq!(super::one_line("schema `a`"), "schema `a`");
        let s = super::one_line("schema `itzdem.ide\u{12}\u{17}\n\u{7}cFrame`");
        assert!(!s.chars().any(char::is_control), "{s}");
        assert_eq!(s, "schema `itzdem.ide\\u{12}\\u{17}\\n\\u{7}cFrame`");
    }
}
