//! `cargo bench -p ball_model`: estimator update and prediction to the hit plane.

use ball_model::{
    BallParams, BallState, Estimator, EstimatorSettings, Predictor, PredictorSettings, Table,
};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// A typical incoming ball just past the net: one bounce, then the plane x = -1.37.
fn incoming() -> BallState {
    BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2])
}

/// 360 Hz samples of repeated incoming shots (0.1 mm noise-free jitter in time).
fn stream(model: &Predictor, n: usize) -> Vec<(f64, [f64; 3])> {
    let hit = model.predict_to_plane(&incoming(), -1.37).unwrap();
    let per_shot = (hit.state.t * 360.0) as usize;
    (0..n)
        .map(|i| {
            let (shot, k) = (i / per_shot, i % per_shot);
            let t_local = k as f64 / 360.0;
            let p = model.predict_until(&incoming(), t_local).unwrap().state.p;
            (shot as f64 * 1.0 + t_local, p.into())
        })
        .collect()
}

/// Replays the samples forever, shifting time on each pass so it only grows.
struct Replay<'a> {
    samples: &'a [(f64, [f64; 3])],
    i: usize,
    offset: f64,
}

impl<'a> Replay<'a> {
    fn new(samples: &'a [(f64, [f64; 3])]) -> Self {
        Self {
            samples,
            i: 0,
            offset: 0.0,
        }
    }

    fn next(&mut self) -> (f64, [f64; 3]) {
        let (t, p) = self.samples[self.i];
        let sample = (t + self.offset, p);
        self.i += 1;
        if self.i == self.samples.len() {
            // The next pass starts 1 s after this one's last sample.
            self.i = 0;
            self.offset = sample.0 + 1.0;
        }
        sample
    }
}

fn benches(c: &mut Criterion) {
    let params = BallParams::default();
    let rk4 = Predictor::with_params(params).unwrap();
    let euler = Predictor::new(params, Table::default(), PredictorSettings::euler()).unwrap();
    let samples = stream(&rk4, 3600);

    c.bench_function("estimator/push (31-sample window)", |b| {
        let mut est = Estimator::with_params(params).unwrap();
        let mut feed = Replay::new(&samples);
        b.iter(|| {
            let (t, p) = feed.next();
            let u = est.push(t, p);
            black_box(u)
        })
    });

    let s = incoming();
    // The same stream with the fixed post-bounce hand-over: the price of
    // the evidence rule (the carried flight and its chi-square after each bounce).
    c.bench_function("estimator/push (31-sample window, fixed hand-over)", |b| {
        let settings = ball_model::EstimatorSettings {
            carried_rejection_chi2: None,
            ..Default::default()
        };
        let mut est = Estimator::new(settings, params, Table::default()).unwrap();
        let mut feed = Replay::new(&samples);
        b.iter(|| {
            let (t, p) = feed.next();
            let u = est.push(t, p);
            black_box(u)
        })
    });

    c.bench_function("predict/rk4 25 ms to plane (1 bounce)", |b| {
        b.iter(|| {
            rk4.predict_to_plane(black_box(&s), black_box(-1.37))
                .unwrap()
        })
    });
    c.bench_function("predict/euler 1 ms to plane (HITTER, 1 bounce)", |b| {
        b.iter(|| {
            euler
                .predict_to_plane(black_box(&s), black_box(-1.37))
                .unwrap()
        })
    });

    let mut est = Estimator::with_params(params).unwrap();
    let estimate = samples[..40]
        .iter()
        .filter_map(|(t, p)| est.push(*t, *p).estimate)
        .last()
        .unwrap();
    c.bench_function(
        "predict/estimate with residual accel term (no-spin model)",
        |b| {
            b.iter(|| {
                rk4.predict_estimate(black_box(&estimate), black_box(-1.37))
                    .unwrap()
            })
        },
    );

    // The spin model: a spinning ball (backspin + sidespin) through the friction bounce.
    let spin_model = Predictor::new(params, Table::default(), PredictorSettings::spin()).unwrap();
    let w = nalgebra::Vector3::new(20.0, 150.0, -80.0);
    c.bench_function("predict/spin model rk4 25 ms to plane (1 bounce)", |b| {
        b.iter(|| {
            spin_model
                .predict_to_plane_spin(black_box(&s), black_box(&w), black_box(-1.37))
                .unwrap()
        })
    });
    c.bench_function(
        "estimator/push with spin (0.2 s window, 72 samples at 360 Hz)",
        |b| {
            let mut est =
                Estimator::new(EstimatorSettings::spin(), params, Table::default()).unwrap();
            let mut feed = Replay::new(&samples);
            b.iter(|| {
                let (t, p) = feed.next();
                let u = est.push(t, p);
                black_box(u)
            })
        },
    );

    c.bench_function("frame/estimator push + prediction", |b| {
        let mut est = Estimator::with_params(params).unwrap();
        let mut feed = Replay::new(&samples);
        b.iter(|| {
            let (t, p) = feed.next();
            let u = est.push(t, p);
            u.estimate
                .filter(|e| e.is_usable())
                .map(|e| rk4.predict_estimate(&e, -1.37).unwrap())
        })
    });
}

criterion_group!(ball_model, benches);
criterion_main!(ball_model);
