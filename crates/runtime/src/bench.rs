//! Transport latency, measured as `hitter bench ipc` reports it: a mocap
//! frame published here, answered by a planner process in echo mode, its
//! strike command received back here; with a same-process publish/receive
//! baseline measured in the same run.

use crate::error::{Result, RuntimeError};
use messages::{BeatState, Heartbeat, MocapFrame, Role, StrikeMsg};
use mocap_io::transport::{Publisher, Subscriber};
use mocap_io::{Bus, BusSettings};
use serde::Serialize;
use std::process::Command;
use std::time::{Duration, Instant};

/// Latency quantiles of a set of timings, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyStats {
    pub median_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl LatencyStats {
    /// The quantiles of `times` (s); zeros for no timings.
    pub fn of(times: &mut [f64]) -> Self {
        times.sort_by(f64::total_cmp);
        Self {
            median_us: quantile(times, 0.5) * 1e6,
            p99_us: quantile(times, 0.99) * 1e6,
            p999_us: quantile(times, 0.999) * 1e6,
            max_us: times.last().copied().unwrap_or(0.0) * 1e6,
        }
    }
}

/// The `p` quantile of sorted values (nearest rank), 0 for none.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]
}

/// What `hitter bench ipc` measured.
#[derive(Debug, Clone, Serialize)]
pub struct IpcReport {
    pub frames: usize,
    pub rate_hz: f64,
    pub round_trip_sleeping: LatencyStats,
    pub round_trip_polling: LatencyStats,
    pub publish_receive_same_process: LatencyStats,
    pub message_bytes: usize,
}

/// Times `frames` round trips through an echo planner started by
/// `echo_planner(poll)`, once sleeping on WaitSets and once busy-polling,
/// at `rate` frames per second (0: back to back).
pub fn ipc_round_trips(
    frames: usize,
    rate: f64,
    echo_planner: impl Fn(bool) -> Command,
) -> Result<IpcReport> {
    if frames == 0 || !(rate.is_finite() && rate >= 0.0) {
        return Err(RuntimeError::Settings(format!(
            "need at least one frame and a rate >= 0 (got {frames} frames at {rate} Hz)"
        )));
    }
    let root = std::env::temp_dir().join(format!("hitter-bench-ipc-{}", std::process::id()));
    let settings = BusSettings {
        root: Some(root.clone()),
        buffer: None,
    };
    let bus = Bus::open("hitter-bench-ipc", &settings)?;
    let ports = Ports {
        frames: bus.publisher()?,
        answers: bus.subscriber()?,
        beats: bus.publisher()?,
    };
    // Baseline in the same run: publish and receive in this process (no second process, no wake-up).
    let local = bus.subscriber::<MocapFrame>()?;
    let mut local_times = Vec::with_capacity(frames);
    for k in 0..frames as u64 {
        let t0 = Instant::now();
        ports.frames.publish(&MocapFrame {
            frame: k,
            ..Default::default()
        })?;
        while local.receive()?.is_none() {}
        local_times.push(t0.elapsed().as_secs_f64());
    }
    drop(local);
    let mut sleeping = ports.round_trips(&bus, &root, frames, rate, echo_planner(false))?;
    let mut polling = ports.round_trips(&bus, &root, frames, rate, echo_planner(true))?;
    drop((ports, bus));
    let _ = std::fs::remove_dir_all(&root); // best effort: a temp dir
    Ok(IpcReport {
        frames,
        rate_hz: rate,
        round_trip_sleeping: LatencyStats::of(&mut sleeping),
        round_trip_polling: LatencyStats::of(&mut polling),
        publish_receive_same_process: LatencyStats::of(&mut local_times),
        message_bytes: std::mem::size_of::<MocapFrame>(),
    })
}

struct Ports {
    frames: Publisher<MocapFrame>,
    answers: Subscriber<StrikeMsg>,
    beats: Publisher<Heartbeat>,
}

impl Ports {
    /// Times `frames` round trips through the echo planner `child` starts.
    fn round_trips(
        &self,
        bus: &Bus,
        root: &std::path::Path,
        frames: usize,
        rate: f64,
        mut child: Command,
    ) -> Result<Vec<f64>> {
        let poll = child.get_args().any(|a| a == "--poll");
        let mut child = child
            .env("HITTER_IPC_ROOT", root)
            .spawn()
            .map_err(|e| RuntimeError::Peer(format!("cannot start the echo planner: {e}")))?;
        let start = Instant::now();
        while self.frames.subscribers() < 1 || self.answers.publishers() < 1 {
            if start.elapsed() > Duration::from_secs(10) || !bus.wait(Duration::from_millis(5)) {
                let _ = child.kill();
                return Err(RuntimeError::Peer(
                    "the echo planner did not connect within 10 s".into(),
                ));
            }
        }
        while self.answers.receive()?.is_some() {}
        let mut times = Vec::with_capacity(frames);
        let warmup = 1000;
        let period = (rate > 0.0).then(|| Duration::from_secs_f64(1.0 / rate));
        let timeout = Duration::from_secs(1);
        for k in 0..(warmup + frames) as u64 {
            if let Some(p) = period {
                std::thread::sleep(p); // pacing the sender, not waiting for a condition
            }
            let frame = MocapFrame {
                t: k as f64 / 360.0,
                frame: k,
                ball_valid: true,
                ..Default::default()
            };
            let t0 = Instant::now();
            self.frames.publish(&frame)?;
            loop {
                let answer = if poll {
                    self.answers.poll_within(timeout)?
                } else {
                    self.answers.receive_within(timeout)?
                };
                match answer {
                    Some(s) if s.frame == k => break,
                    Some(_) => continue,
                    None => {
                        let _ = child.kill();
                        return Err(RuntimeError::Peer(format!(
                            "no answer to frame {k} within 1 s"
                        )));
                    }
                }
            }
            if k >= warmup as u64 {
                times.push(t0.elapsed().as_secs_f64());
            }
        }
        // End the echo planner as a source would, and wait until it has gone
        // (its ports must be gone before the next mode connects).
        let ending = Instant::now();
        let mut seq = 0;
        loop {
            seq += 1;
            let end = Heartbeat::new(Role::Mocap, BeatState::Finished, 0.0, seq);
            self.beats.publish(&end)?;
            let gone = child
                .try_wait()
                .map_err(|e| RuntimeError::Peer(format!("cannot wait for the echo planner: {e}")))?
                .is_some();
            if gone {
                break;
            }
            if ending.elapsed() > Duration::from_secs(1) || !bus.wait(Duration::from_millis(20)) {
                let _ = child.kill();
                let _ = child.wait();
                break;
            }
        }
        while self.answers.publishers() > 0 && ending.elapsed() < Duration::from_secs(3) {
            bus.wait(Duration::from_millis(5));
        }
        Ok(times)
    }
}
