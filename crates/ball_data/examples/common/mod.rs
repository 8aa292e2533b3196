//! Helpers the recording examples share: quadratic fits of recorded samples.

use ball_model::identify::detect_bounces;
use ball_model::{Sample, Table};
use nalgebra::{DMatrix, DVector, Vector3};

/// Position and velocity at `t` of a per-axis quadratic least-squares fit of `samples`.
pub fn fitted_state(samples: &[Sample], t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let a = DMatrix::from_fn(samples.len(), 3, |i, j| (samples[i].t - t).powi(j as i32));
    let svd = a.svd(true, true);
    let coefficient = |axis: usize, k: usize| {
        let b = DVector::from_fn(samples.len(), |i, _| samples[i].p[axis]);
        svd.solve(&b, 1e-12).map_or(f64::NAN, |c| c[k])
    };
    (
        Vector3::from_fn(|axis, _| coefficient(axis, 0)),
        Vector3::from_fn(|axis, _| coefficient(axis, 1)),
    )
}

/// Velocity at `t` of a per-axis quadratic least-squares fit of `samples`.
pub fn fitted_velocity(samples: &[Sample], t: f64) -> Vector3<f64> {
    fitted_state(samples, t).1
}

/// The velocity leaving the first recorded bounce (a quadratic fit of up to 40
/// samples after it), if the recording shows one with at least 10 samples
/// after it, and the velocity arriving (up to 20 samples before it) if there
/// are at least 10 before it.
pub fn measured_bounce(
    clean: &[Sample],
    table: &Table,
    radius: f64,
) -> Option<(Option<Vector3<f64>>, Vector3<f64>)> {
    let cuts = detect_bounces(clean, table, radius);
    let &b = cuts.first()?;
    let end = cuts.get(1).copied().unwrap_or(clean.len()).min(b + 41);
    if end < b + 11 {
        return None;
    }
    let v_in = (b >= 10).then(|| fitted_velocity(&clean[b - b.min(20)..b], clean[b].t));
    Some((v_in, fitted_velocity(&clean[b + 1..end], clean[b].t)))
}
