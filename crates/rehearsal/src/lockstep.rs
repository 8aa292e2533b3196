//! The simulated session as separate processes over iceoryx2:
//! `hitter node sim` (the simulator, the launcher and the referee) and
//! `hitter node controller`, beside the `hitter node planner` and
//! `hitter node recorder` that also serve recorded mocap.
//!
//! The simulator runs in lock-step with the others, so a multi-process run
//! plays exactly the session `hitter sim` plays in one process: after each
//! mocap frame it waits for the planner's strike command for that frame, and
//! at each control tick it publishes the robot state and waits for the
//! controller's joint command stamped with the same time. The controller
//! builds its task from the strike topic with the session's own
//! [`nodes::TaskTracker`]; lock-step guarantees that every strike command of the
//! frames before a state is in its queue when that state arrives. The first
//! robot state a controller receives starts it (`Controller::reset`); its
//! answer to that one is only an acknowledgement.

use crate::error::{RehearsalError, Result};
use crate::session::Agents;
use g1_model::{JointCommand, RobotState};
use messages::{
    BallEstimateMsg, CalibrationMsg, JointCommandMsg, Message, MocapFrame, RobotStateMsg, Role,
    StrikeMsg,
};
use mocap_io::transport::{Publisher, Subscriber};
use mocap_io::{Bus, BusSettings};
use nodes::convert::{command_from_message, state_message};
use runtime::{node_name, Beats};
use std::time::{Duration, Instant};

/// How the simulator process meets its peers.
#[derive(Debug, Clone, Copy)]
pub struct RemoteSettings {
    /// Readers to wait for on `hitter/mocap` (the planner, and the recorder
    /// when one runs) before the first serve.
    pub wait_subscribers: usize,
    /// Longest wait for the planner and the controller to connect.
    pub connect_timeout: Duration,
    /// Longest wait for the planner's or the controller's answer.
    pub reply_timeout: Duration,
}

/// How often a wait for an answer checks for SIGINT/SIGTERM.
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// The planner and the controller in other processes, in lock-step.
pub struct Remote {
    bus: Bus,
    frames: Publisher<MocapFrame>,
    states: Publisher<RobotStateMsg>,
    beats: Beats,
    /// The answers; dropped at [`Agents::finish`] so the answering processes
    /// see their last reader leave.
    strikes: Option<Subscriber<StrikeMsg>>,
    commands: Option<Subscriber<JointCommandMsg>>,
    /// The planner's calibration updates (published before the strike
    /// command of the frame that made them).
    calibrations: Subscriber<CalibrationMsg>,
    /// The update that came with the last frame's answer.
    calibration: Option<CalibrationMsg>,
    timeout: Duration,
    controller: &'static str,
    dt: f64,
    t: f64,
    finished: bool,
}

impl Remote {
    /// Opens the ports and waits until a planner (and `wait_subscribers`
    /// readers in all) listens on the mocap topic and a controller publishes
    /// joint commands.
    pub fn connect(
        bus: &BusSettings,
        controller: &'static str,
        dt: f64,
        settings: &RemoteSettings,
    ) -> Result<Self> {
        let bus = Bus::open(&node_name(Role::Sim), bus)?;
        let remote = Self {
            strikes: Some(bus.subscriber()?),
            commands: Some(bus.subscriber()?),
            calibrations: bus.subscriber()?,
            calibration: None,
            frames: bus.publisher()?,
            states: bus.publisher()?,
            beats: Beats::open(&bus, Role::Sim)?,
            bus,
            timeout: settings.reply_timeout,
            controller,
            dt,
            t: 0.0,
            finished: false,
        };
        remote.wait_for_peers(settings.wait_subscribers.max(1), settings.connect_timeout)?;
        Ok(remote)
    }

