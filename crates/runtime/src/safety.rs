//! The safety layer every command to a real robot passes through.
//!
//! A pure state machine, no I/O, ticked by the robot bridge at the robot's
//! rate with the newest measured state and the newest controller command:
//!
//! 1. **Ramp**: from the pose measured at start to the ready (standing)
//!    pose at the standby gains, over `ramp_s`; then it holds the ready pose
//!    until the controller's first command.
//! 2. **Control**: the controller's command, limited: targets inside the
//!    joint limits less a margin, target rate at most the joint's velocity
//!    limit, the PD torque it implies inside the effort limit, and a joint
//!    measured faster than its velocity limit gets its target at its
//!    measured angle (damping it) for that tick.
//! 3. **Damping** (latched): no fresh controller command for
//!    `watchdog_periods` control periods. kp 0, the standby damping, the
//!    measured pose as target.
//! 4. **Stopping**: after a stop request, kp ramps to 0 over `stop_ramp_s`
//!    while kd goes to the standby damping; then **Stopped** (damping).
//!
//! Every limit that acts is reported as a [`SafetyEvent`]; the same event on
//! the same joint is reported once per second at most (they are all counted).

use g1_model::{JointCommand, RobotState, JOINTS, NUM_JOINTS, STANDBY_KD, STANDBY_KP};
use serde::{Deserialize, Serialize};

/// The limits and timings of the safety layer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyLimits {
    /// Targets stay this far inside the joint limits, rad.
    pub position_margin: f64,
    /// Target rate limit as a fraction of each joint's velocity limit.
    pub target_rate_scale: f64,
    /// The PD torque a command implies at the measured state is kept within
    /// this multiple of each joint's effort limit, by pulling the target
    /// toward the measured angle. The motors saturate at 1 themselves; the
    /// default, 3, catches commands far beyond anything a motor delivers
    /// (a target a radian off at kp 440) while leaving the model striking
    /// controller's stiff swings alone: at 1 it pulls their targets in most
    /// ticks and costs returns (measured in docs/deploy.md). Below 1 it
    /// weakens the robot, e.g. for a first bring-up.
    pub torque_scale: f64,
    /// Start-up ramp from the measured to the ready pose, s.
    pub ramp_s: f64,
    /// Damp after this many control periods without a fresh command.
    pub watchdog_periods: f64,
    /// Stop when the robot's state is older than this, s.
    pub state_timeout_s: f64,
    /// The damping ramp after a stop request, s.
    pub stop_ramp_s: f64,
}

impl SafetyLimits {
    /// Every limit in its range, for a controller ticking every
    /// `control_period` s (checked before anything meets the robot).
    pub fn validate(&self, control_period: f64) -> Result<(), SafetyError> {
        let checks = [
            ("position_margin", self.position_margin, 0.0, 0.5),
            ("target_rate_scale", self.target_rate_scale, 1e-3, 10.0),
            ("torque_scale", self.torque_scale, 0.05, 10.0),
            ("ramp_s", self.ramp_s, 0.0, 60.0),
            ("watchdog_periods", self.watchdog_periods, 1.0, 1e3),
            ("state_timeout_s", self.state_timeout_s, 1e-3, 10.0),
            ("stop_ramp_s", self.stop_ramp_s, 0.0, 60.0),
            ("control_period", control_period, 1e-4, 1.0),
        ];
        for (name, value, lo, hi) in checks {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(SafetyError {
                    name,
                    value,
                    why: "out of range",
                });
            }
        }
        // Half the narrowest joint's range (the ankle rolls, ±0.26 rad): a
        // wider margin leaves that joint no target at all.
        let narrowest = JOINTS
            .iter()
            .map(|j| 0.5 * (j.upper - j.lower))
            .fold(f64::INFINITY, f64::min);
        if self.position_margin >= narrowest {
            return Err(SafetyError {
                name: "position_margin",
                value: self.position_margin,
                why: "leaves the narrowest joint (ankle roll, ±0.26 rad) no range",
            });
        }
        Ok(())
    }
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            position_margin: 0.05,
            target_rate_scale: 1.0,
            torque_scale: 3.0,
            ramp_s: 2.0,
            watchdog_periods: 3.0,
            state_timeout_s: 0.05,
            stop_ramp_s: 0.5,
        }
    }
}

