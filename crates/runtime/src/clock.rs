//! The free-running runner: a node ticked at a fixed rate on a monotonic
//! clock, as a robot needs it (the lock-step runner of a rehearsal ticks on
//! the simulator's messages instead).

use std::time::{Duration, Instant};

/// Time since the runner started, and a way to wait for a later time.
pub trait Clock {
    /// Time since the clock's start.
    fn now(&self) -> Duration;
    /// Waits until `t` (since the start); false when the wait was cut short by
    /// a stop request (SIGINT/SIGTERM).
    fn sleep_until(&mut self, t: Duration) -> bool;
}

/// The machine's monotonic clock; waits through the bus, so a signal ends them.
pub struct BusClock<'a> {
    start: Instant,
    bus: &'a mocap_io::Bus,
}

impl<'a> BusClock<'a> {
    /// A clock that starts now.
    pub fn new(bus: &'a mocap_io::Bus) -> Self {
        Self {
            start: Instant::now(),
            bus,
        }
    }
}

impl Clock for BusClock<'_> {
    fn now(&self) -> Duration {
        self.start.elapsed()
    }
    fn sleep_until(&mut self, t: Duration) -> bool {
        let now = self.now();
        now >= t || self.bus.wait(t - now)
    }
}

/// One tick of a [`Periodic`] runner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickInfo {
    /// Ticks since the start (skipped ones counted).
    pub index: u64,
    /// How late the tick began after its due time.
    pub late: Duration,
}

/// Ticks at a fixed period. A tick that overruns whole periods does not make
/// the runner burst to catch up: the missed ticks are counted as overruns
/// and the next tick is the next one due on the original grid.
#[derive(Debug, Clone)]
pub struct Periodic {
    period: Duration,
    next: u64,
    overruns: u64,
}

impl Periodic {
    /// `rate_hz` ticks per second, the first due at once; `None` for a rate
    /// that is not positive and finite (or above 100 kHz).
    pub fn new(rate_hz: f64) -> Option<Self> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1e5) {
            return None;
        }
        Some(Self {
            period: Duration::from_secs_f64(1.0 / rate_hz),
            next: 0,
            overruns: 0,
        })
    }

    /// The period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Ticks skipped because an earlier one ran past their whole period.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Waits for the next tick; `None` once a stop was requested.
    pub fn wait(&mut self, clock: &mut impl Clock) -> Option<TickInfo> {
        let due = |k: u64| self.period.saturating_mul(k.min(u32::MAX as u64) as u32);
        let now = clock.now();
        // Ticks whose whole period has already passed are skipped.
        let behind = now.as_nanos() / self.period.as_nanos().max(1);
        let behind = u64::try_from(behind).unwrap_or(u64::MAX);
        if behind > self.next {
            self.overruns += behind - self.next;
            self.next = behind;
        }
        let index = self.next;
        if !clock.sleep_until(due(index)) {
            return None;
        }
        self.next += 1;
        Some(TickInfo {
            index,
            late: clock.now().saturating_sub(due(index)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock that jumps: sleeping takes it to the wake time, work advances it by hand.
    struct Fake {
        now: Duration,
        stop_at: Option<Duration>,
    }

    impl Clock for Fake {
        fn now(&self) -> Duration {
            self.now
        }
        fn sleep_until(&mut self, t: Duration) -> bool {
            if self.stop_at.is_some_and(|s| t >= s) {
                return false;
            }
            self.now = self.now.max(t);
            true
        }
    }

    #[test]
    fn ticks_fall_on_the_period_grid_and_overruns_skip_ahead() {
        let ms = Duration::from_millis;
        let mut clock = Fake {
            now: ms(0),
            stop_at: None,
        };
        let mut run = Periodic::new(50.0).unwrap();
        assert_eq!(run.period(), ms(20));
        let ticks: Vec<u64> = (0..3)
            .map(|_| run.wait(&mut clock).unwrap().index)
            .collect();
        assert_eq!((ticks, clock.now), (vec![0, 1, 2], ms(40)));
        // Tick 2's work takes 53 ms: tick 3's whole period (60-80 ms) has
        // passed, so it is skipped; tick 4 (80-100 ms) runs at once, late.
        clock.now = ms(93);
        let t = run.wait(&mut clock).unwrap();
        assert_eq!((t.index, t.late, run.overruns()), (4, ms(13), 1));
        // Tick 4 ran to 125 ms: tick 5 is skipped, tick 6 (due at 120) runs.
        clock.now = ms(125);
        let t = run.wait(&mut clock).unwrap();
        assert_eq!((t.index, t.late, run.overruns()), (6, ms(5), 2));
        // On time again: tick 7 waits for its due time.
        let t = run.wait(&mut clock).unwrap();
        assert_eq!((t.index, t.late, clock.now), (7, ms(0), ms(140)));
    }

    #[test]
    fn a_stop_request_ends_the_wait_and_bad_rates_are_refused() {
        let mut clock = Fake {
            now: Duration::ZERO,
            stop_at: Some(Duration::from_millis(30)),
        };
        let mut run = Periodic::new(100.0).unwrap();
        let n = std::iter::from_fn(|| run.wait(&mut clock)).count();
        assert_eq!(n, 3, "ticks at 0, 10 and 20 ms, then the stop");
        for bad in [0.0, -50.0, f64::NAN, f64::INFINITY, 1e9] {
            assert!(Periodic::new(bad).is_none(), "{bad}");
        }
    }
}
