//! Heartbeats: every role announces itself on `hitter/heartbeat` while it
//! works and once more, repeatedly, when it is done.

use crate::error::Result;
use messages::{BeatState, Heartbeat, Role};
use mocap_io::transport::Publisher;
use mocap_io::Bus;
use std::time::{Duration, Instant};

/// How often a role sends a heartbeat while it works.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// The iceoryx2 node name of this process in `role`.
pub fn node_name(role: Role) -> String {
    format!("hitter-{}-{}", role.as_str(), std::process::id())
}

/// A role's heartbeat publisher with its counter.
pub struct Beats {
    publisher: Publisher<Heartbeat>,
    role: Role,
    seq: u64,
    last: Instant,
}

impl Beats {
    /// Opens `hitter/heartbeat` for `role`.
    pub fn open(bus: &Bus, role: Role) -> Result<Self> {
        Ok(Self {
            publisher: bus.publisher()?,
            role,
            seq: 0,
            last: Instant::now(),
        })
    }

    /// Sends one heartbeat now.
    pub fn beat(&mut self, state: BeatState, t: f64) -> Result<()> {
        self.seq += 1;
        let beat = Heartbeat::new(self.role, state, t, self.seq);
        self.publisher.publish(&beat)?;
        self.last = Instant::now();
        Ok(())
    }

    /// Sends a running heartbeat if the period has passed since the last.
    pub fn beat_if_due(&mut self, t: f64) -> Result<()> {
        if self.last.elapsed() >= HEARTBEAT_PERIOD {
            self.beat(BeatState::Running, t)?;
        }
        Ok(())
    }

    /// Announces that this role is done (a [`BeatState::Finished`] heartbeat)
    /// every 20 ms until `readers()` of its outputs have all left, 5 s have
    /// passed or a signal arrives: a sample still queued when its publisher
    /// exits is not delivered, so one message is not enough, and a reader
    /// leaves once it saw it.
    pub fn announce_end(&mut self, bus: &Bus, t: f64, readers: impl Fn() -> usize) -> Result<()> {
        let ending = Instant::now();
        loop {
            self.beat(BeatState::Finished, t)?;
            if readers() == 0
                || ending.elapsed() > Duration::from_secs(5)
                || !bus.wait(Duration::from_millis(20))
            {
                return Ok(());
            }
        }
    }
}
