//! Actions to joint targets, PD, and the interchangeable controllers.

use crate::obs::{ObservationBuilder, RobotState, TaskCommand};
use crate::{Policy, PolicyError};
use g1_model::{JointOrder, JOINTS, NUM_JOINTS};

pub use g1_model::JointCommand;

/// `q* = q_default + action_scale ⊙ a`, per joint, remapped from the policy's
/// order to the SDK order and clamped to the joint limits.
#[derive(Debug, Clone)]
pub struct ActionMap {
    order: JointOrder,
    default_q: [f64; NUM_JOINTS],
    scale: [f64; NUM_JOINTS],
}

impl ActionMap {
    /// `default_q` and `scale` in the policy's joint order `order`.
    pub fn new(order: JointOrder, default_q: [f64; NUM_JOINTS], scale: [f64; NUM_JOINTS]) -> Self {
        Self {
            order,
            default_q,
            scale,
        }
    }

    /// Writes SDK-order position targets for a raw action (policy order).
    pub fn targets(&self, action: &[f32], q: &mut [f64; NUM_JOINTS]) -> Result<(), PolicyError> {
        if action.len() != NUM_JOINTS {
            return Err(PolicyError::Shape {
                what: "action",
                expected: NUM_JOINTS.to_string(),
                found: action.len().to_string(),
            });
        }
        for (i, &a) in action.iter().enumerate() {
            if !a.is_finite() {
                return Err(PolicyError::NonFinite("policy action"));
            }
            let k = self.order.sdk_index(i);
            let j = &JOINTS[k];
            q[k] = (self.default_q[i] + self.scale[i] * a as f64).clamp(j.lower, j.upper);
        }
        Ok(())
    }
}

/// PD torque `τ = kp (q* − q) − kd q̇ + τ_ff`, clamped to the effort limits;
/// usable at any rate.
pub fn pd_torque(
    cmd: &JointCommand,
    q: &[f64; NUM_JOINTS],
    dq: &[f64; NUM_JOINTS],
    tau: &mut [f64; NUM_JOINTS],
) {
    for k in 0..NUM_JOINTS {
        let t = cmd.kp[k] * (cmd.q[k] - q[k]) - cmd.kd[k] * dq[k] + cmd.tau_ff[k];
        let limit = JOINTS[k].effort;
        tau[k] = if t.is_finite() {
            t.clamp(-limit, limit)
        } else {
            0.0
        };
    }
}

