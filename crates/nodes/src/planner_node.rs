//! The planner node: estimator, predictor, strike planner and rally state
//! machine, one mocap frame at a time. The planner process, the in-process
//! session and `hitter replay` all run it, so the same frames give
//! bit-identical outputs.

use ball_model::EstimatorSettings;
use messages::{
    BallEstimateMsg, CalibrationMsg, MocapFrame, NoStrikeReason, RallyPhase, StrikeMsg, Swing,
};
use planner::{
    CalibrationEstimate, Frame, NoStrike, ObservationKind, PlannerConfig, PlannerError, Rally,
    RallyOutput, RallyState,
};

/// What the planner answers to one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlannerOutput {
    /// The estimator's ball state (`valid` false before it has one).
    pub estimate: BallEstimateMsg,
    /// The strike command, or the reason there is none.
    pub strike: StrikeMsg,
    /// The on-line calibration, when this frame changed it.
    pub calibration: Option<CalibrationMsg>,
}

/// Estimator + planner + rally state, frame by frame.
pub struct PlannerNode {
    rally: Rally,
}

impl PlannerNode {
    /// A planner for `config`, with the estimator settings of its ball model
    /// (`[predictor] model`: the spin model's estimator for `"spin"`).
    pub fn new(config: PlannerConfig) -> Result<Self, PlannerError> {
        let estimator = EstimatorSettings::for_model(config.predictor.model);
        Ok(Self {
            rally: Rally::new(config, estimator)?,
        })
    }

    /// One frame in, its estimate and strike command out. Allocation-free.
    pub fn process(&mut self, frame: &MocapFrame, out: &mut PlannerOutput) {
        let result = self.rally.step(&planner_frame(frame));
        outputs(frame, &result, out);
    }

    /// The underlying state machine.
    pub fn rally(&self) -> &Rally {
        &self.rally
    }
}

/// The planner's view of a mocap frame.
pub fn planner_frame(m: &MocapFrame) -> Frame {
    Frame {
        t: m.t,
        ball: m.ball_valid.then_some(m.ball),
        base: m.base_valid.then_some(m.base_pos),
    }
}

/// The message code of a [`NoStrike`].
pub fn no_strike_reason(reason: &NoStrike) -> NoStrikeReason {
    match reason {
        NoStrike::NoEstimate => NoStrikeReason::NoEstimate,
        NoStrike::NotInFlight => NoStrikeReason::NotInFlight,
        NoStrike::NotIncoming => NoStrikeReason::NotIncoming,
        NoStrike::DoesNotReachPlane { .. } => NoStrikeReason::DoesNotReachPlane,
        NoStrike::DoubleBounce => NoStrikeReason::DoubleBounce,
        NoStrike::NoBounceOnOurSide => NoStrikeReason::NoBounceOnOurSide,
        NoStrike::TooLate { .. } => NoStrikeReason::TooLate,
        NoStrike::Infeasible { .. } => NoStrikeReason::Infeasible,
        NoStrike::BallLost => NoStrikeReason::BallLost,
        NoStrike::BallChangedCourse => NoStrikeReason::BallChangedCourse,
        NoStrike::AfterStrike => NoStrikeReason::AfterStrike,
    }
}

fn rally_phase(s: RallyState) -> RallyPhase {
    match s {
        RallyState::Idle => RallyPhase::Idle,
        RallyState::Tracking => RallyPhase::Tracking,
        RallyState::Committed => RallyPhase::Committed,
        RallyState::Struck => RallyPhase::Struck,
    }
}

fn swing(s: planner::Swing) -> Swing {
    match s {
        planner::Swing::Forehand => Swing::Forehand,
        planner::Swing::Backhand => Swing::Backhand,
    }
}

