//! A run log in several segments: `run.mcap`, then one `run.K.mcap` per `itzdem run --resume`.
//!
//! A resumed segment starts with `/segment` (after `/specimen`), naming the checkpoint step it
//! continues from and the identity of the run. An earlier segment may hold messages past that
//! step (written between the checkpoint and the kill) or end without a summary (SIGKILL), and
//! an interrupted one ends with an extra frame of its last state. [`LogChain`] reads the
//! segments in order and drops from each one every message of a step at or after the point
//! where a later segment takes over, so the chain reads like one uninterrupted log.
use super::reader::LogReader;
use crate::proto::{BondFrame, Crack, ParticleFrame, RunInfo, Specimen, StressSample};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

pub use super::reader::FrameRef;

/// File name of the first segment in a run folder.
pub const FIRST_SEGMENT: &str = "run.mcap";

/// Path of segment `index` in `dir`: `run.mcap` for 0, `run.K.mcap` after.
pub fn segment_path(dir: &Path, index: u32) -> PathBuf {
    if index == 0 {
        dir.join(FIRST_SEGMENT)
    } else {
        dir.join(format!("run.{index}.mcap"))
    }
}

/// The segment index of a file name (`run.mcap` 0, `run.K.mcap` K), `None` for other names.
pub fn segment_index(file_name: &str) -> Option<u32> {
    if file_name == FIRST_SEGMENT {
        return Some(0);
    }
    let k = file_name.strip_prefix("run.")?.strip_suffix(".mcap")?;
    if k.is_empty() || !k.bytes().all(|b| b.is_ascii_digit()) || k.starts_with('0') {
        return None;
    }
    k.parse().ok()
}

