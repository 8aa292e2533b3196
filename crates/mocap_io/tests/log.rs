//! MCAP recording and reading, cut files, bad content.

use mocap_io::log::{Log, LogError, Recorder};
use mocap_io::{MocapFrame, StrikeMsg};

fn frames(n: u64) -> Vec<MocapFrame> {
    (0..n)
        .map(|i| MocapFrame {
            t: i as f64 / 360.0,
            frame: i,
            ball: [1.0 - 0.015 * i as f64, 0.1, 0.3 + 1e-7 * i as f64],
            ball_valid: i % 50 != 7,
            base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .collect()
}

#[test]
fn typed_messages_round_trip_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let written = frames(2000);
    for f in &written {
        rec.write(f).unwrap();
        rec.write(&StrikeMsg {
            t: f.t,
            frame: f.frame,
            ..Default::default()
        })
        .unwrap();
    }
    rec.note(1.0, "gap", "planner silent for 0.2 s").unwrap();
    let counts = rec.finish().unwrap();
    assert_eq!(counts["hitter/mocap"], 2000);
    let log = Log::open(&path).unwrap();
    assert!(log.warning.is_none());
    assert_eq!(log.read::<MocapFrame>().unwrap(), written);
    assert_eq!(log.read::<StrikeMsg>().unwrap().len(), 2000);
    assert_eq!(
        log.notes(),
        vec![("gap".to_string(), "planner silent for 0.2 s".to_string())]
    );
}

#[test]
fn a_cut_log_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    for f in &frames(3600) {
        rec.write(f).unwrap(); // chunks close every 0.5 s of log time
    }
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Cut in the middle: no summary, a partial chunk at the end.
    let cut = &bytes[..bytes.len() * 6 / 10];
    let log = Log::from_bytes(cut, &path).unwrap();
    let warning = log.warning.clone().expect("a warning for a cut file");
    assert!(warning.contains("last complete chunk"), "{warning}");
    let read = log.read::<MocapFrame>().unwrap();
    assert!(
        read.len() >= 1000 && read.len() < 3600,
        "{} frames",
        read.len()
    );
    assert_eq!(read[..], frames(3600)[..read.len()]);
}

#[test]
fn wrong_schemas_and_bad_json_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    rec.write_json("hitter/mocap", "other.Type", || "{}".into(), 0.0, b"{}")
        .unwrap();
    rec.write_json(
        "hitter/strike",
        "hitter.StrikeCommand",
        || "{}".into(),
        0.0,
        b"{\"t\": oops",
    )
    .unwrap();
    rec.finish().unwrap();
    let log = Log::open(&path).unwrap();
    let err = log.read::<MocapFrame>().unwrap_err();
    assert!(matches!(err, LogError::WrongSchema { .. }), "{err}");
    assert!(err.to_string().contains("other.Type"), "{err}");
    let err = log.read::<StrikeMsg>().unwrap_err();
    assert!(matches!(err, LogError::BadMessage { .. }), "{err}");
    let not = dir.path().join("not.mcap");
    std::fs::write(&not, "t,x,y,z\n").unwrap();
    assert!(matches!(Log::open(&not), Err(LogError::NotMcap { .. })));
}
