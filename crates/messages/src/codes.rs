//! The enums behind the messages' one-byte codes.
//!
//! The wire layouts keep plain `u8` fields (a `#[repr(C)]` payload must accept
//! any byte another process writes, and the JSON logs carry the numbers), so
//! each enum converts from its code with `from_code`, which maps an unknown
//! byte to a named fall-back instead of trusting it, and back with `code`.

use serde::{Deserialize, Serialize};

macro_rules! code_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident { $($(#[$vmeta:meta])* $variant:ident = $code:literal => $text:literal,)+ }
        unknown = $unknown:ident;
    ) => {
        $(#[$meta])*
        #[repr(u8)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        #[serde(into = "u8", from = "u8")]
        pub enum $name { $($(#[$vmeta])* $variant = $code,)+ }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The byte on the wire.
            pub const fn code(self) -> u8 {
                self as u8
            }

            /// The value of a byte from the wire; an unknown byte is
            #[doc = concat!("[`", stringify!($name), "::", stringify!($unknown), "`].")]
            pub const fn from_code(code: u8) -> Self {
                match code {
                    $($code => $name::$variant,)+
                    _ => $name::$unknown,
                }
            }

            /// The snake_case name, as logs and reports print it.
            pub const fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl From<$name> for u8 {
            fn from(v: $name) -> u8 {
                v.code()
            }
        }

        impl From<u8> for $name {
            fn from(code: u8) -> Self {
                $name::from_code(code)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

code_enum! {
    /// Who sent a heartbeat (and names the process's iceoryx2 node).
    pub enum Role {
        /// Recorded mocap, or a motion-capture client.
        Mocap = 0 => "mocap",
        /// Estimator and strike planner.
        Planner = 1 => "planner",
        /// The MCAP recorder.
        Recorder = 2 => "recorder",
        /// The whole-body controller.
        Controller = 3 => "controller",
        /// The simulator (lock-step rehearsal).
        Sim = 4 => "sim",
        /// Anything else, and an unknown code.
        Other = 5 => "other",
        /// The robot bridge (DDS).
        Bridge = 6 => "bridge",
    }
    unknown = Other;
}

impl Role {
    /// A role whose end (a [`BeatState::Finished`] heartbeat) ends the data:
    /// recorded mocap or the simulator.
    pub const fn is_source(self) -> bool {
        matches!(self, Role::Mocap | Role::Sim | Role::Bridge)
    }
}

code_enum! {
    /// A heartbeat's news.
    pub enum BeatState {
        /// Working.
        Running = 0 => "running",
        /// Done: a source has no more data, a consumer has handled all of it.
        Finished = 1 => "finished",
        /// Stopping on a signal or an error (also an unknown code).
        Stopping = 2 => "stopping",
    }
    unknown = Stopping;
}

code_enum! {
    /// The rally state machine's state after a frame (`planner::RallyState`).
    pub enum RallyPhase {
        /// No ball in play.
        Idle = 0 => "idle",
        /// An incoming ball is tracked and planned for.
        Tracking = 1 => "tracking",
        /// The strike is committed: the plan is frozen.
        Committed = 2 => "committed",
        /// Struck; waiting for the ball to leave (also an unknown code).
        Struck = 3 => "struck",
    }
    unknown = Struck;
}

code_enum! {
    /// Why a frame has no strike (`planner::NoStrike`, without its details).
    pub enum NoStrikeReason {
        /// A strike is planned.
        None = 0 => "none",
        NoEstimate = 1 => "no_estimate",
        NotInFlight = 2 => "not_in_flight",
        NotIncoming = 3 => "not_incoming",
        DoesNotReachPlane = 4 => "does_not_reach_plane",
        DoubleBounce = 5 => "double_bounce",
        NoBounceOnOurSide = 6 => "no_bounce_on_our_side",
        TooLate = 7 => "too_late",
        Infeasible = 8 => "infeasible",
        BallLost = 9 => "ball_lost",
        BallChangedCourse = 10 => "ball_changed_course",
        AfterStrike = 11 => "after_strike",
        /// A code this build does not know.
        Unknown = 12 => "unknown",
    }
    unknown = Unknown;
}

code_enum! {
    /// Which side of the body the racket strikes on.
    pub enum Swing {
        Forehand = 0 => "forehand",
        /// Also an unknown code.
        Backhand = 1 => "backhand",
    }
    unknown = Backhand;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_unknown_bytes_fall_back() {
        for r in Role::ALL {
            assert_eq!(Role::from_code(r.code()), *r);
        }
        for r in NoStrikeReason::ALL {
            assert_eq!(NoStrikeReason::from_code(r.code()), *r);
        }
        assert_eq!(NoStrikeReason::from_code(200), NoStrikeReason::Unknown);
        assert_eq!(Role::from_code(9), Role::Other);
        assert_eq!(NoStrikeReason::BallLost.as_str(), "ball_lost");
        assert_eq!(serde_json::to_string(&Swing::Backhand).unwrap(), "1");
        assert_eq!(serde_json::from_str::<Swing>("0").unwrap(), Swing::Forehand);
    }
}
