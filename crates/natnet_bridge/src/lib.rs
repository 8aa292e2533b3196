//! OptiTrack NatNet motion capture for hitter-rs.
//!
//! - [`Calibration`] / [`fit_calibration`]: the rigid transform from the mocap frame to the
//!   table frame (origin at the centre of the table top, x along the long side, z up).
//! - [`calibrate`]: that transform from four markers on the table's corners, from the stream.
//! - [`BallPicker`]: picks the ball among a frame's unlabeled markers, rejecting ghosts.
//! - [`NatNetClient`]: a unicast or multicast NatNet 3.0–4.1 client ([`NatNetFrame`]).
//! - [`MocapSource`]: NatNet frames to [`messages::MocapFrame`] with latency statistics.
//! - [`NatNetServer`]: a stand-in for Motive, for the simulator and the tests.
//! - [`check`]: the `hitter mocap check` probe and its [`CheckReport`].
//! - [`role`]: the mocap role of a deployment (`hitter node natnet`): frames to `hitter/mocap`.
//!
//! Everything read from the network is treated as hostile input: bad datagrams give
//! [`Error`]s or counted rejects, never panics. See `docs/mocap.md`.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod ball;
pub mod calibrate;
mod calibration;
mod check;
mod client;
mod error;
pub mod role;
mod server;
mod source;

pub use ball::{BallPicker, BallPickerConfig, BallPickerStats, PlayVolume};
pub use calibration::{
    fit_calibration, fit_table_corners, fit_unordered_corners, table_corners, Calibration,
    CalibrationFit, TABLE_LENGTH_M, TABLE_WIDTH_M,
};
pub use check::{check, parse_server, CheckReport, CheckSettings};
pub use client::{
    decode_frame, ClientSettings, ClientStats, NatNetClient, NatNetFrame, RigidBodyPose,
    DEFAULT_COMMAND_PORT, DEFAULT_MULTICAST_GROUP,
};
pub use error::{CalibrationError, Error};
pub use server::{NatNetServer, ServerBody, ServerSettings};
pub use source::{LatencyStats, LatencySummary, MocapSource};

/// The NatNet versions whose frame layouts this crate decodes (the `natnet` crate's layouts).
pub const SUPPORTED_VERSIONS: &str = "3.0, 3.1, 4.0, 4.1";