/// Where the layer is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SafetyMode {
    Ramp,
    Control,
    Damping,
    Stopping,
    Stopped,
}

/// Which limit acted on a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    Position,
    Rate,
    Torque,
    Velocity,
    /// A target or gain that is not a finite number.
    NotFinite,
}

impl Limit {
    const ALL: [Limit; 5] = [
        Limit::Position,
        Limit::Rate,
        Limit::Torque,
        Limit::Velocity,
        Limit::NotFinite,
    ];
    fn index(self) -> usize {
        self as usize
    }
}

/// Something the safety layer did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SafetyEvent {
    /// A limit changed a joint's command: `wanted` what the controller
    /// asked (target rad, or torque N m), `sent` what went out.
    Limited {
        limit: Limit,
        joint: usize,
        wanted: f64,
        sent: f64,
    },
    /// The start-up ramp ended.
    RampDone,
    /// The controller went silent: damping, latched.
    Watchdog { silent_s: f64 },
    /// A stop was requested: the damping ramp began.
    Stop,
    /// The damping ramp ended.
    Stopped,
    /// No mocap frame for `silent_s`: no new strikes, the base holds still.
    MocapSilent { silent_s: f64 },
    /// Mocap frames flow again.
    MocapBack,
    /// The robot's state is older than the limit: nothing more is sent.
    StateSilent { silent_s: f64 },
}

impl std::fmt::Display for SafetyEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            SafetyEvent::Limited {
                limit,
                joint,
                wanted,
                sent,
            } => {
                let what = match limit {
                    Limit::Position => "target outside the joint limits (less the margin)",
                    Limit::Rate => "target moving faster than the joint's velocity limit",
                    Limit::Torque => "PD torque beyond the torque limit",
                    Limit::Velocity => "joint faster than its velocity limit: damped",
                    Limit::NotFinite => "not a finite number: held",
                };
                write!(
                    f,
                    "{} ({joint}): {what}, {wanted:.3} -> {sent:.3}",
                    JOINTS[joint].name
                )
            }
            SafetyEvent::RampDone => write!(f, "start-up ramp done: holding the ready pose"),
            SafetyEvent::Watchdog { silent_s } => write!(
                f,
                "watchdog: no joint command for {:.1} ms -> damping (kp 0)",
                silent_s * 1e3
            ),
            SafetyEvent::Stop => write!(f, "stop requested: damping ramp"),
            SafetyEvent::Stopped => write!(f, "damping ramp done"),
            SafetyEvent::MocapSilent { silent_s } => write!(
                f,
                "mocap silent for {:.0} ms: no new strikes, base velocity zero",
                silent_s * 1e3
            ),
            SafetyEvent::MocapBack => write!(f, "mocap frames again"),
            SafetyEvent::StateSilent { silent_s } => write!(
                f,
                "rt/lowstate silent for {:.0} ms: stopped sending commands",
                silent_s * 1e3
            ),
        }
    }
}

/// Counts of what the layer did, for the run's summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SafetyCounts {
    pub position: u64,
    pub rate: u64,
    pub torque: u64,
    pub velocity: u64,
    pub not_finite: u64,
    pub watchdog: u64,
}

/// The safety layer's state.
#[derive(Debug, Clone)]
pub struct Safety {
    limits: SafetyLimits,
    control_period: f64,
    mode: SafetyMode,
    mode_since: f64,
    ramp_from: [f64; NUM_JOINTS],
    last: Option<(f64, [f64; NUM_JOINTS])>,
    /// The targets of the controller's previous command.
    last_wanted: Option<[f64; NUM_JOINTS]>,
    /// The targets after the position and rate limits, before the torque
    /// and velocity limits: what the rate limit moves from (a target the
    /// torque limit pulled in for one tick is not a slower target).
    rated: Option<[f64; NUM_JOINTS]>,
    last_command_at: Option<f64>,
    stop_from: JointCommand,
    reported: [[f64; NUM_JOINTS]; 5],
    counts: SafetyCounts,
}

