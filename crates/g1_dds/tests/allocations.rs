//! The bridge's per-tick message work allocates nothing: the robot state from
//! a low state, a `LowCmd_` (full body or `rt/arm_sdk`) from a joint command,
//! and its CRC over the C++ layout (packed on the stack), checked and sealed.

use g1_dds::convert::{arm_sdk_cmd, command_of, low_cmd, state_message};
use g1_dds::idl::LowState;
use g1_model::JointCommand;

#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

#[test]
fn messages_and_crcs_do_not_allocate() {
    let mut low = LowState {
        mode_machine: 5,
        ..LowState::default()
    };
    low.seal();
    let command = JointCommand::default();
    let (ok, n) = alloc_counter::count(|| {
        let mut ok = true;
        for k in 0..500 {
            let state = state_message(k as f64 * 0.002, &low);
            let full = low_cmd(&command, low.mode_machine);
            let arm = arm_sdk_cmd(&command, 0.5, low.mode_machine);
            ok &= low.crc_ok() && full.crc_ok() && arm.crc_ok();
            ok &= (command_of(&full).q[3] - command.q[3]).abs() < 1e-6 && state.q[0] == 0.0;
            low.tick = k;
            low.seal();
        }
        ok
    });
    assert!(ok);
    assert_eq!(n, 0, "{n} allocations over 500 ticks");
}
