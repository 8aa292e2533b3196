//! `hitter sim serve`: the simulator as a lab, in real time, on the real
//! wire protocols. The simulated G1 publishes `rt/lowstate` and obeys
//! `rt/lowcmd`, `rt/arm_sdk` and `sport` `SetVelocity` over DDS
//! ([`g1_dds::robot::RobotSide`]); the simulated mocap streams as a NatNet
//! server ([`natnet_bridge::NatNetServer`]: the ball as an unlabeled
//! marker, the pelvis as the rigid body `pelvis`, in the mocap frame of a
//! calibration); the launcher serves HITTER's protocol and the referee
//! reports as `hitter sim` does.
//!
//! Before the first serve the robot stands and the mocap streams (no ball)
//! until a NatNet client has connected and commands have flowed for
//! `warmup` (the bridge's start-up ramp); the capture clock runs from the
//! start of that wait, so the session's times are the capture's minus the
//! warm-up. After the last ball it keeps the robot powered (frozen) until
//! the commands stop, so the deploy side stops on its own terms.

use crate::error::{RehearsalError, Result};
use crate::session::{run_protocol, Agents, BallResult, Protocol, SessionReport};
use g1_dds::dds::Link;
use g1_dds::robot::{RobotCounts, RobotSide};
use g1_model::{JointCommand, RobotState};
use messages::{BallEstimateMsg, MocapFrame, StrikeMsg};
use natnet_bridge::{Calibration, NatNetServer, ServerBody, ServerSettings};
use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

/// The NatNet streaming id of the pelvis rigid body.
pub const PELVIS_ID: i32 = 1;
/// Its name in the model definitions.
pub const PELVIS_NAME: &str = "pelvis";

/// How `hitter sim serve` runs.
#[derive(Debug, Clone)]
pub struct ServeSettings {
    pub protocol: Protocol,
    pub domain: u16,
    pub interface: String,
    /// NatNet: the address and command port to serve on (data on port + 1).
    pub natnet_address: Ipv4Addr,
    pub natnet_port: u16,
    /// Stream to this multicast group instead of unicast clients.
    pub multicast: Option<Ipv4Addr>,
    /// The mocap frame the stream is in (the inverse of this is applied to
    /// the table-frame simulation).
    pub calibration: Calibration,
    /// Longest wait for a NatNet client and robot commands.
    pub connect_timeout: Duration,
    /// Commands flowing this long before the first serve.
    pub warmup: Duration,
}

/// What the wire carried.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct WireCounts {
    pub robot: RobotCounts,
    pub mocap_frames: u64,
    /// Capture time the session started at (the warm-up), s.
    pub warmup_s: f64,
    /// Simulation ticks that ran behind real time by more than 5 ms.
    pub late_ticks: u64,
}

/// Serves one protocol; returns the session's report and the wire's counts.
pub fn serve(
    s: &ServeSettings,
    progress: impl FnMut(&BallResult),
) -> Result<(SessionReport, WireCounts)> {
    let wire = Wire::start(s)?;
    let counts = wire.counts_handle();
    let report = run_protocol(&s.protocol, Box::new(wire), None, progress)?;
    let counts = *counts.lock().unwrap_or_else(|e| e.into_inner());
    Ok((report, counts))
}

type SharedCounts = std::sync::Arc<std::sync::Mutex<WireCounts>>;

/// The planner and controller "agents" of a session whose robot and mocap
/// are on the wire: the session's frames go out as NatNet, its robot
/// states as `rt/lowstate`; its joint commands are what the robot received.
struct Wire {
    _link: Link,
    robot: RobotSide,
    natnet: NatNetServer,
    /// Table frame to the stream's mocap frame.
    to_mocap: Calibration,
    /// Wall time of capture time 0.
    epoch: Instant,
    /// Capture time of session time 0.
    offset: f64,
    velocity: Option<([f64; 2], f64)>,
    last_state: Option<RobotState>,
    counts: WireCounts,
    shared: SharedCounts,
    connect_timeout: Duration,
    warmup: Duration,
    frame_number: i32,
}

