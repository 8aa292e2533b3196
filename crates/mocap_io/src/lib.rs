//! Message types, iceoryx2 shared-memory topics between processes, MCAP logging and reading.
//!
//! - [`messages`]: the `#[repr(C)]` messages of every topic (`hitter/mocap`,
//!   `hitter/estimate`, `hitter/strike`, `hitter/robot_state`, `hitter/joint_cmd`,
//!   `hitter/heartbeat`) with serde JSON forms and JSON Schemas.
//! - [`transport`]: typed publishers and subscribers over iceoryx2, a WaitSet
//!   event loop with deadlines, dead-node cleanup.
//! - [`log`]: the MCAP recorder and reader; [`foxglove`]: the 3-D scene channels.
//! - [`convert`]: between these messages and the library types (planner, estimator, simulator).

pub mod convert;
pub mod foxglove;
pub mod log;
pub mod messages;
pub mod transport;

pub use log::{Log, LogError, Recorder};
pub use messages::{
    BallEstimate, Heartbeat, JointCommand, Message, MocapFrame, RobotState, StrikeCommand,
};
pub use transport::{Bus, BusSettings, TransportError};
