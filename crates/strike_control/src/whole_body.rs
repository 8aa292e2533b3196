//! The whole-body controller of the floating-base G1: a pretrained locomotion
//! policy owns the legs and the waist's roll and pitch, the striking
//! controller owns the right arm and, slowly, the waist's yaw; the left arm
//! holds its pose.
//!
//! - **Legs and waist**: [`LocomotionPolicy`] at its own 50 Hz; its targets
//!   are held between its steps. It sees the measured state of the legs,
//!   waist and left arm; the striking arm it sees at its default pose and at
//!   rest ([`ArmObservation::Nominal`]): shown the swinging arm, the policy
//!   walked backward against a full forward command and fell (measured in
//!   `docs/simulator.md`). Its velocity command comes from an outer loop on
//!   the planner's base target ([`BaseLoop`]): proportional on the position
//!   error in the pelvis' heading frame, with speed, acceleration and
//!   yaw-rate limits, a dead band (a zero command lets the policy stand
//!   still), and no motion commanded in the last moments before a strike.
//! - **Right arm**: [`StrikeController`] with the waist's yaw only
//!   ([`WholeBodySettings::strike_waist_yaw`], at
//!   [`WholeBodySettings::waist_yaw_velocity_fraction`] of its rate limit: a
//!   faster yaw's reaction throws the robot over), which plans the racket
//!   from the *measured* base pose and waist roll and pitch, so whatever the
//!   legs did not reach, the arm reaches.
//! - **Left arm**: the default pose at the policy's gains.

use crate::{StrikeController, StrikeError, StrikeSettings, ACTIVE};
use g1_model::{JointCommand, RobotState, JOINTS};
use nalgebra::Vector2;
use policy_runtime::control::{ControlError, Controller};
use policy_runtime::locomotion::LOCOMOTION_DT;
use policy_runtime::obs::TaskCommand;
use policy_runtime::LocomotionPolicy;
use serde::{Deserialize, Serialize};

/// SDK indices of the legs.
const LEGS: std::ops::Range<usize> = 0..12;
/// SDK indices of the waist.
const WAIST: std::ops::Range<usize> = 12..15;
/// SDK index of the waist's yaw.
const WAIST_YAW: usize = 12;
/// SDK indices of the right arm.
const RIGHT_ARM: std::ops::Range<usize> = 22..29;
/// SDK indices of the left arm.
const LEFT_ARM: std::ops::Range<usize> = 15..22;

/// The outer loop from the planner's base target to a velocity command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseLoop {
    /// Position gain, 1/s.
    pub gain: f64,
    /// Largest commanded speed, m/s. Gain 4 and 1 m/s (was 2 and 0.6): the
    /// policy walks sideways at well under the command, so a larger one
    /// moves it sooner. Returns of 260 over seeds 1-10 / 11-20 / 21-30:
    /// 179 / 186 / 173 against 166 / 162 / 166, no fall in either.
    pub max_speed: f64,
    /// Largest change of the command, m/s².
    pub max_accel: f64,
    /// Yaw gain toward facing +x, 1/s.
    pub yaw_gain: f64,
    /// Largest yaw-rate command, rad/s.
    pub max_yaw_rate: f64,
    /// Position error under which no motion is commanded, m.
    pub dead_band: f64,
    /// No motion is commanded this close before a strike, s.
    pub quiet_before_strike: f64,
    /// The target is clamped to within this lateral distance of the start,
    /// m: the legs walk sideways at about 0.2 m/s, and every step they take
    /// disturbs the swing, so the arm reaches the rest. Seeds 1-10: 0.6 m
    /// gave 201/260 hits, 0.3 m 212, 0.25 m 221, 0.2 m 216, 0.15 m 197
    /// (held-out seeds 11-20: 0.25 m 205, 0.6 m 200).
    pub max_lateral: f64,
}

impl Default for BaseLoop {
    fn default() -> Self {
        Self {
            gain: 4.0,
            max_speed: 1.0,
            max_accel: 3.0,
            yaw_gain: 1.5,
            max_yaw_rate: 0.5,
            dead_band: 0.03,
            quiet_before_strike: 0.3,
            max_lateral: 0.25,
        }
    }
}