    /// The planner opens its mocap subscriber last and the controller its
    /// joint-command publisher last, so once both are seen every port of
    /// theirs is ready.
    fn wait_for_peers(&self, mocap_readers: usize, timeout: Duration) -> Result<()> {
        let waited = Instant::now();
        loop {
            let readers = self.frames.subscribers();
            let controllers = self.commands.as_ref().map_or(0, |c| c.publishers());
            if readers >= mocap_readers && controllers >= 1 {
                return Ok(());
            }
            if waited.elapsed() > timeout {
                return Err(RehearsalError::Peer(format!(
                    "after {:.1} s: {readers} of {mocap_readers} readers on {} and {controllers} \
                     controller on {} (start `hitter node planner` and `hitter node controller` \
                     with the same HITTER_IPC_ROOT, or use `hitter run sim`)",
                    timeout.as_secs_f64(),
                    MocapFrame::TOPIC,
                    JointCommandMsg::TOPIC,
                )));
            }
            if !self.bus.wait(Duration::from_millis(2)) {
                return Err(RehearsalError::Peer(
                    "stopped by a signal while waiting for the planner and the controller".into(),
                ));
            }
        }
    }
}

/// Waits for the first message on `port` that `is_answer` accepts, skipping
/// older ones; checks for SIGINT/SIGTERM between slices of the wait.
fn await_answer<T: Message>(
    bus: &Bus,
    port: &Subscriber<T>,
    timeout: Duration,
    what: impl Fn() -> String,
    is_answer: impl Fn(&T) -> bool,
) -> Result<T> {
    let start = Instant::now();
    loop {
        if let Some(m) = port.receive_within(SIGNAL_CHECK)? {
            if is_answer(&m) {
                return Ok(m);
            }
            continue;
        }
        if !bus.wait(Duration::ZERO) {
            return Err(RehearsalError::Peer(format!(
                "stopped by a signal while waiting for {}",
                what()
            )));
        }
        if start.elapsed() > timeout {
            return Err(RehearsalError::Peer(format!(
                "no answer on {} within {:.1} s: {} (did its process stop?)",
                T::TOPIC,
                timeout.as_secs_f64(),
                what()
            )));
        }
    }
}

impl Agents for Remote {
    fn control_dt(&self) -> f64 {
        self.dt
    }

    fn controller_name(&self) -> String {
        self.controller.to_string()
    }

    fn reset(&mut self, t: f64, state: &RobotState) -> Result<()> {
        // The controller process starts on its first state; the answer is an
        // acknowledgement, the joint command stays the simulator's own.
        let mut ack = JointCommand::default();
        self.control(t, state, &mut ack)
    }

    fn plan(&mut self, frame: &MocapFrame) -> Result<(Option<BallEstimateMsg>, StrikeMsg)> {
        self.t = frame.t;
        self.beats.beat_if_due(frame.t)?;
        self.frames.publish(frame)?;
        let Some(port) = self.strikes.as_ref() else {
            return Err(RehearsalError::Peer("the session has finished".into()));
        };
        let strike = await_answer(
            &self.bus,
            port,
            self.timeout,
            || format!("the planner's strike command for frame {}", frame.frame),
            |s: &StrikeMsg| s.frame == frame.frame && s.t == frame.t,
        )?;
        self.calibration = None;
        while let Some(c) = self.calibrations.receive()? {
            if c.frame == frame.frame && c.t == frame.t {
                self.calibration = Some(c);
            }
        }
        Ok((None, strike))
    }

    fn calibration_update(&self) -> Option<CalibrationMsg> {
        self.calibration
    }

    /// The task is the controller process' own (from the strike topic).
    fn control(&mut self, t: f64, state: &RobotState, out: &mut JointCommand) -> Result<()> {
        self.states.publish(&state_message(t, state))?;
        let Some(port) = self.commands.as_ref() else {
            return Err(RehearsalError::Peer("the session has finished".into()));
        };
        let command = await_answer(
            &self.bus,
            port,
            self.timeout,
            || format!("the controller's joint command for t = {t} s"),
            |c: &JointCommandMsg| c.t == t,
        )?;
        *out = command_from_message(&command);
        Ok(())
    }

    /// Stops reading the answers, then announces the end until the readers
    /// of mocap and robot state have left (or 5 s): a sample still queued
    /// when its publisher exits is not delivered.
    fn finish(&mut self) -> Result<()> {
        self.finished = true;
        self.strikes = None;
        self.commands = None;
        let (frames, states) = (&self.frames, &self.states);
        self.beats.announce_end(&self.bus, self.t, || {
            frames.subscribers() + states.subscribers()
        })?;
        Ok(())
    }
}

impl Drop for Remote {
    /// A session that failed half-way still tells the planner, the
    /// controller and the recorder to stop.
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish();
        }
    }
}
