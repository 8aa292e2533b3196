//! A model-based striking controller for the G1: no trained policy needed.
//!
//! From the planner's task (racket position and velocity at the strike, time
//! to strike, base target) it moves the waist yaw and the right arm (8 joints)
//! so the racket passes the target point with the target velocity at the
//! strike time, its face normal along that velocity (HITTER's racket model:
//! the racket moves along its normal):
//!
//! 1. **Racket reference**: a cubic Hermite from the current reference state
//!    to the target state, re-planned every step from the *reference* (not the
//!    measured) state, so an updated prediction bends the path smoothly
//!    (position and velocity stay continuous: no jerk). The Hermite from a
//!    ready pose near the target produces the backswing by itself. After the
//!    strike a follow-through decelerates the racket, then it returns to the
//!    ready pose.
//! 2. **Differential IK as a QP** (clarabel): joint rates `q̇` minimising the
//!    racket velocity error (with position feedback), the normal's rotation
//!    error (rotation about the normal is free) and a posture term toward a
//!    comfortable pose, inside joint position and velocity limits.
//! 3. **Joint targets** for PD: the integrated reference `q_ref` plus the
//!    velocity lead `(kd / kp) q̇_ref`, which turns PD into tracking of both
//!    position and velocity; feed-forward gravity torques on the waist and arms.
//!
//! Forward kinematics and Jacobians come from the robot description
//! ([`g1_model::description`]), the same URDF the simulator is built from.

use clarabel::algebra::CscMatrix;
use clarabel::solver::traits::ProblemData;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use g1_model::description::Description;
use g1_model::{JointCommand, RobotState};
use g1_model::{JOINTS, NUM_JOINTS};
use nalgebra::{
    Isometry3, Matrix3, Quaternion, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};
use policy_runtime::control::{ControlError, Controller};
use policy_runtime::obs::TaskCommand;
use serde::{Deserialize, Serialize};
use std::iter::zip;

pub mod whole_body;
pub use whole_body::{ArmObservation, BaseLoop, WholeBody, WholeBodySettings};

/// Joints the controller moves (SDK indices): the waist and the right arm.
pub const ACTIVE: [usize; 10] = [12, 13, 14, 22, 23, 24, 25, 26, 27, 28];
const N: usize = ACTIVE.len();

/// Settings (defaults tuned in the simulator; see the README).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrikeSettings {
    /// Control period, s.
    pub dt: f64,
    /// Position feedback gain of the racket reference, 1/s.
    pub position_gain: f64,
    /// Normal alignment gain, 1/s.
    pub normal_gain: f64,
    /// Weight of the normal error against the position error.
    pub normal_weight: f64,
    /// Weight of the posture term during a swing.
    pub posture_weight: f64,
    /// Weight of the posture term between swings (ready phase): high, so the
    /// arm comes back to the comfortable pose instead of drifting through the
    /// IK's null space from ball to ball.
    pub ready_posture_weight: f64,
    /// Pull toward the comfortable pose, 1/s.
    pub posture_gain: f64,
    /// Fraction of each joint's velocity limit the reference may use.
    pub velocity_fraction: f64,
    /// Distance kept from each joint limit, rad.
    pub limit_margin: f64,
    /// A joint's rate toward its limit is at most this gain times the
    /// distance left to `limit_margin`, 1/s: it brakes over the last
    /// stretch instead of stopping dead within one period (`1 / dt`). A
    /// high ball takes the waist's pitch to its limit; stopped dead, the
    /// arm whipped past the planned racket velocity (rallies, seeds 1-40:
    /// a shot lost in 2.3 % at `1 / dt`, 1.4 % at 25; 8: 3.5 %, 15: 1.5 %,
    /// 40: 1.3 %, 60: 2.0 %, 100: 4.0 %; docs/simulator.md).
    pub limit_approach_gain: f64,
    /// Follow-through duration after the strike, s.
    pub follow_through: f64,
    /// Time constant of the return to the ready pose, s.
    pub return_time: f64,
    /// Fraction of the diagonal inertia feed-forward `I_jj q̈_ref` applied.
    pub inertia_feedforward: f64,
    /// Fraction of the pelvis's own motion (its velocity, and its turn
    /// about the racket) taken out of the racket velocity the IK asks the
    /// joints for. The racket reference is in the table frame and the
    /// pelvis carries the arm: without this, a pelvis moving at `v` leaves
    /// the racket `v / position_gain` behind the reference (a rally's ball
    /// after a shot on the other side: 1.5 m/s → 7.5 cm).
    pub base_feedforward: f64,
    /// Time constant of the low-pass filter on the pelvis velocity, which
    /// the controller differentiates from the measured pelvis positions
    /// (a robot does not measure it; mocap gives the pose), s. 0: raw.
    pub base_velocity_filter: f64,
    /// Move the waist (yaw, roll, pitch) in the swing. False leaves it to
    /// someone else: the IK does not move it and the arm is planned from its
    /// measured angles (on legs the waist's swing yaws and tips the pelvis,
    /// and the whole-body controller gives the waist to the locomotion policy).
    pub use_waist: bool,
    /// With `use_waist`, the IK moves only the waist's yaw; its roll and
    /// pitch are someone else's (the legs' policy balances with them) and
    /// the arm is planned from their measured angles.
    pub waist_yaw_only: bool,
    /// Fraction of the waist joints' velocity limits the reference may use
    /// (`velocity_fraction` is the arm's). On legs the whole-body controller
    /// sets it from [`WholeBodySettings::waist_yaw_velocity_fraction`]: a
    /// fast waist yaw's reaction throws the robot over (docs/simulator.md).
    pub waist_velocity_fraction: f64,
    /// `unwind_after` into the ready phase, an arm joint still farther than
    /// this from the ready pose (rad) returns in joint space instead of
    /// through the IK.
    pub unwind_above: f64,
    /// See `unwind_above`, s. 1 on the kinematic base: unwinding at once
    /// changed the ordinary returns and shortened rallies (seeds 1-14:
    /// median 17 shots instead of 26; after 0.5 s seed 13 fell from 122 to
    /// 53; after 1 s no rally changed).
    pub unwind_after: f64,
    /// PD stiffness of the active joints (SDK order of [`ACTIVE`]), N m/rad.
    pub kp: [f64; N],
    /// PD damping of the active joints, N m s/rad.
    pub kd: [f64; N],
}

impl Default for StrikeSettings {
    fn default() -> Self {
        Self {
            dt: 0.004,
            position_gain: 20.0,
            normal_gain: 10.0,
            normal_weight: 0.05,
            posture_weight: 0.002,
            ready_posture_weight: 0.5,
            posture_gain: 2.0,
            velocity_fraction: 0.9,
            limit_margin: 0.05,
            limit_approach_gain: 25.0,
            follow_through: 0.12,
            // 0.15 s (was 0.25): in rallies the next ball comes before a slower
            // return settles (seeds 1-14: median rally 26 shots instead of 20.5).
            return_time: 0.15,
            inertia_feedforward: 0.5,
            base_feedforward: 1.0,
            base_velocity_filter: 0.02,
            use_waist: true,
            waist_yaw_only: false,
            waist_velocity_fraction: 0.9,
            unwind_above: 0.8,
            unwind_after: 1.0,
            // waist yaw/roll/pitch, shoulder pitch/roll/yaw, elbow, wrist roll/pitch/yaw
            // Twice the first tuning's stiffness (damping ×1.4, the same
            // damping ratio): over seeds 1-10 the racket lands a median 2.2 cm
            // from the plan instead of 3.6 cm. Effort limits still apply.
            kp: [
                400.0, 400.0, 400.0, 440.0, 440.0, 300.0, 360.0, 100.0, 60.0, 60.0,
            ],
            kd: [8.5, 8.5, 8.5, 8.5, 8.5, 5.7, 7.0, 1.7, 1.0, 1.0],
        }
    }
}

/// A setting out of its range: which field, its value and what it must be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettingsError {
    /// The field's name (as in the settings file).
    pub field: &'static str,
    /// The element, for the per-joint arrays (`kp`, `kd`; order of [`ACTIVE`]).
    pub index: Option<usize>,
    /// The value given.
    pub value: f64,
    /// What the value must be.
    pub requirement: &'static str,
}

impl std::fmt::Display for SettingsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "strike controller setting {}", self.field)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        write!(f, " = {}: must be {}", self.value, self.requirement)
    }
}

impl std::error::Error for SettingsError {}

