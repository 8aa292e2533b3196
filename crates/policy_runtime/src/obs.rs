//! HITTER's observation vectors (Table I), built in the runtime's exact layout.
//!
//! Actor (104 floats), in order: base angular velocity (3, body frame),
//! projected gravity (3, body frame), base forward vector xy (2, world), target
//! base position minus base position xy (2, world), target racket position
//! relative to the base (3, world axes), target racket velocity (3), time to
//! strike (1), joint positions (29, minus the default pose unless configured
//! otherwise), joint velocities (29), previous action (29); joints in the
//! policy's order. The critic appends base linear velocity (3, world), body
//! poses (7 per body: position, quaternion w x y z), time left in the episode
//! (1), reference joint positions and velocities (29 + 29).
//!
//! Every term has a configurable scale and optional clip (applied as
//! `clip(scale · value)`), and every slot a name (see
//! [`ObservationBuilder::actor_names`]).

use crate::layout::{ObsLayout, TermKind};
use crate::PolicyError;
use g1_model::{JointOrder, NUM_JOINTS};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

pub use g1_model::RobotState;

/// The task the policy is given (HITTER's command), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskCommand {
    pub base_target_xy: [f64; 2],
    pub racket_pos: [f64; 3],
    pub racket_vel: [f64; 3],
    pub time_to_strike: f64,
}

/// Everything an observation term may be computed from.
#[derive(Debug, Clone, Copy)]
pub struct ObsInputs<'a> {
    pub state: &'a RobotState,
    /// The planner's task (terms that do not use it ignore it).
    pub task: &'a TaskCommand,
    /// Locomotion command: vx, vy (pelvis frame, m/s), yaw rate (rad/s).
    pub velocity_command: [f64; 3],
    /// The two feet's gait phases, rad.
    pub phase: [f64; 2],
    /// The previous raw action, policy order.
    pub prev_action: &'a [f32],
}

/// Scale and clip of one term.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Term {
    pub scale: f64,
    pub clip: Option<f64>,
}

impl Default for Term {
    fn default() -> Self {
        Self {
            scale: 1.0,
            clip: None,
        }
    }
}

/// Per-term configuration (TOML tables named like the terms).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObsConfig {
    pub base_ang_vel: Term,
    pub projected_gravity: Term,
    pub base_forward_xy: Term,
    pub base_target_delta_xy: Term,
    pub racket_target_pos: Term,
    pub racket_target_vel: Term,
    pub time_to_strike: Term,
    pub joint_pos: Term,
    pub joint_vel: Term,
    pub actions: Term,
    pub base_lin_vel: Term,
    pub body_poses: Term,
    pub time_left: Term,
    pub ref_joint_pos: Term,
    pub ref_joint_vel: Term,
    /// Joint positions relative to the default pose (Isaac Lab's `joint_pos_rel`). Default true.
    pub joint_pos_relative: bool,
    /// Bodies whose poses the critic sees, in order.
    pub critic_bodies: Vec<String>,
}

impl Default for ObsConfig {
    fn default() -> Self {
        let t = Term::default();
        Self {
            base_ang_vel: t,
            projected_gravity: t,
            base_forward_xy: t,
            base_target_delta_xy: t,
            racket_target_pos: t,
            racket_target_vel: t,
            time_to_strike: t,
            joint_pos: t,
            joint_vel: t,
            actions: t,
            base_lin_vel: t,
            body_poses: t,
            time_left: t,
            ref_joint_pos: t,
            ref_joint_vel: t,
            joint_pos_relative: true,
            critic_bodies: [
                "pelvis",
                "torso_link",
                "right_wrist_yaw_link",
                "left_wrist_yaw_link",
                "left_ankle_roll_link",
                "right_ankle_roll_link",
            ]
            .map(String::from)
            .to_vec(),
        }
    }
}

/// Size of HITTER's actor observation.
pub const ACTOR_DIM: usize = 104;

/// Privileged critic inputs beyond the robot state.
#[derive(Debug, Clone, Copy)]
pub struct CriticExtras<'a> {
    /// One pose per `critic_bodies` entry: x, y, z, qw, qx, qy, qz.
    pub body_poses: &'a [[f64; 7]],
    pub time_left: f64,
    /// Reference joint positions and velocities, SDK order.
    pub ref_q: &'a [f64; NUM_JOINTS],
    pub ref_dq: &'a [f64; NUM_JOINTS],
}

/// Builds observation vectors for one joint order.
#[derive(Debug, Clone)]
pub struct ObservationBuilder {
    config: ObsConfig,
    /// The actor's terms (HITTER's Table I unless the policy gives its own).
    layout: ObsLayout,
    /// The policy's joint order.
    order: JointOrder,
    /// Default joint positions in policy order.
    default_q: [f64; NUM_JOINTS],
    joint_names: [String; NUM_JOINTS],
}

struct Writer<'a> {
    out: &'a mut [f32],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, term: &Term, v: f64) {
        let mut x = term.scale * v;
        if let Some(c) = term.clip {
            x = x.clamp(-c, c);
        }
        self.out[self.at] = x as f32;
        self.at += 1;
    }
}

