//! Observation layout, joint remapping, PD, controllers and malformed files.
// Index loops over the joint table read closest to the fact sheet here.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

mod common;

use common::*;
use g1_model::{ISAAC_TO_SDK, JOINTS, NUM_JOINTS};
use policy_runtime::*;

fn state() -> RobotState {
    let mut s = RobotState::standing([-1.8, 0.1, 0.76]);
    for k in 0..NUM_JOINTS {
        s.q[k] = JOINTS[k].default_q + 0.01 * k as f64;
        s.dq[k] = 0.1 * k as f64;
    }
    s.base_ang_vel = [0.1, 0.2, 0.3];
    s
}

fn task() -> TaskCommand {
    TaskCommand {
        base_target_xy: [-1.7, -0.2],
        racket_pos: [-1.37, -0.3, 0.25],
        racket_vel: [1.5, 0.1, 0.4],
        time_to_strike: 0.42,
    }
}

#[test]
fn every_actor_slot_is_at_its_documented_index() {
    let b = ObservationBuilder::isaac_g1(ObsConfig::default());
    let prev: Vec<f32> = (0..29).map(|i| i as f32 * 0.5).collect();
    let mut o = vec![0.0f32; ACTOR_DIM];
    b.actor(&state(), &task(), &prev, &mut o).unwrap();
    let close =
        |i: usize, v: f64| assert!((o[i] as f64 - v).abs() < 1e-6, "slot {i}: {} vs {v}", o[i]);
    close(0, 0.1);
    close(2, 0.3);
    close(5, -1.0); // projected gravity z of an upright base
    close(6, 1.0); // forward x
    close(7, 0.0);
    close(8, -1.7 + 1.8);
    close(9, -0.2 - 0.1);
    close(10, -1.37 + 1.8);
    close(12, 0.25 - 0.76);
    close(13, 1.5);
    close(16, 0.42);
    for i in 0..NUM_JOINTS {
        let k = ISAAC_TO_SDK[i];
        close(17 + i, 0.01 * k as f64); // relative to the default pose, policy order
        close(46 + i, 0.1 * k as f64);
        close(75 + i, i as f64 * 0.5);
    }
    let names = b.actor_names();
    assert_eq!(names.len(), ACTOR_DIM);
    assert_eq!(names[0], "base_ang_vel.x");
    assert_eq!(names[16], "time_to_strike");
    assert_eq!(names[17], "joint_pos[left_hip_pitch_joint]");
    assert_eq!(names[19], "joint_pos[waist_yaw_joint]");
    assert_eq!(names[103], "actions[right_wrist_yaw_joint]");
    assert_eq!(b.critic_names().len(), b.critic_dim());
}

#[test]
fn projected_gravity_follows_the_base_tilt() {
    let b = ObservationBuilder::isaac_g1(ObsConfig::default());
    let mut s = state();
    // Rolled 90° about x: in the base frame gravity (R^T (0, 0, -1)) points along -y.
    let h = std::f64::consts::FRAC_PI_4;
    s.base_quat_wxyz = [h.cos(), h.sin(), 0.0, 0.0];
    let mut o = vec![0.0f32; ACTOR_DIM];
    b.actor(&s, &task(), &[0.0; 29], &mut o).unwrap();
    assert!(
        (o[3] - 0.0).abs() < 1e-6 && (o[4] + 1.0).abs() < 1e-6 && o[5].abs() < 1e-6,
        "{:?}",
        &o[3..6]
    );
}

#[test]
fn scales_and_clips_apply_per_term() {
    let mut c = ObsConfig::default();
    c.joint_vel = policy_runtime::obs::Term {
        scale: 0.05,
        clip: Some(0.1),
    };
    c.base_ang_vel.scale = 0.25;
    let b = ObservationBuilder::isaac_g1(c);
    let mut o = vec![0.0f32; ACTOR_DIM];
    b.actor(&state(), &task(), &[0.0; 29], &mut o).unwrap();
    assert!((o[0] - 0.025).abs() < 1e-7);
    assert!(o[46..75].iter().all(|v| v.abs() <= 0.1 + 1e-7));
    assert!(
        (o[74] - 0.1).abs() < 1e-7,
        "right wrist yaw dq 2.8*0.05 clipped to 0.1"
    );
}

#[test]
fn bad_state_is_an_error_not_a_nan() {
    let b = ObservationBuilder::isaac_g1(ObsConfig::default());
    let mut o = vec![0.0f32; ACTOR_DIM];
    let mut s = state();
    s.q[3] = f64::NAN;
    assert!(matches!(
        b.actor(&s, &task(), &[0.0; 29], &mut o),
        Err(PolicyError::NonFinite(_))
    ));
    assert!(b.actor(&state(), &task(), &[0.0; 28], &mut o).is_err());
    assert!(b
        .actor(&state(), &task(), &[0.0; 29], &mut o[..100])
        .is_err());
}