impl StrikeSettings {
    /// Whether the IK moves active joint `i` (an index into [`ACTIVE`]):
    /// the arm always, the waist's yaw with `use_waist`, its roll and pitch
    /// with `use_waist` and not `waist_yaw_only`.
    pub fn moves(&self, i: usize) -> bool {
        match i {
            0 => self.use_waist,
            1 | 2 => self.use_waist && !self.waist_yaw_only,
            _ => true,
        }
    }

    /// The PD gains the controller commands, SDK order: `kp`, `kd` on its
    /// joints ([`ACTIVE`]), the standby gains on the others.
    pub fn joint_gains(&self) -> ([f64; NUM_JOINTS], [f64; NUM_JOINTS]) {
        let mut kp = g1_model::STANDBY_KP;
        let mut kd = g1_model::STANDBY_KD;
        for (i, &j) in ACTIVE.iter().enumerate() {
            kp[j] = self.kp[i];
            kd[j] = self.kd[i];
        }
        (kp, kd)
    }

    /// Checks every field: finite everywhere, and in the range the
    /// controller's arithmetic needs. Gains are per second and multiply the
    /// period (`q_ref += q̇ dt`), so each is at most `1 / dt`: beyond that the
    /// feedback overshoots within a step; the return time likewise is at
    /// least `dt`. The posture weights make the QP strictly convex (the racket
    /// terms constrain 5 of the 10 rates), so they are positive; `kp` divides
    /// the velocity lead `kd / kp`, so it is positive.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let s = self;
        let check = |field, index, value: f64, ok: bool, requirement| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SettingsError {
                    field,
                    index,
                    value,
                    requirement,
                })
            }
        };
        check("dt", None, s.dt, s.dt > 0.0, "positive and finite")?;
        let gain = |field, value: f64| {
            check(
                field,
                None,
                value,
                value >= 0.0 && value * s.dt <= 1.0,
                "at least 0 and at most 1/dt",
            )
        };
        gain("position_gain", s.position_gain)?;
        gain("normal_gain", s.normal_gain)?;
        gain("posture_gain", s.posture_gain)?;
        check(
            "limit_approach_gain",
            None,
            s.limit_approach_gain,
            s.limit_approach_gain > 0.0 && s.limit_approach_gain * s.dt <= 1.0 + 1e-12,
            "positive and at most 1/dt",
        )?;
        let at_least_0 = "at least 0 and finite";
        let positive = "positive and finite";
        check(
            "normal_weight",
            None,
            s.normal_weight,
            s.normal_weight >= 0.0,
            at_least_0,
        )?;
        check(
            "posture_weight",
            None,
            s.posture_weight,
            s.posture_weight > 0.0,
            positive,
        )?;
        check(
            "ready_posture_weight",
            None,
            s.ready_posture_weight,
            s.ready_posture_weight > 0.0,
            positive,
        )?;
        check(
            "unwind_above",
            None,
            s.unwind_above,
            s.unwind_above > 0.0,
            positive,
        )?;
        check(
            "unwind_after",
            None,
            s.unwind_after,
            s.unwind_after >= 0.0,
            at_least_0,
        )?;
        check(
            "velocity_fraction",
            None,
            s.velocity_fraction,
            s.velocity_fraction > 0.0 && s.velocity_fraction <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "waist_velocity_fraction",
            None,
            s.waist_velocity_fraction,
            s.waist_velocity_fraction > 0.0 && s.waist_velocity_fraction <= 1.0,
            "in (0, 1]",
        )?;
        let narrowest = ACTIVE
            .iter()
            .map(|&j| JOINTS[j].upper - JOINTS[j].lower)
            .fold(f64::INFINITY, f64::min);
        check(
            "limit_margin",
            None,
            s.limit_margin,
            s.limit_margin >= 0.0 && 2.0 * s.limit_margin < narrowest,
            "at least 0 and under half the narrowest active joint range",
        )?;
        check(
            "follow_through",
            None,
            s.follow_through,
            s.follow_through >= 0.0,
            at_least_0,
        )?;
        check(
            "return_time",
            None,
            s.return_time,
            s.return_time >= s.dt,
            "at least dt and finite",
        )?;
        check(
            "inertia_feedforward",
            None,
            s.inertia_feedforward,
            (0.0..=1.0).contains(&s.inertia_feedforward),
            "in [0, 1]",
        )?;
        check(
            "base_feedforward",
            None,
            s.base_feedforward,
            (0.0..=1.0).contains(&s.base_feedforward),
            "in [0, 1]",
        )?;
        check(
            "base_velocity_filter",
            None,
            s.base_velocity_filter,
            s.base_velocity_filter >= 0.0,
            at_least_0,
        )?;
        for (i, &kp) in s.kp.iter().enumerate() {
            check("kp", Some(i), kp, kp > 0.0, positive)?;
        }
        for (i, &kd) in s.kd.iter().enumerate() {
            check("kd", Some(i), kd, kd >= 0.0, at_least_0)?;
        }
        Ok(())
    }
}

/// Why a controller could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum StrikeError {
    /// A setting out of its range.
    Settings(SettingsError),
    /// The robot description lacks a joint or link the controller needs.
    Description(String),
    /// Clarabel would not set up the IK QP.
    Solver(String),
    /// A whole-body setting out of its range ([`WholeBodySettings`]).
    WholeBody(String),
}

impl std::fmt::Display for StrikeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StrikeError::Settings(e) => e.fmt(f),
            StrikeError::Description(m) | StrikeError::Solver(m) => f.write_str(m),
            StrikeError::WholeBody(m) => write!(f, "whole-body controller: {m}"),
        }
    }
}

impl std::error::Error for StrikeError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StrikeError::Settings(e) => Some(e),
            _ => None,
        }
    }
}

impl From<SettingsError> for StrikeError {
    fn from(e: SettingsError) -> Self {
        StrikeError::Settings(e)
    }
}

/// The comfortable pose: the default stance with the racket raised in front
/// of the body (SDK order).
pub fn ready_pose() -> [f64; NUM_JOINTS] {
    let mut q = JOINTS.map(|j| j.default_q);
    q[22] = -0.2; // shoulder pitch: forward
    q[23] = -0.25; // shoulder roll: out
    q[24] = 0.0;
    q[25] = 1.0; // elbow
    q[26] = 0.0;
    q
}

/// Where the controller is in a swing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// At (or returning to) the ready pose.
    Ready,
    /// Moving to the strike.
    Swing,
    /// After the strike.
    FollowThrough,
}

/// The racket state in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RacketKinematics {
    /// Racket frame (z = face normal).
    pub frame: Isometry3<f64>,
    /// Position Jacobian of the face centre w.r.t. the active joints.
    pub jp: SMatrix<f64, 3, N>,
    /// Angular Jacobian w.r.t. the active joints.
    pub jw: SMatrix<f64, 3, N>,
}

/// The robot description and what the kinematics derive from it at construction.
struct Model {
    desc: Description,
    /// SDK joint index -> index into `desc.actuated` (file order).
    to_file: [usize; NUM_JOINTS],
    wrist_link: usize,
    mount: Isometry3<f64>,
    /// Links below each joint (file-order joint index -> link indices), for gravity.
    subtree: Vec<Vec<usize>>,
}

/// Work space of the forward kinematics, sized for one description at
/// construction so that a control step allocates nothing.
struct Scratch {
    /// Angle of each joint (file order; zero for fixed joints).
    angle: Vec<f64>,
    /// World pose of each link.
    poses: Vec<Isometry3<f64>>,
}

impl Scratch {
    fn new(desc: &Description) -> Self {
        Self {
            angle: vec![0.0; desc.joints.len()],
            poses: vec![Isometry3::identity(); desc.links.len()],
        }
    }
}

/// The model-based striking controller.
pub struct StrikeController {
    settings: StrikeSettings,
    model: Model,
    scratch: Scratch,
    q_ref: [f64; NUM_JOINTS],
    dq_ref: [f64; N],
    p_ref: Vector3<f64>,
    v_ref: Vector3<f64>,
    phase: Phase,
    since_strike: f64,
    ready_offset: Vector3<f64>,
    ready_normal: Vector3<f64>,
    target_normal: Vector3<f64>,
    started: bool,
    /// Time in the ready phase, s.
    ready_for: f64,
    /// The pelvis velocity, differentiated from its measured positions.
    base_motion: BaseMotion,
    /// The differential-IK QP, set up once.
    qp: BoxQp,
    /// QP solves that ended neither solved nor almost solved (for diagnostics).
    pub qp_failures: u64,
}

