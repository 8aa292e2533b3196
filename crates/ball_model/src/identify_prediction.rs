//! Identification by what it is for: the ball parameters that predict best.
//!
//! [`crate::identify`] (HITTER's regression) chooses the drag and restitution
//! that explain each sample's acceleration and each bounce's velocity ratio.
//! Those are not the parameters that predict the crossing best: on TT3D the
//! regression's `Ch` 0.916 predicts worse than the shipped defaults (issue
//! 22). This fit runs the estimator over every training trajectory as it runs
//! live and keeps the estimate of every `frame_stride`-th frame between
//! `min_horizon` and `max_horizon` before the recorded crossing of the hit
//! plane. It then chooses the parameters that minimise a robust (Cauchy) loss
//! of those frames' prediction errors at the plane: the error in the plane
//! (y, z) and the time error as a distance along the flight (`|v_x| Δt`), each
//! divided by the error expected at the frame's horizon (`error_scale`), so
//! that every horizon counts alike and a frame far outside the bulk (a ghost
//! marker, a mis-detected bounce) barely counts at all.
//!
//! The solver is Levenberg–Marquardt on the iteratively reweighted residuals
//! with a forward-difference Jacobian, each parameter projected onto its
//! physical bounds ([`FitKey::bounds`]). The estimates depend a little on the
//! parameters (the estimator's acceleration prior and its bounce test use
//! them), so after a first fit they are taken again with the fitted
//! parameters and the fit repeated (`passes`).

use crate::dynamics::BallModel;
use crate::estimator::{BallEstimate, Estimator, EstimatorError, EstimatorSettings};
use crate::evaluation::{live_updates, median, scoring_plane, PlaneRule};
use crate::identify::{identify, IdentifyError, IdentifyReport, IdentifySettings};
use crate::identify_spin::{identify_spin, SpinReport};
use crate::params::{BallParams, Table};
use crate::predictor::{Predictor, PredictorError, PredictorSettings};
use crate::trajectory::Trajectory;
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// A parameter the prediction fit can choose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitKey {
    DragK,
    RestitutionH,
    RestitutionV,
    TableFriction,
    SpinParallelGain,
    SpinShrinkage,
}

impl FitKey {
    /// The key's name in the parameter TOML.
    pub fn name(self) -> &'static str {
        match self {
            FitKey::DragK => "drag_k",
            FitKey::RestitutionH => "restitution_h",
            FitKey::RestitutionV => "restitution_v",
            FitKey::TableFriction => "table_friction",
            FitKey::SpinParallelGain => "spin_parallel_gain",
            FitKey::SpinShrinkage => "spin_shrinkage",
        }
    }

    /// Its value in `params`.
    pub fn get(self, params: &BallParams) -> f64 {
        match self {
            FitKey::DragK => params.drag_k,
            FitKey::RestitutionH => params.restitution_h,
            FitKey::RestitutionV => params.restitution_v,
            FitKey::TableFriction => params.table_friction,
            FitKey::SpinParallelGain => params.spin_parallel_gain,
            FitKey::SpinShrinkage => params.spin_shrinkage,
        }
    }

    fn set(self, params: &mut BallParams, value: f64) {
        match self {
            FitKey::DragK => params.drag_k = value,
            FitKey::RestitutionH => params.restitution_h = value,
            FitKey::RestitutionV => params.restitution_v = value,
            FitKey::TableFriction => params.table_friction = value,
            FitKey::SpinParallelGain => params.spin_parallel_gain = value,
            FitKey::SpinShrinkage => params.spin_shrinkage = value,
        }
    }

    /// The range the fit keeps the key in: what labs report, widened (drag
    /// 0.10–0.15 1/m, `Ch` 0.6–0.96, `Cv` 0.86–0.96, μ 0.1–0.3).
    pub fn bounds(self) -> [f64; 2] {
        match self {
            FitKey::DragK => [0.03, 0.3],
            FitKey::RestitutionH => [0.4, 1.0],
            FitKey::RestitutionV => [0.6, 1.0],
            FitKey::TableFriction => [0.02, 0.8],
            FitKey::SpinParallelGain => [-2.0, 2.0],
            FitKey::SpinShrinkage => [0.0, 20.0],
        }
    }

    /// The keys a model's prediction depends on (the spin model's bounce
    /// has friction in place of `Ch`). `spin_parallel_gain` and `magnus_k`
    /// act in the estimator, whose estimates a pass holds fixed, so they
    /// are the start's (the regression fits them; [`fit_recordings`] then
    /// scans `spin_parallel_gain` by the prediction loss).
    pub fn for_model(model: BallModel) -> &'static [FitKey] {
        match model {
            BallModel::NoSpin => &[
                FitKey::DragK,
                FitKey::RestitutionH,
                FitKey::RestitutionV,
                FitKey::SpinShrinkage,
            ],
            BallModel::Spin => &[
                FitKey::DragK,
                FitKey::RestitutionV,
                FitKey::TableFriction,
                FitKey::SpinShrinkage,
            ],
        }
    }
}

