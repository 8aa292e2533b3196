//! The Foxglove 3-D scene of a run: table, net, ball, the predicted path to
//! the strike and the racket target, and the robot drawn as its collision
//! primitives posed by forward kinematics, written beside the topics.

use crate::error::Result;
use ball_model::{BallParams, BallState, PredictorSettings, Table};
use g1_model::description::{Description, Shape};
use g1_model::{RobotState, JOINTS, NUM_JOINTS};
use messages::{BallEstimateMsg, MocapFrame, StrikeMsg};
use mocap_io::foxglove::Primitive;
use mocap_io::{foxglove, Recorder};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use std::io::{Seek, Write};

/// The robot as primitives: the description's collision shapes at the
/// state's joint angles and base pose (meshes are left out).
pub struct RobotDrawing {
    desc: Description,
    /// For each SDK joint, its index in the description's actuated order.
    file_index: [usize; NUM_JOINTS],
    q_file: Vec<f64>,
    shapes: Vec<Primitive>,
    last: f64,
}

impl RobotDrawing {
    /// At most 30 drawings a second.
    const PERIOD: f64 = 1.0 / 30.0;

    /// The drawing of `desc` (29 joints named as the G1's).
    pub fn new(desc: Description) -> Result<Self> {
        let names: Vec<&str> = desc.actuated_names().collect();
        let mut file_index = [0; NUM_JOINTS];
        for (sdk, spec) in JOINTS.iter().enumerate() {
            file_index[sdk] = names.iter().position(|n| *n == spec.name).ok_or_else(|| {
                crate::RuntimeError::Settings(format!(
                    "the robot drawing's model has no joint `{}`",
                    spec.name
                ))
            })?;
        }
        Ok(Self {
            q_file: vec![0.0; desc.dof()],
            desc,
            file_index,
            shapes: Vec::new(),
            last: f64::NEG_INFINITY,
        })
    }

    /// The shapes for `state` (table frame).
    pub fn shapes(&mut self, state: &RobotState) -> &[Primitive] {
        for (sdk, &file) in self.file_index.iter().enumerate() {
            self.q_file[file] = state.q[sdk];
        }
        let base = Isometry3::from_parts(
            Translation3::from(Vector3::from(state.base_pos)),
            state.base_rotation(),
        );
        self.shapes.clear();
        let Ok(poses) = self.desc.forward_kinematics(&base, &self.q_file) else {
            return &self.shapes;
        };
        for (link, pose) in self.desc.links.iter().zip(&poses) {
            for c in &link.collisions {
                let at = pose * c.origin;
                let p: [f64; 3] = at.translation.vector.into();
                let r = at.rotation;
                let q = [r.w, r.i, r.j, r.k];
                match c.shape {
                    Shape::Box { half_extents: h } => self.shapes.push(Primitive::Cube {
                        p,
                        q,
                        size: (2.0 * h).into(),
                    }),
                    Shape::Cylinder {
                        radius,
                        half_length,
                    } => self.shapes.push(Primitive::Cylinder {
                        p,
                        q,
                        radius,
                        length: 2.0 * half_length,
                    }),
                    Shape::Capsule {
                        radius,
                        half_length,
                    } => {
                        self.shapes.push(Primitive::Cylinder {
                            p,
                            q,
                            radius,
                            length: 2.0 * half_length,
                        });
                        for end in [-half_length, half_length] {
                            let e = at * Point3::new(0.0, 0.0, end);
                            self.shapes.push(Primitive::Sphere {
                                p: e.coords.into(),
                                radius,
                            });
                        }
                    }
                    Shape::Sphere { radius } => self.shapes.push(Primitive::Sphere { p, radius }),
                    Shape::Mesh { .. } => {}
                }
            }
        }
        &self.shapes
    }

