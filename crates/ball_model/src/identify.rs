//! Identification of `drag_k`, `restitution_h` and `restitution_v` from
//! recorded trajectories, following HITTER's fit equations:
//!
//! - flight: `a - g = -k |v| v` at every in-flight sample, with `v` and `a` from
//!   local quadratic fits (HITTER fits the norms, `|a - g| = k |v|²`; the vector
//!   form used here is the same model without the positive bias that noise puts
//!   on a norm);
//! - bounce: `|v_xy+| = Ch |v_xy-|` and `|v_z+| = Cv |v_z-|`, with `v-` and `v+`
//!   from quadratic fits of the samples before and after each detected bounce,
//!   evaluated at the contact time.
//!
//! Rows whose residual is far outside the bulk (contacts, ghost markers, spin)
//! are trimmed once (3.5 × the MAD-based scale), and the bounded least-squares
//! problem `min |A x - b|²`, `lb <= x <= ub` is solved with clarabel, so bounds
//! take effect where the data would push a coefficient out of its physical range.

use crate::fit::QuadraticFit;
use crate::params::{BallParams, Table};
use crate::trajectory::{Sample, Trajectory};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::Vector3;
use serde::Serialize;

/// Settings of the identification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifySettings {
    /// Half width (samples) of the local fits used for the flight rows. Default 7.
    pub half_window: usize,
    /// Samples on each side of a bounce used for `v-` and `v+`. Default 12.
    pub bounce_window: usize,
    /// Largest RMS residual of a local fit, m. Default 0.003.
    pub max_fit_rms: f64,
    /// Slowest sample used for the drag rows, m/s. Default 2.
    pub min_speed: f64,
    /// Bounds `[lo, hi]` for `drag_k`, `restitution_h`, `restitution_v`.
    pub bounds: [[f64; 2]; 3],
    /// Parameters that are not fitted (gravity, radius, racket restitution).
    pub base: BallParams,
    /// Table (bounces are looked for over its top).
    pub table: Table,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        Self {
            half_window: 7,
            bounce_window: 12,
            max_fit_rms: 0.003,
            min_speed: 2.0,
            bounds: [[0.0, 0.5], [0.3, 1.2], [0.3, 1.0]],
            base: BallParams::default(),
            table: Table::default(),
        }
    }
}

/// Residuals of one group of rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RowStats {
    /// Rows used after trimming.
    pub rows: usize,
    /// Rows trimmed as outliers.
    pub trimmed: usize,
    /// RMS residual of the used rows (m/s² for flight rows, m/s for bounce rows).
    pub rms: f64,
}

/// The outcome of an identification.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentifyReport {
    /// The fitted parameters (the others copied from `settings.base`).
    #[serde(skip)]
    pub params: BallParams,
    /// Solver status, e.g. "Solved".
    pub status: String,
    /// Flight rows `a - g = -k|v|v` (three per sample).
    pub drag: RowStats,
    /// Horizontal bounce rows.
    pub bounce_h: RowStats,
    /// Vertical bounce rows.
    pub bounce_v: RowStats,
    /// Which bounds are active at the solution (`drag_k`, `restitution_h`, `restitution_v`).
    pub at_bound: [bool; 3],
    /// Trajectories that gave at least one row.
    pub trajectories_used: usize,
    /// Bounces used.
    pub bounces_used: usize,
}

/// Errors of identification.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error("not enough data: {0}")]
    NotEnoughData(&'static str),
    #[error("the bounded least-squares solver failed: {0}")]
    Solver(String),
}

/// A local fit of `samples` around `t_ref` (no prior).
fn local_fit(samples: &[Sample], t_ref: f64) -> Option<QuadraticFit> {
    QuadraticFit::new(samples.iter(), t_ref, None)
}

/// Indices of the lowest sample of each table bounce in `samples` (clean,
/// time-ordered): a local minimum of z near the table top, over the table, with
/// the ball clearly descending before and rising after.
pub fn detect_bounces(samples: &[Sample], table: &Table, radius: f64) -> Vec<usize> {
    const SPAN: usize = 3;
    const RISE: f64 = 0.005;
    const NEAR: f64 = 0.03;
    let mut out = Vec::new();
    if samples.len() < 2 * SPAN + 1 {
        return out;
    }
    for i in SPAN..samples.len() - SPAN {
        let z = samples[i].p.z;
        let window = &samples[i - SPAN..=i + SPAN];
        let is_min = window.iter().all(|s| s.p.z >= z);
        let over = table.contains_xy(samples[i].p.x * 0.99, samples[i].p.y * 0.99);
        if is_min
            && over
            && (z - radius).abs() < NEAR
            && samples[i - SPAN].p.z - z > RISE
            && samples[i + SPAN].p.z - z > RISE
            && out.last().is_none_or(|&j| i > j + SPAN)
        {
            out.push(i);
        }
    }
    out
}

struct Rows {
    drag: Vec<(f64, f64)>,
    bounce_h: Vec<(f64, f64)>,
    bounce_v: Vec<(f64, f64)>,
}

