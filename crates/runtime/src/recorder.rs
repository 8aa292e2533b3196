//! The recorder role: every topic into an MCAP log, with the Foxglove scene
//! and notes on gaps and restarts, until the sources finish or a signal.

use crate::error::Result;
use crate::heartbeat::node_name;
use crate::notes::PLANNER_CONFIG_NOTE;
use crate::scene::SceneWriter;
use messages::{
    BallEstimateMsg, BeatState, CalibrationMsg, Heartbeat, JointCommandMsg, MocapFrame,
    RobotCommandMsg, RobotStateMsg, Role, SafetyEventMsg, StrikeMsg,
};
use mocap_io::transport::{event_loop, Flow, Subscriber, Wake};
use mocap_io::{Bus, BusSettings, Recorder};
use planner::PlannerConfig;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the recorder writes.
#[derive(Debug, Clone)]
pub struct RecorderSettings {
    /// The output MCAP file.
    pub output: PathBuf,
    /// Note a planner silent this long while mocap flows.
    pub gap: Duration,
    /// The planner's configuration, stored as a `planner_config` note so
    /// `hitter replay` plans as the planner did (and the scene draws with its
    /// ball model); `None` records the defaults.
    pub planner_config: Option<PlannerConfig>,
}

/// The recorder's subscriptions.
struct RecorderPorts {
    frames: Subscriber<MocapFrame>,
    estimates: Subscriber<BallEstimateMsg>,
    strikes: Subscriber<StrikeMsg>,
    beats: Subscriber<Heartbeat>,
    /// From the simulator or robot bridge, when one runs.
    robot_states: Subscriber<RobotStateMsg>,
    /// From the controller, when one runs.
    joint_commands: Subscriber<JointCommandMsg>,
    /// From the robot bridge, when one runs: what went to the robot, and
    /// what its safety layer did (also written as `safety` notes).
    robot_commands: Subscriber<RobotCommandMsg>,
    safety: Subscriber<SafetyEventMsg>,
    /// From the planner: its on-line calibration.
    calibrations: Subscriber<CalibrationMsg>,
}

/// Records until done; returns the message count per topic.
pub fn run_recorder(s: &RecorderSettings, bus: &BusSettings) -> Result<BTreeMap<String, u64>> {
    let bus = Bus::open(&node_name(Role::Recorder), bus)?;
    let ports = RecorderPorts {
        estimates: bus.subscriber()?,
        strikes: bus.subscriber()?,
        beats: bus.subscriber()?,
        robot_states: bus.subscriber()?,
        joint_commands: bus.subscriber()?,
        robot_commands: bus.subscriber()?,
        safety: bus.subscriber()?,
        calibrations: bus.subscriber()?,
        frames: bus.subscriber()?, // last, see the planner
    };
    let mut recorder = Recorder::create(&s.output)?;
    let config = s.planner_config.unwrap_or_default();
    let mut scene = SceneWriter::for_planner(&mut recorder, &config)?;
    if s.planner_config.is_some() {
        recorder.note(0.0, PLANNER_CONFIG_NOTE, &config.to_toml_string())?;
    }
    let mut state = RecorderState::default();
    let mut failure = None;
    let listeners = [
        (ports.frames.listener(), None),
        (ports.estimates.listener(), None),
        (ports.strikes.listener(), Some(s.gap)),
        (ports.beats.listener(), None),
        (ports.robot_states.listener(), None),
        (ports.joint_commands.listener(), None),
        (ports.robot_commands.listener(), None),
        (ports.safety.listener(), None),
        (ports.calibrations.listener(), None),
    ];
    event_loop(&listeners, Duration::from_millis(20), |wake| {
        let mut step = || -> Result<Flow> {
            state.drain(&ports, &mut recorder, &mut scene)?;
            state.check_gap(s.gap, &mut recorder)?;
            if wake == Wake::Stop || state.all_done(&ports) {
                // What the sources sent before they finished may still be queued.
                state.drain(&ports, &mut recorder, &mut scene)?;
                return Ok(Flow::Stop);
            }
            Ok(Flow::Continue)
        };
        step().unwrap_or_else(|e| {
            failure = Some(e);
            Flow::Stop
        })
    })?;
    if failure.is_none() {
        if let Err(e) = record_the_bridge_stopping(&mut state, &ports, &mut recorder, &mut scene) {
            failure = Some(e);
        }
    }
    if scene.rollout_errors > 0 {
        let text = format!(
            "{} scene frames without a predicted path (non-finite estimate)",
            scene.rollout_errors
        );
        recorder.note(state.t, "scene", &text)?;
    }
    let counts = recorder.finish()?;
    match failure {
        Some(e) => Err(e),
        None => Ok(counts),
    }
}

/// After a signal the robot bridge still ramps the robot to damping: its
/// safety events and commands belong in the log, so a recorder that saw a
/// bridge keeps draining until the bridge says it finished (at most 3 s).
fn record_the_bridge_stopping(
    state: &mut RecorderState,
    ports: &RecorderPorts,
    recorder: &mut Recorder<impl Write + Seek>,
    scene: &mut SceneWriter,
) -> Result<()> {
    let until = Instant::now() + Duration::from_secs(3);
    while state.bridge_seen && !state.bridge_done && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(5));
        state.drain(ports, recorder, scene)?;
    }
    Ok(())
}