impl Wire {
    fn start(s: &ServeSettings) -> Result<Self> {
        let link = Link::open(s.domain, &s.interface).map_err(wire_error)?;
        let robot = RobotSide::open(&link).map_err(wire_error)?;
        let mut natnet_settings = ServerSettings::new(
            s.natnet_address,
            s.natnet_port,
            vec![(PELVIS_ID, PELVIS_NAME.to_string())],
        );
        natnet_settings.multicast = s.multicast;
        let natnet = NatNetServer::start(&natnet_settings)
            .map_err(|e| RehearsalError::Peer(format!("NatNet server: {e}")))?;
        eprintln!(
            "sim serve: the G1 on DDS domain {} via {}, NatNet on {}; waiting for `hitter run \
             robot`",
            s.domain,
            s.interface,
            natnet.command_addr()
        );
        let counts = WireCounts {
            robot: RobotCounts::default(),
            mocap_frames: 0,
            warmup_s: 0.0,
            late_ticks: 0,
        };
        Ok(Self {
            _link: link,
            robot,
            natnet,
            to_mocap: s.calibration.inverse(),
            epoch: Instant::now(),
            offset: 0.0,
            velocity: None,
            last_state: None,
            counts,
            shared: std::sync::Arc::new(std::sync::Mutex::new(counts)),
            connect_timeout: s.connect_timeout,
            warmup: s.warmup,
            frame_number: 0,
        })
    }

    fn counts_handle(&self) -> SharedCounts {
        self.shared.clone()
    }

    /// Sleeps until capture time `t` is due on the wall clock.
    fn pace(&mut self, capture_t: f64) -> Result<()> {
        if mocap_io::transport::termination_requested() {
            return Err(RehearsalError::Peer("stopped by a signal".into()));
        }
        let due = self.epoch + Duration::from_secs_f64(capture_t.max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else if now - due > Duration::from_millis(5) {
            self.counts.late_ticks += 1;
        }
        Ok(())
    }

    /// One NatNet frame: the ball (when seen) and the pelvis, in the mocap frame.
    fn stream(&mut self, capture_t: f64, frame: &MocapFrame) -> Result<()> {
        let markers = [self.to_mocap.point(frame.ball)];
        let (position, orientation_wxyz) = self.to_mocap.pose(frame.base_pos, frame.base_quat_wxyz);
        let body = ServerBody {
            id: PELVIS_ID,
            position,
            orientation_wxyz,
            tracking_valid: frame.base_valid,
        };
        let seen = if frame.ball_valid { &markers[..] } else { &[] };
        self.frame_number = self.frame_number.wrapping_add(1);
        self.natnet
            .send_frame(self.frame_number, capture_t, seen, &[body])
            .map_err(|e| RehearsalError::Peer(format!("NatNet: {e}")))?;
        self.counts.mocap_frames += 1;
        Ok(())
    }

    fn publish(&mut self, state: &RobotState) -> Result<()> {
        self.robot.publish(state).map_err(wire_error)?;
        self.last_state = Some(*state);
        self.robot.poll();
        if let Some(v) = self.robot.take_velocity() {
            // SetVelocity is in the body frame: turn it by the pelvis' heading.
            let yaw = state.base_rotation().euler_angles().2;
            let (sin, cos) = yaw.sin_cos();
            let [vx, vy, _] = v.velocity;
            self.velocity = Some(([cos * vx - sin * vy, sin * vx + cos * vy], v.duration));
        }
        Ok(())
    }

    /// Streams the standing robot and an empty capture volume until a NatNet
    /// client is connected and robot commands have flowed for `warmup`.
    fn warm_up(&mut self, state: &RobotState) -> Result<()> {
        let standing = MocapFrame {
            base_pos: state.base_pos,
            base_quat_wxyz: state.base_quat_wxyz,
            base_valid: true,
            ..MocapFrame::default()
        };
        self.epoch = Instant::now();
        let mut commands_since: Option<Instant> = None;
        // The session's own mocap rate (360 Hz).
        let frame_period = 1.0 / g1_sim::MocapConfig::default().rate;
        let mut t = 0.0;
        let mut next_frame = 0.0;
        loop {
            t += self.control_dt();
            self.pace(t)?;
            self.publish(state)?;
            while next_frame <= t {
                self.stream(next_frame, &standing)?;
                next_frame += frame_period;
            }
            let c = self.robot.counts();
            let commanded = c.commands() > 0;
            let connected = !self.natnet.clients().is_empty();
            if commanded && connected {
                let since = *commands_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= self.warmup {
                    break;
                }
            }
            if commands_since.is_none() && self.epoch.elapsed() > self.connect_timeout {
                return Err(RehearsalError::Peer(format!(
                    "after {:.0} s: {} NatNet client(s) on {} and {} robot commands (start \
                     `hitter run robot --natnet {}` with the same --domain and --interface)",
                    self.connect_timeout.as_secs_f64(),
                    self.natnet.clients().len(),
                    self.natnet.command_addr(),
                    c.commands(),
                    self.natnet.command_addr(),
                )));
            }
        }
        self.offset = next_frame;
        self.counts.warmup_s = next_frame;
        Ok(())
    }
}

fn wire_error(e: g1_dds::DdsError) -> RehearsalError {
    RehearsalError::Peer(format!("DDS: {e}"))
}

impl Agents for Wire {
    fn control_dt(&self) -> f64 {
        g1_dds::check::LOW_LEVEL_PERIOD.as_secs_f64()
    }

