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
//! [`TaskTracker`]; lock-step guarantees that every strike command of the
//! frames before a state is in its queue when that state arrives. The first
//! robot state a controller receives starts it (`Controller::reset`); its
//! answer to that one is only an acknowledgement.

use crate::io_cmd::{
    announce_end, heartbeat, node_name, HEARTBEAT_PERIOD, ROLE_CONTROLLER, ROLE_SIM,
};
use crate::session::{
    command_from_message, command_message, state_from_message, state_message, Agents, TaskTracker,
};
use crate::sim_cmd::{ControllerArgs, ProtocolArgs, ReportArgs};
use anyhow::{bail, Result};
use clap::Args;
use mocap_io::messages::{self, Message};
use mocap_io::transport::{event_loop, Bus, BusSettings, Flow, Publisher, Subscriber, Wake};
use mocap_io::{Heartbeat, MocapFrame, StrikeCommand};
use policy_runtime::control::JointCommand;
use policy_runtime::obs::{RobotState, TaskCommand};
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct SimNodeArgs {
    #[command(flatten)]
    protocol: ProtocolArgs,
    #[command(flatten)]
    report: ReportArgs,
    /// Wait (up to 10 s) until this many subscribers listen on `hitter/mocap`
    /// (the planner, and the recorder when one runs) before the first serve.
    #[arg(long, default_value_t = 1)]
    wait_subscribers: usize,
    /// Longest wait for the planner's or the controller's answer, s.
    #[arg(long, default_value_t = 10.0)]
    reply_timeout: f64,
    /// Longest wait for the planner and the controller to connect, s.
    #[arg(long, default_value_t = 10.0)]
    connect_timeout: f64,
}

#[derive(Args)]
pub struct ControllerNodeArgs {
    #[command(flatten)]
    controller: ControllerArgs,
}

/// How often a wait for an answer checks for SIGINT/SIGTERM.
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// The planner and the controller in other processes, in lock-step.
pub struct Remote {
    bus: Bus,
    frames: Publisher<MocapFrame>,
    states: Publisher<messages::RobotState>,
    beats: Publisher<Heartbeat>,
    /// The answers; dropped at [`Agents::finish`] so the answering processes
    /// see their last reader leave.
    strikes: Option<Subscriber<StrikeCommand>>,
    commands: Option<Subscriber<messages::JointCommand>>,
    timeout: Duration,
    controller: &'static str,
    dt: f64,
    beat_seq: u64,
    last_beat: Instant,
    t: f64,
    finished: bool,
}