fn flight_rows(seg: &[Sample], s: &IdentifySettings, rows: &mut Vec<(f64, f64)>) {
    let w = s.half_window;
    if seg.len() < 2 * w + 1 {
        return;
    }
    let g = s.base.gravity_vector();
    for i in w..seg.len() - w {
        let Some(fit) = local_fit(&seg[i - w..=i + w], seg[i].t) else {
            continue;
        };
        let v = fit.velocity(seg[i].t);
        let a = fit.accel();
        if fit.rms > s.max_fit_rms || v.norm() < s.min_speed || (a - g).norm() > 30.0 {
            continue;
        }
        let speed = v.norm();
        for axis in 0..3 {
            // (a - g)_j = -k |v| v_j   ->   row  A = -|v| v_j,  b = (a - g)_j
            rows.push((-speed * v[axis], a[axis] - g[axis]));
        }
    }
}

/// The velocities just before and after a bounce and the contact time, from
/// quadratic fits of up to `bounce_window` samples on each side (`pre` ends
/// and `post` starts at the bounce); `None` when a side is short, a fit is
/// poor, or the ball is not clearly falling in and rising out.
pub(crate) fn bounce_velocities(
    pre: &[Sample],
    post: &[Sample],
    s: &IdentifySettings,
) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    let n = s.bounce_window;
    let pre = &pre[pre.len().saturating_sub(n)..];
    let post = &post[..post.len().min(n)];
    if pre.len() < 5 || post.len() < 5 {
        return None;
    }
    let t_mid = 0.5 * (pre[pre.len() - 1].t + post[0].t);
    let (before, after) = (local_fit(pre, t_mid)?, local_fit(post, t_mid)?);
    if before.rms > s.max_fit_rms || after.rms > s.max_fit_rms {
        return None;
    }
    // Contact: where the descending pre-bounce flight reaches z = radius.
    let t_c = before
        .z_roots(s.base.radius)
        .map(|(_, late)| late)
        .filter(|t| (pre[pre.len() - 1].t - 0.02..=post[0].t + 0.02).contains(t))
        .unwrap_or(t_mid);
    let (vm, vp) = (before.velocity(t_c), after.velocity(t_c));
    (vm.z < -0.3 && vp.z > 0.3).then_some((vm, vp, t_c))
}

fn bounce_rows(pre: &[Sample], post: &[Sample], s: &IdentifySettings, rows: &mut Rows) -> bool {
    let Some((vm, vp, _)) = bounce_velocities(pre, post, s) else {
        return false;
    };
    rows.bounce_h.push((vm.xy().norm(), vp.xy().norm()));
    rows.bounce_v.push((-vm.z, vp.z));
    true
}

fn collect(trajectories: &[Trajectory], s: &IdentifySettings) -> (Rows, usize, usize) {
    let mut rows = Rows {
        drag: Vec::new(),
        bounce_h: Vec::new(),
        bounce_v: Vec::new(),
    };
    let (mut used, mut bounces) = (0, 0);
    for traj in trajectories {
        let samples = traj.clean_samples();
        let before = rows.drag.len() + rows.bounce_h.len();
        let cuts = detect_bounces(&samples, &s.table, s.base.radius);
        let mut start = 0;
        for (k, &b) in cuts.iter().enumerate() {
            flight_rows(&samples[start..b], s, &mut rows.drag);
            let next = cuts.get(k + 1).copied().unwrap_or(samples.len());
            // The lowest sample itself may be before or after contact: leave it out.
            if bounce_rows(&samples[start..b], &samples[b + 1..next], s, &mut rows) {
                bounces += 1;
            }
            start = b + 1;
        }
        flight_rows(&samples[start..], s, &mut rows.drag);
        if rows.drag.len() + rows.bounce_h.len() > before {
            used += 1;
        }
    }
    (rows, used, bounces)
}

/// Least-squares slope through the origin of rows (A, b), then trimmed once.
fn trim(rows: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let slope = |r: &[(f64, f64)]| {
        let (num, den) = r
            .iter()
            .fold((0.0, 0.0), |(n, d), (a, b)| (n + a * b, d + a * a));
        if den > 0.0 {
            num / den
        } else {
            0.0
        }
    };
    let x = slope(rows);
    let mut res: Vec<f64> = rows.iter().map(|(a, b)| (a * x - b).abs()).collect();
    res.sort_by(f64::total_cmp);
    let mad = res.get(res.len() / 2).copied().unwrap_or(0.0);
    let limit = 3.5 * 1.4826 * mad.max(1e-9);
    rows.iter()
        .copied()
        .filter(|(a, b)| (a * x - b).abs() <= limit)
        .collect()
}

fn stats(rows: &[(f64, f64)], total: usize, x: f64) -> RowStats {
    let sq: f64 = rows.iter().map(|(a, b)| (a * x - b).powi(2)).sum();
    RowStats {
        rows: rows.len(),
        trimmed: total - rows.len(),
        rms: if rows.is_empty() {
            0.0
        } else {
            (sq / rows.len() as f64).sqrt()
        },
    }
}

