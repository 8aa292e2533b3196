//! The controller node: robot state and strike commands in, joint commands
//! out, with a deadline on its inputs.

use crate::task::TaskTracker;
use g1_model::{JointCommand, RobotState};
use messages::StrikeMsg;
use policy_runtime::LocomotionPolicy;
use policy_runtime::{ControlError, Controller, Damping, PolicyError};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use strike_control::{StrikeController, StrikeSettings, WholeBody, WholeBodySettings};

/// A trained policy's control period: HITTER runs its policy at 50 Hz.
pub const POLICY_DT: f64 = 0.02;

/// Why a controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The model controller's settings or model.
    #[error("the model controller: {0}")]
    Model(#[source] strike_control::StrikeError),
    /// Loading or checking a trained policy.
    #[error("the policy {path}: {source}")]
    Policy {
        path: PathBuf,
        #[source]
        source: PolicyError,
    },
    /// A deadline that is not a positive duration.
    #[error("the controller's input deadline must be positive and finite, got {0} s")]
    Deadline(f64),
}

/// Which controller plays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerSpec {
    /// The model-based striking controller (no training needed).
    Model(Box<StrikeSettings>),
    /// On the floating base: holosoma's locomotion policy (`legs`, an ONNX
    /// file, see `policy_runtime::locomotion`) on the legs and waist, the
    /// model striking controller on the right arm.
    WholeBody {
        settings: Box<WholeBodySettings>,
        legs: PathBuf,
    },
    /// A trained ONNX policy through `policy_runtime` (104-float HITTER
    /// actor observation, 29 actions), at [`POLICY_DT`]; `metadata` is an
    /// optional TOML sidecar.
    Policy {
        path: PathBuf,
        metadata: Option<PathBuf>,
    },
}

impl ControllerSpec {
    /// The control period, s.
    pub fn dt(&self) -> f64 {
        match self {
            ControllerSpec::Model(settings) => settings.dt,
            ControllerSpec::WholeBody { settings, .. } => settings.strike.dt,
            ControllerSpec::Policy { .. } => POLICY_DT,
        }
    }

    /// The name the controller reports (`model`, `whole_body` or `mlp`).
    pub fn name(&self) -> &'static str {
        match self {
            ControllerSpec::Model(_) => "model",
            ControllerSpec::WholeBody { .. } => "whole_body",
            ControllerSpec::Policy { .. } => "mlp",
        }
    }

    /// Loads the controller.
    pub fn build(&self) -> Result<Box<dyn Controller>, NodeError> {
        Ok(match self {
            ControllerSpec::Model(settings) => {
                Box::new(StrikeController::new(**settings).map_err(NodeError::Model)?)
            }
            ControllerSpec::WholeBody { settings, legs } => {
                let policy =
                    LocomotionPolicy::holosoma(legs).map_err(|source| NodeError::Policy {
                        path: legs.clone(),
                        source,
                    })?;
                Box::new(WholeBody::new(**settings, policy).map_err(NodeError::Model)?)
            }
            ControllerSpec::Policy { path, metadata } => {
                let policy_error = |source| NodeError::Policy {
                    path: path.clone(),
                    source,
                };
                let policy = policy_runtime::Policy::load(
                    path,
                    metadata.as_deref(),
                    policy_runtime::WeightPrecision::F32,
                )
                .map_err(policy_error)?;
                let mlp = policy_runtime::MlpPolicy::new(policy, Default::default())
                    .map_err(policy_error)?;
                Box::new(mlp)
            }
        })
    }
}

/// What a [`ControllerNode`] did on one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tick {
    /// The first state: the controller was reset on it, the command holds
    /// the default pose with zero gains (an acknowledgement).
    Started,
    /// The controller computed the command.
    Controlled,
    /// The strike commands went stale: damping only.
    Damping,
}

/// A controller and its task: strike commands are observed as they arrive,
/// each robot state is answered with a joint command. When no strike command
/// has arrived for longer than the deadline (in the states' clock) the
/// planner is taken to be gone and the node damps ([`Damping`], kp 0) until
/// commands flow again, when the controller restarts from the measured state.
pub struct ControllerNode {
    controller: Box<dyn Controller>,
    damping: Damping,
    tasks: Option<TaskTracker>,
    deadline: Option<f64>,
    last_strike_t: Option<f64>,
    damped: bool,
}

impl ControllerNode {
    /// `deadline`: the longest gap, s, between the latest strike command and
    /// a robot state before the node damps; `None` never damps (lock-step
    /// rehearsal, where a missing answer is an error of its own).
    pub fn new(controller: Box<dyn Controller>, deadline: Option<f64>) -> Result<Self, NodeError> {
        if let Some(d) = deadline.filter(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(NodeError::Deadline(d));
        }
        Ok(Self {
            controller,
            damping: Damping::new(2.0),
            tasks: None,
            deadline,
            last_strike_t: None,
            damped: false,
        })
    }

