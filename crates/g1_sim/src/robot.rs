//! The G1 as rapier bodies and joints, its PD actuators, base modes and racket.
//!
//! Links joined by fixed joints are merged into one rigid body (mass, centre of
//! mass and inertia combined exactly), so the 39 URDF links become 30 bodies and
//! 29 revolute joints. Joints are rapier impulse joints by default: on this
//! tree they step ≈9x faster than multibody joints (measured with
//! `hitter bench sim --joints multibody`); [`JointModel::Multibody`] is kept
//! for comparison and gives the same standing errors.
//!
//! Actuators: an explicit PD torque `τ = kp (q* − q) − kd q̇ + τ_ff` per joint,
//! clamped to the URDF effort limit, applied every physics step as an equal
//! and opposite torque pair about the joint axis (exact gains in N·m/rad; rapier
//! has no joint-torque API and its position motors did not give kp's static
//! stiffness, see `Robot::pre_step`). Rotor armature (SOURCE.md) is added to
//! the child body's inertia about the joint axis; the URDF gives no joint
//! damping or friction, so none is added. At the velocity limit a joint only
//! brakes.

use crate::convert::{pose, pose_f64, vec, vec_f64};
use crate::description::{Description, JointKind, Shape};
use crate::SimError;
use g1_model::JointCommand;
use g1_model::RobotState;
use g1_model::{JOINTS, NUM_JOINTS};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector2, Vector3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// How the pelvis moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BaseMode {
    /// Full dynamics: the robot stands on its feet.
    Floating,
    /// Pelvis welded at its start pose.
    Fixed,
    /// Pelvis driven kinematically toward the base target with speed and
    /// acceleration limits: a stand-in for trained legs.
    #[default]
    Kinematic,
}

impl BaseMode {
    /// Name as the CLI spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            BaseMode::Floating => "floating",
            BaseMode::Fixed => "fixed",
            BaseMode::Kinematic => "kinematic",
        }
    }
}

/// Joint formulation in rapier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointModel {
    /// Impulse joints (maximal coordinates, iterative constraints).
    #[default]
    Impulse,
    /// Multibody joints (reduced coordinates).
    Multibody,
}

/// Speed and acceleration limits of the kinematic pelvis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseLimits {
    /// m/s.
    pub max_speed: f64,
    /// m/s².
    pub max_accel: f64,
}

impl Default for BaseLimits {
    fn default() -> Self {
        Self {
            max_speed: 1.5,
            max_accel: 8.0,
        }
    }
}

/// Where the racket sits on `right_wrist_yaw_link` and what it weighs.
///
/// Racket frame as in the planner: z is the face normal, x points from the face
/// centre toward the grip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RacketConfig {
    /// Face centre in the wrist-yaw link frame, m.
    pub offset: [f64; 3],
    /// Racket frame orientation in the link frame, roll-pitch-yaw (URDF convention), rad.
    pub rpy: [f64; 3],
    /// Face radius, m.
    pub radius: f64,
    /// Mass added at the face centre, kg.
    pub mass: f64,
}

impl Default for RacketConfig {
    fn default() -> Self {
        Self {
            offset: g1_model::RACKET_OFFSET,
            rpy: g1_model::RACKET_RPY,
            radius: 0.075,
            mass: g1_model::RACKET_MASS,
        }
    }
}

impl RacketConfig {
    /// Racket frame in the wrist-yaw link frame.
    pub fn mount(&self) -> Isometry3<f64> {
        let [x, y, z] = self.offset;
        let [r, p, yaw] = self.rpy;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        )
    }
}

/// Everything that shapes the robot's model in the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Pelvis mode.
    pub base: BaseMode,
    /// Joint formulation.
    pub joints: JointModel,
    /// Kinematic pelvis limits.
    pub base_limits: BaseLimits,
    /// Add rotor armature to the joints.
    pub armature: bool,
    /// Floor on every body's principal moments of inertia, kg m².
    ///
    /// The G1 has links of 74–214 g with inertias of 1e-5 kg m² between heavy
    /// ones (waist roll/yaw, ankle pitch): in maximal coordinates the joint
    /// solver cannot hold them at a few iterations and the explicit PD reaction
    /// on them chatters at the step rate (measured: 14 rad/s at a still
    /// shoulder). 0.003 ≈ the smallest rotor armature on the robot (5020:
    /// 0.0036) removes it; the added inertia is of the order of the real rotors'
    /// that maximal coordinates cannot place in joint space.
    pub min_link_inertia: f64,
    /// Foot–floor friction coefficient.
    pub foot_friction: f64,
    /// The racket.
    pub racket: RacketConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            base: BaseMode::Kinematic,
            joints: JointModel::Impulse,
            base_limits: BaseLimits::default(),
            armature: true,
            min_link_inertia: 0.003,
            foot_friction: 1.0,
            racket: RacketConfig::default(),
        }
    }
}

