//! A pretrained locomotion policy: a velocity command in, joint targets for
//! the whole body out, with the gait-phase clock such policies are trained on.
//!
//! The policy this project walks with is holosoma's `ppo_g1_29dof.onnx`
//! (PyPI `holosoma-inference==0.1.3`, Amazon FAR, Apache-2.0 per its
//! repository): 100 observations (its layout and the facts its ONNX file
//! lacks are in [`HOLOSOMA_SIDECAR`]), 29 actions, 50 Hz,
//! `q* = default + 0.25 · clip(a, ±100)`. `scripts/fetch-policy` puts it in
//! the cache folder ([`holosoma_policy_path`]); it is never committed.

use crate::control::PolicyRunner;
use crate::obs::{ObservationBuilder, RobotState, TaskCommand};
use crate::{JointCommand, Policy, PolicyError, WeightPrecision};
use g1_model::NUM_JOINTS;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// holosoma's sidecar: layout, default pose, action scale and clip, gait period.
pub const HOLOSOMA_SIDECAR: &str = include_str!("../policies/holosoma_ppo_g1_29dof.toml");
/// The sidecar's name in messages.
pub const HOLOSOMA_SIDECAR_NAME: &str = "policy_runtime/policies/holosoma_ppo_g1_29dof.toml";
/// The policy file's name in the cache folder.
pub const HOLOSOMA_FILE: &str = "holosoma-inference-0.1.3/ppo_g1_29dof.onnx";
/// The policy's control period, s.
pub const LOCOMOTION_DT: f64 = 0.02;

/// Where `scripts/fetch-policy` puts the policy: `$HITTER_LOCOMOTION_POLICY`
/// if set, else [`HOLOSOMA_FILE`] in `$HITTER_CACHE`, `$XDG_CACHE_HOME/hitter`
/// or `~/.cache/hitter`.
pub fn holosoma_policy_path() -> PathBuf {
    if let Some(p) = std::env::var_os("HITTER_LOCOMOTION_POLICY") {
        return PathBuf::from(p);
    }
    let cache = std::env::var_os("HITTER_CACHE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("XDG_CACHE_HOME").map(|d| PathBuf::from(d).join("hitter")))
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/hitter")))
        .unwrap_or_else(|| PathBuf::from(".cache/hitter"));
    cache.join(HOLOSOMA_FILE)
}

/// The two feet's gait phases as holosoma advances them: `wrap(φ + 2π dt /
/// period)` into [−π, π) every step; both held at π while the command is
/// zero (|v| < 0.01 and |ω| < 0.01), restarting at (0, π) when it is not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitPhase {
    phase: [f64; 2],
    step: f64,
    standing: bool,
}

impl GaitPhase {
    /// A clock of `period` s advanced every `dt` s.
    pub fn new(period: f64, dt: f64) -> Self {
        Self {
            phase: [0.0, PI],
            step: 2.0 * PI * dt / period,
            standing: false,
        }
    }

    /// Back to the start: left foot at 0, right at π.
    pub fn reset(&mut self) {
        self.phase = [0.0, PI];
        self.standing = false;
    }

    /// One step under `command` (vx, vy, ωz); call before building the observation.
    pub fn advance(&mut self, command: [f64; 3]) {
        for p in &mut self.phase {
            // np.fmod as holosoma: the sign of the dividend (never negative here).
            *p = (*p + self.step + PI) % (2.0 * PI) - PI;
        }
        let still = command[0].hypot(command[1]) < 0.01 && command[2].abs() < 0.01;
        if still {
            self.phase = [PI, PI];
            self.standing = true;
        } else if self.standing {
            self.phase = [0.0, PI];
            self.standing = false;
        }
    }

    /// The phases, rad.
    pub fn phase(&self) -> [f64; 2] {
        self.phase
    }
}

/// A locomotion policy as a whole-body joint command source.
#[derive(Debug, Clone)]
pub struct LocomotionPolicy {
    runner: PolicyRunner,
    clock: GaitPhase,
    /// Joints the policy is shown at their default pose, at rest (SDK order).
    nominal: [bool; NUM_JOINTS],
    /// The default pose, SDK order.
    default_sdk: [f64; NUM_JOINTS],
}

/// The task a locomotion policy's observation ignores.
const NO_TASK: TaskCommand = TaskCommand {
    base_target_xy: [0.0; 2],
    racket_pos: [0.0; 3],
    racket_vel: [0.0; 3],
    time_to_strike: -1.0,
};

impl LocomotionPolicy {
    /// A policy whose metadata gives its observation layout (and a gait
    /// period when the layout has phase terms), stepped every `dt` s.
    pub fn new(policy: Policy, dt: f64) -> Result<Self, PolicyError> {
        let m = policy.metadata();
        let bad = |message: String| PolicyError::Metadata {
            origin: m.source.clone(),
            message,
        };
        let Some(layout) = policy.observation_layout()? else {
            return Err(bad("a locomotion policy needs its observation layout (`[[observation]]` in the sidecar)".into()));
        };
        if layout.needs_task() {
            return Err(bad(format!(
                "a locomotion policy's observation cannot use the planner's task; layout: {}",
                layout.names().join(", ")
            )));
        }
        let period = match (layout.has_phase(), m.gait_period) {
            (true, None) => {
                return Err(bad(
                    "the layout has gait-phase terms but no `gait_period`".into()
                ))
            }
            (_, p) => p.unwrap_or(1.0),
        };
        let default_q: [f64; NUM_JOINTS] = std::array::from_fn(|i| m.default_joint_pos[i]);
        let default_sdk = policy.joint_order().to_sdk(&default_q);
        Ok(Self {
            runner: PolicyRunner::new(policy, Default::default())?,
            clock: GaitPhase::new(period, dt),
            nominal: [false; NUM_JOINTS],
            default_sdk,
        })
    }

