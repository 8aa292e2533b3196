//! The replay verifier plans with the configuration the log carries: a log
//! recorded with a fitted (non-default) ball model is reproduced bit for bit
//! and evaluated with that model, not the defaults.

use ball_model::{BallParams, BallState, Predictor};
use mocap_io::Recorder;
use nodes::convert::mocap_from_xyz;
use nodes::{PlannerNode, PlannerOutput};
use planner::PlannerConfig;
use runtime::notes::PLANNER_CONFIG_NOTE;
use runtime::{replay, ReplayConfig};

/// A world whose drag and bounce differ from the defaults the way a lab's
/// fitted parameters do (drag +40 %, vertical restitution -8 %).
fn fitted_config() -> PlannerConfig {
    PlannerConfig {
        ball: BallParams {
            drag_k: BallParams::default().drag_k * 1.4,
            restitution_v: BallParams::default().restitution_v * 0.92,
            ..BallParams::default()
        },
        ..PlannerConfig::default()
    }
}

/// Three incoming balls flown in that world, at 360 Hz, logged with the
/// planner's answers and the `planner_config` note, as a recorder writes them.
fn record(path: &std::path::Path, config: &PlannerConfig) {
    let world = Predictor::new(config.ball, config.table, Default::default()).unwrap();
    let mut node = PlannerNode::new(*config).unwrap();
    let mut out = PlannerOutput::default();
    let mut recorder = Recorder::create(path).unwrap();
    recorder
        .note(0.0, PLANNER_CONFIG_NOTE, &config.to_toml_string())
        .unwrap();
    let mut frame = 0u64;
    let mut t0 = 0.0;
    for (y, vz) in [(0.1, 1.0), (-0.2, 1.4), (0.25, 0.6)] {
        let start = BallState::new(t0, [1.3, y, 0.35], [-5.2, -0.3 * y, vz]);
        for k in 0..300 {
            let t = t0 + k as f64 / 360.0;
            let p = world.predict_until(&start, t).unwrap().state.p;
            if p.x < -1.6 {
                break;
            }
            let m = mocap_from_xyz(t, frame, Some(p.into()));
            node.process(&m, &mut out);
            recorder.write(&m).unwrap();
            recorder.write(&out.estimate).unwrap();
            recorder.write(&out.strike).unwrap();
            frame += 1;
        }
        t0 += 2.0; // a gap between balls: the replay cuts there
    }
    recorder.finish().unwrap();
}

#[test]
fn a_log_with_fitted_ball_parameters_replays_and_evaluates_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("fitted.mcap");
    let config = fitted_config();
    record(&log, &config);

    let from_log = replay(&log, &ReplayConfig::FromLog, None).unwrap();
    assert_eq!(from_log.config_source, "log");
    assert_eq!(
        from_log.reproduced,
        Some(true),
        "{:?}",
        from_log.first_difference
    );
    assert!(from_log.strike_frames > 100, "{}", from_log.strike_frames);
    assert_eq!(from_log.eval.trajectories, 3);

    // The defaults plan differently from what ran, and predict this world worse.
    let defaults = replay(&log, &ReplayConfig::Given(Box::default()), None).unwrap();
    assert_eq!(defaults.reproduced, Some(false));
    let err = |r: &runtime::ReplayReport| r.eval.bin(0.3).map(|b| b.pos_median).unwrap();
    assert!(
        err(&from_log) < 0.5 * err(&defaults),
        "0.3 s hit-point error: {} m with the log's model, {} m with the defaults",
        err(&from_log),
        err(&defaults)
    );
}

#[test]
fn a_replay_never_writes_over_its_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    record(&log, &PlannerConfig::default());
    let before = std::fs::read(&log).unwrap();
    let same = dir.path().join(".").join("run.mcap");
    let err = replay(&log, &ReplayConfig::FromLog, Some(&same)).unwrap_err();
    assert!(
        err.to_string().contains("is the log being replayed"),
        "{err}"
    );
    assert_eq!(std::fs::read(&log).unwrap(), before);
}