impl ObservationBuilder {
    /// A builder for a policy with joint order `order` and its default pose
    /// (in that order).
    pub fn new(config: ObsConfig, order: JointOrder, default_q: [f64; NUM_JOINTS]) -> Self {
        let joint_names = order.names().map(str::to_string);
        Self {
            layout: ObsLayout::hitter_actor(&config),
            config,
            order,
            default_q,
            joint_names,
        }
    }

    /// The builder a policy with `metadata` is given its observations by:
    /// its joint order and default pose, and its layout (HITTER's actor
    /// observation unless the metadata gives one). The deployed runtime
    /// ([`crate::PolicyRunner`]) and the training environment both build
    /// theirs here, so they cannot disagree.
    pub fn for_metadata(
        config: ObsConfig,
        metadata: &crate::PolicyMetadata,
    ) -> Result<Self, PolicyError> {
        let order = metadata.validate(NUM_JOINTS)?;
        let default_q: [f64; NUM_JOINTS] = std::array::from_fn(|i| metadata.default_joint_pos[i]);
        let mut builder = Self::new(config, order, default_q);
        if let Some(specs) = metadata.observation.as_deref() {
            builder = builder.with_layout(ObsLayout::from_specs(specs, &metadata.source)?);
        }
        Ok(builder)
    }

    /// A builder for another actor layout (a locomotion policy's).
    pub fn with_layout(mut self, layout: ObsLayout) -> Self {
        self.layout = layout;
        self
    }

    /// The actor's layout.
    pub fn layout(&self) -> &ObsLayout {
        &self.layout
    }

    /// Size of the actor observation.
    pub fn actor_dim(&self) -> usize {
        self.layout.dim()
    }

    /// A joint order with the G1's default pose.
    pub fn g1(config: ObsConfig, order: JointOrder) -> Self {
        let default_q = order.from_sdk(&g1_model::JOINTS.map(|j| j.default_q));
        Self::new(config, order, default_q)
    }

    /// The Isaac Lab joint order with the G1 defaults.
    pub fn isaac_g1(config: ObsConfig) -> Self {
        Self::g1(config, JointOrder::isaac())
    }

    pub fn config(&self) -> &ObsConfig {
        &self.config
    }

    /// Size of the critic observation.
    pub fn critic_dim(&self) -> usize {
        self.actor_dim() + 3 + 7 * self.config.critic_bodies.len() + 1 + 2 * NUM_JOINTS
    }

    /// The actor's term names (what a policy's `observation_names` should list).
    pub fn actor_terms(&self) -> Vec<&str> {
        self.layout.names()
    }