impl BaseLoop {
    /// The velocity command (vx, vy in the pelvis' heading frame, m/s; yaw
    /// rate, rad/s) one policy step after `previous`, toward the task's base
    /// target: its y clamped to within `max_lateral` of `home`, its x held at
    /// home's (the planner's base target stays on the line behind the hit
    /// plane), the pelvis turned back toward +x.
    pub fn command(
        &self,
        previous: [f64; 3],
        home: [f64; 2],
        state: &RobotState,
        task: &TaskCommand,
    ) -> [f64; 3] {
        let target = [
            home[0],
            task.base_target_xy[1].clamp(home[1] - self.max_lateral, home[1] + self.max_lateral),
        ];
        let yaw = yaw_of(state);
        let error = Vector2::new(target[0] - state.base_pos[0], target[1] - state.base_pos[1]);
        // Into the pelvis' heading frame (the policy's command frame).
        let (s, c) = yaw.sin_cos();
        let local = Vector2::new(c * error.x + s * error.y, -s * error.x + c * error.y);
        let striking_soon =
            task.time_to_strike > 0.0 && task.time_to_strike < self.quiet_before_strike;
        let mut wanted = if striking_soon || local.norm() < self.dead_band {
            Vector2::zeros()
        } else {
            local * self.gain
        };
        if wanted.norm() > self.max_speed {
            wanted *= self.max_speed / wanted.norm();
        }
        let dv = self.max_accel * LOCOMOTION_DT;
        let vx = previous[0] + (wanted.x - previous[0]).clamp(-dv, dv);
        let vy = previous[1] + (wanted.y - previous[1]).clamp(-dv, dv);
        let wz = if striking_soon {
            0.0
        } else {
            (-self.yaw_gain * yaw).clamp(-self.max_yaw_rate, self.max_yaw_rate)
        };
        // Small residues read as "stand still" to the policy's clock.
        let tidy = |v: f64| if v.abs() < 0.02 { 0.0 } else { v };
        [tidy(vx), tidy(vy), tidy(wz)]
    }

    fn validate(&self) -> Result<(), StrikeError> {
        let fields = [
            ("gain", self.gain),
            ("max_speed", self.max_speed),
            ("max_accel", self.max_accel),
            ("yaw_gain", self.yaw_gain),
            ("max_yaw_rate", self.max_yaw_rate),
            ("dead_band", self.dead_band),
            ("quiet_before_strike", self.quiet_before_strike),
            ("max_lateral", self.max_lateral),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(StrikeError::WholeBody(format!(
                    "base_loop.{name} = {v} must be finite and non-negative"
                )));
            }
        }
        Ok(())
    }
}

/// What the locomotion policy is shown of the striking arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ArmObservation {
    /// The arm at the policy's default pose, at rest (the legs, waist and
    /// left arm are always measured).
    #[default]
    Nominal,
    /// The arm's measured state.
    Measured,
}

/// Settings of the whole-body controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WholeBodySettings {
    /// The striking controller of the right arm (the kinematic base's
    /// defaults; [`WholeBodySettings::arm`] gives it the waist's yaw or
    /// nothing of the waist, per `strike_waist_yaw`, at
    /// `waist_yaw_velocity_fraction`, and scales its feedback gains by
    /// `feedback_scale`).
    pub strike: StrikeSettings,
    /// The racket reference's position and normal feedback gains are this
    /// many times the striking controller's: the base moves under the arm.
    pub feedback_scale: f64,
    /// The striking controller's `unwind_after`, s: on legs a tangled arm
    /// is unwound at once (seeds 1-10: 50.0% returns instead of 41.9%).
    pub unwind_after: f64,
    /// The outer loop on the base target.
    pub base_loop: BaseLoop,
    /// What the legs' policy sees of the right arm.
    pub arm_observation: ArmObservation,
    /// The striking controller swings the waist's yaw (within
    /// `waist_yaw_velocity_fraction` of its rate limit); the legs' policy
    /// keeps the roll and pitch. On by default: with the striking plane
    /// 0.2 m in front of the pelvis it returned, over seeds 1-10 / 11-20,
    /// 166 / 162 of 260 balls with no fall, against 152 / 142 with the
    /// policy's waist (then with the base loop's gain 2/s and 0.6 m/s;
    /// docs/simulator.md).
    pub strike_waist_yaw: bool,
    /// Fraction of the waist yaw's rate limit the striking controller may
    /// use with `strike_waist_yaw` (the whole-body controller's, in place
    /// of `strike.waist_velocity_fraction`). Default 0.05: seeds 1-10 /
    /// 11-20 at 0.08 returned 173 / 165 with a fall on 11-20, at 0.12 171
    /// with a fall, at 0.2 154 with two.
    pub waist_yaw_velocity_fraction: f64,
    /// What the legs' policy sees of the waist's yaw when the striker owns
    /// it (measured: 17 falls in 260 balls at 0.1; nominal: 1).
    pub waist_yaw_observation: ArmObservation,
    /// The striking controller's `base_feedforward` on legs (in place of
    /// `strike.base_feedforward`). Default 0: the pelvis's motion taken out
    /// of the arm's rates (the kinematic base's 1) returned 169 / 155 of
    /// 260 balls over seeds 1-10 / 11-20 against 179 / 186 without, its
    /// racket nearer the plan but slower to match its velocity
    /// (docs/simulator.md); the feedback gains, `feedback_scale` times the
    /// kinematic base's, already keep the lag small.
    pub base_feedforward: f64,
}