/// Fits `drag_k`, `restitution_h`, `restitution_v` to the trajectories.
pub fn identify(
    trajectories: &[Trajectory],
    settings: &IdentifySettings,
) -> Result<IdentifyReport, IdentifyError> {
    let (rows, used, bounces) = collect(trajectories, settings);
    if rows.drag.len() < 30 {
        return Err(IdentifyError::NotEnoughData(
            "fewer than 10 in-flight samples with a clean local fit",
        ));
    }
    if rows.bounce_h.is_empty() {
        return Err(IdentifyError::NotEnoughData(
            "no table bounce with clean fits on both sides",
        ));
    }
    let groups = [trim(&rows.drag), trim(&rows.bounce_h), trim(&rows.bounce_v)];
    let x = solve_bounded(&groups, &settings.bounds)?;
    let mut params = settings.base;
    params.drag_k = x[0];
    params.restitution_h = x[1];
    params.restitution_v = x[2];
    let at_bound = std::array::from_fn(|i| {
        let [lo, hi] = settings.bounds[i];
        (x[i] - lo).abs() < 1e-6 || (x[i] - hi).abs() < 1e-6
    });
    Ok(IdentifyReport {
        params,
        status: "Solved".to_string(),
        drag: stats(&groups[0], rows.drag.len(), x[0]),
        bounce_h: stats(&groups[1], rows.bounce_h.len(), x[1]),
        bounce_v: stats(&groups[2], rows.bounce_v.len(), x[2]),
        at_bound,
        trajectories_used: used,
        bounces_used: bounces,
    })
}

/// `min Σ_i Σ_rows (A x_i - b)²` with box bounds on x, as a QP for clarabel.
#[allow(non_snake_case)]
fn solve_bounded(
    groups: &[Vec<(f64, f64)>; 3],
    bounds: &[[f64; 2]; 3],
) -> Result<[f64; 3], IdentifyError> {
    // Scale each group by its row count so the three blocks are equally conditioned.
    let mut p = [0.0; 3];
    let mut q = [0.0; 3];
    for (i, g) in groups.iter().enumerate() {
        let n = g.len().max(1) as f64;
        p[i] = 2.0 * g.iter().map(|(a, _)| a * a).sum::<f64>() / n;
        q[i] = -2.0 * g.iter().map(|(a, b)| a * b).sum::<f64>() / n;
        if p[i] <= 0.0 {
            return Err(IdentifyError::NotEnoughData(
                "a parameter has no informative rows",
            ));
        }
    }
    let P = CscMatrix::from(&[[p[0], 0.0, 0.0], [0.0, p[1], 0.0], [0.0, 0.0, p[2]]]);
    // x <= hi  and  -x <= -lo
    let A = CscMatrix::from(&[
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0],
    ]);
    let b = [
        bounds[0][1],
        bounds[1][1],
        bounds[2][1],
        -bounds[0][0],
        -bounds[1][0],
        -bounds[2][0],
    ];
    let cones = [NonnegativeConeT(6)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .map_err(|e| IdentifyError::Solver(format!("{e:?}")))?;
    let mut solver = DefaultSolver::new(&P, &q, &A, &b, &cones, settings)
        .map_err(|e| IdentifyError::Solver(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            Ok([x[0], x[1], x[2]])
        }
        other => Err(IdentifyError::Solver(format!("{other:?}"))),
    }
}

fn bound_note(active: bool) -> &'static str {
    if active {
        "  (at its bound)"
    } else {
        ""
    }
}

impl std::fmt::Display for IdentifyReport {
    /// What `hitter ball fit` prints: each fitted coefficient with its rows,
    /// trimmed outliers, residual and whether it sits at a bound.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = &self.params;
        writeln!(
            f,
            "fitted on {} trajectories ({} bounces), solver: {}",
            self.trajectories_used, self.bounces_used, self.status
        )?;
        writeln!(
            f,
            "  drag_k        = {:.4} 1/m   rows {:5} (trimmed {:4}), rms residual {:.3} m/s^2{}",
            p.drag_k,
            self.drag.rows,
            self.drag.trimmed,
            self.drag.rms,
            bound_note(self.at_bound[0])
        )?;
        writeln!(
            f,
            "  restitution_h = {:.4}       rows {:5} (trimmed {:4}), rms residual {:.3} m/s{}",
            p.restitution_h,
            self.bounce_h.rows,
            self.bounce_h.trimmed,
            self.bounce_h.rms,
            bound_note(self.at_bound[1])
        )?;
        writeln!(
            f,
            "  restitution_v = {:.4}       rows {:5} (trimmed {:4}), rms residual {:.3} m/s{}",
            p.restitution_v,
            self.bounce_v.rows,
            self.bounce_v.trimmed,
            self.bounce_v.rms,
            bound_note(self.at_bound[2])
        )?;
        Ok(())
    }
}
