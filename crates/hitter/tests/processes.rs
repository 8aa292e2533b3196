//! The process roles over iceoryx2 and the MCAP tools, as a user runs them:
//! `hitter run` against `hitter replay`, a planner killed with SIGKILL and
//! restarted, SIGTERM, cut logs, bad files. Each test has its own iceoryx2 root.

use ball_model::{BallParams, BallState, Predictor};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn hitter() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hitter"))
}

fn run(args: &[&str], root: &Path) -> Output {
    let out = hitter()
        .args(args)
        .env("HITTER_IPC_ROOT", root)
        .output()
        .unwrap();
    eprintln!(
        "$ hitter {}\n{}\n{}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn spawn(args: &[&str], root: &Path) -> Child {
    hitter()
        .args(args)
        .env("HITTER_IPC_ROOT", root)
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// `balls` serves toward our end, 1.5 s apart, flown by the model, as `t,x,y,z` at 360 Hz.
fn shots_csv(dir: &Path, balls: usize) -> PathBuf {
    let predictor = Predictor::with_params(BallParams::default()).unwrap();
    let path = dir.join("shots.csv");
    let mut f = std::fs::File::create(&path).unwrap();
    writeln!(f, "t,x,y,z").unwrap();
    for b in 0..balls {
        let y = 0.15 * (b as f64 % 3.0) - 0.15;
        let start = BallState::new(0.0, [1.3, y, 0.25], [-5.5, -0.1 * y, 1.1]);
        for k in 0..400 {
            let dt = k as f64 / 360.0;
            let s = predictor.predict_until(&start, dt).unwrap().state;
            if s.p.x < -1.6 {
                break;
            }
            writeln!(f, "{},{},{},{}", 1.5 * b as f64 + dt, s.p.x, s.p.y, s.p.z).unwrap();
        }
    }
    path
}

/// A temporary folder, its iceoryx2 root and a CSV of `balls` serves.
fn setup(balls: usize) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ipc");
    let csv = shots_csv(dir.path(), balls);
    (dir, root, csv)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

#[test]
fn separate_processes_give_the_strike_commands_of_one_process() {
    let (dir, root, csv) = setup(3);
    let log = dir.path().join("run.mcap");
    let out = run(
        &[
            "run",
            "--from",
            s(&csv),
            "--output",
            s(&log),
            "--speed",
            "0",
        ],
        &root,
    );
    assert!(out.status.success());
    let replay = run(&["replay", s(&log), "--json"], &root);
    assert!(replay.status.success());
    let v = json(&replay);
    assert_eq!(v["reproduced"], true, "{v}");
    assert_eq!(v["frames"], v["compared"]);
    assert!(v["strike_frames"].as_u64().unwrap() > 100, "{v}");
    // The same input converted and replayed in one process plans the same frames.
    let converted = dir.path().join("in.mcap");
    assert!(run(&["log", "from-csv", s(&csv), s(&converted)], &root)
        .status
        .success());
    let single = json(&run(&["replay", s(&converted), "--json"], &root));
    assert_eq!(single["reproduced"], serde_json::Value::Null);
    assert_eq!(single["strike_frames"], v["strike_frames"]);
    // An MCAP source works like a CSV one.
    let from_mcap = dir.path().join("from-mcap.mcap");
    let out = run(
        &[
            "run",
            "--from",
            s(&converted),
            "--output",
            s(&from_mcap),
            "--speed",
            "0",
        ],
        &root,
    );
    assert!(out.status.success());
    let v2 = json(&run(&["replay", s(&from_mcap), "--json"], &root));
    assert_eq!(v2["reproduced"], true);
    assert_eq!(v2["strike_frames"], v["strike_frames"]);
    // A replay's own output reproduces itself.
    let again = dir.path().join("again.mcap");
    assert!(
        run(&["replay", s(&converted), "--output", s(&again)], &root)
            .status
            .success()
    );
    assert_eq!(
        json(&run(&["replay", s(&again), "--json"], &root))["reproduced"],
        true
    );
}

fn wait_for(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            start.elapsed() < limit,
            "process still running after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_planner_restarts_on_the_same_services_and_the_gap_is_logged() {
    let (dir, root, csv) = setup(3);
    let log = dir.path().join("kill.mcap");
    let mut recorder = spawn(&["node", "recorder", "--output", s(&log)], &root);
    let mut planner = spawn(&["node", "planner"], &root);
    let mut mocap = spawn(
        &[
            "node",
            "mocap",
            "--from",
            s(&csv),
            "--speed",
            "1",
            "--wait-subscribers",
            "2",
        ],
        &root,
    );
    std::thread::sleep(Duration::from_millis(1500));
    planner.kill().unwrap(); // SIGKILL: no cleanup of its shared memory
    planner.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let mut restarted = spawn(&["node", "planner"], &root);
    assert!(wait_for(&mut mocap, Duration::from_secs(20)).success());
    assert!(wait_for(&mut restarted, Duration::from_secs(20)).success());
    assert!(wait_for(&mut recorder, Duration::from_secs(20)).success());
    let info = run(&["log", "info", s(&log)], &root);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("note\tgap\t"), "{text}");
    assert!(text.contains("note\trestart\tplanner restarted"), "{text}");
    assert!(text.contains("note\tgap_end\tplanner back after"), "{text}");
    // The restarted planner kept planning: the replay differs only because it lost its state.
    let v = json(&run(&["replay", s(&log), "--json"], &root));
    assert_eq!(v["reproduced"], false);
    assert!(v["logged_strike_commands"].as_u64().unwrap() > 500, "{v}");
}

#[test]
fn sigterm_stops_every_role_and_the_log_is_complete() {
    let (dir, root, csv) = setup(4);
    let log = dir.path().join("stopped.mcap");
    let mut whole = spawn(
        &[
            "run",
            "--from",
            s(&csv),
            "--output",
            s(&log),
            "--speed",
            "1",
            "--ipc-root",
            s(&root),
        ],
        &root,
    );
    std::thread::sleep(Duration::from_millis(1200));
    // SAFETY: kill(2) on our own child, not yet reaped, with SIGTERM.
    unsafe {
        libc::kill(whole.id() as libc::pid_t, libc::SIGTERM);
    }
    assert!(wait_for(&mut whole, Duration::from_secs(10)).success());
    let info = run(&["log", "info", s(&log)], &root);
    assert!(info.status.success());
    assert!(
        !String::from_utf8_lossy(&info.stderr).contains("warning"),
        "the summary was written"
    );
    let v = json(&run(&["replay", s(&log), "--json"], &root));
    let frames = v["frames"].as_u64().unwrap();
    assert!(
        frames > 200 && frames < 1500,
        "stopped part-way: {frames} frames"
    );
}

#[test]
fn a_cut_log_is_read_to_its_last_chunk_and_bad_files_are_refused() {
    let (dir, root, csv) = setup(4);
    let log = dir.path().join("in.mcap");
    assert!(run(&["log", "from-csv", s(&csv), s(&log)], &root)
        .status
        .success());
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 7 / 10]).unwrap();
    let out = run(&["replay", s(&cut), "--json"], &root);
    assert!(out.status.success());
    let v = json(&out);
    assert!(
        v["warning"]
            .as_str()
            .unwrap()
            .contains("last complete chunk"),
        "{v}"
    );
    assert!(v["frames"].as_u64().unwrap() > 100);
    let not_mcap = run(&["replay", s(&csv)], &root);
    assert_eq!(not_mcap.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&not_mcap.stderr).contains("not an MCAP file"));
    let missing = run(&["node", "mocap", "--from", "nope.csv"], &root);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.csv"));
}
