//! Between the topic messages and the library types, and the planner's
//! per-frame pipeline that the planner process and `hitter replay` share (same
//! code on the same frames: bit-identical outputs).

use crate::messages::{self, MocapFrame};
use ball_model::EstimatorSettings;
use planner::{
    Frame, NoStrike, PlannerConfig, PlannerError, Rally, RallyOutput, RallyState, Swing,
};

/// The planner's view of a mocap frame.
pub fn frame(m: &MocapFrame) -> Frame {
    Frame {
        t: m.t,
        ball: m.ball_valid.then_some(m.ball),
        base: m.base_valid.then_some(m.base_pos),
    }
}

/// A mocap frame from a `t,x,y,z` row (NaN or missing: not seen).
pub fn mocap_from_xyz(t: f64, frame: u64, ball: Option<[f64; 3]>) -> MocapFrame {
    MocapFrame {
        t,
        frame,
        ball: ball.unwrap_or([0.0; 3]),
        ball_valid: ball.is_some(),
        base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
        ..MocapFrame::default()
    }
}

/// `StrikeCommand::reason` code of a [`NoStrike`].
pub fn reason_code(reason: &NoStrike) -> u8 {
    match reason {
        NoStrike::NoEstimate => 1,
        NoStrike::NotInFlight => 2,
        NoStrike::NotIncoming => 3,
        NoStrike::DoesNotReachPlane { .. } => 4,
        NoStrike::DoubleBounce => 5,
        NoStrike::NoBounceOnOurSide => 6,
        NoStrike::TooLate { .. } => 7,
        NoStrike::Infeasible { .. } => 8,
        NoStrike::BallLost => 9,
        NoStrike::BallChangedCourse => 10,
        NoStrike::AfterStrike => 11,
    }
}

fn state_code(s: RallyState) -> u8 {
    match s {
        RallyState::Idle => 0,
        RallyState::Tracking => 1,
        RallyState::Committed => 2,
        RallyState::Struck => 3,
    }
}

/// The planner's outputs for one frame as messages.
pub fn outputs(
    m: &MocapFrame,
    out: &RallyOutput,
) -> (messages::BallEstimate, messages::StrikeCommand) {
    let estimate = match &out.estimate {
        Some(e) => messages::BallEstimate {
            t: m.t,
            frame: m.frame,
            valid: true,
            in_flight: e.quality.in_flight,
            p: e.state.p.into(),
            v: e.state.v.into(),
            a: e.accel.into(),
            spin: e.spin.into(),
            spin_sigma: e.spin_sigma,
        },
        None => messages::BallEstimate {
            t: m.t,
            frame: m.frame,
            ..Default::default()
        },
    };
    let mut strike = messages::StrikeCommand {
        t: m.t,
        frame: m.frame,
        state: state_code(out.state),
        strikes: out.strikes,
        ..Default::default()
    };
    match &out.command {
        Ok(c) => {
            strike.valid = true;
            strike.swing = match c.swing {
                Swing::Forehand => 0,
                Swing::Backhand => 1,
            };
            strike.t_strike = c.t_strike;
            strike.racket_pos = c.racket_pos.into();
            strike.racket_vel = c.racket_vel.into();
            strike.racket_normal = c.racket_normal.into();
            let q = c.racket_quat;
            strike.racket_quat_wxyz = [q.w, q.i, q.j, q.k];
            strike.base_target = c.base_target;
            strike.landing = c.landing.into();
        }
        Err(reason) => strike.reason = reason_code(reason),
    }
    (estimate, strike)
}

/// Estimator + planner + rally state, frame by frame.
pub struct PlannerPipeline {
    rally: Rally,
}

impl PlannerPipeline {
    /// A planner for `config`, with the estimator settings of its ball model
    /// (`[predictor] model`: the spin model's estimator for `"spin"`).
    pub fn new(config: PlannerConfig) -> Result<Self, PlannerError> {
        let estimator = EstimatorSettings::for_model(config.predictor.model);
        Ok(Self {
            rally: Rally::new(config, estimator)?,
        })
    }

    /// One frame in, its estimate and strike command out.
    pub fn step(&mut self, m: &MocapFrame) -> (messages::BallEstimate, messages::StrikeCommand) {
        let out = self.rally.step(&frame(m));
        outputs(m, &out)
    }

    /// The underlying state machine.
    pub fn rally(&self) -> &Rally {
        &self.rally
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reason_codes_name_their_reasons() {
        assert_eq!(
            messages::NO_STRIKE_REASONS[reason_code(&NoStrike::BallLost) as usize],
            "ball_lost"
        );
        assert_eq!(
            messages::NO_STRIKE_REASONS[reason_code(&NoStrike::AfterStrike) as usize],
            "after_strike"
        );
        assert_eq!(
            messages::NO_STRIKE_REASONS[reason_code(&NoStrike::TooLate {
                time_to_strike: 0.0
            }) as usize],
            "too_late"
        );
    }

    #[test]
    fn the_estimator_follows_the_configured_ball_model() {
        let nospin = PlannerPipeline::new(PlannerConfig::default()).unwrap();
        assert_eq!(
            *nospin.rally().estimator_settings(),
            EstimatorSettings::default()
        );
        let mut config = PlannerConfig::default();
        config.predictor.model = ball_model::BallModel::Spin;
        let spin = PlannerPipeline::new(config).unwrap();
        assert_eq!(
            *spin.rally().estimator_settings(),
            EstimatorSettings::spin()
        );
    }

    #[test]
    fn the_pipeline_plans_a_synthetic_shot() {
        let mut p = PlannerPipeline::new(PlannerConfig::default()).unwrap();
        let predictor =
            ball_model::Predictor::with_params(ball_model::BallParams::default()).unwrap();
        let start = ball_model::BallState::new(0.0, [1.2, 0.1, 0.3], [-5.5, -0.2, 1.0]);
        let mut planned = 0;
        for k in 0..200u64 {
            let t = k as f64 / 360.0;
            let s = predictor.predict_until(&start, t).unwrap().state;
            let (_, strike) = p.step(&mocap_from_xyz(t, k, Some(s.p.into())));
            planned += strike.valid as usize;
        }
        assert!(planned > 50, "{planned} frames with a strike");
    }
}