/// Collision groups: the world (floor, table, net), robot links, the racket.
pub(crate) const WORLD_GROUP: Group = Group::GROUP_1;
pub(crate) const ROBOT_GROUP: Group = Group::GROUP_2;
pub(crate) const RACKET_GROUP: Group = Group::GROUP_3;

#[derive(Debug, Clone, Copy)]
struct ActuatedJoint {
    /// Set for multibody joints (their coordinates are initialised through it).
    multibody: Option<MultibodyJointHandle>,
    parent: usize,
    child: usize,
    /// Joint frames in the parent and child body frames (x is the axis).
    frame1: Isometry3<f64>,
    frame2: Isometry3<f64>,
    lower: f64,
    upper: f64,
    effort: f64,
    velocity: f64,
}

/// The kinematic pelvis' rate limiter.
#[derive(Debug, Clone, Copy)]
struct BaseFollower {
    target: Vector2<f64>,
    pos: Vector3<f64>,
    vel: Vector2<f64>,
    limits: BaseLimits,
    /// A velocity command (a robot's walking service) instead of the target.
    commanded: Option<Vector2<f64>>,
}

impl BaseFollower {
    /// Moves toward the target: speed toward it at most `max_speed` and what
    /// still lets it stop there, velocity change at most `max_accel dt`.
    fn step(&mut self, dt: f64) {
        let d = self.target - self.pos.xy();
        let dist = d.norm();
        let wanted = if let Some(v) = self.commanded {
            let speed = v.norm();
            if speed > self.limits.max_speed {
                v * (self.limits.max_speed / speed)
            } else {
                v
            }
        } else if dist < 1e-9 {
            Vector2::zeros()
        } else {
            let speed = self
                .limits
                .max_speed
                .min((2.0 * self.limits.max_accel * dist).sqrt())
                .min(dist / dt);
            d * (speed / dist)
        };
        let dv = wanted - self.vel;
        let max_dv = self.limits.max_accel * dt;
        let dv = if dv.norm() > max_dv {
            dv * (max_dv / dv.norm())
        } else {
            dv
        };
        self.vel += dv;
        self.pos.x += self.vel.x * dt;
        self.pos.y += self.vel.y * dt;
    }
}

/// What of one robot touches the world (floor, table, net), from the
/// contacts of the last physics step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorldContacts {
    /// Whether the left and right foot (`*_ankle_roll_link` and the
    /// `*_ankle_pitch_link` above it) touch.
    pub feet_touching: [bool; 2],
    /// The soles' linear velocity (the ankle roll bodies' centres of
    /// mass), world, m/s.
    pub feet_velocity: [[f64; 3]; 2],
    /// Bodies other than the feet that touch: a knee or hand on the floor,
    /// the racket or an arm on the table.
    pub other_bodies: usize,
}

/// The simulated robot: handles into a rapier world plus the joint bookkeeping.
#[derive(Debug, Clone)]
pub struct Robot {
    config: RobotConfig,
    bodies: Vec<RigidBodyHandle>,
    /// For every body: the link its frame is (the root of its merged links).
    body_root_link: Vec<usize>,
    /// For every link: its body and its pose in that body's frame.
    link_body: Vec<(usize, Isometry3<f64>)>,
    joints: Vec<ActuatedJoint>,
    base_body: usize,
    /// The bodies of the left and right foot: the ankle roll link (the
    /// sole) and the ankle pitch link above it, whose collision sphere
    /// touches the floor too when the robot stands.
    feet: [[usize; 2]; 2],
    racket_body: usize,
    racket_mount: Isometry3<f64>,
    racket_collider: ColliderHandle,
    follower: BaseFollower,
    command: JointCommand,
    torques: [f64; NUM_JOINTS],
    /// Joint angles before the last step and the rates from them (encoder-style
    /// finite differences, see [`Robot::pre_step`]).
    last_q: Option<[f64; NUM_JOINTS]>,
    rates: [f64; NUM_JOINTS],
    /// Notes made while building (mesh files not found, ...).
    pub warnings: Vec<String>,
}

