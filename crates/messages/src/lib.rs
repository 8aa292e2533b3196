//! The messages on the topics: plain `#[repr(C)]` fixed-size structs, sent
//! zero-copy through iceoryx2 and written to MCAP as JSON with a JSON Schema.
//!
//! Every type names its topic and carries a versioned iceoryx2 type name
//! (`hitter.<Type>.v1`), so two processes built from different message
//! layouts refuse to connect instead of misreading each other's memory.
//! Quaternions are spelled out as `*_wxyz`; times are seconds on the mocap clock.

mod codes;

pub use codes::{BeatState, NoStrikeReason, RallyPhase, Role, Swing};
use iceoryx2::prelude::*;
use schemars::JsonSchema;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// Number of joints in every joint vector (Unitree SDK motor order).
pub const JOINTS: usize = 29;

/// What every topic message provides.
pub trait Message:
    ZeroCopySend
    + Copy
    + Default
    + std::fmt::Debug
    + PartialEq
    + Serialize
    + DeserializeOwned
    + JsonSchema
    + 'static
{
    /// iceoryx2 service and MCAP topic name, e.g. `hitter/mocap`.
    const TOPIC: &'static str;
    /// Schema name in MCAP, e.g. `hitter.MocapFrame`.
    const SCHEMA: &'static str;
    /// Time stamp of the message, s (used as the MCAP log time).
    fn time(&self) -> f64;
}

macro_rules! message {
    ($ty:ty, $topic:literal, $schema:literal) => {
        impl Message for $ty {
            const TOPIC: &'static str = $topic;
            const SCHEMA: &'static str = $schema;
            fn time(&self) -> f64 {
                self.t
            }
        }
    };
}

/// One motion-capture frame: the ball and the robot base.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.MocapFrame.v1")]
pub struct MocapFrame {
    /// Time, s.
    pub t: f64,
    /// Frame number of the capture system.
    pub frame: u64,
    /// Ball centre, m (table frame); meaningful when `ball_valid`.
    pub ball: [f64; 3],
    /// The ball was seen in this frame.
    pub ball_valid: bool,
    /// Pelvis position, m; meaningful when `base_valid`.
    pub base_pos: [f64; 3],
    /// Pelvis orientation, quaternion w, x, y, z.
    pub base_quat_wxyz: [f64; 4],
    /// The base was tracked in this frame.
    pub base_valid: bool,
}
message!(MocapFrame, "hitter/mocap", "hitter.MocapFrame");

/// The estimator's ball state after a frame.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.BallEstimate.v2")]
pub struct BallEstimateMsg {
    /// Time of the frame that produced it, s.
    pub t: f64,
    /// Frame number it answers.
    pub frame: u64,
    /// An estimate exists.
    pub valid: bool,
    /// The ball is in free flight (not held, rolling or on the floor).
    pub in_flight: bool,
    /// Ball centre, m.
    pub p: [f64; 3],
    /// Velocity, m/s.
    pub v: [f64; 3],
    /// Fitted acceleration, m/s².
    pub a: [f64; 3],
    /// Spin the fit's residual acceleration implies, rad/s: the component
    /// perpendicular to the velocity (`ball_model::BallEstimate::spin`; v2).
    pub spin: [f64; 3],
    /// Standard deviation of each perpendicular spin component, rad/s.
    pub spin_sigma: f64,
}
message!(BallEstimateMsg, "hitter/estimate", "hitter.BallEstimate");

/// The strike planner's output after a frame: a command, or the reason there is none.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.StrikeCommand.v1")]
pub struct StrikeMsg {
    /// Time of the frame that produced it, s.
    pub t: f64,
    /// Frame number it answers.
    pub frame: u64,
    /// Rally state, a [`RallyPhase`] code.
    pub state: u8,
    /// A strike is planned (the fields below are meaningful).
    pub valid: bool,
    /// Why there is no strike when not `valid`, a [`NoStrikeReason`] code.
    pub reason: u8,
    /// A [`Swing`] code.
    pub swing: u8,
    /// Strikes committed so far in this run.
    pub strikes: u32,
    /// Absolute strike time, s.
    pub t_strike: f64,
    /// Racket face centre at the strike, m.
    pub racket_pos: [f64; 3],
    /// Racket velocity at the strike, m/s.
    pub racket_vel: [f64; 3],
    /// Racket face normal.
    pub racket_normal: [f64; 3],
    /// Racket orientation, quaternion w, x, y, z.
    pub racket_quat_wxyz: [f64; 4],
    /// Base target (x, y), m.
    pub base_target: [f64; 2],
    /// Planned landing point, m.
    pub landing: [f64; 3],
}
message!(StrikeMsg, "hitter/strike", "hitter.StrikeCommand");