/// Segment files of the run in `dir` (`run.mcap` first, then `run.K.mcap` by K).
pub fn segment_paths(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut found: Vec<(u32, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        if let Some(k) = entry.file_name().to_str().and_then(segment_index) {
            found.push((k, entry.path()));
        }
    }
    found.sort();
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// FNV-1a 64 of the encoded `/specimen` message (specimen, pipeline text and seed): the
/// identity that ties checkpoints and segments to their run. Guards against mix-ups, not
/// against forgery.
pub fn identity(specimen_message: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in specimen_message {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Where a later segment takes over: keep steps up to `step`, and at `step` itself only the
/// first `frames_at` `/particles` frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Cut {
    step: u64,
    frames_at: u32,
}

/// An opened chain of log segments.
#[derive(Debug)]
pub struct LogChain {
    segments: Vec<LogReader>,
    cuts: Vec<Option<Cut>>,
}

impl LogChain {
    /// Opens the segments in the given order (a single log is a chain of one). Every segment
    /// after the first must be a resumed segment of the first one's run, in increasing index.
    pub fn open(paths: &[PathBuf]) -> Result<LogChain> {
        if paths.is_empty() {
            return Err(Error::Other("no run log given".into()));
        }
        let mut segments = Vec::with_capacity(paths.len());
        for p in paths {
            segments.push(LogReader::open(p)?);
        }
        let first: &LogReader = &segments[0];
        let id = identity(first.specimen_bytes().unwrap_or_default());
        let mut last_index = first.segment()?.map_or(0, |s| s.index);
        let mut takes_over = Vec::with_capacity(segments.len());
        for r in &segments[1..] {
            let Some(s) = r.segment()? else {
                return Err(Error::Log {
                    path: r.path().to_path_buf(),
                    message: format!(
                        "not a resumed segment (no /segment message), cannot follow {}",
                        first.path().display()
                    ),
                });
            };
            if s.identity != id {
                return Err(Error::Log {
                    path: r.path().to_path_buf(),
                    message: format!(
                        "belongs to another run than {} (identity {:016x}, expected {id:016x})",
                        first.path().display(),
                        s.identity
                    ),
                });
            }
            if s.index <= last_index {
                return Err(Error::Log {
                    path: r.path().to_path_buf(),
                    message: format!(
                        "segment {} given after segment {last_index}: list the segments in order",
                        s.index
                    ),
                });
            }
            last_index = s.index;
            takes_over.push(Cut {
                step: s.checkpoint_step,
                frames_at: s.particle_frames_at_checkpoint,
            });
        }
        // Segment k is cut where the earliest later segment takes over (a resume from an
        // older checkpoint supersedes the segments in between entirely).
        let mut cuts = vec![None; segments.len()];
        let mut earliest: Option<Cut> = None;
        for k in (0..segments.len()).rev() {
            cuts[k] = earliest;
            if k > 0 {
                let c = takes_over[k - 1];
                if earliest.is_none_or(|e| c.step < e.step) {
                    earliest = Some(c);
                }
            }
        }
        Ok(LogChain { segments, cuts })
    }

    /// Opens every segment of the run in `dir` (see [`segment_paths`]).
    pub fn open_dir(dir: &Path) -> Result<LogChain> {
        let paths = segment_paths(dir)?;
        if paths.is_empty() {
            return Err(Error::Log {
                path: dir.to_path_buf(),
                message: "no run log (run.mcap) in this folder".into(),
            });
        }
        Self::open(&paths)
    }

    /// The segments, in chain order.
    pub fn segments(&self) -> &[LogReader] {
        &self.segments
    }

    fn keeps(&self, k: usize, step: u64) -> bool {
        self.cuts[k].is_none_or(|c| step <= c.step)
    }

    /// The `/specimen` message of the first segment.
    pub fn specimen(&self) -> Result<Specimen> {
        self.segments[0].specimen()
    }

    /// Every `/stress` sample of the run, each step once, in step order.
    pub fn stress(&self) -> Result<Vec<StressSample>> {
        let mut out = Vec::new();
        for (k, r) in self.segments.iter().enumerate() {
            out.extend(r.stress()?.into_iter().filter(|s| self.keeps(k, s.step)));
        }
        Ok(out)
    }

    /// Every `/cracks` message of the run, each once, in order.
    pub fn cracks(&self) -> Result<Vec<Crack>> {
        let mut out = Vec::new();
        for (k, r) in self.segments.iter().enumerate() {
            out.extend(r.cracks()?.into_iter().filter(|c| self.keeps(k, c.step)));
        }
        Ok(out)
    }

    /// The `/run` message of the last segment (the run's end), if it got to write one.
    pub fn run_info(&self) -> Option<RunInfo> {
        self.segments.last().and_then(LogReader::run_info)
    }

    /// Why the last segment is incomplete; earlier segments are continued by later ones.
    pub fn truncated(&self) -> Option<&str> {
        self.segments.last().and_then(LogReader::truncated)
    }

    /// The `/particles` frames of the run as (segment, frame), in step order.
    pub fn particle_frame_index(&self) -> Vec<(usize, FrameRef)> {
        let mut out = Vec::new();
        for (k, r) in self.segments.iter().enumerate() {
            let mut at_cut = 0u32;
            for f in r.particle_frame_index() {
                let keep = match self.cuts[k] {
                    None => true,
                    Some(c) if f.step < c.step => true,
                    Some(c) if f.step == c.step => {
                        at_cut += 1;
                        at_cut <= c.frames_at
                    }
                    Some(_) => false,
                };
                if keep {
                    out.push((k, f));
                }
            }
        }
        out
    }

    /// The `/bonds` frames of the run as (segment, frame), in step order.
    pub fn bond_frame_index(&self) -> Vec<(usize, FrameRef)> {
        let mut out = Vec::new();
        for (k, r) in self.segments.iter().enumerate() {
            out.extend(
                r.bond_frame_index()
                    .into_iter()
                    .filter(|f| self.keeps(k, f.step))
                    .map(|f| (k, f)),
            );
        }
        out
    }

    /// Loads `/bonds` frame `r` of segment `segment`.
    pub fn bond_frame(&self, segment: usize, r: &FrameRef) -> Result<BondFrame> {
        self.reader(segment)?.bond_frame(r)
    }

    fn reader(&self, segment: usize) -> Result<&LogReader> {
        self.segments
            .get(segment)
            .ok_or_else(|| Error::Other(format!("no log segment {segment}")))
    }

    /// Loads frame `r` of segment `segment`.
    pub fn particle_frame(&self, segment: usize, r: &FrameRef) -> Result<ParticleFrame> {
        self.reader(segment)?.particle_frame(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_names_round_trip() {
        let d = Path::new("d");
        for k in [0u32, 1, 2, 17] {
            let p = segment_path(d, k);
            let name = p.file_name().unwrap().to_str().unwrap();
            assert_eq!(segment_index(name), Some(k), "{name}");
        }
        for other in [
            "run.x.mcap",
            "run..mcap",
            "run.01.mcap",
            "run.1.mcap.tmp",
            "a.mcap",
        ] {
            assert_eq!(segment_index(other), None, "{other}");
        }
    }

    /// Writes a segment with /stress and /cracks at `steps` and a frame at each step in
    /// `frames` (repeats allowed), after /segment when `seg` is given.
    fn segment(
        path: &Path,
        spec: &crate::proto::Specimen,
        seg: Option<crate::proto::Segment>,
        steps: std::ops::RangeInclusive<u64>,
        frames: &[u64],
    ) {
        use crate::proto;
        let opts = crate::record::RecorderOptions {
            viz: false,
            ..Default::default()
        };
        let mut rec = crate::record::Recorder::create(path, opts).unwrap();
        rec.write_specimen(spec).unwrap();
        if let Some(s) = seg {
            rec.write_segment(&s).unwrap();
        }
        for step in steps {
            let time = step as f64 * 1e-6;
            rec.write_stress(&proto::StressSample {
                step,
                time,
                ..Default::default()
            })
            .unwrap();
            rec.write_crack(&proto::Crack {
                step,
                time,
                ..Default::default()
            })
            .unwrap();
            for _ in frames.iter().filter(|&&f| f == step) {
                let frame = proto::ParticleFrame {
                    step,
                    time,
                    ux: vec![0.0],
                    uy: vec![0.0],
                    rot: vec![0.0],
                    ..Default::default()
                };
                rec.write_particles(&frame, time).unwrap();
            }
        }
        rec.finish().unwrap();
    }

    #[test]
    fn chain_keeps_each_step_once_and_drops_superseded_segments() {
        use prost::Message;
        let dir = std::env::temp_dir().join(format!("itzdem-chain-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let spec = crate::proto::Specimen {
            version: 1,
            x: vec![0.0],
            y: vec![0.0],
            radius: vec![1.0],
            phase: vec![0],
            itz_layer: vec![4],
            aggregate_id: vec![-1],
            ..Default::default()
        };
        let id = identity(&spec.encode_to_vec());
        let marker = |index, checkpoint_step, frames_at| crate::proto::Segment {
            index,
            checkpoint_step,
            particle_frames_at_checkpoint: frames_at,
            identity: id,
        };
        // Segment 0 ran to step 10 (interrupted at 10: an extra end frame there); segment 1
        // resumed from the checkpoint at 6 and got to 9; segment 2 resumed from an older
        // checkpoint, at 4 (the one at 6 lost), so it supersedes all of segment 1.
        segment(
            &segment_path(&dir, 0),
            &spec,
            None,
            1..=10,
            &[2, 4, 6, 8, 10, 10],
        );
        segment(
            &segment_path(&dir, 1),
            &spec,
            Some(marker(1, 6, 0)),
            7..=9,
            &[8],
        );
        segment(
            &segment_path(&dir, 2),
            &spec,
            Some(marker(2, 4, 1)),
            5..=12,
            &[6, 8, 10, 12],
        );
        let chain = LogChain::open_dir(&dir).unwrap();
        let steps: Vec<u64> = chain.stress().unwrap().iter().map(|s| s.step).collect();
        assert_eq!(steps, (1..=12).collect::<Vec<_>>());
        let cracks: Vec<u64> = chain.cracks().unwrap().iter().map(|c| c.step).collect();
        assert_eq!(cracks, steps);
        let frames: Vec<(usize, u64)> = chain
            .particle_frame_index()
            .iter()
            .map(|(k, f)| (*k, f.step))
            .collect();
        assert_eq!(frames, [(0, 2), (0, 4), (2, 6), (2, 8), (2, 10), (2, 12)]);
        let (k, f) = chain.particle_frame_index()[2];
        assert_eq!(chain.particle_frame(k, &f).unwrap().step, 6);

        // Out of order, or a segment of another run, is refused.
        let e = LogChain::open(&[
            segment_path(&dir, 0),
            segment_path(&dir, 2),
            segment_path(&dir, 1),
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("segment 1 given after segment 2"), "{e}");
        segment(
            &dir.join("other.mcap"),
            &spec,
            Some(crate::proto::Segment {
                identity: id ^ 1,
                ..marker(3, 4, 0)
            }),
            5..=6,
            &[],
        );
        let e = LogChain::open(&[segment_path(&dir, 0), dir.join("other.mcap")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("another run"), "{e}");
        let e = LogChain::open(&[segment_path(&dir, 0), segment_path(&dir, 0)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a resumed segment"), "{e}");
    }

    #[test]
    fn identity_is_fnv1a() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(identity(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(identity(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(identity(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
