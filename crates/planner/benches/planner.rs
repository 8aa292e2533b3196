//! `cargo bench -p planner`: the full per-frame update of the rally state
//! machine (estimator + prediction + planning) and its parts.

use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::{BallParams, BallState, EstimatorSettings};
use criterion::{criterion_group, criterion_main, Criterion};
use planner::{Frame, PlannerConfig, Rally, StrikePlanner, VelocityLimits};
use std::hint::black_box;

/// 20 synthetic shots at 360 Hz (1 mm noise, dropouts, ghosts), back to back.
fn frames() -> Vec<Frame> {
    let settings = SyntheticSettings {
        shots: 20,
        ..Default::default()
    };
    let mut out = vec![];
    let mut t0 = 0.0;
    for shot in shots(&BallParams::default(), &settings).unwrap() {
        for s in &shot.samples {
            out.push(Frame {
                t: t0 + s.t,
                ball: s.is_valid().then(|| s.p.into()),
                base: Some([-1.8, 0.0, 0.8]),
            });
        }
        t0 += shot.samples.last().unwrap().t + 0.7;
    }
    out
}

fn tight() -> PlannerConfig {
    PlannerConfig {
        racket_velocity: VelocityLimits {
            min: [0.0, -0.5, 0.0],
            max: [1.2, 0.5, 6.0],
        },
        ..Default::default()
    }
}

fn run_frames(c: &mut Criterion, name: &str, config: PlannerConfig, frames: &[Frame]) {
    c.bench_function(name, |b| {
        let mut rally = Rally::new(config, EstimatorSettings::default()).unwrap();
        let mut i = 0;
        let mut offset = 0.0;
        let span = frames.last().unwrap().t + 1.0;
        b.iter(|| {
            let mut f = frames[i];
            f.t += offset;
            i += 1;
            if i == frames.len() {
                i = 0;
                offset += span;
            }
            black_box(rally.step(&f))
        })
    });
}

fn benches(c: &mut Criterion) {
    let frames = frames();
    run_frames(
        c,
        "frame/rally step (estimator + prediction + plan)",
        PlannerConfig::default(),
        &frames,
    );
    run_frames(
        c,
        "frame/rally step, tight racket limits (search)",
        tight(),
        &frames,
    );

    let ball = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
    let free = StrikePlanner::new(PlannerConfig::default()).unwrap();
    c.bench_function("plan/state, drag-aware, unconstrained", |b| {
        b.iter(|| free.plan_state(black_box(&ball)))
    });
    let gravity = StrikePlanner::new(PlannerConfig {
        return_model: planner::ReturnModel::Gravity,
        ..Default::default()
    })
    .unwrap();
    c.bench_function("plan/state, gravity-only (paper)", |b| {
        b.iter(|| gravity.plan_state(black_box(&ball)))
    });
    let constrained = StrikePlanner::new(tight()).unwrap();
    assert!(constrained.plan_state(&ball).unwrap().constrained);
    c.bench_function("plan/state, drag-aware, constrained (search)", |b| {
        b.iter(|| constrained.plan_state(black_box(&ball)))
    });
}

criterion_group!(planner_benches, benches);
criterion_main!(planner_benches);
