//! Recorder -> LogReader: round trip, truncated and corrupted logs.
mod common;

use common::write_synthetic;
use itzdem::Error;
use itzdem::proto::{ParticleFrame, StressSample};
use itzdem::record::reader::LogReader;
use itzdem::record::{Recorder, RecorderOptions};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("itzdem-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// What `analyze` prints for a log it cannot use: one line that starts with the file.
#[track_caller]
fn assert_one_line_naming(e: &Error, path: &std::path::Path, round: usize) {
    let msg = e.to_string();
    assert!(
        msg.starts_with(&path.display().to_string()) && !msg.contains('\n') && msg.len() < 1000,
        "round {round}: not one line naming {}: {msg:?} ({e:?})",
        path.display()
    );
}

#[test]
fn round_trip_every_channel() {
    let path = tmp("round.mcap");
    let w = write_synthetic(&path, 300, 100, RecorderOptions::default());
    assert_eq!(std::fs::metadata(&path).unwrap().len(), w.bytes);
    let r = LogReader::open(&path).unwrap();
    assert!(r.is_indexed());
    assert_eq!(r.truncated(), None);
    let counts = r.message_counts();
    assert_eq!(counts["/specimen"], 1);
    assert_eq!(counts["/stress"], 100);
    assert_eq!(counts["/cracks"], 33);
    assert_eq!(counts["/particles"], 10);
    assert_eq!(counts["/bonds"], 5);
    assert_eq!(counts["/viz/particles"], 10);
    assert_eq!(counts["/viz/cracks"] as usize, w.viz_crack_messages);
    assert_eq!(counts["/run"], 1);

    assert_eq!(r.specimen().unwrap(), w.specimen);
    assert_eq!(r.stress().unwrap(), w.stress);
    assert_eq!(r.cracks().unwrap(), w.cracks);
    assert_eq!(r.run_info(), Some(w.run.clone()));

    let idx = r.particle_frame_index();
    assert_eq!(idx.len(), w.particles.len());
    // Log times are non-decreasing and follow round(t * 1e9).
    for (fr, f) in idx.iter().zip(&w.particles) {
        assert_eq!(fr.step, f.step);
        assert_eq!(fr.log_time, (f.time * 1e9).round() as u64);
    }
    assert!(idx.windows(2).all(|p| p[0].log_time <= p[1].log_time));
    // Read in reverse so the indexed path cannot rely on file order.
    for (fr, f) in idx.iter().zip(&w.particles).rev() {
        assert_eq!(&r.particle_frame(fr).unwrap(), f);
    }
    let bidx = r.bond_frame_index();
    assert_eq!(bidx.len(), w.bonds.len());
    for (fr, f) in bidx.iter().zip(&w.bonds) {
        assert_eq!(&r.bond_frame(fr).unwrap(), f);
    }
}

/// Every `/viz/cracks` message is one entity with every crack logged up to its frame, so a
/// viewer that rebuilds the scene after a seek from the latest message shows them all.
#[test]
fn viz_cracks_carry_every_crack_so_far() {
    let path = tmp("vizcracks.mcap");
    let w = write_synthetic(&path, 200, 95, RecorderOptions::default());
    let msgs = common::viz_crack_messages(&path);
    assert_eq!(msgs.len(), w.viz_crack_messages);
    assert_eq!(msgs.len(), w.particles.len());
    for ((t, u), (&so_far, frame)) in msgs
        .iter()
        .zip(w.viz_cracks_so_far.iter().zip(&w.particles))
    {
        assert_eq!(*t, (frame.time * 1e9).round() as u64);
        let logged = &w.cracks[..so_far];
        let tensile = logged.iter().filter(|c| c.mode == 1).count();
        assert_eq!(
            common::viz_crack_segments(u),
            (tensile, so_far - tensile),
            "frame at step {}",
            frame.step
        );
        assert!(logged.iter().all(|c| c.step <= frame.step));
    }
    // The first crack's segment is centred on it, along the contact plane.
    let c = &w.cracks[0];
    let last = &msgs.last().unwrap().1.entities[0];
    let line = last
        .lines
        .iter()
        .find(|l| (l.color.as_ref().unwrap().r > 0.5) == (c.mode == 1));
    let p = &line.unwrap().points;
    assert!(((p[0].x + p[1].x) / 2.0 - c.x).abs() < 1e-12);
    assert!(((p[0].y + p[1].y) / 2.0 - c.y).abs() < 1e-12);
    let len = (p[1].x - p[0].x).hypot(p[1].y - p[0].y);
    assert!((len - c.width).abs() < 1e-12);
}

#[test]
fn viz_can_be_switched_off() {
    let path = tmp("noviz.mcap");
    let opts = RecorderOptions {
        viz: false,
        ..RecorderOptions::default()
    };
    write_synthetic(&path, 50, 40, opts);
    let r = LogReader::open(&path).unwrap();
    assert!(!r.message_counts().contains_key("/viz/particles"));
    assert!(!r.message_counts().contains_key("/viz/cracks"));
    assert_eq!(r.message_counts()["/particles"], 4);
}

#[test]
fn truncated_log_reads_up_to_where_it_ends() {
    let path = tmp("full.mcap");
    let w = write_synthetic(&path, 2000, 100, RecorderOptions::default());
    let bytes = std::fs::read(&path).unwrap();
    let cut = tmp("half.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let r = LogReader::open(&cut).unwrap();
    assert!(!r.is_indexed());
    let why = r.truncated().expect("must report truncation");
    assert!(why.starts_with("file ends after "), "{why}");
    assert!(r.run_info().is_none());
    let stress = r.stress().unwrap();
    assert!(!stress.is_empty() && stress.len() < w.stress.len());
    assert_eq!(stress[..], w.stress[..stress.len()]);
    let idx = r.particle_frame_index();
    assert!(
        !idx.is_empty() && idx.len() < w.particles.len(),
        "{}",
        idx.len()
    );
    for (fr, f) in idx.iter().zip(&w.particles) {
        assert_eq!(&r.particle_frame(fr).unwrap(), f);
    }
    let cracks = r.cracks().unwrap();
    assert_eq!(cracks[..], w.cracks[..cracks.len()]);
}

#[test]
fn non_mcap_inputs_are_errors() {
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", vec![]),
        ("short", b"\x89MCAP0".to_vec()),
        ("json", b"{\"not\": \"mcap\"}\n".to_vec()),
        ("magic-then-garbage", {
            let mut v = b"\x89MCAP0\r\n".to_vec();
            v.extend((0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
            v
        }),
        (
            "random",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(40503) >> 7) as u8)
                .collect(),
        ),
    ];
    for (name, bytes) in cases {
        let p = tmp(&format!("bad-{name}.mcap"));
        std::fs::write(&p, &bytes).unwrap();
        match LogReader::open(&p) {
            Err(Error::Log { path, .. }) => assert_eq!(path, p, "{name}"),
            other => panic!("{name}: expected Error::Log, got {other:?}"),
        }
    }
    assert!(matches!(
        LogReader::open(&tmp("does-not-exist.mcap")),
        Err(Error::Io { .. })
    ));
}

#[test]
fn missing_required_channel_is_named() {
    let path = tmp("nostress.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    rec.write_specimen(&itzdem::proto::Specimen::default())
        .unwrap();
    rec.finish().unwrap();
    let e = LogReader::open(&path).unwrap_err().to_string();
    assert!(e.contains("/stress"), "{e}");
}

#[test]
fn wrong_schema_or_encoding_is_rejected() {
    use std::collections::BTreeMap;
    for (schema, enc) in [
        ("itzdem.Crack", "protobuf"),
        ("itzdem.StressSample", "json"),
    ] {
        let path = tmp(&format!("wrong-{schema}-{enc}.mcap"));
        let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let sid = w
            .add_schema(schema, enc, itzdem::proto::DESCRIPTOR_SET)
            .unwrap();
        let cid = w
            .add_channel(sid, "/stress", enc, &BTreeMap::new())
            .unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        };
        use prost::Message;
        let data = StressSample::default().encode_to_vec();
        w.write_to_known_channel(&header, &data).unwrap();
        w.finish().unwrap();
        drop(w);
        let e = LogReader::open(&path).unwrap_err().to_string();
        assert!(e.contains("/stress") && e.contains(schema), "{e}");
    }
}

#[test]
fn inconsistent_packed_arrays_are_rejected() {
    let path = tmp("ragged.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let specimen = itzdem::proto::Specimen {
        x: vec![0.0; 4],
        y: vec![0.0; 4],
        radius: vec![1.0; 4],
        phase: vec![0; 4],
        itz_layer: vec![4; 4],
        aggregate_id: vec![-1; 4],
        ..Default::default()
    };
    rec.write_specimen(&specimen).unwrap();
    rec.write_stress(&StressSample::default()).unwrap();
    let frame = ParticleFrame {
        step: 5,
        ux: vec![0.0; 4],
        uy: vec![0.0; 3],
        rot: vec![0.0; 4],
        ..Default::default()
    };
    rec.write_particles(&frame, 1e-3).unwrap();
    rec.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let fr = r.particle_frame_index()[0];
    let e = r.particle_frame(&fr).unwrap_err().to_string();
    assert!(e.contains("uy") && e.contains("3 entries"), "{e}");

    let path = tmp("ragged-specimen.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let bad = itzdem::proto::Specimen {
        radius: vec![1.0; 3],
        ..specimen
    };
    rec.write_specimen(&bad).unwrap();
    rec.write_stress(&StressSample::default()).unwrap();
    rec.finish().unwrap();
    let e = LogReader::open(&path)
        .unwrap()
        .specimen()
        .unwrap_err()
        .to_string();
    assert!(e.contains("radius"), "{e}");
}

#[test]
fn create_fails_early_naming_the_path() {
    let path = tmp("no-such-dir").join("sub").join("run.mcap");
    let e = Recorder::create(&path, RecorderOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no-such-dir"), "{e}");
}

/// Absurd declared sizes: a chunk index claiming more bytes than the file holds.
#[test]
fn absurd_chunk_size_is_an_error() {
    let path = tmp("absurd-src.mcap");
    write_synthetic(&path, 50, 30, RecorderOptions::default());
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let ci = &summary.chunk_indexes[0];
    // Chunk Index record layout: opcode, length, message_start_time, message_end_time,
    // chunk_start_offset, ... Find it in the summary by its chunk_start_offset field.
    let needle = ci.chunk_start_offset.to_le_bytes();
    let footer = mcap::read::footer(&bytes).unwrap();
    let start = footer.summary_start as usize;
    let pos = (start..bytes.len() - 8)
        .find(|&p| bytes[p] == 0x08 && bytes[p + 9 + 16..p + 9 + 24] == needle)
        .expect("chunk index record");
    // Layout after chunk_start_offset (+16): chunk_length u64 (+24), message index offsets map
    // (u32 byte length at +32), message_index_length u64, compression string (u32 length),
    // compressed_size u64, uncompressed_size u64.
    let mut bad = bytes.clone();
    let map_len = u32::from_le_bytes(bad[pos + 9 + 32..pos + 9 + 36].try_into().unwrap()) as usize;
    let after_map = pos + 9 + 36 + map_len + 8;
    let comp_len = u32::from_le_bytes(bad[after_map..after_map + 4].try_into().unwrap()) as usize;
    assert_eq!(&bad[after_map + 4..after_map + 4 + comp_len], b"zstd");
    let csize = after_map + 4 + comp_len;
    bad[csize..csize + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    // Zero the footer's summary CRC (0 = not present) so the edit is not caught by the CRC.
    let n = bad.len();
    bad[n - 12..n - 8].copy_from_slice(&[0; 4]);
    let p = tmp("absurd.mcap");
    std::fs::write(&p, &bad).unwrap();
    let e = LogReader::open(&p).unwrap_err().to_string();
    assert!(e.contains("beyond the end of the file"), "{e}");

    // Same chunk, sane compressed size but 2 GiB declared uncompressed.
    let mut bad = bytes.clone();
    bad[csize + 8..csize + 16].copy_from_slice(&(1u64 << 31).to_le_bytes());
    bad[n - 12..n - 8].copy_from_slice(&[0; 4]);
    std::fs::write(&p, &bad).unwrap();
    let e = LogReader::open(&p).unwrap_err().to_string();
    assert!(e.contains("uncompressed bytes (limit"), "{e}");
}

/// A few hundred deterministic mutations (byte flips, overwrites, truncations) of a small log:
/// the reader must answer each with a value or an error, never a panic or a hang.
#[test]
fn mutated_logs_never_panic() {
    let path = tmp("fuzz-src.mcap");
    write_synthetic(&path, 40, 40, RecorderOptions::default());
    let good = std::fs::read(&path).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
    let p = tmp("fuzz.mcap");
    let (mut opened, mut failed) = (0, 0);
    // Half the rounds mutate a cut copy, which exercises the streaming (no summary) path.
    let cut = good[..good.len() * 3 / 5].to_vec();
    for round in 0..400 {
        let mut b = if round % 2 == 0 {
            good.clone()
        } else {
            cut.clone()
        };
        match (round / 2) % 4 {
            0 => {
                for _ in 0..rng.random_range(1..4) {
                    let i = rng.random_range(0..b.len());
                    b[i] ^= 1 << rng.random_range(0..8);
                }
            }
            1 => {
                let i = rng.random_range(0..b.len());
                b[i] = rng.random();
            }
            2 => b.truncate(rng.random_range(0..b.len())),
            _ => {
                let i = rng.random_range(0..b.len().saturating_sub(8));
                b[i..i + 8].copy_from_slice(&rng.random::<u64>().to_le_bytes());
            }
        }
        std::fs::write(&p, &b).unwrap();
        match LogReader::open(&p) {
            Ok(r) => {
                opened += 1;
                let _ = r.specimen();
                let _ = r.stress();
                let _ = r.cracks();
                let _ = r.run_info();
                for fr in r.particle_frame_index() {
                    let _ = r.particle_frame(&fr);
                }
                for fr in r.bond_frame_index() {
                    let _ = r.bond_frame(&fr);
                }
            }
            Err(e) => {
                assert_one_line_naming(&e, &p, round);
                failed += 1;
            }
        }
    }
    // Both outcomes must occur, or the mutations are not exercising anything.
    assert!(opened > 0 && failed > 0, "opened {opened}, failed {failed}");
}

/// A crash (no `finish`, no `Drop`): every frame flushed before it is still readable.
#[test]
fn crashed_writer_leaves_flushed_frames_readable() {
    let path = tmp("crash.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let specimen = itzdem::proto::Specimen {
        x: vec![0.0; 8],
        y: vec![0.0; 8],
        radius: vec![1.0; 8],
        phase: vec![0; 8],
        itz_layer: vec![4; 8],
        aggregate_id: vec![-1; 8],
        ..Default::default()
    };
    rec.write_specimen(&specimen).unwrap();
    let mut frames = Vec::new();
    for k in 1..=3u64 {
        rec.write_stress(&StressSample {
            step: k,
            time: k as f64 * 1e-6,
            ..Default::default()
        })
        .unwrap();
        let f = ParticleFrame {
            step: k,
            time: k as f64 * 1e-6,
            ux: vec![k as f32; 8],
            uy: vec![0.5; 8],
            rot: vec![0.0; 8],
            ..Default::default()
        };
        rec.write_particles(&f, f.time).unwrap();
        frames.push(f);
    }
    // Written after the last flush: may be lost, must not break what came before.
    rec.write_stress(&StressSample {
        step: 4,
        ..Default::default()
    })
    .unwrap();
    std::mem::forget(rec);
    let r = LogReader::open(&path).unwrap();
    assert!(r.truncated().is_some());
    let idx = r.particle_frame_index();
    assert_eq!(idx.len(), 3);
    for (fr, f) in idx.iter().zip(&frames) {
        assert_eq!(&r.particle_frame(fr).unwrap(), f);
    }
    assert!(r.stress().unwrap().len() >= 3);
}

/// The bounded fuzz pass over the real sample log (`data-samples/golden/tiny/run.mcap`, a finished
/// run): 300 mutated copies (bit flips, random bytes, zeroed and duplicated spans, cuts) go
/// through the whole `analyze` path (reader, curve, stages, patterns, report, figures). Each
/// must end in a report or an error, never a panic, within a few seconds.
#[test]
fn mutated_sample_logs_analyse_or_fail_cleanly() {
    let good = std::fs::read("data-samples/golden/tiny/run.mcap").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    let p = tmp("sample-fuzz.mcap");
    let out = tmp("sample-fuzz-out");
    let (mut reports, mut errors) = (0, 0);
    for round in 0..300 {
        let mut b = good.clone();
        let n = b.len();
        match round % 5 {
            0 => {
                for _ in 0..rng.random_range(1..8) {
                    let i = rng.random_range(0..n);
                    b[i] ^= 1 << rng.random_range(0..8);
                }
            }
            1 => {
                let i = rng.random_range(0..n - 64);
                for v in &mut b[i..i + 64] {
                    *v = rng.random();
                }
            }
            2 => {
                let i = rng.random_range(0..n - 4096);
                b[i..i + 4096].fill(0);
            }
            3 => {
                let i = rng.random_range(0..n / 2);
                let len = rng.random_range(1..4096);
                let span = b[i..i + len].to_vec();
                let at = rng.random_range(0..n - len);
                b[at..at + len].copy_from_slice(&span);
            }
            _ => b.truncate(rng.random_range(0..n)),
        }
        std::fs::write(&p, &b).unwrap();
        let t = std::time::Instant::now();
        match itzdem::analysis::analyze_log(&p, None, &out) {
            Ok(_) => reports += 1,
            Err(e) => {
                assert_one_line_naming(&e, &p, round);
                errors += 1;
            }
        }
        assert!(
            t.elapsed().as_secs() < 20,
            "round {round} took {:?}",
            t.elapsed()
        );
    }
    assert!(
        reports > 10 && errors > 10,
        "both outcomes must occur: {reports} reports, {errors} errors"
    );
}

/// Logs `analyze` cannot use: garbage, cut, a foreign MCAP file (valid MCAP, other
/// channels), an itzdem log without stress samples, a folder without a log, and a chain
/// whose second segment is garbage. Each is one error line naming the file, from the
/// library and from the `analyze` binary (`analyze: error: <file>: ...`, exit 1).
#[test]
fn analyze_names_the_file_of_a_log_it_cannot_use() {
    use std::collections::BTreeMap;
    let sample = std::fs::read("data-samples/golden/tiny/run.mcap").unwrap();
    let out = tmp("unusable-out");
    let mut cases: Vec<(&str, PathBuf)> = Vec::new();
    let file = |name: &str, bytes: &[u8]| {
        let p = tmp(&format!("unusable-{name}.mcap"));
        std::fs::write(&p, bytes).unwrap();
        p
    };
    cases.push(("empty", file("empty", b"")));
    cases.push(("text", file("text", b"hello, not a log\n")));
    cases.push(("cut-in-header", file("cut-in-header", &sample[..40])));
    cases.push(("cut-early", file("cut-early", &sample[..sample.len() / 50])));
    let garbage: Vec<u8> = (0..20_000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8)
        .collect();
    cases.push(("garbage", file("garbage", &garbage)));

    // A foreign MCAP file: JSON messages on a topic of its own.
    let foreign = tmp("unusable-foreign.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let sid = w.add_schema("imu", "jsonschema", b"{}").unwrap();
        let cid = w
            .add_channel(sid, "/imu", "json", &BTreeMap::new())
            .unwrap();
        for k in 0..10u32 {
            let header = mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k,
                log_time: u64::from(k) * 1000,
                publish_time: u64::from(k) * 1000,
            };
            w.write_to_known_channel(&header, format!("{{\"ax\": {k}}}").as_bytes())
                .unwrap();
        }
        w.finish().unwrap();
    }
    cases.push(("foreign", foreign));

    // An itzdem log whose curve has no finite sample.
    let nan = tmp("unusable-nan.mcap");
    {
        let mut rec = Recorder::create(&nan, RecorderOptions::default()).unwrap();
        let specimen = itzdem::proto::Specimen {
            x: vec![0.0; 4],
            y: vec![0.0; 4],
            radius: vec![1e-3; 4],
            phase: vec![0; 4],
            itz_layer: vec![4; 4],
            aggregate_id: vec![-1; 4],
            ..Default::default()
        };
        rec.write_specimen(&specimen).unwrap();
        for k in 1..=3u64 {
            rec.write_stress(&StressSample {
                step: k,
                axial_strain: f64::NAN,
                axial_stress_mpa: f64::NAN,
                ..Default::default()
            })
            .unwrap();
        }
        rec.finish().unwrap();
    }
    cases.push(("no-finite-stress", nan));

    let empty_dir = tmp("unusable-folder");
    std::fs::create_dir_all(&empty_dir).unwrap();
    cases.push(("folder-without-log", empty_dir));

    for (name, path) in &cases {
        let e = itzdem::analysis::analyze_log(path, None, &out)
            .map(|_| ())
            .expect_err(name);
        assert_one_line_naming(&e, path, 0);
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_analyze"))
            .arg(path)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(1), "{name}");
        let stderr = String::from_utf8_lossy(&run.stderr);
        let want = format!("analyze: error: {}", path.display());
        assert!(
            stderr.starts_with(&want) && stderr.trim_end().lines().count() == 1,
            "{name}: {stderr:?}"
        );
    }

    // A chain: a good first segment, garbage as the second; the error names the second.
    let first = tmp("unusable-chain-0.mcap");
    std::fs::write(&first, &sample).unwrap();
    let second = &cases.iter().find(|c| c.0 == "garbage").unwrap().1;
    let e = itzdem::analysis::analyze_logs(&[first, second.clone()], None, &out)
        .map(|_| ())
        .unwrap_err();
    assert_one_line_naming(&e, second, 0);
}
