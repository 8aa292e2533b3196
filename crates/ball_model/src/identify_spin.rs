//! Identification of the spin model's parameters from recordings whose
//! trajectories carry a measured spin ([`Trajectory::spin`], e.g. SpinDOE):
//!
//! - flight: on each labelled trajectory, one quadratic fit of the whole
//!   pre-bounce flight gives the mean acceleration `a` at the mean velocity
//!   `v`; the residual `r = a - g + k |v| v` (drag from the no-spin fit) is
//!   compared with `ω × v`: `magnus_k` is the median over trajectories of
//!   `r·(ω × v) / |ω × v|²`. A median of per-trajectory ratios, because a
//!   pooled least-squares fit is dominated by a few labels that the flight
//!   contradicts (measured on SpinDOE). `spin_decay` is not identifiable from
//!   one label per trajectory and is left at the base value;
//! - bounce: `μ` (`table_friction`) minimising the tangential error of the
//!   friction bounce ([`spin_bounce_velocity`]) over the detected bounces, with
//!   the labelled spin carried to the contact; `restitution_v` from
//!   [`crate::identify::identify`].
//!
//! The spin labels are the weak part: on SpinDOE the measured spin explains
//! the flight curvature only loosely (median angle ≈ 30° between the residual
//! acceleration and `ω × v`), so the report gives the residuals to judge.

use crate::dynamics::{acceleration, decayed_spin, spin_bounce_velocity};
use crate::fit::QuadraticFit;
use crate::identify::{bounce_velocities, detect_bounces, IdentifyError, IdentifySettings};
use crate::params::BallParams;
use crate::trajectory::{Sample, Trajectory};
use nalgebra::Vector3;
use serde::Serialize;

/// The outcome of a spin identification.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpinReport {
    pub magnus_k: f64,
    pub table_friction: f64,
    /// Trajectories whose pre-bounce flight gave a ratio.
    pub flight_trajectories: usize,
    /// Median angle between the residual acceleration (perpendicular to `v`)
    /// and `ω × v`, degrees: how well the labels explain the flight.
    pub flight_median_angle_deg: f64,
    /// Quartiles of the per-trajectory ratio (the spread of `magnus_k`).
    pub magnus_k_quartiles: [f64; 2],
    /// Bounces used, and the median tangential error of the outgoing velocity, m/s,
    /// with the friction bounce and with the no-spin `Ch` bounce.
    pub bounces: usize,
    pub bounce_median_error: f64,
    pub bounce_median_error_nospin: f64,
    /// Trajectories with a spin label.
    pub labelled_trajectories: usize,
}

impl SpinReport {
    /// `base` with the fitted spin keys (and the jointly fitted drag).
    pub fn apply(&self, base: &BallParams) -> BallParams {
        BallParams {
            magnus_k: self.magnus_k,
            table_friction: self.table_friction,
            ..*base
        }
    }
}

/// One labelled pre-bounce flight: the spin-direction regressor `ω × v` and
/// the residual acceleration, both perpendicular to `v`.
struct FlightRow {
    spin_dir: Vector3<f64>,
    residual: Vector3<f64>,
}

struct BounceRow {
    v_in: Vector3<f64>,
    v_out: Vector3<f64>,
    /// Labelled spin and the contact time since the first sample, s.
    w_label: Vector3<f64>,
    age: f64,
}

