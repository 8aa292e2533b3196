//! The replay verifier: the planner node over a log's mocap frames, checked
//! against the strike commands the log recorded, bit for bit, with the
//! configuration the log carries.

use crate::error::{Result, RuntimeError};
use crate::files::same_file;
use crate::notes::PLANNER_CONFIG_NOTE;
use crate::scene::SceneWriter;
use ball_model::evaluation::{evaluate_set, EvalSummary, PlaneRule};
use ball_model::{EstimatorSettings, Predictor, Sample, Trajectory};
use messages::{Message, MocapFrame, StrikeMsg};
use mocap_io::{Log, Recorder};
use nodes::{PlannerNode, PlannerOutput};
use planner::PlannerConfig;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Where the replay's planner configuration comes from.
#[derive(Debug, Clone)]
pub enum ReplayConfig {
    /// The log's `planner_config` note, else the defaults.
    FromLog,
    /// This configuration, whatever the log says.
    Given(Box<PlannerConfig>),
}

/// The first field where a replayed strike command differs from the logged one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    pub frame: u64,
    pub t: f64,
    pub field: String,
    pub logged: String,
    pub replayed: String,
}

/// What a replay found (the JSON of `hitter replay --json`).
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// Mocap frames replayed.
    pub frames: usize,
    /// Frames with a strike planned.
    pub strike_frames: usize,
    /// Strike commands in the log.
    pub logged_strike_commands: usize,
    /// Frames whose logged command was compared.
    pub compared: usize,
    /// Frames the log has no command for (the planner missed them).
    pub frames_without_logged_command: usize,
    /// All compared and equal; `None` when the log holds no command.
    pub reproduced: Option<bool>,
    pub first_difference: Option<Difference>,
    /// The log reader's warning (a cut log).
    pub warning: Option<String>,
    /// Where the configuration came from: `log`, `given` or `defaults`.
    pub config_source: &'static str,
    /// HITTER's Fig. 3 over the log's balls, with the configuration's own
    /// ball model, table and estimator.
    pub eval: EvalSummary,
    /// Scene frames whose predicted path could not be drawn.
    #[serde(skip_serializing_if = "is_zero")]
    pub scene_rollout_errors: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl std::fmt::Display for ReplayReport {
    /// What `hitter replay` prints: the check, then the prediction table.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} mocap frames, {} with a strike planned",
            self.frames, self.strike_frames
        )?;
        match (self.reproduced, &self.first_difference) {
            (None, _) => writeln!(f, "the log holds no strike commands to check")?,
            (Some(true), _) => writeln!(
                f,
                "reproduced all {} logged strike commands bit for bit",
                self.compared
            )?,
            (Some(false), Some(d)) => writeln!(
                f,
                "first difference: frame {} (t {} s), {}: logged {}, replayed {}",
                d.frame, d.t, d.field, d.logged, d.replayed
            )?,
            (Some(false), None) => writeln!(
                f,
                "{} frames have no logged strike command (the planner missed them)",
                self.frames_without_logged_command
            )?,
        }
        if self.scene_rollout_errors > 0 {
            writeln!(
                f,
                "{} scene frames drawn without a predicted path",
                self.scene_rollout_errors
            )?;
        }
        write!(f, "{}", self.eval)
    }
}

/// The planner configuration a log recorded, if any.
pub fn logged_config(log: &Log) -> Result<Option<PlannerConfig>> {
    log.notes()
        .into_iter()
        .find(|(kind, _)| kind == PLANNER_CONFIG_NOTE)
        .map(|(_, text)| PlannerConfig::from_toml_str(&text, "the log's planner_config note"))
        .transpose()
        .map_err(RuntimeError::from)
}

