//! Reading a run log back, treating the file as untrusted.
//!
//! [`LogReader::open`] checks the magic, reads the summary when there is one, and then makes one
//! streaming pass over the data section. The pass validates every channel (topic, schema name,
//! encodings), keeps the small channels (`/specimen`, `/stress`, `/cracks`, `/run`) as raw
//! message bytes and remembers only `(step, log_time)` of each large frame. Large frames are
//! loaded one at a time on request: through the summary's chunk indexes when the file was
//! finished (only the chunk(s) overlapping the frame's log time are read and decompressed),
//! otherwise by streaming again to that frame. Memory stays bounded by a few frames.
//!
//! A file without a readable summary (a crashed or cut run) is read up to where it ends and
//! [`LogReader::truncated`] says so. Declared record and chunk sizes are checked against the
//! file size and [`MAX_RECORD`]; nothing here panics on arbitrary bytes.

use super::channels::{self, ChannelSpec};
use crate::proto::{BondFrame, Crack, ParticleFrame, RunInfo, Segment, Specimen, StressSample};
use crate::{Error, Result};
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, LinearReaderOptions, SummaryReadEvent,
    SummaryReader, SummaryReaderOptions,
};
use prost::Message;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Largest record or uncompressed chunk accepted (1 GiB).
pub const MAX_RECORD: usize = 1 << 30;

/// A large frame (`/particles` or `/bonds`) in the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct FrameRef {
    /// Solver step stored in the message.
    pub step: u64,
    /// MCAP log time (ns).
    pub log_time: u64,
}

/// Only the `step` field (tag 1) of a frame; prost skips the packed arrays without copying.
#[derive(Clone, PartialEq, prost::Message)]
struct StepOnly {
    #[prost(uint64, tag = "1")]
    step: u64,
}

/// An opened run log.
#[derive(Debug)]
pub struct LogReader {
    path: PathBuf,
    file_len: u64,
    summary: Option<mcap::Summary>,
    truncated: Option<String>,
    counts: BTreeMap<String, u64>,
    specimen: Option<Vec<u8>>,
    stress: Vec<Vec<u8>>,
    cracks: Vec<Vec<u8>>,
    run: Option<Vec<u8>>,
    segment: Option<Vec<u8>>,
    particle_frames: Vec<FrameRef>,
    bond_frames: Vec<FrameRef>,
    /// Particle and bond counts of the specimen, if it decoded.
    sizes: Option<(usize, usize)>,
}

/// A message as seen by the scan.
struct Seen<'a> {
    topic: &'a str,
    log_time: u64,
    data: &'a [u8],
}

impl LogReader {
    fn err(&self, message: impl Into<String>) -> Error {
        log_err(&self.path, message)
    }