/// One merged body: the links it holds.
struct BodyPlan {
    root_link: usize,
    links: Vec<(usize, Isometry3<f64>)>,
}

fn plan_bodies(desc: &Description) -> (Vec<BodyPlan>, Vec<(usize, Isometry3<f64>)>) {
    let mut link_body = vec![(usize::MAX, Isometry3::identity()); desc.links.len()];
    let mut plans: Vec<BodyPlan> = Vec::new();
    link_body[desc.root] = (0, Isometry3::identity());
    plans.push(BodyPlan {
        root_link: desc.root,
        links: vec![(desc.root, Isometry3::identity())],
    });
    for &j in &desc.topological {
        let joint = &desc.joints[j];
        let (body, parent_in_body) = link_body[joint.parent];
        match joint.kind {
            JointKind::Fixed => {
                let pose = parent_in_body * joint.origin;
                link_body[joint.child] = (body, pose);
                plans[body].links.push((joint.child, pose));
            }
            JointKind::Revolute => {
                link_body[joint.child] = (plans.len(), Isometry3::identity());
                plans.push(BodyPlan {
                    root_link: joint.child,
                    links: vec![(joint.child, Isometry3::identity())],
                });
            }
        }
    }
    (plans, link_body)
}

/// Mass, centre of mass and inertia about it of a set of links, in the body frame.
fn combined_inertial(
    desc: &Description,
    links: &[(usize, Isometry3<f64>)],
) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let mass: f64 = links
        .iter()
        .map(|(l, _)| desc.links[*l].inertial.mass)
        .sum();
    let com = if mass > 0.0 {
        links
            .iter()
            .map(|(l, pose)| {
                pose * nalgebra::Point3::from(desc.links[*l].inertial.com)
                    * desc.links[*l].inertial.mass
            })
            .fold(Vector3::zeros(), |acc, p| acc + p.coords)
            / mass
    } else {
        Vector3::zeros()
    };
    let mut inertia = Matrix3::zeros();
    for (l, pose) in links {
        let i = &desc.links[*l].inertial;
        let r = pose.rotation.to_rotation_matrix();
        let c = (pose * nalgebra::Point3::from(i.com)).coords - com;
        // Rotate the link's inertia into the body frame and shift it to the common COM.
        inertia += r.matrix() * i.inertia * r.matrix().transpose()
            + i.mass * (Matrix3::identity() * c.dot(&c) - c * c.transpose());
    }
    (mass, com, inertia)
}

fn collider_for(
    shape: &Shape,
    base_dir: Option<&std::path::Path>,
) -> Result<Option<ColliderBuilder>, String> {
    Ok(Some(match shape {
        Shape::Box { half_extents: h } => {
            ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
        }
        Shape::Capsule {
            radius,
            half_length,
        } => ColliderBuilder::capsule_z(*half_length as f32, *radius as f32),
        Shape::Cylinder {
            radius,
            half_length,
        } => ColliderBuilder::cylinder(*half_length as f32, *radius as f32),
        Shape::Sphere { radius } => ColliderBuilder::ball(*radius as f32),
        Shape::Mesh { filename, scale } => {
            let path = match base_dir {
                Some(dir) => dir.join(filename),
                None => filename.clone(),
            };
            let points = crate::stl::read_vertices(&path).map_err(|e| {
                format!(
                    "{}: {e}; link left without this collision shape",
                    path.display()
                )
            })?;
            // The URDF's scale (a millimetre STL carries 0.001): ignoring it
            // made a 100 m hull and the robot collapsed.
            let pts: Vec<Vector> = points
                .iter()
                .map(|p| vec(&p.component_mul(scale)))
                .collect();
            match ColliderBuilder::convex_hull(&pts) {
                Some(b) => b,
                None => return Ok(None),
            }
        }
    }))
}

