//! The mocap role of a deployment: NatNet frames in, `hitter/mocap` out.

use crate::ball::BallPickerConfig;
use crate::calibration::Calibration;
use crate::client::{ClientSettings, NatNetClient};
use crate::error::Error;
use crate::source::{LatencySummary, MocapSource};
use messages::{BeatState, Role};
use mocap_io::{Bus, BusSettings};
use runtime::{node_name, Beats};
use std::time::Duration;

/// How the mocap role runs.
#[derive(Debug, Clone)]
pub struct MocapRoleSettings {
    /// The server and how to reach it.
    pub client: ClientSettings,
    /// Mocap frame to table frame.
    pub calibration: Calibration,
    /// Ball picking among the unlabeled markers.
    pub picker: BallPickerConfig,
    /// The robot's base rigid body, as named in Motive.
    pub base_body: String,
}

/// What the mocap role did.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct MocapRoleSummary {
    /// Frames published.
    pub frames: u64,
    /// Frames with a ball.
    pub ball_frames: u64,
    /// Frames with the base tracked.
    pub base_frames: u64,
    /// Mid-exposure to transmit on the mocap server, s.
    #[serde(skip)]
    pub server_latency: LatencySummary,
}

/// Why the mocap role stopped.
#[derive(Debug, thiserror::Error)]
pub enum RoleError {
    /// The NatNet side.
    #[error(transparent)]
    NatNet(#[from] Error),
    /// The runtime's bus.
    #[error(transparent)]
    Bus(#[from] mocap_io::TransportError),
    /// Heartbeats.
    #[error(transparent)]
    Runtime(#[from] runtime::RuntimeError),
}

/// Publishes every NatNet frame as a `MocapFrame` until SIGINT/SIGTERM.
pub fn run_natnet_source(
    s: &MocapRoleSettings,
    bus: &BusSettings,
) -> Result<MocapRoleSummary, RoleError> {
    let mut client = NatNetClient::connect(&s.client)?;
    let mut source = MocapSource::new(s.calibration, s.picker, s.base_body.clone());
    let bus = Bus::open(&node_name(Role::Mocap), bus)?;
    let publisher = bus.publisher::<messages::MocapFrame>()?;
    let mut beats = Beats::open(&bus, Role::Mocap)?;
    beats.beat(BeatState::Running, 0.0)?;
    let mut summary = MocapRoleSummary {
        frames: 0,
        ball_frames: 0,
        base_frames: 0,
        server_latency: LatencySummary::default(),
    };
    let mut t = 0.0;
    // The bus' zero wait answers whether a signal arrived.
    while bus.wait(Duration::ZERO) {
        let Some(frame) = client.receive(Duration::from_millis(20))? else {
            beats.beat_if_due(t)?;
            continue;
        };
        let m = source.process(&frame);
        publisher.publish(&m)?;
        t = m.t;
        summary.frames += 1;
        summary.ball_frames += u64::from(m.ball_valid);
        summary.base_frames += u64::from(m.base_valid);
        beats.beat_if_due(t)?;
    }
    summary.server_latency = source.latency().server_latency();
    Ok(summary)
}
