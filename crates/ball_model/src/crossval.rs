//! K-fold cross-validation of ball prediction, by trajectory.
//!
//! The trajectories are split into `k` contiguous folds in their given order
//! (recordings of one session stay together, so a fold is scored on balls
//! the fit has not seen, not on neighbours of them). For each fold the
//! parameters are fitted on the other `k − 1` folds and every method is
//! scored on the held-out fold, as [`crate::evaluation`] scores a data set;
//! each method's frames of all held-out folds are then pooled into one
//! [`EvalSummary`]. A method predicts with the fold's fitted parameters
//! ([`CvParams::Fitted`]) or with fixed ones ([`CvParams::Fixed`]: the
//! shipped defaults, HITTER's plain method with the paper's parameters), so
//! every method is scored on the same frames of the same folds.

use crate::estimator::{EstimatorError, EstimatorSettings};
use crate::evaluation::{
    evaluate_trajectory, median, summarize, EvalSummary, PlaneRule, TrajectoryEval,
};
use crate::params::{BallParams, Table};
use crate::predictor::{Predictor, PredictorError, PredictorSettings};
use crate::trajectory::Trajectory;
use serde::Serialize;
use std::ops::Range;

/// Where a method's parameters come from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum CvParams {
    /// The parameters fitted on the fold's training trajectories.
    Fitted,
    /// The same parameters for every fold.
    Fixed(BallParams),
}

/// One way of predicting, scored on every held-out fold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvMethod {
    pub name: String,
    pub params: CvParams,
    pub predictor: PredictorSettings,
    pub estimator: EstimatorSettings,
}

impl CvMethod {
    /// `name`, predicting with the parameters fitted on each fold.
    pub fn fitted(name: &str, predictor: PredictorSettings, estimator: EstimatorSettings) -> Self {
        Self {
            name: name.into(),
            params: CvParams::Fitted,
            predictor,
            estimator,
        }
    }

    /// HITTER's plain method, called "hitter": the paper's parameters, its
    /// 31-sample fits restarted at each bounce, Euler at 1 ms
    /// ([`PredictorSettings::hitter_plain`]).
    pub fn hitter_plain() -> Self {
        Self {
            name: "hitter".into(),
            params: CvParams::Fixed(BallParams::hitter_paper()),
            predictor: PredictorSettings::hitter_plain(),
            estimator: EstimatorSettings::hitter_baseline(),
        }
    }
}

/// One fold: what it was trained and scored on, and the fitted parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvFold {
    /// Indices (into the given trajectories) of the held-out trajectories.
    pub held_out: Range<usize>,
    /// Trajectories the parameters were fitted on.
    pub trained_on: usize,
    /// The parameters fitted on them.
    pub params: BallParams,
}

/// A method's figures pooled over the held-out folds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvMethodResult {
    pub name: String,
    pub summary: EvalSummary,
    /// Every held-out trajectory's frames, in the given trajectories' order
    /// (the same frames for every method: each frame before the crossing).
    #[serde(skip)]
    pub evals: Vec<TrajectoryEval>,
}

/// The outcome of [`cross_validate`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvReport {
    pub k: usize,
    pub folds: Vec<CvFold>,
    pub methods: Vec<CvMethodResult>,
}

/// Errors of cross-validation: bad settings, or the fit's own error.
#[derive(Debug, thiserror::Error)]
pub enum CvError<E: std::fmt::Debug + std::fmt::Display> {
    #[error(
        "cannot split {trajectories} trajectories into {k} folds: need 2 <= k <= trajectories"
    )]
    Folds { k: usize, trajectories: usize },
    #[error("fitting fold {fold}: {error}")]
    Fit { fold: usize, error: E },
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    #[error(transparent)]
    Predictor(#[from] PredictorError),
}

/// The `k` contiguous folds of `n` trajectories, sizes differing by at most one.
pub fn fold_ranges(n: usize, k: usize) -> Option<Vec<Range<usize>>> {
    if k < 2 || k > n {
        return None;
    }
    Some((0..k).map(|i| (i * n / k)..((i + 1) * n / k)).collect())
}

