//! The robot bridge role: the G1's DDS topics on one side, the runtime's
//! topics on the other, the safety layer between.
//!
//! Every 2 ms (the robot's own rate) it takes the newest `rt/lowstate`
//! (CRC checked; bad ones counted and dropped) and publishes it as
//! `hitter/robot_state` with the base pose from mocap, takes the newest
//! `hitter/joint_cmd`, passes it through [`runtime::safety::Safety`] and
//! sends the result on `rt/lowcmd` (full body) or `rt/arm_sdk` (waist and
//! arms, blend weight ramped in and out, the base walked by `sport`
//! `SetVelocity` toward the planner's base target). What went out is
//! published on `hitter/robot_cmd`, every safety event on `hitter/safety`
//! (and printed).
//!
//! Robot states are stamped on the mocap clock (the newest frame's time plus
//! the time since it arrived), the clock the planner's strike times use.

use crate::check::{positive_duration, StateListener, LOW_LEVEL_PERIOD};
use crate::convert::{arm_sdk_cmd, low_cmd, state_message};
use crate::dds::{write, Link, Writer};
use crate::error::{DdsError, Result};
use crate::idl::{LowCmd, LowState, Request, ARM_SDK_TOPIC, LOW_CMD_TOPIC, SPORT_REQUEST_TOPIC};
use crate::sport::{set_velocity, BaseFollow};
use g1_model::{JointCommand, RobotState};
use messages::{
    BeatState, JointCommandMsg, MocapFrame, RobotCommandMsg, RobotStateMsg, Role, SafetyEventMsg,
    StrikeMsg,
};
use mocap_io::transport::{Publisher, Subscriber};
use mocap_io::{Bus, BusSettings};
use nodes::convert::{command_from_message, state_from_message};
use nodes::TaskTracker;
use runtime::safety::{ramp_fraction, Safety, SafetyCounts, SafetyEvent, SafetyLimits, SafetyMode};
use runtime::{node_name, Beats, BusClock, Clock, Periodic};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which of the robot's command topics the bridge drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BridgeMode {
    /// Every joint on `rt/lowcmd` (Unitree's controller released).
    FullBody,
    /// Waist and arms on `rt/arm_sdk` while Unitree's controller balances;
    /// the base walked through `sport` `SetVelocity`.
    ArmSdk,
}

/// How the bridge runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeSettings {
    pub domain: u16,
    pub interface: String,
    pub mode: BridgeMode,
    /// Run everything, send nothing to the robot.
    pub dry_run: bool,
    /// The controller's period, s (the watchdog counts in these).
    pub control_period: f64,
    pub safety: SafetyLimits,
    pub base: BaseFollow,
    /// Mocap older than this: no base motion, a safety event, s.
    pub mocap_timeout: f64,
    /// Stop after this long, s (`None`: until a signal).
    pub seconds: Option<f64>,
}

/// Median and 99th percentile of a latency, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyStats {
    pub samples: usize,
    pub median_ms: f64,
    pub p99_ms: f64,
}

impl LatencyStats {
    /// The statistics of `samples` (seconds); `None` when empty.
    pub fn of(samples: &mut [f64]) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        Some(Self {
            samples: samples.len(),
            median_ms: runtime::bench::quantile(samples, 0.5) * 1e3,
            p99_ms: runtime::bench::quantile(samples, 0.99) * 1e3,
        })
    }
}

/// What the bridge did.
#[derive(Debug, Clone, Serialize)]
pub struct BridgeSummary {
    /// Valid low states received.
    pub states: u64,
    /// Low states dropped for a wrong CRC.
    pub crc_errors: u64,
    /// Commands written to the robot (0 in a dry run).
    pub sent: u64,
    /// Commands computed (sent or, in a dry run, not).
    pub ticks: u64,
    pub dry_run: bool,
    pub safety: SafetyCounts,
    /// Mocap frame in (its arrival here) → the first command out after the
    /// controller answered the strike planned on it.
    pub latency: Option<LatencyStats>,
    /// Low-level ticks that began a whole period late.
    pub overruns: u64,
}