/// Joint and base state of the robot.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("hitter.RobotState.v1")]
pub struct RobotStateMsg {
    /// Time, s.
    pub t: f64,
    /// Joint angles, rad (SDK order).
    pub q: [f64; JOINTS],
    /// Joint rates, rad/s.
    pub dq: [f64; JOINTS],
    /// IMU (pelvis) orientation, quaternion w, x, y, z.
    pub imu_quat_wxyz: [f64; 4],
    /// IMU angular velocity in the pelvis frame, rad/s.
    pub imu_ang_vel: [f64; 3],
    /// Base position in the table frame, m; meaningful when `base_valid`.
    pub base_pos: [f64; 3],
    /// Base orientation, quaternion w, x, y, z.
    pub base_quat_wxyz: [f64; 4],
    /// The base pose is known (mocap or simulator).
    pub base_valid: bool,
}
message!(RobotStateMsg, "hitter/robot_state", "hitter.RobotState");

impl Default for RobotStateMsg {
    fn default() -> Self {
        Self {
            t: 0.0,
            q: [0.0; JOINTS],
            dq: [0.0; JOINTS],
            imu_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            imu_ang_vel: [0.0; 3],
            base_pos: [0.0; 3],
            base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            base_valid: false,
        }
    }
}

/// Joint targets and gains for the PD loop.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("hitter.JointCommand.v1")]
pub struct JointCommandMsg {
    /// Time, s.
    pub t: f64,
    /// Position targets, rad.
    pub q: [f64; JOINTS],
    /// Stiffness, N m/rad.
    pub kp: [f64; JOINTS],
    /// Damping, N m s/rad.
    pub kd: [f64; JOINTS],
    /// Feed-forward torque, N m.
    pub tau_ff: [f64; JOINTS],
}
message!(JointCommandMsg, "hitter/joint_cmd", "hitter.JointCommand");

impl Default for JointCommandMsg {
    fn default() -> Self {
        Self {
            t: 0.0,
            q: [0.0; JOINTS],
            kp: [0.0; JOINTS],
            kd: [0.0; JOINTS],
            tau_ff: [0.0; JOINTS],
        }
    }
}

/// A process announcing itself; `state` 1 ends the stream.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.Heartbeat.v1")]
pub struct Heartbeat {
    /// Mocap-clock time of the sender's latest work, s.
    pub t: f64,
    /// Sender, a [`Role`] code.
    pub role: u8,
    /// A [`BeatState`] code.
    pub state: u8,
    /// Sender process id.
    pub pid: u32,
    /// Heartbeat counter of the sender.
    pub seq: u64,
}
message!(Heartbeat, "hitter/heartbeat", "hitter.Heartbeat");

impl StrikeMsg {
    /// The rally state after the frame.
    pub fn rally_phase(&self) -> RallyPhase {
        RallyPhase::from_code(self.state)
    }
    /// Why there is no strike ([`NoStrikeReason::None`] when `valid`).
    pub fn no_strike_reason(&self) -> NoStrikeReason {
        NoStrikeReason::from_code(self.reason)
    }
    /// The planned swing (meaningful when `valid`).
    pub fn swing(&self) -> Swing {
        Swing::from_code(self.swing)
    }
}

/// What the robot bridge sent to the robot after the safety layer (or, in a
/// dry run, would have sent): one per low-level tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend)]
#[type_name("hitter.RobotCommand.v1")]
pub struct RobotCommandMsg {
    /// Time, s (the robot state's clock).
    pub t: f64,
    /// Position targets, rad.
    pub q: [f64; JOINTS],
    /// Stiffness, N m/rad.
    pub kp: [f64; JOINTS],
    /// Damping, N m s/rad.
    pub kd: [f64; JOINTS],
    /// Feed-forward torque, N m.
    pub tau_ff: [f64; JOINTS],
    /// `rt/arm_sdk` blend weight (1 on `rt/lowcmd`).
    pub weight: f64,
    /// The safety layer's mode, a `runtime::safety::SafetyMode` code.
    pub mode: u8,
    /// Nothing was sent (`--dry-run`).
    pub dry_run: bool,
}
message!(RobotCommandMsg, "hitter/robot_cmd", "hitter.RobotCommand");

impl Default for RobotCommandMsg {
    fn default() -> Self {
        Self {
            t: 0.0,
            q: [0.0; JOINTS],
            kp: [0.0; JOINTS],
            kd: [0.0; JOINTS],
            tau_ff: [0.0; JOINTS],
            weight: 0.0,
            mode: 0,
            dry_run: false,
        }
    }
}

