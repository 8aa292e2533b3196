//! `hitter g1 check` and `hitter g1 damp`: the two commands a lab runs first.

use crate::convert::joint_angles;
use crate::dds::{drain, write, Link};
use crate::error::{DdsError, Result};
use crate::idl::{LowCmd, LowState, LOW_CMD_TOPIC};
use g1_model::NUM_JOINTS;
use serde::Serialize;
use std::time::{Duration, Instant};

/// How long a command waits for the robot's first low state.
pub const FIRST_STATE_TIMEOUT: Duration = Duration::from_secs(1);
/// The robot's low-level loop period (500 Hz).
pub const LOW_LEVEL_PERIOD: Duration = Duration::from_millis(2);
/// How often a reader is polled while waiting.
const POLL: Duration = Duration::from_micros(250);

/// What `hitter g1 check` saw on `rt/lowstate`.
#[derive(Debug, Clone, Serialize)]
pub struct CheckReport {
    /// Messages with a valid CRC.
    pub messages: u64,
    /// Their rate over the listening time, Hz.
    pub rate_hz: f64,
    /// Messages dropped for a wrong CRC (or that did not decode).
    pub crc_errors: u64,
    /// The robot variant it reports (5 for the 29-DoF G1).
    pub mode_machine: u8,
    /// Joint angles of the newest message, rad, SDK order.
    pub q: Vec<f64>,
    /// Its IMU orientation, w x y z.
    pub imu_quat_wxyz: [f64; 4],
}

/// Counts the valid low states as they arrive (`g1 check`, `g1 damp`, the bridge).
pub(crate) struct StateListener {
    reader: crate::dds::Reader<LowState>,
    /// Valid states so far.
    pub(crate) messages: u64,
    /// States dropped: a wrong CRC, or not decodable.
    pub(crate) crc_errors: u64,
    /// The newest valid state.
    pub(crate) latest: Option<LowState>,
}

impl StateListener {
    pub(crate) fn new(link: &Link) -> Result<Self> {
        Ok(Self {
            reader: link.low_state_reader()?,
            messages: 0,
            crc_errors: 0,
            latest: None,
        })
    }

    /// Takes what arrived; true if a valid state did.
    pub(crate) fn poll(&mut self) -> bool {
        let mut fresh = false;
        let (messages, latest) = (&mut self.messages, &mut self.latest);
        let mut undecodable = 0;
        let mut bad_crc = 0;
        drain(&mut self.reader, &mut undecodable, |s: LowState| {
            if s.crc_ok() {
                *messages += 1;
                *latest = Some(s);
                fresh = true;
            } else {
                bad_crc += 1;
            }
        });
        self.crc_errors += undecodable + bad_crc;
        fresh
    }

    /// Waits up to `timeout` for the first valid state.
    pub(crate) fn first(&mut self, link: &Link, timeout: Duration) -> Result<LowState> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.poll() {
                return Ok(self.latest.expect("a fresh state"));
            }
            std::thread::sleep(POLL);
        }
        Err(DdsError::NoState {
            domain: link.domain(),
            interface: link.interface().into(),
            seconds: timeout.as_secs_f64(),
        })
    }
}

/// Listens to `rt/lowstate` for `seconds` after the first message; sends nothing.
pub fn check(domain: u16, interface: &str, seconds: f64) -> Result<CheckReport> {
    let listen = positive_duration(seconds, "--seconds")?;
    let link = Link::open(domain, interface)?;
    let mut states = StateListener::new(&link)?;
    states.first(&link, FIRST_STATE_TIMEOUT)?;
    let start = Instant::now();
    let counted_from = states.messages;
    while start.elapsed() < listen {
        states.poll();
        std::thread::sleep(POLL);
    }
    states.poll();
    let latest = states.latest.expect("the first state was seen");
    Ok(CheckReport {
        messages: states.messages,
        rate_hz: (states.messages - counted_from) as f64 / start.elapsed().as_secs_f64(),
        crc_errors: states.crc_errors,
        mode_machine: latest.mode_machine,
        q: joint_angles(&latest).to_vec(),
        imu_quat_wxyz: latest.imu_state.quaternion.map(f64::from),
    })
}

/// The damping command for a measured pose: every joint enabled with kp 0,
/// the standby damping, the measured q as target, dq 0, tau 0 (the safety
/// layer's damping, sealed).
pub fn damping_cmd(q: &[f64; NUM_JOINTS], mode_machine: u8) -> LowCmd {
    let mut command = g1_model::JointCommand::default();
    runtime::safety::damping(q, &mut command);
    crate::convert::low_cmd(&command, mode_machine)
}

/// What `hitter g1 damp` did.
#[derive(Debug, Clone, Serialize)]
pub struct DampReport {
    /// Damping commands sent.
    pub commands: u64,
    /// Low states received meanwhile.
    pub states: u64,
}

/// Damps the robot for `seconds`: a damping command on `rt/lowcmd` every
/// 2 ms, at the newest measured pose.
pub fn damp(domain: u16, interface: &str, seconds: f64) -> Result<DampReport> {
    let duration = positive_duration(seconds, "--seconds")?;
    let link = Link::open(domain, interface)?;
    let mut states = StateListener::new(&link)?;
    let writer = link.low_cmd_writer(LOW_CMD_TOPIC)?;
    states.first(&link, FIRST_STATE_TIMEOUT)?;
    let start = Instant::now();
    let mut sent = 0u64;
    while start.elapsed() < duration {
        states.poll();
        let latest = states.latest.expect("the first state was seen");
        write(
            &writer,
            damping_cmd(&joint_angles(&latest), latest.mode_machine),
            LOW_CMD_TOPIC,
        )?;
        sent += 1;
        sleep_until(start + LOW_LEVEL_PERIOD * sent as u32);
    }
    Ok(DampReport {
        commands: sent,
        states: states.messages,
    })
}

fn sleep_until(due: Instant) {
    let now = Instant::now();
    if due > now {
        std::thread::sleep(due - now);
    }
}

/// A positive, finite, not absurd number of seconds.
pub fn positive_duration(seconds: f64, what: &str) -> Result<Duration> {
    if seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0 {
        Ok(Duration::from_secs_f64(seconds))
    } else {
        Err(DdsError::Settings(format!(
            "{what} must be in (0, 86400] s, got {seconds}"
        )))
    }
}