/// The pelvis's linear velocity from its measured positions, low-pass
/// filtered: what the controller can know on a robot, where the state
/// carries mocap's pelvis pose and the IMU's rates but no linear velocity.
#[derive(Debug, Clone, Copy)]
struct BaseMotion {
    last: Option<Vector3<f64>>,
    velocity: Vector3<f64>,
}

impl BaseMotion {
    const REST: Self = Self {
        last: None,
        velocity: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Takes the pelvis position one period `dt` after the last one.
    fn observe(&mut self, position: Vector3<f64>, dt: f64, time_constant: f64) {
        if let Some(last) = self.last {
            let raw = (position - last) / dt;
            let alpha = dt / (time_constant + dt);
            self.velocity += (raw - self.velocity) * alpha;
        }
        self.last = Some(position);
    }
}

fn pose_of(state: &RobotState) -> Isometry3<f64> {
    let [w, x, y, z] = state.base_quat_wxyz;
    Isometry3::from_parts(
        Translation3::from(Vector3::from(state.base_pos)),
        UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)),
    )
}

/// Cubic Hermite from (p0, v0) at 0 to (p1, v1) at `t1`, evaluated at `t`:
/// position, velocity.
fn hermite(
    p0: &Vector3<f64>,
    v0: &Vector3<f64>,
    p1: &Vector3<f64>,
    v1: &Vector3<f64>,
    t1: f64,
    t: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let s = (t / t1).clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    let p = p0 * h00 + v0 * (h10 * t1) + p1 * h01 + v1 * (h11 * t1);
    let d00 = 6.0 * s2 - 6.0 * s;
    let d10 = 3.0 * s2 - 4.0 * s + 1.0;
    let d01 = -6.0 * s2 + 6.0 * s;
    let d11 = 3.0 * s2 - 2.0 * s;
    let v = (p0 * d00 + p1 * d01) / t1 + v0 * d10 + v1 * d11;
    (p, v)
}

impl StrikeController {
    /// A controller on the project's G1 description (fails on settings out
    /// of range, see [`StrikeSettings::validate`]).
    pub fn new(settings: StrikeSettings) -> Result<Self, StrikeError> {
        Self::with_description(settings, Description::g1())
    }

    /// A controller on a given description (29 joints named as the G1's).
    pub fn with_description(
        settings: StrikeSettings,
        desc: Description,
    ) -> Result<Self, StrikeError> {
        settings.validate()?;
        let bad = StrikeError::Description;
        let names: Vec<&str> = desc.actuated_names().collect();
        let mut to_file = [0; NUM_JOINTS];
        for (sdk, spec) in JOINTS.iter().enumerate() {
            to_file[sdk] = names
                .iter()
                .position(|n| *n == spec.name)
                .ok_or_else(|| bad(format!("the model has no joint `{}`", spec.name)))?;
        }
        let wrist_link = desc
            .link_index("right_wrist_yaw_link")
            .ok_or_else(|| bad("the model has no right_wrist_yaw_link".into()))?;
        let [x, y, z] = g1_model::RACKET_OFFSET;
        let [r, p, yaw] = g1_model::RACKET_RPY;
        let mount = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        );
        // Links below each joint: walk the tree from each joint's child.
        let mut children: Vec<Vec<usize>> = vec![vec![]; desc.links.len()];
        for j in &desc.joints {
            children[j.parent].push(j.child);
        }
        let subtree = desc
            .joints
            .iter()
            .map(|j| {
                let mut out = vec![];
                let mut stack = vec![j.child];
                while let Some(l) = stack.pop() {
                    out.push(l);
                    stack.extend(children[l].iter().copied());
                }
                out
            })
            .collect();
        let scratch = Scratch::new(&desc);
        let mut c = Self {
            settings,
            model: Model {
                desc,
                to_file,
                wrist_link,
                mount,
                subtree,
            },
            scratch,
            q_ref: ready_pose(),
            dq_ref: [0.0; N],
            p_ref: Vector3::zeros(),
            v_ref: Vector3::zeros(),
            phase: Phase::Ready,
            since_strike: 0.0,
            ready_offset: Vector3::zeros(),
            ready_normal: Vector3::x(),
            target_normal: Vector3::x(),
            started: false,
            ready_for: 0.0,
            base_motion: BaseMotion::REST,
            qp: BoxQp::new().map_err(StrikeError::Solver)?,
            qp_failures: 0,
        };
        let standing = RobotState::standing([0.0; 3]);
        let mut at_ready = standing;
        at_ready.q = ready_pose();
        let k = c.racket(&at_ready, &ready_pose());
        c.ready_offset = k.frame.translation.vector;
        c.ready_normal = k.frame.rotation * Vector3::z();
        Ok(c)
    }

    /// Settings.
    pub fn settings(&self) -> &StrikeSettings {
        &self.settings
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The racket where the joint reference puts it (forward kinematics of `q_ref`).
    pub fn reference_racket(&self, state: &RobotState) -> Isometry3<f64> {
        self.racket(state, &self.q_ref).frame
    }

    /// The joint reference (SDK order; only [`ACTIVE`] joints move).
    pub fn reference_q(&self) -> &[f64; NUM_JOINTS] {
        &self.q_ref
    }

    /// The racket reference (position, velocity) in the world.
    pub fn reference(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.p_ref, self.v_ref)
    }

    /// Racket frame and Jacobians at joint angles `q` with the state's base pose.
    pub fn racket(&self, state: &RobotState, q: &[f64; NUM_JOINTS]) -> RacketKinematics {
        let mut scratch = Scratch::new(&self.model.desc);
        self.model.racket(state, q, &mut scratch)
    }

    /// Diagonal of the joint-space inertia for the active joints at `q`: the
    /// composite inertia of everything below each joint about its axis plus
    /// the rotor armature (a cheap stand-in for the full mass matrix in the
    /// feed-forward `τ = M q̈`).
    pub fn axis_inertia(&self, state: &RobotState, q: &[f64; NUM_JOINTS]) -> [f64; N] {
        let mut scratch = Scratch::new(&self.model.desc);
        self.model.axis_inertia(state, q, &mut scratch)
    }

    /// Gravity torques (SDK order) holding the waist and arms at `q`.
    pub fn gravity_torques(&self, state: &RobotState, q: &[f64; NUM_JOINTS]) -> [f64; NUM_JOINTS] {
        let mut scratch = Scratch::new(&self.model.desc);
        self.model.gravity_torques(state, q, &mut scratch)
    }

    /// Advances the racket reference by one period.
    fn advance_reference(&mut self, state: &RobotState, task: &TaskCommand) {
        let dt = self.settings.dt;
        let target_v = Vector3::from(task.racket_vel);
        let striking = task.time_to_strike > 0.0 && target_v.norm() > 1e-3;
        if striking {
            self.phase = Phase::Swing;
            self.target_normal = target_v.normalize();
            let target_p = Vector3::from(task.racket_pos);
            let t1 = task.time_to_strike.max(dt);
            let (p, v) = hermite(&self.p_ref, &self.v_ref, &target_p, &target_v, t1, dt);
            self.p_ref = p;
            self.v_ref = v;
            self.since_strike = 0.0;
            return;
        }
        if self.phase == Phase::Swing {
            self.phase = Phase::FollowThrough;
            self.since_strike = 0.0;
        }
        if self.phase == Phase::FollowThrough {
            self.since_strike += dt;
            // Decelerate to rest over the follow-through.
            let left = (self.settings.follow_through - self.since_strike).max(0.0);
            let decay = if left > 0.0 { left / (left + dt) } else { 0.0 };
            self.v_ref *= decay;
            self.p_ref += self.v_ref * dt;
            if self.since_strike >= self.settings.follow_through {
                self.phase = Phase::Ready;
            }
            return;
        }
        // Ready: critically damped approach to the ready point in front of the base.
        let base = pose_of(state);
        let home = base.translation.vector + base.rotation * self.ready_offset_local();
        let w = 1.0 / self.settings.return_time;
        let a = (home - self.p_ref) * (w * w) - self.v_ref * (2.0 * w);
        self.v_ref += a * dt;
        self.p_ref += self.v_ref * dt;
        self.target_normal = base.rotation * self.ready_normal;
    }

    /// Whether the arm has been back in the ready phase for
    /// [`StrikeSettings::unwind_after`] with a joint of the reference still more than
    /// [`StrikeSettings::unwind_above`] from the ready pose: a swing at the
    /// edge of the reach can leave the arm in another IK branch (measured:
    /// shoulder roll and elbow at their limits) in which the racket reaches
    /// its ready point and the posture term brings it back only in about 2
    /// s, so each new swing started from the tangle (a floating-base session
    /// missed 14 balls in a row). The wait leaves the ordinary return (and a
    /// rally's next swing) alone.
    fn stuck_away_from_ready(&self) -> bool {
        let ready = ready_pose();
        self.phase == Phase::Ready
            && self.ready_for >= self.settings.unwind_after
            && ACTIVE[3..]
                .iter()
                .any(|&j| (self.q_ref[j] - ready[j]).abs() > self.settings.unwind_above)
    }

    /// Joint rates straight toward the ready pose (time constant
    /// `return_time`), inside the QP's box; the racket reference follows
    /// the arm, so the Cartesian return takes over from where it ends.
    fn joint_space_return(&mut self, problem: &BoxProblem) -> [f64; N] {
        let ready = ready_pose();
        let mut rates = [0.0; N];
        for (i, &j) in ACTIVE.iter().enumerate() {
            let wanted = (ready[j] - self.q_ref[j]) / self.settings.return_time;
            rates[i] = wanted.clamp(problem.lo[i], problem.hi[i]);
        }
        rates
    }

    /// The racket's velocity at `p` if the joints stood still: the
    /// pelvis's velocity and its turn (the IMU's rate) about the racket.
    fn carried_velocity(&self, state: &RobotState, p: &Vector3<f64>) -> Vector3<f64> {
        let base = pose_of(state);
        let omega = base.rotation * Vector3::from(state.base_ang_vel);
        self.base_motion.velocity + omega.cross(&(p - base.translation.vector))
    }

    fn ready_offset_local(&self) -> Vector3<f64> {
        self.ready_offset
    }

    /// The differential-IK QP of this step (joint rates of the active joints).
    fn ik_problem(&mut self, state: &RobotState) -> BoxProblem {
        let s = self.settings;
        let k = self.model.racket(state, &self.q_ref, &mut self.scratch);
        let p = k.frame.translation.vector;
        let n = k.frame.rotation * Vector3::z();
        let v_des = self.v_ref + (self.p_ref - p) * s.position_gain
            - self.carried_velocity(state, &p) * s.base_feedforward;
        let w_des = n.cross(&self.target_normal) * s.normal_gain;
        // Rotation about the normal is free: weigh only the perpendicular part.
        let perp = Matrix3::identity() - n * n.transpose();
        let jw = perp * k.jw;
        let w_des = perp * w_des;
        let ready = ready_pose();
        let mut posture = SVector::<f64, N>::zeros();
        for (i, &j) in ACTIVE.iter().enumerate() {
            posture[i] = (ready[j] - self.q_ref[j]) * s.posture_gain;
        }
        let posture_weight = if self.phase == Phase::Ready {
            s.ready_posture_weight
        } else {
            s.posture_weight
        };
        // min |Jp q̇ - v|² + wn |Jw q̇ - w|² + wp |q̇ - posture|²
        let h = k.jp.transpose() * k.jp
            + jw.transpose() * jw * s.normal_weight
            + SMatrix::<f64, N, N>::identity() * posture_weight;
        let f = -(k.jp.transpose() * v_des
            + jw.transpose() * w_des * s.normal_weight
            + posture * posture_weight);
        let mut lo = [0.0; N];
        let mut hi = [0.0; N];
        for (i, &j) in ACTIVE.iter().enumerate() {
            if !s.moves(i) {
                continue; // held: the box [0, 0]
            }
            let spec = &JOINTS[j];
            let fraction = if i < 3 {
                s.waist_velocity_fraction
            } else {
                s.velocity_fraction
            };
            let vmax = spec.velocity * fraction;
            let k = s.limit_approach_gain;
            lo[i] = (-vmax)
                .max((spec.lower + s.limit_margin - self.q_ref[j]) * k)
                .min(0.0);
            hi[i] = vmax
                .min((spec.upper - s.limit_margin - self.q_ref[j]) * k)
                .max(0.0);
        }
        BoxProblem { h, f, lo, hi }
    }
}

