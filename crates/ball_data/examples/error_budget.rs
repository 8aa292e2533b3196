//! What the long-horizon prediction error is made of (issue 22).
//!
//! On the frames 0.3, 0.4 and 0.5 s (± 25 ms) before the crossing that
//! predict through the first recorded bounce (plane 3 cm short of the last
//! sample, never beyond x = -1.37, each recording on its own table), the
//! median hit-position error of the model as shipped, and with one part of
//! it taken from the recording instead:
//!
//! - `as predicted`: the estimator's estimate, the predictor as configured
//!   (what `hitter ball eval` scores on these frames);
//! - `smoothed state`: position and velocity from a quadratic fit of the
//!   recording ±40 ms around the frame (the future samples too, before the
//!   bounce), the estimate's spin: what a noise-free state would give;
//! - `no spin`: the estimate without its spin (the spin model) or residual
//!   acceleration (no-spin model): what the curvature seen in flight adds;
//! - `measured bounce`: the estimate up to the predicted bounce, then the
//!   velocity the recording shows leaving the table: the bounce's spread;
//! - `smoothed + measured`: both; what is left is the flight model itself
//!   (drag, spin in flight) and the recording's own noise;
//! - `measured along` / `sideways` / `normal`: the predicted bounce with one
//!   component of the outgoing velocity taken from the recording (horizontal
//!   along the incoming flight, horizontal across it, vertical): which part
//!   of the bounce costs what (the sideways kick is the along-flight spin's);
//! - `smoothed + measured but sideways`: a noise-free state and the recorded
//!   bounce except its sideways component, which stays the model's: the
//!   error left if everything but the sideways kick were perfect.
//!
//! ```text
//! cargo run --release -p ball_data --example error_budget -- DIR [P.toml] [nospin|spin]
//! ```

use ball_model::evaluation::{predictor_for, scoring_plane, PlaneRule};
use ball_model::identify::detect_bounces;
use ball_model::{
    BallEstimate, BallModel, BallParams, BallState, EstimateSource, Estimator, EstimatorSettings,
    Prediction, Predictor, PredictorSettings, SampleEvent,
};
use common::{fitted_state, measured_bounce};
use nalgebra::Vector3;
use std::path::PathBuf;

mod common;

const VARIANTS: [&str; 9] = [
    "as predicted",
    "smoothed state",
    "no spin",
    "measured bounce",
    "smoothed + measured",
    "measured along",
    "measured sideways",
    "measured normal",
    "smoothed + measured but sideways",
];
const HORIZONS: [f64; 3] = [0.3, 0.4, 0.5];

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The prediction from `estimate` with its curvature term zeroed.
fn without_spin(predictor: &Predictor, e: &BallEstimate, plane_x: f64) -> Option<Prediction> {
    let zeroed = BallEstimate {
        spin: Vector3::zeros(),
        accel: ball_model::acceleration(predictor.params(), &e.state.v),
        ..*e
    };
    predictor.predict_estimate(&zeroed, plane_x).ok()
}

/// `hit` flown on from its first bounce with the recorded outgoing velocity.
fn with_measured_bounce(
    predictor: &Predictor,
    hit: &Prediction,
    v_out: &Vector3<f64>,
    plane_x: f64,
) -> Option<Prediction> {
    let b = hit.bounces.as_slice().first()?;
    let after = BallState {
        t: b.t,
        p: b.p + Vector3::new(0.0, 0.0, 1e-9),
        v: *v_out,
    };
    match predictor.settings().model {
        BallModel::Spin => predictor.predict_to_plane_spin(&after, &hit.spin, plane_x),
        BallModel::NoSpin => predictor.predict_to_plane(&after, plane_x),
    }
    .ok()
}

/// The bounce's axes: along the incoming flight (horizontal), across it
/// (horizontal, "sideways") and the table normal.
#[derive(Clone, Copy)]
enum Axis {
    Along,
    Sideways,
    Normal,
}

fn unit(axis: Axis, v_in: &Vector3<f64>) -> Vector3<f64> {
    match axis {
        Axis::Along => Vector3::new(v_in.x, v_in.y, 0.0).normalize(),
        Axis::Sideways => Vector3::new(-v_in.y, v_in.x, 0.0).normalize(),
        Axis::Normal => Vector3::z(),
    }
}

