//! The strike planner: from a ball estimate to a [`StrikeCommand`].

use crate::aim::{plan_return, Violation};
use crate::config::{ConfigError, PlannerConfig};
use crate::racket::{racket_orientation, Swing};
use ball_model::{
    BallEstimate, BallParams, BallState, Prediction, Predictor, PredictorError, PredictorSettings,
    StopReason,
};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// What the whole-body controller executes: where, when and how to hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrikeCommand {
    /// Absolute strike time, s (mocap clock).
    pub t_strike: f64,
    /// Racket (face centre) position at the strike: the predicted ball centre
    /// on the hit plane, m.
    pub racket_pos: Vector3<f64>,
    /// Racket velocity at the strike, m/s.
    pub racket_vel: Vector3<f64>,
    /// Racket face normal (unit).
    pub racket_normal: Vector3<f64>,
    /// Racket orientation (racket frame: z normal, x toward the grip).
    pub racket_quat: UnitQuaternion<f64>,
    /// Base target (x, y), m; the base faces +x.
    pub base_target: [f64; 2],
    pub swing: Swing,
    /// Predicted incoming ball velocity at the strike, m/s.
    pub v_in: Vector3<f64>,
    /// Planned ball velocity right after the impact, m/s.
    pub v_out: Vector3<f64>,
    /// Planned landing point [x, y, z], m.
    pub landing: Vector3<f64>,
    /// Planned flight time of the return, s.
    pub flight_time: f64,
    /// True when limits forced a landing point or flight time other than the preferred.
    pub constrained: bool,
}

/// Why there is no strike command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum NoStrike {
    /// No ball estimate yet.
    NoEstimate,
    /// The ball is not in free flight (held, rolling, on the floor).
    NotInFlight,
    /// The ball does not come toward us.
    NotIncoming,
    /// The predicted flight stops before the hit plane.
    DoesNotReachPlane { stop: StopReason },
    /// The ball would bounce twice on our side before the hit plane.
    DoubleBounce,
    /// The ball would cross the hit plane without bouncing on our side (long ball).
    NoBounceOnOurSide,
    /// Too little time is left to strike.
    TooLate { time_to_strike: f64 },
    /// No feasible return exists.
    Infeasible { violation: Violation },
    /// The ball was lost (no sample for longer than the dropout timeout).
    BallLost,
    /// The ball changed course (hit by someone else, a second ball).
    BallChangedCourse,
    /// Waiting for the struck ball to leave.
    AfterStrike,
}

impl std::fmt::Display for NoStrike {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoStrike::NoEstimate => write!(f, "no ball estimate yet"),
            NoStrike::NotInFlight => write!(f, "the ball is not in flight"),
            NoStrike::NotIncoming => write!(f, "the ball is not coming toward the robot"),
            NoStrike::DoesNotReachPlane { stop } => {
                write!(f, "the ball does not reach the hit plane ({stop:?})")
            }
            NoStrike::DoubleBounce => {
                write!(f, "the ball bounces twice on our side before the hit plane")
            }
            NoStrike::NoBounceOnOurSide => write!(
                f,
                "the ball crosses the hit plane without bouncing on our side"
            ),
            NoStrike::TooLate { time_to_strike } => {
                write!(f, "too late to strike ({time_to_strike:.3} s left)")
            }
            NoStrike::Infeasible { violation } => write!(f, "no feasible return: {violation}"),
            NoStrike::BallLost => write!(f, "the ball was lost"),
            NoStrike::BallChangedCourse => write!(f, "the ball changed course"),
            NoStrike::AfterStrike => write!(f, "waiting for the struck ball to leave"),
        }
    }
}

/// Errors building a planner.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Predictor(#[from] PredictorError),
}

/// Bounces seen on our side since the ball crossed the net, when known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BouncesSeen {
    /// Not known (a single state): 0 or 1 predicted bounces are both accepted.
    Unknown,
    /// `count` were observed, the last one detected at time `last_t`; predicted
    /// bounces before `last_t` are those already seen (a held pre-bounce
    /// estimate predicts the bounce it was held across).
    Observed { count: u32, last_t: f64 },
}

/// The strike planner (no I/O, no allocation per call).
#[derive(Debug, Clone)]
pub struct StrikePlanner {
    config: PlannerConfig,
    incoming: Predictor,
    flight: Predictor,
    /// Racket velocity along its normal beyond the commanded one, m/s
    /// (on-line calibration; 0 as configured).
    velocity_bias: f64,
}

impl StrikePlanner {
    /// Validates the configuration and builds the predictors.
    pub fn new(config: PlannerConfig) -> Result<Self, PlannerError> {
        config.validate()?;
        let incoming = Predictor::new(config.ball, config.table, config.predictor)?;
        // The return flights need no spin term (and use the same RK4 step).
        let flight_settings = PredictorSettings {
            dt: config.predictor.dt,
            residual_accel_gain: 0.0,
            ..config.predictor
        };
        let flight = Predictor::new(config.ball, config.table, flight_settings)?;
        Ok(Self {
            config,
            incoming,
            flight,
            velocity_bias: 0.0,
        })
    }

    /// The same planner with other ball parameters and racket velocity bias
    /// (what [`crate::calibration`] learned). Allocation-free.
    pub fn recalibrated(&self, ball: BallParams, velocity_bias: f64) -> Result<Self, PlannerError> {
        let planner = Self::new(PlannerConfig {
            ball,
            ..self.config
        })?;
        Ok(Self {
            velocity_bias,
            ..planner
        })
    }

