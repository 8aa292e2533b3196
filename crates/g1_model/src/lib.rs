//! # g1_model
//!
//! The Unitree G1 29-DoF (rev 1.0) joint table in the **Unitree SDK motor
//! order** (`LowCmd_.motor_cmd[i]`, the same as the URDF file order and the
//! MuJoCo joint order), written from the official figures collected in
//! `shared/robots/g1/SOURCE.md`:
//!
//! - position limits, velocity and effort limits: `g1_29dof_rev_1_0.urdf`;
//! - PD gains `kp`, `kd` and action scales: BeyondMimic (`whole_body_tracking`
//!   `robots/g1.py`: 10 Hz natural frequency, damping ratio 2 on the
//!   actuator armatures; `action_scale = 0.25 effort / kp`);
//! - the default (standing, knees bent) pose: BeyondMimic's `init_state`.
//!
//! [`ISAAC_TO_SDK`] maps the breadth-first joint order of Isaac-Lab-trained
//! policies to the SDK order. [`description`] reads the robot's URDF
//! (the project's own, embedded, or any other) and computes forward kinematics.

// The limits are the URDF's rounded figures (0.5236, 1.0472, ...), kept as written
// rather than replaced by π fractions they only approximate.
#![allow(clippy::approx_constant)]

pub mod description;
mod order;
mod state;

pub use order::{JointOrder, JointOrderError, SdkJoint};
pub use state::{JointCommand, RobotState};

/// One actuated joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSpec {
    /// URDF joint name.
    pub name: &'static str,
    /// Rotation axis in the child link frame.
    pub axis: [f64; 3],
    /// Position limits, rad.
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit, rad/s.
    pub velocity: f64,
    /// Effort limit, N·m.
    pub effort: f64,
    /// PD stiffness, N·m/rad (BeyondMimic).
    pub kp: f64,
    /// PD damping, N·m·s/rad (BeyondMimic).
    pub kd: f64,
    /// Action scale, rad per unit action (BeyondMimic).
    pub action_scale: f64,
    /// Default joint position (standing pose), rad.
    pub default_q: f64,
}

/// Number of actuated joints.
pub const NUM_JOINTS: usize = 29;