/// Settings of [`identify_for_prediction`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionFitSettings {
    /// Frames closer to the crossing than this are not scored, s. Default 0.05.
    pub min_horizon: f64,
    /// Frames farther from the crossing than this are not scored, s. Default
    /// 0.55; 0.45 in [`PredictionFitSettings::for_model`] with the spin model.
    pub max_horizon: f64,
    /// Every how many qualifying frames of a trajectory one is kept
    /// (neighbouring frames' estimates are nearly the same). Default 2.
    pub frame_stride: usize,
    /// `[a, b]`: the prediction error expected `h` seconds before the
    /// crossing is `a + b h` (m); each frame's residual is divided by it.
    /// Default `[0.005, 0.1]` (the recordings' medians: 1.5 cm at 0.1 s, 5.5
    /// cm at 0.5 s).
    pub error_scale: [f64; 2],
    /// Levenberg–Marquardt iterations per pass. Default 25.
    pub max_iterations: usize,
    /// Fits, each on estimates taken with the previous one's parameters. Default 2.
    pub passes: usize,
    /// Where the hit plane of each trajectory is.
    pub rule: PlaneRule,
}

impl Default for PredictionFitSettings {
    fn default() -> Self {
        Self {
            min_horizon: 0.05,
            max_horizon: 0.55,
            frame_stride: 2,
            error_scale: [0.005, 0.1],
            max_iterations: 25,
            passes: 2,
            rule: PlaneRule::default(),
        }
    }
}

impl PredictionFitSettings {
    /// The settings `hitter ball fit` uses with `model`: the defaults, and
    /// with the spin model frames up to 0.45 s before the crossing. Its
    /// frames 0.45–0.55 s out are few (a ball is seen that early only on long
    /// flights) and their error is mostly the bounce's sideways kick, which
    /// the along-flight spin gives and no flight shows (docs/figures.md, the
    /// error budget); fitting them as well traded the 0.2–0.3 s timing for
    /// them. Five-fold cross-validation, spin model: MPI-IS 0.3 s 11.4 → 10.7
    /// ms (no worse than HITTER's plain method at every horizon, where it was
    /// 1 ms worse), TT3D 0.5 s 5.85 → 6.09 cm, SpinDOE 0.4 s 8.39 → 8.78 cm.
    /// The no-spin model keeps 0.55: with 0.45 its TT3D 0.5 s error rises
    /// from 7.52 to 7.60 cm (the plain method's: 7.44) and its Vicon timing
    /// by 0.2–3 ms.
    pub fn for_model(model: BallModel) -> Self {
        match model {
            BallModel::Spin => Self {
                max_horizon: 0.45,
                ..Self::default()
            },
            BallModel::NoSpin => Self::default(),
        }
    }
}

/// One fitted key.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedKey {
    pub key: FitKey,
    /// Value at the start and fitted.
    pub start: f64,
    pub value: f64,
    /// 1σ from the robust Gauss–Newton covariance at the solution.
    pub sigma: f64,
    /// Within 1e-6 of one of its bounds.
    pub at_bound: bool,
}

/// The outcome of [`identify_for_prediction`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionFitReport {
    /// The fitted parameters (the keys not fitted are the start's).
    #[serde(skip)]
    pub params: BallParams,
    pub keys: Vec<FittedKey>,
    /// Trajectories that gave frames, and the frames scored.
    pub trajectories: usize,
    pub frames: usize,
    /// Frames whose prediction misses the plane at the solution (net, floor).
    pub missed_frames: usize,
    /// Mean robust loss per frame at the start and at the solution.
    pub start_loss: f64,
    pub loss: f64,
    /// Median position error in the plane over the scored frames, m.
    pub start_median_error: f64,
    pub median_error: f64,
    /// Levenberg–Marquardt iterations over all passes.
    pub iterations: usize,
    /// The spin model's along-flight prior as [`fit_recordings`] chose it
    /// by this loss: `[start, chosen]` (`None` when it was not scanned).
    pub parallel_gain: Option<[f64; 2]>,
}