/// Rotation that takes +x to `axis` (the joint frame's free axis is x in rapier).
fn x_to(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

/// Inputs to [`Robot::build`].
pub struct RobotSpawn<'a> {
    /// The kinematic description (29 joints named as the G1's).
    pub description: &'a Description,
    /// Directory that mesh file names are relative to.
    pub mesh_dir: Option<&'a std::path::Path>,
    /// Pelvis pose in the world at the start.
    pub base_pose: Isometry3<f64>,
    /// Joint angles at the start (SDK order).
    pub q0: [f64; NUM_JOINTS],
}

impl Robot {
    /// Adds the robot to `world`.
    pub fn build(
        world: &mut PhysicsWorld,
        spawn: &RobotSpawn,
        config: &RobotConfig,
    ) -> Result<Self, SimError> {
        let desc = spawn.description;
        let order = sdk_order(desc)?;
        let link_poses = link_poses(desc, &spawn.base_pose, &spawn.q0)?;
        let (plans, link_body) = plan_bodies(desc);
        let mut warnings = Vec::new();
        let racket_link = desc.link_index("right_wrist_yaw_link").ok_or_else(|| {
            SimError::Model("no link `right_wrist_yaw_link` to hold the racket".into())
        })?;
        let (racket_body, wrist_in_body) = link_body[racket_link];
        let body_of = |name: &str| {
            desc.link_index(name)
                .map(|l| link_body[l].0)
                .ok_or_else(|| SimError::Model(format!("no link `{name}` for a foot")))
        };
        let mut feet = [[0; 2]; 2];
        for (foot, side) in feet.iter_mut().zip(["left", "right"]) {
            *foot = [
                body_of(&format!("{side}_ankle_roll_link"))?,
                body_of(&format!("{side}_ankle_pitch_link"))?,
            ];
        }
        let racket_mount = wrist_in_body * config.racket.mount();

        // Armature per child body, about its joint axis (body frame).
        let mut extra_inertia = vec![Matrix3::zeros(); plans.len()];
        if config.armature {
            for (sdk, &file) in order.iter().enumerate() {
                let joint = &desc.joints[desc.actuated[file]];
                let a = joint.axis.into_inner();
                extra_inertia[link_body[joint.child].0] +=
                    g1_model::armature(sdk) * a * a.transpose();
            }
        }

        let mut bodies = Vec::with_capacity(plans.len());
        for (b, plan) in plans.iter().enumerate() {
            let (mass, com, inertia) = combined_inertial(desc, &plan.links);
            let mut inertia = inertia + extra_inertia[b];
            for k in 0..3 {
                inertia[(k, k)] = inertia[(k, k)].max(config.min_link_inertia);
            }
            let builder = if b == 0 {
                match config.base {
                    BaseMode::Floating => RigidBodyBuilder::dynamic(),
                    BaseMode::Fixed => RigidBodyBuilder::fixed(),
                    BaseMode::Kinematic => RigidBodyBuilder::kinematic_position_based(),
                }
            } else {
                RigidBodyBuilder::dynamic()
            };
            let m = inertia.map(|x| x as f32);
            let props = MassProperties::with_inertia_matrix(
                vec(&com),
                mass.max(1e-4) as f32,
                rapier3d::math::Matrix::from_cols_array(&[
                    m[(0, 0)],
                    m[(1, 0)],
                    m[(2, 0)],
                    m[(0, 1)],
                    m[(1, 1)],
                    m[(2, 1)],
                    m[(0, 2)],
                    m[(1, 2)],
                    m[(2, 2)],
                ]),
            );
            let body = builder
                .pose(pose(&link_poses[plan.root_link]))
                .additional_mass_properties(props)
                .sleeping(false)
                .can_sleep(false)
                .build();
            let handle = world.insert_body(body);
            for (link, link_in_body) in &plan.links {
                for c in &desc.links[*link].collisions {
                    match collider_for(&c.shape, spawn.mesh_dir) {
                        Ok(Some(builder)) => {
                            let mut local = link_in_body * c.origin;
                            if matches!(c.shape, Shape::Cylinder { .. }) {
                                // URDF cylinders run along z, rapier's along y.
                                local *= UnitQuaternion::from_axis_angle(
                                    &Vector3::x_axis(),
                                    std::f64::consts::FRAC_PI_2,
                                );
                            }
                            let is_foot = desc.links[*link].name.ends_with("ankle_roll_link");
                            let collider = builder
                                .position(pose(&local))
                                .density(0.0)
                                .friction(if is_foot {
                                    config.foot_friction as f32
                                } else {
                                    0.5
                                })
                                .collision_groups(InteractionGroups::new(
                                    ROBOT_GROUP,
                                    WORLD_GROUP,
                                    InteractionTestMode::And,
                                ))
                                .build();
                            world.insert_collider(collider, Some(handle));
                        }
                        Ok(None) => warnings.push(format!(
                            "link `{}`: degenerate mesh hull skipped",
                            desc.links[*link].name
                        )),
                        Err(e) => warnings.push(e),
                    }
                }
            }
            bodies.push(handle);
        }

        // The racket: a thin disc; rapier cylinders run along y, the face normal is racket z.
        let disc = racket_mount
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let racket_collider = world.insert_collider(
            ColliderBuilder::cylinder(0.005, config.racket.radius as f32)
                .position(pose(&disc))
                .mass(config.racket.mass as f32)
                .collision_groups(InteractionGroups::new(
                    RACKET_GROUP,
                    WORLD_GROUP,
                    InteractionTestMode::And,
                ))
                .build(),
            Some(bodies[racket_body]),
        );

        let mut joints = Vec::with_capacity(NUM_JOINTS);
        for &file in &order {
            let joint = &desc.joints[desc.actuated[file]];
            let (parent, parent_link_in_body) = link_body[joint.parent];
            let child = link_body[joint.child].0;
            let align = x_to(&joint.axis);
            let frame1 = parent_link_in_body * joint.origin * align;
            let frame2 = Isometry3::from_parts(Translation3::identity(), align);
            let generic = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(pose(&frame1))
                .local_frame2(pose(&frame2))
                .limits(
                    JointAxis::AngX,
                    [joint.limits.lower as f32, joint.limits.upper as f32],
                )
                .contacts_enabled(false)
                .build();
            let multibody = match config.joints {
                JointModel::Impulse => {
                    world.insert_impulse_joint(bodies[parent], bodies[child], generic);
                    None
                }
                JointModel::Multibody => {
                    let h = world
                        .insert_multibody_joint(bodies[parent], bodies[child], generic)
                        .ok_or_else(|| {
                            SimError::Model(format!(
                                "rapier refused multibody joint `{}`",
                                joint.name
                            ))
                        })?;
                    if let Some((mb, _)) = world.multibody_joints.get_mut(h) {
                        // Multibody joints carry a default damping of 0.1; the URDF says 0.
                        mb.damping_mut().fill(0.0);
                    }
                    Some(h)
                }
            };
            joints.push(ActuatedJoint {
                multibody,
                parent,
                child,
                frame1,
                frame2,
                lower: joint.limits.lower,
                upper: joint.limits.upper,
                effort: joint.limits.effort,
                velocity: joint.limits.velocity,
            });
        }
        if config.joints == JointModel::Multibody {
            // Multibody joints start at zero coordinates: move them to q0.
            for (sdk, joint) in joints.iter().enumerate() {
                if let Some(h) = joint.multibody {
                    if let Some((mb, link)) = world.multibody_joints.get_mut(h) {
                        if let Some(l) = mb.link_mut(link) {
                            l.joint.apply_displacement(&[spawn.q0[sdk] as f32]);
                        }
                    }
                }
            }
            if let Some(h) = joints.first().and_then(|j| j.multibody) {
                if let Some((mb, _)) = world.multibody_joints.get_mut(h) {
                    mb.forward_kinematics(&world.bodies, true);
                }
            }
        }
        let base = spawn.base_pose.translation.vector;
        let command = holding(&spawn.q0);
        Ok(Self {
            config: *config,
            bodies,
            body_root_link: plans.iter().map(|p| p.root_link).collect(),
            link_body,
            joints,
            base_body: 0,
            feet,
            racket_body,
            racket_mount,
            racket_collider,
            follower: BaseFollower {
                target: base.xy(),
                pos: base,
                vel: Vector2::zeros(),
                limits: config.base_limits,
                commanded: None,
            },
            command,
            torques: [0.0; NUM_JOINTS],
            last_q: None,
            rates: [0.0; NUM_JOINTS],
            warnings,
        })
    }

