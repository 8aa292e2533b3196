//! Observation layouts as data: holosoma's locomotion layout built from its
//! sidecar against an observation written by hand from holosoma's published
//! code (no weights needed).

use g1_model::{JOINTS, NUM_JOINTS};
use policy_runtime::locomotion::{HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME};
use policy_runtime::*;

/// The ONNX file's own metadata_props, as holosoma writes them (JSON lists).
fn holosoma_props() -> Vec<(String, String)> {
    vec![
        ("dof_names".into(), format!("{:?}", JOINTS.map(|j| j.name))),
        ("kp".into(), format!("{:?}", JOINTS.map(|j| j.kp))),
        ("kd".into(), format!("{:?}", JOINTS.map(|j| j.kd))),
        (
            "command_ranges".into(),
            r#"{"lin_vel_x": [-1.0, 1.0]}"#.into(),
        ),
    ]
}

fn holosoma_builder() -> ObservationBuilder {
    let m = PolicyMetadata::resolve(
        &holosoma_props(),
        Some((HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME)),
        "ppo_g1_29dof.onnx",
    )
    .unwrap();
    let order = m.validate(NUM_JOINTS).unwrap();
    let layout = ObsLayout::from_specs(m.observation.as_deref().unwrap(), &m.source).unwrap();
    let default_q = std::array::from_fn(|i| m.default_joint_pos[i]);
    ObservationBuilder::new(ObsConfig::default(), order, default_q).with_layout(layout)
}

#[test]
fn holosoma_layout_matches_a_hand_built_observation() {
    let b = holosoma_builder();
    assert_eq!(b.actor_dim(), 100);
    // A tilted, turning robot with every joint off its default pose.
    let mut state = RobotState::standing([-1.8, 0.1, 0.74]);
    let (w, x, y, z) = (0.97f64, 0.05, -0.12, 0.2);
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    state.base_quat_wxyz = [w, x, y, z];
    state.base_ang_vel = [0.3, -0.7, 1.1];
    for (j, spec) in JOINTS.iter().enumerate() {
        state.q[j] = spec.default_q + 0.01 * (j as f64 - 14.0);
        state.dq[j] = 0.3 * (j as f64).sin();
    }
    let prev: Vec<f32> = (0..NUM_JOINTS).map(|i| 0.1 * i as f32 - 1.0).collect();
    let command = [0.4, -0.2, 0.5];
    let phase = [0.7, -2.4];
    let task = TaskCommand {
        base_target_xy: [0.0; 2],
        racket_pos: [0.0; 3],
        racket_vel: [0.0; 3],
        time_to_strike: -1.0,
    };
    let mut out = vec![0.0f32; 100];
    b.write(
        &ObsInputs {
            state: &state,
            task: &task,
            velocity_command: command,
            phase,
            prev_action: &prev,
        },
        &mut out,
    )
    .unwrap();

    // holosoma: terms in sorted order of their names, each times its scale
    // (config_values/observation.py loco_g1_29dof); SDK joint order;
    // projected gravity = quat_rotate_inverse(q, (0, 0, -1)).
    let holosoma_default = [
        -0.312, 0.0, 0.0, 0.669, -0.363, 0.0, -0.312, 0.0, 0.0, 0.669, -0.363, 0.0, 0.0, 0.0, 0.0,
        0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0, 0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
    ];
    let gravity = [
        -2.0 * (x * z - w * y),
        -2.0 * (y * z + w * x),
        -(1.0 - 2.0 * (x * x + y * y)),
    ];
    let mut expected: Vec<f64> = Vec::new();
    expected.extend(prev.iter().map(|a| *a as f64)); // actions
    expected.extend(state.base_ang_vel.map(|v| 0.25 * v)); // base_ang_vel
    expected.push(command[2]); // command_ang_vel
    expected.extend(&command[..2]); // command_lin_vel
    expected.extend(phase.map(f64::cos)); // cos_phase
    expected.extend((0..NUM_JOINTS).map(|j| state.q[j] - holosoma_default[j])); // dof_pos
    expected.extend(state.dq.map(|v| 0.05 * v)); // dof_vel
    expected.extend(gravity); // projected_gravity
    expected.extend(phase.map(f64::sin)); // sin_phase
    assert_eq!(expected.len(), 100);
    for (i, (got, want)) in out.iter().zip(&expected).enumerate() {
        assert!(
            (*got as f64 - want).abs() < 1e-6,
            "slot {i} ({}): {got} vs {want}",
            b.actor_names()[i]
        );
    }
}

#[test]
fn hitter_layout_is_unchanged_by_the_move_to_data() {
    // The 104-float actor observation through the layout: the first terms
    // by hand for an upright robot.
    let b = ObservationBuilder::isaac_g1(ObsConfig::default());
    assert_eq!(b.actor_dim(), ACTOR_DIM);
    let state = RobotState::standing([-1.8, 0.0, 0.76]);
    let task = TaskCommand {
        base_target_xy: [-1.6, 0.2],
        racket_pos: [-1.37, -0.3, 0.2],
        racket_vel: [1.0, 0.0, 0.5],
        time_to_strike: 0.3,
    };
    let mut out = vec![0.0f32; ACTOR_DIM];
    b.actor(&state, &task, &[0.0; NUM_JOINTS], &mut out)
        .unwrap();
    let head = [0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.2, 0.2];
    for (i, want) in head.iter().enumerate() {
        assert!((out[i] as f64 - want).abs() < 1e-6, "slot {i}: {}", out[i]);
    }
    assert!((out[10] as f64 - 0.43).abs() < 1e-6);
    assert!((out[16] as f64 - 0.3).abs() < 1e-6);
}

#[test]
fn json_list_metadata_needs_the_sidecar_for_what_it_lacks() {
    let e = PolicyMetadata::resolve(&holosoma_props(), None, "ppo.onnx").unwrap_err();
    assert!(e.to_string().contains("default_joint_pos"), "{e}");
    let m = PolicyMetadata::from_props(
        &[
            ("joint_names".into(), JOINTS.map(|j| j.name).join(",")),
            ("kp".into(), format!("{:?}", JOINTS.map(|j| j.kp))),
            ("joint_damping".into(), "[1, 2]".into()),
            ("default_joint_pos".into(), "0".into()),
            ("action_scale".into(), "0.5".into()),
        ],
        "mixed",
    )
    .unwrap();
    assert_eq!(m.joint_damping, vec![1.0, 2.0]);
    assert_eq!(m.joint_stiffness[3], JOINTS[3].kp);
    assert!(
        m.validate(NUM_JOINTS).is_err(),
        "2 damping values for 29 joints"
    );
}