impl Remote {
    /// Opens the ports and waits until a planner (and `wait_subscribers`
    /// readers in all) listens on the mocap topic and a controller publishes
    /// joint commands.
    pub fn connect(
        settings: &BusSettings,
        controller: &'static str,
        dt: f64,
        wait_subscribers: usize,
        connect_timeout: Duration,
        timeout: Duration,
    ) -> Result<Self> {
        let bus = Bus::open(&node_name(ROLE_SIM), settings)?;
        let remote = Self {
            strikes: Some(bus.subscriber()?),
            commands: Some(bus.subscriber()?),
            frames: bus.publisher()?,
            states: bus.publisher()?,
            beats: bus.publisher()?,
            bus,
            timeout,
            controller,
            dt,
            beat_seq: 0,
            last_beat: Instant::now(),
            t: 0.0,
            finished: false,
        };
        remote.wait_for_peers(wait_subscribers.max(1), connect_timeout)?;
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
                bail!(
                    "after {:.1} s: {readers} of {mocap_readers} readers on {} and {controllers} \
                     controller on {} (start `hitter node planner` and `hitter node controller` \
                     with the same HITTER_IPC_ROOT, or use `hitter run sim`)",
                    timeout.as_secs_f64(),
                    MocapFrame::TOPIC,
                    messages::JointCommand::TOPIC,
                );
            }
            if !self.bus.wait(Duration::from_millis(2)) {
                bail!("stopped by a signal while waiting for the planner and the controller");
            }
        }
    }

    fn heartbeat(&mut self, state: u8) -> Result<()> {
        let beat = heartbeat(ROLE_SIM, state, self.t, &mut self.beat_seq);
        self.beats.publish(&beat)?;
        self.last_beat = Instant::now();
        Ok(())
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
            bail!("stopped by a signal while waiting for {}", what());
        }
        if start.elapsed() > timeout {
            bail!(
                "no answer on {} within {:.1} s: {} (did its process stop?)",
                T::TOPIC,
                timeout.as_secs_f64(),
                what()
            );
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
        let no_task = TaskTracker::new([state.base_pos[0], state.base_pos[1]]).task(t);
        let mut ack = JointCommand::default();
        self.control(t, state, &no_task, &mut ack)
    }

    fn plan(
        &mut self,
        frame: &MocapFrame,
    ) -> Result<(Option<messages::BallEstimate>, StrikeCommand)> {
        self.t = frame.t;
        if self.last_beat.elapsed() >= HEARTBEAT_PERIOD {
            self.heartbeat(0)?;
        }
        self.frames.publish(frame)?;
        let port = self.strikes.as_ref().expect("ports live until finish");
        let strike = await_answer(
            &self.bus,
            port,
            self.timeout,
            || format!("the planner's strike command for frame {}", frame.frame),
            |s: &StrikeCommand| s.frame == frame.frame && s.t == frame.t,
        )?;
        Ok((None, strike))
    }

    /// The task is the controller process' own (from the strike topic).
    fn control(
        &mut self,
        t: f64,
        state: &RobotState,
        _task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<()> {
        self.states.publish(&state_message(t, state))?;
        let port = self.commands.as_ref().expect("ports live until finish");
        let command = await_answer(
            &self.bus,
            port,
            self.timeout,
            || format!("the controller's joint command for t = {t} s"),
            |c: &messages::JointCommand| c.t == t,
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
        let (beats, seq, t) = (&self.beats, &mut self.beat_seq, self.t);
        announce_end(
            &self.bus,
            || Ok(beats.publish(&heartbeat(ROLE_SIM, 1, t, seq))?),
            || self.frames.subscribers() + self.states.subscribers(),
        )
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

/// `hitter node sim`: the protocol session with the planner and the
/// controller in other processes; prints the report `hitter sim` prints.
pub fn sim_node(a: &SimNodeArgs, settings: &BusSettings) -> Result<()> {
    let seconds = |name: &str, s: f64| {
        if s.is_finite() && s > 0.0 {
            Ok(Duration::from_secs_f64(s))
        } else {
            Err(anyhow::anyhow!("--{name} must be positive, got {s}"))
        }
    };
    let connect = seconds("connect-timeout", a.connect_timeout)?;
    let reply = seconds("reply-timeout", a.reply_timeout)?;
    let (protocol, spec) = a.protocol.resolve()?;
    let remote = Remote::connect(
        settings,
        spec.name(),
        spec.dt(),
        a.wait_subscribers,
        connect,
        reply,
    )?;
    crate::sim_cmd::play_and_report(&protocol, Box::new(remote), &a.report, None)
}

/// The controller process' ports.
struct ControllerPorts {
    beats_in: Subscriber<Heartbeat>,
    strikes: Subscriber<StrikeCommand>,
    states: Subscriber<messages::RobotState>,
    commands: Publisher<messages::JointCommand>,
    beats: Publisher<Heartbeat>,
}

/// The controller loop's state: the controller, its task and its counters.
struct ControllerLoop {
    controller: Box<dyn policy_runtime::control::Controller>,
    tasks: Option<TaskTracker>,
    command: JointCommand,
    t: f64,
    steps: u64,
    beat_seq: u64,
    last_beat: Instant,
}

impl ControllerLoop {
    /// Answers every waiting robot state; true once the simulator (or the
    /// robot bridge) announced its end.
    fn serve(&mut self, ports: &ControllerPorts) -> Result<bool> {
        ports.states.clear_wakeups();
        while let Some(m) = ports.states.receive()? {
            // Every strike command sent before this state (lock-step: all of
            // the frames before it) is queued by now.
            while let Some(s) = ports.strikes.receive()? {
                if let Some(tasks) = &mut self.tasks {
                    tasks.observe(&s);
                }
            }
            let state = state_from_message(&m);
            match &mut self.tasks {
                None => {
                    self.controller.reset(&state);
                    self.tasks = Some(TaskTracker::new([state.base_pos[0], state.base_pos[1]]));
                }
                Some(tasks) => {
                    let task = tasks.task(m.t);
                    self.controller.step(&state, &task, &mut self.command)?;
                    self.steps += 1;
                }
            }
            ports
                .commands
                .publish(&command_message(m.t, &self.command))?;
            self.t = m.t;
        }
        let mut source_done = false;
        ports.beats_in.clear_wakeups();
        while let Some(hb) = ports.beats_in.receive()? {
            source_done |= hb.role == ROLE_SIM && hb.state == 1;
        }
        if self.last_beat.elapsed() >= HEARTBEAT_PERIOD {
            self.beat(ports, 0)?;
        }
        Ok(source_done)
    }

    fn beat(&mut self, ports: &ControllerPorts, state: u8) -> Result<()> {
        let beat = heartbeat(ROLE_CONTROLLER, state, self.t, &mut self.beat_seq);
        ports.beats.publish(&beat)?;
        self.last_beat = Instant::now();
        Ok(())
    }
}

/// `hitter node controller`: robot state and strike commands in, joint
/// commands out, until the simulator ends or SIGINT/SIGTERM.
pub fn controller_node(a: &ControllerNodeArgs, settings: &BusSettings) -> Result<()> {
    let spec = crate::sim_cmd::controller_spec(&a.controller)?;
    let (controller, _dt) = spec.build()?;
    let bus = Bus::open(&node_name(ROLE_CONTROLLER), settings)?;
    let ports = ControllerPorts {
        beats_in: bus.subscriber()?,
        strikes: bus.subscriber()?,
        states: bus.subscriber()?,
        beats: bus.publisher()?,
        // Last: a simulator that sees it finds every other port ready.
        commands: bus.publisher()?,
    };
    let mut state = ControllerLoop {
        controller,
        tasks: None,
        command: JointCommand::default(),
        t: 0.0,
        steps: 0,
        beat_seq: 0,
        last_beat: Instant::now(),
    };
    state.beat(&ports, 0)?;
    let mut failure = None;
    let listeners = [
        (ports.states.listener(), None),
        (ports.beats_in.listener(), None),
    ];
    event_loop(&listeners, HEARTBEAT_PERIOD, |wake| {
        match state.serve(&ports) {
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
    announce_end(
        &bus,
        || state.beat(&ports, 1),
        || ports.commands.subscribers(),
    )?;
    eprintln!(
        "controller: {} ({}) answered {} control ticks",
        spec.name(),
        a.controller.controller,
        state.steps
    );
    Ok(())
}
