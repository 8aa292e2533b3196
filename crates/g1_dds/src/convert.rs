//! Between the robot's messages and the runtime's.

use crate::idl::{LowCmd, LowState, ARM_SDK_WEIGHT_SLOT};
use g1_model::{JointCommand, NUM_JOINTS};
use messages::RobotStateMsg;

/// First joint `rt/arm_sdk` controls (waist yaw); 12..=28 are the waist and arms.
pub const ARM_SDK_FIRST_JOINT: usize = 12;

/// The robot state a low state reports (joint q, dq, the IMU); `t` on the
/// runtime's clock, the base pose unknown (mocap adds it).
pub fn state_message(t: f64, low: &LowState) -> RobotStateMsg {
    let mut m = RobotStateMsg {
        t,
        ..RobotStateMsg::default()
    };
    for j in 0..NUM_JOINTS {
        m.q[j] = f64::from(low.motor_state[j].q);
        m.dq[j] = f64::from(low.motor_state[j].dq);
    }
    let imu = &low.imu_state;
    m.imu_quat_wxyz = imu.quaternion.map(f64::from);
    m.imu_ang_vel = imu.gyroscope.map(f64::from);
    m
}

/// The joint angles of a low state, SDK order.
pub fn joint_angles(low: &LowState) -> [f64; NUM_JOINTS] {
    std::array::from_fn(|j| f64::from(low.motor_state[j].q))
}

/// A full-body `rt/lowcmd`: every joint enabled with the command's target,
/// gains and feed-forward; `mode_machine` echoed from the robot; sealed.
pub fn low_cmd(command: &JointCommand, mode_machine: u8) -> LowCmd {
    let mut cmd = LowCmd {
        mode_machine,
        ..LowCmd::default()
    };
    for j in 0..NUM_JOINTS {
        let m = &mut cmd.motor_cmd[j];
        m.mode = 1;
        m.q = command.q[j] as f32;
        m.dq = 0.0;
        m.tau = command.tau_ff[j] as f32;
        m.kp = command.kp[j] as f32;
        m.kd = command.kd[j] as f32;
    }
    cmd.seal();
    cmd
}

/// An `rt/arm_sdk` command: the waist and arm joints of `command`, the
/// blend weight in slot 29 (0 leaves them to Unitree's controller, 1 gives
/// them to us); the legs' slots stay zero (ignored by the robot).
pub fn arm_sdk_cmd(command: &JointCommand, weight: f64, mode_machine: u8) -> LowCmd {
    let mut cmd = low_cmd(command, mode_machine);
    for m in &mut cmd.motor_cmd[..ARM_SDK_FIRST_JOINT] {
        *m = Default::default();
    }
    cmd.motor_cmd[ARM_SDK_WEIGHT_SLOT].q = weight.clamp(0.0, 1.0) as f32;
    cmd.seal();
    cmd
}

/// What a robot does with a `LowCmd_`: the joint command its PD loop runs
/// (`tau = tau + kp (q - q_meas) + kd (dq - dq_meas)`; a disabled motor,
/// mode 0, gets no torque). The velocity target `dq` is dropped: the
/// runtime's PD law damps toward zero velocity, which is what every
/// command of ours asks for.
pub fn command_of(cmd: &LowCmd) -> JointCommand {
    let mut out = JointCommand::default();
    for j in 0..NUM_JOINTS {
        let m = &cmd.motor_cmd[j];
        let on = m.mode != 0;
        out.q[j] = f64::from(m.q);
        out.kp[j] = if on { f64::from(m.kp) } else { 0.0 };
        out.kd[j] = if on { f64::from(m.kd) } else { 0.0 };
        out.tau_ff[j] = if on { f64::from(m.tau) } else { 0.0 };
    }
    out
}

/// The `rt/arm_sdk` blend weight a command carries, clamped to [0, 1]
/// (NaN reads as 0: the joints stay Unitree's).
pub fn arm_sdk_weight(cmd: &LowCmd) -> f64 {
    let w = f64::from(cmd.motor_cmd[ARM_SDK_WEIGHT_SLOT].q);
    if w.is_nan() {
        0.0
    } else {
        w.clamp(0.0, 1.0)
    }
}
