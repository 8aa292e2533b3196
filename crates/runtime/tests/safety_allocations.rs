//! The safety layer sits between every controller command and the robot, at
//! 500 Hz: after set-up a tick allocates nothing, whatever the limits do
//! (clamped targets, torque limits, a watchdog trip, the stop ramp).
//! (`g1_dds`'s allocation test covers the message and its CRC.)

use g1_model::{JointCommand, RobotState, JOINTS};
use runtime::safety::{Safety, SafetyEvent, SafetyLimits, SafetyMode};

#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

#[test]
fn a_tick_does_not_allocate() {
    let state = RobotState::standing([-2.0, 0.0, 0.76]);
    let mut safety = Safety::new(SafetyLimits::default(), 0.004, 0.0, &state.q).unwrap();
    let mut wild = JointCommand::default();
    for (j, spec) in JOINTS.iter().enumerate() {
        // Far outside the limits, stiff: every limit acts.
        wild.q[j] = spec.upper + 3.0 * (j % 2) as f64 - 1.5;
        wild.kp[j] = 500.0;
        wild.kd[j] = 5.0;
        wild.tau_ff[j] = 1e3;
    }
    let mut out = JointCommand::default();
    let mut events = 0usize;
    let mut count = |_: SafetyEvent| events += 1;
    // Warm-up: the ramp and the first control ticks.
    let mut t = 0.0;
    while safety.mode() != SafetyMode::Control {
        t += 0.002;
        safety.command_arrived(t);
        safety.tick(t, &state, Some(&wild), &mut out, &mut count);
    }
    let (_, n) = alloc_counter::count(|| {
        for k in 0..2000 {
            t += 0.002;
            if k < 1000 {
                safety.command_arrived(t);
            }
            if k == 1500 {
                safety.request_stop(t, &mut count);
            }
            safety.tick(t, &state, Some(&wild), &mut out, &mut count);
        }
    });
    assert_eq!(n, 0, "{n} allocations over 2000 ticks");
    assert!(safety.stopped() && safety.counts().watchdog == 1);
}
