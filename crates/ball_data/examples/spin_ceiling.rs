//! How far can a better spin estimate or bounce model take the spin model?
//!
//! Scores the spin model's hit-plane prediction on recordings that bounce (as
//! `hitter ball eval --model spin --no-net` does: plane 3 cm short of the last
//! sample, never beyond x = -1.37, frames 0.2 and 0.3 s ± 25 ms before the
//! crossing), with the spin or the bounce taken from the recording instead of
//! the model, on the frames before the first bounce:
//!
//! - `estimate`: the spin estimator's spin (what the library does);
//! - `label`: the recording's measured spin (SpinDOE's labels), if any;
//! - `estimate, label w_par`: the estimate's spin perpendicular to the
//!   flight, the label's along it (what knowing the unobservable part gives);
//! - `estimate, -label w_par`: the same with the label's along-flight part
//!   negated (a test of a sign convention in the labels);
//! - `no spin`: zero spin;
//! - `measured bounce`: the estimate up to the predicted bounce, then the
//!   velocity the recording shows leaving the table (a quadratic fit of up to
//!   40 samples after the recorded bounce): the ceiling of any bounce model;
//! - `measured sideways`: the same with only the sideways (y) velocity measured.
//! - `label w_perp, best w_par`: the label's spin perpendicular to the flight
//!   and, along it, the value (−800…800 rad/s) with which the bounce model
//!   turns the recording's incoming velocity into the tangential velocity
//!   closest to the one it shows leaving the table: an oracle for the part the
//!   flight cannot show, on top of the measured part;
//! - `estimate, best w_par`: the same oracle on top of the estimate.
//!
//! ```text
//! cargo run --release -p ball_data --example spin_ceiling -- \
//!     ../shared/data/ball/cogsys-spindoe/trajectories [P.toml]
//! ```

use ball_model::dynamics::spin_bounce_velocity;
use ball_model::evaluation::{scoring_plane, PlaneRule};
use ball_model::{
    BallParams, BallState, Estimator, EstimatorSettings, Predictor, PredictorSettings, SampleEvent,
    Table,
};
use common::measured_bounce;
use nalgebra::Vector3;
use std::path::PathBuf;

mod common;

const VARIANTS: [&str; 9] = [
    "estimate",
    "label",
    "estimate, label w_par",
    "estimate, -label w_par",
    "no spin",
    "measured bounce",
    "measured sideways",
    "label w_perp, best w_par",
    "estimate, best w_par",
];

/// `w_perp` plus the spin along `v_in` (−800…800 rad/s, 5 rad/s steps) whose
/// model bounce of `v_in` leaves with the tangential velocity closest to `v_out`'s.
fn best_parallel_spin(
    params: &BallParams,
    v_in: &Vector3<f64>,
    v_out: &Vector3<f64>,
    w_perp: &Vector3<f64>,
) -> Vector3<f64> {
    let along = v_in.normalize();
    let w_perp = w_perp - along * w_perp.dot(&along);
    let miss = |w_par: f64| {
        let (v, _) = spin_bounce_velocity(params, v_in, &(w_perp + along * w_par));
        (v.x - v_out.x).hypot(v.y - v_out.y)
    };
    let best = (-160..=160)
        .map(|k| 5.0 * f64::from(k))
        .min_by(|a, b| miss(*a).total_cmp(&miss(*b)))
        .unwrap_or(0.0);
    w_perp + along * best
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().ok_or("usage: spin_ceiling DIR [P.toml]")?);
    let params = match args.next() {
        Some(p) => BallParams::from_toml_file(p.as_ref())?,
        None => BallParams::default(),
    };
    let table = Table::without_net();
    let predictor = Predictor::new(params, table, PredictorSettings::spin())?;
    // errors[variant][bin]: position errors at 0.2 and 0.3 s, m.
    let mut errors = vec![[Vec::new(), Vec::new()]; VARIANTS.len()];
    for traj in ball_data::read_path(&dir, None)? {
        let Some((plane_x, t_cross, yz)) = scoring_plane(&traj, PlaneRule::default()) else {
            continue;
        };
        let clean = traj.clean_samples();
        let Some((v_in, v_out)) = measured_bounce(&clean, &table, params.radius) else {
            continue;
        };
        let label_best = v_in
            .zip(traj.spin)
            .map(|(v_in, label)| best_parallel_spin(&params, &v_in, &v_out, &label));
        let mut est = Estimator::new(EstimatorSettings::spin(), params, table)?;
        let mut bounced = false;
        for s in clean.iter().filter(|s| s.t < t_cross) {
            let update = est.push(s.t, s.p.into());
            bounced |= update.event == SampleEvent::Bounce;
            let Some(e) = update.estimate.filter(|e| e.is_usable()) else {
                continue;
            };
            let to_go = t_cross - s.t;
            let Some(bin) = [0.2, 0.3].iter().position(|c| (to_go - c).abs() <= 0.025) else {
                continue;
            };
            // Only frames that predict through the bounce.
            if bounced && e.quality.source != ball_model::EstimateSource::HeldBeforeBounce {
                continue;
            }
            for (k, errs) in errors.iter_mut().enumerate() {
                let w = match k {
                    1 => match traj.spin {
                        Some(label) => label,
                        None => continue,
                    },
                    4 => Vector3::zeros(),
                    7 => match label_best {
                        Some(w) => w,
                        None => continue,
                    },
                    8 => match v_in {
                        Some(v_in) => best_parallel_spin(&params, &v_in, &v_out, &e.spin),
                        None => continue,
                    },
                    2 | 3 => match traj.spin {
                        Some(label) => {
                            let along = e.state.v.normalize();
                            let sign = if k == 2 { 1.0 } else { -1.0 };
                            e.spin + along * (sign * label.dot(&along) - e.spin.dot(&along))
                        }
                        None => continue,
                    },
                    _ => e.spin,
                };
                let mut hit = predictor.predict_to_plane_spin(&e.state, &w, plane_x)?;
                if k == 5 || k == 6 {
                    let Some(b) = hit.bounces.as_slice().first().copied() else {
                        continue;
                    };
                    let mut v = b.v_out;
                    v.y = v_out.y;
                    if k == 5 {
                        (v.x, v.z) = (v_out.x, v_out.z);
                    }
                    let lifted = b.p + Vector3::new(0.0, 0.0, 1e-9);
                    let after = BallState {
                        t: b.t,
                        p: lifted,
                        v,
                    };
                    hit = predictor.predict_to_plane_spin(&after, &hit.spin, plane_x)?;
                }
                if hit.reached_plane() {
                    let miss = (hit.state.p.y - yz[0]).hypot(hit.state.p.z - yz[1]);
                    errs[bin].push(miss);
                }
            }
        }
    }
    println!("frames before the first bounce, median hit-position error (0.2 s / 0.3 s):");
    for (name, errs) in VARIANTS.iter().zip(&mut errors) {
        let n = errs[1].len();
        let [a, b] = errs.each_mut().map(|e| 100.0 * median(e));
        println!("  {name:>17}: {a:5.2} / {b:5.2} cm  ({n} frames at 0.3 s)");
    }
    Ok(())
}