    /// A name for every actor slot, e.g. `joint_pos[right_elbow_joint]`.
    pub fn actor_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(self.actor_dim());
        for t in self.layout.terms() {
            let term = &t.name;
            match t.kind.size() {
                NUM_JOINTS => names.extend(self.joint_names.iter().map(|j| format!("{term}[{j}]"))),
                1 => names.push(term.to_string()),
                2 if matches!(t.kind, TermKind::SinPhase | TermKind::CosPhase) => {
                    names.extend(["left", "right"].map(|a| format!("{term}.{a}")))
                }
                2 => names.extend(["x", "y"].map(|a| format!("{term}.{a}"))),
                _ => names.extend(["x", "y", "z"].map(|a| format!("{term}.{a}"))),
            }
        }
        names
    }

    /// A name for every critic slot.
    pub fn critic_names(&self) -> Vec<String> {
        let mut names = self.actor_names();
        names.extend(["x", "y", "z"].map(|a| format!("base_lin_vel.{a}")));
        for b in &self.config.critic_bodies {
            names.extend(
                ["x", "y", "z", "qw", "qx", "qy", "qz"].map(|a| format!("body_pose[{b}].{a}")),
            );
        }
        names.push("time_left".into());
        names.extend(
            self.joint_names
                .iter()
                .map(|j| format!("ref_joint_pos[{j}]")),
        );
        names.extend(
            self.joint_names
                .iter()
                .map(|j| format!("ref_joint_vel[{j}]")),
        );
        names
    }

    /// Writes the actor observation into `out` ([`Self::actor_dim`] floats;
    /// 104 for HITTER's). `prev_action` is the previous raw policy output
    /// (policy order). Allocation-free.
    pub fn actor(
        &self,
        state: &RobotState,
        task: &TaskCommand,
        prev_action: &[f32],
        out: &mut [f32],
    ) -> Result<(), PolicyError> {
        self.write(
            &ObsInputs {
                state,
                task,
                velocity_command: [0.0; 3],
                phase: [0.0; 2],
                prev_action,
            },
            out,
        )
    }

    /// Writes the actor observation of any layout from its inputs. Allocation-free.
    pub fn write(&self, inputs: &ObsInputs<'_>, out: &mut [f32]) -> Result<(), PolicyError> {
        let ObsInputs {
            state,
            task,
            velocity_command: cmd,
            phase,
            prev_action,
        } = *inputs;
        check_len("actor observation", out.len(), self.actor_dim())?;
        check_len("previous action", prev_action.len(), NUM_JOINTS)?;
        check_finite(state, task)?;
        if !(cmd.iter().chain(&phase).all(|v| v.is_finite())) {
            return Err(PolicyError::NonFinite("velocity command or gait phase"));
        }
        let [w, x, y, z] = state.base_quat_wxyz;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let bp = state.base_pos;
        let mut wr = Writer { out, at: 0 };
        for t in self.layout.terms() {
            let term = &t.term;
            match t.kind {
                TermKind::BaseAngVel => state.base_ang_vel.iter().for_each(|v| wr.put(term, *v)),
                TermKind::ProjectedGravity => q
                    .inverse_transform_vector(&Vector3::new(0.0, 0.0, -1.0))
                    .iter()
                    .for_each(|v| wr.put(term, *v)),
                TermKind::BaseForwardXy => {
                    let forward = q.transform_vector(&Vector3::x());
                    wr.put(term, forward.x);
                    wr.put(term, forward.y);
                }
                TermKind::BaseTargetDeltaXy => {
                    (0..2).for_each(|i| wr.put(term, task.base_target_xy[i] - bp[i]))
                }
                TermKind::RacketTargetPos => {
                    (0..3).for_each(|i| wr.put(term, task.racket_pos[i] - bp[i]))
                }
                TermKind::RacketTargetVel => task.racket_vel.iter().for_each(|v| wr.put(term, *v)),
                TermKind::TimeToStrike => wr.put(term, task.time_to_strike),
                TermKind::JointPosRel => (0..NUM_JOINTS).for_each(|i| {
                    wr.put(term, state.q[self.order.sdk_index(i)] - self.default_q[i])
                }),
                TermKind::JointPos => {
                    (0..NUM_JOINTS).for_each(|i| wr.put(term, state.q[self.order.sdk_index(i)]))
                }
                TermKind::JointVel => {
                    (0..NUM_JOINTS).for_each(|i| wr.put(term, state.dq[self.order.sdk_index(i)]))
                }
                TermKind::Actions => prev_action.iter().for_each(|a| wr.put(term, *a as f64)),
                TermKind::CommandLinVel => {
                    wr.put(term, cmd[0]);
                    wr.put(term, cmd[1]);
                }
                TermKind::CommandAngVel => wr.put(term, cmd[2]),
                TermKind::SinPhase => phase.iter().for_each(|p| wr.put(term, p.sin())),
                TermKind::CosPhase => phase.iter().for_each(|p| wr.put(term, p.cos())),
            }
        }
        debug_assert_eq!(wr.at, self.actor_dim());
        Ok(())
    }

    /// Writes the critic observation into `out` ([`Self::critic_dim`] floats).
    pub fn critic(
        &self,
        state: &RobotState,
        task: &TaskCommand,
        prev_action: &[f32],
        extras: &CriticExtras<'_>,
        out: &mut [f32],
    ) -> Result<(), PolicyError> {
        check_len("critic observation", out.len(), self.critic_dim())?;
        check_len(
            "critic body poses",
            extras.body_poses.len(),
            self.config.critic_bodies.len(),
        )?;
        let actor_dim = self.actor_dim();
        self.actor(state, task, prev_action, &mut out[..actor_dim])?;
        let c = &self.config;
        let mut wr = Writer { out, at: actor_dim };
        state
            .base_lin_vel
            .iter()
            .for_each(|v| wr.put(&c.base_lin_vel, *v));
        extras
            .body_poses
            .iter()
            .flatten()
            .for_each(|v| wr.put(&c.body_poses, *v));
        wr.put(&c.time_left, extras.time_left);
        (0..NUM_JOINTS)
            .for_each(|i| wr.put(&c.ref_joint_pos, extras.ref_q[self.order.sdk_index(i)]));
        (0..NUM_JOINTS)
            .for_each(|i| wr.put(&c.ref_joint_vel, extras.ref_dq[self.order.sdk_index(i)]));
        if out.iter().any(|v| !v.is_finite()) {
            return Err(PolicyError::NonFinite("critic inputs"));
        }
        Ok(())
    }
}

fn check_len(what: &'static str, found: usize, expected: usize) -> Result<(), PolicyError> {
    if found == expected {
        Ok(())
    } else {
        Err(PolicyError::Shape {
            what,
            expected: expected.to_string(),
            found: found.to_string(),
        })
    }
}

fn check_finite(state: &RobotState, task: &TaskCommand) -> Result<(), PolicyError> {
    let ok = state
        .q
        .iter()
        .chain(&state.dq)
        .chain(&state.base_quat_wxyz)
        .chain(&state.base_ang_vel)
        .chain(&state.base_pos)
        .all(|v| v.is_finite())
        && task
            .base_target_xy
            .iter()
            .chain(&task.racket_pos)
            .chain(&task.racket_vel)
            .all(|v| v.is_finite())
        && task.time_to_strike.is_finite();
    if !ok {
        return Err(PolicyError::NonFinite("robot state or task command"));
    }
    let n = state
        .base_quat_wxyz
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    if (n - 1.0).abs() > 1e-3 {
        return Err(PolicyError::NonFinite("base quaternion (not unit length)"));
    }
    Ok(())
}
