//! What two runs of the same pipeline must share, read back from their logs and reports.
use itzdem::record::LogChain;
use prost::Message;
use std::path::Path;

/// Everything compared between runs, as encoded protobuf bytes (bitwise).
#[derive(Debug, PartialEq)]
pub struct Recorded {
    pub cracks: Vec<Vec<u8>>,
    pub stress: Vec<Vec<u8>>,
    pub frames: Vec<Vec<u8>>,
    pub bond_frames: Vec<Vec<u8>>,
    pub steps: u64,
    pub end: String,
    pub report: serde_json::Value,
}

/// The messages of `chain` and the report in `report_dir`, its wall-clock times left out.
pub fn recorded(chain: &LogChain, report_dir: &Path) -> Recorded {
    let run = chain.run_info().expect("the run's end is recorded");
    let mut report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report_dir.join("report.json")).unwrap())
            .unwrap();
    drop_host_fields(&mut report);
    Recorded {
        cracks: chain
            .cracks()
            .unwrap()
            .iter()
            .map(|c| c.encode_to_vec())
            .collect(),
        stress: chain
            .stress()
            .unwrap()
            .iter()
            .map(|s| s.encode_to_vec())
            .collect(),
        frames: chain
            .particle_frame_index()
            .iter()
            .map(|(seg, f)| chain.particle_frame(*seg, f).unwrap().encode_to_vec())
            .collect(),
        bond_frames: chain
            .bond_frame_index()
            .iter()
            .map(|(seg, f)| chain.bond_frame(*seg, f).unwrap().encode_to_vec())
            .collect(),
        steps: run.steps,
        end: run.end_reason,
        report,
    }
}

/// Wall-clock time, the rank count and the contact loop's build are what two runs of the same
/// pipeline on different ranks or builds cannot share.
pub fn drop_host_fields(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("wall_seconds");
            m.remove("ranks");
            m.remove("kernel");
            m.values_mut().for_each(drop_host_fields);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(drop_host_fields),
        _ => {}
    }
}

/// Panics unless `a` and `b` recorded the same run: steps, end, every crack, stress sample,
/// particle and bond frame, and the report (its host fields aside).
pub fn assert_same(a: &Recorded, b: &Recorded, what: &str) {
    assert_eq!(a.steps, b.steps, "{what}: steps");
    assert_eq!(a.end, b.end, "{what}: end reason");
    assert_eq!(a.cracks.len(), b.cracks.len(), "{what}: crack count");
    assert!(a.cracks == b.cracks, "{what}: the crack stream differs");
    assert!(a.stress == b.stress, "{what}: the stress samples differ");
    assert!(a.frames == b.frames, "{what}: the particle frames differ");
    assert!(
        a.bond_frames == b.bond_frames,
        "{what}: the bond frames differ"
    );
    assert_eq!(
        a.report, b.report,
        "{what}: report.json (wall_seconds, ranks and kernel aside)"
    );
}
