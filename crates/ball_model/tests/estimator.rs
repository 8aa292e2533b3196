//! The estimator on synthetic mocap with known truth: recovery of p and v,
//! bounce handling, and each kind of bad input.

use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::{
    BallParams, BallState, EstimateSource, Estimator, EstimatorSettings, Predictor,
    PredictorSettings, SampleEvent, Table,
};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const RATE: f64 = 360.0;

fn truth(start: &BallState, t: f64) -> BallState {
    let fine = Predictor::new(
        BallParams::default(),
        Table::default(),
        PredictorSettings {
            dt: 0.0002,
            ..Default::default()
        },
    )
    .unwrap();
    fine.predict_until(start, t).unwrap().state
}

fn estimator() -> Estimator {
    Estimator::with_params(BallParams::default()).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// 31 samples at 360 Hz with 1 mm noise (σ per axis): the estimate at the
    /// latest sample is within 3 mm and 0.15 m/s of the truth (≈3σ of the fit's
    /// own uncertainty at the window's end).
    #[test]
    fn recovers_position_and_velocity_of_a_noisy_parabola(
        x in 0.5f64..1.3, y in -0.4f64..0.4, z in 0.25f64..0.45,
        vx in -7.0f64..-3.0, vy in -1.0f64..1.0, vz in 0.5f64..2.0, seed in 0u64..1000,
        prior in prop::bool::ANY,
    ) {
        let start = BallState::new(0.0, [x, y, z], [vx, vy, vz]);
        let settings = EstimatorSettings {
            accel_prior_sigma: if prior { Some(4.0) } else { None },
            ..Default::default()
        };
        let mut est = Estimator::new(settings, BallParams::default(), Table::default()).unwrap();
        let mut rng = StdRng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.001).unwrap();
        let mut last = None;
        for i in 0..31 {
            let t = i as f64 / RATE;
            let s = truth(&start, t);
            let p = [s.p.x + noise.sample(&mut rng), s.p.y + noise.sample(&mut rng), s.p.z + noise.sample(&mut rng)];
            let u = est.push(t, p);
            prop_assert_eq!(u.event, SampleEvent::Accepted);
            last = u.estimate.map(|e| (e, s));
        }
        let (e, s) = last.unwrap();
        prop_assert!(e.is_usable());
        prop_assert_eq!(e.quality.samples, 31);
        prop_assert!((e.state.p - s.p).norm() < 0.003, "p error {}", (e.state.p - s.p).norm());
        prop_assert!((e.state.v - s.v).norm() < 0.15, "v error {}", (e.state.v - s.v).norm());
        prop_assert!(e.quality.rms_residual < 0.002);
    }
}

/// A shot that bounces at about t = 0.13 s on our half.
fn bouncing_shot() -> (BallState, Vec<(f64, [f64; 3])>, f64) {
    let start = BallState::new(0.0, [0.3, 0.1, 0.25], [-5.0, 0.2, -0.5]);
    let fine = Predictor::with_params(BallParams::default()).unwrap();
    let hit = fine.predict_to_plane(&start, -1.37).unwrap();
    let t_bounce = hit.bounces.as_slice()[0].t;
    let mut rng = StdRng::seed_from_u64(3);
    let noise = Normal::new(0.0, 0.001).unwrap();
    let samples = (0..((hit.state.t * RATE) as usize))
        .map(|i| {
            let t = i as f64 / RATE;
            let s = truth(&start, t);
            (
                t,
                [
                    s.p.x + noise.sample(&mut rng),
                    s.p.y + noise.sample(&mut rng),
                    s.p.z + noise.sample(&mut rng),
                ],
            )
        })
        .collect();
    (start, samples, t_bounce)
}

