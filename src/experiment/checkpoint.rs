//! The checkpoint file `DIR/checkpoint.pb.zst`: one `itzdem.Checkpoint` protobuf message
//! (every f64 stored as a protobuf double, so bit-exact), zstd-compressed with the frame's
//! content checksum so a damaged file is refused instead of resumed from. Written atomically:
//! temporary file, fsync, rename, so a kill during the write leaves the previous checkpoint.
//!
//! Protobuf rather than serde: prost and zstd are already dependencies, the schema is
//! documented next to the log's, and packed doubles round-trip exactly.
use crate::config::LoadedPipeline;
use crate::error::{Error, Result};
use crate::proto;
use crate::record::chain;
use crate::record::reader::first_specimen_bytes;
use crate::specimen::{self, Specimen};
use prost::Message;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File name of the checkpoint in a run folder.
pub const FILE_NAME: &str = "checkpoint.pb.zst";
/// Version written in `Checkpoint.version`. 2: the settings split into `[experiment]` and
/// `[solver]` (the stored pipeline and the solver state of format 1 are not resumed).
pub const FORMAT_VERSION: u32 = 2;
/// zstd level 1: float state compresses little, and the write should be quick.
const ZSTD_LEVEL: i32 = 1;

fn err(path: &Path, message: impl Into<String>) -> Error {
    Error::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Size and duration of one checkpoint write.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Written {
    /// Compressed bytes on disk.
    pub bytes: u64,
    /// Encoded (uncompressed) bytes.
    pub raw_bytes: u64,
    /// Wall-clock seconds for encode, compress, write, fsync and rename.
    pub seconds: f64,
}

/// Writes `ck` to `path` atomically (temporary file in the same folder, fsync, rename).
pub fn write(path: &Path, ck: &proto::Checkpoint) -> Result<Written> {
    let t = Instant::now();
    let raw = ck.encode_to_vec();
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let file = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let mut enc = zstd::Encoder::new(file, ZSTD_LEVEL).map_err(|e| Error::io(&tmp, e))?;
    enc.include_checksum(true).map_err(|e| Error::io(&tmp, e))?;
    enc.write_all(&raw).map_err(|e| Error::io(&tmp, e))?;
    let file = enc.finish().map_err(|e| Error::io(&tmp, e))?;
    file.sync_all().map_err(|e| Error::io(&tmp, e))?;
    let bytes = file.metadata().map_err(|e| Error::io(&tmp, e))?.len();
    drop(file);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
    // Make the rename itself durable; not every platform can open a folder, hence best effort.
    if let Some(Ok(d)) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .map(std::fs::File::open)
    {
        let _ = d.sync_all();
    }
    Ok(Written {
        bytes,
        raw_bytes: raw.len() as u64,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// Reads and checks a checkpoint written by [`write`](fn@write): present, undamaged (zstd checksum),
/// an itzdem checkpoint of this format version, with solver and loop state.
pub fn read(path: &Path) -> Result<proto::Checkpoint> {
    let z = match std::fs::read(path) {
        Ok(z) => z,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(err(
                path,
                "no checkpoint: the run finished (its checkpoint is removed then), was stopped \
                 before its first checkpoint, or recording.checkpoint_every_seconds and \
                 checkpoint_every_steps are 0; start it again with `itzdem run`",
            ));
        }
        Err(e) => return Err(Error::io(path, e)),
    };
    let raw = zstd::decode_all(&z[..]).map_err(|e| {
        err(
            path,
            format!("damaged checkpoint (zstd: {e}); delete it and start the run again"),
        )
    })?;
    let ck = proto::Checkpoint::decode(&raw[..]).map_err(|e| {
        err(
            path,
            format!("not an itzdem checkpoint ({e}); delete it and start the run again"),
        )
    })?;
    if ck.version < FORMAT_VERSION {
        return Err(err(
            path,
            format!(
                "checkpoint of an older format (version {}, written by itzdem {}; this build \
                 reads version {FORMAT_VERSION}): the checkpoint format changed, so the run \
                 cannot be resumed; start the run again with `itzdem run`",
                ck.version, ck.itzdem_version
            ),
        ));
    }
    if ck.version != FORMAT_VERSION {
        return Err(err(
            path,
            format!(
                "checkpoint format {} written by itzdem {}; this build reads format \
                 {FORMAT_VERSION}: resume with that version or start the run again",
                ck.version, ck.itzdem_version
            ),
        ));
    }
    if ck.engine.is_none() || ck.run.is_none() {
        return Err(err(path, "checkpoint without solver or loop state"));
    }
    Ok(ck)
}

/// Removes the checkpoint at `path` if there is one.
pub fn remove(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
        _ => Ok(()),
    }
}

/// Everything a resumed run needs, checked against the run folder.
#[derive(Debug)]
pub struct Resume {
    pub checkpoint: proto::Checkpoint,
    pub specimen: Specimen,
    /// The pipeline stored in the checkpoint, with its seed.
    pub pipeline: LoadedPipeline,
    /// Index of the new segment, and its path.
    pub segment: u32,
    pub segment_path: PathBuf,
    /// Every segment of the run after the resume (the new one last), for the analysis.
    pub chain: Vec<PathBuf>,
}

/// Prepares `itzdem run --resume DIR`: reads `DIR/checkpoint.pb.zst`, takes the specimen
/// from `DIR/run.mcap` and refuses the checkpoint unless it belongs to that run (identity of
/// specimen, pipeline text and seed). The new segment is `run.K.mcap` with K one more than the
/// highest present.
pub fn prepare_resume(dir: &Path) -> Result<Resume> {
    if !dir.is_dir() {
        return Err(err(
            dir,
            "not a run folder (give the --out folder of the run)",
        ));
    }
    let ck_path = dir.join(FILE_NAME);
    let checkpoint = read(&ck_path)?;
    let first = chain::segment_path(dir, 0);
    let bytes = first_specimen_bytes(&first)?;
    let id = chain::identity(&bytes);
    if id != checkpoint.identity {
        return Err(err(
            &ck_path,
            format!(
                "belongs to another run than {} (identity {:016x}, the log's {id:016x}); a \
                 checkpoint only resumes the run it was written by",
                first.display(),
                checkpoint.identity
            ),
        ));
    }
    let msg = proto::Specimen::decode(&bytes[..]).map_err(|e| Error::Log {
        path: first.clone(),
        message: format!("/specimen: {e}"),
    })?;
    let specimen = specimen::io::from_proto(&msg)?;
    let mut pipeline = LoadedPipeline::from_stored_text(
        &checkpoint.pipeline_toml,
        &format!("{} (stored pipeline)", ck_path.display()),
    )?;
    pipeline.pipeline.seed = checkpoint.seed;
    let mut segments = chain::segment_paths(dir)?;
    let last = segments
        .last()
        .and_then(|p| p.file_name()?.to_str().and_then(chain::segment_index))
        .unwrap_or(0);
    let segment = last + 1;
    let segment_path = chain::segment_path(dir, segment);
    segments.push(segment_path.clone());
    Ok(Resume {
        checkpoint,
        specimen,
        pipeline,
        segment,
        segment_path,
        chain: segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("itzdem-ck-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn sample() -> proto::Checkpoint {
        proto::Checkpoint {
            version: FORMAT_VERSION,
            identity: 42,
            engine: Some(proto::EngineState {
                // Values whose bits a lossy path would change.
                x: vec![0.1, -0.0, f64::MIN_POSITIVE / 3.0, 1.0 + f64::EPSILON],
                ..Default::default()
            }),
            run: Some(proto::LoopState::default()),
            ..Default::default()
        }
    }

    #[test]
    fn write_read_round_trip_is_bit_exact_and_leaves_no_temporary() {
        let d = tmp("rt");
        let p = d.join(FILE_NAME);
        let ck = sample();
        let w = write(&p, &ck).unwrap();
        assert!(w.bytes > 0 && w.raw_bytes > 0);
        let back = read(&p).unwrap();
        let bits = |c: &proto::Checkpoint| -> Vec<u64> {
            c.engine
                .as_ref()
                .unwrap()
                .x
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&back), bits(&ck));
        assert_eq!(back, ck);
        let names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn missing_damaged_and_foreign_files_are_refused_with_a_reason() {
        let d = tmp("bad");
        let p = d.join(FILE_NAME);
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("no checkpoint") && e.contains(FILE_NAME), "{e}");
        write(&p, &sample()).unwrap();
        let mut z = std::fs::read(&p).unwrap();
        let mid = z.len() / 2;
        z[mid] ^= 0x55;
        std::fs::write(&p, &z).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("damaged") || e.contains("not an itzdem"), "{e}");
        std::fs::write(&p, zstd::encode_all(&b"\xff\xff\xff"[..], 1).unwrap()).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("not an itzdem checkpoint"), "{e}");
        let mut old = sample();
        old.version = 99;
        write(&p, &old).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("format 99"), "{e}");
    }
}
