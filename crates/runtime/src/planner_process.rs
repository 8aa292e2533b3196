//! The planner role: `hitter/mocap` in, `hitter/estimate` and `hitter/strike`
//! out (and `hitter/calibration` when the on-line calibration changes), the [`nodes::PlannerNode`] between them.

use crate::error::Result;
use crate::heartbeat::{node_name, Beats, HEARTBEAT_PERIOD};
use messages::{BallEstimateMsg, CalibrationMsg, Heartbeat, MocapFrame, Role, StrikeMsg};
use mocap_io::transport::{event_loop, Flow, Wake};
use mocap_io::{Bus, BusSettings};
use nodes::{PlannerNode, PlannerOutput};
use planner::PlannerConfig;
use std::time::Instant;

/// How the planner role runs.
#[derive(Debug, Clone, Default)]
pub struct PlannerProcessSettings {
    /// The planner's configuration.
    pub config: PlannerConfig,
    /// Answer each frame at once with an empty strike command, without
    /// planning (to measure the transport alone).
    pub echo: bool,
    /// Busy-poll the mocap topic instead of sleeping until woken.
    pub poll: bool,
}

/// Plans every frame until the source ends or a signal; returns the number
/// of frames handled.
pub fn run_planner(s: &PlannerProcessSettings, bus: &BusSettings) -> Result<u64> {
    let mut node = PlannerNode::new(s.config)?;
    let bus = Bus::open(&node_name(Role::Planner), bus)?;
    let beats_in = bus.subscriber::<Heartbeat>()?;
    let estimates = bus.publisher::<BallEstimateMsg>()?;
    let strikes = bus.publisher::<StrikeMsg>()?;
    let calibrations = bus.publisher::<CalibrationMsg>()?;
    let mut beats = Beats::open(&bus, Role::Planner)?;
    // Last: a mocap source that waits for its subscribers then finds every other port ready.
    let frames = bus.subscriber::<MocapFrame>()?;
    let (mut t_latest, mut handled) = (0.0, 0u64);
    let mut out = PlannerOutput::default();
    let mut failure = None;
    // Plans every waiting frame; returns the time of the last one handled.
    let mut process = || -> Result<Option<f64>> {
        let mut latest = None;
        if !s.poll {
            frames.clear_wakeups(); // a syscall: the polling loop never sleeps on them
        }
        while let Some(f) = frames.receive()? {
            if s.echo {
                strikes.publish(&StrikeMsg {
                    t: f.t,
                    frame: f.frame,
                    ..Default::default()
                })?;
            } else {
                node.process(&f, &mut out);
                estimates.publish(&out.estimate)?;
                // Before the strike command: a lock-step peer that has the
                // command has the frame's calibration too.
                if let Some(c) = &out.calibration {
                    calibrations.publish(c)?;
                }
                strikes.publish(&out.strike)?;
            }
            latest = Some(f.t);
            handled += 1;
        }
        Ok(latest)
    };
    let listeners = [(frames.listener(), None), (beats_in.listener(), None)];
    let mut on_wake = |wake| {
        let result = (|| -> Result<Flow> {
            t_latest = process()?.unwrap_or(t_latest);
            let mut source_done = false;
            beats_in.clear_wakeups();
            while let Some(hb) = beats_in.receive()? {
                source_done |= hb.ends_the_data();
            }
            if source_done || wake == Wake::Stop {
                t_latest = process()?.unwrap_or(t_latest); // everything sent before the source ended
                return Ok(Flow::Stop);
            }
            beats.beat_if_due(t_latest)?;
            Ok(Flow::Continue)
        })();
        result.unwrap_or_else(|e| {
            failure = Some(e);
            Flow::Stop
        })
    };
    if s.poll {
        // Spin: every pass handles waiting frames; heartbeats and signals once per tick.
        let mut tick = Instant::now();
        loop {
            let wake = if tick.elapsed() >= HEARTBEAT_PERIOD {
                tick = Instant::now();
                if bus.wait(std::time::Duration::ZERO) {
                    Wake::Timeout
                } else {
                    Wake::Stop
                }
            } else if frames.has_data()? {
                Wake::Data(0)
            } else {
                std::hint::spin_loop();
                continue;
            };
            if on_wake(wake) == Flow::Stop {
                break;
            }
        }
    } else {
        event_loop(&listeners, HEARTBEAT_PERIOD, on_wake)?;
    }
    if let Some(e) = failure {
        return Err(e);
    }
    beats.announce_end(&bus, t_latest, || strikes.subscribers())?;
    Ok(handled)
}
