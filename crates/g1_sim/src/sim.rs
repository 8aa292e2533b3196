//! The simulator: world, robot, ball, mocap, stepped at a fixed rate.

use crate::ball::{Contact, RacketState, SimBall};
use crate::description::Description;
use crate::mocap::{MocapConfig, MocapSample, MocapSim};
use crate::robot::{Robot, RobotConfig, RobotSpawn, WorldContacts};
use crate::side::Side;
use crate::SimError;
use ball_model::{BallModel, BallParams, BallState, Table};
use g1_model::JointCommand;
use g1_model::RobotState;
use g1_model::{JOINTS, NUM_JOINTS};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Simulator settings (`[sim]` and sub-tables in TOML).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics step, s. 2 ms, the step of MuJoCo's G1 models (so speeds
    /// compare): the PD torque is recomputed every step (500 Hz, Unitree's
    /// low-level command rate), 50 Hz control is every 10 steps, and 360 Hz
    /// mocap is sampled exactly between steps.
    pub dt: f64,
    /// Solver iterations per step (rapier's `num_solver_iterations`, substeps
    /// of dt/n). 4 (rapier's default): with 2 the standing arms' joint error
    /// grows from 0.041 to 0.063 rad (measured).
    pub solver_iterations: usize,
    /// Pelvis (x, y) at the start, table frame, m (our end is x < 0).
    pub base_xy: [f64; 2],
    /// Robot model options.
    pub robot: RobotConfig,
    /// Ball parameters (same TOML as `hitter ball predict`).
    pub ball: BallParams,
    /// How the ball flies and bounces: `no_spin` (HITTER's drag and `Ch`/`Cv`
    /// bounce, the default) or `spin` (the Magnus term and the friction
    /// bounce, with the spin a launch gives it; see [`Sim::launch_spinning`]).
    pub ball_model: BallModel,
    /// Table geometry.
    pub table: Table,
    /// Simulated mocap.
    pub mocap: MocapConfig,
    /// Seed of every random choice in the simulator.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 0.002,
            solver_iterations: 4,
            // 0.4 m behind the hit plane at our end line (the planner's strike_plane_offset).
            base_xy: [-1.77, 0.0],
            robot: RobotConfig::default(),
            ball: BallParams::default(),
            ball_model: BallModel::NoSpin,
            table: Table::default(),
            mocap: MocapConfig::default(),
            seed: 0,
        }
    }
}

impl SimConfig {
    /// Checks the numbers before a world is built.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |what: &str, v: f64| SimError::Config(format!("{what} = {v} is not allowed"));
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(bad("dt (0 < dt <= 0.01 s)", self.dt));
        }
        if self.solver_iterations == 0 {
            return Err(bad("solver_iterations", 0.0));
        }
        self.ball
            .validate()
            .map_err(|e| SimError::Config(e.to_string()))?;
        self.table
            .validate()
            .map_err(|e| SimError::Config(e.to_string()))?;
        let m = &self.mocap;
        if !(m.rate.is_finite() && m.rate > 0.0) {
            return Err(bad("mocap.rate", m.rate));
        }
        for (what, v) in [
            ("mocap.ball_noise", m.ball_noise),
            ("mocap.base_noise", m.base_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(what, v));
            }
        }
        if !(0.0..=1.0).contains(&m.dropout_rate) {
            return Err(bad("mocap.dropout_rate", m.dropout_rate));
        }
        if !(m.latency.is_finite() && (0.0..=1.0).contains(&m.latency)) {
            return Err(bad("mocap.latency (0 <= latency <= 1 s)", m.latency));
        }
        let l = &self.robot.base_limits;
        if !(l.max_speed > 0.0 && l.max_accel > 0.0) {
            return Err(bad("robot.base_limits", l.max_speed.min(l.max_accel)));
        }
        Ok(())
    }
}

/// Where the robot model comes from.
#[derive(Debug, Clone, Default)]
pub enum ModelSource {
    /// The project's own description (primitive collisions).
    #[default]
    Builtin,
    /// A URDF file; meshes are read relative to its folder (convex hulls).
    Urdf(PathBuf),
}