    /// holosoma's `ppo_g1_29dof.onnx` at `path` with [`HOLOSOMA_SIDECAR`].
    /// A missing file is an error that says how to fetch it.
    pub fn holosoma(path: &Path) -> Result<Self, PolicyError> {
        if !path.is_file() {
            return Err(PolicyError::Input {
                origin: path.display().to_string(),
                message: "the locomotion policy is not there; fetch it with `scripts/fetch-policy` (pip download holosoma-inference==0.1.3 into the cache folder), or point HITTER_LOCOMOTION_POLICY at ppo_g1_29dof.onnx".into(),
            });
        }
        let policy = Policy::load_with_sidecar_text(
            path,
            Some((HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME)),
            WeightPrecision::F32,
        )?;
        Self::new(policy, LOCOMOTION_DT)
    }

    /// Shows the policy these joints (SDK indices) at its default pose and at
    /// rest instead of their measured state: for joints another controller
    /// moves far outside what the policy was trained to see (the striking
    /// arm; see `strike_control::whole_body`). Every other joint is measured.
    pub fn set_nominal_joints(&mut self, joints: &[usize]) -> Result<(), PolicyError> {
        let mut nominal = [false; NUM_JOINTS];
        for &j in joints {
            *nominal.get_mut(j).ok_or(PolicyError::Shape {
                what: "nominal joint index",
                expected: format!("< {NUM_JOINTS}"),
                found: j.to_string(),
            })? = true;
        }
        self.nominal = nominal;
        Ok(())
    }

    /// Starts over: zero previous action, the clock at its start.
    pub fn reset(&mut self) {
        self.runner.reset();
        self.clock.reset();
    }

    /// One policy step: advances the clock under `command` (vx, vy in the
    /// pelvis frame, m/s; yaw rate, rad/s), builds the observation from the
    /// state (the nominal joints at rest), runs the network and writes
    /// targets and the policy's gains for all 29 joints. Allocation-free.
    pub fn step(
        &mut self,
        state: &RobotState,
        command: [f64; 3],
        out: &mut JointCommand,
    ) -> Result<(), PolicyError> {
        self.clock.advance(command);
        let mut seen = *state;
        for (j, _) in self.nominal.iter().enumerate().filter(|(_, n)| **n) {
            seen.q[j] = self.default_sdk[j];
            seen.dq[j] = 0.0;
        }
        self.runner
            .step(&seen, &NO_TASK, command, self.clock.phase(), out)
    }

    /// The last observation the network saw.
    pub fn observation(&self) -> &[f32] {
        self.runner.observation()
    }

    /// The last raw (clipped) action, policy order.
    pub fn last_action(&self) -> &[f32] {
        self.runner.last_action()
    }

    /// The observation builder (layout, joint order).
    pub fn observation_builder(&self) -> &ObservationBuilder {
        self.runner.observation_builder()
    }

    /// The gait clock.
    pub fn clock(&self) -> &GaitPhase {
        &self.clock
    }

    /// The policy's PD gains, SDK order.
    pub fn gains(&self) -> (&[f64; NUM_JOINTS], &[f64; NUM_JOINTS]) {
        self.runner.gains()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_wraps_holds_while_standing_and_restarts() {
        let mut c = GaitPhase::new(1.0, 0.02);
        c.advance([0.5, 0.0, 0.0]);
        assert!((c.phase()[0] - 2.0 * PI / 50.0).abs() < 1e-12);
        // The right foot crosses π and wraps to −π + step.
        assert!((c.phase()[1] - (-PI + 2.0 * PI / 50.0)).abs() < 1e-12);
        for _ in 0..200 {
            c.advance([0.5, 0.0, 0.0]);
            assert!(c.phase().iter().all(|p| (-PI..PI).contains(p)));
        }
        c.advance([0.0, 0.005, 0.0]);
        assert_eq!(c.phase(), [PI, PI]);
        c.advance([0.0, 0.0, 0.3]);
        assert_eq!(c.phase(), [0.0, PI]);
    }

    #[test]
    fn the_sidecar_parses_to_a_100_float_layout() {
        let m = crate::PolicyMetadata::resolve(
            &[
                (
                    "dof_names".into(),
                    format!("{:?}", g1_model::JOINTS.map(|j| j.name)),
                ),
                ("kp".into(), format!("{:?}", g1_model::JOINTS.map(|j| j.kp))),
                ("kd".into(), format!("{:?}", g1_model::JOINTS.map(|j| j.kd))),
            ],
            Some((HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME)),
            "test",
        )
        .unwrap();
        assert!(m.validate(29).is_ok());
        assert_eq!(m.action_scale, vec![0.25; 29]);
        let layout = crate::ObsLayout::from_specs(m.observation.as_deref().unwrap(), "t").unwrap();
        assert_eq!(layout.dim(), 100);
        let mut sorted = layout.names();
        sorted.sort();
        assert_eq!(
            sorted,
            layout.names(),
            "holosoma concatenates in sorted order"
        );
    }
}