/// Errors of [`identify_for_prediction`].
#[derive(Debug, thiserror::Error)]
pub enum PredictionFitError {
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    #[error(transparent)]
    Predictor(#[from] PredictorError),
    #[error("prediction fit setting `{name}` is invalid: {reason}")]
    Settings {
        name: &'static str,
        reason: &'static str,
    },
    #[error("not enough data: {0}")]
    NotEnoughData(String),
}

/// One scored frame: the live estimate and the recorded crossing.
#[derive(Debug, Clone, Copy)]
struct Frame {
    estimate: BallEstimate,
    /// Index into the fit's tables.
    table: usize,
    plane_x: f64,
    t_cross: f64,
    yz: [f64; 2],
    /// Expected error at the frame's horizon, m.
    scale: f64,
}

/// A frame whose prediction does not reach the plane: a residual this many
/// scales away, which the Cauchy loss counts but hardly weighs.
const MISS: f64 = 10.0;

/// Most keys fitted at once (every [`FitKey`]).
const MAX_KEYS: usize = 6;

/// The frames of one pass and the model they are predicted with.
struct Problem<'a> {
    frames: Vec<Frame>,
    /// Trajectories that gave at least one frame.
    trajectories: usize,
    tables: Vec<Table>,
    keys: &'a [FitKey],
    predictor_settings: PredictorSettings,
}

impl Problem<'_> {
    fn params_at(&self, base: &BallParams, x: &[f64]) -> BallParams {
        params_with(base, self.keys, x)
    }

    /// Each frame's scaled residual `(Δy, Δz, |v_x| Δt) / scale`, `None`
    /// for a prediction that misses the plane.
    fn residuals(&self, params: &BallParams) -> Result<Vec<Option<[f64; 3]>>, PredictorError> {
        let predictors = self
            .tables
            .iter()
            .map(|t| Predictor::new(*params, *t, self.predictor_settings))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(self
            .frames
            .iter()
            .map(|f| {
                let hit = predictors[f.table]
                    .predict_estimate(&f.estimate, f.plane_x)
                    .ok()
                    .filter(|h| h.reached_plane())?;
                let s = hit.state;
                Some([
                    (s.p.y - f.yz[0]) / f.scale,
                    (s.p.z - f.yz[1]) / f.scale,
                    s.v.x.abs() * (s.t - f.t_cross) / f.scale,
                ])
            })
            .collect())
    }
}

