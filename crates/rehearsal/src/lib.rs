//! # rehearsal
//!
//! Everything is rehearsed in the simulator before it meets a robot: HITTER's
//! 26-ball protocol ([`run_protocol`]), rallies against the scripted opponent
//! or a second G1 ([`run_rally`]), with the planner and the controller in
//! this process ([`InProcess`]) or in other processes in lock-step
//! ([`Remote`], the simulator side of `hitter run sim`), and the reports
//! (`hitter sim`'s JSON); and the simulator standing in for a lab on the
//! real wire protocols, DDS and NatNet ([`serve`], `hitter sim serve`).

mod error;
mod lockstep;
pub mod serve;
mod session;
pub mod training;
pub mod walk;
pub mod world;

pub use error::{RehearsalError, Result};
pub use lockstep::{Remote, RemoteSettings};
pub use session::{
    run_protocol, run_rally, session_planner, sim_config, Agents, BallInPlay, BallResult,
    InProcess, Protocol, RallyEnd, RallyOpponent, RallyReport, Rehearsal, Session, SessionReport,
    FLOATING_STRIKE_PLANE_OFFSET,
};