/// Fits `drag_k`, `magnus_k`, `spin_decay` and `table_friction` (see the module docs).
pub fn identify_spin(
    trajectories: &[Trajectory],
    settings: &IdentifySettings,
) -> Result<SpinReport, IdentifyError> {
    let mut flights = Vec::new();
    let mut bounces = Vec::new();
    let mut labelled = 0;
    for traj in trajectories {
        let Some(w) = traj.spin else { continue };
        labelled += 1;
        let samples = traj.clean_samples();
        let cuts = detect_bounces(&samples, &settings.table, settings.base.radius);
        let pre_end = cuts.first().copied().unwrap_or(samples.len());
        let t0 = samples.first().map_or(0.0, |s| s.t);
        flights.extend(flight_row(&samples[..pre_end], &w, settings));
        if let Some(&b) = cuts.first() {
            let next = cuts.get(1).copied().unwrap_or(samples.len());
            if let Some(row) = bounce_row(&samples[..b], &samples[b + 1..next], &w, t0, settings) {
                bounces.push(row);
            }
        }
    }
    if labelled == 0 {
        return Err(IdentifyError::NotEnoughData(
            "no trajectory carries a spin label",
        ));
    }
    if flights.len() < 5 {
        return Err(IdentifyError::NotEnoughData(
            "fewer than 5 labelled pre-bounce flights with a clean fit",
        ));
    }
    let mut ratios: Vec<f64> = flights
        .iter()
        .map(|f| f.residual.dot(&f.spin_dir) / f.spin_dir.norm_squared())
        .collect();
    let mut angles: Vec<f64> = flights
        .iter()
        .map(|f| f.residual.angle(&f.spin_dir).to_degrees())
        .collect();
    let magnus_k = median(&mut ratios).max(0.0);
    let quartiles = [ratios[ratios.len() / 4], ratios[3 * ratios.len() / 4]];
    let params = BallParams {
        magnus_k,
        ..settings.base
    };
    let (table_friction, bounce_err) = fit_friction(&bounces, &params);
    let ch = settings.base.restitution_h;
    let mut nospin_err: Vec<f64> = bounces
        .iter()
        .map(|b| (b.v_in.xy() * ch - b.v_out.xy()).norm())
        .collect();
    Ok(SpinReport {
        magnus_k,
        table_friction,
        flight_trajectories: flights.len(),
        flight_median_angle_deg: median(&mut angles),
        magnus_k_quartiles: quartiles,
        bounces: bounces.len(),
        bounce_median_error: bounce_err,
        bounce_median_error_nospin: median(&mut nospin_err),
        labelled_trajectories: labelled,
    })
}

/// The whole-flight fit of a labelled pre-bounce segment (at least 15 samples).
fn flight_row(seg: &[Sample], w: &Vector3<f64>, s: &IdentifySettings) -> Option<FlightRow> {
    const MIN_SAMPLES: usize = 15;
    if seg.len() < MIN_SAMPLES {
        return None;
    }
    let t_mid = seg.iter().map(|x| x.t).sum::<f64>() / seg.len() as f64;
    let fit = QuadraticFit::new(seg.iter(), t_mid, None)?;
    let v = fit.velocity(t_mid);
    if fit.rms > 2.0 * s.max_fit_rms || v.norm() < s.min_speed {
        return None;
    }
    let perp = |x: Vector3<f64>| x - v * (x.dot(&v) / v.norm_squared());
    let residual = perp(fit.accel() - acceleration(&s.base, &v));
    let spin_dir = w.cross(&v);
    (spin_dir.norm() > 1e-6).then_some(FlightRow { spin_dir, residual })
}

fn bounce_row(
    pre: &[Sample],
    post: &[Sample],
    w: &Vector3<f64>,
    t0: f64,
    s: &IdentifySettings,
) -> Option<BounceRow> {
    let (v_in, v_out, t_c) = bounce_velocities(pre, post, s)?;
    Some(BounceRow {
        v_in,
        v_out,
        w_label: *w,
        age: t_c - t0,
    })
}

/// The friction coefficient (grid of 0.01 over [0, 1]) with the smallest
/// median tangential error, and that error (m/s).
fn fit_friction(rows: &[BounceRow], params: &BallParams) -> (f64, f64) {
    if rows.is_empty() {
        return (params.table_friction, f64::NAN);
    }
    (0..=100)
        .map(|i| {
            let p = BallParams {
                table_friction: i as f64 * 0.01,
                ..*params
            };
            let mut err: Vec<f64> = rows
                .iter()
                .map(|r| {
                    let w_in = decayed_spin(&p, &r.w_label, r.age);
                    let (v, _) = spin_bounce_velocity(&p, &r.v_in, &w_in);
                    (v.xy() - r.v_out.xy()).norm()
                })
                .collect();
            (p.table_friction, median(&mut err))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("the grid is not empty")
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
