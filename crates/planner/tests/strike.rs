//! The strike command flown through the racket impact model.
//!
//! Expectations: for random incoming balls the command, applied with the impact
//! model (normal restitution C_r, no tangential friction) and flown with gravity
//! only, lands within 1 cm of the planned landing point (paper's model); flown
//! with drag it lands within 2 cm (drag-aware mode, the default). Whenever a
//! command is issued, the racket velocity is inside its limits and the return
//! clears the net by the configured margin.

use ball_model::{BallParams, BallState, Predictor, PredictorSettings, Table};
use nalgebra::Vector3;
use planner::{outgoing_velocity, PlannerConfig, ReturnModel, StrikeCommand, StrikePlanner, Swing};
use proptest::prelude::*;
use proptest::strategy::ValueTree;

/// Where and when a ball from `p` with `v` first meets the table top, flying
/// with the given model (the first bounce of a prediction far past the table).
fn landing(
    params: BallParams,
    p: Vector3<f64>,
    v: Vector3<f64>,
) -> Option<(f64, Vector3<f64>, f64)> {
    let fine = Predictor::new(
        params,
        Table::default(),
        PredictorSettings {
            dt: 0.001,
            residual_accel_gain: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let start = BallState { t: 0.0, p, v };
    let net = fine.predict_to_plane(&start, 0.0).unwrap();
    let out = fine.predict_to_plane(&start, 5.0).unwrap();
    let b = out.bounces.as_slice().first()?;
    Some((b.t, b.p, net.state.p.z))
}

fn flown(cmd: &StrikeCommand, params: BallParams) -> Option<(f64, Vector3<f64>, f64)> {
    let v = outgoing_velocity(
        &cmd.v_in,
        &cmd.racket_vel,
        &cmd.racket_normal,
        params.racket_restitution,
    );
    landing(params, cmd.racket_pos, v)
}

/// Balls from the opponent's end that clear the net, bounce once on our half
/// and reach the hit plane (what a rally serves the planner).
fn incoming() -> impl Strategy<Value = BallState> {
    let model = Predictor::with_params(BallParams::default()).unwrap();
    (
        1.2f64..1.6,
        -0.5f64..0.5,
        0.1f64..0.4,
        -8.0f64..-4.0,
        -0.8f64..0.8,
        -0.5f64..2.0,
    )
        .prop_map(|(x, y, z, vx, vy, vz)| BallState::new(0.0, [x, y, z], [vx, vy, vz]))
        .prop_filter(
            "must bounce once on our half and reach the plane",
            move |s| {
                model.predict_to_plane(s, -1.37).is_ok_and(|h| {
                    h.reached_plane() && h.bounces.len() == 1 && h.bounces.as_slice()[0].p.x < 0.0
                })
            },
        )
}

fn check_limits(cmd: &StrikeCommand, config: &PlannerConfig) -> Result<(), TestCaseError> {
    let v = cmd.racket_vel;
    let l = &config.racket_velocity;
    for i in 0..3 {
        prop_assert!(
            v[i] >= l.min[i] - 1e-9 && v[i] <= l.max[i] + 1e-9,
            "racket v {:?} outside limits",
            v
        );
    }
    prop_assert!(config.landing_box.contains(cmd.landing.x, cmd.landing.y));
    prop_assert!((cmd.racket_normal.norm() - 1.0).abs() < 1e-9);
    prop_assert!((cmd.racket_quat * Vector3::z() - cmd.racket_normal).norm() < 1e-9);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn paper_model_lands_within_1cm_under_gravity(s in incoming()) {
        let config = PlannerConfig { return_model: ReturnModel::Gravity, ..Default::default() };
        let planner = StrikePlanner::new(config).unwrap();
        let Ok(cmd) = planner.plan_state(&s) else { return Ok(()) };
        check_limits(&cmd, &config)?;
        let gravity_only = BallParams { drag_k: 0.0, ..config.ball };
        let (t, p, z_net) = flown(&cmd, gravity_only).expect("the return lands");
        prop_assert!((p - cmd.landing).xy().norm() < 0.01, "landed at {:?}, planned {:?}", p, cmd.landing);
        prop_assert!((t - cmd.flight_time).abs() < 0.005);
        prop_assert!(p.x > 0.0, "landed on our side");
        prop_assert!(z_net >= 0.1525 + 0.02 + config.net_clearance - 1e-3, "net clearance {}", z_net);
    }

    #[test]
    fn drag_aware_return_lands_within_2cm_under_drag(s in incoming()) {
        let config = PlannerConfig::default();
        let planner = StrikePlanner::new(config).unwrap();
        let Ok(cmd) = planner.plan_state(&s) else { return Ok(()) };
        check_limits(&cmd, &config)?;
        let (t, p, z_net) = flown(&cmd, config.ball).expect("the return lands");
        prop_assert!((p - cmd.landing).xy().norm() < 0.02, "landed at {:?}, planned {:?}", p, cmd.landing);
        prop_assert!((t - cmd.flight_time).abs() < 0.01);
        prop_assert!(z_net >= 0.1525 + 0.02 + config.net_clearance - 2e-3, "net clearance {}", z_net);
    }
}

#[test]
fn most_incoming_balls_get_a_command() {
    // The property tests above skip states without a command; make sure they are few.
    let planner = StrikePlanner::new(PlannerConfig::default()).unwrap();
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut ok = 0;
    for _ in 0..200 {
        let s = incoming().new_tree(&mut runner).unwrap().current();
        ok += planner.plan_state(&s).is_ok() as usize;
    }
    assert!(ok >= 190, "only {ok} of 200 incoming balls got a command");
}

#[test]
fn the_gravity_aim_lands_short_once_drag_acts() {
    // HITTER's closed form ignores drag: measured here, how short does it land?
    let gravity = StrikePlanner::new(PlannerConfig {
        return_model: ReturnModel::Gravity,
        ..Default::default()
    })
    .unwrap();
    let s = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
    let cmd = gravity.plan_state(&s).unwrap();
    let (_, p, _) = flown(&cmd, PlannerConfig::default().ball).unwrap();
    let short = cmd.landing.x - p.x;
    println!(
        "gravity-only aim lands {short:.3} m short under drag k = {}",
        PlannerConfig::default().ball.drag_k
    );
    assert!(short > 0.1, "expected a clear shortfall, got {short}");
    // And the paper's printed sign (+½ g Δt) misses by far more.
    let wrong = cmd.v_out - Vector3::new(0.0, 0.0, 9.81 * cmd.flight_time);
    let params = BallParams {
        drag_k: 0.0,
        ..Default::default()
    };
    let miss = landing(params, cmd.racket_pos, wrong)
        .map_or(f64::INFINITY, |(_, p, _)| (p - cmd.landing).norm());
    assert!(
        miss > 0.5,
        "the printed sign should not land at p_l (miss {miss})"
    );
}

#[test]
fn tight_limits_force_another_landing_point_or_a_reason() {
    let s = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
    let free = StrikePlanner::new(PlannerConfig::default())
        .unwrap()
        .plan_state(&s)
        .unwrap();
    let mut config = PlannerConfig::default();
    config.racket_velocity.max[0] = free.racket_vel.x * 0.8;
    let cmd = StrikePlanner::new(config).unwrap().plan_state(&s).unwrap();
    assert!(cmd.constrained);
    assert!(cmd.racket_vel.x <= config.racket_velocity.max[0] + 1e-9);
    config.racket_velocity.max = [0.01, 0.01, 0.01];
    config.racket_velocity.min = [0.0, -0.01, 0.0];
    let err = StrikePlanner::new(config)
        .unwrap()
        .plan_state(&s)
        .unwrap_err();
    assert!(err.to_string().contains("racket velocity"), "{err}");
}

#[test]
fn swing_type_follows_the_side_with_hysteresis() {
    let p = StrikePlanner::new(PlannerConfig::default()).unwrap();
    assert_eq!(p.choose_swing(-0.3, 0.0, None), Swing::Forehand);
    assert_eq!(p.choose_swing(0.3, 0.0, None), Swing::Backhand);
    assert_eq!(
        p.choose_swing(0.02, 0.0, Some(Swing::Forehand)),
        Swing::Forehand
    );
    assert_eq!(
        p.choose_swing(-0.02, 0.0, Some(Swing::Backhand)),
        Swing::Backhand
    );
    let fh = p.base_target(&Vector3::new(-1.37, -0.2, 0.2), Swing::Forehand);
    assert!((fh[0] + 1.77).abs() < 1e-12 && fh[1] > -0.2, "{fh:?}");
    let bh = p.base_target(&Vector3::new(-1.37, 0.2, 0.2), Swing::Backhand);
    assert!(bh[1] < 0.2);
}
