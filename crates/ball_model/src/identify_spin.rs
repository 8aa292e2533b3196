//! Identification of the spin model's parameters from recordings:
//!
//! - flight (needs trajectories with a measured spin, [`Trajectory::spin`],
//!   e.g. SpinDOE): on each labelled trajectory, one quadratic fit of the
//!   whole pre-bounce flight gives the mean acceleration `a` at the mean
//!   velocity `v`; the residual `r = a - g + k |v| v` (drag from the no-spin
//!   fit) is compared with `ω × v`: `magnus_k` is the median over
//!   trajectories of `r·(ω × v) / |ω × v|²`. A median of per-trajectory
//!   ratios, because a pooled least-squares fit is dominated by a few labels
//!   that the flight contradicts (measured on SpinDOE). Without labels
//!   `magnus_k` keeps its base value. `spin_decay` is not identifiable from
//!   one label per trajectory and is left at the base value;
//! - bounce (any recording that shows bounces, labels not needed): `μ`
//!   (`table_friction`) and `spin_parallel_gain` together, minimising the
//!   median tangential error of the friction bounce ([`spin_bounce_velocity`])
//!   over the detected bounces, driven by what the spin model will see live:
//!   the spin estimator's last estimate before the bounce, carried to the
//!   contact. The gain is the prior of the along-flight spin that the flight
//!   cannot show ([`BallParams::spin_parallel_gain`]); `restitution_v` comes
//!   from [`crate::identify::identify`].
//!
//! The spin labels are the weak part: on SpinDOE the measured spin explains
//! the flight curvature only loosely (median angle ≈ 30° between the residual
//! acceleration and `ω × v`), so the report gives the residuals to judge, and
//! the bounce error of the labels for comparison.

use crate::dynamics::{acceleration, decayed_spin, spin_bounce_velocity};
use crate::estimator::{Estimator, EstimatorSettings};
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
    pub spin_parallel_gain: f64,
    /// Trajectories whose pre-bounce flight gave a ratio (0 without labels:
    /// `magnus_k` is then the base value).
    pub flight_trajectories: usize,
    /// Median angle between the residual acceleration (perpendicular to `v`)
    /// and `ω × v`, degrees: how well the labels explain the flight.
    pub flight_median_angle_deg: f64,
    /// The same angle's 10/25/50/75/90 % quantiles: past 90° the label's spin
    /// turns the ball against the curvature the flight shows. The angle of
    /// the whole-flight fit is the best the spin estimator can match these
    /// labels with (it sees the same residual through a shorter window).
    pub flight_angle_deg: [f64; 5],
    /// The median relative error of the spin magnitude that the best single
    /// `magnus_k` for these flights leaves, `min_k median |ρ/k − 1|` over the
    /// per-flight ratios `ρ = |r| / |ω × v|`: what the labels let any
    /// constant-coefficient estimator score on magnitude (NaN without labels).
    pub flight_magnitude_floor: f64,
    /// Quartiles of the per-trajectory ratio (the spread of `magnus_k`).
    pub magnus_k_quartiles: [f64; 2],
    /// Bounces used, and the spin estimates before them that drive the fit
    /// (every usable one in the last 0.3 s before each contact).
    pub bounces: usize,
    pub bounce_rows: usize,
    /// The median tangential error of the outgoing velocity over those rows,
    /// m/s: the fitted friction bounce driven by the estimated spin, the same
    /// with `spin_parallel_gain` 0, and the no-spin `Ch` bounce.
    pub bounce_median_error: f64,
    pub bounce_median_error_no_parallel: f64,
    pub bounce_median_error_nospin: f64,
    /// The fitted friction bounce driven by the labelled spin instead, over
    /// the labelled bounces (NaN without any).
    pub bounce_median_error_labels: f64,
    /// Trajectories with a spin label.
    pub labelled_trajectories: usize,
}