    /// Writes the robot at `t` to the scene topic (at most [`Self::PERIOD`] apart).
    pub fn draw(
        &mut self,
        recorder: &mut Recorder<impl Write + Seek>,
        t: f64,
        state: &RobotState,
    ) -> Result<()> {
        if t - self.last < Self::PERIOD {
            return Ok(());
        }
        self.last = t;
        let scene = foxglove::robot_scene(t, self.shapes(state));
        recorder.write_json(
            foxglove::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            foxglove::scene_update_schema,
            t,
            scene.to_string().as_bytes(),
        )?;
        Ok(())
    }
}

/// Foxglove scene and transforms for a frame and the latest plan.
pub struct SceneWriter {
    predictor: ball_model::Predictor,
    path: Vec<[f64; 3]>,
    last_scene: f64,
    /// Frames whose predicted path could not be drawn (a rollout error).
    pub rollout_errors: u64,
}

impl SceneWriter {
    /// 30 Hz is plenty for a viewer.
    const PERIOD: f64 = 1.0 / 30.0;

    /// Writes the static scene (the table and net of `table`); predicted
    /// paths are flown with `ball` and `settings`, the planner's own model.
    pub fn new(
        recorder: &mut Recorder<impl Write + Seek>,
        ball: BallParams,
        table: Table,
        settings: PredictorSettings,
    ) -> Result<Self> {
        let scene = foxglove::static_scene(
            0.0,
            table.length,
            table.width,
            table.height,
            table.net_height,
        );
        recorder.write_json(
            foxglove::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            foxglove::scene_update_schema,
            0.0,
            scene.to_string().as_bytes(),
        )?;
        Ok(Self {
            predictor: ball_model::Predictor::new(ball, table, settings)?,
            path: Vec::new(),
            last_scene: f64::NEG_INFINITY,
            rollout_errors: 0,
        })
    }

    /// The scene of the planner's configuration.
    pub fn for_planner(
        recorder: &mut Recorder<impl Write + Seek>,
        config: &planner::PlannerConfig,
    ) -> Result<Self> {
        Self::new(recorder, config.ball, config.table, config.predictor)
    }

    /// Draws one frame (at most [`Self::PERIOD`] apart).
    pub fn frame(
        &mut self,
        recorder: &mut Recorder<impl Write + Seek>,
        f: &MocapFrame,
        estimate: Option<&BallEstimateMsg>,
        strike: Option<&StrikeMsg>,
    ) -> Result<()> {
        if f.t - self.last_scene < Self::PERIOD {
            return Ok(());
        }
        self.last_scene = f.t;
        self.path.clear();
        let mut racket = None;
        if let (Some(e), Some(s)) = (estimate, strike.filter(|s| s.valid)) {
            let start = BallState::new(e.t, e.p, e.v);
            let path = &mut self.path;
            if self
                .predictor
                .rollout(&start, s.t_strike, |b| path.push(b.p.into()))
                .is_err()
            {
                // A non-finite estimate: draw no path, count it (the caller reports).
                self.rollout_errors += 1;
                self.path.clear();
            }
            racket = Some((s.racket_pos, s.racket_quat_wxyz));
            let pose = foxglove::racket_pose(f.t, s.racket_pos, s.racket_quat_wxyz);
            recorder.write_json(
                foxglove::RACKET_TOPIC,
                "foxglove.PoseInFrame",
                foxglove::pose_in_frame_schema,
                f.t,
                pose.to_string().as_bytes(),
            )?;
        }
        let scene =
            foxglove::dynamic_scene(f.t, f.ball_valid.then_some(f.ball), &self.path, racket);
        recorder.write_json(
            foxglove::SCENE_TOPIC,
            "foxglove.SceneUpdate",
            foxglove::scene_update_schema,
            f.t,
            scene.to_string().as_bytes(),
        )?;
        if f.base_valid {
            let tf = foxglove::base_transform(f.t, f.base_pos, f.base_quat_wxyz);
            recorder.write_json(
                foxglove::TF_TOPIC,
                "foxglove.FrameTransforms",
                foxglove::frame_transforms_schema,
                f.t,
                tf.to_string().as_bytes(),
            )?;
        }
        Ok(())
    }
}