    /// Opens and scans the log at `path`. Errors (as [`Error::Log`] naming the path) on: no
    /// MCAP magic, a corrupt finished file, a channel with the wrong schema or encoding, a
    /// missing required channel (`/specimen`, `/stress`), absurd declared sizes.
    pub fn open(path: &Path) -> Result<LogReader> {
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let mut magic = [0u8; 8];
        if file_len < 8 || file.read_exact(&mut magic).is_err() || magic != *mcap::MAGIC {
            return Err(log_err(
                path,
                "not an MCAP file (no MCAP magic at the start)",
            ));
        }
        let mut reader = LogReader {
            path: path.to_path_buf(),
            file_len,
            summary: None,
            truncated: None,
            counts: BTreeMap::new(),
            specimen: None,
            stress: Vec::new(),
            cracks: Vec::new(),
            run: None,
            segment: None,
            particle_frames: Vec::new(),
            bond_frames: Vec::new(),
            sizes: None,
        };
        let summary_note = match read_summary(&mut file, file_len) {
            Ok(Some(summary)) => {
                reader.check_summary(&summary)?;
                reader.summary = Some(summary);
                None
            }
            Ok(None) => Some("no summary".to_string()),
            Err(e) => Some(format!("no readable summary ({e})")),
        };
        let mut n_messages = 0u64;
        let scan_error = {
            let mut on_message = |m: Seen<'_>| -> Result<bool> {
                n_messages += 1;
                reader.take(m)?;
                Ok(true)
            };
            scan(path, &mut on_message)?
        };
        if let Some(e) = scan_error {
            if reader.summary.is_some() {
                return Err(reader.err(format!(
                    "corrupt data after {n_messages} messages although the file has a summary: {e}"
                )));
            }
            reader.truncated = Some(format!(
                "file ends after {n_messages} messages ({}; {e})",
                summary_note.unwrap_or_default()
            ));
        }
        for spec in channels::ALL.iter().filter(|c| c.required) {
            if reader.counts.get(spec.topic).copied().unwrap_or(0) == 0 {
                let why = match &reader.truncated {
                    Some(t) => format!(" ({t})"),
                    None => String::new(),
                };
                return Err(reader.err(format!(
                    "required channel {} ({}) has no message{why}",
                    spec.topic, spec.schema
                )));
            }
        }
        reader.sizes = reader
            .specimen
            .as_deref()
            .and_then(|b| Specimen::decode(b).ok())
            .map(|s| (s.x.len(), s.bond_i.len()));
        Ok(reader)
    }

    /// Checks channels, schemas and chunk indexes of the summary.
    fn check_summary(&self, summary: &mcap::Summary) -> Result<()> {
        for ch in summary.channels.values() {
            check_channel(&self.path, ch)?;
        }
        for ci in &summary.chunk_indexes {
            let start = ci
                .compressed_data_offset()
                .map_err(|e| self.err(format!("chunk index: {e}")))?;
            let end = start.checked_add(ci.compressed_size);
            if end.is_none_or(|end| end > self.file_len) {
                return Err(self.err(format!(
                    "chunk at offset {} declares {} compressed bytes, beyond the end of the file ({} bytes)",
                    ci.chunk_start_offset, ci.compressed_size, self.file_len
                )));
            }
            if ci.uncompressed_size > MAX_RECORD as u64 {
                return Err(self.err(format!(
                    "chunk at offset {} declares {} uncompressed bytes (limit {MAX_RECORD})",
                    ci.chunk_start_offset, ci.uncompressed_size
                )));
            }
        }
        Ok(())
    }

    /// Files one scanned message.
    fn take(&mut self, m: Seen<'_>) -> Result<()> {
        *self.counts.entry(m.topic.to_string()).or_insert(0) += 1;
        let frame_ref = |data: &[u8]| -> Result<FrameRef> {
            let head = StepOnly::decode(data)
                .map_err(|e| log_err(&self.path, format!("{}: {e}", m.topic)))?;
            Ok(FrameRef {
                step: head.step,
                log_time: m.log_time,
            })
        };
        match m.topic {
            t if t == channels::SPECIMEN.topic && self.specimen.is_none() => {
                self.specimen = Some(m.data.to_vec());
            }
            t if t == channels::STRESS.topic => self.stress.push(m.data.to_vec()),
            t if t == channels::CRACKS.topic => self.cracks.push(m.data.to_vec()),
            t if t == channels::RUN.topic => self.run = Some(m.data.to_vec()),
            t if t == channels::SEGMENT.topic && self.segment.is_none() => {
                self.segment = Some(m.data.to_vec());
            }
            t if t == channels::PARTICLES.topic => {
                let r = frame_ref(m.data)?;
                self.particle_frames.push(r);
            }
            t if t == channels::BONDS.topic => {
                let r = frame_ref(m.data)?;
                self.bond_frames.push(r);
            }
            _ => {}
        }
        Ok(())
    }

    /// Path of the log.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Why the log is incomplete (crash or cut), e.g. "file ends after 812 messages (...)";
    /// `None` for a complete file.
    pub fn truncated(&self) -> Option<&str> {
        self.truncated.as_deref()
    }

    /// Whether frames are loaded through the summary's chunk indexes.
    pub fn is_indexed(&self) -> bool {
        self.summary.is_some()
    }

    /// Messages read per topic (unknown topics included).
    pub fn message_counts(&self) -> &BTreeMap<String, u64> {
        &self.counts
    }

    /// The `/specimen` message, with its per-particle and per-bond arrays checked for equal
    /// lengths.
    pub fn specimen(&self) -> Result<Specimen> {
        let bytes = self
            .specimen
            .as_deref()
            .ok_or_else(|| self.err("no /specimen message"))?;
        let s = Specimen::decode(bytes).map_err(|e| self.err(format!("/specimen: {e}")))?;
        let n = s.x.len();
        let particle = [
            ("y", s.y.len()),
            ("radius", s.radius.len()),
            ("phase", s.phase.len()),
            ("itz_layer", s.itz_layer.len()),
            ("aggregate_id", s.aggregate_id.len()),
        ];
        self.check_lengths("/specimen", "x", n, &particle, false)?;
        let nb = s.bond_i.len();
        let bond = [
            ("bond_j", s.bond_j.len()),
            ("bond_class", s.bond_class.len()),
            ("bond_tensile", s.bond_tensile.len()),
            ("bond_cohesion", s.bond_cohesion.len()),
        ];
        self.check_lengths("/specimen", "bond_i", nb, &bond, false)?;
        if let Some(bad) = s
            .bond_i
            .iter()
            .zip(&s.bond_j)
            .position(|(&i, &j)| i as usize >= n || j as usize >= n)
        {
            return Err(self.err(format!(
                "/specimen: bond {bad} refers to a particle beyond the {n} particles"
            )));
        }
        Ok(s)
    }

    /// Errors unless every `others` length equals `n` (or is 0 when `allow_empty`).
    fn check_lengths(
        &self,
        what: &str,
        first: &str,
        n: usize,
        others: &[(&str, usize)],
        allow_empty: bool,
    ) -> Result<()> {
        for &(name, len) in others {
            if len != n && !(allow_empty && len == 0) {
                return Err(self.err(format!(
                    "{what}: `{name}` has {len} entries but `{first}` has {n}"
                )));
            }
        }
        Ok(())
    }

    /// Every `/stress` sample, in file order.
    pub fn stress(&self) -> Result<Vec<StressSample>> {
        self.stress
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let s = StressSample::decode(b.as_slice())
                    .map_err(|e| self.err(format!("/stress message {k}: {e}")))?;
                let nc = s.cracks_by_class.len();
                if nc != 0 && nc != 7 {
                    return Err(self.err(format!(
                        "/stress message {k}: cracks_by_class has {nc} entries, expected 7"
                    )));
                }
                Ok(s)
            })
            .collect()
    }

    /// Every `/cracks` message, in file order.
    pub fn cracks(&self) -> Result<Vec<Crack>> {
        self.cracks
            .iter()
            .enumerate()
            .map(|(k, b)| {
                Crack::decode(b.as_slice())
                    .map_err(|e| self.err(format!("/cracks message {k}: {e}")))
            })
            .collect()
    }

    /// The `/run` message, if the run got to write one (and it decodes).
    pub fn run_info(&self) -> Option<RunInfo> {
        self.run.as_deref().and_then(|b| RunInfo::decode(b).ok())
    }

    /// The `/segment` marker of a resumed log segment (`None` for a first segment).
    pub fn segment(&self) -> Result<Option<Segment>> {
        self.segment
            .as_deref()
            .map(|b| Segment::decode(b).map_err(|e| self.err(format!("/segment: {e}"))))
            .transpose()
    }

    /// The raw bytes of the `/specimen` message (what a checkpoint's identity hashes).
    pub fn specimen_bytes(&self) -> Option<&[u8]> {
        self.specimen.as_deref()
    }

    /// The `/particles` frames in file order.
    pub fn particle_frame_index(&self) -> Vec<FrameRef> {
        self.particle_frames.clone()
    }

    /// The `/bonds` frames in file order.
    pub fn bond_frame_index(&self) -> Vec<FrameRef> {
        self.bond_frames.clone()
    }

    /// Loads one `/particles` frame. `ux`, `uy`, `rot` must have one entry per specimen
    /// particle; `vx`, `vy` the same or none.
    pub fn particle_frame(&self, r: &FrameRef) -> Result<ParticleFrame> {
        let bytes = self.load(channels::PARTICLES, r)?;
        let f = ParticleFrame::decode(bytes.as_slice())
            .map_err(|e| self.err(format!("/particles step {}: {e}", r.step)))?;
        let n = self.sizes.map_or(f.ux.len(), |s| s.0);
        let what = format!("/particles step {}", r.step);
        self.check_lengths(
            &what,
            "specimen particles",
            n,
            &[("ux", f.ux.len()), ("uy", f.uy.len()), ("rot", f.rot.len())],
            false,
        )?;
        self.check_lengths(
            &what,
            "specimen particles",
            n,
            &[("vx", f.vx.len()), ("vy", f.vy.len())],
            true,
        )?;
        Ok(f)
    }

    /// Loads one `/bonds` frame. `state`, `normal_force`, `shear_force` must have one entry per
    /// specimen bond; `moment` the same or none.
    pub fn bond_frame(&self, r: &FrameRef) -> Result<BondFrame> {
        let bytes = self.load(channels::BONDS, r)?;
        let f = BondFrame::decode(bytes.as_slice())
            .map_err(|e| self.err(format!("/bonds step {}: {e}", r.step)))?;
        let n = self.sizes.map_or(f.state.len(), |s| s.1);
        let what = format!("/bonds step {}", r.step);
        self.check_lengths(
            &what,
            "specimen bonds",
            n,
            &[
                ("state", f.state.len()),
                ("normal_force", f.normal_force.len()),
                ("shear_force", f.shear_force.len()),
            ],
            false,
        )?;
        self.check_lengths(
            &what,
            "specimen bonds",
            n,
            &[("moment", f.moment.len())],
            true,
        )?;
        Ok(f)
    }

    /// The raw bytes of the frame `r` on `spec`'s channel.
    fn load(&self, spec: ChannelSpec, r: &FrameRef) -> Result<Vec<u8>> {
        let mut found = None;
        let mut keep = |topic: &str, log_time: u64, data: &[u8]| -> bool {
            if topic == spec.topic
                && log_time == r.log_time
                && StepOnly::decode(data).is_ok_and(|h| h.step == r.step)
            {
                found = Some(data.to_vec());
                return false;
            }
            true
        };
        match &self.summary {
            Some(summary) => self.load_indexed(summary, spec, r.log_time, &mut keep)?,
            None => {
                let mut on = |m: Seen<'_>| Ok(keep(m.topic, m.log_time, m.data));
                scan(&self.path, &mut on)?;
            }
        }
        found.ok_or_else(|| {
            self.err(format!(
                "{} frame of step {} (log time {} ns) not found",
                spec.topic, r.step, r.log_time
            ))
        })
    }

    /// Feeds the messages of `spec`'s channel at exactly `log_time` to `keep` (until it returns
    /// false), reading only the chunks whose time range contains it.
    fn load_indexed(
        &self,
        summary: &mcap::Summary,
        spec: ChannelSpec,
        log_time: u64,
        keep: &mut dyn FnMut(&str, u64, &[u8]) -> bool,
    ) -> Result<()> {
        let opts = IndexedReaderOptions::new()
            .include_topics([spec.topic])
            .starting_at(log_time)
            .ending_at(log_time)
            .with_record_length_limit(MAX_RECORD);
        let mut reader = IndexedReader::new_with_options(summary, opts)
            .map_err(|e| self.err(format!("indexed read of {}: {e}", spec.topic)))?;
        let mut file = File::open(&self.path).map_err(|e| Error::io(&self.path, e))?;
        let mut buf = Vec::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| self.err(format!("reading {}: {e}", spec.topic)))? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    if offset.saturating_add(length as u64) > self.file_len {
                        return Err(self.err(format!(
                            "chunk data at {offset} (+{length} bytes) is beyond the end of the file"
                        )));
                    }
                    buf.clear();
                    buf.resize(length, 0);
                    file.seek(SeekFrom::Start(offset))
                        .and_then(|_| file.read_exact(&mut buf))
                        .map_err(|e| Error::io(&self.path, e))?;
                    reader
                        .insert_chunk_record_data(offset, &buf)
                        .map_err(|e| self.err(format!("chunk at {offset}: {e}")))?;
                }
                IndexedReadEvent::Message { header, data } => {
                    let topic = summary
                        .channels
                        .get(&header.channel_id)
                        .map(|c| c.topic.as_str())
                        .unwrap_or("");
                    if !keep(topic, header.log_time, data) {
                        return Ok(());
                    }
                }
            }
        }
        Ok(())
    }
}

