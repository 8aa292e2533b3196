//! Every recording in `../shared/data/ball`.
//!
//! Expectations (figures measured here are in docs/figures.md):
//! - every file reads, converts to the table frame with the ball flying toward
//!   -x, and bounces at ball-centre height ≈ radius (±1 cm);
//! - the estimator never emits NaN, on any sample of any file;
//! - prediction accuracy 0.3 s before the crossing (plane 3 cm short of the last
//!   sample, never beyond -1.37, ±25 ms bins): on TT3D human play the issue's
//!   target, median ≤ 3.5 cm and ≤ 15 ms with ≥ 85% coverage; on the other sets
//!   regression bounds a little above today's figures;
//! - identification gives parameters inside the physical range on every set;
//! - the spin model beats the no-spin model on SpinDOE's spinning balls and is
//!   no worse on TT3D human play; its identification is physical;
//! - five-fold cross-validated, the spin model's fitted parameters are no worse
//!   than HITTER's plain method at any horizon on every set (issue 22).

use ball_model::evaluation::{evaluate_set, spin_accuracy, PlaneRule};
use ball_model::identify::{detect_bounces, identify, IdentifySettings};
use ball_model::identify_spin::identify_spin;
use ball_model::{BallParams, Estimator, EstimatorSettings, Predictor, PredictorSettings, Table};
use hitter_tests::{load, shared_dir, DATA_SETS};

#[test]
fn every_file_reads_into_the_table_frame() {
    let Some(shared) = shared_dir() else { return };
    let table = Table::default();
    for set in &DATA_SETS {
        let trajs = load(&shared, set);
        assert!(
            trajs.len() >= set.min_trajectories,
            "{}: {} trajectories",
            set.name,
            trajs.len()
        );
        let mut bounce_z = vec![];
        for t in &trajs {
            let clean = t.clean_samples();
            assert!(
                clean.len() >= 10,
                "{}: {} has {} samples",
                set.name,
                t.name,
                clean.len()
            );
            assert!(
                clean.last().unwrap().p.x < clean[0].p.x,
                "{} does not fly toward -x",
                t.name
            );
            bounce_z.extend(
                detect_bounces(&clean, &table, 0.02)
                    .iter()
                    .map(|&i| clean[i].p.z),
            );
        }
        bounce_z.sort_by(f64::total_cmp);
        let median = bounce_z[bounce_z.len() / 2];
        println!(
            "{}: {} trajectories, {} bounces, median bounce z {:.4} m",
            set.name,
            trajs.len(),
            bounce_z.len(),
            median
        );
        assert!(
            (median - 0.02).abs() < 0.01,
            "{}: bounce height {median}",
            set.name
        );
    }
}

#[test]
fn the_estimator_never_emits_nan() {
    let Some(shared) = shared_dir() else { return };
    for set in &DATA_SETS {
        for t in load(&shared, set) {
            let mut est = Estimator::with_params(BallParams::default()).unwrap();
            for s in &t.samples {
                if let Some(e) = est.push(s.t, s.p.into()).estimate {
                    assert!(
                        e.state.is_finite() && e.accel.iter().all(|a| a.is_finite()),
                        "{}: NaN at t={}",
                        t.name,
                        s.t
                    );
                    assert!(
                        e.quality.rms_residual.is_finite() && e.quality.accel_error.is_finite()
                    );
                }
            }
        }
    }
}

/// (data set, max median position error m, max median time error s, min coverage) at 0.3 s.
const ACCURACY: [(&str, f64, f64, f64); 4] = [
    ("tt3d", 0.035, 0.015, 0.85),
    // Scored on its own table, without a net (the reader knows): the
    // frames a net wrongly ended are the hard ones (9.2 cm, 88 %; on a
    // netted table 7.0 cm, 76 %).
    ("spindoe", 0.095, 0.025, 0.85),
    ("mpi", 0.030, 0.020, 0.90),
    ("vicon", 0.030, 0.015, 0.65),
];

#[test]
fn prediction_accuracy_on_every_data_set() {
    let Some(shared) = shared_dir() else { return };
    let predictor = Predictor::with_params(BallParams::default()).unwrap();
    for (set, (name, max_pos, max_time, min_cov)) in DATA_SETS.iter().zip(ACCURACY) {
        assert_eq!(set.name, name);
        let trajs = load(&shared, set);
        let (_, summary) = evaluate_set(
            &trajs,
            &predictor,
            &EstimatorSettings::default(),
            PlaneRule::default(),
        )
        .unwrap();
        let b = summary.bin(0.3).unwrap();
        println!(
            "{name}: 0.3 s before crossing: median {:.2} cm, {:.1} ms ({} of {} frames valid); coverage {:.1}%",
            100.0 * b.pos_median,
            1e3 * b.time_median,
            b.valid,
            b.frames,
            100.0 * summary.coverage
        );
        assert!(
            b.pos_median <= max_pos,
            "{name}: median position error {} m",
            b.pos_median
        );
        assert!(
            b.time_median <= max_time,
            "{name}: median time error {} s",
            b.time_median
        );
        assert!(
            summary.coverage >= min_cov,
            "{name}: coverage {}",
            summary.coverage
        );
    }
}