impl Default for WholeBodySettings {
    /// Measured over seeds 1-5 of the protocol (docs/simulator.md): the
    /// arm shown to the policy at rest (measured: 18 of 130 balls hit, 2
    /// falls; nominal: 77, none); feedback x3 against the moving base
    /// (racket 6.6 -> 4.4 cm from the plan).
    fn default() -> Self {
        Self {
            strike: StrikeSettings::default(),
            feedback_scale: 3.0,
            unwind_after: 0.0,
            base_loop: BaseLoop::default(),
            arm_observation: ArmObservation::Nominal,
            strike_waist_yaw: true,
            waist_yaw_velocity_fraction: 0.05,
            waist_yaw_observation: ArmObservation::Nominal,
            base_feedforward: 0.0,
        }
    }
}

impl WholeBodySettings {
    /// The striking controller's settings as the whole-body controller runs them.
    pub fn arm(&self) -> StrikeSettings {
        StrikeSettings {
            use_waist: self.strike_waist_yaw,
            waist_yaw_only: true,
            waist_velocity_fraction: self.waist_yaw_velocity_fraction,
            position_gain: self.strike.position_gain * self.feedback_scale,
            normal_gain: self.strike.normal_gain * self.feedback_scale,
            unwind_after: self.unwind_after,
            base_feedforward: self.base_feedforward,
            ..self.strike
        }
    }
}

/// Legs and waist from a locomotion policy, the right arm from the striking controller.
pub struct WholeBody {
    strike: StrikeController,
    legs: LocomotionPolicy,
    settings: WholeBodySettings,
    /// The policy's command (legs, waist; the left arm's gains), held between its steps.
    legs_command: JointCommand,
    /// Control ticks per policy step, and the count since the last one.
    policy_every: u32,
    ticks: u32,
    /// The velocity command last sent (vx, vy pelvis heading frame; yaw rate).
    velocity: [f64; 3],
    /// Where the base stood at the reset (the lateral clamp's centre).
    home: Option<[f64; 2]>,
    started: bool,
}

/// The pelvis' yaw, rad.
fn yaw_of(state: &RobotState) -> f64 {
    state.base_rotation().euler_angles().2
}

impl WholeBody {
    /// The striking controller and the legs' policy; the control period is
    /// the striking controller's and must divide the policy's 20 ms.
    pub fn new(
        settings: WholeBodySettings,
        mut legs: LocomotionPolicy,
    ) -> Result<Self, StrikeError> {
        settings.base_loop.validate()?;
        if !(settings.feedback_scale.is_finite() && settings.feedback_scale > 0.0) {
            return Err(StrikeError::WholeBody(format!(
                "feedback_scale = {} must be positive",
                settings.feedback_scale
            )));
        }
        let fraction = settings.waist_yaw_velocity_fraction;
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(StrikeError::WholeBody(format!(
                "waist_yaw_velocity_fraction = {fraction} must be in (0, 1]"
            )));
        }
        let mut nominal: Vec<usize> = Vec::new();
        if settings.arm_observation == ArmObservation::Nominal {
            nominal.extend(RIGHT_ARM);
        }
        if settings.strike_waist_yaw && settings.waist_yaw_observation == ArmObservation::Nominal {
            nominal.push(WAIST_YAW);
        }
        legs.set_nominal_joints(&nominal)
            .map_err(|e| StrikeError::WholeBody(e.to_string()))?;
        let ratio = LOCOMOTION_DT / settings.strike.dt;
        if (ratio - ratio.round()).abs() > 1e-6 || ratio.round() < 1.0 {
            return Err(StrikeError::WholeBody(format!(
                "the striking controller's dt {} s must divide the locomotion policy's {LOCOMOTION_DT} s",
                settings.strike.dt
            )));
        }
        Ok(Self {
            strike: StrikeController::new(settings.arm())?,
            legs,
            settings,
            legs_command: JointCommand::default(),
            policy_every: ratio.round() as u32,
            ticks: 0,
            velocity: [0.0; 3],
            home: None,
            started: false,
        })
    }

    /// The velocity command last sent to the legs.
    pub fn velocity_command(&self) -> [f64; 3] {
        self.velocity
    }

    /// The outer loop: the velocity command toward the task's base target.
    fn base_command(&mut self, state: &RobotState, task: &TaskCommand) -> [f64; 3] {
        let home = *self
            .home
            .get_or_insert([state.base_pos[0], state.base_pos[1]]);
        self.settings
            .base_loop
            .command(self.velocity, home, state, task)
    }
}