/// The raw `/specimen` message of the log at `path`, reading only up to it (it is the first
/// message, so this is cheap even for a huge or truncated log).
pub fn first_specimen_bytes(path: &Path) -> Result<Vec<u8>> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut magic = [0u8; 8];
    if file.read_exact(&mut magic).is_err() || magic != *mcap::MAGIC {
        return Err(log_err(
            path,
            "not an MCAP file (no MCAP magic at the start)",
        ));
    }
    let mut found = None;
    let mut on = |m: Seen<'_>| -> Result<bool> {
        if m.topic == channels::SPECIMEN.topic {
            found = Some(m.data.to_vec());
            return Ok(false);
        }
        Ok(true)
    };
    let cut = scan(path, &mut on)?;
    found.ok_or_else(|| {
        log_err(
            path,
            format!(
                "no /specimen message{}",
                cut.map(|e| format!(" (file ends: {e})"))
                    .unwrap_or_default()
            ),
        )
    })
}

fn log_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Log {
        path: path.to_path_buf(),
        message: super::one_line(&message.into()),
    }
}

/// Reads the summary by seek + read; `Ok(None)` when the file has no summary section.
fn read_summary(
    file: &mut File,
    file_len: u64,
) -> std::result::Result<Option<mcap::Summary>, String> {
    let opts = SummaryReaderOptions::default()
        .with_file_size(file_len)
        .with_record_length_limit(MAX_RECORD);
    let mut reader = SummaryReader::new_with_options(opts);
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            SummaryReadEvent::ReadRequest(need) => {
                let need = need.min(file_len as usize);
                let n = file.read(reader.insert(need)).map_err(|e| e.to_string())?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| e.to_string())?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Streams every message of the log at `path` to `on` (stopping when it returns false) and
/// checks each of our channels' schema and encodings. Returns the stream error that ended the
/// scan early, if any (a truncated or corrupt file); channel errors and `on`'s errors are
/// returned as `Err`.
fn scan(path: &Path, on: &mut dyn FnMut(Seen<'_>) -> Result<bool>) -> Result<Option<String>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let opts = LinearReaderOptions::default().with_record_length_limit(MAX_RECORD);
    let reader = mcap::io::MessageReader::new_with_options(BufReader::new(file), opts);
    let mut checked = std::collections::BTreeSet::new();
    for m in reader {
        let m = match m {
            Ok(m) => m,
            Err(e) => return Ok(Some(e.to_string())),
        };
        if checked.insert(m.channel.id) {
            check_channel(path, &m.channel)?;
        }
        let seen = Seen {
            topic: &m.channel.topic,
            log_time: m.log_time,
            data: &m.data,
        };
        if !on(seen)? {
            break;
        }
    }
    Ok(None)
}

/// Checks one of our channels' schema and encodings; unknown topics are accepted.
fn check_channel(path: &Path, ch: &mcap::Channel<'_>) -> Result<()> {
    let Some(spec) = channels::by_topic(&ch.topic) else {
        return Ok(());
    };
    let schema = ch
        .schema
        .as_deref()
        .ok_or_else(|| log_err(path, format!("channel {} has no schema", ch.topic)))?;
    if schema.name != spec.schema
        || schema.encoding != channels::ENCODING
        || ch.message_encoding != channels::ENCODING
    {
        return Err(log_err(
            path,
            format!(
                "channel {}: schema `{}` ({}), message encoding `{}`; expected `{}` (protobuf)",
                ch.topic, schema.name, schema.encoding, ch.message_encoding, spec.schema
            ),
        ));
    }
    Ok(())
}