/// Replays `log_path`; with `output`, writes the replay's topics and scene
/// there (never over the log itself).
pub fn replay(
    log_path: &Path,
    config: &ReplayConfig,
    output: Option<&PathBuf>,
) -> Result<ReplayReport> {
    if let Some(out) = output {
        if same_file(log_path, out) {
            return Err(RuntimeError::Input(format!(
                "the output {} is the log being replayed; choose another path",
                out.display()
            )));
        }
    }
    let log = Log::open(log_path)?;
    let frames = log.read::<MocapFrame>()?;
    if frames.is_empty() {
        return Err(RuntimeError::Input(format!(
            "{}: no hitter/mocap frames to replay",
            log_path.display()
        )));
    }
    let logged: HashMap<u64, StrikeMsg> = log
        .read::<StrikeMsg>()?
        .into_iter()
        .map(|s| (s.frame, s))
        .collect();
    let (config, config_source) = match (config, logged_config(&log)?) {
        (ReplayConfig::Given(c), _) => (**c, "given"),
        (ReplayConfig::FromLog, Some(c)) => (c, "log"),
        (ReplayConfig::FromLog, None) => (PlannerConfig::default(), "defaults"),
    };
    let mut node = PlannerNode::new(config)?;
    let mut recorder = output.map(|p| Recorder::create(p)).transpose()?;
    let mut scene = match recorder.as_mut() {
        Some(r) => Some(SceneWriter::for_planner(r, &config)?),
        None => None,
    };
    let (mut planned, mut compared) = (0usize, 0usize);
    let mut difference = None;
    let mut out = PlannerOutput::default();
    for f in &frames {
        node.process(f, &mut out);
        let s = &out.strike;
        planned += s.valid as usize;
        if let Some(old) = logged.get(&f.frame) {
            compared += 1;
            if difference.is_none() && json(old) != json(s) {
                difference = Some(first_difference(f, old, s));
            }
        }
        if let (Some(r), Some(sc)) = (recorder.as_mut(), scene.as_mut()) {
            r.write(f)?;
            r.write(&out.estimate)?;
            r.write(s)?;
            sc.frame(r, f, Some(&out.estimate), Some(s))?;
        }
    }
    if let Some(r) = recorder {
        r.finish()?;
    }
    let missing = frames.len().saturating_sub(compared);
    let predictor = Predictor::new(config.ball, config.table, config.predictor)?;
    let estimator = EstimatorSettings::for_model(config.predictor.model);
    let (_, eval) = evaluate_set(
        &ball_trajectories(&frames),
        &predictor,
        &estimator,
        PlaneRule::default(),
    )?;
    let reproduced = (!logged.is_empty()).then_some(difference.is_none() && missing == 0);
    Ok(ReplayReport {
        frames: frames.len(),
        strike_frames: planned,
        logged_strike_commands: logged.len(),
        compared,
        frames_without_logged_command: if logged.is_empty() { 0 } else { missing },
        reproduced,
        first_difference: difference,
        warning: log.warning.clone(),
        config_source,
        eval,
        scene_rollout_errors: scene.map_or(0, |s| s.rollout_errors),
    })
}

fn json<T: Message>(m: &T) -> serde_json::Value {
    serde_json::to_value(m).unwrap_or(serde_json::Value::Null)
}

/// The first field where two commands' JSON forms differ.
fn first_difference(f: &MocapFrame, old: &StrikeMsg, new: &StrikeMsg) -> Difference {
    let (ja, jb) = (json(old), json(new));
    let empty = serde_json::Map::new();
    let (oa, ob) = (
        ja.as_object().unwrap_or(&empty),
        jb.as_object().unwrap_or(&empty),
    );
    let (field, logged, replayed) = oa
        .iter()
        .find(|(k, v)| ob.get(*k) != Some(v))
        .map(|(k, v)| {
            let other = ob.get(k).map(|w| w.to_string()).unwrap_or_default();
            (k.clone(), v.to_string(), other)
        })
        .unwrap_or_default();
    Difference {
        frame: f.frame,
        t: f.t,
        field,
        logged,
        replayed,
    }
}

/// Cuts the frames into balls at gaps (unseen for > 0.15 s), for the evaluation.
fn ball_trajectories(frames: &[MocapFrame]) -> Vec<Trajectory> {
    let mut out = vec![];
    let mut current: Vec<Sample> = vec![];
    let mut last_seen = f64::NEG_INFINITY;
    for f in frames {
        if f.ball_valid {
            if f.t - last_seen > 0.15 && !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            current.push(Sample::new(f.t, f.ball));
            last_seen = f.t;
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out.into_iter()
        .enumerate()
        .map(|(i, samples)| Trajectory {
            name: format!("ball {i}"),
            samples,
            spin: None,
            table: None,
        })
        .collect()
}
