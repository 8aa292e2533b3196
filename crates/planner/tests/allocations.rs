//! Zero allocations per frame after set-up: the rally state machine
//! (estimator + prediction + planning, constrained search included).

use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::{BallParams, EstimatorSettings};
use planner::{Frame, PlannerConfig, Rally};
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
fn a_frame_does_not_allocate() {
    let shot = shots(
        &BallParams::default(),
        &SyntheticSettings {
            shots: 1,
            ..Default::default()
        },
    )
    .unwrap()
    .remove(0);
    let frames: Vec<Frame> = shot
        .samples
        .iter()
        .map(|s| Frame {
            t: s.t,
            ball: s.is_valid().then(|| s.p.into()),
            base: Some([-1.8, 0.0, 0.8]),
        })
        .collect();
    for config in [
        PlannerConfig::default(),
        // Tight limits force the feasibility search on every frame.
        PlannerConfig {
            racket_velocity: planner::VelocityLimits {
                min: [0.0, -0.5, 0.0],
                max: [1.2, 0.5, 6.0],
            },
            ..Default::default()
        },
    ] {
        let mut rally = Rally::new(config, EstimatorSettings::default()).unwrap();
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        let mut commands = 0;
        for f in &frames {
            commands += rally.step(f).command.is_ok() as usize;
        }
        let n = ALLOCATIONS.load(Ordering::SeqCst) - before;
        assert_eq!(n, 0, "{n} allocations over {} frames", frames.len());
        assert!(commands > 50, "only {commands} frames had a command");
    }
}
