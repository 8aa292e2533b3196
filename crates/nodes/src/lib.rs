//! # nodes
//!
//! The runtime's nodes, copper-rs style: plain structs that take one input
//! and write into caller-owned output (`process(&input, &mut output)`), with
//! no I/O, no clock and no transport. The same node runs in the in-process
//! rehearsal (`hitter sim`), in a process of its own over iceoryx2 (`hitter
//! node planner|controller`), in `hitter replay`, and later behind the robot
//! bridges, so every one of them computes the same thing from the same input.
//!
//! - [`PlannerNode`]: mocap frame → ball estimate and strike command
//!   (estimator, predictor, strike planner, rally state machine).
//! - [`TaskTracker`]: strike commands → the controller's task at a tick.
//! - [`ControllerNode`]: robot state and strike commands → joint command, with
//!   a deadline on its inputs and a fall-back to [`policy_runtime::Damping`].
//! - [`ControllerSpec`]: which controller plays, loadable from settings.
//! - [`convert`]: between the topic messages and the library types.

pub mod controller;
pub mod convert;
pub mod planner_node;
pub mod task;

pub use controller::{ControllerNode, ControllerSpec, NodeError, Tick, POLICY_DT};
pub use planner_node::{PlannerNode, PlannerOutput};
pub use task::TaskTracker;
