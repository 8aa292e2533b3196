//! # runtime
//!
//! The process roles of hitter-rs over the transport (`mocap_io`), each a
//! thin loop around a node of the `nodes` crate: recorded mocap
//! ([`run_mocap_source`]), the planner ([`run_planner`]), the controller
//! ([`run_controller`], with its input deadline), the recorder
//! ([`run_recorder`], with the Foxglove [`SceneWriter`]); heartbeats; the
//! [`Supervisor`] that runs them as child processes; and the [`replay`]
//! verifier that checks a log's strike commands bit for bit.
//!
//! Every role takes a plain settings struct and a [`mocap_io::BusSettings`];
//! the command-line program only builds those.

pub mod bench;
pub mod clock;
mod controller_process;
mod error;
pub mod files;
pub mod heartbeat;
mod mocap_source;
pub mod notes;
mod planner_process;
pub mod realtime;
mod recorder;
pub mod replay;
pub mod safety;
mod scene;
mod supervisor;

pub use clock::{BusClock, Clock, Periodic, TickInfo};
pub use controller_process::{run_controller, ControllerProcessSettings, ControllerSummary};
pub use error::{Result, RuntimeError};
pub use heartbeat::{node_name, Beats, HEARTBEAT_PERIOD};
pub use mocap_source::{read_frames, run_mocap_source, MocapSourceSettings};
pub use planner_process::{run_planner, PlannerProcessSettings};
pub use recorder::{run_recorder, RecorderSettings};
pub use replay::{replay, ReplayConfig, ReplayReport};
pub use scene::{RobotDrawing, SceneWriter};
pub use supervisor::Supervisor;
