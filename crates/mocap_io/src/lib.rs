//! Transport and logs: iceoryx2 shared-memory topics between processes, MCAP
//! logging and reading, Foxglove 3-D channels. It knows the topic messages
//! (the `messages` crate, re-exported here as [`messages`]) and nothing of the
//! planner, the ball model or the robot: the nodes that turn messages into
//! library types live in the `nodes` crate.
//!
//! - [`transport`]: typed publishers and subscribers over iceoryx2, a WaitSet
//!   event loop with deadlines, dead-node cleanup.
//! - [`log`]: the MCAP recorder and reader; [`foxglove`]: the 3-D scene channels.

pub mod foxglove;
pub mod log;
pub mod transport;

pub use ::messages;
pub use log::{Log, LogError, Recorder};
pub use messages::{
    BallEstimateMsg, Heartbeat, JointCommandMsg, Message, MocapFrame, RobotStateMsg, StrikeMsg,
};
pub use transport::{Bus, BusSettings, TransportError};