#[test]
fn a_bounce_clears_the_buffer_and_holds_the_pre_bounce_estimate() {
    let (start, samples, t_bounce) = bouncing_shot();
    let mut est = estimator();
    let mut bounce_at = None;
    let mut held_seen = 0;
    for (i, (t, p)) in samples.iter().enumerate() {
        let u = est.push(*t, *p);
        if u.event == SampleEvent::Bounce {
            assert!(bounce_at.is_none(), "second bounce at sample {i}");
            bounce_at = Some(i);
        }
        let Some(e) = u.estimate else {
            assert!(i < 6, "no estimate at sample {i}");
            continue;
        };
        assert!(e.state.is_finite());
        if let Some(b) = bounce_at {
            let since = i - b + 1;
            if e.quality.source == EstimateSource::HeldBeforeBounce {
                held_seen += 1;
                assert!(
                    e.state.t < t_bounce,
                    "held estimate is from after the bounce"
                );
                assert!(e.state.v.z < 0.0);
            } else {
                // The new fit holds only post-bounce samples.
                assert!(
                    e.quality.samples as usize <= since + 1,
                    "{} samples {since} after",
                    e.quality.samples
                );
                if e.state.t < t_bounce + 0.1 {
                    assert!(e.state.v.z > 0.0, "post-bounce fit must rise");
                }
                let s = truth(&start, e.state.t);
                assert!(
                    (e.state.v - s.v).norm() < 0.5,
                    "post-bounce v error {}",
                    (e.state.v - s.v).norm()
                );
            }
        }
    }
    let b = bounce_at.expect("bounce not detected");
    let t_detect = samples[b].0;
    assert!(
        t_detect > t_bounce && t_detect < t_bounce + 3.0 / RATE,
        "detected at {t_detect}, bounce {t_bounce}"
    );
    assert!(held_seen >= 5, "held estimate used on {held_seen} frames");
    assert_eq!(est.stats().bounces, 1);
}

fn flight_samples(n: usize) -> Vec<(f64, [f64; 3])> {
    let start = BallState::new(0.0, [1.0, 0.0, 0.3], [-5.0, 0.0, 1.5]);
    (0..n)
        .map(|i| {
            let t = i as f64 / RATE;
            (t, truth(&start, t).p.into())
        })
        .collect()
}

#[test]
fn invalid_duplicate_and_out_of_order_samples_are_ignored() {
    let samples = flight_samples(20);
    let mut est = estimator();
    for (t, p) in &samples[..15] {
        est.push(*t, *p);
    }
    let before = est.estimate().unwrap();
    let (t15, p15) = samples[15];
    assert_eq!(est.push(f64::NAN, p15).event, SampleEvent::Invalid);
    assert_eq!(
        est.push(t15, [f64::NAN, 0.0, 0.0]).event,
        SampleEvent::Invalid
    );
    assert_eq!(
        est.push(t15, [f64::INFINITY, 0.0, 0.0]).event,
        SampleEvent::Invalid
    );
    let (t14, p14) = samples[14];
    assert_eq!(est.push(t14, p14).event, SampleEvent::Duplicate);
    assert_eq!(
        est.push(samples[10].0, samples[10].1).event,
        SampleEvent::OutOfOrder
    );
    assert_eq!(
        est.estimate().unwrap(),
        before,
        "ignored samples changed the estimate"
    );
    assert_eq!(est.push(t15, p15).event, SampleEvent::Accepted);
    let s = est.stats();
    assert_eq!((s.invalid, s.duplicate, s.out_of_order), (3, 1, 1));
}

#[test]
fn a_ghost_marker_is_set_aside_without_touching_the_fit() {
    let samples = flight_samples(40);
    let mut clean = estimator();
    let mut ghosted = estimator();
    for (i, (t, p)) in samples.iter().enumerate() {
        let a = clean.push(*t, *p);
        let mut q = *p;
        if i == 20 {
            q[1] += 0.3;
            let u = ghosted.push(*t, q);
            assert_eq!(u.event, SampleEvent::Outlier);
            continue;
        }
        let b = ghosted.push(*t, q);
        if i > 20 {
            let (ea, eb) = (a.estimate.unwrap(), b.estimate.unwrap());
            // The ghost frame itself is missing from one window: small difference only.
            assert!((ea.state.p - eb.state.p).norm() < 1e-4);
        }
    }
}

