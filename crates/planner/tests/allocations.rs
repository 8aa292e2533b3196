//! Zero allocations per frame after set-up: the rally state machine
//! (estimator + prediction + planning, constrained search included).

use ball_model::synthetic::{shots, SyntheticSettings};
use ball_model::{BallParams, EstimatorSettings};
use planner::{Frame, PlannerConfig, Rally};
#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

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
        let before = alloc_counter::allocations();
        let mut commands = 0;
        for f in &frames {
            commands += rally.step(f).command.is_ok() as usize;
        }
        let n = alloc_counter::allocations() - before;
        assert_eq!(n, 0, "{n} allocations over {} frames", frames.len());
        assert!(commands > 50, "only {commands} frames had a command");
    }
}