fn norm2(r: &[f64; 3]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// A frame's squared residual; a miss counts [`MISS`] scales.
fn squared(r: &Option<[f64; 3]>) -> f64 {
    r.as_ref().map_or(MISS * MISS, norm2)
}

/// Mean Cauchy loss `ln(1 + |r|²)` per frame.
fn loss(residuals: &[Option<[f64; 3]>]) -> f64 {
    let sum: f64 = residuals.iter().map(|r| squared(r).ln_1p()).sum();
    sum / residuals.len().max(1) as f64
}

/// Median in-plane position error (m) of the frames that reach the plane.
fn median_position_error(problem: &Problem, residuals: &[Option<[f64; 3]>]) -> f64 {
    let mut errors = problem
        .frames
        .iter()
        .zip(residuals)
        .filter_map(|(f, r)| r.map(|r| f.scale * r[0].hypot(r[1])))
        .collect::<Vec<f64>>();
    median(&mut errors)
}

/// Chooses the `keys` that predict `trajectories` best (see the module
/// docs), from each of `starts` (the loss has local minima: a start from
/// the regression and one from the defaults find different ones on some
/// recordings); the best fit wins and keeps its start's other keys. The
/// report's `start` values are the winning start's, its start loss and
/// error those of the first start (NaN when no frame reaches the plane).
/// The candidates are compared on the frames of all of them.
/// Each trajectory is predicted on its own table ([`Trajectory::table`],
/// the standard one otherwise).
pub fn identify_for_prediction(
    trajectories: &[Trajectory],
    starts: &[BallParams],
    keys: &[FitKey],
    predictor_settings: &PredictorSettings,
    estimator_settings: &EstimatorSettings,
    settings: &PredictionFitSettings,
) -> Result<PredictionFitReport, PredictionFitError> {
    check_settings(settings, keys)?;
    if starts.is_empty() {
        return Err(PredictionFitError::Settings {
            name: "starts",
            reason: "at least one start is needed",
        });
    }
    for s in starts {
        s.validate().map_err(EstimatorError::from)?;
    }
    let mut outcomes = Vec::with_capacity(starts.len());
    for start in starts {
        outcomes.push(fit_from(
            trajectories,
            start,
            keys,
            predictor_settings,
            estimator_settings,
            settings,
        )?);
    }
    let iterations = outcomes.iter().map(|o| o.iterations).sum();
    let (first_loss, first_median) = (outcomes[0].start_loss, outcomes[0].start_median);
    // Each candidate is scored on every candidate's final frames (frames
    // taken with different parameters differ a little), so the choice
    // compares like with like.
    let mut scores = Vec::with_capacity(outcomes.len());
    for candidate in &outcomes {
        let params = candidate.problem.params_at(&candidate.start, &candidate.x);
        let mut total = 0.0;
        for o in &outcomes {
            total += loss(&o.problem.residuals(&params)?);
        }
        scores.push(total / outcomes.len() as f64);
    }
    let best_index = (0..outcomes.len())
        .min_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .expect("starts is not empty");
    let best = outcomes.swap_remove(best_index);
    let Outcome {
        problem,
        start,
        x_start,
        x,
        sigma,
        ..
    } = best;
    let params = problem.params_at(&start, &x);
    let r = problem.residuals(&params)?;
    Ok(PredictionFitReport {
        params,
        keys: keys
            .iter()
            .enumerate()
            .map(|(i, &key)| {
                let [lo, hi] = key.bounds();
                FittedKey {
                    key,
                    start: x_start[i],
                    value: x[i],
                    sigma: sigma[i],
                    at_bound: (x[i] - lo).abs() < 1e-6 || (x[i] - hi).abs() < 1e-6,
                }
            })
            .collect(),
        trajectories: problem.trajectories,
        frames: problem.frames.len(),
        missed_frames: r.iter().filter(|r| r.is_none()).count(),
        start_loss: first_loss,
        loss: loss(&r),
        start_median_error: first_median,
        median_error: median_position_error(&problem, &r),
        iterations,
        parallel_gain: None,
    })
}

fn params_with(base: &BallParams, keys: &[FitKey], x: &[f64]) -> BallParams {
    let mut p = *base;
    for (k, v) in keys.iter().zip(x) {
        k.set(&mut p, *v);
    }
    p
}

fn check_settings(s: &PredictionFitSettings, keys: &[FitKey]) -> Result<(), PredictionFitError> {
    let bad = |name, reason| Err(PredictionFitError::Settings { name, reason });
    if keys.is_empty() || keys.len() > MAX_KEYS {
        return bad("keys", "between one and six distinct keys must be fitted");
    }
    if keys.iter().enumerate().any(|(i, k)| keys[..i].contains(k)) {
        return bad("keys", "a key is listed twice");
    }
    if !(s.min_horizon.is_finite() && s.min_horizon >= 0.0 && s.max_horizon > s.min_horizon) {
        return bad("min_horizon", "must be finite, >= 0 and below max_horizon");
    }
    if !(s.max_horizon.is_finite() && s.max_horizon <= 5.0) {
        return bad("max_horizon", "must be finite and at most 5 s");
    }
    if s.frame_stride == 0 {
        return bad("frame_stride", "must be at least 1");
    }
    if !s.error_scale.iter().all(|v| v.is_finite() && *v >= 0.0) || s.error_scale[0] <= 0.0 {
        return bad("error_scale", "a must be positive, b >= 0, both finite");
    }
    if s.passes == 0 || s.passes > 10 {
        return bad("passes", "must be in [1, 10]");
    }
    if s.max_iterations > 1000 {
        return bad("max_iterations", "must be at most 1000");
    }
    Ok(())
}

/// Runs the estimator over every trajectory, as live, and keeps the frames to score.
fn collect<'a>(
    trajectories: &[Trajectory],
    params: &BallParams,
    keys: &'a [FitKey],
    predictor_settings: &PredictorSettings,
    estimator_settings: &EstimatorSettings,
    settings: &PredictionFitSettings,
) -> Result<Problem<'a>, PredictionFitError> {
    let mut problem = Problem {
        frames: Vec::new(),
        trajectories: 0,
        tables: Vec::new(),
        keys,
        predictor_settings: *predictor_settings,
    };
    for traj in trajectories {
        let Some((plane_x, t_cross, yz)) = scoring_plane(traj, settings.rule) else {
            continue;
        };
        let table = traj.table.unwrap_or_default();
        let table_index = match problem.tables.iter().position(|t| *t == table) {
            Some(i) => i,
            None => {
                problem.tables.push(table);
                problem.tables.len() - 1
            }
        };
        let mut est = Estimator::new(*estimator_settings, *params, table)?;
        let mut kept = 0usize;
        for (s, update) in live_updates(traj, &mut est, t_cross) {
            let Some(estimate) = update.estimate else {
                continue;
            };
            let horizon = t_cross - s.t;
            if !estimate.is_usable()
                || horizon < settings.min_horizon
                || horizon > settings.max_horizon
            {
                continue;
            }
            kept += 1;
            if kept == 1 {
                problem.trajectories += 1;
            }
            if !(kept - 1).is_multiple_of(settings.frame_stride) {
                continue;
            }
            let [a, b] = settings.error_scale;
            problem.frames.push(Frame {
                estimate,
                table: table_index,
                plane_x,
                t_cross,
                yz,
                scale: a + b * horizon,
            });
        }
    }
    if problem.frames.len() < 10 * keys.len() {
        return Err(PredictionFitError::NotEnoughData(format!(
            "{} usable frames between {} and {} s before a crossing; at least {} are needed",
            problem.frames.len(),
            settings.min_horizon,
            settings.max_horizon,
            10 * keys.len()
        )));
    }
    Ok(problem)
}