/// Fits with `fit` on each fold's training trajectories and scores every
/// method on the held-out ones (see the module docs). `fit` sees only the
/// training trajectories of the fold.
pub fn cross_validate<E, F>(
    trajectories: &[Trajectory],
    k: usize,
    rule: PlaneRule,
    methods: &[CvMethod],
    mut fit: F,
) -> Result<CvReport, CvError<E>>
where
    E: std::fmt::Debug + std::fmt::Display,
    F: FnMut(&[Trajectory]) -> Result<BallParams, E>,
{
    let folds = fold_ranges(trajectories.len(), k).ok_or(CvError::Folds {
        k,
        trajectories: trajectories.len(),
    })?;
    let mut evals: Vec<(Vec<TrajectoryEval>, usize)> = vec![(Vec::new(), 0); methods.len()];
    let mut report_folds = Vec::with_capacity(k);
    for (index, held_out) in folds.into_iter().enumerate() {
        let training: Vec<Trajectory> = trajectories[..held_out.start]
            .iter()
            .chain(&trajectories[held_out.end..])
            .cloned()
            .collect();
        let fitted = fit(&training).map_err(|error| CvError::Fit { fold: index, error })?;
        for (method, (pooled, skipped)) in methods.iter().zip(evals.iter_mut()) {
            let params = match method.params {
                CvParams::Fitted => fitted,
                CvParams::Fixed(p) => p,
            };
            let predictor = Predictor::new(params, Table::default(), method.predictor)?;
            for traj in &trajectories[held_out.clone()] {
                match evaluate_trajectory(traj, &predictor, &method.estimator, rule)? {
                    Some(e) => pooled.push(e),
                    None => *skipped += 1,
                }
            }
        }
        report_folds.push(CvFold {
            held_out,
            trained_on: training.len(),
            params: fitted,
        });
    }
    Ok(CvReport {
        k,
        folds: report_folds,
        methods: methods
            .iter()
            .zip(evals)
            .map(|(m, (pooled, skipped))| CvMethodResult {
                name: m.name.clone(),
                summary: summarize(&pooled, skipped, 0.1, 0.025, 1.0),
                evals: pooled,
            })
            .collect(),
    })
}

/// The horizons every comparison reports, s before the crossing.
pub const HORIZONS: [f64; 5] = [0.1, 0.2, 0.3, 0.4, 0.5];

/// How method `a` compares with method `b` at one horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HorizonComparison {
    pub t_before: f64,
    /// Median errors of `a` minus those of `b` (m, s), each over its own
    /// valid frames: negative is better.
    pub position_diff: f64,
    pub time_diff: f64,
    /// Both within the tolerances of `b`'s (no worse).
    pub no_worse: bool,
    /// The same differences over the frames both predict (a method that
    /// covers more frames also predicts the harder ones, such as those just
    /// after a bounce, which its own median then includes). NaN when no
    /// frame is shared (as [`EvalSummary`]'s medians of an empty bin).
    pub common_frames: usize,
    pub common_position_diff: f64,
    pub common_time_diff: f64,
}

impl CvReport {
    /// The pooled figures of the method called `name`.
    pub fn method(&self, name: &str) -> Option<&EvalSummary> {
        self.methods
            .iter()
            .find(|m| m.name == name)
            .map(|m| &m.summary)
    }

    /// `a` against `b` at each of [`HORIZONS`]; no worse means within
    /// `position_tolerance` (m) and `time_tolerance` (s) of `b`'s medians.
    pub fn compare(
        &self,
        a: &str,
        b: &str,
        position_tolerance: f64,
        time_tolerance: f64,
    ) -> Option<Vec<HorizonComparison>> {
        let find = |name: &str| self.methods.iter().find(|m| m.name == name);
        let (ma, mb) = (find(a)?, find(b)?);
        HORIZONS
            .iter()
            .map(|&h| {
                let (ba, bb) = (ma.summary.bin(h)?, mb.summary.bin(h)?);
                let position_diff = ba.pos_median - bb.pos_median;
                let time_diff = ba.time_median - bb.time_median;
                let half = ma.summary.bin_half_width;
                let (n, common_position_diff, common_time_diff) =
                    common_frame_diff(&ma.evals, &mb.evals, ba.t_before, half);
                Some(HorizonComparison {
                    t_before: h,
                    position_diff,
                    time_diff,
                    no_worse: position_diff <= position_tolerance && time_diff <= time_tolerance,
                    common_frames: n,
                    common_position_diff,
                    common_time_diff,
                })
            })
            .collect()
    }
}

