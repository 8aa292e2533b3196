//! A SIGTERM is seen by every reader, not only the first. (Its own test
//! binary: the signal and the latch are process-wide.)

use mocap_io::transport::{catch_termination_signals, termination_requested, Bus, BusSettings};
use std::time::{Duration, Instant};

#[test]
fn a_termination_signal_stays_seen_after_the_bus_wait_consumed_it() {
    catch_termination_signals();
    let dir = tempfile::tempdir().unwrap();
    let settings = BusSettings {
        root: Some(dir.path().to_path_buf()),
        buffer: None,
    };
    let bus = Bus::open("termination-test", &settings).unwrap();
    assert!(bus.wait(Duration::ZERO), "no signal yet");
    let sent = std::process::Command::new("kill")
        .args(["-TERM", &std::process::id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    // iceoryx2's node wait reads (and clears) the signal first.
    let deadline = Instant::now() + Duration::from_secs(30);
    while bus.wait(Duration::from_millis(10)) {
        assert!(Instant::now() < deadline, "the bus never saw the SIGTERM");
    }
    // Every later check still sees it: a loop that polls, and the bus.
    assert!(termination_requested());
    assert!(!bus.wait(Duration::from_millis(10)));
    assert!(termination_requested());
}
