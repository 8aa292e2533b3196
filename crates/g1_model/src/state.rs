//! The robot's plain state and command types, in SDK motor order: what a
//! simulator or a robot bridge reports and what a controller sends back. Every
//! crate that moves the robot (the simulator, the controllers, the bridges)
//! uses these, so none of them needs another's.

use crate::{JOINTS, NUM_JOINTS};

/// Robot state as a controller sees it (SDK joint order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Joint angles, rad.
    pub q: [f64; NUM_JOINTS],
    /// Joint rates, rad/s.
    pub dq: [f64; NUM_JOINTS],
    /// Base (pelvis) orientation in the world, quaternion w, x, y, z.
    pub base_quat_wxyz: [f64; 4],
    /// Base angular velocity in the base frame (IMU gyro), rad/s.
    pub base_ang_vel: [f64; 3],
    /// Base position in the world (table frame), m.
    pub base_pos: [f64; 3],
    /// Base linear velocity in the world, m/s (privileged: critic only).
    pub base_lin_vel: [f64; 3],
}

impl RobotState {
    /// The base orientation as a unit quaternion (normalised).
    pub fn base_rotation(&self) -> nalgebra::UnitQuaternion<f64> {
        let [w, x, y, z] = self.base_quat_wxyz;
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    }

    /// Standing still in the default pose at `base_pos`, facing +x.
    pub fn standing(base_pos: [f64; 3]) -> Self {
        Self {
            q: JOINTS.map(|j| j.default_q),
            dq: [0.0; NUM_JOINTS],
            base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            base_ang_vel: [0.0; 3],
            base_pos,
            base_lin_vel: [0.0; 3],
        }
    }
}

/// What goes to the robot or simulator each control step (SDK order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCommand {
    /// Position targets, rad.
    pub q: [f64; NUM_JOINTS],
    /// Stiffness, N·m/rad.
    pub kp: [f64; NUM_JOINTS],
    /// Damping, N·m·s/rad.
    pub kd: [f64; NUM_JOINTS],
    /// Feed-forward torque, N·m.
    pub tau_ff: [f64; NUM_JOINTS],
}

impl Default for JointCommand {
    /// The default pose with zero gains: commands nothing.
    fn default() -> Self {
        Self {
            q: JOINTS.map(|j| j.default_q),
            kp: [0.0; NUM_JOINTS],
            kd: [0.0; NUM_JOINTS],
            tau_ff: [0.0; NUM_JOINTS],
        }
    }
}