/// The planner's outputs for one frame as messages.
fn outputs(m: &MocapFrame, result: &RallyOutput, out: &mut PlannerOutput) {
    out.estimate = match &result.estimate {
        Some(e) => BallEstimateMsg {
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
        None => BallEstimateMsg {
            t: m.t,
            frame: m.frame,
            ..Default::default()
        },
    };
    let mut strike = StrikeMsg {
        t: m.t,
        frame: m.frame,
        state: rally_phase(result.state).code(),
        strikes: result.strikes,
        ..Default::default()
    };
    match &result.command {
        Ok(c) => {
            strike.valid = true;
            strike.swing = swing(c.swing).code();
            strike.t_strike = c.t_strike;
            strike.racket_pos = c.racket_pos.into();
            strike.racket_vel = c.racket_vel.into();
            strike.racket_normal = c.racket_normal.into();
            let q = c.racket_quat;
            strike.racket_quat_wxyz = [q.w, q.i, q.j, q.k];
            strike.base_target = c.base_target;
            strike.landing = c.landing.into();
        }
        Err(reason) => strike.reason = no_strike_reason(reason).code(),
    }
    out.strike = strike;
    out.calibration = result.calibration.map(|c| calibration_message(m, &c));
}

/// A calibration estimate as its message.
pub fn calibration_message(m: &MocapFrame, c: &CalibrationEstimate) -> CalibrationMsg {
    let pair = |s: planner::calibration::Scalar| [s.mean, s.sigma];
    CalibrationMsg {
        t: m.t,
        frame: m.frame,
        kind: match c.kind {
            ObservationKind::Drag => 0,
            ObservationKind::Bounce => 1,
            ObservationKind::Return => 2,
        },
        enabled: c.enabled,
        drag_k: pair(c.drag_k),
        restitution_h: pair(c.restitution_h),
        restitution_v: pair(c.restitution_v),
        racket_restitution: pair(c.racket_restitution),
        racket_velocity_bias: pair(c.racket_velocity_bias),
        observations: [c.drag_k.n, c.restitution_v.n, c.racket_restitution.n],
        rejected: [
            c.drag_k.rejected,
            c.restitution_v.rejected,
            c.racket_restitution.rejected,
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::mocap_from_xyz;

    #[test]
    fn reason_codes_name_their_reasons() {
        assert_eq!(no_strike_reason(&NoStrike::BallLost).as_str(), "ball_lost");
        assert_eq!(
            no_strike_reason(&NoStrike::AfterStrike).as_str(),
            "after_strike"
        );
        let late = NoStrike::TooLate {
            time_to_strike: 0.0,
        };
        let code = no_strike_reason(&late).code();
        assert_eq!(NoStrikeReason::from_code(code).as_str(), "too_late");
    }

    #[test]
    fn the_estimator_follows_the_configured_ball_model() {
        let nospin = PlannerNode::new(PlannerConfig::default()).unwrap();
        assert_eq!(
            *nospin.rally().estimator_settings(),
            EstimatorSettings::default()
        );
        let mut config = PlannerConfig::default();
        config.predictor.model = ball_model::BallModel::Spin;
        let spin = PlannerNode::new(config).unwrap();
        assert_eq!(
            *spin.rally().estimator_settings(),
            EstimatorSettings::spin()
        );
    }

    #[test]
    fn the_node_plans_a_synthetic_shot() {
        let mut p = PlannerNode::new(PlannerConfig::default()).unwrap();
        let predictor =
            ball_model::Predictor::with_params(ball_model::BallParams::default()).unwrap();
        let start = ball_model::BallState::new(0.0, [1.2, 0.1, 0.3], [-5.5, -0.2, 1.0]);
        let mut planned = 0;
        let mut out = PlannerOutput::default();
        for k in 0..200u64 {
            let t = k as f64 / 360.0;
            let s = predictor.predict_until(&start, t).unwrap().state;
            p.process(&mocap_from_xyz(t, k, Some(s.p.into())), &mut out);
            planned += out.strike.valid as usize;
            assert_eq!(out.strike.frame, k);
        }
        assert!(planned > 50, "{planned} frames with a strike");
    }
}