impl Controller for WholeBody {
    fn name(&self) -> &str {
        "whole_body"
    }

    fn reset(&mut self, state: &RobotState) {
        self.strike.reset(state);
        self.legs.reset();
        self.ticks = 0;
        self.velocity = [0.0; 3];
        self.home
            .get_or_insert([state.base_pos[0], state.base_pos[1]]);
        self.started = true;
    }

    fn step(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<(), ControlError> {
        if !self.started {
            self.reset(state);
        }
        self.strike.step(state, task, out)?;
        if self.ticks.is_multiple_of(self.policy_every) {
            self.velocity = self.base_command(state, task);
            self.legs
                .step(state, self.velocity, &mut self.legs_command)?;
        }
        self.ticks = self.ticks.wrapping_add(1);
        // Legs and waist from the policy, the left arm held at its default
        // pose at the policy's gains; the right arm stays the striker's.
        let striker_yaw = self.settings.strike_waist_yaw;
        for j in LEGS.chain(WAIST).chain(LEFT_ARM) {
            if striker_yaw && j == WAIST_YAW {
                continue;
            }
            out.q[j] = if LEFT_ARM.contains(&j) {
                JOINTS[j].default_q
            } else {
                self.legs_command.q[j]
            };
            out.kp[j] = self.legs_command.kp[j];
            out.kd[j] = self.legs_command.kd[j];
            out.tau_ff[j] = 0.0;
        }
        debug_assert!(ACTIVE[3..].iter().all(|j| RIGHT_ARM.contains(j)));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(target_y: f64, time_to_strike: f64) -> TaskCommand {
        TaskCommand {
            base_target_xy: [-1.77, target_y],
            racket_pos: [-1.37, target_y - 0.3, 0.2],
            racket_vel: [2.0, 0.0, 0.5],
            time_to_strike,
        }
    }

    #[test]
    fn the_base_loop_walks_toward_the_target_within_its_limits() {
        let l = BaseLoop::default();
        let home = [-1.77, 0.0];
        let state = RobotState::standing([-1.77, 0.0, 0.0]);
        // A target 0.3 m to the left: +vy, ramped by the acceleration limit.
        let mut v = [0.0; 3];
        v = l.command(v, home, &state, &task(0.3, 0.8));
        assert!((v[1] - l.max_accel * LOCOMOTION_DT).abs() < 1e-12, "{v:?}");
        for _ in 0..50 {
            v = l.command(v, home, &state, &task(0.3, 0.8));
        }
        let reach = 0.3f64.min(l.max_lateral);
        assert!(
            (v[1] - l.max_speed.min(reach * l.gain)).abs() < 1e-9,
            "{v:?}"
        );
        assert_eq!(v[0], 0.0);
        // Quiet just before the strike, and inside the dead band.
        assert_eq!(
            l.command(v, home, &state, &task(0.3, 0.05))[..2],
            [v[0], v[1] - 0.06]
        );
        assert_eq!(
            l.command([0.0; 3], home, &state, &task(0.01, 0.8)),
            [0.0; 3]
        );
        // A target beyond max_lateral is clamped; a turned pelvis is turned back.
        let mut turned = state;
        let q = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.4);
        turned.base_quat_wxyz = [q.w, q.i, q.j, q.k];
        let w = l.command([0.0; 3], home, &turned, &task(5.0, 0.8));
        assert!((w[2] + l.max_yaw_rate).abs() < 1e-12, "{w:?}");
        // In the heading frame, the world's +y is ahead and to the left of a pelvis turned left.
        assert!(w[0] > 0.0 && w[1] > 0.0, "{w:?}");
    }
}
