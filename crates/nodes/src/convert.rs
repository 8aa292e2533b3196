//! Between the topic messages and the library types.

use g1_model::{JointCommand, RobotState};
use messages::{JointCommandMsg, MocapFrame, RobotStateMsg};

/// The robot state as the `hitter/robot_state` topic carries it.
pub fn state_message(t: f64, state: &RobotState) -> RobotStateMsg {
    RobotStateMsg {
        t,
        q: state.q,
        dq: state.dq,
        imu_quat_wxyz: state.base_quat_wxyz,
        imu_ang_vel: state.base_ang_vel,
        base_pos: state.base_pos,
        base_quat_wxyz: state.base_quat_wxyz,
        base_valid: true,
    }
}

/// A controller's view of a `hitter/robot_state` message. The topic does not
/// carry the base's linear velocity (a real robot does not measure it; only a
/// critic sees it), so it is zero here.
pub fn state_from_message(m: &RobotStateMsg) -> RobotState {
    RobotState {
        q: m.q,
        dq: m.dq,
        base_quat_wxyz: m.base_quat_wxyz,
        base_ang_vel: m.imu_ang_vel,
        base_pos: m.base_pos,
        base_lin_vel: [0.0; 3],
    }
}

/// A joint command as the `hitter/joint_cmd` topic carries it.
pub fn command_message(t: f64, c: &JointCommand) -> JointCommandMsg {
    JointCommandMsg {
        t,
        q: c.q,
        kp: c.kp,
        kd: c.kd,
        tau_ff: c.tau_ff,
    }
}

/// The PD loop's view of a `hitter/joint_cmd` message.
pub fn command_from_message(m: &JointCommandMsg) -> JointCommand {
    JointCommand {
        q: m.q,
        kp: m.kp,
        kd: m.kd,
        tau_ff: m.tau_ff,
    }
}

/// A mocap frame from a `t,x,y,z` row (NaN or missing: not seen).
pub fn mocap_from_xyz(t: f64, frame: u64, ball: Option<[f64; 3]>) -> MocapFrame {
    MocapFrame {
        t,
        frame,
        ball: ball.unwrap_or([0.0; 3]),
        ball_valid: ball.is_some(),
        base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        ..MocapFrame::default()
    }
}