/// One start's fit over all passes.
struct Outcome<'a> {
    problem: Problem<'a>,
    start: BallParams,
    x_start: Vec<f64>,
    x: Vec<f64>,
    sigma: Vec<f64>,
    iterations: usize,
    /// Loss and median error at the start (first pass's frames).
    start_loss: f64,
    start_median: f64,
}

/// Every pass from `start`: frames taken with the current parameters, then
/// Levenberg–Marquardt from them.
fn fit_from<'a>(
    trajectories: &[Trajectory],
    start: &BallParams,
    keys: &'a [FitKey],
    predictor_settings: &PredictorSettings,
    estimator_settings: &EstimatorSettings,
    settings: &PredictionFitSettings,
) -> Result<Outcome<'a>, PredictionFitError> {
    let x_start: Vec<f64> = keys
        .iter()
        .map(|k| {
            let [lo, hi] = k.bounds();
            k.get(start).clamp(lo, hi)
        })
        .collect();
    let mut x = x_start.clone();
    let (mut iterations, mut sigma, mut first) = (0, Vec::new(), None);
    let mut problem = None;
    for _ in 0..settings.passes {
        let params = params_with(start, keys, &x);
        let p = collect(
            trajectories,
            &params,
            keys,
            predictor_settings,
            estimator_settings,
            settings,
        )?;
        if first.is_none() {
            let r = p.residuals(&params)?;
            first = Some((loss(&r), median_position_error(&p, &r)));
        }
        let its;
        (x, sigma, its) = levenberg_marquardt(&p, start, x, settings.max_iterations)?;
        iterations += its;
        problem = Some(p);
    }
    let problem = problem.expect("check_settings: passes >= 1");
    let (start_loss, start_median) = first.expect("at least one pass");
    Ok(Outcome {
        problem,
        start: *start,
        x_start,
        x,
        sigma,
        iterations,
        start_loss,
        start_median,
    })
}