/// The G1 in the table-tennis world (and, after [`Sim::add_opponent`], a
/// second G1 at the other end).
pub struct Sim {
    config: SimConfig,
    world: PhysicsWorld,
    robot: Robot,
    /// The opponent G1, mirrored at the x > 0 end.
    opponent: Option<Robot>,
    description: Description,
    mesh_dir: Option<PathBuf>,
    /// Our robot's pelvis pose at the start.
    spawn_pose: Isometry3<f64>,
    ball: Option<SimBall>,
    mocap: MocapSim,
    t: f64,
    steps: u64,
    contacts: Vec<Contact>,
    frames: Vec<MocapSample>,
    /// Frames captured but not yet delivered (`mocap.latency`), oldest first.
    in_flight: std::collections::VecDeque<MocapSample>,
    /// Our racket is the oracle's ([`Sim::set_oracle_racket`]).
    oracle_racket: bool,
    /// The strike the oracle racket makes next.
    oracle_strike: Option<OracleStrike>,
}

/// A strike of the oracle racket: at time `t` the ball, wherever it is,
/// meets a racket moving at `velocity` with face normal `normal` (table
/// frame), as a plan asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleStrike {
    pub t: f64,
    pub velocity: Vector3<f64>,
    pub normal: Vector3<f64>,
}

/// A racket's frame (z = face normal), face-centre velocity and angular
/// velocity, world frame.
pub type RacketMotion = (Isometry3<f64>, Vector3<f64>, Vector3<f64>);

fn no_opponent() -> SimError {
    SimError::Config("there is no opponent G1: call Sim::add_opponent first".into())
}

/// Lowest point of the sole boxes below the pelvis at `q`, m (negative).
fn sole_depth(desc: &Description, q_sdk: &[f64; NUM_JOINTS]) -> f64 {
    let names: Vec<&str> = desc.actuated_names().collect();
    let mut q = vec![0.0; desc.dof()];
    for (sdk, spec) in JOINTS.iter().enumerate() {
        if let Some(i) = names.iter().position(|n| *n == spec.name) {
            q[i] = q_sdk[sdk];
        }
    }
    let poses = desc
        .forward_kinematics(&Isometry3::identity(), &q)
        .expect("length checked");
    let mut lowest: f64 = 0.0;
    for name in ["left_ankle_roll_link", "right_ankle_roll_link"] {
        let Some(l) = desc.link_index(name) else {
            continue;
        };
        for c in &desc.links[l].collisions {
            let corners: Vec<Vector3<f64>> = match &c.shape {
                crate::description::Shape::Box { half_extents: h } => (0..8)
                    .map(|k| {
                        Vector3::new(
                            if k & 1 == 0 { -h.x } else { h.x },
                            if k & 2 == 0 { -h.y } else { h.y },
                            if k & 4 == 0 { -h.z } else { h.z },
                        )
                    })
                    .collect(),
                crate::description::Shape::Sphere { radius } => {
                    vec![Vector3::new(0.0, 0.0, -radius)]
                }
                _ => vec![Vector3::zeros()],
            };
            for corner in corners {
                let p = poses[l] * c.origin * nalgebra::Point3::from(corner);
                lowest = lowest.min(p.z);
            }
        }
    }
    lowest
}

/// A rapier world holding the scene (floor, table, net), stepping with the
/// config's gravity, time step and solver iterations.
fn scene_world(config: &SimConfig) -> PhysicsWorld {
    let mut world = PhysicsWorld::new();
    world.gravity = rapier3d::math::Vector::new(0.0, 0.0, -config.ball.gravity as f32);
    world.integration_parameters.dt = config.dt as f32;
    world.integration_parameters.num_solver_iterations = config.solver_iterations;
    crate::world::add_scene(&mut world, &config.table);
    world
}

/// The pelvis height (table frame) that holds the soles 1 mm above the
/// floor at joint angles `q` (SDK order).
fn standing_base_z(config: &SimConfig, desc: &Description, q: &[f64; NUM_JOINTS]) -> f64 {
    -config.table.height - sole_depth(desc, q) + 0.001
}

