//! The rally state machine, fed one mocap frame at a time:
//! idle → tracking → committed → struck → idle.
//!
//! - **Idle**: no ball coming. A usable estimate whose prediction reaches the
//!   hit plane starts **tracking**.
//! - **Tracking**: a command every frame; the swing type follows the ball with
//!   hysteresis. `commit_time` before the strike it is frozen: **committed**.
//! - **Committed**: the command is refreshed with the frozen swing; if the
//!   ball is briefly lost or a frame gives no plan, the last command stands.
//!   At the strike time the strike counts and the machine goes to **struck**
//!   (also when the ball changes course up to 50 ms before it: our racket
//!   met it early).
//! - **Struck**: no command until the ball leaves (moves toward +x) or
//!   `struck_timeout` passes; so one incoming ball gets at most one strike.
//!
//! A ball that changes course (the estimator restarts on a run of outliers: a
//! second ball, a hit by someone else) or is lost for longer than
//! `dropout_timeout` before the commit returns the machine to idle; after the
//! commit only a change of course aborts the strike. In **struck**, a ball
//! seen incoming on the opponent's half is the next ball. Bounces on
//! our side are counted from the estimator's bounce events so that a long ball
//! (no bounce) or a double bounce gets no strike. Every frame also feeds the
//! on-line calibration ([`crate::calibration`]), which may re-tune the
//! planner and the estimator from the next frame on. Deterministic: the
//! output depends only on the frames.

use crate::calibration::{Calibration, CalibrationEstimate};
use crate::config::PlannerConfig;
use crate::racket::Swing;
use crate::strike::{BouncesSeen, NoStrike, PlannerError, StrikeCommand, StrikePlanner};
use ball_model::{BallEstimate, Estimator, EstimatorSettings, SampleEvent};
use serde::Serialize;

/// A committed ball that changes course this little before its strike
/// time was struck (the racket met it early), s.
const EARLY_HIT: f64 = 0.05;

/// One mocap frame as the planner sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Time, s (mocap clock).
    pub t: f64,
    /// Ball centre in the table frame, when tracked.
    pub ball: Option<[f64; 3]>,
    /// Robot base position in the table frame, when tracked.
    pub base: Option<[f64; 3]>,
}

/// The machine's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RallyState {
    Idle,
    Tracking,
    Committed,
    Struck,
}

impl RallyState {
    pub fn as_str(self) -> &'static str {
        match self {
            RallyState::Idle => "idle",
            RallyState::Tracking => "tracking",
            RallyState::Committed => "committed",
            RallyState::Struck => "struck",
        }
    }
}

/// What the machine emits every frame: a command, or the reason there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RallyOutput {
    pub state: RallyState,
    pub command: Result<StrikeCommand, NoStrike>,
    /// The latest ball estimate.
    pub estimate: Option<BallEstimate>,
    /// Strikes committed so far.
    pub strikes: u32,
    /// The on-line calibration's estimates, on the frames that changed them.
    pub calibration: Option<CalibrationEstimate>,
}

/// The rally state machine: estimator + strike planner + state.
#[derive(Debug, Clone)]
pub struct Rally {
    planner: StrikePlanner,
    estimator: Estimator,
    state: RallyState,
    swing: Option<Swing>,
    last: Option<StrikeCommand>,
    last_seen: Option<f64>,
    base_y: f64,
    bounces_ours: u32,
    last_bounce_t: f64,
    struck_at: f64,
    strikes: u32,
    calibration: Calibration,
    /// The estimate after the previous frame (the pre-bounce one at a bounce).
    previous: Option<BallEstimate>,
}

impl Rally {
    /// Builds the machine; all buffers are allocated here.
    pub fn new(config: PlannerConfig, estimator: EstimatorSettings) -> Result<Self, PlannerError> {
        let planner = StrikePlanner::new(config)?;
        let estimator =
            Estimator::new(estimator, config.ball, config.table).map_err(|e| match e {
                ball_model::EstimatorError::Params(p) => PlannerError::Config(p.into()),
                ball_model::EstimatorError::Settings { name, reason } => {
                    PlannerError::Config(crate::config::ConfigError::Invalid {
                        name,
                        reason: reason.to_string(),
                    })
                }
            })?;
        let calibration = Calibration::new(config.calibration, config.ball, config.predictor.model);
        Ok(Self {
            planner,
            estimator,
            calibration,
            previous: None,
            state: RallyState::Idle,
            swing: None,
            last: None,
            last_seen: None,
            base_y: 0.0,
            bounces_ours: 0,
            last_bounce_t: f64::NEG_INFINITY,
            struck_at: f64::NEG_INFINITY,
            strikes: 0,
        })
    }

    /// The ball state estimator's settings.
    pub fn estimator_settings(&self) -> &EstimatorSettings {
        self.estimator.settings()
    }

    pub fn planner(&self) -> &StrikePlanner {
        &self.planner
    }

    pub fn state(&self) -> RallyState {
        self.state
    }

    pub fn strikes(&self) -> u32 {
        self.strikes
    }

    /// The on-line calibration.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Processes one frame. Allocation-free.
    pub fn step(&mut self, frame: &Frame) -> RallyOutput {
        if let Some(b) = frame.base.filter(|b| b.iter().all(|x| x.is_finite())) {
            self.base_y = b[1];
        }
        let event = frame.ball.map(|p| {
            let u = self.estimator.push(frame.t, p);
            if u.event != SampleEvent::Invalid {
                self.last_seen = Some(frame.t);
            }
            u.event
        });
        let estimate = self.estimator.estimate();
        let calibration = self.calibrate(frame.t, event, estimate.as_ref());
        self.previous = estimate;
        let command = self.advance(frame.t, event, estimate.as_ref());
        RallyOutput {
            state: self.state,
            command,
            estimate,
            strikes: self.strikes,
            calibration,
        }
    }