    /// The controller's name.
    pub fn name(&self) -> &str {
        self.controller.name()
    }

    /// Starts the controller from the robot's state (before the first tick,
    /// or to start over).
    pub fn reset(&mut self, state: &RobotState) {
        self.controller.reset(state);
        self.tasks = Some(TaskTracker::new([state.base_pos[0], state.base_pos[1]]));
        self.damped = false;
    }

    /// Takes the planner's answer to one mocap frame.
    pub fn observe(&mut self, strike: &StrikeMsg) {
        self.last_strike_t = Some(strike.t);
        if let Some(tasks) = &mut self.tasks {
            tasks.observe(strike);
        }
    }

    /// The base target of the task (where the legs should take the robot).
    pub fn base_target(&self) -> Option<[f64; 2]> {
        self.tasks.as_ref().map(TaskTracker::base_target)
    }

    /// Answers the robot state at time `t`. Allocation-free.
    pub fn process(
        &mut self,
        t: f64,
        state: &RobotState,
        out: &mut JointCommand,
    ) -> Result<Tick, ControlError> {
        let Some(tasks) = &mut self.tasks else {
            self.reset(state);
            return Ok(Tick::Started);
        };
        let stale = match (self.deadline, self.last_strike_t) {
            (None, _) => false,
            (Some(_), None) => false,
            (Some(d), Some(last)) => t - last > d,
        };
        if stale {
            self.damped = true;
            let task = tasks.task(t);
            self.damping.step(state, &task, out)?;
            return Ok(Tick::Damping);
        }
        if self.damped {
            // Commands are back: restart from where the robot is now.
            self.damped = false;
            self.controller.reset(state);
        }
        let task = tasks.task(t);
        self.controller.step(state, &task, out)?;
        Ok(Tick::Controlled)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use policy_runtime::TaskCommand;

    /// Holds the ready pose with fixed gains; counts its steps and resets.
    struct Hold {
        steps: usize,
        resets: usize,
    }

    impl Controller for Hold {
        fn name(&self) -> &str {
            "hold"
        }
        fn reset(&mut self, _state: &RobotState) {
            self.resets += 1;
        }
        fn step(
            &mut self,
            _state: &RobotState,
            _task: &TaskCommand,
            out: &mut JointCommand,
        ) -> Result<(), ControlError> {
            self.steps += 1;
            out.kp = [40.0; g1_model::NUM_JOINTS];
            Ok(())
        }
    }

    fn strike_at(t: f64) -> StrikeMsg {
        StrikeMsg {
            t,
            ..Default::default()
        }
    }

    #[test]
    fn stale_strike_commands_damp_and_fresh_ones_restart_the_controller() {
        let hold = Box::new(Hold {
            steps: 0,
            resets: 0,
        });
        let mut node = ControllerNode::new(hold, Some(0.06)).unwrap();
        let state = RobotState::standing([-1.8, 0.0, 0.76]);
        let mut out = JointCommand::default();
        assert_eq!(node.process(0.0, &state, &mut out).unwrap(), Tick::Started);
        node.observe(&strike_at(0.0));
        assert_eq!(
            node.process(0.02, &state, &mut out).unwrap(),
            Tick::Controlled
        );
        assert_eq!(out.kp[0], 40.0);
        // Three control periods without a strike command: damping.
        assert_eq!(node.process(0.08, &state, &mut out).unwrap(), Tick::Damping);
        assert!(out.kp.iter().all(|&k| k == 0.0), "{:?}", out.kp);
        assert!(out.kd.iter().all(|&k| k > 0.0));
        assert_eq!(out.q, state.q, "damping targets the measured pose");
        node.observe(&strike_at(0.09));
        assert_eq!(
            node.process(0.10, &state, &mut out).unwrap(),
            Tick::Controlled
        );
        assert_eq!(out.kp[0], 40.0);
    }

    #[test]
    fn no_deadline_never_damps_and_bad_deadlines_are_refused() {
        let hold = || {
            Box::new(Hold {
                steps: 0,
                resets: 0,
            })
        };
        let mut node = ControllerNode::new(hold(), None).unwrap();
        let state = RobotState::standing([-1.8, 0.0, 0.76]);
        let mut out = JointCommand::default();
        node.process(0.0, &state, &mut out).unwrap();
        node.observe(&strike_at(0.0));
        assert_eq!(
            node.process(100.0, &state, &mut out).unwrap(),
            Tick::Controlled
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                ControllerNode::new(hold(), Some(bad)),
                Err(NodeError::Deadline(_))
            ));
        }
    }
}