/// The bridge's ports on the runtime's bus.
struct BusPorts {
    commands: Subscriber<JointCommandMsg>,
    frames: Subscriber<MocapFrame>,
    strikes: Subscriber<StrikeMsg>,
    states: Publisher<RobotStateMsg>,
    sent: Publisher<RobotCommandMsg>,
    events: Publisher<SafetyEventMsg>,
}

/// The robot's side of the bridge.
struct RobotPorts {
    states: StateListener,
    commands: Option<Writer<LowCmd>>,
    sport: Option<Writer<Request>>,
    topic: &'static str,
}

/// The newest inputs, and what the bridge knows of time.
struct Inputs {
    low: LowState,
    low_at: f64,
    fresh_low: bool,
    frame: Option<(MocapFrame, f64)>,
    mocap_silent: bool,
    command: Option<JointCommand>,
    tasks: Option<TaskTracker>,
}

/// Mocap frames in flight toward a command, for the latency figure.
struct LatencyProbe {
    arrivals: [(u64, f64); 64],
    /// Arrival of the frame whose strike answer came, waiting for the
    /// controller's next command.
    answered: Option<f64>,
    /// ... and for that command's trip out.
    commanded: Option<f64>,
    samples: Vec<f64>,
}

impl LatencyProbe {
    fn new() -> Self {
        Self {
            arrivals: [(u64::MAX, 0.0); 64],
            answered: None,
            commanded: None,
            samples: Vec::with_capacity(1 << 18),
        }
    }
    fn frame(&mut self, frame: u64, at: f64) {
        self.arrivals[frame as usize % 64] = (frame, at);
    }
    fn strike(&mut self, frame: u64) {
        let (f, at) = self.arrivals[frame as usize % 64];
        if f == frame && self.answered.is_none() {
            self.answered = Some(at);
        }
    }
    fn command(&mut self) {
        if let Some(at) = self.answered.take() {
            self.commanded = Some(at);
        }
    }
    fn sent(&mut self, now: f64) {
        if let Some(at) = self.commanded.take() {
            if self.samples.len() < self.samples.capacity() {
                self.samples.push(now - at);
            }
        }
    }
}

/// How long the bridge waits for the robot's first low state: discovery
/// included (`hitter g1 check` allows 1 s; a bridge started with the rest of
/// the stack gets more slack).
pub const BRIDGE_FIRST_STATE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// Runs the bridge until a signal (damping ramp, then `Ok`), `seconds`, or
/// the robot going silent (`Err`, nothing more sent).
pub fn run_bridge(s: &BridgeSettings, bus: &BusSettings) -> Result<BridgeSummary> {
    if !(s.mocap_timeout.is_finite() && s.mocap_timeout > 0.0) {
        return Err(DdsError::Settings(format!(
            "the mocap timeout must be positive, got {}",
            s.mocap_timeout
        )));
    }
    let run_for = s
        .seconds
        .map(|x| positive_duration(x, "--seconds"))
        .transpose()?;
    let link = Link::open(s.domain, &s.interface)?;
    let topic = match s.mode {
        BridgeMode::FullBody => LOW_CMD_TOPIC,
        BridgeMode::ArmSdk => ARM_SDK_TOPIC,
    };
    let mut robot = RobotPorts {
        states: StateListener::new(&link)?,
        // A dry run never creates a writer: nothing can reach the robot.
        commands: (!s.dry_run)
            .then(|| link.low_cmd_writer(topic))
            .transpose()?,
        sport: (!s.dry_run && s.mode == BridgeMode::ArmSdk)
            .then(|| link.sport_writer())
            .transpose()?,
        topic,
    };
    let bus = Bus::open(&node_name(Role::Bridge), bus)?;
    let ports = BusPorts {
        commands: bus.subscriber()?,
        frames: bus.subscriber()?,
        strikes: bus.subscriber()?,
        sent: bus.publisher()?,
        events: bus.publisher()?,
        states: bus.publisher()?,
    };
    let mut beats = Beats::open(&bus, Role::Bridge)?;
    beats.beat(BeatState::Running, 0.0)?;
    let clock = BusClock::new(&bus);
    let low = robot.states.first(&link, BRIDGE_FIRST_STATE_TIMEOUT)?;
    eprintln!(
        "bridge: rt/lowstate on domain {} via {} (mode_machine {}); {} {}",
        s.domain,
        s.interface,
        low.mode_machine,
        if s.dry_run {
            "dry run: nothing sent, would send on"
        } else {
            "sending on"
        },
        topic
    );
    let mut bridge = Bridge::new(s, low, clock.now().as_secs_f64())?;
    let result = bridge.run(s, &ports, &mut robot, &mut beats, clock, run_for);
    let t = bridge.state_time(bridge.now);
    beats.beat(BeatState::Finished, t)?;
    result?;
    Ok(bridge.summary(s, &robot))
}