#[test]
fn identification_is_physical_on_every_data_set() {
    let Some(shared) = shared_dir() else { return };
    for set in &DATA_SETS {
        let report = identify(&load(&shared, set), &IdentifySettings::default()).unwrap();
        let p = report.params;
        println!(
            "{}: k={:.4} Ch={:.4} Cv={:.4}, {} bounces",
            set.name, p.drag_k, p.restitution_h, p.restitution_v, report.bounces_used
        );
        assert!(
            (0.08..0.2).contains(&p.drag_k),
            "{}: drag_k {}",
            set.name,
            p.drag_k
        );
        assert!(
            (0.5..1.0).contains(&p.restitution_h),
            "{}: Ch {}",
            set.name,
            p.restitution_h
        );
        assert!(
            (0.8..1.0).contains(&p.restitution_v),
            "{}: Cv {}",
            set.name,
            p.restitution_v
        );
        assert!(report.bounces_used >= 9);
    }
}

/// Position error medians (m) at 0.2 and 0.3 s before the crossing and the coverage.
fn accuracy(
    trajs: &[ball_model::Trajectory],
    settings: PredictorSettings,
    estimator: EstimatorSettings,
    table: Table,
) -> (f64, f64, f64) {
    let predictor = Predictor::new(BallParams::default(), table, settings).unwrap();
    let (_, s) = evaluate_set(trajs, &predictor, &estimator, PlaneRule::default()).unwrap();
    (
        s.bin(0.2).unwrap().pos_median,
        s.bin(0.3).unwrap().pos_median,
        s.coverage,
    )
}

/// [`accuracy`] of the no-spin and the spin model, each with its own settings.
fn both_models(trajs: &[ball_model::Trajectory], table: Table) -> Accuracy2 {
    (
        accuracy(
            trajs,
            PredictorSettings::default(),
            EstimatorSettings::default(),
            table,
        ),
        accuracy(
            trajs,
            PredictorSettings::spin(),
            EstimatorSettings::spin(),
            table,
        ),
    )
}

/// (0.2 s median, 0.3 s median, coverage) of the no-spin and the spin model.
type Accuracy2 = ((f64, f64, f64), (f64, f64, f64));

/// On human play (TT3D, issue 9's "no worse" set) and where there is little
/// spin to see (MPI-IS launcher shots, the G1 lab's throws) the spin model is
/// at least as accurate as the no-spin model (on the last two since its
/// post-bounce prior mixture). Vicon's coverage stays lower (70 % against 73 % today):
/// at the default friction (SpinDOE's table) slow steep throws end the bounce
/// rolling and the predicted ball bounces again short of the plane; the lab's
/// own fit (μ 0.09) restores it (docs/figures.md).
#[test]
fn the_spin_model_is_as_accurate_as_no_spin_on_human_play_and_low_spin() {
    let Some(shared) = shared_dir() else { return };
    let sets = [
        (&DATA_SETS[0], 0.005),
        (&DATA_SETS[2], 0.005),
        (&DATA_SETS[3], 0.05),
    ];
    for (set, coverage_loss) in sets {
        let trajs = load(&shared, set);
        let table = Table::default();
        let (nospin, spin) = both_models(&trajs, table);
        println!(
            "{}: no-spin {:.2} / {:.2} cm {:.1}%, spin {:.2} / {:.2} cm {:.1}% (0.2 / 0.3 s, coverage)",
            set.name,
            100.0 * nospin.0,
            100.0 * nospin.1,
            100.0 * nospin.2,
            100.0 * spin.0,
            100.0 * spin.1,
            100.0 * spin.2
        );
        assert!(
            spin.0 <= nospin.0 && spin.1 <= nospin.1,
            "{}: {spin:?} vs {nospin:?}",
            set.name
        );
        assert!(spin.2 >= nospin.2 - coverage_loss, "{}: {spin:?}", set.name);
    }
}

