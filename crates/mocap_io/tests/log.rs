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
    // Issue 23: "message 54" counted every topic; it is the topic's own count.
    assert!(
        matches!(err, LogError::BadMessage { index: 1, .. }),
        "{err}"
    );
    assert!(
        err.to_string()
            .contains("`hitter/strike` message 1 (log time 0 s)"),
        "{err}"
    );
    let not = dir.path().join("not.mcap");
    std::fs::write(&not, "t,x,y,z\n").unwrap();
    assert!(matches!(Log::open(&not), Err(LogError::NotMcap { .. })));
}

/// A log of `n` frames as bytes (several chunks).
fn log_bytes(n: u64) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    for f in &frames(n) {
        rec.write(f).unwrap();
    }
    rec.finish().unwrap();
    std::fs::read(&path).unwrap()
}

/// Byte offsets of every chunk record's body (records: opcode, u64 length, body).
fn chunk_bodies(bytes: &[u8]) -> Vec<usize> {
    let (mut at, mut out) = (8, vec![]);
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            out.push(at + 9);
        }
        if op == 0x02 {
            break; // the footer
        }
        at += 9 + len;
    }
    out
}

/// Issue 23: eight garbage bytes in a chunk header made `log info` and
/// `replay` abort on a 2.3e17-byte allocation: the reader allocated the
/// chunk's claimed size before checking it.
#[test]
fn issue_23_a_chunk_claiming_a_huge_size_is_refused_not_allocated() {
    let mut bytes = log_bytes(3000);
    let chunks = chunk_bodies(&bytes);
    assert!(chunks.len() > 1, "{} chunks", chunks.len());
    // Chunk body: message_start_time u64, message_end_time u64, uncompressed_size u64, ...
    let size_at = chunks[1] + 16;
    bytes[size_at..size_at + 8].copy_from_slice(&230_000_000_000_000_000u64.to_le_bytes());
    let err = Log::from_bytes(&bytes, std::path::Path::new("bad.mcap")).unwrap_err();
    assert!(matches!(err, LogError::Mcap { .. }), "{err}");
    assert!(err.to_string().contains("bad.mcap"), "{err}");
}

/// Issue 23: 20 of 150 random byte mutations of a log aborted the reader.
/// Every one of 1000 seeded mutations is read or refused, never a crash.
#[test]
fn issue_23_random_byte_mutations_are_read_or_refused() {
    let clean = log_bytes(3000);
    let mut state = 0x9e37_79b9_7f4a_7c15u64; // xorshift, fixed seed
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut read, mut refused) = (0, 0);
    for _ in 0..1000 {
        let mut bytes = clean.clone();
        for _ in 0..1 + next() % 8 {
            let i = (next() % bytes.len() as u64) as usize;
            bytes[i] = next() as u8;
        }
        match Log::from_bytes(&bytes, std::path::Path::new("m.mcap")) {
            Ok(log) => {
                read += 1;
                let _ = log.read::<MocapFrame>(); // decoding may fail; it must not crash
            }
            Err(_) => refused += 1,
        }
    }
    assert_eq!(read + refused, 1000);
}
