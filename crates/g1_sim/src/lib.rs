//! rapier3d simulation of the Unitree G1 playing table tennis.
//!
//! The world is the table frame of the whole project (origin at the centre of
//! the table top, x along the table, z up, our robot at x < 0). It holds the
//! floor, table and net, the G1 built from a URDF description
//! ([`Description::g1`] by default) with PD actuators and a racket on the right
//! wrist, and a ball that flies with drag and bounces by `ball_model`'s laws.
//! Around it: simulated mocap ([`mocap`]), a launcher, a scripted opponent and a
//! referee ([`game`]). Everything is deterministic for a seed.
//!
//! ```
//! use g1_sim::{ModelSource, Sim, SimConfig};
//! let mut sim = Sim::new(SimConfig::default(), &ModelSource::Builtin).unwrap();
//! for _ in 0..50 {
//!     sim.step();
//! }
//! assert!(sim.is_finite());
//! assert_eq!(sim.drain_mocap().count(), 37); // 0.1 s of 360 Hz mocap: frames 0..=36
//! ```

pub mod ball;
pub mod convert;
pub mod fall;
pub use g1_model::description;
pub mod game;
pub mod mocap;
pub mod robot;
pub mod side;
pub mod sim;
pub mod stand;
pub mod stl;
pub mod world;

pub use ball::{Contact, ContactKind, SimBall};
pub use description::{Description, DescriptionError};
pub use mocap::{MocapConfig, MocapSample};
pub use robot::{BaseMode, JointModel, RacketConfig, RobotConfig, WorldContacts};
pub use side::Side;
pub use sim::{shared_world_bench, ModelSource, OracleStrike, SharedWorldRow, Sim, SimConfig};

/// Errors from building or driving the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The robot description could not be read.
    #[error(transparent)]
    Description(#[from] DescriptionError),
    /// The description does not fit the G1 simulator.
    #[error("robot model: {0}")]
    Model(String),
    /// A setting is out of range.
    #[error("sim config: {0}")]
    Config(String),
    /// A joint command with non-finite or negative entries.
    #[error("joint command refused: {0}")]
    BadCommand(String),
}