    /// Moves every body to the pose the description gives for pelvis `base`
    /// and joint angles `q0` (SDK order), at rest; the kinematic follower
    /// starts over there.
    pub(crate) fn place(
        &mut self,
        world: &mut PhysicsWorld,
        desc: &Description,
        base: &Isometry3<f64>,
        q0: &[f64; NUM_JOINTS],
    ) -> Result<(), SimError> {
        let link_poses = link_poses(desc, base, q0)?;
        for (b, &handle) in self.bodies.iter().enumerate() {
            let body = &mut world.bodies[handle];
            body.set_position(pose(&link_poses[self.body_root_link[b]]), true);
            body.set_linvel(Default::default(), true);
            body.set_angvel(Default::default(), true);
        }
        let xyz = base.translation.vector;
        self.follower = BaseFollower {
            target: xyz.xy(),
            pos: xyz,
            vel: Vector2::zeros(),
            limits: self.config.base_limits,
            commanded: None,
        };
        self.last_q = None;
        self.rates = [0.0; NUM_JOINTS];
        Ok(())
    }

    /// The configuration the robot was built with.
    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    /// The racket's collider (for ball contact queries).
    pub fn racket_collider(&self) -> ColliderHandle {
        self.racket_collider
    }

    /// The command the actuators currently track.
    pub fn command(&self) -> &JointCommand {
        &self.command
    }

