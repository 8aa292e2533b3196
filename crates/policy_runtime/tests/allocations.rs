//! Zero allocations per policy step after loading (observation, MLP, targets).

mod common;

use policy_runtime::*;
#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

#[test]
fn a_policy_step_does_not_allocate() {
    for precision in [
        WeightPrecision::F32,
        WeightPrecision::F16,
        WeightPrecision::Bf16,
    ] {
        let policy =
            Policy::from_bytes(&common::small_policy(|_| {}), None, precision, "small").unwrap();
        let mut c = MlpPolicy::new(policy, ObsConfig::default()).unwrap();
        let state = RobotState::standing([-1.8, 0.0, 0.76]);
        let task = TaskCommand {
            base_target_xy: [-1.8, 0.0],
            racket_pos: [-1.37, -0.3, 0.2],
            racket_vel: [1.0, 0.0, 0.5],
            time_to_strike: 0.3,
        };
        let mut out = JointCommand::default();
        let mut tau = [0.0; 29];
        c.step(&state, &task, &mut out).unwrap();
        let before = alloc_counter::allocations();
        for _ in 0..100 {
            c.step(&state, &task, &mut out).unwrap();
            pd_torque(&out, &state.q, &state.dq, &mut tau);
        }
        assert_eq!(alloc_counter::allocations() - before, 0, "{precision:?}");
    }
}

#[test]
fn a_locomotion_policy_step_does_not_allocate() {
    use policy_runtime::locomotion::{HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME, LOCOMOTION_DT};
    // A 100 -> 16 -> 29 MLP with holosoma's metadata (JSON lists) and sidecar.
    let bytes = common::small_policy(|m| {
        let g = m.graph.as_mut().unwrap();
        g.initializer[0] = common::tensor(
            "w0",
            &[16, 100],
            (0..1600).map(|i| ((i % 13) as f32 - 6.0) * 0.01).collect(),
        );
        g.input = vec![common::value("obs", 100)];
        m.metadata_props.clear();
    });
    let props: Vec<(String, String)> = vec![
        (
            "dof_names".into(),
            format!("{:?}", g1_model::JOINTS.map(|j| j.name)),
        ),
        ("kp".into(), format!("{:?}", g1_model::JOINTS.map(|j| j.kp))),
        ("kd".into(), format!("{:?}", g1_model::JOINTS.map(|j| j.kd))),
    ];
    let meta = PolicyMetadata::resolve(
        &props,
        Some((HOLOSOMA_SIDECAR, HOLOSOMA_SIDECAR_NAME)),
        "small",
    )
    .unwrap();
    let policy = Policy::from_bytes(&bytes, Some(meta), WeightPrecision::F32, "small").unwrap();
    let mut legs = LocomotionPolicy::new(policy, LOCOMOTION_DT).unwrap();
    let state = RobotState::standing([-1.8, 0.0, 0.76]);
    let mut out = JointCommand::default();
    legs.step(&state, [0.3, 0.0, 0.0], &mut out).unwrap();
    let before = alloc_counter::allocations();
    for i in 0..100 {
        let cmd = if i % 10 < 5 {
            [0.3, -0.1, 0.2]
        } else {
            [0.0; 3]
        };
        legs.step(&state, cmd, &mut out).unwrap();
    }
    assert_eq!(alloc_counter::allocations() - before, 0);
    assert!(out.q.iter().all(|q| q.is_finite()));
    assert_eq!(legs.observation().len(), 100);
}