impl Sim {
    /// Builds the world with the robot standing in its default pose at `config.base_xy`.
    pub fn new(config: SimConfig, model: &ModelSource) -> Result<Self, SimError> {
        config.validate()?;
        let (description, mesh_dir) = match model {
            ModelSource::Builtin => (Description::g1(), None),
            ModelSource::Urdf(path) => (
                Description::from_urdf_file(path)?,
                path.parent().map(|p| p.to_path_buf()),
            ),
        };
        let mut world = scene_world(&config);
        let q0 = JOINTS.map(|j| j.default_q);
        let base_z = standing_base_z(&config, &description, &q0);
        let base_pose = Isometry3::from_parts(
            Translation3::new(config.base_xy[0], config.base_xy[1], base_z),
            UnitQuaternion::identity(),
        );
        let spawn = RobotSpawn {
            description: &description,
            mesh_dir: mesh_dir.as_deref(),
            base_pose,
            q0,
        };
        let robot = Robot::build(&mut world, &spawn, &config.robot)?;
        Ok(Self {
            mocap: MocapSim::new(config.mocap, config.seed),
            config,
            world,
            robot,
            opponent: None,
            description,
            mesh_dir,
            spawn_pose: base_pose,
            ball: None,
            t: 0.0,
            steps: 0,
            contacts: Vec::with_capacity(64),
            frames: Vec::with_capacity(64),
            in_flight: std::collections::VecDeque::with_capacity(512),
            oracle_racket: false,
            oracle_strike: None,
        })
    }