    /// The racket velocity bias taken off every command, m/s.
    pub fn velocity_bias(&self) -> f64 {
        self.velocity_bias
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The predictor used for incoming balls.
    pub fn predictor(&self) -> &Predictor {
        &self.incoming
    }

    /// The predictor used for returns (no spin term).
    pub fn flight_predictor(&self) -> &Predictor {
        &self.flight
    }

    /// Forehand for a racket on the robot's right (`racket_y < base_y`),
    /// backhand on its left; inside `±swing_hysteresis` of the base the
    /// previous choice is kept (forehand when there is none).
    pub fn choose_swing(&self, racket_y: f64, base_y: f64, previous: Option<Swing>) -> Swing {
        let h = self.config.swing_hysteresis;
        if self.config.forehand_only || racket_y < base_y - h {
            Swing::Forehand
        } else if racket_y > base_y + h {
            Swing::Backhand
        } else {
            previous.unwrap_or(if racket_y <= base_y {
                Swing::Forehand
            } else {
                Swing::Backhand
            })
        }
    }

    /// The base target for a strike at `racket_pos`: the striking plane lies
    /// `strike_plane_offset` in front of the base, and the racket is
    /// `forehand_offset` to the base's right (or `backhand_offset` to its left).
    pub fn base_target(&self, racket_pos: &Vector3<f64>, swing: Swing) -> [f64; 2] {
        let c = &self.config;
        let y = match swing {
            Swing::Forehand => racket_pos.y + c.forehand_offset,
            Swing::Backhand => racket_pos.y - c.backhand_offset,
        };
        [racket_pos.x - c.strike_plane_offset, y]
    }

    /// Predicts the incoming ball to the hit plane.
    pub fn predict(&self, estimate: &BallEstimate) -> Result<Prediction, NoStrike> {
        if !estimate.is_usable() {
            return Err(NoStrike::NotInFlight);
        }
        let plane = self.config.hit_plane_x;
        let hit = self
            .incoming
            .predict_estimate(estimate, plane)
            .map_err(|_| NoStrike::NotInFlight)?;
        match hit.stop {
            StopReason::ReachedPlane => Ok(hit),
            StopReason::Receding => Err(NoStrike::NotIncoming),
            stop => Err(NoStrike::DoesNotReachPlane { stop }),
        }
    }

    /// Plans a strike from an estimate at time `now`. `swing: None` chooses it
    /// from the racket position and `base_y` (no hysteresis memory).
    pub fn plan(
        &self,
        estimate: &BallEstimate,
        now: f64,
        swing: Option<Swing>,
        base_y: f64,
        seen: BouncesSeen,
    ) -> Result<StrikeCommand, NoStrike> {
        let hit = self.predict(estimate)?;
        self.plan_prediction(&hit, now, swing, base_y, seen)
    }

    /// Plans a strike for a ball state (as `hitter plan --state`).
    pub fn plan_state(&self, state: &BallState) -> Result<StrikeCommand, NoStrike> {
        let hit = self
            .incoming
            .predict_to_plane(state, self.config.hit_plane_x)
            .map_err(|_| NoStrike::NotInFlight)?;
        match hit.stop {
            StopReason::ReachedPlane => {}
            StopReason::Receding => return Err(NoStrike::NotIncoming),
            stop => return Err(NoStrike::DoesNotReachPlane { stop }),
        }
        self.plan_prediction(&hit, state.t, None, 0.0, BouncesSeen::Unknown)
    }

    pub fn plan_prediction(
        &self,
        hit: &Prediction,
        now: f64,
        swing: Option<Swing>,
        base_y: f64,
        seen: BouncesSeen,
    ) -> Result<StrikeCommand, NoStrike> {
        let after = match seen {
            BouncesSeen::Observed { last_t, .. } => last_t,
            BouncesSeen::Unknown => f64::NEG_INFINITY,
        };
        let ours = hit
            .bounces
            .as_slice()
            .iter()
            .filter(|b| b.p.x < 0.0 && b.t > after)
            .count() as u32;
        match seen {
            BouncesSeen::Observed { count, .. } if count + ours == 0 => {
                return Err(NoStrike::NoBounceOnOurSide)
            }
            BouncesSeen::Observed { count, .. } if count + ours > 1 => {
                return Err(NoStrike::DoubleBounce)
            }
            BouncesSeen::Unknown if ours > 1 => return Err(NoStrike::DoubleBounce),
            _ => {}
        }
        let time_to_strike = hit.state.t - now;
        if time_to_strike < self.config.min_time_to_strike {
            return Err(NoStrike::TooLate { time_to_strike });
        }
        let p_r = hit.state.p;
        let v_in = hit.state.v;
        let aim = plan_return(&self.config, &self.flight, &p_r, &v_in, self.velocity_bias)
            .map_err(|violation| NoStrike::Infeasible { violation })?;
        let swing = swing.unwrap_or_else(|| self.choose_swing(p_r.y, base_y, None));
        Ok(StrikeCommand {
            t_strike: hit.state.t,
            racket_pos: p_r,
            racket_vel: aim.racket_vel,
            racket_normal: aim.normal,
            racket_quat: racket_orientation(&aim.normal, swing),
            base_target: self.base_target(&p_r, swing),
            swing,
            v_in,
            v_out: aim.v_out,
            landing: aim.landing,
            flight_time: aim.flight_time,
            constrained: aim.constrained,
        })
    }
}
