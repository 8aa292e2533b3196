//! The controller role: `hitter/robot_state` and `hitter/strike` in,
//! `hitter/joint_cmd` out, the [`nodes::ControllerNode`] between them.
//!
//! Against the lock-step simulator every strike command of the frames before
//! a state is queued when that state arrives, so the node sees the same
//! input as in the in-process session. The first robot state starts the
//! controller; its answer is only an acknowledgement.

use crate::clock::{BusClock, Periodic};
use crate::error::{Result, RuntimeError};
use crate::heartbeat::{node_name, Beats, HEARTBEAT_PERIOD};
use g1_model::JointCommand;
use messages::{BeatState, Heartbeat, JointCommandMsg, RobotStateMsg, Role, StrikeMsg};
use mocap_io::transport::{event_loop, Flow, Publisher, Subscriber, Wake};
use mocap_io::{Bus, BusSettings};
use nodes::convert::{command_message, state_from_message};
use nodes::{ControllerNode, ControllerSpec, Tick};

/// How the controller role runs.
#[derive(Debug, Clone)]
pub struct ControllerProcessSettings {
    /// Which controller.
    pub spec: ControllerSpec,
    /// Damp when the newest strike command is this much older than a robot
    /// state, s (`None`: never; see [`ControllerNode::new`]).
    pub deadline: Option<f64>,
    /// Free-running at this rate, Hz, on the latest robot state (a robot);
    /// `None` answers each robot state as it arrives (the lock-step
    /// simulator).
    pub rate_hz: Option<f64>,
}

/// What the controller role did.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControllerSummary {
    /// Control ticks the controller answered.
    pub controlled: u64,
    /// Ticks answered by damping (stale strike commands).
    pub damped: u64,
    /// Free-running ticks skipped because an earlier one overran.
    pub overruns: u64,
    /// Free-running: the latest a tick began after its due time, s.
    pub max_late: f64,
    /// Free-running: the longest tick's work (inputs, controller, publish), s.
    pub max_work: f64,
}

struct Ports {
    beats_in: Subscriber<Heartbeat>,
    strikes: Subscriber<StrikeMsg>,
    states: Subscriber<RobotStateMsg>,
    commands: Publisher<JointCommandMsg>,
}

/// Answers robot states until the simulator (or robot bridge) ends or a signal.
pub fn run_controller(
    s: &ControllerProcessSettings,
    bus: &BusSettings,
) -> Result<ControllerSummary> {
    let mut node = ControllerNode::new(s.spec.build()?, s.deadline)?;
    let bus = Bus::open(&node_name(Role::Controller), bus)?;
    let mut beats = Beats::open(&bus, Role::Controller)?;
    let ports = Ports {
        beats_in: bus.subscriber()?,
        strikes: bus.subscriber()?,
        states: bus.subscriber()?,
        // Last: a simulator that sees it finds every other port ready.
        commands: bus.publisher()?,
    };
    beats.beat(BeatState::Running, 0.0)?;
    if let Some(rate) = s.rate_hz {
        let summary = free_running(&mut node, &ports, &mut beats, &bus, rate)?;
        beats.announce_end(&bus, 0.0, || ports.commands.subscribers())?;
        return Ok(summary);
    }
    let mut command = JointCommand::default();
    let mut summary = ControllerSummary::default();
    let mut t = 0.0;
    let mut failure = None;
    let mut serve = |beats: &mut Beats| -> Result<bool> {
        ports.states.clear_wakeups();
        while let Some(m) = ports.states.receive()? {
            while let Some(strike) = ports.strikes.receive()? {
                node.observe(&strike);
            }
            match node.process(m.t, &state_from_message(&m), &mut command)? {
                Tick::Started => {}
                Tick::Controlled => summary.controlled += 1,
                Tick::Damping => summary.damped += 1,
            }
            ports.commands.publish(&command_message(m.t, &command))?;
            t = m.t;
        }
        ports.beats_in.clear_wakeups();
        let source_done = source_ended(&ports)?;
        beats.beat_if_due(t)?;
        Ok(source_done)
    };
    let listeners = [
        (ports.states.listener(), None),
        (ports.beats_in.listener(), None),
    ];
    event_loop(&listeners, HEARTBEAT_PERIOD, |wake| {
        match serve(&mut beats) {
            Ok(done) if done || wake == Wake::Stop => Flow::Stop,
            Ok(_) => Flow::Continue,
            Err(e) => {
                failure = Some(e);
                Flow::Stop
            }
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    beats.announce_end(&bus, t, || ports.commands.subscribers())?;
    Ok(summary)
}

/// The simulator's (or the robot bridge's) end, among the waiting heartbeats.
fn source_ended(ports: &Ports) -> Result<bool> {
    let mut ended = false;
    while let Some(hb) = ports.beats_in.receive()? {
        ended |= matches!(hb.sender(), Role::Sim | Role::Bridge)
            && hb.beat_state() == BeatState::Finished;
    }
    Ok(ended)
}

/// Ticks the node at `rate` Hz on the latest robot state until the source
/// ends or a signal: the loop a robot needs, where states stream in at their
/// own rate and a command must go out every period whatever arrived.
fn free_running(
    node: &mut ControllerNode,
    ports: &Ports,
    beats: &mut Beats,
    bus: &Bus,
    rate: f64,
) -> Result<ControllerSummary> {
    let mut periodic = Periodic::new(rate).ok_or_else(|| {
        RuntimeError::Settings(format!(
            "the control rate must be in (0, 1e5] Hz, got {rate}"
        ))
    })?;
    let mut clock = BusClock::new(bus);
    let mut latest: Option<RobotStateMsg> = None;
    let mut command = JointCommand::default();
    let mut summary = ControllerSummary::default();
    while let Some(tick) = periodic.wait(&mut clock) {
        let began = std::time::Instant::now();
        summary.max_late = summary.max_late.max(tick.late.as_secs_f64());
        while let Some(m) = ports.states.receive()? {
            latest = Some(m);
        }
        while let Some(strike) = ports.strikes.receive()? {
            node.observe(&strike);
        }
        if source_ended(ports)? {
            break;
        }
        let Some(m) = latest else {
            beats.beat_if_due(0.0)?;
            continue;
        };
        match node.process(m.t, &state_from_message(&m), &mut command)? {
            Tick::Started => {}
            Tick::Controlled => summary.controlled += 1,
            Tick::Damping => summary.damped += 1,
        }
        ports.commands.publish(&command_message(m.t, &command))?;
        beats.beat_if_due(m.t)?;
        summary.max_work = summary.max_work.max(began.elapsed().as_secs_f64());
    }
    summary.overruns = periodic.overruns();
    Ok(summary)
}
