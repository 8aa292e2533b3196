//! # planner
//!
//! HITTER's strike planner. From a ball estimate it predicts the crossing of
//! the virtual hit plane (`ball_model`), puts the racket there, chooses the
//! return (landing point and flight time) and the racket velocity and face
//! that produce it, picks forehand or backhand and a base target, and checks
//! what the paper leaves out: racket velocity limits, net clearance, the
//! landing box and a drag-aware return. [`Rally`] runs it as a state machine
//! at every mocap frame.
//!
//! ```
//! use ball_model::BallState;
//! use planner::{PlannerConfig, StrikePlanner};
//!
//! let planner = StrikePlanner::new(PlannerConfig::default()).unwrap();
//! let ball = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
//! let cmd = planner.plan_state(&ball).unwrap();
//! assert!((cmd.racket_pos.x + 1.37).abs() < 1e-9);
//! println!("strike at t={:.3} s, racket v={:?}, {:?}", cmd.t_strike, cmd.racket_vel, cmd.swing);
//! ```

pub mod aim;
pub mod calibration;
pub mod config;
pub mod racket;
pub mod rally;
pub mod strike;

pub use aim::{Aim, Violation};
pub use calibration::{Calibration, CalibrationEstimate, CalibrationSettings, ObservationKind};
pub use config::{ConfigError, LandingBox, PlannerConfig, ReturnModel, VelocityLimits};
pub use racket::{
    commanded_racket_velocity, outgoing_velocity, racket_orientation, racket_velocity, Swing,
};
pub use rally::{Frame, Rally, RallyOutput, RallyState};
pub use strike::{BouncesSeen, NoStrike, PlannerError, StrikeCommand, StrikePlanner};