/// The spin model against the no-spin model (issue 9). SpinDOE is scored on a
/// table without a net: 43% of its balls cross the net line below the net's
/// top, so its launcher set-up had none. Bounds are today's figures plus a
/// margin; the targets (4 cm at 0.3 s, 2.5 cm at 0.2 s) are not met.
/// The default `spin_shrinkage` (2, chosen for human play) costs these
/// heavily spinning balls 0.5 cm at 0.2 s (3.20 with 0, the value the
/// prediction fit chooses for SpinDOE; issue 22).
#[test]
fn spin_model_beats_the_no_spin_model_on_spinning_balls() {
    let Some(shared) = shared_dir() else { return };
    let spindoe = load(&shared, &DATA_SETS[1]);
    let no_net = Table::without_net();
    let (nospin, spin) = both_models(&spindoe, no_net);
    println!(
        "spindoe (no net): no-spin {:.2} cm @0.2 s, {:.2} cm @0.3 s, coverage {:.1}%; spin {:.2} cm, {:.2} cm, {:.1}%",
        100.0 * nospin.0, 100.0 * nospin.1, 100.0 * nospin.2, 100.0 * spin.0, 100.0 * spin.1, 100.0 * spin.2
    );
    assert!(
        spin.0 < 0.85 * nospin.0,
        "spin model at 0.2 s: {} vs {}",
        spin.0,
        nospin.0
    );
    assert!(
        spin.1 <= nospin.1,
        "spin model at 0.3 s: {} vs {}",
        spin.1,
        nospin.1
    );
    assert!(
        spin.0 <= 0.040 && spin.1 <= 0.095 && spin.2 >= 0.80,
        "{spin:?}"
    );

    let acc = spin_accuracy(
        &spindoe,
        &BallParams::default(),
        &no_net,
        &EstimatorSettings::spin(),
    )
    .unwrap();
    println!("spindoe spin estimate: {acc:?}");
    assert!(acc.trajectories >= 120);
    assert!(
        acc.angle_deg[2] <= 35.0,
        "median angle error {}",
        acc.angle_deg[2]
    );
}

#[test]
fn spin_identification_on_spindoe() {
    let Some(shared) = shared_dir() else { return };
    let trajs = load(&shared, &DATA_SETS[1]);
    let settings = IdentifySettings::default();
    let base = identify(&trajs, &settings).unwrap().params;
    let report = identify_spin(&trajs, &IdentifySettings { base, ..settings }).unwrap();
    println!("{report:?}");
    assert!(
        (1e-3..5e-3).contains(&report.magnus_k),
        "{}",
        report.magnus_k
    );
    assert!(
        (0.1..0.5).contains(&report.table_friction),
        "{}",
        report.table_friction
    );
    assert!(report.bounces >= 60 && report.flight_trajectories >= 90);
    assert!(report.bounce_rows >= 15 * report.bounces);
    // The launcher's spin has a clear along-flight part (see docs/figures.md).
    assert!(
        (-0.8..=-0.3).contains(&report.spin_parallel_gain),
        "{}",
        report.spin_parallel_gain
    );
    assert!(report.bounce_median_error < 0.85 * report.bounce_median_error_no_parallel);
    // The default magnus_k is this fit, rounded; the default friction (0.24,
    // fitted with the labelled spin) is within 0.03 of this joint fit.
    let d = BallParams::default();
    assert!((d.magnus_k - report.magnus_k).abs() < 1e-4);
    assert!((d.table_friction - report.table_friction).abs() <= 0.03);

    // The labels explain the flight only loosely: a quarter of them turn the
    // ball more than 60° away from the curvature of its own whole pre-bounce
    // flight. The spin estimator, with a window of at most 31 samples, is as
    // close to them as that whole-flight fit is (within 3° at the median).
    let q = report.flight_angle_deg;
    assert!(q.windows(2).all(|w| w[0] <= w[1]), "{q:?}");
    assert!(q[3] >= 60.0, "{q:?}");
    let acc = spin_accuracy(
        &trajs,
        &d,
        &Table::without_net(),
        &EstimatorSettings::spin(),
    )
    .unwrap();
    assert!(acc.angle_deg[2] <= q[2] + 3.0, "{acc:?} vs {q:?}");
    // Nor do their magnitudes agree with the flight to the 30 %: no
    // single magnus_k brings the median magnitude error under a third.
    assert!(report.flight_magnitude_floor > 0.3, "{report:?}");

    // Human play: no along-flight prior to speak of.
    let tt3d = load(&shared, &DATA_SETS[0]);
    let report = identify_spin(&tt3d, &settings).unwrap();
    println!("tt3d: {report:?}");
    assert_eq!(report.labelled_trajectories, 0);
    assert!(report.spin_parallel_gain.abs() <= 0.3, "{report:?}");
    assert!((0.1..0.4).contains(&report.table_friction), "{report:?}");
}

