//! The G1 on its own legs: holosoma's pretrained locomotion policy on
//! `g1_sim`'s floating base (the comparison with MuJoCo is
//! `tests/python/test_sim_walk.py`).

use hitter_tests::locomotion_policy;
use policy_runtime::LocomotionPolicy;
use rehearsal::walk::{walk, WalkSettings};

#[test]
fn the_locomotion_policy_walks_forward_and_turns_without_falling() {
    let Some(path) = locomotion_policy() else {
        return;
    };
    let mut legs = LocomotionPolicy::holosoma(&path).unwrap();
    let forward = walk(
        &mut legs,
        &WalkSettings {
            command: [0.5, 0.0, 0.0],
            seconds: 6.0,
            seed: 1,
            random: false,
        },
    )
    .unwrap();
    assert!(!forward.fell, "{forward:?}");
    let [vx, vy, _] = forward.mean_velocity;
    // MuJoCo on the same URDF: 0.39 m/s.
    assert!((0.27..0.5).contains(&vx) && vy.abs() < 0.08, "{forward:?}");
    assert!(forward.pelvis_z_min > 0.65);
    let turn = walk(
        &mut legs,
        &WalkSettings {
            command: [0.0, 0.0, 0.5],
            seconds: 6.0,
            seed: 1,
            random: false,
        },
    )
    .unwrap();
    assert!(
        !turn.fell && (0.35..0.65).contains(&turn.mean_velocity[2]),
        "{turn:?}"
    );
}

/// The protocol's first `balls` serves of `seed` on `base`, planned by
/// `planner`, in today's world, without the safety layer.
fn protocol(
    seed: u64,
    balls: usize,
    planner: planner::PlannerConfig,
    base: g1_sim::BaseMode,
) -> rehearsal::Protocol {
    rehearsal::Protocol {
        seed,
        balls,
        planner,
        launcher: Default::default(),
        base,
        base_limits: Default::default(),
        world: Default::default(),
        safety: None,
    }
}

#[test]
fn a_floating_base_session_is_deterministic_per_seed() {
    let Some(path) = locomotion_policy() else {
        return;
    };
    let spec = nodes::ControllerSpec::WholeBody {
        settings: Box::default(),
        legs: path,
    };
    let floating = g1_sim::BaseMode::Floating;
    let protocol = protocol(4, 3, rehearsal::session_planner(floating), floating);
    let run = || {
        let agents = rehearsal::InProcess::boxed(&spec, protocol.planner).unwrap();
        let r = rehearsal::run_protocol(&protocol, agents, None, |_| {}).unwrap();
        assert_eq!(r.base, "floating");
        assert_eq!(r.controller, "whole_body");
        serde_json::to_string(&r.results).unwrap()
    };
    assert_eq!(run(), run());
}

/// The protocol's first `balls` serves of `seed` on the kinematic base with
/// the arm swinging alone (the waist held, as on legs), the striking plane
/// `offset` in front of the pelvis; returns the balls returned.
fn arm_alone_returns(seed: u64, balls: usize, offset: f64) -> usize {
    let strike = strike_control::StrikeSettings {
        use_waist: false,
        ..Default::default()
    };
    let spec = nodes::ControllerSpec::Model(Box::new(strike));
    let planner = planner::PlannerConfig {
        strike_plane_offset: offset,
        ..rehearsal::session_planner(g1_sim::BaseMode::Kinematic)
    };
    let protocol = protocol(seed, balls, planner, g1_sim::BaseMode::Kinematic);
    let agents = rehearsal::InProcess::boxed(&spec, planner).unwrap();
    rehearsal::run_protocol(&protocol, agents, None, |_| {})
        .unwrap()
        .returns
}

/// Why the striking plane is close on legs: with the waist held, an arm
/// reaching HITTER's 0.4 m forward is nearly straight along the flight and
/// the racket arrives slow (2026-12-22, seeds 1-10: 17 of 260 returned);
/// 0.15 m in front of the pelvis the arm alone returns as the waist's swing
/// does (253 against 254).
#[test]
fn the_arm_alone_returns_balls_from_a_striking_plane_close_to_the_pelvis() {
    let (near, far) = (arm_alone_returns(2, 8, 0.15), arm_alone_returns(2, 8, 0.4));
    assert!(
        near >= 7 && far <= 2,
        "returned at 0.15 m: {near}/8, at 0.4 m: {far}/8"
    );
}

#[test]
fn a_session_starts_on_its_planners_striking_line() {
    for (base, offset) in [
        (g1_sim::BaseMode::Kinematic, 0.4),
        (
            g1_sim::BaseMode::Floating,
            rehearsal::FLOATING_STRIKE_PLANE_OFFSET,
        ),
    ] {
        let planner = rehearsal::session_planner(base);
        assert_eq!(planner.strike_plane_offset, offset);
        let start = rehearsal::sim_config(&protocol(1, 1, planner, base)).base_xy;
        assert_eq!(start, [planner.hit_plane_x - offset, 0.0]);
    }
}

#[test]
fn the_whole_body_controller_refuses_a_waist_yaw_rate_outside_its_range() {
    let Some(path) = locomotion_policy() else {
        return;
    };
    for bad in [0.0, -0.1, 1.5, f64::NAN] {
        let settings = strike_control::WholeBodySettings {
            waist_yaw_velocity_fraction: bad,
            ..Default::default()
        };
        let legs = LocomotionPolicy::holosoma(&path).unwrap();
        match strike_control::WholeBody::new(settings, legs) {
            Ok(_) => panic!("waist_yaw_velocity_fraction = {bad} was accepted"),
            Err(e) => assert!(e.to_string().contains("waist_yaw_velocity_fraction"), "{e}"),
        }
    }
}
