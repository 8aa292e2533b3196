//! Prediction accuracy against recorded trajectories (HITTER's Fig. 3).
//!
//! The estimator and predictor run frame by frame over a recording, as they
//! would live; every frame's prediction of where and when the ball crosses the
//! hit plane is compared with the truth, the linear interpolation of the
//! recorded samples at the plane. Errors are binned by the time left before the
//! true crossing.

use crate::estimator::{Estimator, EstimatorError, EstimatorSettings};
use crate::predictor::Predictor;
use crate::trajectory::{Sample, Trajectory};
use serde::Serialize;

/// Where the hit plane is put for a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum PlaneRule {
    /// The same plane `x = X` for every trajectory.
    Fixed(f64),
    /// `margin` short of the last recorded x, but never beyond `limit`
    /// (the plane is `max(x_last + margin, limit)`); the ball flies toward -x.
    ShortOfLast { margin: f64, limit: f64 },
}

impl Default for PlaneRule {
    fn default() -> Self {
        PlaneRule::ShortOfLast {
            margin: 0.03,
            limit: -1.37,
        }
    }
}

/// One frame's prediction against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameResult {
    /// Frame time, s.
    pub t: f64,
    /// True crossing time minus frame time, s.
    pub time_to_cross: f64,
    /// A usable prediction reached the plane.
    pub valid: bool,
    /// Distance in the plane (y, z) between predicted and true crossing, m.
    pub pos_err: f64,
    /// |predicted - true crossing time|, s.
    pub time_err: f64,
}

/// The evaluation of one trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryEval {
    pub name: String,
    pub plane_x: f64,
    /// True crossing time and (y, z).
    pub t_cross: f64,
    pub yz_cross: [f64; 2],
    /// Frames before the true crossing.
    pub frames: Vec<FrameResult>,
}

/// True crossing of `x = plane_x` from the recorded samples (first crossing toward -x).
pub fn true_crossing(samples: &[Sample], plane_x: f64) -> Option<(f64, [f64; 2])> {
    samples.windows(2).find_map(|w| {
        let (a, b) = (&w[0], &w[1]);
        (a.p.x > plane_x && b.p.x <= plane_x).then(|| {
            let f = (a.p.x - plane_x) / (a.p.x - b.p.x);
            let lerp = |u: f64, v: f64| u + f * (v - u);
            (lerp(a.t, b.t), [lerp(a.p.y, b.p.y), lerp(a.p.z, b.p.z)])
        })
    })
}

impl PlaneRule {
    /// The hit plane of a trajectory whose last clean sample is `last`.
    pub fn plane_x(&self, last: &Sample) -> f64 {
        match *self {
            PlaneRule::Fixed(x) => x,
            PlaneRule::ShortOfLast { margin, limit } => (last.p.x + margin).max(limit),
        }
    }
}

/// A trajectory's hit plane and the recorded crossing of it: `(plane_x,
/// t_cross, [y, z])`. `None` when it never crosses its plane.
pub fn scoring_plane(traj: &Trajectory, rule: PlaneRule) -> Option<(f64, f64, [f64; 2])> {
    let clean = traj.clean_samples();
    let plane_x = rule.plane_x(clean.last()?);
    let (t_cross, yz) = true_crossing(&clean, plane_x)?;
    Some((plane_x, t_cross, yz))
}

/// The predictor for a trajectory: `predictor` on the recording's own table
/// when its reader knows one ([`Trajectory::table`]).
pub fn predictor_for(
    traj: &Trajectory,
    predictor: &Predictor,
) -> Result<Predictor, EstimatorError> {
    match traj.table {
        Some(table) if table != *predictor.table() => Ok(predictor.with_table(table)?),
        _ => Ok(*predictor),
    }
}

