//! The Foxglove 3-D scene of a run: table, net, ball, the predicted path to
//! the strike and the racket target, written beside the topics.

use crate::error::Result;
use ball_model::{BallParams, BallState, PredictorSettings, Table};
use messages::{BallEstimateMsg, MocapFrame, StrikeMsg};
use mocap_io::{foxglove, Recorder};
use std::io::{Seek, Write};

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
