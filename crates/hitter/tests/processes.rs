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

/// The heartbeats on a run's iceoryx2 root: every role sends one every
/// 100 ms with the mocap-clock time of its latest work, so a test can wait
/// until a role has got somewhere instead of sleeping "long enough".
struct Heartbeats {
    bus: mocap_io::Bus,
    beats: mocap_io::transport::Subscriber<messages::Heartbeat>,
}

impl Heartbeats {
    fn open(root: &Path) -> Self {
        let settings = mocap_io::BusSettings {
            root: Some(root.to_path_buf()),
            buffer: None,
        };
        let bus =
            mocap_io::Bus::open(&format!("hitter-test-{}", std::process::id()), &settings).unwrap();
        let beats = bus.subscriber().unwrap();
        Self { bus, beats }
    }

    /// Waits (at most `limit`) for a heartbeat of `role` at mocap time `t` or later.
    fn wait_until(&self, role: messages::Role, t: f64, limit: Duration) {
        let start = Instant::now();
        loop {
            while let Some(hb) = self.beats.receive().unwrap() {
                if hb.sender() == role && hb.t >= t {
                    return;
                }
            }
            assert!(
                start.elapsed() < limit,
                "no {role} heartbeat at t >= {t} s within {limit:?}"
            );
            self.bus.wait(Duration::from_millis(10));
        }
    }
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
    let beats = Heartbeats::open(&root);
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
    // Mid-stream: the planner is into the second ball (frames from t = 1.5 s).
    let long = Duration::from_secs(20);
    beats.wait_until(messages::Role::Planner, 1.55, long);
    planner.kill().unwrap(); // SIGKILL: no cleanup of its shared memory
    planner.wait().unwrap();
    // Mocap flows on without a planner for more than the recorder's 100 ms gap.
    beats.wait_until(messages::Role::Mocap, 1.85, long);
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
    let beats = Heartbeats::open(&root);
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
    // Part-way: the planner is into the second ball of four (frames from t = 1.5 s).
    beats.wait_until(messages::Role::Planner, 1.6, Duration::from_secs(20));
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
    let in_csv = std::fs::read_to_string(&csv).unwrap().lines().count() as u64 - 1;
    assert!(
        frames > 200 && frames < in_csv,
        "stopped part-way: {frames} of {in_csv} frames"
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

/// A child process killed when the test ends, passed or failed (a leftover
/// node would hold the test harness' output pipe open).
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A session's JSON report without its wall-clock time.
fn without_wall_time(mut v: serde_json::Value) -> serde_json::Value {
    v.as_object_mut().unwrap().remove("wall_s");
    v
}

#[test]
fn the_simulated_session_over_processes_plays_ball_for_ball_like_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ipc");
    // Spinning serves too: `run sim` hands the launcher's spin to the simulator.
    let session = ["--seed", "3", "--balls", "3", "--json", "--sidespin=-60,60"];
    let one = run(&[&["sim"][..], &session].concat(), &root);
    assert!(one.status.success());
    let log = dir.path().join("rehearsal.mcap");
    let args = [&["run", "sim"][..], &session, &["--output", s(&log)]].concat();
    let many = run(&args, &root);
    assert!(many.status.success());
    let (one, many) = (
        without_wall_time(json(&one)),
        without_wall_time(json(&many)),
    );
    assert_eq!(one["balls"], 3);
    assert!(one["hits"].as_u64().unwrap() >= 2, "{one}");
    assert_ne!(one["results"][0]["spin"][2], 0.0, "{one}");
    // Every field: outcomes, reasons, swings, racket errors at contact, the
    // prediction bins and the simulated time, bit for bit.
    assert_eq!(one, many);
    // The recorder logged every topic, one joint command per robot state.
    let info = run(&["log", "info", s(&log)], &root);
    let text = String::from_utf8_lossy(&info.stdout).to_string();
    let count = |topic: &str| -> u64 {
        let line = text.lines().find(|l| l.starts_with(&format!("{topic}\t")));
        line.unwrap_or_else(|| panic!("{topic} missing: {text}"))
            .split('\t')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(count("hitter/robot_state") > 500, "{text}");
    assert_eq!(count("hitter/robot_state"), count("hitter/joint_cmd"));
    assert_eq!(count("hitter/mocap"), count("hitter/strike"));
    // The planner's configuration went into the log: replay reproduces it.
    let v = json(&run(&["replay", s(&log), "--json"], &root));
    assert_eq!(v["reproduced"], true, "{v}");
}

#[test]
fn a_simulator_without_peers_or_with_a_dead_controller_fails_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ipc");
    let alone = run(
        &["node", "sim", "--balls", "1", "--connect-timeout", "0.3"],
        &root,
    );
    assert_eq!(alone.status.code(), Some(1));
    let text = String::from_utf8_lossy(&alone.stderr);
    assert!(text.contains("hitter node planner"), "{text}");

    let beats = Heartbeats::open(&root);
    let mut planner = Reaped(spawn(&["node", "planner"], &root));
    let mut controller = Reaped(spawn(&["node", "controller"], &root));
    // (The simulator waits up to --connect-timeout, 10 s, for both.)
    let mut sim = Reaped(
        hitter()
            .args([
                "node",
                "sim",
                // ≈ 45 s simulated: the controller dies mid-session.
                "--balls",
                "20",
                "--json",
                "--reply-timeout",
                "1",
            ])
            .env("HITTER_IPC_ROOT", &root)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Mid-session: the simulator is 2 s into the protocol.
    beats.wait_until(messages::Role::Sim, 2.0, Duration::from_secs(60));
    controller.0.kill().unwrap();
    controller.0.wait().unwrap();
    let status = wait_for(&mut sim.0, Duration::from_secs(20));
    assert_eq!(status.code(), Some(1));
    let mut text = String::new();
    std::io::Read::read_to_string(&mut sim.0.stderr.take().unwrap(), &mut text).unwrap();
    assert!(
        text.contains(
            "no answer on hitter/joint_cmd within 1.0 s: the controller's joint command for t ="
        ),
        "{text}"
    );
    // The failed simulator still announced its end: the planner stops by itself.
    assert!(wait_for(&mut planner.0, Duration::from_secs(10)).success());
    // A bad controller stops the whole rehearsal at once, naming the file.
    let bad = run(
        &["run", "sim", "--balls", "1", "--controller", "missing.onnx"],
        &root,
    );
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing.onnx"));
}

/// The free-running controller (`--rate-hz`, as on a robot) against a stand-in
/// robot and planner in this process: it answers on its own clock with the
/// controller while strike commands flow, damps (kp 0) once they are older
/// than its deadline, controls again when they resume, and ends with the
/// robot's end. Every wait is on a received command, with a deadline.
#[test]
fn the_free_running_controller_damps_when_strike_commands_stop() {
    use messages::{BeatState, Heartbeat, JointCommandMsg, RobotStateMsg, Role, StrikeMsg};
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ipc");
    let settings = mocap_io::BusSettings {
        root: Some(root.clone()),
        buffer: None,
    };
    let bus = mocap_io::Bus::open("hitter-test-robot", &settings).unwrap();
    let states = bus.publisher::<RobotStateMsg>().unwrap();
    let strikes = bus.publisher::<StrikeMsg>().unwrap();
    let beats = bus.publisher::<Heartbeat>().unwrap();
    let commands = bus.subscriber::<JointCommandMsg>().unwrap();
    let mut controller = Reaped(spawn(
        &[
            "node",
            "controller",
            "--rate-hz",
            "200",
            "--deadline-ms",
            "50",
        ],
        &root,
    ));
    let standing =
        nodes::convert::state_message(0.0, &g1_model::RobotState::standing([-1.8, 0.0, 0.76]));
    // The robot's clock advances 5 ms per state; strikes come while `planner` says so.
    let mut t = 0.0;
    let mut step = |planner: bool| {
        t += 0.005;
        let mut state = standing;
        state.t = t; // (a struct update here crashed rustc 1.95: an ICE on the array lengths)
        states.publish(&state).unwrap();
        if planner {
            strikes
                .publish(&StrikeMsg {
                    t,
                    ..Default::default()
                })
                .unwrap();
        }
        bus.wait(Duration::from_millis(5));
        let mut last = None;
        while let Some(c) = commands.receive().unwrap() {
            last = Some(c);
        }
        last
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut wait_for = |planner: bool, want: &dyn Fn(&JointCommandMsg) -> bool, what: &str| loop {
        assert!(
            Instant::now() < deadline,
            "no command that is {what} within 30 s"
        );
        if let Some(c) = step(planner) {
            if want(&c) {
                return;
            }
        }
    };
    let controlled = |c: &JointCommandMsg| c.kp.iter().any(|&k| k > 0.0);
    let damped =
        |c: &JointCommandMsg| c.kp.iter().all(|&k| k == 0.0) && c.kd.iter().all(|&k| k > 0.0);
    wait_for(true, &controlled, "controlled");
    wait_for(false, &damped, "damping (no strike command for 50 ms)");
    wait_for(true, &controlled, "controlled again");
    let end = Heartbeat::new(Role::Sim, BeatState::Finished, t, 1);
    let start = Instant::now();
    while controller.0.try_wait().unwrap().is_none() {
        beats.publish(&end).unwrap();
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the controller did not end"
        );
        bus.wait(Duration::from_millis(20));
    }
    assert!(controller.0.wait().unwrap().success());
}