impl SpinReport {
    /// `base` with the fitted spin keys.
    pub fn apply(&self, base: &BallParams) -> BallParams {
        BallParams {
            magnus_k: self.magnus_k,
            table_friction: self.table_friction,
            spin_parallel_gain: self.spin_parallel_gain,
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

/// One bounce: the measured velocities, and the spin the estimator saw
/// before it (without the parallel prior), carried to the contact.
struct BounceRow {
    /// Which bounce (0, 1, ...): several rows share one.
    bounce: usize,
    v_in: Vector3<f64>,
    v_out: Vector3<f64>,
    /// Estimated spin at the contact and the flight direction it was seen at.
    w_estimate: Vector3<f64>,
    along: Vector3<f64>,
    /// Labelled spin carried to the contact, when there is a label.
    w_label: Option<Vector3<f64>>,
}

impl BounceRow {
    /// The estimate with the parallel prior `gain` (see [`BallParams::spin_parallel_gain`]).
    fn w_with_gain(&self, gain: f64) -> Vector3<f64> {
        self.w_estimate + self.along * (gain * self.w_estimate.z)
    }
}

/// Fits `magnus_k`, `table_friction` and `spin_parallel_gain` (see the module docs).
pub fn identify_spin(
    trajectories: &[Trajectory],
    settings: &IdentifySettings,
) -> Result<SpinReport, IdentifyError> {
    let mut flights = Vec::new();
    let mut labelled = 0;
    for traj in trajectories {
        let Some(w) = traj.spin else { continue };
        labelled += 1;
        let samples = traj.clean_samples();
        let cuts = detect_bounces(&samples, &settings.table, settings.base.radius);
        let pre_end = cuts.first().copied().unwrap_or(samples.len());
        flights.extend(flight_row(&samples[..pre_end], &w, settings));
    }
    if labelled > 0 && flights.len() < 5 {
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
    let magnus_k = if flights.is_empty() {
        settings.base.magnus_k
    } else {
        median(&mut ratios).max(0.0)
    };
    let quartiles = if ratios.is_empty() {
        [f64::NAN; 2]
    } else {
        [ratios[ratios.len() / 4], ratios[3 * ratios.len() / 4]]
    };
    let params = BallParams {
        magnus_k,
        spin_parallel_gain: 0.0,
        ..settings.base
    };
    if magnus_k == 0.0 {
        return Err(IdentifyError::NotEnoughData(
            "magnus_k is 0: the spin cannot be estimated for the bounce fit",
        ));
    }
    let bounces = bounce_rows(trajectories, &params, settings);
    if bounces.len() < 5 {
        return Err(IdentifyError::NotEnoughData(
            "fewer than 5 bounces with a clean fit and a spin estimate before them",
        ));
    }
    let (table_friction, spin_parallel_gain, bounce_err) = fit_bounce(&bounces, &params);
    let fitted = BallParams {
        table_friction,
        ..params
    };
    let ch = settings.base.restitution_h;
    let errors = |w: &dyn Fn(&BounceRow) -> Option<Vector3<f64>>| {
        let mut e: Vec<f64> = bounces
            .iter()
            .filter_map(|b| w(b).map(|w| tangential_error(&fitted, b, &w)))
            .collect();
        median(&mut e)
    };
    let mut nospin_err: Vec<f64> = bounces
        .iter()
        .map(|b| (b.v_in.xy() * ch - b.v_out.xy()).norm())
        .collect();
    Ok(SpinReport {
        magnus_k,
        table_friction,
        spin_parallel_gain,
        flight_trajectories: flights.len(),
        flight_median_angle_deg: median(&mut angles),
        flight_angle_deg: crate::evaluation::quantiles(&mut angles),
        flight_magnitude_floor: magnitude_floor(&flights),
        magnus_k_quartiles: quartiles,
        bounces: bounces.last().map_or(0, |b| b.bounce + 1),
        bounce_rows: bounces.len(),
        bounce_median_error: bounce_err,
        bounce_median_error_no_parallel: errors(&|b| Some(b.w_estimate)),
        bounce_median_error_nospin: median(&mut nospin_err),
        bounce_median_error_labels: errors(&|b| b.w_label),
        labelled_trajectories: labelled,
    })
}

/// `min_k median |ρ/k − 1|` over the flights' ratios `ρ = |r| / |ω × v|`. The
/// median of a piecewise-linear function of `k`: its minimum lies at one of the
/// ratios or on a fine grid between the extremes, which is what is searched.
fn magnitude_floor(flights: &[FlightRow]) -> f64 {
    let ratios: Vec<f64> = flights
        .iter()
        .map(|f| f.residual.norm() / f.spin_dir.norm())
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    let (lo, hi) = ratios
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &r| {
            (lo.min(r), hi.max(r))
        });
    let grid = (0..=1000).map(|i| lo + (hi - lo) * f64::from(i) / 1000.0);
    let mut errors = Vec::with_capacity(ratios.len());
    ratios
        .iter()
        .copied()
        .chain(grid)
        .map(|k| {
            errors.clear();
            errors.extend(ratios.iter().map(|r| (r / k - 1.0).abs()));
            median(&mut errors)
        })
        .fold(f64::NAN, f64::min)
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

/// The first bounce of every trajectory that shows one, one row per spin
/// estimate the spin estimator (`params`) made before it (see [`spin_estimates`]).
fn bounce_rows(
    trajectories: &[Trajectory],
    params: &BallParams,
    s: &IdentifySettings,
) -> Vec<BounceRow> {
    let mut rows = Vec::new();
    for traj in trajectories {
        let samples = traj.clean_samples();
        let cuts = detect_bounces(&samples, &s.table, s.base.radius);
        let Some(&b) = cuts.first() else { continue };
        let next = cuts.get(1).copied().unwrap_or(samples.len());
        let Some((v_in, v_out, t_c)) = bounce_velocities(&samples[..b], &samples[b + 1..next], s)
        else {
            continue;
        };
        let t0 = samples.first().map_or(t_c, |x| x.t);
        let bounce = rows.last().map_or(0, |r: &BounceRow| r.bounce + 1);
        for (t, w, v) in spin_estimates(&samples[..b], params, s, t_c) {
            rows.push(BounceRow {
                bounce,
                v_in,
                v_out,
                w_estimate: decayed_spin(params, &w, t_c - t),
                along: v.normalize(),
                w_label: traj.spin.map(|w| decayed_spin(params, &w, t_c - t0)),
            });
        }
    }
    rows
}

/// How long before a bounce the spin estimates that drive the bounce fit are
/// taken, s: the horizon at which a predictor carries them through the bounce.
const BOUNCE_FIT_HORIZON: f64 = 0.3;

/// The spin estimator's window for the bounce fit, s: longer than the live
/// estimator's 0.2 s. The fit regresses the bounce on the estimated spin, so
/// the estimate's noise biases it (errors in variables: on synthetic shots
/// with a true gain of −0.6 the 0.2 s window fitted −0.9, the 0.25 s window
/// −0.6); offline, the steadier window costs nothing.
const BOUNCE_FIT_WINDOW_SPAN: f64 = 0.25;

/// The time, spin and velocity of the spin estimator's usable estimates over
/// `pre` (the samples before a bounce at `t_c`): the last one, and every
/// earlier one made within [`BOUNCE_FIT_HORIZON`] of the contact.
fn spin_estimates(
    pre: &[Sample],
    params: &BallParams,
    s: &IdentifySettings,
    t_c: f64,
) -> Vec<(f64, Vector3<f64>, Vector3<f64>)> {
    let settings = EstimatorSettings {
        window_span: Some(BOUNCE_FIT_WINDOW_SPAN),
        ..EstimatorSettings::spin()
    };
    let Ok(mut est) = Estimator::new(settings, *params, s.table) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for x in pre {
        if let Some(e) = est.push(x.t, x.p.into()).estimate {
            if e.is_usable() && e.spin.norm() > 0.0 {
                if out
                    .last()
                    .is_some_and(|&(t, _, _): &(f64, _, _)| t_c - t > BOUNCE_FIT_HORIZON)
                {
                    out.pop();
                }
                out.push((e.state.t, e.spin, e.state.v));
            }
        }
    }
    out
}

/// Tangential error of the friction bounce of `row` driven by the spin `w`, m/s.
fn tangential_error(params: &BallParams, row: &BounceRow, w: &Vector3<f64>) -> f64 {
    let (v, _) = spin_bounce_velocity(params, &row.v_in, w);
    (v.xy() - row.v_out.xy()).norm()
}

/// The friction coefficient in [0, 1] and parallel gain in [-3, 3] with the
/// smallest median tangential error, and that error (m/s): a grid of 0.05 ×
/// 0.25, then one of 0.01 × 0.05 around its best. Ties go to the smaller |gain|.
fn fit_bounce(rows: &[BounceRow], params: &BallParams) -> (f64, f64, f64) {
    let mut err = Vec::with_capacity(rows.len());
    let mut score = |mu: f64, gain: f64| {
        let p = BallParams {
            table_friction: mu,
            ..*params
        };
        err.clear();
        err.extend(
            rows.iter()
                .map(|r| tangential_error(&p, r, &r.w_with_gain(gain))),
        );
        median(&mut err)
    };
    let mut best: (f64, f64, f64) = (params.table_friction, 0.0, f64::INFINITY);
    let mut search =
        |mus: &mut dyn Iterator<Item = f64>, gains: &[f64], best: &mut (f64, f64, f64)| {
            for mu in mus {
                for &g in gains {
                    let e = score(mu, g);
                    if e < best.2 - 1e-12 || (e <= best.2 + 1e-12 && g.abs() < best.1.abs()) {
                        *best = (mu, g, e);
                    }
                }
            }
        };
    let coarse_gains: Vec<f64> = (-12..=12).map(|i| i as f64 * 0.25).collect();
    search(
        &mut (0..=20).map(|i| i as f64 * 0.05),
        &coarse_gains,
        &mut best,
    );
    let (mu0, g0) = (best.0, best.1);
    let fine_gains: Vec<f64> = (-5..=5)
        .map(|i| g0 + i as f64 * 0.05)
        .filter(|g| g.abs() <= 3.0 + 1e-9)
        .collect();
    search(
        &mut (-5..=5)
            .map(|i| mu0 + i as f64 * 0.01)
            .filter(|m| (0.0..=1.0 + 1e-9).contains(m)),
        &fine_gains,
        &mut best,
    );
    // Grid values, without the rounding residue of the sums.
    let round = |x: f64| (x * 100.0).round() / 100.0;
    (round(best.0), round(best.1), best.2)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl std::fmt::Display for SpinReport {
    /// What `hitter ball fit --model spin` prints after the no-spin fit.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "spin model ({} labelled trajectories; {} bounces, {} spin estimates before them):",
            self.labelled_trajectories, self.bounces, self.bounce_rows
        )?;
        if self.flight_trajectories > 0 {
            writeln!(
    f,
            "  magnus_k           = {:.5}  median over {} pre-bounce flights (quartiles {:.5} .. {:.5}); residual vs w x v: median angle {:.0} deg",
            self.magnus_k, self.flight_trajectories, self.magnus_k_quartiles[0], self.magnus_k_quartiles[1], self.flight_median_angle_deg
        )?;
            writeln!(
                f,
                "                       residual vs w x v angle deg, 10/25/50/75/90 %: {}",
                self.flight_angle_deg.map(|a| format!("{a:.0}")).join(" / ")
            )?;
            writeln!(
    f,
            "                       the best single magnus_k leaves a median spin magnitude error of {:.0} %",
            100.0 * self.flight_magnitude_floor
        )?;
        } else {
            writeln!(
                f,
                "  magnus_k           = {:.5}  (kept: no spin labels)",
                self.magnus_k
            )?;
        }
        writeln!(f, "  table_friction     = {:.2}", self.table_friction)?;
        let labels = if self.bounce_median_error_labels.is_nan() {
            String::new()
        } else {
            format!("; labelled spin: {:.3}", self.bounce_median_error_labels)
        };
        writeln!(
    f,
        "  spin_parallel_gain = {:.2}     median tangential bounce error {:.3} m/s (gain 0: {:.3}{labels}; no-spin Ch bounce: {:.3})",
        self.spin_parallel_gain,
        self.bounce_median_error,
        self.bounce_median_error_no_parallel,
        self.bounce_median_error_nospin
    )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flight(ratio: f64) -> FlightRow {
        FlightRow {
            spin_dir: Vector3::new(0.0, 2.0, 0.0),
            residual: Vector3::new(0.0, 0.0, 2.0 * ratio),
        }
    }

    #[test]
    fn the_magnitude_floor_is_the_best_constant_coefficient() {
        // Labels the flight agrees with to a common factor: no floor.
        let exact: Vec<_> = [3e-3; 7].map(flight).into();
        assert!(magnitude_floor(&exact) < 1e-12);
        // Ratios 1, 2, 4 (times 1e-3): the median of |ρ/k - 1| is least, 1/3,
        // at k = 1.5 (errors 1/3, 1/3, 5/3) and at k = 3 (2/3, 1/3, 1/3).
        let spread: Vec<_> = [1e-3, 2e-3, 4e-3].map(flight).into();
        let floor = magnitude_floor(&spread);
        assert!((floor - 1.0 / 3.0).abs() < 2e-3, "{floor}");
        assert!(magnitude_floor(&[]).is_nan());
    }
}