/// The scored frames of a trajectory: every sample with a finite time before
/// the crossing `t_cross`, in recorded order, pushed into `est` as live, with
/// its update. Evaluation and the prediction fit score these frames, so two
/// methods evaluated on one trajectory have the same frames, index by index.
pub fn live_updates<'a>(
    traj: &'a Trajectory,
    est: &'a mut Estimator,
    t_cross: f64,
) -> impl Iterator<Item = (&'a Sample, crate::estimator::Update)> + 'a {
    traj.samples
        .iter()
        .filter(move |s| s.t.is_finite() && s.t < t_cross)
        .map(move |s| (s, est.push(s.t, s.p.into())))
}

/// Runs estimator + predictor frame by frame over one trajectory, on the
/// recording's own table ([`predictor_for`]). `None` when the trajectory
/// never crosses its plane.
pub fn evaluate_trajectory(
    traj: &Trajectory,
    predictor: &Predictor,
    estimator_settings: &EstimatorSettings,
    rule: PlaneRule,
) -> Result<Option<TrajectoryEval>, EstimatorError> {
    let Some((plane_x, t_cross, yz)) = scoring_plane(traj, rule) else {
        return Ok(None);
    };
    let predictor = &predictor_for(traj, predictor)?;
    let mut est = Estimator::new(*estimator_settings, *predictor.params(), *predictor.table())?;
    let mut frames = Vec::new();
    for (s, update) in live_updates(traj, &mut est, t_cross) {
        let mut frame = FrameResult {
            t: s.t,
            time_to_cross: t_cross - s.t,
            valid: false,
            pos_err: 0.0,
            time_err: 0.0,
        };
        if let Some(e) = update.estimate.filter(|e| e.is_usable()) {
            if let Ok(hit) = predictor.predict_estimate(&e, plane_x) {
                if hit.reached_plane() {
                    frame.valid = true;
                    frame.pos_err =
                        ((hit.state.p.y - yz[0]).powi(2) + (hit.state.p.z - yz[1]).powi(2)).sqrt();
                    frame.time_err = (hit.state.t - t_cross).abs();
                }
            }
        }
        frames.push(frame);
    }
    Ok(Some(TrajectoryEval {
        name: traj.name.clone(),
        plane_x,
        t_cross,
        yz_cross: yz,
        frames,
    }))
}

/// Error statistics of the frames in one time-before-crossing bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BinStats {
    /// Bin centre (time before crossing), s.
    pub t_before: f64,
    /// Frames in the bin, and how many had a valid prediction.
    pub frames: usize,
    pub valid: usize,
    /// Position error, m.
    pub pos_median: f64,
    pub pos_mean: f64,
    pub pos_std: f64,
    /// Time error, s.
    pub time_median: f64,
    pub time_mean: f64,
    pub time_std: f64,
}

/// Summary over a data set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalSummary {
    pub trajectories: usize,
    /// Trajectories that never cross their plane.
    pub skipped: usize,
    /// Frames before the crossing, and those with a valid prediction.
    pub frames: usize,
    pub valid_frames: usize,
    /// valid_frames / frames.
    pub coverage: f64,
    /// Bin half width, s.
    pub bin_half_width: f64,
    pub bins: Vec<BinStats>,
}

/// The median of `v` (sorting it); NaN when empty.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Bins frames at `0, step, 2 step, ... max` seconds before the crossing, each
/// bin `± half_width`.
pub fn summarize(
    evals: &[TrajectoryEval],
    skipped: usize,
    step: f64,
    half_width: f64,
    max: f64,
) -> EvalSummary {
    let all = || evals.iter().flat_map(|e| e.frames.iter());
    let frames = all().count();
    let valid_frames = all().filter(|f| f.valid).count();
    let n_bins = (max / step).round() as usize + 1;
    let bins = (0..n_bins)
        .map(|i| {
            let c = i as f64 * step;
            let in_bin: Vec<&FrameResult> = all()
                .filter(|f| (f.time_to_cross - c).abs() <= half_width)
                .collect();
            let mut pos: Vec<f64> = in_bin
                .iter()
                .filter(|f| f.valid)
                .map(|f| f.pos_err)
                .collect();
            let mut time: Vec<f64> = in_bin
                .iter()
                .filter(|f| f.valid)
                .map(|f| f.time_err)
                .collect();
            let (pos_mean, pos_std) = mean_std(&pos);
            let (time_mean, time_std) = mean_std(&time);
            BinStats {
                t_before: c,
                frames: in_bin.len(),
                valid: pos.len(),
                pos_median: median(&mut pos),
                pos_mean,
                pos_std,
                time_median: median(&mut time),
                time_mean,
                time_std,
            }
        })
        .collect();
    EvalSummary {
        trajectories: evals.len() + skipped,
        skipped,
        frames,
        valid_frames,
        coverage: if frames == 0 {
            0.0
        } else {
            valid_frames as f64 / frames as f64
        },
        bin_half_width: half_width,
        bins,
    }
}

/// Evaluates a whole data set with the default binning (0.1 s steps, ±25 ms, up to 1 s).
pub fn evaluate_set(
    trajectories: &[Trajectory],
    predictor: &Predictor,
    estimator_settings: &EstimatorSettings,
    rule: PlaneRule,
) -> Result<(Vec<TrajectoryEval>, EvalSummary), EstimatorError> {
    let mut evals = Vec::new();
    let mut skipped = 0;
    for traj in trajectories {
        match evaluate_trajectory(traj, predictor, estimator_settings, rule)? {
            Some(e) => evals.push(e),
            None => skipped += 1,
        }
    }
    let summary = summarize(&evals, skipped, 0.1, 0.025, 1.0);
    Ok((evals, summary))
}