#[test]
fn actions_are_remapped_scaled_and_clamped() {
    let to_sdk = ISAAC_TO_SDK;
    let map = ActionMap::new(
        g1_model::JointOrder::isaac(),
        to_sdk.map(|k| JOINTS[k].default_q),
        to_sdk.map(|k| JOINTS[k].action_scale),
    );
    let mut q = [0.0; NUM_JOINTS];
    let mut a = [0.0f32; NUM_JOINTS];
    a[2] = 1.0; // policy joint 2 = waist_yaw = SDK 12
    map.targets(&a, &mut q).unwrap();
    for k in 0..NUM_JOINTS {
        let expect = JOINTS[k].default_q
            + if k == 12 {
                JOINTS[12].action_scale
            } else {
                0.0
            };
        assert!((q[k] - expect).abs() < 1e-12, "motor {k}");
    }
    a[2] = 1e6;
    map.targets(&a, &mut q).unwrap();
    assert_eq!(q[12], JOINTS[12].upper);
    a[2] = f32::NAN;
    assert!(map.targets(&a, &mut q).is_err());
}

#[test]
fn pd_torque_is_clamped_to_the_effort_limits() {
    let mut cmd = JointCommand::default();
    cmd.kp = JOINTS.map(|j| j.kp);
    cmd.kd = JOINTS.map(|j| j.kd);
    let q = JOINTS.map(|j| j.default_q);
    let mut dq = [0.0; NUM_JOINTS];
    let mut tau = [0.0; NUM_JOINTS];
    pd_torque(&cmd, &q, &dq, &mut tau);
    assert!(tau.iter().all(|t| t.abs() < 1e-12));
    cmd.q[3] += 0.1;
    dq[3] = 1.0;
    pd_torque(&cmd, &q, &dq, &mut tau);
    assert!((tau[3] - (JOINTS[3].kp * 0.1 - JOINTS[3].kd)).abs() < 1e-9);
    cmd.q[20] += 10.0;
    pd_torque(&cmd, &q, &dq, &mut tau);
    assert_eq!(tau[20], JOINTS[20].effort);
    cmd.q[21] = f64::NAN;
    pd_torque(&cmd, &q, &dq, &mut tau);
    assert_eq!(tau[21], 0.0, "a NaN target must not become a torque");
}

#[test]
fn damping_holds_position_with_zero_stiffness() {
    let mut d = Damping::new(2.0);
    let mut out = JointCommand::default();
    d.step(&state(), &task(), &mut out).unwrap();
    assert_eq!(out.q, state().q);
    assert!(out.kp.iter().all(|k| *k == 0.0));
    assert!((out.kd[0] - 2.0 * JOINTS[0].kd).abs() < 1e-12);
}

#[test]
fn the_mlp_policy_drives_sdk_joints_with_remapped_gains() {
    let policy =
        Policy::from_bytes(&small_policy(|_| {}), None, WeightPrecision::F32, "small").unwrap();
    assert_eq!(policy.joint_order().sdk_indices(), &ISAAC_TO_SDK);
    let mut c = MlpPolicy::new(policy, ObsConfig::default()).unwrap();
    let mut out = JointCommand::default();
    c.reset(&state());
    c.step(&state(), &task(), &mut out).unwrap();
    for k in 0..NUM_JOINTS {
        assert!((out.kp[k] - JOINTS[k].kp).abs() < 1e-9, "kp of motor {k}");
        assert!(out.q[k] >= JOINTS[k].lower && out.q[k] <= JOINTS[k].upper);
    }
    assert!(c.last_action().iter().any(|a| *a != 0.0));
}

#[test]
fn an_observation_layout_mismatch_is_refused() {
    let bytes = small_policy(|m| {
        m.metadata_props
            .retain(|p| p.key.as_deref() != Some("observation_names"));
        m.metadata_props
            .push(policy_runtime::onnx_proto::StringStringEntryProto {
                key: Some("observation_names".into()),
                value: Some("joint_pos,joint_vel,actions".into()),
            });
    });
    let policy = Policy::from_bytes(&bytes, None, WeightPrecision::F32, "p.onnx").unwrap();
    let err = MlpPolicy::new(policy, ObsConfig::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("observation layout mismatch") && err.contains("p.onnx"),
        "{err}"
    );
}

fn load_err(bytes: Vec<u8>) -> String {
    Policy::from_bytes(&bytes, None, WeightPrecision::F32, "bad.onnx")
        .unwrap_err()
        .to_string()
}