/// Bounded Levenberg–Marquardt on the Cauchy loss (iteratively reweighted).
/// Returns the solution, each key's 1σ and the iterations taken.
fn levenberg_marquardt(
    problem: &Problem,
    base: &BallParams,
    mut x: Vec<f64>,
    max_iterations: usize,
) -> Result<(Vec<f64>, Vec<f64>, usize), PredictorError> {
    let n_keys = x.len();
    let bounds: Vec<[f64; 2]> = problem.keys.iter().map(|k| k.bounds()).collect();
    let mut r = problem.residuals(&problem.params_at(base, &x))?;
    let mut current = loss(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..max_iterations {
        iterations += 1;
        let (a, g) = &normal_equations(problem, base, &x, &r, &bounds)?;
        let mut accepted = false;
        for _ in 0..10 {
            let mut damped = a.clone();
            for i in 0..n_keys {
                damped[(i, i)] += lambda * a[(i, i)].max(1e-12);
            }
            let Some(step) = damped.lu().solve(&(-g)) else {
                lambda *= 4.0;
                continue;
            };
            let trial: Vec<f64> = (0..n_keys)
                .map(|i| (x[i] + step[i]).clamp(bounds[i][0], bounds[i][1]))
                .collect();
            let r_trial = problem.residuals(&problem.params_at(base, &trial))?;
            let trial_loss = loss(&r_trial);
            if trial_loss < current {
                let gain = (current - trial_loss) / current.max(1e-300);
                x = trial;
                r = r_trial;
                current = trial_loss;
                lambda = (lambda / 3.0).max(1e-9);
                accepted = gain > 1e-6;
                break;
            }
            lambda *= 4.0;
        }
        if !accepted {
            break;
        }
    }
    // The covariance at the solution (the loop's last normal equations
    // were taken one step before it).
    let (a, _) = normal_equations(problem, base, &x, &r, &bounds)?;
    let sigma = covariance_sigma(&a, &r, n_keys);
    Ok((x, sigma, iterations))
}

/// `Σ w JᵀJ` and `Σ w Jᵀ r` over the frames that reach the plane at `x` and
/// at each perturbed `x`, with Cauchy weights `w = 1 / (1 + |r|²)`.
fn normal_equations(
    problem: &Problem,
    base: &BallParams,
    x: &[f64],
    r: &[Option<[f64; 3]>],
    bounds: &[[f64; 2]],
) -> Result<(DMatrix<f64>, DVector<f64>), PredictorError> {
    let n_keys = x.len();
    let mut columns = Vec::with_capacity(n_keys);
    for i in 0..n_keys {
        let [lo, hi] = bounds[i];
        // A forward step, backward at the upper bound.
        let mut h = 1e-4 * (hi - lo);
        if x[i] + h > hi {
            h = -h;
        }
        let mut shifted = x.to_vec();
        shifted[i] += h;
        let r_shifted = problem.residuals(&problem.params_at(base, &shifted))?;
        columns.push((r_shifted, h));
    }
    let mut a = DMatrix::zeros(n_keys, n_keys);
    let mut g = DVector::zeros(n_keys);
    for (f, r_f) in r.iter().enumerate() {
        let Some(r_f) = r_f else { continue };
        let mut jac = [[0.0; 3]; MAX_KEYS];
        let mut usable = true;
        for (i, (r_shifted, h)) in columns.iter().enumerate() {
            match r_shifted[f] {
                Some(rs) => (0..3).for_each(|c| jac[i][c] = (rs[c] - r_f[c]) / h),
                None => usable = false,
            }
        }
        if !usable {
            continue;
        }
        let w = 1.0 / (1.0 + norm2(r_f));
        for i in 0..n_keys {
            g[i] += w * (0..3).map(|c| jac[i][c] * r_f[c]).sum::<f64>();
            for j in 0..n_keys {
                a[(i, j)] += w * (0..3).map(|c| jac[i][c] * jac[j][c]).sum::<f64>();
            }
        }
    }
    Ok((a, g))
}

/// 1σ of each key from `s² (Σ w JᵀJ)⁻¹`, `s²` the weighted residual variance.
fn covariance_sigma(a: &DMatrix<f64>, r: &[Option<[f64; 3]>], n_keys: usize) -> Vec<f64> {
    let hits: Vec<[f64; 3]> = r.iter().flatten().copied().collect();
    let dof = (3 * hits.len()).saturating_sub(n_keys).max(1) as f64;
    let s2 = hits
        .iter()
        .map(|r| {
            let q = norm2(r);
            q / (1.0 + q)
        })
        .sum::<f64>()
        / dof;
    // A key the frames do not see (e.g. spin_shrinkage with no curvature
    // carried) has an infinite σ; the others come from the rest of the matrix.
    let max_diag = (0..n_keys).map(|i| a[(i, i)]).fold(0.0, f64::max);
    let seen: Vec<usize> = (0..n_keys)
        .filter(|&i| a[(i, i)] > 1e-12 * max_diag && a[(i, i)] > 0.0)
        .collect();
    let sub = DMatrix::from_fn(seen.len(), seen.len(), |i, j| a[(seen[i], seen[j])]);
    let mut sigma = vec![f64::INFINITY; n_keys];
    if let Some(inv) = sub.try_inverse() {
        for (k, &i) in seen.iter().enumerate() {
            sigma[i] = (s2 * inv[(k, k)]).max(0.0).sqrt();
        }
    }
    sigma
}

impl std::fmt::Display for PredictionFitReport {
    /// What `hitter ball fit --objective prediction` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "prediction fit on {} trajectories, {} frames ({} miss the plane), {} iterations",
            self.trajectories, self.frames, self.missed_frames, self.iterations
        )?;
        writeln!(
            f,
            "  median position error on those frames {:.2} -> {:.2} cm, robust loss {:.4} -> {:.4}",
            100.0 * self.start_median_error,
            100.0 * self.median_error,
            self.start_loss,
            self.loss
        )?;
        for k in &self.keys {
            writeln!(
                f,
                "  {:<18} = {:.4} ± {:.4}   (from {:.4}){}",
                k.key.name(),
                k.value,
                k.sigma,
                k.start,
                if k.at_bound { "  (at its bound)" } else { "" }
            )?;
        }
        if let Some([start, chosen]) = self.parallel_gain {
            writeln!(
                f,
                "  {:<18} = {chosen:.2}             (from {start:.2}; the scan's best of ±{GAIN_SCAN_SPAN} in {GAIN_SCAN_STEP} steps)",
                "spin_parallel_gain",
            )?;
        }
        Ok(())
    }
}