/// Over the frames within `half` of `h` before the crossing that both `a`
/// and `b` predict: their count and the differences of `a`'s and `b`'s
/// median position and time errors.
fn common_frame_diff(
    a: &[TrajectoryEval],
    b: &[TrajectoryEval],
    h: f64,
    half: f64,
) -> (usize, f64, f64) {
    let (mut pa, mut pb, mut ta, mut tb) = (vec![], vec![], vec![], vec![]);
    for (ea, eb) in a.iter().zip(b) {
        for (fa, fb) in ea.frames.iter().zip(&eb.frames) {
            debug_assert_eq!(fa.t, fb.t, "the same frames for every method");
            if fa.valid && fb.valid && (fa.time_to_cross - h).abs() <= half {
                pa.push(fa.pos_err);
                pb.push(fb.pos_err);
                ta.push(fa.time_err);
                tb.push(fb.time_err);
            }
        }
    }
    let n = pa.len();
    (
        n,
        median(&mut pa) - median(&mut pb),
        median(&mut ta) - median(&mut tb),
    )
}

impl std::fmt::Display for CvReport {
    /// What `hitter ball eval --cv K` prints: per method the pooled median
    /// position / time error at each horizon and the coverage, then the
    /// parameters fitted on each fold.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let first = self.methods.first().map(|m| &m.summary);
        writeln!(
            f,
            "{}-fold cross-validation by trajectory: {} trajectories ({} never cross their plane); median position [cm] / time [ms] error, held-out folds pooled",
            self.k,
            first.map_or(0, |s| s.trajectories),
            first.map_or(0, |s| s.skipped),
        )?;
        write!(f, "{:<12}", "method")?;
        for h in HORIZONS {
            write!(f, " {:>13}", format!("{h:.1} s"))?;
        }
        writeln!(f, " {:>9}", "coverage")?;
        for m in &self.methods {
            write!(f, "{:<12}", m.name)?;
            for h in HORIZONS {
                let cell = match m.summary.bin(h) {
                    Some(b) if b.valid > 0 => {
                        format!("{:.2} / {:.1}", 100.0 * b.pos_median, 1e3 * b.time_median)
                    }
                    _ => "-".to_string(),
                };
                write!(f, " {cell:>13}")?;
            }
            writeln!(f, " {:>8.1}%", 100.0 * m.summary.coverage)?;
        }
        writeln!(f, "fitted per fold (held-out trajectories: drag_k, restitution_h, restitution_v, table_friction, spin_parallel_gain, spin_shrinkage):")?;
        for (i, fold) in self.folds.iter().enumerate() {
            let p = &fold.params;
            writeln!(
                f,
                "  fold {i} ({}..{}): {:.4} {:.4} {:.4} {:.3} {:.3} {:.2}",
                fold.held_out.start,
                fold.held_out.end,
                p.drag_k,
                p.restitution_h,
                p.restitution_v,
                p.table_friction,
                p.spin_parallel_gain,
                p.spin_shrinkage
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{shots, SyntheticSettings};
    use std::collections::BTreeSet;

    #[test]
    fn folds_cover_every_trajectory_once_with_sizes_within_one() {
        for n in 2..40 {
            for k in 2..=n {
                let folds = fold_ranges(n, k).unwrap();
                assert_eq!(folds.len(), k);
                assert_eq!(folds[0].start, 0);
                assert_eq!(folds[k - 1].end, n);
                assert!(folds.windows(2).all(|w| w[0].end == w[1].start));
                let sizes: Vec<usize> = folds.iter().map(|r| r.len()).collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1 && *lo >= 1, "n {n} k {k}: {sizes:?}");
            }
        }
        assert!(fold_ranges(5, 1).is_none());
        assert!(fold_ranges(5, 6).is_none());
        assert!(fold_ranges(0, 2).is_none());
    }

    #[test]
    fn the_fit_never_sees_the_trajectories_a_fold_is_scored_on() {
        let params = BallParams::default();
        let trajs = shots(
            &params,
            &SyntheticSettings {
                shots: 12,
                ..Default::default()
            },
        )
        .unwrap();
        let method = CvMethod {
            name: "fitted".into(),
            params: CvParams::Fitted,
            predictor: PredictorSettings::default(),
            estimator: EstimatorSettings::default(),
        };
        let mut seen: Vec<BTreeSet<String>> = Vec::new();
        let report = cross_validate(&trajs, 4, PlaneRule::default(), &[method], |training| {
            seen.push(training.iter().map(|t| t.name.clone()).collect());
            Ok::<_, std::fmt::Error>(params)
        })
        .unwrap();
        assert_eq!(report.folds.len(), 4);
        let mut scored = BTreeSet::new();
        for (fold, trained) in report.folds.iter().zip(&seen) {
            assert_eq!(trained.len(), fold.trained_on);
            assert_eq!(trained.len() + fold.held_out.len(), trajs.len());
            for t in &trajs[fold.held_out.clone()] {
                assert!(!trained.contains(&t.name), "{} trained and scored", t.name);
                assert!(scored.insert(t.name.clone()), "{} scored twice", t.name);
            }
        }
        assert_eq!(scored.len(), trajs.len());
        let pooled = report.method("fitted").unwrap();
        assert_eq!(pooled.trajectories, trajs.len());
    }

    /// A method on frames 0.1 s (±20 ms) before the crossing: errors
    /// `pos(i)` m and `time(i)` s on frame i, valid where `valid(i)`.
    fn method(
        name: &str,
        pos: impl Fn(usize) -> f64,
        time: impl Fn(usize) -> f64,
        valid: impl Fn(usize) -> bool,
    ) -> CvMethodResult {
        use crate::evaluation::FrameResult;
        let frames: Vec<FrameResult> = (0..40)
            .map(|i| FrameResult {
                t: i as f64 * 0.001,
                time_to_cross: 0.08 + i as f64 * 0.001,
                valid: valid(i),
                pos_err: if valid(i) { pos(i) } else { 0.0 },
                time_err: if valid(i) { time(i) } else { 0.0 },
            })
            .collect();
        let evals = vec![TrajectoryEval {
            name: "one".into(),
            plane_x: -1.37,
            t_cross: 1.0,
            yz_cross: [0.0, 0.0],
            frames,
        }];
        CvMethodResult {
            name: name.into(),
            summary: summarize(&evals, 0, 0.1, 0.025, 1.0),
            evals,
        }
    }

    #[test]
    fn comparisons_use_each_methods_own_frames_and_the_shared_ones() {
        // `a` predicts every frame with 1 cm / 1 ms; `b` only the even ones
        // with 0.5 cm / 2 ms, and the odd frames `a` alone predicts are hard.
        let a = method(
            "a",
            |i| if i % 2 == 1 { 0.03 } else { 0.01 },
            |_| 0.001,
            |_| true,
        );
        let b = method("b", |_| 0.005, |_| 0.002, |i| i % 2 == 0);
        let report = CvReport {
            k: 2,
            folds: vec![],
            methods: vec![a, b],
        };
        let c = report.compare("a", "b", 0.001, 0.0005).unwrap();
        let at = c.iter().find(|c| (c.t_before - 0.1).abs() < 1e-9).unwrap();
        // Own frames: a's median is over hard and easy frames alike.
        assert!(at.position_diff > 0.004, "{at:?}");
        assert!(!at.no_worse);
        // Shared (even) frames: a's 1 cm against b's 0.5 cm, 1 ms against 2.
        assert_eq!(at.common_frames, 20);
        assert!((at.common_position_diff - 0.005).abs() < 1e-12, "{at:?}");
        assert!((at.common_time_diff + 0.001).abs() < 1e-12, "{at:?}");
        // A horizon without frames: nothing shared.
        let far = c.iter().find(|c| (c.t_before - 0.5).abs() < 1e-9).unwrap();
        assert_eq!(far.common_frames, 0);
        assert!(report.compare("a", "nobody", 0.001, 0.0005).is_none());
    }

    #[test]
    fn a_fit_error_names_its_fold_and_bad_k_is_refused() {
        let trajs = shots(&BallParams::default(), &SyntheticSettings::default()).unwrap();
        let mut calls = 0;
        let err = cross_validate(&trajs, 3, PlaneRule::default(), &[], |_| {
            calls += 1;
            if calls == 2 {
                Err(std::fmt::Error)
            } else {
                Ok(BallParams::default())
            }
        })
        .unwrap_err();
        assert!(matches!(err, CvError::Fit { fold: 1, .. }), "{err}");
        let err = cross_validate(&trajs, 1, PlaneRule::default(), &[], |_| {
            Ok::<_, std::fmt::Error>(BallParams::default())
        })
        .unwrap_err();
        assert!(err.to_string().contains("folds"), "{err}");
    }
}