/// The G1's joints in SDK motor order.
pub const JOINTS: [JointSpec; NUM_JOINTS] = [
    JointSpec {
        name: "left_hip_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -2.5307,
        upper: 2.8798,
        velocity: 32.0,
        effort: 88.0,
        kp: 40.1792,
        kd: 2.5579,
        action_scale: 0.547546,
        default_q: -0.312,
    },
    JointSpec {
        name: "left_hip_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -0.5236,
        upper: 2.9671,
        velocity: 20.0,
        effort: 139.0,
        kp: 99.0984,
        kd: 6.3088,
        action_scale: 0.350661,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_hip_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -2.7576,
        upper: 2.7576,
        velocity: 32.0,
        effort: 88.0,
        kp: 40.1792,
        kd: 2.5579,
        action_scale: 0.547546,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_knee_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -0.087267,
        upper: 2.8798,
        velocity: 20.0,
        effort: 139.0,
        kp: 99.0984,
        kd: 6.3088,
        action_scale: 0.350661,
        default_q: 0.669,
    },
    JointSpec {
        name: "left_ankle_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -0.87267,
        upper: 0.5236,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: -0.363,
    },
    JointSpec {
        name: "left_ankle_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -0.2618,
        upper: 0.2618,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_hip_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -2.5307,
        upper: 2.8798,
        velocity: 32.0,
        effort: 88.0,
        kp: 40.1792,
        kd: 2.5579,
        action_scale: 0.547546,
        default_q: -0.312,
    },
    JointSpec {
        name: "right_hip_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -2.9671,
        upper: 0.5236,
        velocity: 20.0,
        effort: 139.0,
        kp: 99.0984,
        kd: 6.3088,
        action_scale: 0.350661,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_hip_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -2.7576,
        upper: 2.7576,
        velocity: 32.0,
        effort: 88.0,
        kp: 40.1792,
        kd: 2.5579,
        action_scale: 0.547546,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_knee_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -0.087267,
        upper: 2.8798,
        velocity: 20.0,
        effort: 139.0,
        kp: 99.0984,
        kd: 6.3088,
        action_scale: 0.350661,
        default_q: 0.669,
    },
    JointSpec {
        name: "right_ankle_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -0.87267,
        upper: 0.5236,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: -0.363,
    },
    JointSpec {
        name: "right_ankle_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -0.2618,
        upper: 0.2618,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "waist_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -2.618,
        upper: 2.618,
        velocity: 32.0,
        effort: 88.0,
        kp: 40.1792,
        kd: 2.5579,
        action_scale: 0.547546,
        default_q: 0.0,
    },
    JointSpec {
        name: "waist_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -0.52,
        upper: 0.52,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "waist_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -0.52,
        upper: 0.52,
        velocity: 37.0,
        effort: 50.0,
        kp: 28.5012,
        kd: 1.8144,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_shoulder_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -3.0892,
        upper: 2.6704,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.2,
    },
    JointSpec {
        name: "left_shoulder_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -1.5882,
        upper: 2.2515,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.2,
    },
    JointSpec {
        name: "left_shoulder_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -2.618,
        upper: 2.618,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_elbow_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -1.0472,
        upper: 2.0944,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.6,
    },
    JointSpec {
        name: "left_wrist_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -1.972222054,
        upper: 1.972222054,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_wrist_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -1.614429558,
        upper: 1.614429558,
        velocity: 22.0,
        effort: 5.0,
        kp: 16.7783,
        kd: 1.0681,
        action_scale: 0.074501,
        default_q: 0.0,
    },
    JointSpec {
        name: "left_wrist_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -1.614429558,
        upper: 1.614429558,
        velocity: 22.0,
        effort: 5.0,
        kp: 16.7783,
        kd: 1.0681,
        action_scale: 0.074501,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_shoulder_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -3.0892,
        upper: 2.6704,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.2,
    },
    JointSpec {
        name: "right_shoulder_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -2.2515,
        upper: 1.5882,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: -0.2,
    },
    JointSpec {
        name: "right_shoulder_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -2.618,
        upper: 2.618,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_elbow_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -1.0472,
        upper: 2.0944,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.6,
    },
    JointSpec {
        name: "right_wrist_roll_joint",
        axis: [1.0, 0.0, 0.0],
        lower: -1.972222054,
        upper: 1.972222054,
        velocity: 37.0,
        effort: 25.0,
        kp: 14.2506,
        kd: 0.9072,
        action_scale: 0.438577,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_wrist_pitch_joint",
        axis: [0.0, 1.0, 0.0],
        lower: -1.614429558,
        upper: 1.614429558,
        velocity: 22.0,
        effort: 5.0,
        kp: 16.7783,
        kd: 1.0681,
        action_scale: 0.074501,
        default_q: 0.0,
    },
    JointSpec {
        name: "right_wrist_yaw_joint",
        axis: [0.0, 0.0, 1.0],
        lower: -1.614429558,
        upper: 1.614429558,
        velocity: 22.0,
        effort: 5.0,
        kp: 16.7783,
        kd: 1.0681,
        action_scale: 0.074501,
        default_q: 0.0,
    },
];

/// `ISAAC_TO_SDK[i]`: the SDK index of Isaac Lab policy joint `i`.
pub const ISAAC_TO_SDK: [usize; NUM_JOINTS] = [
    0, 6, 12, 1, 7, 13, 2, 8, 14, 3, 9, 15, 22, 4, 10, 16, 23, 5, 11, 17, 24, 18, 25, 19, 26, 20,
    27, 21, 28,
];

/// Racket face centre in the `right_wrist_yaw_link` frame, m: the hand is
/// 0.0415 m beyond the wrist, the grip ~0.1 m, the blade centre 0.075 m further.
pub const RACKET_OFFSET: [f64; 3] = [0.2, 0.0, 0.0];

/// Racket frame orientation in the `right_wrist_yaw_link` frame, URDF
/// roll-pitch-yaw, rad: face normal (racket z) along link +y, grip (racket x)
/// back toward the wrist (link -x).
pub const RACKET_RPY: [f64; 3] = [std::f64::consts::FRAC_PI_2, 0.0, std::f64::consts::PI];

