//! Identification on synthetic recordings with known parameters.
//!
//! Expectation: 40 model shots seen at 360 Hz with 0.5 mm noise give back
//! `drag_k` within 0.01 1/m and both restitutions within 0.03; a bound that
//! excludes the true value is active at the solution.

use ball_model::identify::{identify, IdentifySettings};
use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::BallParams;

fn truth() -> BallParams {
    BallParams {
        drag_k: 0.13,
        restitution_h: 0.7,
        restitution_v: 0.88,
        ..Default::default()
    }
}

fn data() -> Vec<ball_model::Trajectory> {
    let settings = SyntheticSettings {
        shots: 40,
        noise: 0.0005,
        dropout: 0.0,
        ghost: 0.0,
        seed: 11,
        ..Default::default()
    };
    shots(&truth(), &settings).unwrap()
}

/// `drag_k` within 0.01 1/m of the truth, both restitutions within 0.03.
fn assert_near_truth(p: &BallParams) {
    let t = truth();
    assert!((p.drag_k - t.drag_k).abs() < 0.01, "drag_k {}", p.drag_k);
    let near = |a: f64, b: f64| (a - b).abs() < 0.03;
    assert!(
        near(p.restitution_h, t.restitution_h),
        "Ch {}",
        p.restitution_h
    );
    assert!(
        near(p.restitution_v, t.restitution_v),
        "Cv {}",
        p.restitution_v
    );
}

#[test]
fn recovers_known_parameters() {
    let report = identify(&data(), &IdentifySettings::default()).unwrap();
    assert_near_truth(&report.params);
    assert_eq!(report.bounces_used, 40);
    assert_eq!(report.at_bound, [false; 3]);
    // A 15-sample quadratic over 39 ms with 0.5 mm noise has σ(a) ≈ 2.3 m/s².
    assert!(
        report.drag.rms < 3.0,
        "flight residual {} m/s^2",
        report.drag.rms
    );
}

#[test]
fn bounds_bind_when_the_data_lie_outside() {
    let settings = IdentifySettings {
        bounds: [[0.0, 0.08], [0.3, 1.2], [0.3, 1.0]],
        ..Default::default()
    };
    let report = identify(&data(), &settings).unwrap();
    assert!(
        (report.params.drag_k - 0.08).abs() < 1e-6,
        "{}",
        report.params.drag_k
    );
    assert!(report.at_bound[0]);
}

#[test]
fn too_little_data_is_a_clear_error() {
    let mut few = data();
    few.truncate(1);
    few[0].samples.truncate(10);
    let err = identify(&few, &IdentifySettings::default()).unwrap_err();
    assert!(err.to_string().contains("not enough data"), "{err}");
}

/// The prediction-error fit (`hitter ball fit --objective prediction`) on
/// the same kind of recordings at a lab's noise (2 mm, 240 Hz, dropouts and
/// ghost markers) recovers the known parameters at least as well as the
/// regression, from the shipped defaults, on three seeds.
#[test]
fn the_prediction_fit_recovers_known_parameters_at_least_as_well_as_the_regression() {
    use ball_model::identify_prediction::{identify_for_prediction, FitKey, PredictionFitSettings};
    use ball_model::{EstimatorSettings, PredictorSettings};
    let t = truth();
    let keys = [FitKey::DragK, FitKey::RestitutionH, FitKey::RestitutionV];
    // Each key's error over a tolerance of the size the regression test
    // above allows, summed: one figure per method.
    let score = |p: &BallParams| {
        (p.drag_k - t.drag_k).abs() / 0.01
            + (p.restitution_h - t.restitution_h).abs() / 0.03
            + (p.restitution_v - t.restitution_v).abs() / 0.03
    };
    for seed in [3, 5, 8] {
        let trajs = shots(
            &t,
            &SyntheticSettings {
                shots: 40,
                rate_hz: 240.0,
                noise: 0.002,
                seed,
                ..Default::default()
            },
        )
        .unwrap();
        let regression = identify(&trajs, &IdentifySettings::default())
            .unwrap()
            .params;
        let prediction = identify_for_prediction(
            &trajs,
            &[BallParams::default()],
            &keys,
            &PredictorSettings::default(),
            &EstimatorSettings::default(),
            &PredictionFitSettings::default(),
        )
        .unwrap();
        let p = prediction.params;
        eprintln!(
            "seed {seed}: regression k {:.4} Ch {:.4} Cv {:.4} (score {:.2}); prediction k {:.4} Ch {:.4} Cv {:.4} (score {:.2}); {}",
            regression.drag_k, regression.restitution_h, regression.restitution_v, score(&regression),
            p.drag_k, p.restitution_h, p.restitution_v, score(&p), prediction
        );
        assert!(score(&p) <= score(&regression), "seed {seed}");
        assert_near_truth(&p);
        assert!(prediction
            .keys
            .iter()
            .all(|k| k.sigma.is_finite() && !k.at_bound));
        assert!(prediction.loss < prediction.start_loss);
    }
}
