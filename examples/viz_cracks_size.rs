//! Size of a log's `/viz/cracks` stream as logged, against the same cracks re-encoded the way
//! the recorder writes them now (every crack so far at each particle frame, the end frame
//! included). Each message goes into a chunk of its own in both copies, as in a run log (the
//! recorder closes a chunk after every large frame, so consecutive `/viz/cracks` messages never
//! share one and zstd cannot fold the repeats).
//!
//! ```text
//! cargo run --release --example viz_cracks_size -- LOG OUT_DIR
//! ```
use itzdem::proto;
use itzdem::record::{LogReader, Recorder, RecorderOptions, channels};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// The raw `/viz/cracks` messages of `log` as (log time, bytes).
fn logged_viz_cracks(log: &Path) -> Res<Vec<(u64, Vec<u8>)>> {
    let reader = mcap::io::MessageReader::new(BufReader::new(File::open(log)?));
    let mut out = Vec::new();
    for m in reader {
        let m = m?;
        if m.channel.topic == channels::VIZ_CRACKS.topic {
            out.push((m.log_time, m.data.into_owned()));
        }
    }
    Ok(out)
}

/// Writes `msgs` to a `/viz/cracks` channel of a new log at `path`, one chunk per message.
fn write_copy(path: &Path, msgs: &[(u64, Vec<u8>)]) -> Res<u64> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(std::io::BufWriter::new(File::create(path)?))?;
    let schema = w.add_schema(
        channels::VIZ_CRACKS.schema,
        channels::ENCODING,
        proto::FOXGLOVE_DESCRIPTOR_SET,
    )?;
    let id = w.add_channel(
        schema,
        channels::VIZ_CRACKS.topic,
        channels::ENCODING,
        &BTreeMap::new(),
    )?;
    for (seq, (t, data)) in msgs.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time: *t,
            publish_time: *t,
        };
        w.write_to_known_channel(&header, data)?;
        w.flush()?;
    }
    w.finish()?;
    Ok(std::fs::metadata(path)?.len())
}

/// Size of a log with the recorder's channels and no message, and of one with the recorder's
/// `/viz/cracks` stream for `cracks` at the given frames (step, time in s).
fn write_recorded(dir: &Path, cracks: &[proto::Crack], frames: &[(u64, f64)]) -> Res<(u64, u64)> {
    let empty = Recorder::create(&dir.join("empty.mcap"), RecorderOptions::default())?.finish()?;
    let mut rec = Recorder::create(&dir.join("recorded.mcap"), RecorderOptions::default())?;
    let mut next = 0;
    for &(step, time) in frames {
        let upto = next + cracks[next..].iter().take_while(|c| c.step <= step).count();
        rec.write_viz_cracks(&cracks[next..upto], time)?;
        rec.flush_to_disk()?;
        next = upto;
    }
    Ok((empty, rec.finish()?))
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, log, out] = args.as_slice() else {
        return Err("usage: viz_cracks_size LOG OUT_DIR".into());
    };
    let (log, out) = (PathBuf::from(log), PathBuf::from(out));
    std::fs::create_dir_all(&out)?;
    let r = LogReader::open(&log)?;
    let cracks = r.cracks()?;
    let idx = r.particle_frame_index();
    let frames: Vec<(u64, f64)> = idx
        .iter()
        .map(|f| (f.step, f.log_time as f64 * 1e-9))
        .collect();
    let logged = logged_viz_cracks(&log)?;
    let copy = write_copy(&out.join("logged.mcap"), &logged)?;
    let empty_copy = write_copy(&out.join("logged-empty.mcap"), &[])?;
    let (empty, recorded) = write_recorded(&out, &cracks, &frames)?;
    let drawn: usize = frames
        .iter()
        .map(|&(s, _)| cracks.iter().filter(|c| c.step <= s).count())
        .sum();
    let total = std::fs::metadata(&log)?.len();
    let (old, new) = (copy - empty_copy, recorded - empty);
    println!(
        "{}: {} bytes, {} cracks, {} particle frames",
        log.display(),
        total,
        cracks.len(),
        frames.len()
    );
    println!(
        "as logged: {} /viz/cracks messages, {old} bytes on disk",
        logged.len()
    );
    println!(
        "recorded now: {} messages, {drawn} crack segments drawn, {new} bytes on disk ({:.1} B per drawn crack)",
        frames.len(),
        new as f64 / drawn.max(1) as f64
    );
    println!(
        "log with the new stream: {} bytes, {:.3} x the logged file",
        total - old + new,
        (total - old + new) as f64 / total as f64
    );
    Ok(())
}