    /// Adds a second G1 at the other end, standing where ours stands seen
    /// from that end (mirrored: facing -x), with the same model and settings.
    /// It plays in its own frame (see [`crate::side`]); the ball touches the
    /// racket of the robot on whose half of the room it is.
    pub fn add_opponent(&mut self) -> Result<(), SimError> {
        if self.opponent.is_some() {
            return Err(SimError::Config("the opponent G1 is already there".into()));
        }
        let p = self.spawn_pose.translation.vector;
        let [x, y, z] = crate::side::mirror_point(p.into());
        let [w, i, j, k] = crate::side::mirror_quat_wxyz({
            let q = self.spawn_pose.rotation;
            [q.w, q.i, q.j, q.k]
        });
        let pose = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, i, j, k)),
        );
        let spawn = RobotSpawn {
            description: &self.description,
            mesh_dir: self.mesh_dir.as_deref(),
            base_pose: pose,
            q0: JOINTS.map(|j| j.default_q),
        };
        self.opponent = Some(Robot::build(&mut self.world, &spawn, &self.config.robot)?);
        Ok(())
    }

    /// True once [`Sim::add_opponent`] added the second G1.
    pub fn has_opponent(&self) -> bool {
        self.opponent.is_some()
    }

    fn robot_of(&self, side: Side) -> Result<&Robot, SimError> {
        match side {
            Side::Ours => Ok(&self.robot),
            Side::Theirs => self.opponent.as_ref().ok_or_else(no_opponent),
        }
    }

    fn robot_of_mut(&mut self, side: Side) -> Result<&mut Robot, SimError> {
        match side {
            Side::Ours => Ok(&mut self.robot),
            Side::Theirs => self.opponent.as_mut().ok_or_else(no_opponent),
        }
    }

    /// Holds a joint command on one robot's PD actuators.
    pub fn set_command_of(&mut self, side: Side, command: &JointCommand) -> Result<(), SimError> {
        self.robot_of_mut(side)?.set_command(command)
    }

    /// One robot's kinematic pelvis target (x, y), world (our table) frame.
    pub fn set_base_target_of(&mut self, side: Side, xy: [f64; 2]) -> Result<(), SimError> {
        self.robot_of_mut(side)?.set_base_target(xy);
        Ok(())
    }

    /// One robot's state, world (our table) frame: mirror the opponent's
    /// with [`crate::side::mirror_state`] for its own controller.
    pub fn robot_state_of(&self, side: Side) -> Result<RobotState, SimError> {
        Ok(self.robot_of(side)?.state(&self.world))
    }

    /// One robot's racket frame, face-centre velocity and angular velocity (world).
    pub fn racket_of(&self, side: Side) -> Result<RacketMotion, SimError> {
        Ok(self.robot_of(side)?.racket(&self.world))
    }

    /// Settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Physics steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The kinematic description in use.
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// The rapier world (read-only).
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// The ball parameters of the next [`Sim::launch`] (a world that draws
    /// its ball per serve, `rehearsal::world`).
    pub fn set_ball_params(&mut self, params: BallParams) -> Result<(), SimError> {
        params
            .validate()
            .map_err(|e| SimError::Config(format!("ball parameters: {e}")))?;
        self.config.ball = params;
        Ok(())
    }

    /// Puts a ball in flight (replacing any other) at `state` (its `t` is
    /// ignored: now), without spin.
    pub fn launch(&mut self, state: &BallState) -> Result<(), SimError> {
        self.launch_spinning(state, &Vector3::zeros())
    }

    /// Puts a ball in flight at `state` spinning at `spin` (rad/s, table
    /// frame). A spin needs `ball_model = "spin"`: the no-spin model has none.
    pub fn launch_spinning(
        &mut self,
        state: &BallState,
        spin: &Vector3<f64>,
    ) -> Result<(), SimError> {
        if !state.is_finite() || !spin.iter().all(|w| w.is_finite()) {
            return Err(SimError::Config(format!(
                "ball state not finite: {state:?}, spin {spin:?}"
            )));
        }
        let mut s = *state;
        s.t = self.t;
        let (params, table) = (self.config.ball, self.config.table);
        self.ball = Some(match self.config.ball_model {
            BallModel::Spin => SimBall::spinning(s, *spin, params, table),
            BallModel::NoSpin if *spin == Vector3::zeros() => SimBall::new(s, params, table),
            BallModel::NoSpin => {
                return Err(SimError::Config(format!(
                    "a spinning launch ({spin:?} rad/s) needs ball_model = \"spin\""
                )))
            }
        });
        Ok(())
    }

    /// Removes the ball.
    pub fn remove_ball(&mut self) {
        self.ball = None;
    }

    /// The ball, when there is one.
    pub fn ball(&self) -> Option<&SimBall> {
        self.ball.as_ref()
    }

    /// Sets the joint command (held until the next one).
    pub fn set_command(&mut self, command: &JointCommand) -> Result<(), SimError> {
        self.robot.set_command(command)
    }

    /// Sets the kinematic pelvis' target.
    pub fn set_base_target(&mut self, xy: [f64; 2]) {
        self.robot.set_base_target(xy);
    }

    /// Sets the kinematic pelvis' velocity instead of a target: speed and
    /// acceleration limited, held until the next call.
    pub fn set_base_velocity(&mut self, xy: [f64; 2]) {
        self.robot.set_base_velocity(xy);
    }

    /// The robot state (what `hitter/robot_state` carries).
    pub fn robot_state(&self) -> RobotState {
        self.robot.state(&self.world)
    }

    /// Advances one physics step: actuators, ball (with contacts and the
    /// racket's share of the impulse), rigid bodies, then mocap frames due in the step.
    pub fn step(&mut self) {
        let dt = self.config.dt;
        let t0 = self.t;
        self.robot.pre_step(&mut self.world, dt);
        if let Some(o) = &mut self.opponent {
            o.pre_step(&mut self.world, dt);
        }
        let ball_start = self.ball.as_ref().map(|b| (b.state, b.spin));
        let base_start = self.world.bodies[self.robot.base_handle()]
            .position()
            .translation;
        let oracle = self.oracle_racket
            && self
                .ball
                .as_ref()
                .is_some_and(|b| self.opponent.is_none() || b.state.p.x <= 0.0);
        if oracle {
            self.step_oracle_ball(t0, dt);
        } else if let Some(ball) = &mut self.ball {
            // The racket of the robot on the ball's half of the room.
            let player = match &mut self.opponent {
                Some(o) if ball.state.p.x > 0.0 => o,
                _ => &mut self.robot,
            };
            let (frame, v, w) = player.racket(&self.world);
            let racket = RacketState {
                frame,
                velocity: v,
                angular_velocity: w,
                radius: self.config.robot.racket.radius,
            };
            let (contacts, impulse) = ball.step(dt, Some(&racket));
            if let Some(j) = impulse {
                let point = contacts
                    .iter()
                    .find(|c| matches!(c.kind, crate::ball::ContactKind::Racket { .. }))
                    .map(|c| Vector3::from(c.p))
                    .unwrap_or(frame.translation.vector);
                player.push_racket(&mut self.world, &j, &point);
            }
            self.contacts.extend(contacts.iter().copied());
        }
        self.world.step();
        self.steps += 1;
        self.t = self.steps as f64 * dt;
        self.sample_mocap(t0, ball_start, crate::convert::vec_f64(base_start));
    }

    /// Our ball's step with the oracle racket: free flight (our arm's
    /// racket never touches it) but for the oracle's strike, at its time
    /// inside the step.
    fn step_oracle_ball(&mut self, t0: f64, dt: f64) {
        let Some(ball) = &mut self.ball else {
            return;
        };
        let strike = self.oracle_strike.filter(|o| o.t > t0 && o.t <= t0 + dt);
        let Some(o) = strike else {
            self.contacts.extend(ball.step(dt, None).0.iter().copied());
            return;
        };
        let before = o.t - t0;
        self.contacts
            .extend(ball.step(before, None).0.iter().copied());
        self.contacts.extend(ball.strike(&o.velocity, &o.normal));
        self.contacts
            .extend(ball.step(dt - before, None).0.iter().copied());
    }

    /// Makes our racket an oracle (`true`) or the arm's again: an oracle
    /// racket strikes the ball at [`Sim::set_oracle_strike`]'s time with
    /// its velocity and normal, wherever the ball and the arm are, and the
    /// arm's racket no longer touches the ball. What a session returns with
    /// it is what its plans would return executed exactly (the planner's
    /// bound, apart from the controller).
    pub fn set_oracle_racket(&mut self, on: bool) {
        self.oracle_racket = on;
        if !on {
            self.oracle_strike = None;
        }
    }

    /// The oracle racket's next strike (`None`: none planned).
    pub fn set_oracle_strike(&mut self, strike: Option<OracleStrike>) {
        self.oracle_strike = strike;
    }

    fn sample_mocap(
        &mut self,
        t0: f64,
        ball_start: Option<(BallState, Vector3<f64>)>,
        base_start: Vector3<f64>,
    ) {
        let base = &self.world.bodies[self.robot.base_handle()];
        let base_end = crate::convert::pose_f64(base.position());
        let q = base_end.rotation;
        let quat = [q.w, q.i, q.j, q.k];
        while self.mocap.next_time() <= self.t + 1e-12 {
            let ts = self.mocap.next_time();
            let u = ((ts - t0) / self.config.dt).clamp(0.0, 1.0);
            let base_pos = base_start.lerp(&base_end.translation.vector, u);
            let ball = match (&self.ball, ball_start) {
                (Some(ball), Some(start)) => {
                    // Fly from the latest known state at or before ts (a contact or the step start).
                    let anchor = self
                        .contacts
                        .iter()
                        .rev()
                        .take_while(|c| c.t >= t0)
                        .find(|c| c.t <= ts)
                        .map(|c| (c.after, c.spin_after))
                        .unwrap_or(start);
                    let s = if ball.alive || anchor.0.v.norm() > 0.0 {
                        ball.fly(&anchor.0, &anchor.1, (ts - anchor.0.t).max(0.0)).0
                    } else {
                        anchor.0
                    };
                    Some(s.p)
                }
                _ => None,
            };
            let sample = self.mocap.sample(ball, base_pos, quat);
            self.in_flight.push_back(sample);
        }
        // Deliver what the latency lets through by the end of this step.
        let latency = self.config.mocap.latency;
        while self
            .in_flight
            .front()
            .is_some_and(|f| f.t + latency <= self.t + 1e-12)
        {
            let f = self.in_flight.pop_front().expect("checked");
            self.frames.push(f);
        }
    }

    /// Takes the ball contacts since the last call.
    pub fn drain_contacts(&mut self) -> std::vec::Drain<'_, Contact> {
        self.contacts.drain(..)
    }

    /// Takes the mocap frames produced since the last call.
    pub fn drain_mocap(&mut self) -> std::vec::Drain<'_, MocapSample> {
        self.frames.drain(..)
    }

    /// Our pelvis' height above the floor, m.
    pub fn pelvis_height(&self) -> f64 {
        self.robot.base_pose(&self.world).translation.z + self.config.table.height
    }

    /// Whether our robot is down ([`crate::fall::is_down`]); cheap enough
    /// for every physics step (the pelvis pose only, no joint angles).
    pub fn fallen(&self) -> bool {
        crate::fall::is_down(&self.robot.base_pose(&self.world), self.config.table.height)
    }

    /// Puts our robot back on its feet where its pelvis is now (x, y; facing
    /// +x), standing in the default pose at rest, PD on the default pose: a
    /// fallen robot picked up between balls.
    pub fn stand_up(&mut self) -> Result<(), SimError> {
        let here = self.robot.state(&self.world).base_pos;
        let mut pose = self.spawn_pose;
        pose.translation.x = here[0];
        pose.translation.y = here[1];
        let q0 = JOINTS.map(|j| j.default_q);
        self.robot
            .place(&mut self.world, &self.description, &pose, &q0)?;
        self.robot.set_command(&crate::robot::holding(&q0))
    }

    /// Racket frame (z = face normal), face-centre velocity and angular velocity.
    pub fn racket(&self) -> RacketMotion {
        self.robot.racket(&self.world)
    }

    /// What of our robot touches the floor, table or net after the last step.
    pub fn world_contacts(&self) -> WorldContacts {
        self.robot.world_contacts(&self.world)
    }

    /// World pose of a link by name.
    pub fn link_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        self.description
            .link_index(name)
            .map(|l| self.robot.link_pose(&self.world, l))
    }

    /// True when every body and the ball are finite.
    pub fn is_finite(&self) -> bool {
        self.robot.is_finite(&self.world)
            && self
                .opponent
                .as_ref()
                .is_none_or(|o| o.is_finite(&self.world))
            && self.ball.as_ref().is_none_or(|b| b.state.is_finite())
    }

    /// A hash of the full physical state (bit-exact comparisons across runs).
    pub fn state_digest(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for (_, body) in self.world.bodies.iter() {
            let p = body.position();
            for x in [
                p.translation.x,
                p.translation.y,
                p.translation.z,
                p.rotation.x,
                p.rotation.y,
                p.rotation.z,
                p.rotation.w,
            ] {
                x.to_bits().hash(&mut h);
            }
            let v = body.linvel();
            let w = body.angvel();
            for x in [v.x, v.y, v.z, w.x, w.y, w.z] {
                x.to_bits().hash(&mut h);
            }
        }
        if let Some(b) = &self.ball {
            for x in b.state.p.iter().chain(b.state.v.iter()) {
                x.to_bits().hash(&mut h);
            }
        }
        h.finish()
    }
}