impl Model {
    /// World pose of every link (file order) at joint angles `q` (SDK order)
    /// with the state's base pose, computed in `scratch`. The same arithmetic as
    /// [`Description::forward_kinematics`], without its allocations.
    fn poses<'s>(
        &self,
        state: &RobotState,
        q: &[f64; NUM_JOINTS],
        scratch: &'s mut Scratch,
    ) -> &'s [Isometry3<f64>] {
        let Scratch { angle, poses } = scratch;
        angle.fill(0.0);
        for (sdk, &f) in self.to_file.iter().enumerate() {
            angle[self.desc.actuated[f]] = q[sdk];
        }
        poses.fill(Isometry3::identity());
        poses[self.desc.root] = pose_of(state);
        for &j in &self.desc.topological {
            let joint = &self.desc.joints[j];
            let motion = UnitQuaternion::from_axis_angle(&joint.axis, angle[j]);
            poses[joint.child] = poses[joint.parent] * joint.origin * motion;
        }
        poses
    }

    /// See [`StrikeController::racket`].
    fn racket(
        &self,
        state: &RobotState,
        q: &[f64; NUM_JOINTS],
        scratch: &mut Scratch,
    ) -> RacketKinematics {
        let poses = self.poses(state, q, scratch);
        let frame = poses[self.wrist_link] * self.mount;
        let p = frame.translation.vector;
        let mut jp = SMatrix::<f64, 3, N>::zeros();
        let mut jw = SMatrix::<f64, 3, N>::zeros();
        for (col, &sdk) in ACTIVE.iter().enumerate() {
            let joint = &self.desc.joints[self.desc.actuated[self.to_file[sdk]]];
            let child = &poses[joint.child];
            let axis = child.rotation * joint.axis.into_inner();
            let origin = child.translation.vector;
            jw.set_column(col, &axis);
            jp.set_column(col, &axis.cross(&(p - origin)));
        }
        RacketKinematics { frame, jp, jw }
    }

    /// See [`StrikeController::axis_inertia`].
    fn axis_inertia(
        &self,
        state: &RobotState,
        q: &[f64; NUM_JOINTS],
        scratch: &mut Scratch,
    ) -> [f64; N] {
        let poses = self.poses(state, q, scratch);
        let mut out = [0.0; N];
        for (i, &sdk) in ACTIVE.iter().enumerate() {
            let j = self.desc.actuated[self.to_file[sdk]];
            let joint = &self.desc.joints[j];
            let child = &poses[joint.child];
            let axis = child.rotation * joint.axis.into_inner();
            let origin = child.translation.vector;
            let mut inertia = g1_model::armature(sdk);
            for &l in &self.subtree[j] {
                let link = &self.desc.links[l];
                let r = poses[l].rotation.to_rotation_matrix();
                let i_world = r.matrix() * link.inertial.inertia * r.matrix().transpose();
                let c = (poses[l] * nalgebra::Point3::from(link.inertial.com)).coords - origin;
                inertia += axis.dot(&(i_world * axis))
                    + link.inertial.mass * axis.cross(&c).norm_squared();
            }
            if self.subtree[j].contains(&self.wrist_link) {
                let c = (poses[self.wrist_link] * self.mount).translation.vector - origin;
                inertia += g1_model::RACKET_MASS * axis.cross(&c).norm_squared();
            }
            out[i] = inertia;
        }
        out
    }

    /// See [`StrikeController::gravity_torques`].
    fn gravity_torques(
        &self,
        state: &RobotState,
        q: &[f64; NUM_JOINTS],
        scratch: &mut Scratch,
    ) -> [f64; NUM_JOINTS] {
        let poses = self.poses(state, q, scratch);
        let g = Vector3::new(0.0, 0.0, -9.81);
        let mut tau = [0.0; NUM_JOINTS];
        for (sdk, t) in tau.iter_mut().enumerate().skip(12) {
            let j = self.desc.actuated[self.to_file[sdk]];
            let joint = &self.desc.joints[j];
            let child = &poses[joint.child];
            let axis = child.rotation * joint.axis.into_inner();
            let origin = child.translation.vector;
            let mut moment = Vector3::zeros();
            for &l in &self.subtree[j] {
                let link = &self.desc.links[l];
                let com = poses[l] * nalgebra::Point3::from(link.inertial.com);
                moment += (com.coords - origin).cross(&(g * link.inertial.mass));
            }
            if self.subtree[j].contains(&self.wrist_link) {
                // The racket hangs on the wrist.
                let c = (poses[self.wrist_link] * self.mount).translation.vector;
                moment += (c - origin).cross(&(g * g1_model::RACKET_MASS));
            }
            *t = -axis.dot(&moment);
        }
        tau
    }
}