#[test]
fn a_run_of_outliers_restarts_the_fit_on_the_new_motion() {
    // A ball hit back: after 20 samples the velocity flips.
    let mut est = estimator();
    let first = flight_samples(20);
    for (t, p) in &first {
        est.push(*t, *p);
    }
    let (t0, p0) = *first.last().unwrap();
    let back = BallState::new(t0, p0, [6.0, 0.0, 1.0]);
    let mut events = vec![];
    for i in 1..15 {
        let t = t0 + i as f64 / RATE;
        events.push(est.push(t, truth(&back, t).p.into()).event);
    }
    assert!(events.contains(&SampleEvent::OutlierReset), "{events:?}");
    let e = est.estimate().unwrap();
    assert!(
        e.state.v.x > 5.0,
        "fit did not follow the hit: {:?}",
        e.state.v
    );
}

#[test]
fn a_long_gap_restarts_the_fit() {
    let samples = flight_samples(60);
    let mut est = estimator();
    for (t, p) in &samples[..20] {
        est.push(*t, *p);
    }
    let (t, p) = samples[59];
    assert_eq!(est.push(t, p).event, SampleEvent::GapReset);
    assert!(
        est.estimate().is_none(),
        "one sample cannot give an estimate"
    );
}

fn still_or_rolling(v: [f64; 3], z: f64) -> Estimator {
    let mut est = estimator();
    let mut rng = StdRng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.001).unwrap();
    for i in 0..200 {
        let t = i as f64 / RATE;
        let p = [0.1 + v[0] * t, 0.1 + v[1] * t, z];
        let u = est.push(t, p.map(|x| x + noise.sample(&mut rng)));
        if let Some(e) = u.estimate {
            assert!(e.state.is_finite());
            assert!(
                !e.quality.in_flight,
                "flagged in flight at sample {i}: {e:?}"
            );
        }
    }
    est
}

#[test]
fn a_held_ball_is_not_in_flight() {
    still_or_rolling([0.0, 0.0, 0.0], 0.5);
}

#[test]
fn a_ball_rolling_on_the_table_is_not_in_flight() {
    let est = still_or_rolling([-1.5, 0.2, 0.0], 0.02);
    assert!(
        est.stats().bounces <= 2,
        "rolling ball gave {} bounces",
        est.stats().bounces
    );
}

#[test]
fn a_ball_on_the_floor_is_not_in_flight() {
    still_or_rolling([1.0, 0.0, 0.0], -0.74);
}

/// With `window_span` the window is the last span of flight (at most
/// `window` samples); without it, the last `window` samples.
#[test]
fn the_window_spans_a_time_or_a_count() {
    let samples = flight_samples(200);
    let last_fit = |settings: EstimatorSettings| {
        let mut est = Estimator::new(settings, BallParams::default(), Table::default()).unwrap();
        let mut last = None;
        for (t, p) in &samples {
            last = est.push(*t, *p).estimate.or(last);
        }
        last.unwrap().quality
    };
    let count = last_fit(EstimatorSettings::default());
    assert_eq!(count.samples, 31);
    let span = 0.1;
    let timed = last_fit(EstimatorSettings {
        window: 100,
        window_span: Some(span),
        ..Default::default()
    });
    let expected = (span * RATE).floor() as u32 + 1;
    assert!(
        (expected - 1..=expected).contains(&timed.samples) && timed.span <= span,
        "{timed:?} (rate {RATE} Hz)"
    );
    // The capacity still bounds it.
    let capped = last_fit(EstimatorSettings {
        window: 20,
        min_samples: 6,
        window_span: Some(span),
        ..Default::default()
    });
    assert_eq!(capped.samples, 20);
}

