//! Zero allocations on the hot paths after set-up, counted by a global
//! allocator wrapper: estimator update, prediction to the plane (both
//! integrators), prediction from an estimate; the same for the spin model.

use ball_model::{
    BallParams, BallState, Estimator, EstimatorSettings, Predictor, PredictorSettings, Table,
};
#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

#[test]
fn hot_paths_do_not_allocate() {
    let params = BallParams::default();
    let mut est = Estimator::with_params(params).unwrap();
    let rk4 = Predictor::with_params(params).unwrap();
    let euler = Predictor::new(params, Table::default(), PredictorSettings::euler()).unwrap();
    let spin = Predictor::new(params, Table::default(), PredictorSettings::spin()).unwrap();
    let mut spin_est = Estimator::new(EstimatorSettings::spin(), params, Table::default()).unwrap();
    let start = BallState::new(0.0, [1.2, 0.1, 0.3], [-6.0, -0.3, 0.5]);
    let samples: Vec<(f64, [f64; 3])> = (0..300)
        .map(|i| {
            let t = i as f64 / 360.0;
            (t, rk4.predict_until(&start, t).unwrap().state.p.into())
        })
        .collect();

    let (_, n) = alloc_counter::count(|| {
        let mut hits = 0;
        for (i, (t, p)) in samples.iter().enumerate() {
            // Include invalid, duplicate and outlier paths.
            let p = if i % 50 == 7 {
                [f64::NAN; 3]
            } else if i % 50 == 9 {
                [p[0], p[1] + 0.4, p[2]]
            } else {
                *p
            };
            let u = est.push(*t, p);
            est.push(*t, p);
            if let Some(e) = spin_est.push(*t, p).estimate.filter(|e| e.is_usable()) {
                hits += spin.predict_estimate(&e, -1.37).unwrap().reached_plane() as usize;
            }
            if let Some(e) = u.estimate.filter(|e| e.is_usable()) {
                hits += rk4.predict_estimate(&e, -1.37).unwrap().reached_plane() as usize;
                hits += euler
                    .predict_to_plane(&e.state, -1.37)
                    .unwrap()
                    .reached_plane() as usize;
            }
        }
        hits
    });
    assert_eq!(n, 0, "{n} allocations on the hot path");
    assert!(
        est.stats().bounces >= 1,
        "the stream should include the bounce path"
    );
    assert!(spin_est.stats().bounces >= 1);
}