#[derive(Default)]
struct RecorderState {
    t: f64,
    last_frame: Option<Instant>,
    last_strike: Option<Instant>,
    planner_silent_since: Option<Instant>,
    estimate: Option<BallEstimateMsg>,
    strike: Option<StrikeMsg>,
    planner_pid: Option<u32>,
    source_done: bool,
    planner_done: bool,
    planner_seen: bool,
    controller_done: bool,
    controller_seen: bool,
    bridge_seen: bool,
    bridge_done: bool,
}

fn since(t: Option<Instant>) -> Duration {
    t.map_or(Duration::MAX, |t| t.elapsed())
}

impl RecorderState {
    /// Writes everything waiting on every topic.
    fn drain(
        &mut self,
        ports: &RecorderPorts,
        recorder: &mut Recorder<impl Write + Seek>,
        scene: &mut SceneWriter,
    ) -> Result<()> {
        ports.frames.clear_wakeups();
        ports.estimates.clear_wakeups();
        ports.strikes.clear_wakeups();
        ports.beats.clear_wakeups();
        ports.robot_states.clear_wakeups();
        ports.joint_commands.clear_wakeups();
        ports.robot_commands.clear_wakeups();
        ports.safety.clear_wakeups();
        ports.calibrations.clear_wakeups();
        while let Some(m) = ports.robot_states.receive()? {
            recorder.write(&m)?;
        }
        while let Some(m) = ports.joint_commands.receive()? {
            recorder.write(&m)?;
        }
        while let Some(f) = ports.frames.receive()? {
            recorder.write(&f)?;
            self.t = f.t;
            self.last_frame = Some(Instant::now());
            scene.frame(recorder, &f, self.estimate.as_ref(), self.strike.as_ref())?;
        }
        while let Some(e) = ports.estimates.receive()? {
            recorder.write(&e)?;
            self.estimate = Some(e);
        }
        while let Some(s) = ports.strikes.receive()? {
            recorder.write(&s)?;
            if let Some(since) = self.planner_silent_since.take() {
                let text = format!("planner back after {:.3} s", since.elapsed().as_secs_f64());
                recorder.note(s.t, "gap_end", &text)?;
            }
            self.last_strike = Some(Instant::now());
            self.strike = Some(s);
        }
        while let Some(m) = ports.robot_commands.receive()? {
            recorder.write(&m)?;
        }
        while let Some(m) = ports.safety.receive()? {
            recorder.write(&m)?;
            if let Some(event) = crate::safety::SafetyEvent::from_message(&m) {
                recorder.note(m.t, "safety", &event.to_string())?;
            }
        }
        while let Some(m) = ports.calibrations.receive()? {
            recorder.write(&m)?;
        }
        while let Some(hb) = ports.beats.receive()? {
            recorder.write(&hb)?;
            self.heartbeat(&hb, recorder)?;
        }
        Ok(())
    }

    /// Notes a planner that went quiet while mocap keeps coming.
    fn check_gap(
        &mut self,
        gap: Duration,
        recorder: &mut Recorder<impl Write + Seek>,
    ) -> Result<()> {
        let mocap_flowing = since(self.last_frame) < gap;
        let planner_quiet = self.last_strike.is_some_and(|t| t.elapsed() >= gap);
        if mocap_flowing && planner_quiet && self.planner_silent_since.is_none() {
            self.planner_silent_since = self.last_strike;
            let text = format!(
                "planner silent for more than {} ms while mocap flows",
                gap.as_millis()
            );
            recorder.note(self.t, "gap", &text)?;
        }
        Ok(())
    }

    fn heartbeat(
        &mut self,
        hb: &Heartbeat,
        recorder: &mut Recorder<impl Write + Seek>,
    ) -> Result<()> {
        let finished = hb.beat_state() == BeatState::Finished;
        match hb.sender() {
            Role::Mocap | Role::Sim => self.source_done |= hb.ends_the_data(),
            Role::Bridge => {
                self.bridge_seen = true;
                self.bridge_done = finished;
                self.source_done |= hb.ends_the_data();
            }
            Role::Controller => {
                self.controller_seen = true;
                self.controller_done = finished;
            }
            Role::Planner => {
                self.planner_seen = true;
                self.planner_done = finished;
                if let Some(old) = self.planner_pid.filter(|&p| p != hb.pid) {
                    let text = format!("planner restarted (pid {old} -> {})", hb.pid);
                    recorder.note(hb.t, "restart", &text)?;
                }
                self.planner_pid = Some(hb.pid);
            }
            Role::Recorder | Role::Other => {}
        }
        Ok(())
    }

    /// The source finished and, when a planner or a controller runs, it
    /// finished too. A planner or controller runs when its heartbeat was seen
    /// or its output topic has a publisher: its first beat comes a period
    /// after it starts, and a fast source (`--speed 0`) can finish before that
    /// (a recorder that stopped then lost 335 of 735 strike commands).
    fn all_done(&self, ports: &RecorderPorts) -> bool {
        let planner = self.planner_seen || ports.strikes.publishers() > 0;
        let controller = self.controller_seen || ports.joint_commands.publishers() > 0;
        self.source_done && (!planner || self.planner_done) && (!controller || self.controller_done)
    }
}