    /// Sets the joint command held until the next one (SDK order). Targets
    /// outside the joint limits are clamped; non-finite entries are refused.
    pub fn set_command(&mut self, command: &JointCommand) -> Result<(), SimError> {
        for (j, spec) in JOINTS.iter().enumerate() {
            let ok = command.q[j].is_finite()
                && command.kp[j].is_finite()
                && command.kp[j] >= 0.0
                && command.kd[j].is_finite()
                && command.kd[j] >= 0.0
                && command.tau_ff[j].is_finite();
            if !ok {
                return Err(SimError::BadCommand(format!(
                    "joint {} ({}): q {} kp {} kd {} tau_ff {}",
                    j, spec.name, command.q[j], command.kp[j], command.kd[j], command.tau_ff[j]
                )));
            }
        }
        self.command = *command;
        for (j, joint) in self.joints.iter().enumerate() {
            self.command.q[j] = self.command.q[j].clamp(joint.lower, joint.upper);
        }
        Ok(())
    }

    /// The kinematic pelvis' target (x, y) in the world; ignored in the other modes.
    pub fn set_base_target(&mut self, xy: [f64; 2]) {
        self.follower.target = Vector2::from(xy);
        self.follower.commanded = None;
    }

    /// The kinematic pelvis' velocity (x, y) in the world, m/s, as a walking
    /// service would take it: speed and acceleration limited; it holds
    /// until the next call (zero stops it). Ignored in the other modes.
    pub fn set_base_velocity(&mut self, xy: [f64; 2]) {
        let v = Vector2::from(xy);
        self.follower.commanded = Some(if v.iter().all(|x| x.is_finite()) {
            v
        } else {
            Vector2::zeros()
        });
    }

    /// Joint angle of actuated joint `j` (SDK order).
    fn joint_angle(&self, world: &PhysicsWorld, j: usize) -> f64 {
        let joint = &self.joints[j];
        let b1 = &world.bodies[self.bodies[joint.parent]];
        let b2 = &world.bodies[self.bodies[joint.child]];
        let r1 = crate::convert::rot_f64(b1.position().rotation) * joint.frame1.rotation;
        let r2 = crate::convert::rot_f64(b2.position().rotation) * joint.frame2.rotation;
        let rel = r1.inverse() * r2;
        let (w, x) = if rel.w < 0.0 {
            (-rel.w, -rel.i)
        } else {
            (rel.w, rel.i)
        };
        2.0 * x.atan2(w)
    }