/// Structural nonzeros of the upper triangle of the (dense) Hessian.
const P_NNZ: usize = N * (N + 1) / 2;

/// One box-constrained QP: min ½ xᵀHx + fᵀx subject to lo <= x <= hi.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BoxProblem {
    h: SMatrix<f64, N, N>,
    f: SVector<f64, N>,
    lo: [f64; N],
    hi: [f64; N],
}

/// The clarabel solver of [`BoxProblem`]s, set up once and updated in place.
///
/// The sparsity pattern is fixed: P is the full upper triangle of H (every
/// entry structural, even when its value is zero) and A = [I; -I] with
/// b = [hi; -lo] over one nonnegative cone, so each control step only
/// overwrites values. Clarabel accepts updates only when set-up kept the
/// problem's structure: presolve (which drops constraints with infinite
/// bounds) and zero dropping are off; neither changed these problems before.
///
/// Each solve is the solve a new solver would make of the problem, to the bit:
/// clarabel's interior point starts cold (no warm start), and the one thing a
/// new solver computes from the data at set-up, the Ruiz equilibration, is
/// redone here for each problem (clarabel's own updates reapply the set-up
/// scaling instead, which changes the iterates: a few 1e-4 rad/s in the
/// rates, more than the 1e-6 rad the targets are held to). After a failed
/// solve the solver is set up anew: what a failure leaves in clarabel's work
/// vectors can carry into later solves.
struct BoxQp {
    solver: DefaultSolver<f64>,
    settings: DefaultSettings<f64>,
    /// Values of P: the upper triangle of H, column by column.
    p: Vec<f64>,
    /// Linear cost (f).
    q: Vec<f64>,
    /// Values of A = [I; -I], column by column (constant).
    a: Vec<f64>,
    /// Constraint right-hand side [hi; -lo].
    b: Vec<f64>,
}

impl BoxQp {
    /// Clarabel settings for every solve.
    fn settings() -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            max_iter: 50,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            ..DefaultSettings::default()
        }
    }

    /// The fixed sparsity pattern of P (upper triangle, column-major).
    fn p_matrix(values: Vec<f64>) -> CscMatrix<f64> {
        let mut colptr = Vec::with_capacity(N + 1);
        let mut rowval = Vec::with_capacity(P_NNZ);
        colptr.push(0);
        for c in 0..N {
            rowval.extend(0..=c);
            colptr.push(rowval.len());
        }
        CscMatrix::new(N, N, colptr, rowval, values)
    }

    /// A = [I; -I].
    fn a_matrix() -> CscMatrix<f64> {
        let mut colptr = Vec::with_capacity(N + 1);
        let mut rowval = Vec::with_capacity(2 * N);
        let mut nzval = Vec::with_capacity(2 * N);
        colptr.push(0);
        for c in 0..N {
            rowval.extend([c, N + c]);
            nzval.extend([1.0, -1.0]);
            colptr.push(rowval.len());
        }
        CscMatrix::new(2 * N, N, colptr, rowval, nzval)
    }

    /// Writes a problem's values in the solver's layout.
    fn fill(problem: &BoxProblem, p: &mut [f64], q: &mut [f64], b: &mut [f64]) {
        let mut k = 0;
        for c in 0..N {
            for r in 0..=c {
                p[k] = problem.h[(r, c)];
                k += 1;
            }
        }
        q.copy_from_slice(problem.f.as_slice());
        b[..N].copy_from_slice(&problem.hi);
        for (b, lo) in b[N..].iter_mut().zip(&problem.lo) {
            *b = -lo;
        }
    }

    /// The solver, set up on a placeholder problem (H = I, f = 0, |x| <= 1).
    fn new() -> Result<Self, String> {
        let placeholder = BoxProblem {
            h: SMatrix::identity(),
            f: SVector::zeros(),
            lo: [-1.0; N],
            hi: [1.0; N],
        };
        let (mut p, mut q, mut b) = (vec![0.0; P_NNZ], vec![0.0; N], vec![0.0; 2 * N]);
        Self::fill(&placeholder, &mut p, &mut q, &mut b);
        let a = Self::a_matrix();
        let settings = Self::settings();
        let solver = DefaultSolver::new(
            &Self::p_matrix(p.clone()),
            &q,
            &a,
            &b,
            &[NonnegativeConeT(2 * N)],
            settings.clone(),
        )
        .map_err(|e| format!("cannot set up the IK QP: {e}"))?;
        if !solver.is_data_update_allowed() {
            return Err("the IK QP solver does not accept data updates".into());
        }
        Ok(Self {
            solver,
            settings,
            p,
            q,
            a: a.nzval,
            b,
        })
    }

    /// Solves `problem` (None when clarabel neither solved nor almost solved it).
    fn solve(&mut self, problem: &BoxProblem) -> Option<[f64; N]> {
        Self::fill(problem, &mut self.p, &mut self.q, &mut self.b);
        // The raw problem into the solver's copy, scaled as a new solver
        // would scale it: from the identity, Ruiz iterations in place.
        let data = &mut self.solver.data;
        data.P.nzval.copy_from_slice(&self.p);
        data.q.copy_from_slice(&self.q);
        data.A.nzval.copy_from_slice(&self.a);
        data.b.copy_from_slice(&self.b);
        let scaling = &mut data.equilibration;
        for v in [
            &mut scaling.d,
            &mut scaling.dinv,
            &mut scaling.e,
            &mut scaling.einv,
        ] {
            v.fill(1.0);
        }
        scaling.c = 1.0;
        data.equilibrate(&self.solver.cones, &self.settings);
        // Empty selective updates: no value changes (the scaled data is in
        // place already), but P and A go into the KKT system and the cached
        // norms of q and b are recomputed. They fail only when presolve or
        // zero dropping changed the structure, which the settings rule out.
        let none = || zip(&[] as &[usize], &[] as &[f64]);
        self.solver.update_P(&none()).ok()?;
        self.solver.update_A(&none()).ok()?;
        self.solver.update_q(&none()).ok()?;
        self.solver.update_b(&none()).ok()?;
        self.solver.solve();
        match self.solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let mut x = [0.0; N];
                x.copy_from_slice(&self.solver.solution.x[..N]);
                Some(x)
            }
            _ => {
                // A failed solve can leave NaN in clarabel's work vectors, and
                // its `axpby(a, x, 0)` (y = a x + 0 y) carries them into every
                // later solve. Start over with a new solver (this allocates,
                // on failures only).
                if let Ok(fresh) = Self::new() {
                    *self = fresh;
                }
                None
            }
        }
    }
}

impl Controller for StrikeController {
    fn name(&self) -> &str {
        "model"
    }

    fn reset(&mut self, state: &RobotState) {
        self.q_ref = state.q;
        self.dq_ref = [0.0; N];
        let k = self.model.racket(state, &self.q_ref, &mut self.scratch);
        self.p_ref = k.frame.translation.vector;
        self.v_ref = Vector3::zeros();
        self.phase = Phase::Ready;
        self.ready_for = 0.0;
        self.base_motion = BaseMotion::REST;
        self.started = true;
    }

    fn step(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        out: &mut JointCommand,
    ) -> Result<(), ControlError> {
        self.step_with(state, task, out, BoxQp::solve);
        Ok(())
    }
}