    /// Feeds the calibration this frame's news and, when an estimate
    /// changed, plans (and estimates) with it from this frame on.
    fn calibrate(
        &mut self,
        now: f64,
        event: Option<SampleEvent>,
        estimate: Option<&BallEstimate>,
    ) -> Option<CalibrationEstimate> {
        match event {
            Some(SampleEvent::Bounce) => self.calibration.bounced(now, self.previous.as_ref()),
            Some(
                SampleEvent::GapReset | SampleEvent::OutlierReset | SampleEvent::TimeJumpReset,
            ) => self.calibration.restarted(now),
            _ => {}
        }
        let kind = self
            .calibration
            .observe(now, estimate, self.planner.flight_predictor())?;
        if self.calibration.settings().enabled {
            let params = self.calibration.params();
            let bias = self.calibration.velocity_bias();
            // The estimates stay inside their bounds, which valid parameters
            // contain; should one not, the planner keeps what it had.
            if let Ok(planner) = self.planner.recalibrated(params, bias) {
                if self.estimator.set_params(params).is_ok() {
                    self.planner = planner;
                }
            }
        }
        Some(self.calibration.estimate(kind))
    }

    fn go_idle(&mut self, reason: NoStrike) -> Result<StrikeCommand, NoStrike> {
        self.state = RallyState::Idle;
        self.last = None;
        self.swing = None;
        Err(reason)
    }

    fn advance(
        &mut self,
        now: f64,
        event: Option<SampleEvent>,
        estimate: Option<&BallEstimate>,
    ) -> Result<StrikeCommand, NoStrike> {
        let lost = self
            .last_seen
            .is_none_or(|t| now - t > self.planner.config().dropout_timeout);
        // A run of outliers means a different motion (a second ball, a hit by
        // someone else); a gap alone does not (the lost timeout covers it).
        let restarted = event == Some(SampleEvent::OutlierReset);
        if event == Some(SampleEvent::Bounce) && estimate.is_some_and(|e| e.state.p.x < 0.0) {
            self.bounces_ours += 1;
            self.last_bounce_t = now;
        }
        match self.state {
            RallyState::Struck => {
                let leaving = estimate.is_some_and(|e| e.is_usable() && e.state.v.x > 0.0);
                // A ball coming from the opponent's half is the next one.
                let next_ball = estimate
                    .is_some_and(|e| e.is_usable() && e.state.p.x > 0.0 && e.state.v.x < 0.0);
                if leaving
                    || next_ball
                    || now - self.struck_at > self.planner.config().struck_timeout
                {
                    return self.go_idle(NoStrike::AfterStrike);
                }
                Err(NoStrike::AfterStrike)
            }
            RallyState::Committed => {
                let last = self.last.expect("a committed machine has a command");
                // The ball changing course just before the strike time is
                // our racket meeting it early: the strike happened.
                let hit_early = restarted && now >= last.t_strike - EARLY_HIT;
                if now >= last.t_strike || hit_early {
                    self.state = RallyState::Struck;
                    self.struck_at = now;
                    self.strikes += 1;
                    self.calibration.struck(&last);
                    return Err(NoStrike::AfterStrike);
                }
                if restarted {
                    return self.go_idle(NoStrike::BallChangedCourse);
                }
                match estimate.map(|e| self.plan(e, now)) {
                    Some(Ok(cmd)) => {
                        self.last = Some(cmd);
                        Ok(cmd)
                    }
                    // Keep executing the committed strike through brief trouble.
                    _ => Ok(last),
                }
            }
            RallyState::Idle | RallyState::Tracking => {
                if self.state == RallyState::Tracking && (restarted || lost) {
                    let reason = if lost {
                        NoStrike::BallLost
                    } else {
                        NoStrike::BallChangedCourse
                    };
                    return self.go_idle(reason);
                }
                if self.state == RallyState::Idle {
                    // A ball on the opponent's half is a new one: forget old bounces.
                    if estimate.is_some_and(|e| e.state.p.x > 0.0) {
                        self.bounces_ours = 0;
                        self.last_bounce_t = f64::NEG_INFINITY;
                    }
                }
                let Some(e) = estimate else {
                    return Err(NoStrike::NoEstimate);
                };
                match self.plan(e, now) {
                    Ok(cmd) => {
                        self.swing = Some(cmd.swing);
                        self.last = Some(cmd);
                        self.state = if cmd.t_strike - now <= self.planner.config().commit_time {
                            RallyState::Committed
                        } else {
                            RallyState::Tracking
                        };
                        Ok(cmd)
                    }
                    Err(reason) => {
                        if self.state == RallyState::Tracking {
                            return self.go_idle(reason);
                        }
                        Err(reason)
                    }
                }
            }
        }
    }

    fn plan(&self, e: &BallEstimate, now: f64) -> Result<StrikeCommand, NoStrike> {
        let hit = self.planner.predict(e)?;
        let swing = match self.state {
            RallyState::Committed => self.swing,
            _ => Some(
                self.planner
                    .choose_swing(hit.state.p.y, self.base_y, self.swing),
            ),
        };
        let seen = BouncesSeen::Observed {
            count: self.bounces_ours,
            last_t: self.last_bounce_t,
        };
        self.planner
            .plan_prediction(&hit, now, swing, self.base_y, seen)
    }
}