impl EvalSummary {
    /// The bin whose centre is closest to `t_before`.
    pub fn bin(&self, t_before: f64) -> Option<&BinStats> {
        self.bins.iter().min_by(|a, b| {
            (a.t_before - t_before)
                .abs()
                .total_cmp(&(b.t_before - t_before).abs())
        })
    }
}

/// Spin estimation against measured labels: for each labelled trajectory, the
/// last usable estimate before the first detected bounce, compared on the spin
/// component perpendicular to the mean pre-bounce velocity (the part seen in flight).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpinAccuracy {
    /// Trajectories compared.
    pub trajectories: usize,
    /// Angle between estimated and labelled ω⊥, degrees: 10/25/50/75/90 % quantiles.
    pub angle_deg: [f64; 5],
    /// |(|ω̂⊥| - |ω⊥|)| / |ω⊥|: 10/25/50/75/90 % quantiles.
    pub magnitude_rel: [f64; 5],
}

/// The 10/25/50/75/90 % quantiles (nearest rank) of `v`, sorting it; NaN when empty.
pub(crate) fn quantiles(v: &mut [f64]) -> [f64; 5] {
    v.sort_by(f64::total_cmp);
    [0.1, 0.25, 0.5, 0.75, 0.9].map(|q| {
        if v.is_empty() {
            f64::NAN
        } else {
            v[((v.len() - 1) as f64 * q).round() as usize]
        }
    })
}

/// Runs the estimator over every labelled trajectory (see [`SpinAccuracy`]).
pub fn spin_accuracy(
    trajectories: &[Trajectory],
    params: &crate::BallParams,
    table: &crate::Table,
    settings: &EstimatorSettings,
) -> Result<SpinAccuracy, EstimatorError> {
    let (mut angles, mut magnitudes) = (Vec::new(), Vec::new());
    for traj in trajectories {
        let Some(label) = traj.spin else { continue };
        let mut est = Estimator::new(*settings, *params, *table)?;
        let (mut last, mut v_sum) = (None, nalgebra::Vector3::zeros());
        for s in &traj.samples {
            let update = est.push(s.t, s.p.into());
            if update.event == crate::SampleEvent::Bounce {
                break;
            }
            if let Some(e) = update.estimate.filter(|e| e.is_usable()) {
                v_sum += e.state.v;
                last = Some(e);
            }
        }
        let Some(e) = last else { continue };
        let u = v_sum.normalize();
        let perp = |w: nalgebra::Vector3<f64>| w - u * w.dot(&u);
        let (estimate, truth) = (perp(e.spin), perp(label));
        if truth.norm() < 1e-9 || estimate.norm() < 1e-9 {
            continue;
        }
        angles.push(estimate.angle(&truth).to_degrees());
        magnitudes.push((estimate.norm() - truth.norm()).abs() / truth.norm());
    }
    Ok(SpinAccuracy {
        trajectories: angles.len(),
        angle_deg: quantiles(&mut angles),
        magnitude_rel: quantiles(&mut magnitudes),
    })
}

impl std::fmt::Display for EvalSummary {
    /// The table `hitter ball eval` and `hitter replay` print: coverage, then
    /// per bin the median, mean and spread of the hit position (cm) and time
    /// (ms) errors.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} trajectories ({} never cross their plane), {} frames before the crossing, valid predictions on {:.1}%",
            self.trajectories,
            self.skipped,
            self.frames,
            100.0 * self.coverage
        )?;
        writeln!(f, "t_before[s]  frames  valid   pos_med[cm] pos_mean[cm] pos_std[cm]   t_med[ms] t_mean[ms] t_std[ms]")?;
        for b in &self.bins {
            if b.valid == 0 {
                writeln!(
                    f,
                    "{:>10.1} {:>7} {:>6} {:>13} {:>12} {:>11} {:>11} {:>10} {:>9}",
                    b.t_before, b.frames, 0, "-", "-", "-", "-", "-", "-"
                )?;
                continue;
            }
            writeln!(
                f,
                "{:>10.1} {:>7} {:>6} {:>13.2} {:>12.2} {:>11.2} {:>11.1} {:>10.1} {:>9.1}",
                b.t_before,
                b.frames,
                b.valid,
                100.0 * b.pos_median,
                100.0 * b.pos_mean,
                100.0 * b.pos_std,
                1e3 * b.time_median,
                1e3 * b.time_mean,
                1e3 * b.time_std
            )?;
        }
        Ok(())
    }
}
