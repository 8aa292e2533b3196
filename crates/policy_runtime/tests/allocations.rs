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