impl StrikeController {
    /// One control step, solving the IK QP with `solve` (the in-place solver
    /// in [`Controller::step`]; the tests also pass a freshly built one).
    fn step_with(
        &mut self,
        state: &RobotState,
        task: &TaskCommand,
        out: &mut JointCommand,
        solve: impl FnOnce(&mut BoxQp, &BoxProblem) -> Option<[f64; N]>,
    ) {
        if !self.started {
            self.reset(state);
        }
        // Someone else moves these waist joints: plan the arm from where they are.
        for (i, &j) in ACTIVE[..3].iter().enumerate() {
            if !self.settings.moves(i) {
                self.q_ref[j] = state.q[j];
            }
        }
        self.base_motion.observe(
            Vector3::from(state.base_pos),
            self.settings.dt,
            self.settings.base_velocity_filter,
        );
        self.advance_reference(state, task);
        let problem = self.ik_problem(state);
        let mut rates = solve(&mut self.qp, &problem).unwrap_or_else(|| {
            self.qp_failures += 1;
            [0.0; N]
        });
        self.ready_for = if self.phase == Phase::Ready {
            self.ready_for + self.settings.dt
        } else {
            0.0
        };
        let unwinding = self.stuck_away_from_ready();
        if unwinding {
            rates = self.joint_space_return(&problem);
        }
        let dt = self.settings.dt;
        let mut accel = [0.0; N];
        for (i, &j) in ACTIVE.iter().enumerate() {
            self.q_ref[j] += rates[i] * dt;
            accel[i] = (rates[i] - self.dq_ref[i]) / dt;
            self.dq_ref[i] = rates[i];
        }
        if unwinding {
            let k = self.model.racket(state, &self.q_ref, &mut self.scratch);
            self.p_ref = k.frame.translation.vector;
            self.v_ref = Vector3::zeros();
        }
        let ready = ready_pose();
        let gravity = self
            .model
            .gravity_torques(state, &state.q, &mut self.scratch);
        let inertia = self
            .model
            .axis_inertia(state, &self.q_ref, &mut self.scratch);
        (out.kp, out.kd) = self.settings.joint_gains();
        for j in 0..NUM_JOINTS {
            out.q[j] = ready[j];
            out.tau_ff[j] = if j >= 12 { gravity[j] } else { 0.0 };
        }
        for (i, &j) in ACTIVE.iter().enumerate() {
            let (kp, kd) = (self.settings.kp[i], self.settings.kd[i]);
            out.q[j] = self.q_ref[j] + kd / kp * self.dq_ref[i];
            out.tau_ff[j] += self.settings.inertia_feedforward * inertia[i] * accel[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::solver::DefaultSettingsBuilder;

    /// The QP as it was solved before the in-place solver: new matrices and a
    /// new clarabel solver (default equilibration and presolve) for each problem.
    fn fresh_qp(_: &mut BoxQp, problem: &BoxProblem) -> Option<[f64; N]> {
        let BoxProblem { h, f, lo, hi } = problem;
        // Upper triangle of H in compressed columns.
        let mut colptr = vec![0];
        let mut rowval = vec![];
        let mut nzval = vec![];
        for c in 0..N {
            for r in 0..=c {
                rowval.push(r);
                nzval.push(h[(r, c)]);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(N, N, colptr, rowval, nzval);
        // [I; -I] x <= [hi; -lo]
        let mut colptr = vec![0];
        let mut rowval = vec![];
        let mut nzval = vec![];
        for c in 0..N {
            rowval.extend([c, N + c]);
            nzval.extend([1.0, -1.0]);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(2 * N, N, colptr, rowval, nzval);
        let mut b = hi.to_vec();
        b.extend(lo.iter().map(|x| -x));
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(50)
            .build()
            .ok()?;
        let q: Vec<f64> = f.iter().copied().collect();
        let mut solver =
            DefaultSolver::new(&p, &q, &a, &b, &[NonnegativeConeT(2 * N)], settings).ok()?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let mut x = [0.0; N];
                x.copy_from_slice(&solver.solution.x[..N]);
                Some(x)
            }
            _ => None,
        }
    }

    /// A scripted rally for the controller: the robot's state (base walking
    /// sideways and turning, joints lagging the reference) and the planner's
    /// task at each tick: ready, a strike whose target moves as the prediction
    /// updates, follow-through and return, then a fast strike far out that
    /// drives joints to their velocity limits.
    fn script(tick: usize, dt: f64, last: &JointCommand) -> (RobotState, TaskCommand) {
        let t = tick as f64 * dt;
        let mut state = RobotState::standing([-1.8, 0.3 * (0.8 * t).sin(), 0.76]);
        let yaw = 0.2 * (0.5 * t).sin();
        state.base_quat_wxyz = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
        if tick > 0 {
            for j in ACTIVE {
                state.q[j] = last.q[j] - 0.01 * (3.0 * t + j as f64).sin();
            }
        }
        let none = TaskCommand {
            base_target_xy: [-1.8, 0.0],
            racket_pos: [0.0; 3],
            racket_vel: [0.0; 3],
            time_to_strike: 0.0,
        };
        let strike = |t_strike: f64, pos: [f64; 3], vel: [f64; 3]| TaskCommand {
            racket_pos: pos,
            racket_vel: vel,
            time_to_strike: t_strike - t,
            ..none
        };
        let task = match tick {
            0..25 => none,
            25..150 => {
                // The prediction drifts by a few centimetres during the swing.
                let drift = 0.04 * ((tick - 25) as f64 / 125.0);
                strike(0.6, [-1.45, -0.35 + drift, 0.95 + drift], [2.0, 0.3, 0.8])
            }
            150..300 => none,
            _ => strike(1.45, [-1.3, -0.75, 1.25], [5.0, -1.5, 2.5]),
        };
        (state, task)
    }

    #[test]
    fn the_in_place_qp_recovers_after_a_failed_solve() {
        let mut c = StrikeController::new(StrikeSettings::default()).unwrap();
        let state = RobotState::standing([-1.8, 0.0, 0.76]);
        c.reset(&state);
        let good = c.ik_problem(&state);
        let mut qp = BoxQp::new().unwrap();
        // An infinite Hessian entry left NaN in clarabel's work vectors, and
        // every later solve failed.
        let mut infinite = good;
        infinite.h[(4, 4)] = f64::INFINITY;
        let mut nan = good;
        nan.f[2] = f64::NAN;
        nan.lo[3] = f64::NAN;
        for bad in [infinite, nan] {
            assert_eq!(qp.solve(&bad), None);
            assert_eq!(fresh_qp(&mut qp, &bad), None);
            for _ in 0..2 {
                let x = qp.solve(&good).expect("solved after the failure");
                assert_eq!(Some(x), fresh_qp(&mut qp, &good));
            }
        }
    }

    #[test]
    fn the_in_place_qp_matches_a_fresh_solver_on_every_step() {
        let settings = StrikeSettings::default();
        let mut in_place = StrikeController::new(settings).unwrap();
        let mut fresh = StrikeController::new(settings).unwrap();
        let (mut a, mut b) = (JointCommand::default(), JointCommand::default());
        let (mut worst, mut worst_rate) = (0.0f64, 0.0f64);
        let mut at_bound = 0;
        let mut phases = [0; 3];
        for tick in 0..400 {
            let (state, task) = script(tick, settings.dt, &a);
            in_place.step(&state, &task, &mut a).unwrap();
            fresh.step_with(&state, &task, &mut b, fresh_qp);
            let rates = in_place.dq_ref;
            for (i, &j) in ACTIVE.iter().enumerate() {
                worst = worst.max((a.q[j] - b.q[j]).abs());
                worst_rate = worst_rate.max((rates[i] - fresh.dq_ref[i]).abs());
                assert_eq!(a.kp[j], b.kp[j]);
                assert_eq!(a.kd[j], b.kd[j]);
                assert!((a.tau_ff[j] - b.tau_ff[j]).abs() < 1e-6, "tick {tick}");
            }
            if ACTIVE.iter().enumerate().any(|(i, &j)| {
                let vmax = JOINTS[j].velocity * settings.velocity_fraction;
                (rates[i].abs() - vmax).abs() < 1e-6
            }) {
                at_bound += 1;
            }
            assert_eq!(in_place.phase, fresh.phase, "tick {tick}");
            phases[in_place.phase as usize] += 1;
        }
        assert!(phases.iter().all(|&n| n > 0), "ticks per phase {phases:?}");
        assert_eq!(in_place.qp_failures, 0);
        assert_eq!(fresh.qp_failures, 0);
        println!(
            "worst joint target difference {worst:e} rad, rate {worst_rate:e} rad/s, \
             {at_bound} ticks at a velocity bound"
        );
        assert!(worst < 1e-6, "joint targets differ by {worst:e} rad");
        assert!(at_bound > 0, "the script never reaches a velocity limit");
    }

    /// The arm left in another IK branch after a swing at the edge of the
    /// reach (shoulder roll and elbow near their limits: a configuration
    /// measured in a floating-base session).
    fn tangled_arm() -> RobotState {
        let mut state = RobotState::standing([-1.77, 0.0, 0.0]);
        state.q[22..29].copy_from_slice(&[1.47, 1.54, -1.57, 2.04, 0.62, 1.56, 0.34]);
        state
    }

    fn ready_error_after(settings: StrikeSettings, seconds: f64) -> f64 {
        let mut c = StrikeController::new(settings).unwrap();
        let state = tangled_arm();
        c.reset(&state);
        let idle = TaskCommand {
            base_target_xy: [-1.77, 0.0],
            racket_pos: [0.0; 3],
            racket_vel: [0.0; 3],
            time_to_strike: -1.0,
        };
        let mut out = JointCommand::default();
        for _ in 0..(seconds / settings.dt) as usize {
            c.step(&state, &idle, &mut out).unwrap();
        }
        let ready = ready_pose();
        (22..29)
            .map(|j| (c.reference_q()[j] - ready[j]).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_tangled_arm_unwinds_to_the_ready_pose_between_swings() {
        // Measured: after the 1 s wait the joint-space return brings every
        // arm joint within 0.2 rad of the ready pose in 0.75 s; through the
        // IK alone the arm is still 0.67 rad off then and needs 2.5 s.
        let settings = StrikeSettings::default();
        let unwound = ready_error_after(settings, 1.75);
        assert!(
            unwound < 0.25,
            "{unwound} rad from the ready pose after 1.75 s"
        );
        let slow = ready_error_after(
            StrikeSettings {
                unwind_above: 1e9,
                ..settings
            },
            1.75,
        );
        assert!(slow > 0.5, "the IK alone unwound to {slow} rad");
    }

    #[test]
    fn the_default_settings_are_valid() {
        assert_eq!(StrikeSettings::default().validate(), Ok(()));
    }

    #[test]
    fn kp_zero_negative_or_nan_is_rejected_naming_the_field() {
        // kp divides the velocity lead: kp = 0 gave NaN targets.
        for bad in [0.0, -400.0, f64::NAN, f64::INFINITY] {
            for i in [0, 3, N - 1] {
                let mut s = StrikeSettings::default();
                s.kp[i] = bad;
                let e = s.validate().unwrap_err();
                assert_eq!((e.field, e.index), ("kp", Some(i)));
                assert!(e.value.total_cmp(&bad).is_eq(), "{} for {bad}", e.value);
                let err = StrikeController::new(s).err().expect("kp {bad} accepted");
                assert!(matches!(err, StrikeError::Settings(_)));
                let message = err.to_string();
                assert!(message.contains(&format!("kp[{i}] = {bad}")), "{message}");
                assert!(message.contains("must be positive"), "{message}");
            }
        }
    }

    #[test]
    fn every_field_out_of_range_is_rejected_naming_the_field() {
        type Set = fn(&mut StrikeSettings, f64);
        let scalars: [(&str, Set, &[f64]); 18] = [
            ("dt", |s, v| s.dt = v, &[0.0]),
            ("unwind_above", |s, v| s.unwind_above = v, &[0.0, -1.0]),
            ("unwind_after", |s, v| s.unwind_after = v, &[-1.0]),
            ("position_gain", |s, v| s.position_gain = v, &[300.0]),
            ("normal_gain", |s, v| s.normal_gain = v, &[300.0]),
            ("normal_weight", |s, v| s.normal_weight = v, &[]),
            ("posture_weight", |s, v| s.posture_weight = v, &[0.0]),
            (
                "ready_posture_weight",
                |s, v| s.ready_posture_weight = v,
                &[0.0],
            ),
            ("posture_gain", |s, v| s.posture_gain = v, &[300.0]),
            (
                "velocity_fraction",
                |s, v| s.velocity_fraction = v,
                &[0.0, 1.5],
            ),
            (
                "waist_velocity_fraction",
                |s, v| s.waist_velocity_fraction = v,
                &[0.0, 1.5],
            ),
            ("limit_margin", |s, v| s.limit_margin = v, &[1.0]),
            ("follow_through", |s, v| s.follow_through = v, &[]),
            ("return_time", |s, v| s.return_time = v, &[0.0, 0.001]),
            (
                "inertia_feedforward",
                |s, v| s.inertia_feedforward = v,
                &[1.5],
            ),
            ("base_feedforward", |s, v| s.base_feedforward = v, &[1.5]),
            (
                "limit_approach_gain",
                |s, v| s.limit_approach_gain = v,
                &[0.0, 300.0],
            ),
            (
                "base_velocity_filter",
                |s, v| s.base_velocity_filter = v,
                &[],
            ),
        ];
        let always = [-1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        for (field, set, extra) in scalars {
            for &bad in always.iter().chain(extra) {
                let mut s = StrikeSettings::default();
                set(&mut s, bad);
                let e = s.validate().unwrap_err();
                assert_eq!((e.field, e.index), (field, None), "{field} = {bad}");
                assert!(e.value.total_cmp(&bad).is_eq());
                assert!(e.to_string().contains(&format!("{field} = {bad}")));
                let e = StrikeController::with_description(s, Description::g1())
                    .err()
                    .expect("rejected");
                assert!(matches!(e, StrikeError::Settings(x) if x.field == field));
            }
        }
        for bad in always {
            let mut s = StrikeSettings::default();
            s.kd[4] = bad;
            let e = s.validate().unwrap_err();
            assert_eq!((e.field, e.index), ("kd", Some(4)), "kd = {bad}");
        }
    }

    /// The largest distance of the racket (the reference joint angles on
    /// the state's pelvis: a PD that tracks exactly) from the racket
    /// reference while the pelvis sways sideways ±2 cm at 2 Hz, as on legs,
    /// under a strike far off whose point is where the racket starts, m.
    fn racket_off_its_reference_on_a_swaying_pelvis(s: StrikeSettings) -> f64 {
        let mut c = StrikeController::new(s).unwrap();
        let mut out = JointCommand::default();
        let mut state = RobotState::standing([-1.77, 0.0, 0.79]);
        state.q = ready_pose();
        let start = c.racket(&state, &ready_pose()).frame.translation.vector;
        let far_off = TaskCommand {
            base_target_xy: [-1.77, 0.0],
            racket_pos: start.into(),
            racket_vel: [0.01, 0.0, 0.0],
            time_to_strike: 2.0,
        };
        let mut worst = 0.0f64;
        for tick in 0..300 {
            let t = s.dt * tick as f64;
            state.base_pos[1] = 0.02 * (std::f64::consts::TAU * 2.0 * t).sin();
            state.base_lin_vel = [0.0; 3]; // unmeasured: the controller differentiates
            c.step(&state, &far_off, &mut out).unwrap();
            state.q = *c.reference_q();
            if tick >= 50 {
                let racket = c.racket(&state, c.reference_q()).frame.translation.vector;
                worst = worst.max((racket - c.reference().0).norm());
            }
        }
        worst
    }

    #[test]
    fn the_pelvis_motion_feedforward_keeps_the_racket_on_its_reference() {
        let with = racket_off_its_reference_on_a_swaying_pelvis(StrikeSettings::default());
        let without = racket_off_its_reference_on_a_swaying_pelvis(StrikeSettings {
            base_feedforward: 0.0,
            ..StrikeSettings::default()
        });
        let unfiltered = racket_off_its_reference_on_a_swaying_pelvis(StrikeSettings {
            base_velocity_filter: 0.0,
            ..StrikeSettings::default()
        });
        // Without it the racket trails by about the sway's speed over
        // position_gain: 0.25 m/s / 20 = 1.3 cm. With it what is left is the
        // velocity estimate's lag (the filter's 20 ms, or one period).
        assert!(without > 0.008, "without: {without} m");
        assert!(with < 0.4 * without, "with: {with} m, without: {without} m");
        assert!(
            unfiltered < with,
            "unfiltered: {unfiltered} m, with: {with} m"
        );
    }

    #[test]
    fn the_pelvis_velocity_estimate_converges_to_a_constant_motion() {
        let (dt, tau) = (0.004, 0.02);
        let v = Vector3::new(0.3, -1.2, 0.05);
        let mut m = BaseMotion::REST;
        for k in 0..100 {
            m.observe(
                Vector3::new(-1.77, 0.2, 0.79) + v * (dt * k as f64),
                dt,
                tau,
            );
        }
        // 99 differences through a first-order filter of 5.0 periods.
        let left = (1.0 - dt / (tau + dt)).powi(98);
        assert!((m.velocity - v).norm() <= v.norm() * left * 1.01 + 1e-12);
        let mut raw = BaseMotion::REST;
        raw.observe(Vector3::zeros(), dt, 0.0);
        raw.observe(v * dt, dt, 0.0);
        assert!(
            (raw.velocity - v).norm() < 1e-12,
            "a zero time constant is the raw difference"
        );
    }

    #[test]
    fn waist_yaw_only_swings_the_yaw_and_leaves_roll_and_pitch_where_they_are() {
        let s = StrikeSettings {
            waist_yaw_only: true,
            waist_velocity_fraction: 0.1,
            ..StrikeSettings::default()
        };
        let mut c = StrikeController::new(s).unwrap();
        let mut out = JointCommand::default();
        let mut yaw_moved = 0.0f64;
        for tick in 0..400 {
            let (mut state, task) = script(tick, s.dt, &out);
            // Someone else holds roll and pitch away from the ready pose.
            state.q[13] = 0.05;
            state.q[14] = -0.04;
            c.step(&state, &task, &mut out).unwrap();
            // Roll and pitch: planned from where they are, never moved (the
            // QP's box [0, 0] leaves its interior-point rounding).
            assert!((c.reference_q()[13] - 0.05).abs() < 1e-9, "tick {tick}");
            assert!((c.reference_q()[14] + 0.04).abs() < 1e-9, "tick {tick}");
            let yaw_rate_limit = JOINTS[12].velocity * s.waist_velocity_fraction;
            assert!(c.dq_ref[0].abs() <= yaw_rate_limit + 1e-9, "tick {tick}");
            yaw_moved = yaw_moved.max((c.reference_q()[12] - ready_pose()[12]).abs());
        }
        assert!(yaw_moved > 0.05, "the yaw swung {yaw_moved} rad");
    }

    #[test]
    fn the_edges_of_the_ranges_are_accepted_and_give_finite_commands() {
        let s = StrikeSettings {
            position_gain: 0.0,
            normal_gain: 0.0,
            normal_weight: 0.0,
            posture_gain: 1.0 / 0.004,
            velocity_fraction: 1.0,
            limit_margin: 0.0,
            follow_through: 0.0,
            return_time: 0.004,
            inertia_feedforward: 0.0,
            limit_approach_gain: 1.0 / 0.004,
            base_feedforward: 0.0,
            base_velocity_filter: 0.0,
            kd: [0.0; N],
            ..StrikeSettings::default()
        };
        let mut c = StrikeController::new(s).unwrap();
        let mut out = JointCommand::default();
        for tick in 0..400 {
            let (state, task) = script(tick, s.dt, &out);
            c.step(&state, &task, &mut out).unwrap();
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            assert!(finite(&out.q) && finite(&out.tau_ff), "tick {tick}");
        }
    }

    #[test]
    fn joints_brake_toward_their_limits_and_stay_inside_the_margin() {
        let s = StrikeSettings::default();
        let mut c = StrikeController::new(s).unwrap();
        let mut out = JointCommand::default();
        let mut state = RobotState::standing([-1.77, 0.0, 0.79]);
        state.q = ready_pose();
        // A racket far out of reach, high ahead and then low across: the
        // arm and the waist swing to their limits and back (with the
        // limits' old hard stop, the waist's pitch ran into its margin at
        // 11.8 rad/s).
        let unreachable = |tick: usize| TaskCommand {
            base_target_xy: [-1.77, 0.0],
            racket_pos: if (tick / 60).is_multiple_of(2) {
                [-0.9, -0.4, 1.4]
            } else {
                [-1.2, 0.6, 0.3]
            },
            racket_vel: [3.0, 0.0, 1.0],
            time_to_strike: 0.1,
        };
        let mut braked = 0;
        for tick in 0..240 {
            let before = c.q_ref;
            c.step(&state, &unreachable(tick), &mut out).unwrap();
            state.q = c.q_ref;
            for (i, &j) in ACTIVE.iter().enumerate() {
                let (lo, hi) = (
                    JOINTS[j].lower + s.limit_margin,
                    JOINTS[j].upper - s.limit_margin,
                );
                let q = c.q_ref[j];
                assert!(
                    q >= lo - 1e-9 && q <= hi + 1e-9,
                    "tick {tick} joint {j}: {q}"
                );
                let rate = c.dq_ref[i];
                let room = if rate > 0.0 {
                    hi - before[j]
                } else {
                    before[j] - lo
                };
                assert!(
                    rate.abs() <= s.limit_approach_gain * room.max(0.0) + 1e-9,
                    "tick {tick} joint {j}: rate {rate} with {room} rad left"
                );
                let vmax = JOINTS[j].velocity * s.velocity_fraction;
                braked += usize::from(rate.abs() > 1e-3 && rate.abs() < 0.5 * vmax && room < 0.1);
            }
        }
        assert!(braked > 0, "no joint came near its limit");
    }

    #[test]
    fn hermite_meets_both_ends() {
        let (p0, v0) = (Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0));
        let (p1, v1) = (Vector3::new(1.0, 0.0, 0.5), Vector3::new(3.0, 0.0, 0.0));
        let (a, va) = hermite(&p0, &v0, &p1, &v1, 0.4, 0.0);
        let (b, vb) = hermite(&p0, &v0, &p1, &v1, 0.4, 0.4);
        assert!((a - p0).norm() < 1e-12 && (va - v0).norm() < 1e-12);
        assert!((b - p1).norm() < 1e-12 && (vb - v1).norm() < 1e-12);
        // Velocity is the derivative of position.
        let (c, vc) = hermite(&p0, &v0, &p1, &v1, 0.4, 0.2);
        let (d, _) = hermite(&p0, &v0, &p1, &v1, 0.4, 0.2 + 1e-6);
        assert!(((d - c) / 1e-6 - vc).norm() < 1e-4);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = StrikeController::new(StrikeSettings::default()).unwrap();
        let state = RobotState::standing([-1.77, 0.0, 0.0]);
        let q = ready_pose();
        let k = c.racket(&state, &q);
        for (col, &j) in ACTIVE.iter().enumerate() {
            let mut q2 = q;
            q2[j] += 1e-6;
            let k2 = c.racket(&state, &q2);
            let dp = (k2.frame.translation.vector - k.frame.translation.vector) / 1e-6;
            assert!((dp - k.jp.column(col)).norm() < 1e-5, "joint {j}");
        }
    }

    /// Joint angles in the description's order.
    fn file_q(c: &Model, q: &[f64; NUM_JOINTS]) -> Vec<f64> {
        let mut out = vec![0.0; NUM_JOINTS];
        for (sdk, &f) in c.to_file.iter().enumerate() {
            out[f] = q[sdk];
        }
        out
    }

    #[test]
    fn scratch_kinematics_match_the_description() {
        let c = StrikeController::new(StrikeSettings::default()).unwrap();
        let mut state = RobotState::standing([0.3, -0.2, 0.78]);
        state.base_quat_wxyz = [0.9, 0.1, -0.2, 0.3];
        let mut scratch = Scratch::new(&c.model.desc);
        for k in 0..5 {
            let q = std::array::from_fn(|j| 0.3 * ((j * 7 + k) as f64).sin());
            let expected = c
                .model
                .desc
                .forward_kinematics(&pose_of(&state), &file_q(&c.model, &q))
                .unwrap();
            assert_eq!(c.model.poses(&state, &q, &mut scratch), &expected[..]);
        }
    }

    /// Potential energy of the links below the waist yaw, and the racket.
    fn potential(c: &StrikeController, state: &RobotState, q: &[f64; NUM_JOINTS]) -> f64 {
        let c = &c.model;
        let poses = c
            .desc
            .forward_kinematics(&pose_of(state), &file_q(c, q))
            .unwrap();
        let waist = c.desc.actuated[c.to_file[12]];
        let mut v = 0.0;
        for &l in &c.subtree[waist] {
            let link = &c.desc.links[l];
            v += link.inertial.mass
                * 9.81
                * (poses[l] * nalgebra::Point3::from(link.inertial.com)).z;
        }
        v + g1_model::RACKET_MASS * 9.81 * (poses[c.wrist_link] * c.mount).translation.z
    }

    #[test]
    fn gravity_torques_are_the_gradient_of_the_potential_energy() {
        let c = StrikeController::new(StrikeSettings::default()).unwrap();
        let state = RobotState::standing([0.3, -0.2, 0.0]);
        for q25 in [0.0, 0.8, 1.6] {
            let mut q = ready_pose();
            q[25] = q25;
            q[22] = -0.6;
            let tau = c.gravity_torques(&state, &q);
            for j in ACTIVE {
                let h = 1e-6;
                let (mut a, mut b) = (q, q);
                a[j] -= h;
                b[j] += h;
                let grad = (potential(&c, &state, &b) - potential(&c, &state, &a)) / (2.0 * h);
                assert!(
                    (tau[j] - grad).abs() < 1e-4,
                    "joint {j} at elbow {q25}: {} vs {grad}",
                    tau[j]
                );
            }
        }
    }
}
