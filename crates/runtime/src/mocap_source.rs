//! The recorded-mocap role: frames from a CSV or a log, published at their
//! own pace (or faster) on `hitter/mocap`.

use crate::error::{Result, RuntimeError};
use crate::heartbeat::{node_name, Beats};
use messages::{MocapFrame, Role};
use mocap_io::{Bus, BusSettings, Log};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Mocap frames from a `t,x,y,z` CSV or an MCAP log's `hitter/mocap`; a
/// warning about a cut log goes to `warn`.
pub fn read_frames(path: &Path, mut warn: impl FnMut(&str)) -> Result<Vec<MocapFrame>> {
    let head = std::fs::read(path).map_err(RuntimeError::io(path))?;
    if head.starts_with(b"\x89MCAP") {
        let log = Log::open(path)?;
        if let Some(w) = &log.warning {
            warn(w);
        }
        return Ok(log.read::<MocapFrame>()?);
    }
    let traj = ball_data::read_tcsv(path)?;
    Ok(traj
        .samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let seen = s.p.iter().all(|x| x.is_finite());
            nodes::convert::mocap_from_xyz(s.t, i as u64, seen.then(|| s.p.into()))
        })
        .collect())
}

/// What the recorded-mocap role sends.
#[derive(Debug, Clone)]
pub struct MocapSourceSettings {
    /// A `t,x,y,z` CSV or an MCAP log.
    pub from: PathBuf,
    /// 1 real time, 10 ten times faster, 0 as fast as the readers take it.
    pub speed: f64,
    /// Wait (up to 10 s) until this many subscribers listen before sending.
    pub wait_subscribers: usize,
}

/// Publishes the frames; returns how many were sent.
pub fn run_mocap_source(s: &MocapSourceSettings, bus: &BusSettings) -> Result<usize> {
    if !(s.speed.is_finite() && s.speed >= 0.0) {
        return Err(RuntimeError::Settings(format!(
            "the replay speed must be >= 0, got {}",
            s.speed
        )));
    }
    let frames = read_frames(&s.from, |w| eprintln!("warning: {w}"))?;
    let bus = Bus::open(&node_name(Role::Mocap), bus)?;
    let publisher = bus.publisher::<MocapFrame>()?;
    let mut beats = Beats::open(&bus, Role::Mocap)?;
    let waited = Instant::now();
    while publisher.subscribers() < s.wait_subscribers {
        if !bus.wait(Duration::from_millis(2)) {
            return Ok(0);
        }
        if waited.elapsed() > Duration::from_secs(10) {
            return Err(RuntimeError::Peer(format!(
                "only {} of {} subscribers on hitter/mocap after 10 s",
                publisher.subscribers(),
                s.wait_subscribers
            )));
        }
    }
    let start = Instant::now();
    let t0 = frames.first().map_or(0.0, |f| f.t);
    let mut sent = 0;
    for f in &frames {
        if s.speed > 0.0 {
            let offset = ((f.t - t0) / s.speed).max(0.0);
            // A time past what a Duration holds (t = 1e308, or a tiny speed)
            // is a bad input, not a reason to wait for ever or to panic.
            let Ok(offset) = Duration::try_from_secs_f64(offset) else {
                return Err(RuntimeError::Input(format!(
                    "frame {} at t = {:.6e} s is {offset:.3e} s after the first at speed {:.3e}: too far to wait for",
                    f.frame, f.t, s.speed
                )));
            };
            let due = start + offset;
            let now = Instant::now();
            if due > now && !bus.wait(due - now) {
                break; // SIGINT / SIGTERM
            }
        }
        publisher.publish(f)?;
        sent += 1;
        beats.beat_if_due(f.t)?;
    }
    let t_end = frames.last().map_or(0.0, |f| f.t);
    beats.announce_end(&bus, t_end, || publisher.subscribers())?;
    Ok(sent)
}
