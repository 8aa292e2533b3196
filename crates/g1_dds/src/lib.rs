//! # g1_dds
//!
//! The Unitree G1's low-level interface over DDS (rustdds, which talks to
//! the robot's Cyclone DDS 0.10.x; ../shared/robots/g1/DDS.md):
//!
//! - [`idl`]: `LowState_`, `LowCmd_` and the RPC `Request_` as they travel;
//! - [`crc`]: the CRC the robot checks, over the C++ struct layout;
//! - [`dds::Link`]: a participant on one interface with the G1's topics;
//! - [`check()`](check::check) and [`damp`](check::damp): read-only and damping commands;
//! - [`bridge`]: the role between the robot and the runtime's topics,
//!   every command through `runtime::safety`;
//! - [`robot`]: the robot's side of the wire, which the simulator plays in
//!   `hitter sim serve`.

pub mod bridge;
pub mod check;
pub mod convert;
pub mod crc;
pub mod dds;
mod error;
pub mod idl;
pub mod robot;
pub mod sport;

pub use check::{check, damp, CheckReport, DampReport};
pub use error::{DdsError, Result};