    fn controller_name(&self) -> String {
        "wire".into()
    }

    fn reset(&mut self, _t: f64, state: &RobotState) -> Result<()> {
        self.warm_up(state)
    }

    fn plan(&mut self, frame: &MocapFrame) -> Result<(Option<BallEstimateMsg>, StrikeMsg)> {
        let capture_t = frame.t + self.offset;
        self.pace(capture_t)?;
        self.stream(capture_t, frame)?;
        // The planner is on the other side of the wire: the session sees no plan.
        Ok((None, StrikeMsg::default()))
    }

    fn control(&mut self, t: f64, state: &RobotState, out: &mut JointCommand) -> Result<()> {
        self.pace(t + self.offset)?;
        self.publish(state)?;
        let dt = self.control_dt();
        if let Some((_, left)) = &mut self.velocity {
            *left -= dt;
        }
        *out = self.robot.command();
        Ok(())
    }

    fn base_velocity(&mut self, _now: f64) -> Option<[f64; 2]> {
        Some(match self.velocity {
            Some((v, left)) if left > 0.0 => v,
            _ => [0.0; 2],
        })
    }

    /// Keeps the robot powered (frozen at its last state) until its commands
    /// stop for 0.5 s, at most 30 s: the deploy side stops on its own terms.
    fn finish(&mut self) -> Result<()> {
        eprintln!(
            "sim serve: protocol done; the robot stays powered until its commands stop \
             (stop `hitter run robot` now)"
        );
        let lingered = self.linger();
        self.counts.robot = self.robot.counts();
        *self.shared.lock().unwrap_or_else(|e| e.into_inner()) = self.counts;
        lingered
    }
}

impl Wire {
    /// Publishes the last state until the commands stop for 0.5 s (30 s at most).
    fn linger(&mut self) -> Result<()> {
        let Some(state) = self.last_state else {
            return Ok(());
        };
        let start = Instant::now();
        let mut last = 0;
        let mut quiet_since = Instant::now();
        while start.elapsed() < Duration::from_secs(30) {
            std::thread::sleep(Duration::from_millis(2));
            if mocap_io::transport::termination_requested() {
                break;
            }
            self.publish(&state)?;
            let received = self.robot.counts().commands();
            if received != last {
                quiet_since = Instant::now();
                last = received;
            } else if quiet_since.elapsed() > Duration::from_millis(500) {
                eprintln!("sim serve: no robot command for 0.5 s: powering down");
                break;
            }
        }
        Ok(())
    }
}
