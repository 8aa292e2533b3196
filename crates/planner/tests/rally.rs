//! The rally state machine on synthetic sequences and on every recording.
//!
//! Expectations: one strike per incoming ball, none for balls that hit the net,
//! go long or leave; a committed strike survives a mocap dropout; the same
//! frames give the same outputs; on every recorded trajectory it never panics
//! and commits at most one strike (each file holds one incoming ball).

use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::{BallParams, BallState, EstimatorSettings, Predictor};
use planner::{Frame, NoStrike, PlannerConfig, Rally, RallyState};

fn rally() -> Rally {
    Rally::new(PlannerConfig::default(), EstimatorSettings::default()).unwrap()
}

/// Frames at 360 Hz of consecutive synthetic shots, each followed by 0.5 s
/// without a ball.
fn session(n: usize, seed: u64) -> Vec<Frame> {
    let settings = SyntheticSettings {
        shots: n,
        seed,
        ..Default::default()
    };
    let mut frames = vec![];
    let mut t0 = 0.0;
    for shot in shots(&BallParams::default(), &settings).unwrap() {
        let end = shot.samples.last().unwrap().t;
        for s in &shot.samples {
            let ball = s.is_valid().then(|| s.p.into());
            frames.push(Frame {
                t: t0 + s.t,
                ball,
                base: Some([-1.8, 0.0, 0.8]),
            });
        }
        let mut t = end + 1.0 / 360.0;
        while t < end + 0.5 {
            frames.push(Frame {
                t: t0 + t,
                ball: None,
                base: Some([-1.8, 0.0, 0.8]),
            });
            t += 1.0 / 360.0;
        }
        t0 += end + 0.5;
    }
    frames
}

#[test]
fn one_strike_per_incoming_ball() {
    let mut r = rally();
    let mut committed_frames = 0;
    for f in session(12, 3) {
        let o = r.step(&f);
        committed_frames += (o.state == RallyState::Committed) as usize;
        if let Ok(c) = o.command {
            assert!(c.t_strike >= f.t - 1e-9 || o.state == RallyState::Committed);
        }
    }
    assert_eq!(r.strikes(), 12);
    assert!(
        committed_frames > 12 * 50,
        "{committed_frames} committed frames"
    );
}

#[test]
fn the_same_frames_give_the_same_outputs() {
    let frames = session(4, 9);
    let (mut a, mut b) = (rally(), rally());
    for f in &frames {
        assert_eq!(a.step(f), b.step(f));
    }
}

#[test]
fn a_committed_strike_survives_a_dropout() {
    let frames = session(1, 5);
    let mut probe = rally();
    let t_commit = frames
        .iter()
        .find(|f| probe.step(f).state == RallyState::Committed)
        .unwrap()
        .t;
    let mut r = rally();
    for f in &frames {
        let mut f = *f;
        if f.t > t_commit + 0.05 && f.t < t_commit + 0.25 {
            f.ball = None; // 200 ms without the ball, right before the strike
        }
        let o = r.step(&f);
        if o.state == RallyState::Committed {
            assert!(
                o.command.is_ok(),
                "committed frame without a command at t={}",
                f.t
            );
        }
    }
    assert_eq!(r.strikes(), 1);
}

fn fly(start: BallState, seconds: f64) -> Vec<Frame> {
    let model = Predictor::with_params(BallParams::default()).unwrap();
    (0..(seconds * 360.0) as usize)
        .map(|i| {
            let t = i as f64 / 360.0;
            let out = model.predict_until(&start, t).unwrap();
            let ball = (out.stop == ball_model::StopReason::Horizon).then(|| out.state.p.into());
            Frame {
                t,
                ball,
                base: None,
            }
        })
        .collect()
}

#[test]
fn no_strike_for_balls_that_never_arrive() {
    let cases = [
        (
            "into the net",
            BallState::new(0.0, [1.3, 0.0, 0.12], [-6.0, 0.0, -0.2]),
        ),
        (
            "going away",
            BallState::new(0.0, [-0.5, 0.0, 0.3], [4.0, 0.0, 1.0]),
        ),
        (
            "long, no bounce on our side",
            BallState::new(0.0, [1.3, 0.0, 0.35], [-9.0, 0.0, 1.2]),
        ),
        (
            "short, double bounce",
            BallState::new(0.0, [0.6, 0.0, 0.3], [-1.6, 0.0, 0.0]),
        ),
    ];
    for (name, start) in cases {
        let mut r = rally();
        let mut reasons = vec![];
        for f in fly(start, 1.5) {
            if let Err(e) = r.step(&f).command {
                reasons.push(e);
            }
        }
        assert_eq!(r.strikes(), 0, "{name}: struck");
        println!("{name}: last reason {:?}", reasons.last());
        assert!(
            reasons.iter().any(|e| !matches!(e, NoStrike::NoEstimate)),
            "{name}"
        );
    }
}

#[test]
fn every_recording_gives_at_most_one_strike_per_ball() {
    let Some(shared) = hitter_tests::shared_dir() else {
        return;
    };
    for set in &hitter_tests::DATA_SETS {
        let trajs = hitter_tests::load(&shared, set);
        let mut struck = 0;
        for t in &trajs {
            let mut r = rally();
            for s in &t.samples {
                let ball = s.is_valid().then(|| s.p.into());
                let o = r.step(&Frame {
                    t: s.t,
                    ball,
                    base: None,
                });
                if let Ok(c) = o.command {
                    assert!(c.racket_vel.iter().all(|v| v.is_finite()) && c.t_strike.is_finite());
                }
            }
            assert!(r.strikes() <= 1, "{}: {} strikes", t.name, r.strikes());
            struck += r.strikes();
        }
        println!(
            "{}: {struck} of {} recorded balls got a committed strike",
            set.name,
            trajs.len()
        );
    }
}