/// Mass of the racket, kg, taken as a point at the face centre.
pub const RACKET_MASS: f64 = 0.15;

/// SDK index of the joint that carries the racket.
pub const RIGHT_WRIST_YAW: usize = 28;

/// The joint names in SDK order.
pub fn joint_names() -> [&'static str; NUM_JOINTS] {
    JOINTS.map(|j| j.name)
}

/// The SDK index of a joint name.
pub fn index_of(name: &str) -> Option<usize> {
    JOINTS.iter().position(|j| j.name == name)
}

/// The joint names in Isaac Lab (breadth-first) order.
pub fn isaac_joint_names() -> [&'static str; NUM_JOINTS] {
    ISAAC_TO_SDK.map(|i| JOINTS[i].name)
}

/// Rotor armature of joint `sdk` (SDK order), kg m² (SOURCE.md §4,
/// BeyondMimic's values): 5020, 7520-14, 7520-22 and 4010 motors; the waist
/// roll/pitch and ankles use two 5020s through a linkage.
pub fn armature(sdk: usize) -> f64 {
    const A5020: f64 = 0.003609725;
    const A7520_14: f64 = 0.01017752;
    const A7520_22: f64 = 0.025101925;
    const A4010: f64 = 0.00425;
    match sdk {
        0 | 2 | 6 | 8 | 12 => A7520_14,
        1 | 3 | 7 | 9 => A7520_22,
        4 | 5 | 10 | 11 | 13 | 14 => 2.0 * A5020,
        20 | 21 | 27 | 28 => A4010,
        _ => A5020,
    }
}

/// Stiffness of BeyondMimic's real-robot standby controller (SDK order), N·m/rad
/// (`motion_tracking_controller/config/g1/controllers.yaml`): the gains the
/// robot holds its default pose with before and after a policy runs. The
/// training gains in [`JOINTS`] are softer: a policy offsets its targets to
/// carry the body's weight, a fixed target at those gains lets the knees and
/// waist sag.
pub const STANDBY_KP: [f64; NUM_JOINTS] = [
    350.0, 200.0, 200.0, 300.0, 300.0, 150.0, // left leg
    350.0, 200.0, 200.0, 300.0, 300.0, 150.0, // right leg
    200.0, 200.0, 200.0, // waist
    40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, // left arm
    40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, // right arm
];

/// Damping of the standby controller (SDK order), N·m·s/rad.
pub const STANDBY_KD: [f64; NUM_JOINTS] = [
    5.0, 5.0, 5.0, 10.0, 5.0, 5.0, // left leg
    5.0, 5.0, 5.0, 10.0, 5.0, 5.0, // right leg
    5.0, 5.0, 5.0, // waist
    3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, // left arm
    3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, // right arm
];

/// Pelvis height of the default standing pose above the floor, m (BeyondMimic init: 0.76).
pub const STANDING_PELVIS_Z: f64 = 0.76;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isaac_order_is_a_permutation_matching_the_fact_sheet() {
        let mut seen = [false; NUM_JOINTS];
        for &i in &ISAAC_TO_SDK {
            assert!(!seen[i]);
            seen[i] = true;
        }
        let names = isaac_joint_names();
        assert_eq!(names[0], "left_hip_pitch_joint");
        assert_eq!(names[2], "waist_yaw_joint");
        assert_eq!(names[12], "right_shoulder_pitch_joint");
        assert_eq!(names[28], "right_wrist_yaw_joint");
    }

    #[test]
    fn the_table_is_consistent() {
        for j in &JOINTS {
            assert!(j.lower < j.upper, "{}", j.name);
            assert!(
                j.default_q >= j.lower && j.default_q <= j.upper,
                "{}",
                j.name
            );
            assert!(
                (j.action_scale - 0.25 * j.effort / j.kp).abs() < 1e-5,
                "{}",
                j.name
            );
        }
        assert_eq!(index_of("right_wrist_yaw_joint"), Some(RIGHT_WRIST_YAW));
    }
}
