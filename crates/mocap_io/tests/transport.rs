//! Topics inside one process, each test under its own iceoryx2 root.

use mocap_io::transport::{event_loop, Bus, BusSettings, Flow, Wake};
use mocap_io::{Heartbeat, MocapFrame};
use std::time::{Duration, Instant};

fn settings(dir: &tempfile::TempDir) -> BusSettings {
    BusSettings {
        root: Some(dir.path().to_path_buf()),
        buffer: None,
    }
}

#[test]
fn frames_arrive_in_order_and_complete() {
    let dir = tempfile::tempdir().unwrap();
    let bus = Bus::open("test-node", &settings(&dir)).unwrap();
    let sub = bus.subscriber::<MocapFrame>().unwrap();
    let publisher = bus.publisher::<MocapFrame>().unwrap();
    assert_eq!(publisher.subscribers(), 1);
    for i in 0..500u64 {
        let f = MocapFrame {
            t: i as f64 / 360.0,
            frame: i,
            ball: [0.1 * i as f64, 0.0, 0.3],
            ball_valid: true,
            ..Default::default()
        };
        publisher.publish(&f).unwrap();
    }
    let mut got = vec![];
    while let Some(f) = sub.receive().unwrap() {
        got.push(f);
    }
    assert_eq!(got.len(), 500);
    assert!(got
        .iter()
        .enumerate()
        .all(|(i, f)| f.frame == i as u64 && f.ball[0] == 0.1 * i as f64));
}

#[test]
fn a_silent_publisher_is_reported_within_one_period() {
    let dir = tempfile::tempdir().unwrap();
    let bus = Bus::open("test-deadline", &settings(&dir)).unwrap();
    let sub = bus.subscriber::<Heartbeat>().unwrap();
    let publisher = bus.publisher::<Heartbeat>().unwrap();
    publisher.publish(&Heartbeat::default()).unwrap();
    let period = Duration::from_millis(50);
    let start = Instant::now();
    let mut events = vec![];
    event_loop(
        &[(sub.listener(), Some(period))],
        Duration::from_millis(500),
        |w| {
            events.push((w, start.elapsed()));
            while sub.receive().unwrap().is_some() {}
            sub.clear_wakeups();
            if matches!(w, Wake::Silent(0)) {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    )
    .unwrap();
    assert_eq!(
        events.first().map(|e| e.0),
        Some(Wake::Data(0)),
        "{events:?}"
    );
    let (last, at) = *events.last().unwrap();
    assert_eq!(last, Wake::Silent(0));
    assert!(
        at >= period && at < 3 * period,
        "silence reported after {at:?}"
    );
}

#[test]
fn bad_names_give_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let bad = BusSettings {
        root: Some(file.join("sub")),
        buffer: None,
    };
    let err = Bus::open("n", &bad).err().unwrap();
    assert!(err.to_string().contains("not-a-dir"), "{err}");
}