/// `hitter bench sim --shared-world`: several G1s stepped in one rapier world.
#[derive(Debug, Clone, Serialize)]
pub struct SharedWorldRow {
    /// G1s in the world.
    pub robots: usize,
    /// Physics steps of the world.
    pub steps: u64,
    /// Robot-steps per second (steps × robots / wall), one thread.
    pub robot_steps_per_s: f64,
    /// Largest |q − q_default| over robots, joints and steps, rad.
    pub max_joint_error_rad: f64,
    /// Every body stayed finite.
    pub finite: bool,
}

/// Steps `robots` standing G1s (kinematic base, standby PD, 1.5 m apart
/// along y; robots do not collide with each other) in one rapier world for
/// `seconds` simulated, on one thread. Rapier solves joints 4 or 8 at a
/// time (SIMD lanes) only in colours of at least 64 joints; one G1's 29
/// joints never fill one, several G1s in one world do: what a batch of
/// training worlds sharing a rapier world would gain per robot.
pub fn shared_world_bench(robots: usize, seconds: f64) -> Result<SharedWorldRow, SimError> {
    if robots == 0 || !(seconds > 0.0 && seconds.is_finite()) {
        return Err(SimError::Config(format!(
            "shared world: {robots} robots for {seconds} s (need at least one robot and a positive time)"
        )));
    }
    let config = SimConfig::default();
    let description = Description::g1();
    let mut world = scene_world(&config);
    let q0 = JOINTS.map(|j| j.default_q);
    let base_z = standing_base_z(&config, &description, &q0);
    let mut fleet = Vec::with_capacity(robots);
    for i in 0..robots {
        let y = 1.5 * (i as f64 - (robots - 1) as f64 / 2.0);
        let spawn = RobotSpawn {
            description: &description,
            mesh_dir: None,
            base_pose: Isometry3::from_parts(
                Translation3::new(config.base_xy[0], y, base_z),
                UnitQuaternion::identity(),
            ),
            q0,
        };
        let mut robot = Robot::build(&mut world, &spawn, &config.robot)?;
        robot.set_command(&crate::stand::Gains::Standby.command())?;
        fleet.push(robot);
    }
    let steps = (seconds / config.dt).round().max(1.0) as u64;
    let mut max_joint_error_rad = 0.0f64;
    let start = std::time::Instant::now();
    for step in 0..steps {
        for robot in &mut fleet {
            robot.pre_step(&mut world, config.dt);
        }
        world.step();
        // Every 10th step: the check is not what is timed.
        for robot in fleet.iter().filter(|_| step % 10 == 0) {
            let q = robot.state(&world).q;
            for (q, q0) in q.iter().zip(&q0) {
                max_joint_error_rad = max_joint_error_rad.max((q - q0).abs());
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    Ok(SharedWorldRow {
        robots,
        steps,
        robot_steps_per_s: (steps * robots as u64) as f64 / wall,
        max_joint_error_rad,
        finite: fleet.iter().all(|r| r.is_finite(&world)),
    })
}