/// `hitter ball fit --model spin` on one half of SpinDOE, scored on the other
/// half against the defaults (every other trajectory, both ways round): the
/// fitted set-up (its along-flight spin prior above all) cuts the 0.3 s error.
#[test]
fn spin_parameters_fitted_on_half_of_spindoe_predict_the_other_half_better() {
    let Some(shared) = shared_dir() else { return };
    let spindoe = load(&shared, &DATA_SETS[1]);
    let half = |parity: usize| -> Vec<_> {
        spindoe
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 2 == parity)
            .map(|(_, t)| t.clone())
            .collect()
    };
    let score = |trajs: &[ball_model::Trajectory], params: BallParams| {
        let predictor =
            Predictor::new(params, Table::without_net(), PredictorSettings::spin()).unwrap();
        let (_, s) = evaluate_set(
            trajs,
            &predictor,
            &EstimatorSettings::spin(),
            PlaneRule::default(),
        )
        .unwrap();
        (
            s.bin(0.2).unwrap().pos_median,
            s.bin(0.3).unwrap().pos_median,
            s.coverage,
        )
    };
    for parity in [0, 1] {
        let (train, test) = (half(parity), half(1 - parity));
        let settings = IdentifySettings::default();
        let base = identify(&train, &settings).unwrap().params;
        let fitted = identify_spin(&train, &IdentifySettings { base, ..settings })
            .unwrap()
            .apply(&base);
        let (before, after) = (score(&test, BallParams::default()), score(&test, fitted));
        println!(
            "fitted on half {parity} (gain {:.2}, friction {:.2}): other half {:.2} / {:.2} cm ({:.1}%) with the defaults, {:.2} / {:.2} cm ({:.1}%) fitted (0.2 / 0.3 s)",
            fitted.spin_parallel_gain, fitted.table_friction,
            100.0 * before.0, 100.0 * before.1, 100.0 * before.2,
            100.0 * after.0, 100.0 * after.1, 100.0 * after.2
        );
        assert!(after.1 < 0.9 * before.1, "0.3 s: {after:?} vs {before:?}");
        assert!(after.0 < 1.06 * before.0, "0.2 s: {after:?} vs {before:?}");
        assert!(
            after.2 > before.2 - 0.03,
            "coverage: {after:?} vs {before:?}"
        );
    }
}

/// Issue 22's comparison, as `hitter ball eval DIR --cv 5 --model spin`
/// makes it: on every set, parameters fitted for prediction on four folds
/// predict the fifth no worse than HITTER's plain method at any horizon
/// 0.1–0.5 s (1 mm / 0.5 ms tolerance) and cover as many of its frames; on
/// TT3D within 7 cm at 0.5 s, on SpinDOE within 6 cm at 0.3 s (the issue's
/// targets; docs/figures.md).
#[test]
fn five_fold_fitted_spin_model_is_no_worse_than_hitters_plain_method_on_every_set() {
    use ball_model::crossval::{cross_validate, CvMethod};
    use ball_model::identify_prediction::{fit_recordings, Objective};
    let Some(shared) = shared_dir() else { return };
    let (predictor, estimator) = (PredictorSettings::spin(), EstimatorSettings::spin());
    let methods = [
        CvMethod::fitted("fitted", predictor, estimator),
        CvMethod::hitter_plain(),
    ];
    for set in &DATA_SETS {
        let trajs = load(&shared, set);
        let report = cross_validate(&trajs, 5, PlaneRule::default(), &methods, |training| {
            fit_recordings(
                training,
                predictor.model,
                Objective::Prediction,
                &predictor,
                &estimator,
            )
            .map(|f| f.params)
            .map_err(|e| e.to_string())
        })
        .unwrap_or_else(|e| panic!("{}: {e}", set.name));
        let worse: Vec<_> = report
            .compare("fitted", "hitter", 0.001, 0.0005)
            .unwrap()
            .into_iter()
            .filter(|c| !c.no_worse)
            .collect();
        assert!(
            worse.is_empty(),
            "{}: worse than HITTER's plain method: {worse:?}",
            set.name
        );
        let (fitted, hitter) = (
            report.method("fitted").unwrap(),
            report.method("hitter").unwrap(),
        );
        assert!(
            fitted.coverage >= hitter.coverage,
            "{}: coverage {} < {}",
            set.name,
            fitted.coverage,
            hitter.coverage
        );
        let error = |h: f64| fitted.bin(h).unwrap().pos_median;
        match set.name {
            "tt3d" => assert!(error(0.5) <= 0.07, "tt3d 0.5 s: {} m", error(0.5)),
            "spindoe" => assert!(error(0.3) <= 0.06, "spindoe 0.3 s: {} m", error(0.3)),
            _ => {}
        }
    }
}