/// Something the safety layer did (a limit that acted, the watchdog, a
/// stop); `runtime::safety::SafetyEvent` reads and prints it.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.SafetyEvent.v1")]
pub struct SafetyEventMsg {
    /// Time, s (the robot state's clock).
    pub t: f64,
    /// What happened (a `runtime::safety` event code).
    pub kind: u8,
    /// Which limit acted (a `runtime::safety::Limit` code), for a limit.
    pub limit: u8,
    /// The joint (SDK order), for a limit.
    pub joint: u8,
    /// What was asked (a limit), or how long the commands were silent, s (the watchdog).
    pub wanted: f64,
    /// What was sent instead.
    pub sent: f64,
}
message!(SafetyEventMsg, "hitter/safety", "hitter.SafetyEvent");

/// The planner's on-line calibration after an observation that changed it
/// (`planner::calibration`): each estimate with its standard deviation.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema, ZeroCopySend,
)]
#[type_name("hitter.Calibration.v1")]
pub struct CalibrationMsg {
    /// Time of the frame that produced it, s.
    pub t: f64,
    /// Frame number it answers.
    pub frame: u64,
    /// The observation: 0 a fitted window's drag, 1 a table bounce, 2 a return.
    pub kind: u8,
    /// The planner plans with these estimates (false: estimated, not applied).
    pub enabled: bool,
    /// Drag coefficient `k`, 1/m.
    pub drag_k: [f64; 2],
    /// Table restitution, horizontal (no-spin model).
    pub restitution_h: [f64; 2],
    /// Table restitution, vertical.
    pub restitution_v: [f64; 2],
    /// The racket's effective restitution.
    pub racket_restitution: [f64; 2],
    /// The racket's velocity along its normal beyond the commanded one, m/s.
    pub racket_velocity_bias: [f64; 2],
    /// Observations used: drag windows, bounces, returns.
    pub observations: [u32; 3],
    /// Observations rejected as outliers: drag windows, bounces, returns.
    pub rejected: [u32; 3],
}
message!(CalibrationMsg, "hitter/calibration", "hitter.Calibration");

impl Heartbeat {
    /// A heartbeat of this process (`pid` is its own).
    pub fn new(role: Role, state: BeatState, t: f64, seq: u64) -> Self {
        Self {
            t,
            role: role.code(),
            state: state.code(),
            pid: std::process::id(),
            seq,
        }
    }
    /// The sender's role.
    pub fn sender(&self) -> Role {
        Role::from_code(self.role)
    }
    /// The sender's news.
    pub fn beat_state(&self) -> BeatState {
        BeatState::from_code(self.state)
    }
    /// A data source (recorded mocap, the simulator) announcing its end.
    pub fn ends_the_data(&self) -> bool {
        self.sender().is_source() && self.beat_state() == BeatState::Finished
    }
}

/// The JSON Schema (draft 2020-12) of a message type, as MCAP stores it.
pub fn json_schema<T: Message>() -> String {
    let schema = schemars::schema_for!(T);
    serde_json::to_string(&schema).expect("schemas serialize")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Message>(m: T) {
        let json = serde_json::to_string(&m).unwrap();
        let back: T = serde_json::from_str(&json).unwrap();
        assert_eq!(back, m, "{json}");
        let schema: serde_json::Value = serde_json::from_str(&json_schema::<T>()).unwrap();
        assert_eq!(schema["type"], "object", "{}", T::SCHEMA);
    }

    #[test]
    fn json_round_trips_bit_for_bit() {
        round_trip(MocapFrame {
            t: 1.0 / 360.0,
            frame: 7,
            ball: [0.1, -0.2, 0.123_456_789_012_345_67],
            ball_valid: true,
            base_pos: [-1.77, 0.0, -0.002],
            base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            base_valid: true,
        });
        round_trip(StrikeMsg {
            t: 3.0,
            valid: true,
            racket_pos: [-1.37, 0.1, 0.3],
            t_strike: std::f64::consts::PI,
            ..Default::default()
        });
        round_trip(RobotStateMsg::default());
        round_trip(JointCommandMsg::default());
        round_trip(Heartbeat {
            t: 1.5,
            role: 1,
            state: 0,
            pid: 42,
            seq: 9,
        });
        round_trip(BallEstimateMsg::default());
        round_trip(RobotCommandMsg::default());
        round_trip(SafetyEventMsg::default());
        round_trip(CalibrationMsg {
            t: 2.0,
            kind: 2,
            enabled: true,
            racket_restitution: [0.8, 0.05],
            observations: [10, 3, 2],
            ..Default::default()
        });
    }

    #[test]
    fn type_names_are_versioned() {
        // SAFETY: `type_name` is unsafe only because a wrong name would let
        // mismatched layouts connect; reading it has no precondition.
        let name = unsafe { <MocapFrame as ZeroCopySend>::type_name() };
        assert_eq!(name, "hitter.MocapFrame.v1");
    }
}