#[test]
fn bad_settings_are_rejected() {
    let bad = [
        EstimatorSettings {
            window: 2,
            ..Default::default()
        },
        EstimatorSettings {
            min_samples: 40,
            ..Default::default()
        },
        EstimatorSettings {
            max_gap: f64::NAN,
            ..Default::default()
        },
        EstimatorSettings {
            outlier_run: 0,
            ..Default::default()
        },
        EstimatorSettings {
            accel_prior_sigma: Some(-1.0),
            ..Default::default()
        },
        EstimatorSettings {
            window_span: Some(0.0),
            ..Default::default()
        },
        EstimatorSettings {
            window_span: Some(f64::INFINITY),
            ..Default::default()
        },
    ];
    for s in bad {
        assert!(
            Estimator::new(s, BallParams::default(), Table::default()).is_err(),
            "{s:?}"
        );
    }
}

/// Issue 23: one forward timestamp glitch (a sample 1 s late) made every
/// later sample "out of order" until the stream's clock caught up, which
/// blinded the predictor for the rest of the file (256 -> 43 valid rows).
/// A run of samples behind the glitch restarts the fit; one reordered sample
/// is still ignored.
#[test]
fn issue_23_a_forward_time_glitch_is_recovered_from() {
    let params = BallParams::default();
    let predictor = ball_model::Predictor::with_params(params).unwrap();
    let start = BallState::new(0.0, [1.2, 0.1, 0.3], [-5.5, -0.2, 1.0]);
    let mut est = Estimator::with_params(params).unwrap();
    let (mut usable_after_glitch, mut resets) = (0, 0);
    for k in 0..250u64 {
        let t = k as f64 / 360.0;
        let p = predictor.predict_until(&start, t).unwrap().state.p;
        // Sample 40 is stamped a second late; sample 100 arrives reordered.
        let stamped = match k {
            40 => t + 1.0,
            100 => t - 2.5 / 360.0,
            _ => t,
        };
        let u = est.push(stamped, p.into());
        resets += (u.event == SampleEvent::TimeJumpReset) as usize;
        if k == 100 {
            assert_eq!(
                u.event,
                SampleEvent::OutOfOrder,
                "one reordered sample is ignored"
            );
        }
        if k > 60 && u.estimate.is_some_and(|e| e.is_usable()) {
            usable_after_glitch += 1;
        }
    }
    assert_eq!(resets, 1);
    assert_eq!(est.stats().time_jump_resets, 1);
    assert!(
        usable_after_glitch > 150,
        "{usable_after_glitch} usable estimates after the glitch"
    );
}

/// Per synthetic shot (40, seeded; bounces as `truth` has them, mocap noise
/// `noise` 1σ, no dropouts or ghosts) of an estimator with `settings` and the
/// default parameters: the samples of the post-bounce fit when it first
/// replaces the held pre-bounce estimate after the (last) bounce. Checks
/// that it never switches back.
fn post_bounce_hand_overs(truth: BallParams, noise: f64, settings: EstimatorSettings) -> Vec<u32> {
    let synthetic = SyntheticSettings {
        noise,
        dropout: 0.0,
        ghost: 0.0,
        seed: 11,
        ..Default::default()
    };
    let flights = shots(&truth, &synthetic).unwrap();
    flights
        .iter()
        .map(|flight| {
            let mut est =
                Estimator::new(settings, BallParams::default(), Table::default()).unwrap();
            let mut handed_over = None;
            for s in &flight.samples {
                let u = est.push(s.t, s.p.into());
                if u.event == SampleEvent::Bounce {
                    // A noisy 3-sample fit can see a second bounce: count from it.
                    handed_over = None;
                }
                let Some(e) = u.estimate.filter(|_| est.stats().bounces > 0) else {
                    continue;
                };
                match (e.quality.source, handed_over) {
                    (EstimateSource::Fit, None) => handed_over = Some(e.quality.samples),
                    (EstimateSource::HeldBeforeBounce, Some(n)) => {
                        panic!("{}: back to the held estimate after {n}", flight.name)
                    }
                    _ => {}
                }
            }
            handed_over.unwrap_or_else(|| panic!("{}: no post-bounce fit", flight.name))
        })
        .collect()
}

