//! The spin model on synthetic spinning balls with known ω:
//! - the estimator recovers the spin perpendicular to the velocity from 1 mm
//!   noisy 360 Hz mocap over a 0.25 s window (within 3 of its own reported σ
//!   plus 10 rad/s, and within 25 % + 15 rad/s of the truth), and reports σ
//!   below 30 rad/s;
//! - prediction at the default 25 ms RK4 step with the true ω matches a 0.25 ms
//!   reference through the friction bounce (< 0.5 mm, < 0.1 ms at the plane);
//! - spin matters: ignoring it misses by centimetres.

use ball_model::identify::IdentifySettings;
use ball_model::identify_spin::{identify_spin, SpinReport};
use ball_model::{
    BallParams, BallState, Estimator, EstimatorSettings, Predictor, PredictorSettings, Table,
};
use nalgebra::Vector3;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

fn spin_predictor(dt: f64) -> Predictor {
    let settings = PredictorSettings {
        dt,
        ..PredictorSettings::spin()
    };
    Predictor::new(BallParams::default(), Table::default(), settings).unwrap()
}

/// An incoming ball from the far side and a spin of up to 300 rad/s per axis.
fn ball_and_spin() -> impl Strategy<Value = (BallState, Vector3<f64>)> {
    (
        1.2f64..1.5,
        -0.3f64..0.3,
        0.2f64..0.4,
        -7.0f64..-4.5,
        -0.5f64..0.5,
        0.0f64..1.5,
        prop::array::uniform3(-300.0f64..300.0),
    )
        .prop_map(|(x, y, z, vx, vy, vz, w)| {
            (
                BallState::new(0.0, [x, y, z], [vx, vy, vz]),
                Vector3::from(w),
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn prediction_with_true_spin_matches_a_fine_integrator((ball, w) in ball_and_spin()) {
        let coarse = spin_predictor(0.025).predict_to_plane_spin(&ball, &w, -1.37).unwrap();
        let fine = spin_predictor(0.00025).predict_to_plane_spin(&ball, &w, -1.37).unwrap();
        prop_assert_eq!(coarse.stop, fine.stop);
        prop_assert_eq!(coarse.bounces.len(), fine.bounces.len());
        prop_assert!((coarse.state.p - fine.state.p).norm() < 5e-4,
            "{} m apart", (coarse.state.p - fine.state.p).norm());
        prop_assert!((coarse.state.t - fine.state.t).abs() < 1e-4);
        prop_assert!((coarse.spin - fine.spin).norm() < 1e-6 * (1.0 + w.norm()));
    }

    #[test]
    fn the_estimator_recovers_the_perpendicular_spin(
        (ball, w) in ball_and_spin(),
        seed in 0u64..1000,
    ) {
        let truth = spin_predictor(0.0005);
        // The spin settings' 0.2 s window: at 360 Hz and 1 mm the default 31
        // samples (86 ms) see the Magnus curvature only to ±70 rad/s.
        let settings = EstimatorSettings {
            noise_sigma: 0.001,
            ..EstimatorSettings::spin()
        };
        let mut est = Estimator::new(settings, BallParams::default(), Table::default()).unwrap();
        let noise = Normal::new(0.0, 0.001).unwrap();
        let mut rng = StdRng::seed_from_u64(seed);
        // 91 frames at 360 Hz of the flight before the bounce.
        let mut last = None;
        for k in 0..91 {
            let t = k as f64 / 360.0;
            let exact = spin_state_at(&truth, &ball, &w, t);
            let noisy = exact.0.map(|x| x + noise.sample(&mut rng));
            last = est.push(t, noisy.into()).estimate;
        }
        // Strong topspin can bring the ball down to the table inside the window.
        prop_assume!(est.stats().bounces == 0);
        let e = last.expect("an estimate after 91 frames");
        // The last 0.2 s: frames 18..=90.
        prop_assert!((72..=73).contains(&e.quality.samples), "{:?}", e.quality);
        prop_assert!(e.quality.span <= 0.2 + 1e-9, "{:?}", e.quality);
        // "Perpendicular" is to the velocity at the window's mean time.
        let u = spin_state_at(&truth, &ball, &w, 54.0 / 360.0).1.normalize();
        let perp = |x: Vector3<f64>| x - u * x.dot(&u);
        let w_true = perp(ball_model::decayed_spin(&BallParams::default(), &w, e.state.t));
        let err = (perp(e.spin) - w_true).norm();
        prop_assert!(e.spin_sigma < 30.0, "sigma {}", e.spin_sigma);
        prop_assert!(err < 3.0 * e.spin_sigma * std::f64::consts::SQRT_2 + 10.0,
            "error {err} rad/s, sigma {}", e.spin_sigma);
        prop_assert!(err < 0.25 * w_true.norm() + 15.0 + 2.0 * e.spin_sigma,
            "error {err} of |w_perp| {}", w_true.norm());
    }
}

/// Position and velocity of the spinning ball at `t` (fine spin-model flight).
fn spin_state_at(
    truth: &Predictor,
    ball: &BallState,
    w: &Vector3<f64>,
    t: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let params = truth.params();
    let mut s = *ball;
    let mut spin = *w;
    let dt: f64 = 0.0005;
    while s.t < t - 1e-12 {
        let h = dt.min(t - s.t);
        let (next, next_w) = truth.settings().integrator.step_spin(params, &s, &spin, h);
        s = next;
        spin = next_w;
    }
    (s.p, s.v)
}

#[test]
fn ignoring_spin_misses_by_centimetres() {
    let ball = BallState::new(0.0, [1.4, 0.1, 0.35], [-6.0, -0.2, 1.2]);
    let w = Vector3::new(0.0, -250.0, 60.0); // topspin and some sidespin
    let spin = spin_predictor(0.025)
        .predict_to_plane_spin(&ball, &w, -1.37)
        .unwrap();
    let plain = spin_predictor(0.025)
        .predict_to_plane_spin(&ball, &Vector3::zeros(), -1.37)
        .unwrap();
    assert!(
        spin.reached_plane() && plain.reached_plane(),
        "{:?} {:?}",
        spin.stop,
        plain.stop
    );
    let miss = (spin.state.p - plain.state.p).norm();
    assert!(miss > 0.05, "only {miss} m apart");
    // Topspin dips the ball: it bounces earlier than the spinless ball.
    assert!(spin.bounces.as_slice()[0].t < plain.bounces.as_slice()[0].t);
}

/// Samples of a spinning ball flown by the spin model from `start` (one every
/// `dx` of travel, 1 mm noise) until it reaches `x_end`, through its bounces.
fn spinning_flight(
    truth: &Predictor,
    start: &BallState,
    w: &Vector3<f64>,
    dx: f64,
    x_end: f64,
    rng: &mut StdRng,
) -> Vec<ball_model::Sample> {
    spinning_flight_with_spin(truth, start, w, dx, x_end, 0.001, rng)
        .into_iter()
        .map(|(s, _)| s)
        .collect()
}

/// [`spinning_flight`] with `noise` (1σ, m) and the ball's true spin at each sample.
fn spinning_flight_with_spin(
    truth: &Predictor,
    start: &BallState,
    w: &Vector3<f64>,
    dx: f64,
    x_end: f64,
    noise: f64,
    rng: &mut StdRng,
) -> Vec<(ball_model::Sample, Vector3<f64>)> {
    let noise = Normal::new(0.0, noise).unwrap();
    let mut out = Vec::new();
    let mut x = start.p.x - dx;
    while x > x_end {
        let at = truth.predict_to_plane_spin(start, w, x).unwrap();
        assert!(at.reached_plane(), "{:?}", at.stop);
        let p = at.state.p.map(|c| c + noise.sample(rng));
        out.push((ball_model::Sample::new(at.state.t, p.into()), at.spin));
        x -= dx;
    }
    out
}

#[test]
fn the_parallel_prior_adds_gain_times_sidespin_along_the_flight() {
    let truth = spin_predictor(0.002);
    let ball = BallState::new(0.0, [1.4, 0.1, 0.3], [-6.0, 0.3, 0.8]);
    let w = Vector3::new(20.0, 150.0, 90.0);
    let mut rng = StdRng::seed_from_u64(3);
    let samples = spinning_flight(&truth, &ball, &w, 0.016, 0.2, &mut rng);
    let gain = -0.6;
    let with_gain = BallParams {
        spin_parallel_gain: gain,
        ..Default::default()
    };
    let mut plain = Estimator::new(
        EstimatorSettings::spin(),
        BallParams::default(),
        Table::default(),
    )
    .unwrap();
    let mut prior = Estimator::new(EstimatorSettings::spin(), with_gain, Table::default()).unwrap();
    let mut compared = 0;
    for s in &samples {
        let (a, b) = (plain.push(s.t, s.p.into()), prior.push(s.t, s.p.into()));
        let (Some(a), Some(b)) = (a.estimate, b.estimate) else {
            continue;
        };
        // The same flight estimate; the gain adds ω∥ = gain · ω⊥_z along the
        // flight, perpendicular to the ω⊥ seen.
        assert_eq!(a.state, b.state);
        let added = b.spin - a.spin;
        assert!((added.norm() - (gain * a.spin.z).abs()).abs() < 1e-9);
        assert!(added.dot(&a.spin).abs() < 1e-6 * a.spin.norm_squared().max(1.0));
        compared += 1;
    }
    assert!(compared > 20, "{compared}");
}

/// Mean error of the estimator's spin over the post-bounce fits (after the
/// hand-over) of 10 flights with `noise` (1σ, m, which `settings` are told)
/// of a ball with topspin and sidespin through the bounce the estimator assumes.
fn post_bounce_spin_error(noise: f64, settings: EstimatorSettings) -> f64 {
    let truth = spin_predictor(0.002);
    let settings = EstimatorSettings {
        noise_sigma: noise,
        ..settings
    };
    let ball = BallState::new(0.0, [1.4, 0.1, 0.35], [-6.0, -0.2, 1.2]);
    let w = Vector3::new(0.0, -150.0, 40.0);
    let (mut sum, mut n) = (0.0, 0);
    for seed in 0..10 {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut est = Estimator::new(settings, BallParams::default(), Table::default()).unwrap();
        let flight = spinning_flight_with_spin(&truth, &ball, &w, 0.016, -1.5, noise, &mut rng);
        for (s, w_true) in flight {
            let Some(e) = est.push(s.t, s.p.into()).estimate else {
                continue;
            };
            let fitted = e.quality.source == ball_model::EstimateSource::Fit;
            if e.is_usable() && fitted && est.stats().bounces == 1 {
                sum += (e.spin - w_true).norm();
                n += 1;
            }
        }
    }
    assert!(n > 100, "{n} post-bounce estimates");
    sum / n as f64
}

#[test]
fn the_prior_mixture_holds_post_bounce_fits_to_a_right_bounce_and_waits_for_one() {
    let mixture = EstimatorSettings::spin();
    let wide_only = EstimatorSettings {
        accel_prior_narrow_sigma: None,
        ..mixture
    };
    // The bounce the estimator assumes, 2 mm noise: the carried spin is right,
    // and the mixture holds the noisy post-bounce fits to it. (That a clear
    // residual lets go of the narrow prior is `fit.rs`'s unit test.)
    let mixed = post_bounce_spin_error(0.002, mixture);
    let wide = post_bounce_spin_error(0.002, wide_only);
    eprintln!("right bounce: mean spin error {mixed:.1} rad/s (mixture), {wide:.1} (wide prior)");
    assert!(mixed < 0.7 * wide, "right bounce: {mixed:.1} vs {wide:.1}");
    // Before the first bounce there is no prediction to hold to: the same
    // estimates as the wide prior alone.
    let truth = spin_predictor(0.002);
    let ball = BallState::new(0.0, [1.4, 0.1, 0.35], [-6.0, -0.2, 1.2]);
    let w = Vector3::new(0.0, -150.0, 40.0);
    let mut rng = StdRng::seed_from_u64(7);
    let params = BallParams::default();
    let mut a = Estimator::new(mixture, params, Table::default()).unwrap();
    let mut b = Estimator::new(wide_only, params, Table::default()).unwrap();
    let mut compared = 0;
    for s in spinning_flight(&truth, &ball, &w, 0.016, -1.5, &mut rng) {
        let (ea, eb) = (a.push(s.t, s.p.into()), b.push(s.t, s.p.into()));
        if a.stats().bounces > 0 {
            break;
        }
        assert_eq!(ea.estimate, eb.estimate);
        compared += 1;
    }
    assert!(compared > 50, "{compared} samples before the bounce");
}

/// The spin identification of 40 synthetic shots (friction `mu`) whose spin
/// is perpendicular to the start velocity plus `gain` times its sidespin
/// along it.
fn fit_synthetic_shots(mu: f64, gain: f64) -> SpinReport {
    let truth_params = BallParams {
        table_friction: mu,
        ..Default::default()
    };
    let truth = Predictor::new(
        truth_params,
        Table::default(),
        PredictorSettings {
            dt: 0.002,
            ..PredictorSettings::spin()
        },
    )
    .unwrap();
    let mut rng = StdRng::seed_from_u64(11);
    let mut trajectories = Vec::new();
    while trajectories.len() < 40 {
        let start = BallState::new(
            0.0,
            [
                1.4,
                rng.random_range(-0.3..0.3),
                rng.random_range(0.2..0.35),
            ],
            [
                rng.random_range(-7.0..-5.0),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.0..1.0),
            ],
        );
        let sign = |r: &mut StdRng| if r.random_bool(0.5) { 1.0 } else { -1.0 };
        let raw = Vector3::new(
            0.0,
            sign(&mut rng) * rng.random_range(80.0..300.0),
            sign(&mut rng) * rng.random_range(40.0..150.0),
        );
        // Spin perpendicular to the flight, plus the set-up's parallel part.
        let u = start.v.normalize();
        let perpendicular = raw - u * raw.dot(&u);
        let w = perpendicular + u * (gain * perpendicular.z);
        let end = truth.predict_to_plane_spin(&start, &w, -1.3).unwrap();
        let bounces = end.bounces.as_slice();
        if !(end.reached_plane() && bounces.len() == 1 && bounces[0].p.x < -0.2) {
            continue;
        }
        trajectories.push(ball_model::Trajectory {
            name: format!("shot {}", trajectories.len()),
            samples: spinning_flight(&truth, &start, &w, 0.016, -1.3, &mut rng),
            spin: None,
            table: None,
        });
    }
    identify_spin(&trajectories, &IdentifySettings::default()).unwrap()
}

#[test]
fn the_bounce_fit_recovers_friction_and_the_parallel_gain() {
    let mu = 0.3;
    let none = fit_synthetic_shots(mu, 0.0);
    let some = fit_synthetic_shots(mu, -0.6);
    println!("{none:?}\n{some:?}");
    for report in [&none, &some] {
        assert_eq!(report.bounces, 40);
        assert!(
            report.bounce_rows >= 300,
            "{} bounce rows",
            report.bounce_rows
        );
        assert!((report.table_friction - mu).abs() <= 0.03, "{report:?}");
        assert_eq!(
            report.magnus_k,
            BallParams::default().magnus_k,
            "no labels: kept"
        );
    }
    // The truth's ω∥ is set against the start velocity, the estimator's
    // against the velocity of each estimate, which gravity has turned down
    // by then: a spin perpendicular to the start already shows some ω∥ ∝ ω_z,
    // so the gain is compared between the two sets.
    let recovered = some.spin_parallel_gain - none.spin_parallel_gain;
    assert!((recovered + 0.6).abs() <= 0.2, "{recovered}");
    assert!(some.bounce_median_error < 0.85 * some.bounce_median_error_no_parallel);
}
