//! The G1's messages as they travel (`unitree_hg::msg::dds_`, `unitree_api::msg::dds_`),
//! field for field in IDL order, so rustdds' CDR serializer writes the bytes
//! Cyclone writes (plain little-endian XCDR1).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// Motor slots in `LowCmd_` and `LowState_`; 0–28 are the joints in SDK order.
pub const MOTORS: usize = 35;
/// Slot of the `rt/arm_sdk` blend weight (`motor_cmd[29].q`).
pub const ARM_SDK_WEIGHT_SLOT: usize = 29;
/// DDS type names on the wire.
pub const LOW_CMD_TYPE: &str = "unitree_hg::msg::dds_::LowCmd_";
pub const LOW_STATE_TYPE: &str = "unitree_hg::msg::dds_::LowState_";
pub const REQUEST_TYPE: &str = "unitree_api::msg::dds_::Request_";
pub const RESPONSE_TYPE: &str = "unitree_api::msg::dds_::Response_";
/// Topics.
pub const LOW_STATE_TOPIC: &str = "rt/lowstate";
pub const LOW_CMD_TOPIC: &str = "rt/lowcmd";
pub const ARM_SDK_TOPIC: &str = "rt/arm_sdk";
pub const SPORT_REQUEST_TOPIC: &str = "rt/api/sport/request";
pub const SPORT_RESPONSE_TOPIC: &str = "rt/api/sport/response";

/// `unitree_hg::msg::dds_::MotorCmd_`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MotorCmd {
    /// 1 enables the motor, 0 disables it.
    pub mode: u8,
    pub q: f32,
    pub dq: f32,
    pub tau: f32,
    pub kp: f32,
    pub kd: f32,
    pub reserve: u32,
}

/// `unitree_hg::msg::dds_::LowCmd_`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LowCmd {
    pub mode_pr: u8,
    /// Copied from the latest `LowState_` (the G1 variant).
    pub mode_machine: u8,
    #[serde(with = "BigArray")]
    pub motor_cmd: [MotorCmd; MOTORS],
    pub reserve: [u32; 4],
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            mode_pr: 0,
            mode_machine: 0,
            motor_cmd: [MotorCmd::default(); MOTORS],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

/// `unitree_hg::msg::dds_::IMUState_`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuState {
    /// w, x, y, z.
    pub quaternion: [f32; 4],
    pub gyroscope: [f32; 3],
    pub accelerometer: [f32; 3],
    pub rpy: [f32; 3],
    pub temperature: i16,
}

/// `unitree_hg::msg::dds_::MotorState_`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MotorState {
    pub mode: u8,
    pub q: f32,
    pub dq: f32,
    pub ddq: f32,
    pub tau_est: f32,
    pub temperature: [i16; 2],
    pub vol: f32,
    pub sensor: [u32; 2],
    pub motorstate: u32,
    pub reserve: [u32; 4],
}

/// `unitree_hg::msg::dds_::LowState_`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LowState {
    pub version: [u32; 2],
    pub mode_pr: u8,
    pub mode_machine: u8,
    pub tick: u32,
    pub imu_state: ImuState,
    #[serde(with = "BigArray")]
    pub motor_state: [MotorState; MOTORS],
    #[serde(with = "BigArray")]
    pub wireless_remote: [u8; 40],
    pub reserve: [u32; 4],
    pub crc: u32,
}

impl Default for LowState {
    fn default() -> Self {
        Self {
            version: [0; 2],
            mode_pr: 0,
            mode_machine: 0,
            tick: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); MOTORS],
            wireless_remote: [0; 40],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

/// `unitree_api::msg::dds_::RequestIdentity_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RequestIdentity {
    /// A monotonic nanosecond stamp.
    pub id: i64,
    pub api_id: i64,
}

/// `unitree_api::msg::dds_::RequestLease_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RequestLease {
    pub id: i64,
}

/// `unitree_api::msg::dds_::RequestPolicy_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RequestPolicy {
    pub priority: i32,
    pub noreply: bool,
}

/// `unitree_api::msg::dds_::RequestHeader_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RequestHeader {
    pub identity: RequestIdentity,
    pub lease: RequestLease,
    pub policy: RequestPolicy,
}

/// `unitree_api::msg::dds_::Request_`: an RPC call (`parameter` is JSON).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Request {
    pub header: RequestHeader,
    pub parameter: String,
    pub binary: Vec<u8>,
}

/// `unitree_api::msg::dds_::ResponseStatus_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ResponseStatus {
    pub code: i32,
}

/// `unitree_api::msg::dds_::ResponseHeader_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ResponseHeader {
    pub identity: RequestIdentity,
    pub status: ResponseStatus,
}

/// `unitree_api::msg::dds_::Response_`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub header: ResponseHeader,
    pub data: String,
    pub binary: Vec<u8>,
}

/// `sport` (LocoClient) API ids.
pub mod sport_api {
    /// `{"velocity": [vx, vy, wz], "duration": s}`, body frame.
    pub const SET_VELOCITY: i64 = 7105;
    /// `{"data": id}`: 0 zero torque, 1 damping, 4 stand up, 500 start.
    pub const SET_FSM_ID: i64 = 7101;
}