/// Half the span and the step of [`scan_parallel_gain`]'s grid around the
/// regression's `spin_parallel_gain`.
const GAIN_SCAN_SPAN: f64 = 0.4;
const GAIN_SCAN_STEP: f64 = 0.1;

/// The spin model's `spin_parallel_gain` chosen for prediction. The prior of
/// the along-flight spin ω∥ acts in the estimator, whose estimates a fit pass
/// holds fixed, so the Levenberg–Marquardt fit cannot move it, and the
/// regression chooses it by the bounces' tangential velocity, which is not
/// what predicts best: the sideways kick ω∥ gives is most of the long-horizon
/// error (docs/figures.md, the error budget). So `fit` runs again with the
/// gain of every start moved over a grid ±[`GAIN_SCAN_SPAN`] around the
/// regression's (estimates retaken with it), and the lowest loss wins; `report`
/// is the fit at the regression's gain. Five-fold cross-validation, spin
/// model, 0.3 s: SpinDOE 6.55 → 5.95 cm, TT3D 2.99 → 2.83, MPI-IS 1.32 →
/// 1.24, Vicon 1.39 → 1.34 (docs/figures.md); nine fits instead of one,
/// the eight of the grid in parallel.
fn scan_parallel_gain(
    report: PredictionFitReport,
    starts: &[BallParams],
    fit: impl Fn(&[BallParams]) -> Result<PredictionFitReport, PredictionFitError> + Sync,
) -> Result<PredictionFitReport, PredictionFitError> {
    let start = report.params.spin_parallel_gain;
    let [lo, hi] = FitKey::SpinParallelGain.bounds();
    let steps = (GAIN_SCAN_SPAN / GAIN_SCAN_STEP).round() as i32;
    let gains: Vec<f64> = (-steps..=steps)
        .filter(|&i| i != 0)
        .map(|i| start + f64::from(i) * GAIN_SCAN_STEP)
        .filter(|g| (lo..=hi).contains(g))
        .collect();
    // The fits are independent: one thread each (a fit takes about a
    // second), joined in grid order so the choice is the same as in turn.
    let candidates: Vec<_> = std::thread::scope(|scope| {
        let fit = &fit;
        let handles: Vec<_> = gains
            .iter()
            .map(|&gain| {
                scope.spawn(move || {
                    let moved: Vec<BallParams> = starts
                        .iter()
                        .map(|s| BallParams {
                            spin_parallel_gain: gain,
                            ..*s
                        })
                        .collect();
                    fit(&moved)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    });
    let (start_loss, start_median_error) = (report.start_loss, report.start_median_error);
    let mut iterations = report.iterations;
    let mut chosen = report;
    for candidate in candidates {
        let candidate = candidate?;
        iterations += candidate.iterations;
        if candidate.loss < chosen.loss {
            chosen = candidate;
        }
    }
    Ok(PredictionFitReport {
        parallel_gain: Some([start, chosen.params.spin_parallel_gain]),
        start_loss,
        start_median_error,
        iterations,
        ..chosen
    })
}

/// What recorded trajectories' parameters are chosen for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// Predicting the crossings of the recordings ([`identify_for_prediction`]).
    Prediction,
    /// HITTER's per-sample regression ([`crate::identify::identify`], with
    /// [`crate::identify_spin::identify_spin`] for the spin model).
    Regression,
}

/// Parameters fitted to recordings ([`fit_recordings`]) and the reports of
/// the fits that chose them.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingFit {
    pub params: BallParams,
    /// The regression (`None` when the recordings give it too little and
    /// the prediction fit starts from the defaults).
    pub regression: Option<IdentifyReport>,
    /// The spin model's regression of its spin keys.
    pub spin: Option<SpinReport>,
    /// The prediction fit (objective [`Objective::Prediction`]).
    pub prediction: Option<PredictionFitReport>,
}

/// Errors of [`fit_recordings`].
#[derive(Debug, thiserror::Error)]
pub enum RecordingFitError {
    #[error(transparent)]
    Regression(#[from] IdentifyError),
    #[error(transparent)]
    Prediction(#[from] PredictionFitError),
}

/// What `hitter ball fit` does: the regression (HITTER's equations, and the
/// spin model's spin keys), then for [`Objective::Prediction`] the
/// prediction fit of `model`'s keys ([`FitKey::for_model`]) from the
/// regression's values and from the defaults' (the better fit wins; the
/// keys not fitted are the regression's either way; the defaults alone when
/// the regression has too little data), with the spin model repeated over a
/// grid of `spin_parallel_gain` ([`scan_parallel_gain`]), predicting
/// with `predictor` from `estimator`'s estimates as evaluation does.
pub fn fit_recordings(
    trajectories: &[Trajectory],
    model: BallModel,
    objective: Objective,
    predictor: &PredictorSettings,
    estimator: &EstimatorSettings,
) -> Result<RecordingFit, RecordingFitError> {
    let settings = IdentifySettings::default();
    let regression = match identify(trajectories, &settings) {
        Ok(report) => Some(report),
        Err(e) if objective == Objective::Regression => return Err(e.into()),
        Err(_) => None,
    };
    let mut params = regression.as_ref().map_or(settings.base, |r| r.params);
    let spin = match model {
        BallModel::Spin => {
            let spin_settings = IdentifySettings {
                base: params,
                ..settings
            };
            let spin = identify_spin(trajectories, &spin_settings)?;
            params = spin.apply(&params);
            Some(spin)
        }
        BallModel::NoSpin => None,
    };
    let prediction = match objective {
        Objective::Regression => None,
        Objective::Prediction => {
            // The second start: the defaults for the fitted keys, the
            // regression's for the others (the spin model's magnus_k and
            // spin_parallel_gain).
            let keys = FitKey::for_model(model);
            let mut from_defaults = params;
            for k in keys {
                k.set(&mut from_defaults, k.get(&settings.base));
            }
            let mut starts = vec![params];
            if from_defaults != params {
                starts.push(from_defaults);
            }
            let fit = |starts: &[BallParams]| {
                identify_for_prediction(
                    trajectories,
                    starts,
                    FitKey::for_model(model),
                    predictor,
                    estimator,
                    &PredictionFitSettings::for_model(model),
                )
            };
            let mut report = fit(&starts)?;
            if model == BallModel::Spin {
                report = scan_parallel_gain(report, &starts, fit)?;
            }
            params = report.params;
            Some(report)
        }
    };
    Ok(RecordingFit {
        params,
        regression,
        spin,
        prediction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{shots, SyntheticSettings};

    fn fit(
        trajs: &[Trajectory],
        keys: &[FitKey],
        settings: &PredictionFitSettings,
    ) -> Result<PredictionFitReport, PredictionFitError> {
        identify_for_prediction(
            trajs,
            &[BallParams::default()],
            keys,
            &PredictorSettings::default(),
            &EstimatorSettings::default(),
            settings,
        )
    }

    #[test]
    fn bad_settings_and_too_little_data_are_typed_errors() {
        let trajs = shots(
            &BallParams::default(),
            &SyntheticSettings {
                shots: 4,
                ..Default::default()
            },
        )
        .unwrap();
        let keys = FitKey::for_model(BallModel::NoSpin);
        let ok = PredictionFitSettings::default();
        let bad = [
            PredictionFitSettings {
                frame_stride: 0,
                ..ok
            },
            PredictionFitSettings {
                min_horizon: 0.6,
                ..ok
            },
            PredictionFitSettings {
                error_scale: [0.0, 0.1],
                ..ok
            },
            PredictionFitSettings { passes: 0, ..ok },
        ];
        for s in bad {
            let e = fit(&trajs, keys, &s).unwrap_err();
            assert!(matches!(e, PredictionFitError::Settings { .. }), "{e}");
        }
        let twice = [FitKey::DragK, FitKey::DragK];
        assert!(fit(&trajs, &twice, &ok)
            .unwrap_err()
            .to_string()
            .contains("keys"));
        assert!(fit(&trajs, &[], &ok).is_err());
        // One short trajectory gives too few frames.
        let mut one = trajs[..1].to_vec();
        one[0].samples.truncate(60);
        let e = fit(&one, keys, &ok).unwrap_err();
        assert!(matches!(e, PredictionFitError::NotEnoughData(_)), "{e}");
        // Four shots are enough, and the fit stays within its bounds.
        let r = fit(&trajs, keys, &ok).unwrap();
        for k in &r.keys {
            let [lo, hi] = k.key.bounds();
            assert!((lo..=hi).contains(&k.value), "{k:?}");
        }
    }
}