    /// Applies the PD law for the held command and moves the kinematic pelvis;
    /// call before every physics step.
    ///
    /// `τ = kp (q* − q) − kd q̇ + τ_ff`, clamped to the effort limit, is applied
    /// as an equal and opposite torque pair on the two bodies about the joint
    /// axis: exact in N·m/rad, explicit, and evaluated every physics step (1 kHz
    /// by default, like a motor driver's inner loop). rapier's joint motors are
    /// not used: measured here, a `ForceBased` position motor's static stiffness
    /// came out 2–11x below kp depending on the solver iterations, and an
    /// implicit velocity motor for the damping destabilised the 86 g waist-roll
    /// link between pelvis and torso.
    ///
    /// Joint rates are finite differences of the joint angles over the last
    /// step, as a motor driver gets them from its encoder. The bodies' relative
    /// angular velocity is not used: measured here, after a fast swing the
    /// wrist pitch body of the impulse-joint chain could report a steady
    /// -3.8 rad/s about its axis while its angle stayed still; damping that
    /// phantom rate held the wrist 0.7 rad off its target against the 5 N m
    /// effort limit.
    pub(crate) fn pre_step(&mut self, world: &mut PhysicsWorld, dt: f64) {
        for &b in &self.bodies {
            world.bodies[b].reset_torques(false);
        }
        let mut q_now = [0.0; NUM_JOINTS];
        for (j, q) in q_now.iter_mut().enumerate() {
            *q = self.joint_angle(world, j);
        }
        if let Some(last) = self.last_q {
            for ((rate, now), before) in self.rates.iter_mut().zip(&q_now).zip(&last) {
                *rate = (now - before) / dt;
            }
        }
        self.last_q = Some(q_now);
        for (j, &q) in q_now.iter().enumerate() {
            let dq = self.rates[j];
            let joint = &self.joints[j];
            let c = &self.command;
            let mut tau = c.kp[j] * (c.q[j] - q) - c.kd[j] * dq + c.tau_ff[j];
            // At the velocity limit the actuator cannot drive faster: it only brakes.
            if dq.abs() >= joint.velocity && tau * dq > 0.0 {
                tau = 0.0;
            }
            let tau = tau.clamp(-joint.effort, joint.effort);
            self.torques[j] = tau;
            let parent = self.bodies[joint.parent];
            let child = self.bodies[joint.child];
            let r1 = crate::convert::rot_f64(world.bodies[parent].position().rotation);
            let torque = vec(&((r1 * joint.frame1.rotation) * Vector3::x() * tau));
            world.bodies[child].add_torque(torque, false);
            world.bodies[parent].add_torque(-torque, false);
        }
        if self.config.base == BaseMode::Kinematic {
            self.follower.step(dt);
            let body = &mut world.bodies[self.bodies[self.base_body]];
            let mut next = *body.position();
            next.translation = vec(&self.follower.pos);
            body.set_next_kinematic_position(next);
        }
    }

    /// The joint torques applied in the last step (SDK order), N m.
    pub fn torques(&self) -> &[f64; NUM_JOINTS] {
        &self.torques
    }

    /// The robot's state as a controller sees it (SDK order; base pose privileged).
    pub fn state(&self, world: &PhysicsWorld) -> RobotState {
        let mut state = RobotState::standing([0.0; 3]);
        for j in 0..NUM_JOINTS {
            state.q[j] = self.joint_angle(world, j);
            // The rate over the last step (see `pre_step`).
            state.dq[j] = self.rates[j];
        }
        let base = &world.bodies[self.bodies[self.base_body]];
        let pose = self.base_pose(world);
        let q = pose.rotation;
        state.base_quat_wxyz = [q.w, q.i, q.j, q.k];
        state.base_ang_vel = (q.inverse() * vec_f64(base.angvel())).into();
        state.base_pos = pose.translation.vector.into();
        state.base_lin_vel = if self.config.base == BaseMode::Kinematic {
            [self.follower.vel.x, self.follower.vel.y, 0.0]
        } else {
            vec_f64(base.linvel()).into()
        };
        state
    }

    /// World pose of the pelvis.
    pub fn base_pose(&self, world: &PhysicsWorld) -> Isometry3<f64> {
        pose_f64(world.bodies[self.bodies[self.base_body]].position())
    }

    /// World pose of link `link` (description index).
    pub fn link_pose(&self, world: &PhysicsWorld, link: usize) -> Isometry3<f64> {
        let (body, in_body) = self.link_body[link];
        pose_f64(world.bodies[self.bodies[body]].position()) * in_body
    }

    /// Racket frame in the world and the velocity of the face centre.
    pub fn racket(&self, world: &PhysicsWorld) -> (Isometry3<f64>, Vector3<f64>, Vector3<f64>) {
        let body = &world.bodies[self.bodies[self.racket_body]];
        let frame = pose_f64(body.position()) * self.racket_mount;
        let centre = frame.translation.vector;
        let v = vec_f64(body.velocity_at_point(vec(&centre)));
        let w = vec_f64(body.angvel());
        (frame, v, w)
    }