/// How many of `hand_overs` are at most `n` samples.
fn by(hand_overs: &[u32], n: u32) -> usize {
    hand_overs.iter().filter(|&&k| k <= n).count()
}

/// A bounce the model predicts exactly, mocap noise at `noise_sigma` (and at
/// the simulator's 1 mm): the post-bounce samples never reject the held
/// estimate's carried flight, and it is kept until `post_bounce_samples`.
#[test]
fn a_bounce_the_model_predicts_keeps_the_held_estimate_until_post_bounce_samples() {
    let settings = EstimatorSettings::default();
    let full = settings.post_bounce_samples as u32;
    for noise in [settings.noise_sigma, 0.001] {
        let hand_overs = post_bounce_hand_overs(BallParams::default(), noise, settings);
        eprintln!("noise {noise}: hand-overs {hand_overs:?}");
        assert!(hand_overs.iter().all(|&n| n >= full - 1 && n <= full + 1));
        // The statistic's false alarms are about 1 % of the bounces.
        assert!(
            by(&hand_overs, full - 1) <= 1,
            "noise {noise}: {} of 40 early",
            by(&hand_overs, full - 1)
        );
    }
}

/// A bounce the model gets wrong (the true horizontal restitution 0.1 above
/// or below the model's), noise at `noise_sigma`: the fresh fit takes over at
/// `min_samples` or soon after, where the fixed count waits for
/// `post_bounce_samples`; at 1 mm noise nearly always at `min_samples`.
#[test]
fn a_bounce_the_model_gets_wrong_hands_over_to_the_fresh_fit_early() {
    let settings = EstimatorSettings::default();
    let (min, full) = (
        settings.min_samples as u32,
        settings.post_bounce_samples as u32,
    );
    let fixed = EstimatorSettings {
        carried_rejection_chi2: None,
        ..settings
    };
    let model = BallParams::default();
    for dh in [0.1, -0.1] {
        let truth = BallParams {
            restitution_h: model.restitution_h + dh,
            ..model
        };
        let noisy = post_bounce_hand_overs(truth, settings.noise_sigma, settings);
        let mean = noisy.iter().sum::<u32>() as f64 / noisy.len() as f64;
        eprintln!("Ch {dh:+}, 2 mm: hand-overs {noisy:?}, mean {mean:.2}");
        assert!(noisy.iter().all(|&n| n >= min));
        assert!(mean < 0.5 * (min + full) as f64, "mean hand-over {mean:.2}");
        assert!(
            by(&noisy, min + 1) >= 20,
            "{} of 40 by {}",
            by(&noisy, min + 1),
            min + 1
        );
        let clean = post_bounce_hand_overs(truth, 0.001, settings);
        eprintln!("Ch {dh:+}, 1 mm: hand-overs {clean:?}");
        assert!(by(&clean, min) >= 38, "{} of 40 at {min}", by(&clean, min));
        // Without the evidence rule: the fixed count.
        let waited = post_bounce_hand_overs(truth, settings.noise_sigma, fixed);
        assert!(waited.iter().all(|&n| n >= full - 1), "{waited:?}");
    }
    // HITTER's baseline holds nothing: its fit from its own `min_samples` (8).
    let baseline = EstimatorSettings::hitter_baseline();
    let truth = BallParams {
        restitution_h: model.restitution_h + 0.1,
        ..model
    };
    let plain = post_bounce_hand_overs(truth, settings.noise_sigma, baseline);
    assert!(
        plain.iter().all(|&n| n as usize == baseline.min_samples),
        "{plain:?}"
    );
}
