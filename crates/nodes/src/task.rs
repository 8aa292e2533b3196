//! The task a controller follows, from the planner's strike commands.

use messages::StrikeMsg;
use policy_runtime::TaskCommand;

/// The latest command's racket target while a strike is planned, else no
/// target and the last base target. The in-process session and the
/// controller process both build their tasks with it, so the two runs give
/// the controller the same input.
#[derive(Debug, Clone, Copy)]
pub struct TaskTracker {
    latest: StrikeMsg,
    base_target: [f64; 2],
}

impl TaskTracker {
    /// Before any command: hold the base at `base_xy`.
    pub fn new(base_xy: [f64; 2]) -> Self {
        Self {
            latest: StrikeMsg::default(),
            base_target: base_xy,
        }
    }

    /// Takes the planner's answer to one mocap frame.
    pub fn observe(&mut self, strike: &StrikeMsg) {
        self.latest = *strike;
    }

    /// Takes the latest strike command's base target, if it has a plan (at
    /// a control tick; [`TaskTracker::task`] does it too).
    pub fn update_base_target(&mut self) {
        if self.latest.valid {
            self.base_target = self.latest.base_target;
        }
    }

    /// The task at time `now` (a control tick).
    pub fn task(&mut self, now: f64) -> TaskCommand {
        self.update_base_target();
        let s = &self.latest;
        if s.valid {
            TaskCommand {
                base_target_xy: s.base_target,
                racket_pos: s.racket_pos,
                racket_vel: s.racket_vel,
                time_to_strike: s.t_strike - now,
            }
        } else {
            TaskCommand {
                base_target_xy: self.base_target,
                racket_pos: [0.0; 3],
                racket_vel: [0.0; 3],
                time_to_strike: -1.0,
            }
        }
    }

    /// Where the base should go (the last planned base target).
    pub fn base_target(&self) -> [f64; 2] {
        self.base_target
    }
}