#[test]
fn malformed_files_give_clear_errors() {
    let unknown = load_err(small_policy(|m| {
        m.graph.as_mut().unwrap().node[1].op_type = Some("Softplus".into())
    }));
    assert!(
        unknown.contains("`Softplus`") && unknown.contains("bad.onnx"),
        "{unknown}"
    );
    let missing = load_err(small_policy(|m| {
        m.metadata_props
            .retain(|p| p.key.as_deref() != Some("action_scale"))
    }));
    assert!(missing.contains("missing `action_scale`"), "{missing}");
    let size = load_err(small_policy(|m| {
        m.graph.as_mut().unwrap().initializer[2] = tensor("w1", &[29, 15], vec![0.0; 29 * 15])
    }));
    assert!(size.contains("expects 15 inputs but receives 16"), "{size}");
    let opset = load_err(small_policy(|m| m.opset_import[0].version = Some(7)));
    assert!(opset.contains("opset 7"), "{opset}");
    let twice = load_err(small_policy(|m| {
        let p = &mut m.metadata_props[0];
        p.value = Some(
            p.value
                .as_ref()
                .unwrap()
                .replace("right_hip_pitch_joint", "left_hip_pitch_joint"),
        );
    }));
    assert!(twice.contains("appears twice"), "{twice}");
    let gains = load_err(small_policy(|m| {
        let p = &mut m.metadata_props[1];
        p.value = Some(p.value.as_ref().unwrap().replacen("40.1792", "-3", 1));
    }));
    assert!(gains.contains("stiffness -3"), "{gains}");
    let pose = load_err(small_policy(|m| {
        let p = &mut m.metadata_props[3];
        p.value = Some(p.value.as_ref().unwrap().replacen("-0.312", "-3.5", 1));
    }));
    assert!(pose.contains("outside"), "{pose}");
    assert!(load_err(vec![0xff, 0xff, 0x01]).contains("not an ONNX model"));
}

#[test]
fn sidecar_metadata_replaces_the_props() {
    let dir = std::env::temp_dir().join(format!("hitter-sidecar-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let names: Vec<String> = ISAAC_TO_SDK
        .iter()
        .map(|&k| format!("\"{}\"", JOINTS[k].name))
        .collect();
    let list = |f: &dyn Fn(usize) -> f64| {
        ISAAC_TO_SDK
            .iter()
            .map(|&k| f(k).to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let text = format!(
        "joint_names = [{}]\njoint_stiffness = [{}]\njoint_damping = [{}]\ndefault_joint_pos = [{}]\naction_scale = \"0.25\"\n",
        names.join(", "),
        list(&|k| JOINTS[k].kp),
        list(&|k| JOINTS[k].kd),
        list(&|k| JOINTS[k].default_q),
    );
    let side = dir.join("meta.toml");
    std::fs::write(&side, text).unwrap();
    let meta = PolicyMetadata::from_toml_file(&side).unwrap();
    assert_eq!(meta.action_scale, vec![0.25; 29]);
    let bytes = small_policy(|m| m.metadata_props.clear());
    let p = Policy::from_bytes(&bytes, Some(meta), WeightPrecision::F32, "x").unwrap();
    assert_eq!(p.joint_order().sdk_indices(), &ISAAC_TO_SDK);
    std::fs::remove_dir_all(dir).ok();
}

/// Issue 23: dims whose product passes 2^64 (or that are negative) made
/// `a * b` wrap in dense_weights and panicked or aborted every command that
/// loads a policy. They are refused before they size anything.
#[test]
fn issue_23_weight_dims_past_usize_are_refused_not_a_panic() {
    for (dims, trans_b) in [
        (vec![2, i64::MIN], 0),
        (vec![i64::MIN, 2], 1),
        (vec![1 << 32, 1 << 32], 1),
        (vec![-16, -104], 1),
        (vec![0, 104], 1),
    ] {
        let text = load_err(small_policy(|m| {
            let g = m.graph.as_mut().unwrap();
            g.initializer[0] = tensor("w0", &dims, vec![0.5; 16 * 104]);
            g.node[0].attribute[0].i = Some(trans_b);
        }));
        assert!(
            text.contains("must be positive") || text.contains("values for dims"),
            "{dims:?}: {text}"
        );
    }
}

/// Issue 23: a NaN weight passed validation and came out of Elu/Relu as 0, so
/// `policy run` printed finite actions where onnxruntime gives NaN.
#[test]
fn issue_23_nan_or_infinite_weights_are_refused() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let text = load_err(small_policy(|m| {
            let mut w = vec![0.01; 16 * 104];
            w[77] = bad;
            m.graph.as_mut().unwrap().initializer[0] = tensor("w0", &[16, 104], w);
        }));
        assert!(
            text.contains("`w0`") && text.contains("value 77") && text.contains("finite"),
            "{text}"
        );
    }
}