/// Why a controller step failed.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The policy's inference or its observation failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// Another controller's own failure (its solver, its model).
    #[error("{controller} controller: {source}")]
    Controller {
        /// The controller's [`Controller::name`].
        controller: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Anything that turns the robot state and the task into joint commands: the
/// MLP policy, the damping safe stop, a model-based striking controller.
pub trait Controller {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Called before the first step and after any interruption.
    fn reset(&mut self, state: &RobotState);
    /// One control step (50 Hz for HITTER's policy). Allocation-free.
    fn step(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<(), ControlError>;
}

/// Safe stop: zero stiffness, damping only, targets at the current position.
#[derive(Debug, Clone)]
pub struct Damping {
    kd: [f64; NUM_JOINTS],
}

impl Damping {
    /// With BeyondMimic's damping gains scaled by `factor` (2 is a firm stop).
    pub fn new(factor: f64) -> Self {
        Self {
            kd: JOINTS.map(|j| j.kd * factor),
        }
    }
}

impl Controller for Damping {
    fn name(&self) -> &str {
        "damping"
    }
    fn reset(&mut self, _state: &RobotState) {}
    fn step(
        &mut self,
        state: &RobotState,
        _task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<(), ControlError> {
        out.q = state.q;
        out.kp = [0.0; NUM_JOINTS];
        out.kd = self.kd;
        out.tau_ff = [0.0; NUM_JOINTS];
        Ok(())
    }
}

/// A loaded policy's inference loop: observation (its metadata's layout,
/// else HITTER's actor observation) → MLP → clipped raw action → joint
/// targets at the policy's own gains, remapped to the SDK order. Shared by
/// [`MlpPolicy`] and [`crate::LocomotionPolicy`]; allocation-free per step.
#[derive(Debug, Clone)]
pub struct PolicyRunner {
    policy: Policy,
    builder: ObservationBuilder,
    map: ActionMap,
    kp: [f64; NUM_JOINTS],
    kd: [f64; NUM_JOINTS],
    /// Raw actions are clipped to ±this (the metadata's `action_clip`).
    clip: f32,
    obs: Vec<f32>,
    action: Vec<f32>,
}

impl PolicyRunner {
    /// Checks the policy takes its observation layout (when it lists
    /// `observation_names`, the same terms in the same order).
    pub fn new(policy: Policy, config: crate::obs::ObsConfig) -> Result<Self, PolicyError> {
        let m = policy.metadata();
        let order = *policy.joint_order();
        let default_q: [f64; NUM_JOINTS] = std::array::from_fn(|i| m.default_joint_pos[i]);
        let builder = ObservationBuilder::for_metadata(config, m)?;
        if policy.mlp().input_dim() != builder.actor_dim() {
            return Err(PolicyError::Metadata {
                origin: m.source.clone(),
                message: format!(
                    "the policy takes {} observations; its layout ({}) has {}",
                    policy.mlp().input_dim(),
                    builder.actor_terms().join(", "),
                    builder.actor_dim()
                ),
            });
        }
        if let Some(names) = &m.observation_names {
            let ours = builder.actor_terms();
            if names.iter().map(String::as_str).ne(ours.iter().copied()) {
                return Err(PolicyError::Metadata {
                    origin: m.source.clone(),
                    message: format!("observation layout mismatch: the policy expects {names:?}, the runtime builds {ours:?}"),
                });
            }
        }
        let scale: [f64; NUM_JOINTS] = std::array::from_fn(|i| m.action_scale[i]);
        let mut kp = [0.0; NUM_JOINTS];
        let mut kd = [0.0; NUM_JOINTS];
        for i in 0..NUM_JOINTS {
            kp[order.sdk_index(i)] = m.joint_stiffness[i];
            kd[order.sdk_index(i)] = m.joint_damping[i];
        }
        Ok(Self {
            map: ActionMap::new(order, default_q, scale),
            obs: vec![0.0; builder.actor_dim()],
            builder,
            kp,
            kd,
            clip: m.action_clip.map_or(f32::MAX, |c| c as f32),
            action: vec![0.0; NUM_JOINTS],
            policy,
        })
    }

    /// One inference: the observation from `state`, `task`, the velocity
    /// command and the gait phase (terms that do not use them ignore them),
    /// then the command for all 29 joints. Allocation-free.
    pub fn step(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        velocity_command: [f64; 3],
        phase: [f64; 2],
        out: &mut JointCommand,
    ) -> Result<(), PolicyError> {
        let inputs = crate::obs::ObsInputs {
            state,
            task,
            velocity_command,
            phase,
            prev_action: &self.action,
        };
        self.builder.write(&inputs, &mut self.obs)?;
        self.policy.mlp_mut().step(&self.obs, &mut self.action)?;
        for a in &mut self.action {
            *a = a.clamp(-self.clip, self.clip);
        }
        self.map.targets(&self.action, &mut out.q)?;
        out.kp = self.kp;
        out.kd = self.kd;
        out.tau_ff = [0.0; NUM_JOINTS];
        Ok(())
    }

    /// Forgets the previous action.
    pub fn reset(&mut self) {
        self.action.fill(0.0);
    }

    /// The observation builder (layout, joint order).
    pub fn observation_builder(&self) -> &ObservationBuilder {
        &self.builder
    }

    /// The last observation the network saw.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// The last raw (clipped) action, policy order.
    pub fn last_action(&self) -> &[f32] {
        &self.action
    }

    /// The policy's PD gains, SDK order.
    pub fn gains(&self) -> (&[f64; NUM_JOINTS], &[f64; NUM_JOINTS]) {
        (&self.kp, &self.kd)
    }

    /// The loaded policy.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
}

/// A trained policy as a controller: observation → MLP → joint targets, with
/// the policy's own gains (remapped to the SDK order).
#[derive(Debug, Clone)]
pub struct MlpPolicy {
    runner: PolicyRunner,
}

impl MlpPolicy {
    /// Checks the policy takes its observation layout (its metadata's, else
    /// HITTER's 104-float actor observation; see [`PolicyRunner::new`]).
    pub fn new(policy: Policy, config: crate::obs::ObsConfig) -> Result<Self, PolicyError> {
        Ok(Self {
            runner: PolicyRunner::new(policy, config)?,
        })
    }

    /// The observation builder (for printing the layout).
    pub fn observation_builder(&self) -> &ObservationBuilder {
        self.runner.observation_builder()
    }

    /// The last raw action (policy order).
    pub fn last_action(&self) -> &[f32] {
        self.runner.last_action()
    }
}

impl Controller for MlpPolicy {
    fn name(&self) -> &str {
        "mlp"
    }
    fn reset(&mut self, _state: &RobotState) {
        self.runner.reset();
    }
    fn step(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<(), ControlError> {
        Ok(self.runner.step(state, task, [0.0; 3], [0.0; 2], out)?)
    }
}
