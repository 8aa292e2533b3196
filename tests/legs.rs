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

#[test]
fn a_floating_base_session_is_deterministic_per_seed() {
    let Some(path) = locomotion_policy() else {
        return;
    };
    let spec = nodes::ControllerSpec::WholeBody {
        settings: Box::default(),
        legs: path,
    };
    let protocol = rehearsal::Protocol {
        seed: 4,
        balls: 3,
        planner: rehearsal::session_planner(),
        launcher: Default::default(),
        base: g1_sim::BaseMode::Floating,
        base_limits: Default::default(),
        world: Default::default(),
        safety: None,
    };
    let run = || {
        let agents = rehearsal::InProcess::boxed(&spec, protocol.planner).unwrap();
        let r = rehearsal::run_protocol(&protocol, agents, None, |_| {}).unwrap();
        assert_eq!(r.base, "floating");
        assert_eq!(r.controller, "whole_body");
        serde_json::to_string(&r.results).unwrap()
    };
    assert_eq!(run(), run());
}