/// The bridge's state between ticks.
struct Bridge {
    inputs: Inputs,
    safety: Safety,
    probe: LatencyProbe,
    out: JointCommand,
    events: Vec<SafetyEvent>,
    now: f64,
    started: f64,
    stop_at: Option<f64>,
    next_sport: f64,
    sent: u64,
    ticks: u64,
    overruns: u64,
}

impl Bridge {
    fn new(s: &BridgeSettings, low: LowState, now: f64) -> Result<Self> {
        let q = crate::convert::joint_angles(&low);
        let safety = Safety::new(s.safety, s.control_period, now, &q)
            .map_err(|e| DdsError::Settings(e.to_string()))?;
        Ok(Self {
            inputs: Inputs {
                low,
                low_at: now,
                fresh_low: true,
                frame: None,
                mocap_silent: false,
                command: None,
                tasks: None,
            },
            safety,
            probe: LatencyProbe::new(),
            out: JointCommand::default(),
            events: Vec::with_capacity(4 * g1_model::NUM_JOINTS),
            now,
            started: now,
            stop_at: None,
            next_sport: now,
            sent: 0,
            ticks: 0,
            overruns: 0,
        })
    }

    /// The mocap clock's time at bridge time `now` (bridge time before the
    /// first frame).
    fn state_time(&self, now: f64) -> f64 {
        self.inputs
            .frame
            .map_or(now, |(f, arrived)| f.t + (now - arrived))
    }

    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        s: &BridgeSettings,
        ports: &BusPorts,
        robot: &mut RobotPorts,
        beats: &mut Beats,
        mut clock: BusClock,
        run_for: Option<std::time::Duration>,
    ) -> Result<()> {
        let mut periodic = Periodic::new(1.0 / LOW_LEVEL_PERIOD.as_secs_f64()).expect("500 Hz");
        let begun = Instant::now();
        loop {
            let running = self.stop_at.is_none() && periodic.wait(&mut clock).is_some();
            if !running {
                if self.stop_at.is_none() {
                    self.stop(clock.now().as_secs_f64(), ports)?;
                }
                // After a signal the bus no longer waits: pace by sleeping.
                std::thread::sleep(LOW_LEVEL_PERIOD);
            }
            if run_for.is_some_and(|d| begun.elapsed() >= d) && self.stop_at.is_none() {
                self.stop(clock.now().as_secs_f64(), ports)?;
            }
            self.now = clock.now().as_secs_f64();
            self.read(s, ports, robot)?;
            self.tick(s, ports, robot)?;
            beats.beat_if_due(self.state_time(self.now))?;
            if self.safety.stopped() {
                break;
            }
        }
        self.overruns = periodic.overruns();
        Ok(())
    }

    fn stop(&mut self, now: f64, ports: &BusPorts) -> Result<()> {
        self.stop_at = Some(now);
        self.with_events(ports, |safety, mut push| {
            safety.request_stop(now, &mut push)
        })
    }

    /// Runs `f` on the safety layer and publishes the events it reports.
    /// The buffer is the bridge's, reserved at start: a tick allocates nothing.
    fn with_events<R>(
        &mut self,
        ports: &BusPorts,
        f: impl FnOnce(&mut Safety, &mut dyn FnMut(SafetyEvent)) -> R,
    ) -> Result<R> {
        let mut events = std::mem::take(&mut self.events);
        let r = f(&mut self.safety, &mut |e| events.push(e));
        let published = events.drain(..).try_for_each(|e| self.event(e, ports));
        self.events = events;
        published.map(|()| r)
    }

    fn event(&self, e: SafetyEvent, ports: &BusPorts) -> Result<()> {
        let t = self.state_time(self.now);
        eprintln!("safety: t = {t:.3} s: {e}");
        ports.events.publish(&e.message(t))?;
        Ok(())
    }

    /// Takes what arrived on both sides.
    fn read(&mut self, s: &BridgeSettings, ports: &BusPorts, robot: &mut RobotPorts) -> Result<()> {
        let now = self.now;
        let inputs = &mut self.inputs;
        inputs.fresh_low = robot.states.poll();
        if let (true, Some(low)) = (inputs.fresh_low, robot.states.latest) {
            inputs.low = low;
            inputs.low_at = now;
        }
        let silent = now - inputs.low_at;
        if silent > s.safety.state_timeout_s {
            // Logged like every safety event; the error ends the run.
            self.event(SafetyEvent::StateSilent { silent_s: silent }, ports)?;
            return Err(DdsError::StateSilent {
                silent_ms: silent * 1e3,
                limit_ms: s.safety.state_timeout_s * 1e3,
            });
        }
        while let Some(f) = ports.frames.receive()? {
            self.probe.frame(f.frame, now);
            if inputs.tasks.is_none() && f.base_valid {
                inputs.tasks = Some(TaskTracker::new([f.base_pos[0], f.base_pos[1]]));
            }
            let base = match inputs.frame {
                Some((old, _)) if !f.base_valid => MocapFrame {
                    base_pos: old.base_pos,
                    base_quat_wxyz: old.base_quat_wxyz,
                    ..f
                },
                _ => f,
            };
            inputs.frame = Some((base, now));
        }
        while let Some(strike) = ports.strikes.receive()? {
            self.probe.strike(strike.frame);
            if let Some(t) = &mut inputs.tasks {
                t.observe(&strike);
            }
        }
        while let Some(c) = ports.commands.receive()? {
            inputs.command = Some(command_from_message(&c));
            self.safety.command_arrived(now);
            self.probe.command();
        }
        self.check_mocap(s, ports)
    }

    fn check_mocap(&mut self, s: &BridgeSettings, ports: &BusPorts) -> Result<()> {
        let Some((_, arrived)) = self.inputs.frame else {
            return Ok(());
        };
        let silent = self.now - arrived;
        let is_silent = silent > s.mocap_timeout;
        if is_silent != self.inputs.mocap_silent {
            self.inputs.mocap_silent = is_silent;
            let e = if is_silent {
                SafetyEvent::MocapSilent { silent_s: silent }
            } else {
                SafetyEvent::MocapBack
            };
            self.event(e, ports)?;
        }
        Ok(())
    }

    /// The robot state the controller sees: joints and IMU from the robot,
    /// the base from mocap.
    fn robot_state(&self) -> RobotStateMsg {
        let mut m = state_message(self.state_time(self.now), &self.inputs.low);
        if let Some((f, _)) = self.inputs.frame {
            m.base_pos = f.base_pos;
            m.base_quat_wxyz = f.base_quat_wxyz;
            m.base_valid = f.base_valid;
        }
        m
    }

    fn tick(&mut self, s: &BridgeSettings, ports: &BusPorts, robot: &RobotPorts) -> Result<()> {
        let state_msg = self.robot_state();
        if self.inputs.fresh_low && self.inputs.frame.is_some() {
            ports.states.publish(&state_msg)?;
        }
        let state: RobotState = state_from_message(&state_msg);
        let (now, wanted) = (self.now, self.inputs.command);
        let mut out = self.out;
        let mode = self.with_events(ports, |safety, mut push| {
            safety.tick(now, &state, wanted.as_ref(), &mut out, &mut push)
        })?;
        self.out = out;
        let weight = self.arm_weight(s, mode);
        let mode_machine = self.inputs.low.mode_machine;
        let cmd = match s.mode {
            BridgeMode::FullBody => low_cmd(&self.out, mode_machine),
            BridgeMode::ArmSdk => arm_sdk_cmd(&self.out, weight, mode_machine),
        };
        if let Some(w) = &robot.commands {
            write(w, cmd, robot.topic)?;
            self.sent += 1;
        }
        self.probe.sent(self.now);
        self.ticks += 1;
        ports.sent.publish(&RobotCommandMsg {
            t: state_msg.t,
            q: self.out.q,
            kp: self.out.kp,
            kd: self.out.kd,
            tau_ff: self.out.tau_ff,
            weight,
            mode: mode.code(),
            dry_run: s.dry_run,
        })?;
        if s.mode == BridgeMode::ArmSdk {
            self.walk(s, robot, &state, state_msg.base_valid, mode)?;
        }
        Ok(())
    }

    /// `rt/arm_sdk`'s blend weight: in over the start-up ramp, out over the
    /// stop ramp (the joints go back to Unitree's controller).
    fn arm_weight(&self, s: &BridgeSettings, mode: SafetyMode) -> f64 {
        let fraction = |since: f64, over: f64| ramp_fraction(self.now - since, over);
        match (mode, self.stop_at) {
            (SafetyMode::Stopped, _) => 0.0,
            (_, Some(at)) => 1.0 - fraction(at, s.safety.stop_ramp_s),
            (SafetyMode::Ramp, None) => fraction(self.started, s.safety.ramp_s),
            _ => 1.0,
        }
    }

    /// The base toward the planner's target, through `sport` `SetVelocity`,
    /// while the safety layer is in control and mocap flows.
    fn walk(
        &mut self,
        s: &BridgeSettings,
        robot: &RobotPorts,
        state: &RobotState,
        base_valid: bool,
        mode: SafetyMode,
    ) -> Result<()> {
        if self.now < self.next_sport {
            return Ok(());
        }
        self.next_sport = self.now + s.base.period;
        let Some(tasks) = &mut self.inputs.tasks else {
            return Ok(());
        };
        tasks.update_base_target();
        let moving = mode == SafetyMode::Control && !self.inputs.mocap_silent && base_valid;
        let velocity = if moving {
            let yaw = state.base_rotation().euler_angles().2;
            s.base.velocity(
                [state.base_pos[0], state.base_pos[1]],
                yaw,
                tasks.base_target(),
            )
        } else {
            [0.0; 3]
        };
        if let Some(w) = &robot.sport {
            let id = (self.now * 1e9) as i64;
            write(
                w,
                set_velocity(velocity, s.base.duration, id),
                SPORT_REQUEST_TOPIC,
            )?;
        }
        Ok(())
    }

    fn summary(&mut self, s: &BridgeSettings, robot: &RobotPorts) -> BridgeSummary {
        BridgeSummary {
            states: robot.states.messages,
            crc_errors: robot.states.crc_errors,
            sent: self.sent,
            ticks: self.ticks,
            dry_run: s.dry_run,
            safety: self.safety.counts(),
            latency: LatencyStats::of(&mut self.probe.samples),
            overruns: self.overruns,
        }
    }
}