/// Why safety settings were refused.
#[derive(Debug, Clone, thiserror::Error)]
#[error("safety setting {name} = {value}: {why}")]
pub struct SafetyError {
    pub name: &'static str,
    pub value: f64,
    pub why: &'static str,
}

impl Safety {
    /// A layer for a controller ticking every `control_period` s; it starts
    /// ramping at `now` from the measured pose `q`.
    pub fn new(
        limits: SafetyLimits,
        control_period: f64,
        now: f64,
        q: &[f64; NUM_JOINTS],
    ) -> Result<Self, SafetyError> {
        limits.validate(control_period)?;
        Ok(Self {
            limits,
            control_period,
            mode: SafetyMode::Ramp,
            mode_since: now,
            ramp_from: *q,
            last: None,
            last_wanted: None,
            rated: None,
            last_command_at: None,
            stop_from: JointCommand::default(),
            reported: [[f64::NEG_INFINITY; NUM_JOINTS]; 5],
            counts: SafetyCounts::default(),
        })
    }

    /// The mode.
    pub fn mode(&self) -> SafetyMode {
        self.mode
    }

    /// What acted so far.
    pub fn counts(&self) -> SafetyCounts {
        self.counts
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// A fresh controller command arrived at `now`.
    pub fn command_arrived(&mut self, now: f64) {
        self.last_command_at = Some(now);
    }

    /// Begins the damping ramp from the last command sent.
    pub fn request_stop(&mut self, now: f64, events: &mut impl FnMut(SafetyEvent)) {
        if matches!(self.mode, SafetyMode::Stopping | SafetyMode::Stopped) {
            return;
        }
        self.set_mode(SafetyMode::Stopping, now);
        events(SafetyEvent::Stop);
    }

    /// The stop ramp is over.
    pub fn stopped(&self) -> bool {
        self.mode == SafetyMode::Stopped
    }

    fn set_mode(&mut self, mode: SafetyMode, now: f64) {
        self.mode = mode;
        self.mode_since = now;
    }

    /// The command to send at `now`, from the measured `state` and the
    /// controller's newest `wanted` command (if any); the events go to `events`.
    pub fn tick(
        &mut self,
        now: f64,
        state: &RobotState,
        wanted: Option<&JointCommand>,
        out: &mut JointCommand,
        events: &mut impl FnMut(SafetyEvent),
    ) -> SafetyMode {
        if self.mode == SafetyMode::Control {
            let silent = self.last_command_at.map_or(f64::INFINITY, |t| now - t);
            if silent > self.limits.watchdog_periods * self.control_period {
                self.counts.watchdog += 1;
                self.set_mode(SafetyMode::Damping, now);
                events(SafetyEvent::Watchdog { silent_s: silent });
            }
        }
        match self.mode {
            SafetyMode::Ramp => self.ramp(now, out, wanted.is_some(), events),
            // Control begins with a command; a caller that loses it damps.
            SafetyMode::Control => match wanted {
                Some(wanted) => self.limit(now, state, wanted, out, events),
                None => damping(&state.q, out),
            },
            SafetyMode::Damping | SafetyMode::Stopped => damping(&state.q, out),
            SafetyMode::Stopping => self.stop_ramp(now, state, out, events),
        }
        if !matches!(self.mode, SafetyMode::Stopping | SafetyMode::Stopped) {
            self.stop_from = *out;
        }
        self.last = Some((now, out.q));
        self.mode
    }

    fn ramp(
        &mut self,
        now: f64,
        out: &mut JointCommand,
        have_command: bool,
        events: &mut impl FnMut(SafetyEvent),
    ) {
        let s = ramp_fraction(now - self.mode_since, self.limits.ramp_s);
        for j in 0..NUM_JOINTS {
            let ready = JOINTS[j].default_q;
            out.q[j] = self.ramp_from[j] + s * (ready - self.ramp_from[j]);
            out.kp[j] = STANDBY_KP[j];
            out.kd[j] = STANDBY_KD[j];
            out.tau_ff[j] = 0.0;
        }
        if s >= 1.0 && have_command {
            self.set_mode(SafetyMode::Control, now);
            events(SafetyEvent::RampDone);
        }
    }

    fn stop_ramp(
        &mut self,
        now: f64,
        state: &RobotState,
        out: &mut JointCommand,
        events: &mut impl FnMut(SafetyEvent),
    ) {
        let s = ramp_fraction(now - self.mode_since, self.limits.stop_ramp_s);
        let from = self.stop_from;
        out.q = from.q;
        out.kp = from.kp.map(|k| (1.0 - s) * k);
        out.kd = std::array::from_fn(|j| (1.0 - s) * from.kd[j] + s * STANDBY_KD[j]);
        out.tau_ff = from.tau_ff.map(|t| (1.0 - s) * t);
        if s >= 1.0 {
            damping(&state.q, out);
            self.set_mode(SafetyMode::Stopped, now);
            events(SafetyEvent::Stopped);
        }
    }

    fn limit(
        &mut self,
        now: f64,
        state: &RobotState,
        wanted: &JointCommand,
        out: &mut JointCommand,
        events: &mut impl FnMut(SafetyEvent),
    ) {
        // A target may move at the joint's velocity limit: a new command
        // (once per control period, which is longer than a tick) may move it
        // by a period's worth, a tick that repeats the command by a tick's.
        let tick = self.last.map_or(self.control_period, |(t, _)| now - t);
        let fresh = self.last_wanted.as_ref() != Some(&wanted.q);
        let dt = if fresh {
            tick.max(self.control_period)
        } else {
            tick
        };
        self.last_wanted = Some(wanted.q);
        let from = self.rated.or(self.last.map(|(_, q)| q)).unwrap_or(state.q);
        let mut rated = from;
        for j in 0..NUM_JOINTS {
            let spec = &JOINTS[j];
            let (q, dq) = (state.q[j], state.dq[j]);
            let held = from[j];
            let finite = [wanted.q[j], wanted.kp[j], wanted.kd[j], wanted.tau_ff[j]]
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                self.report(now, Limit::NotFinite, j, f64::NAN, held, events);
                out.q[j] = held;
                out.kp[j] = STANDBY_KP[j];
                out.kd[j] = STANDBY_KD[j];
                out.tau_ff[j] = 0.0;
                continue;
            }
            out.kp[j] = wanted.kp[j].clamp(0.0, 10.0 * STANDBY_KP[j].max(100.0));
            out.kd[j] = wanted.kd[j].clamp(0.0, 10.0 * STANDBY_KD[j].max(5.0));
            let lo = spec.lower + self.limits.position_margin;
            let hi = spec.upper - self.limits.position_margin;
            let mut target = wanted.q[j];
            if !(lo..=hi).contains(&target) {
                let clamped = target.clamp(lo, hi);
                self.report(now, Limit::Position, j, target, clamped, events);
                target = clamped;
            }
            let step = spec.velocity * self.limits.target_rate_scale * dt.max(0.0);
            if (target - held).abs() > step {
                let limited = held + (target - held).clamp(-step, step);
                self.report(now, Limit::Rate, j, target, limited, events);
                target = limited;
            }
            rated[j] = target;
            if dq.abs() > spec.velocity {
                self.report(now, Limit::Velocity, j, dq, q, events);
                target = q;
            }
            let effort = spec.effort * self.limits.torque_scale;
            let mut tau_ff = wanted.tau_ff[j].clamp(-effort, effort);
            let tau = tau_ff + out.kp[j] * (target - q) - out.kd[j] * dq;
            if tau.abs() > effort {
                let capped = tau.clamp(-effort, effort);
                if out.kp[j] > 0.0 {
                    target = q + (capped - tau_ff + out.kd[j] * dq) / out.kp[j];
                } else {
                    tau_ff += capped - tau;
                }
                self.report(now, Limit::Torque, j, tau, capped, events);
            }
            out.q[j] = target.clamp(spec.lower, spec.upper);
            out.tau_ff[j] = tau_ff;
        }
        self.rated = Some(rated);
    }

