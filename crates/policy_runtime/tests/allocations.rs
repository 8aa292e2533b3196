//! Zero allocations per policy step after loading (observation, MLP, targets).

mod common;

use policy_runtime::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; counting is a side effect.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same layout as given.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr came from System.alloc with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for _ in 0..100 {
            c.step(&state, &task, &mut out).unwrap();
            pd_torque(&out, &state.q, &state.dq, &mut tau);
        }
        assert_eq!(
            ALLOCATIONS.load(Ordering::SeqCst) - before,
            0,
            "{precision:?}"
        );
    }
}