    /// Applies an impulse (N s) at a world point of the racket (the ball's push).
    pub fn push_racket(
        &self,
        world: &mut PhysicsWorld,
        impulse: &Vector3<f64>,
        point: &Vector3<f64>,
    ) {
        world.bodies[self.bodies[self.racket_body]].apply_impulse_at_point(
            vec(impulse),
            vec(point),
            true,
        );
    }

    /// True when every body's pose and velocity are finite.
    pub fn is_finite(&self, world: &PhysicsWorld) -> bool {
        self.bodies.iter().all(|&b| {
            let body = &world.bodies[b];
            body.position().is_finite() && body.linvel().is_finite() && body.angvel().is_finite()
        })
    }

    /// Joint limits (lower, upper) in SDK order.
    pub fn limits(&self, j: usize) -> (f64, f64) {
        (self.joints[j].lower, self.joints[j].upper)
    }

    /// What of the robot touches the world (floor, table, net) after the
    /// last step: a body touches when one of its colliders has an active
    /// contact (robot colliders meet nothing else, see [`ROBOT_GROUP`]).
    pub fn world_contacts(&self, world: &PhysicsWorld) -> WorldContacts {
        let touching = |b: usize| {
            world.bodies[self.bodies[b]].colliders().iter().any(|&c| {
                world
                    .narrow_phase
                    .contact_pairs_with(c)
                    .any(|pair| pair.has_any_active_contact())
            })
        };
        let in_a_foot = |b: &usize| self.feet.iter().any(|f| f.contains(b));
        let other_bodies = (0..self.bodies.len())
            .filter(|b| !in_a_foot(b) && touching(*b))
            .count();
        WorldContacts {
            feet_touching: self.feet.map(|f| f.into_iter().any(touching)),
            feet_velocity: self
                .feet
                .map(|[sole, _]| vec_f64(world.bodies[self.bodies[sole]].linvel()).into()),
            other_bodies,
        }
    }

    /// Number of rigid bodies after merging fixed links.
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// The racket's orientation as a quaternion (for tests).
    pub fn racket_rotation(&self, world: &PhysicsWorld) -> UnitQuaternion<f64> {
        self.racket(world).0.rotation
    }

    pub(crate) fn base_handle(&self) -> RigidBodyHandle {
        self.bodies[self.base_body]
    }
}

/// World pose of every link of `desc` for pelvis `base` and joint angles `q` (SDK order).
fn link_poses(
    desc: &Description,
    base: &Isometry3<f64>,
    q: &[f64; NUM_JOINTS],
) -> Result<Vec<Isometry3<f64>>, SimError> {
    let mut q_file = vec![0.0; desc.dof()];
    for (sdk, &file) in sdk_order(desc)?.iter().enumerate() {
        q_file[file] = q[sdk];
    }
    Ok(desc.forward_kinematics(base, &q_file)?)
}

/// PD on `q` at the training gains of `g1_model::JOINTS`, no feed-forward.
pub(crate) fn holding(q: &[f64; NUM_JOINTS]) -> JointCommand {
    JointCommand {
        q: *q,
        kp: JOINTS.map(|j| j.kp),
        kd: JOINTS.map(|j| j.kd),
        tau_ff: [0.0; NUM_JOINTS],
    }
}

/// For each SDK joint, the index into `desc.actuated` of the joint with its name.
fn sdk_order(desc: &Description) -> Result<[usize; NUM_JOINTS], SimError> {
    if desc.dof() != NUM_JOINTS {
        return Err(SimError::Model(format!(
            "the model has {} actuated joints; the G1 simulator needs its {NUM_JOINTS}",
            desc.dof()
        )));
    }
    let names: Vec<&str> = desc.actuated_names().collect();
    let mut order = [0; NUM_JOINTS];
    for (sdk, spec) in JOINTS.iter().enumerate() {
        order[sdk] = names
            .iter()
            .position(|n| *n == spec.name)
            .ok_or_else(|| SimError::Model(format!("the model has no joint `{}`", spec.name)))?;
    }
    Ok(order)
}