    fn report(
        &mut self,
        now: f64,
        limit: Limit,
        joint: usize,
        wanted: f64,
        sent: f64,
        events: &mut impl FnMut(SafetyEvent),
    ) {
        let c = &mut self.counts;
        *match limit {
            Limit::Position => &mut c.position,
            Limit::Rate => &mut c.rate,
            Limit::Torque => &mut c.torque,
            Limit::Velocity => &mut c.velocity,
            Limit::NotFinite => &mut c.not_finite,
        } += 1;
        let last = &mut self.reported[limit.index()][joint];
        if now - *last >= 1.0 {
            *last = now;
            events(SafetyEvent::Limited {
                limit,
                joint,
                wanted,
                sent,
            });
        }
    }
}

/// How far along a ramp of `duration` s is after `elapsed` s, in [0, 1]
/// (a ramp of no duration is over at once).
pub fn ramp_fraction(elapsed: f64, duration: f64) -> f64 {
    if duration > 0.0 {
        (elapsed / duration).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// kp 0, the standby damping, the measured pose as target.
pub fn damping(q: &[f64; NUM_JOINTS], out: &mut JointCommand) {
    for j in 0..NUM_JOINTS {
        out.q[j] = q[j];
        out.kp[j] = 0.0;
        out.kd[j] = STANDBY_KD[j];
        out.tau_ff[j] = 0.0;
    }
}

impl SafetyEvent {
    /// The event as the bridge publishes it on `hitter/safety`.
    pub fn message(&self, t: f64) -> messages::SafetyEventMsg {
        let mut m = messages::SafetyEventMsg {
            t,
            ..Default::default()
        };
        match *self {
            SafetyEvent::Limited {
                limit,
                joint,
                wanted,
                sent,
            } => {
                m.limit = limit.index() as u8;
                m.joint = joint as u8;
                m.wanted = wanted;
                m.sent = sent;
            }
            SafetyEvent::RampDone => m.kind = 1,
            SafetyEvent::Watchdog { silent_s } => {
                m.kind = 2;
                m.wanted = silent_s;
            }
            SafetyEvent::Stop => m.kind = 3,
            SafetyEvent::Stopped => m.kind = 4,
            SafetyEvent::MocapSilent { silent_s } => {
                m.kind = 5;
                m.wanted = silent_s;
            }
            SafetyEvent::MocapBack => m.kind = 6,
            SafetyEvent::StateSilent { silent_s } => {
                m.kind = 7;
                m.wanted = silent_s;
            }
        }
        m
    }

    /// An event read from `hitter/safety` (`None` for a code this build
    /// does not know).
    pub fn from_message(m: &messages::SafetyEventMsg) -> Option<Self> {
        Some(match m.kind {
            0 => SafetyEvent::Limited {
                limit: *Limit::ALL.get(usize::from(m.limit))?,
                joint: usize::from(m.joint).min(NUM_JOINTS - 1),
                wanted: m.wanted,
                sent: m.sent,
            },
            1 => SafetyEvent::RampDone,
            2 => SafetyEvent::Watchdog { silent_s: m.wanted },
            3 => SafetyEvent::Stop,
            4 => SafetyEvent::Stopped,
            5 => SafetyEvent::MocapSilent { silent_s: m.wanted },
            6 => SafetyEvent::MocapBack,
            7 => SafetyEvent::StateSilent { silent_s: m.wanted },
            _ => return None,
        })
    }
}

impl SafetyMode {
    /// The code `hitter/robot_cmd` carries.
    pub fn code(self) -> u8 {
        self as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing() -> RobotState {
        RobotState::standing([0.0, 0.0, 0.76])
    }

    fn ready_command() -> JointCommand {
        let mut c = JointCommand::default();
        for j in 0..NUM_JOINTS {
            c.q[j] = JOINTS[j].default_q;
            c.kp[j] = STANDBY_KP[j];
            c.kd[j] = STANDBY_KD[j];
        }
        c
    }

    /// Runs the layer past its ramp with a steady command.
    fn in_control() -> (Safety, f64) {
        in_control_with(SafetyLimits::default())
    }

    fn in_control_with(limits: SafetyLimits) -> (Safety, f64) {
        let s = standing();
        let mut safety = Safety::new(limits, 0.004, 0.0, &s.q).unwrap();
        let cmd = ready_command();
        let mut out = JointCommand::default();
        let mut t = 0.0;
        while safety.mode() != SafetyMode::Control {
            t += 0.002;
            safety.command_arrived(t);
            safety.tick(t, &s, Some(&cmd), &mut out, &mut |_| {});
            assert!(t < 3.0, "the ramp never ended");
        }
        (safety, t)
    }

    #[test]
    fn ramp_goes_from_the_measured_to_the_ready_pose() {
        let mut s = standing();
        s.q[20] = 1.0; // left elbow away from its ready angle
        let mut safety = Safety::new(SafetyLimits::default(), 0.004, 0.0, &s.q).unwrap();
        let mut out = JointCommand::default();
        safety.tick(0.0, &s, None, &mut out, &mut |_| {});
        assert_eq!(out.q[20], 1.0);
        safety.tick(1.0, &s, None, &mut out, &mut |_| {});
        assert!((out.q[20] - 0.5 * (1.0 + JOINTS[20].default_q)).abs() < 1e-12);
        // Without a controller command it holds the ready pose after the ramp.
        assert_eq!(
            safety.tick(5.0, &s, None, &mut out, &mut |_| {}),
            SafetyMode::Ramp
        );
        assert_eq!(out.q[20], JOINTS[20].default_q);
    }

    #[test]
    fn out_of_limit_targets_are_clamped_and_reported() {
        let (mut safety, t) = in_control();
        let mut cmd = ready_command();
        cmd.q[21] = 100.0;
        let mut events = Vec::new();
        let mut out = JointCommand::default();
        // Held long enough for the rate limit to let the target reach the limit.
        for k in 1..=500 {
            let now = t + 0.002 * k as f64;
            safety.command_arrived(now);
            safety.tick(now, &standing(), Some(&cmd), &mut out, &mut |e| {
                events.push(e)
            });
        }
        let hi = JOINTS[21].upper - SafetyLimits::default().position_margin;
        assert!(out.q[21] <= hi + 1e-12, "{} > {hi}", out.q[21]);
        assert!(events.iter().any(|e| matches!(
            e,
            SafetyEvent::Limited {
                limit: Limit::Position,
                joint: 21,
                ..
            }
        )));
        assert!(safety.counts().position >= 500);
    }

    #[test]
    fn a_silent_controller_is_damped_within_three_periods() {
        let (mut safety, t) = in_control();
        let mut out = JointCommand::default();
        let cmd = ready_command();
        let mut events = Vec::new();
        let mut now = t;
        while safety.mode() == SafetyMode::Control {
            now += 0.002;
            safety.tick(now, &standing(), Some(&cmd), &mut out, &mut |e| {
                events.push(e)
            });
            assert!(now - t < 1.0);
        }
        assert_eq!(safety.mode(), SafetyMode::Damping);
        assert!(
            now - t <= 3.0 * 0.004 + 0.002 + 1e-9,
            "damped after {} s",
            now - t
        );
        assert!(out.kp.iter().all(|&k| k == 0.0) && out.kd.iter().all(|&k| k > 0.0));
        assert!(matches!(events.last(), Some(SafetyEvent::Watchdog { .. })));
        // Latched: a late command does not take the robot back.
        safety.command_arrived(now + 0.002);
        safety.tick(now + 0.002, &standing(), Some(&cmd), &mut out, &mut |_| {});
        assert_eq!(safety.mode(), SafetyMode::Damping);
    }

    #[test]
    fn the_stop_ramp_ends_in_damping() {
        let (mut safety, t) = in_control();
        let cmd = ready_command();
        let mut out = JointCommand::default();
        safety.request_stop(t, &mut |_| {});
        let mut now = t;
        while !safety.stopped() {
            now += 0.002;
            safety.command_arrived(now);
            safety.tick(now, &standing(), Some(&cmd), &mut out, &mut |_| {});
            assert!(now - t < 2.0);
        }
        assert!(out.kp.iter().all(|&k| k == 0.0) && out.kd.iter().all(|&k| k > 0.0));
    }

    #[test]
    fn events_survive_their_message() {
        let events = [
            SafetyEvent::Limited {
                limit: Limit::Torque,
                joint: 22,
                wanted: 40.0,
                sent: 25.0,
            },
            SafetyEvent::RampDone,
            SafetyEvent::Watchdog { silent_s: 0.013 },
            SafetyEvent::Stop,
            SafetyEvent::Stopped,
            SafetyEvent::MocapSilent { silent_s: 0.2 },
            SafetyEvent::MocapBack,
            SafetyEvent::StateSilent { silent_s: 0.051 },
        ];
        for e in events {
            assert_eq!(SafetyEvent::from_message(&e.message(1.0)), Some(e));
        }
    }

    #[test]
    fn a_margin_that_leaves_a_joint_no_range_is_refused() {
        let limits = |position_margin| SafetyLimits {
            position_margin,
            ..SafetyLimits::default()
        };
        let e = limits(0.3).validate(0.004).unwrap_err();
        assert_eq!(e.name, "position_margin");
        assert!(e.to_string().contains("no range"), "{e}");
        assert!(limits(0.25).validate(0.004).is_ok());
    }

    proptest::proptest! {
        /// Any limits the layer accepts give a command inside the joint
        /// limits (a margin wider than a joint's half range once made the
        /// clamp panic; it is refused now).
        #[test]
        fn accepted_limits_never_panic_and_stay_inside_the_joint_limits(
            margin in 0.0f64..0.5,
            rate in 1e-3f64..10.0,
            torque in 0.05f64..10.0,
            q in proptest::collection::vec(-1e3f64..1e3, NUM_JOINTS),
        ) {
            let limits = SafetyLimits {
                position_margin: margin,
                target_rate_scale: rate,
                torque_scale: torque,
                ..SafetyLimits::default()
            };
            if limits.validate(0.004).is_err() {
                proptest::prop_assert!(margin >= 0.26);
                return Ok(());
            }
            let (mut safety, t) = in_control_with(limits);
            let mut cmd = ready_command();
            cmd.q.copy_from_slice(&q);
            let s = standing();
            let mut out = JointCommand::default();
            safety.command_arrived(t + 0.004);
            safety.tick(t + 0.004, &s, Some(&cmd), &mut out, &mut |_| {});
            for (j, spec) in JOINTS.iter().enumerate() {
                proptest::prop_assert!(out.q[j] >= spec.lower && out.q[j] <= spec.upper);
            }
        }

        /// Whatever the controller asks, what goes out is finite, inside the
        /// joint limits, and its PD torque inside the effort limit.
        #[test]
        fn output_is_always_inside_the_limits(
            q in proptest::collection::vec(-1e3f64..1e3, NUM_JOINTS),
            kp in proptest::collection::vec(-1e3f64..1e4, NUM_JOINTS),
            nan_at in 0usize..40,
        ) {
            let (mut safety, t) = in_control();
            let mut cmd = ready_command();
            cmd.q.copy_from_slice(&q);
            cmd.kp.copy_from_slice(&kp);
            if nan_at < NUM_JOINTS {
                cmd.q[nan_at] = f64::NAN;
            }
            let s = standing();
            let mut out = JointCommand::default();
            safety.command_arrived(t + 0.002);
            safety.tick(t + 0.002, &s, Some(&cmd), &mut out, &mut |_| {});
            for (j, spec) in JOINTS.iter().enumerate() {
                proptest::prop_assert!(out.q[j].is_finite() && out.kp[j].is_finite());
                proptest::prop_assert!(out.q[j] >= spec.lower && out.q[j] <= spec.upper);
                let tau = out.tau_ff[j] + out.kp[j] * (out.q[j] - s.q[j]) - out.kd[j] * s.dq[j];
                let effort = spec.effort * SafetyLimits::default().torque_scale;
                proptest::prop_assert!(tau.abs() <= effort + 1e-9, "joint {j}: {tau}");
            }
        }
    }
}