/// `hit` flown on from its first bounce with the predicted outgoing velocity
/// whose components along `measured` are the recorded ones.
fn with_partly_measured_bounce(
    predictor: &Predictor,
    hit: &Prediction,
    v_out: &Vector3<f64>,
    plane_x: f64,
    measured: &[Axis],
) -> Option<Prediction> {
    let b = hit.bounces.as_slice().first()?;
    let mixed = measured.iter().fold(b.v_out, |v, &axis| {
        let u = unit(axis, &b.v_in);
        v + u * u.dot(&(v_out - v))
    });
    with_measured_bounce(predictor, hit, &mixed, plane_x)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: error_budget DIR [P.toml] [nospin|spin]";
    let dir = PathBuf::from(args.next().ok_or(usage)?);
    let params = match args.next() {
        Some(p) => BallParams::from_toml_file(p.as_ref())?,
        None => BallParams::default(),
    };
    let model = match args.next().as_deref() {
        None | Some("nospin") => BallModel::NoSpin,
        Some("spin") => BallModel::Spin,
        Some(_) => return Err(usage.into()),
    };
    let settings = PredictorSettings {
        model,
        ..Default::default()
    };
    let base = Predictor::new(params, Default::default(), settings)?;
    // errors[variant][horizon], m.
    let mut errors = vec![[Vec::new(), Vec::new(), Vec::new()]; VARIANTS.len()];
    for traj in ball_data::read_path(&dir, None)? {
        let Some((plane_x, t_cross, yz)) = scoring_plane(&traj, PlaneRule::default()) else {
            continue;
        };
        let predictor = predictor_for(&traj, &base)?;
        let table = *predictor.table();
        let clean = traj.clean_samples();
        let Some((_, v_out)) = measured_bounce(&clean, &table, params.radius) else {
            continue;
        };
        let first_bounce = detect_bounces(&clean, &table, params.radius)[0];
        let bounce_t = clean[first_bounce].t;
        let mut est = Estimator::new(EstimatorSettings::for_model(model), params, table)?;
        let mut bounced = false;
        for s in clean.iter().filter(|s| s.t < t_cross) {
            let update = est.push(s.t, s.p.into());
            bounced |= update.event == SampleEvent::Bounce;
            let Some(e) = update.estimate.filter(|e| e.is_usable()) else {
                continue;
            };
            let Some(h) = HORIZONS
                .iter()
                .position(|c| (t_cross - s.t - c).abs() <= 0.025)
            else {
                continue;
            };
            // Only frames that predict through the recorded bounce.
            if s.t >= bounce_t || (bounced && e.quality.source != EstimateSource::HeldBeforeBounce)
            {
                continue;
            }
            let window: Vec<_> = clean
                .iter()
                .filter(|c| (c.t - e.state.t).abs() <= 0.04 && c.t < bounce_t)
                .copied()
                .collect();
            let (p_smooth, v_smooth) = fitted_state(&window, e.state.t);
            let smoothed = BallEstimate {
                state: BallState {
                    t: e.state.t,
                    p: p_smooth,
                    v: v_smooth,
                },
                ..e
            };
            let Ok(hit) = predictor.predict_estimate(&e, plane_x) else {
                continue;
            };
            let smoothed_hit = predictor.predict_estimate(&smoothed, plane_x).ok();
            let variants = [
                Some(hit),
                smoothed_hit,
                without_spin(&predictor, &e, plane_x),
                with_measured_bounce(&predictor, &hit, &v_out, plane_x),
                smoothed_hit.and_then(|sh| with_measured_bounce(&predictor, &sh, &v_out, plane_x)),
                with_partly_measured_bounce(&predictor, &hit, &v_out, plane_x, &[Axis::Along]),
                with_partly_measured_bounce(&predictor, &hit, &v_out, plane_x, &[Axis::Sideways]),
                with_partly_measured_bounce(&predictor, &hit, &v_out, plane_x, &[Axis::Normal]),
                smoothed_hit.and_then(|sh| {
                    let along_and_normal = [Axis::Along, Axis::Normal];
                    with_partly_measured_bounce(&predictor, &sh, &v_out, plane_x, &along_and_normal)
                }),
            ];
            // The same frames for every variant: all must reach the plane.
            if variants
                .iter()
                .any(|v| !v.is_some_and(|v| v.reached_plane()))
            {
                continue;
            }
            for (k, v) in variants.iter().enumerate() {
                let v = v.expect("checked");
                let miss = (v.state.p.y - yz[0]).hypot(v.state.p.z - yz[1]);
                errors[k][h].push(miss);
            }
        }
    }
    println!(
        "frames predicting through the first bounce, median hit-position error at {}:",
        HORIZONS.map(|h| format!("{h} s")).join(" / ")
    );
    for (name, errs) in VARIANTS.iter().zip(&mut errors) {
        let n: Vec<String> = errs.iter().map(|e| e.len().to_string()).collect();
        let m: Vec<String> = errs
            .iter_mut()
            .map(|e| format!("{:5.2}", 100.0 * median(e)))
            .collect();
        println!(
            "  {name:>32}: {} cm  ({} frames)",
            m.join(" / "),
            n.join(" / ")
        );
    }
    Ok(())
}
