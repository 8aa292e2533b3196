//! `hitter sim --safety`: the deploy's safety layer sits between the
//! controller and the simulated robot, as it does on the real one.

use g1_model::{JointCommand, RobotState, JOINTS, STANDBY_KD, STANDBY_KP};
use g1_sim::game::{protocol, LauncherConfig};
use g1_sim::{ModelSource, SimConfig};
use messages::{BallEstimateMsg, MocapFrame, StrikeMsg};
use rehearsal::{Agents, Session};
use runtime::safety::SafetyLimits;

const ELBOW: usize = 25;

/// Holds the ready pose, except the right elbow, which it drives far past
/// its upper limit; `nan_after` s in, its targets stop being numbers.
struct Reckless {
    nan_after: f64,
}

impl Agents for Reckless {
    fn control_dt(&self) -> f64 {
        0.004
    }
    fn controller_name(&self) -> String {
        "reckless".into()
    }
    fn reset(&mut self, _t: f64, _state: &RobotState) -> rehearsal::Result<()> {
        Ok(())
    }
    fn plan(&mut self, _: &MocapFrame) -> rehearsal::Result<(Option<BallEstimateMsg>, StrikeMsg)> {
        Ok((None, StrikeMsg::default()))
    }
    fn control(&mut self, t: f64, _: &RobotState, out: &mut JointCommand) -> rehearsal::Result<()> {
        let mut q = JOINTS.map(|j| j.default_q);
        q[ELBOW] = JOINTS[ELBOW].upper + 1.0;
        if t > self.nan_after {
            q[ELBOW] = f64::NAN;
        }
        *out = JointCommand {
            q,
            kp: STANDBY_KP,
            kd: STANDBY_KD,
            tau_ff: [0.0; 29],
        };
        Ok(())
    }
}

fn session(nan_after: f64, safety: Option<SafetyLimits>) -> (Session, g1_sim::game::Serve) {
    let config = SimConfig::default();
    let serves = protocol(
        &LauncherConfig::default(),
        &config.ball,
        &config.table,
        config.ball_model,
        1,
        1,
    )
    .unwrap();
    let agents = Box::new(Reckless { nan_after });
    let planner = rehearsal::session_planner(config.robot.base);
    let mut s = Session::new(config, &ModelSource::Builtin, planner, agents, None).unwrap();
    if let Some(limits) = safety {
        s.add_safety(limits).unwrap();
    }
    (s, serves[0])
}

#[test]
fn the_layer_keeps_the_robot_inside_its_limits_and_holds_bad_targets() {
    let margin = 0.2;
    let limits = SafetyLimits {
        position_margin: margin,
        ..SafetyLimits::default()
    };
    let upper = JOINTS[ELBOW].upper;

    // Without the layer the elbow presses against its limit.
    let (mut bare, serve) = session(f64::INFINITY, None);
    bare.play(&serve).unwrap();
    let q = bare.sim().robot_state().q[ELBOW];
    assert!(q > upper - 0.1, "no layer: elbow at {q}, limit {upper}");
    assert_eq!(bare.safety_counts(), None);

    // With it the elbow stays at the limit less the margin.
    let (mut guarded, serve) = session(f64::INFINITY, Some(limits));
    guarded.play(&serve).unwrap();
    let q = guarded.sim().robot_state().q[ELBOW];
    assert!(
        (q - (upper - margin)).abs() < 0.05,
        "with the layer: elbow at {q}, limit less margin {}",
        upper - margin
    );
    let counts = guarded.safety_counts().unwrap();
    assert!(counts.position > 100, "{counts:?}");
    assert_eq!((counts.not_finite, counts.watchdog), (0, 0), "{counts:?}");

    // A NaN target stops a bare session with an error; the layer holds the
    // joint where it was and the session goes on.
    let (mut bare, serve) = session(1.0, None);
    assert!(
        bare.play(&serve).is_err(),
        "the simulator takes no NaN target"
    );
    let (mut guarded, serve) = session(1.0, Some(limits));
    guarded.play(&serve).unwrap();
    let q = guarded.sim().robot_state().q[ELBOW];
    assert!((q - (upper - margin)).abs() < 0.05, "held at {q}");
    assert!(guarded.safety_counts().unwrap().not_finite > 100);
}
