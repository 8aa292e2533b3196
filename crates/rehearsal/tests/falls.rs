//! Falls are part of the world: a robot that goes down is detected, the ball
//! records it, the robot is put back on its feet and the session goes on;
//! lying down counts as contact seconds, standing does not.

use g1_model::{JointCommand, RobotState};
use g1_sim::game::{protocol, LauncherConfig};
use g1_sim::{BaseMode, ModelSource, RobotConfig, SimConfig};
use messages::{BallEstimateMsg, MocapFrame, StrikeMsg};
use rehearsal::{Agents, Session};

/// Goes limp (zero gains) for the first `limp_for` seconds, then holds the
/// default pose at BeyondMimic's standby gains.
struct Limp {
    limp_for: f64,
    resets: usize,
}

impl Agents for Limp {
    fn control_dt(&self) -> f64 {
        0.02
    }
    fn controller_name(&self) -> String {
        "limp".into()
    }
    fn reset(&mut self, _t: f64, _state: &RobotState) -> rehearsal::Result<()> {
        self.resets += 1;
        Ok(())
    }
    fn plan(
        &mut self,
        _frame: &MocapFrame,
    ) -> rehearsal::Result<(Option<BallEstimateMsg>, StrikeMsg)> {
        Ok((None, StrikeMsg::default()))
    }
    fn control(
        &mut self,
        t: f64,
        _state: &RobotState,
        out: &mut JointCommand,
    ) -> rehearsal::Result<()> {
        *out = JointCommand {
            q: g1_model::JOINTS.map(|j| j.default_q),
            kp: if t < self.limp_for {
                [0.0; 29]
            } else {
                g1_model::STANDBY_KP
            },
            kd: g1_model::STANDBY_KD,
            tau_ff: [0.0; 29],
        };
        Ok(())
    }
}

#[test]
fn a_fall_is_detected_reported_and_the_robot_stands_again() {
    let config = SimConfig {
        seed: 3,
        robot: RobotConfig {
            base: BaseMode::Floating,
            ..RobotConfig::default()
        },
        ..SimConfig::default()
    };
    let serves = protocol(
        &LauncherConfig::default(),
        &config.ball,
        &config.table,
        config.ball_model,
        2,
        3,
    )
    .unwrap();
    let agents = Box::new(Limp {
        limp_for: 1.5,
        resets: 0,
    });
    let planner = rehearsal::session_planner(config.robot.base);
    let mut session = Session::new(config, &ModelSource::Builtin, planner, agents, None).unwrap();
    let first = session.play(&serves[0]).unwrap();
    assert!(first.fell, "a limp robot on its own feet must fall");
    let stood = first.stood_s.unwrap();
    assert!(stood > 0.0 && stood < 1.5, "fell after {stood} s");
    assert!(
        first.contact_s > 0.1,
        "lying down, it touched the floor with more than its feet for {} s",
        first.contact_s
    );
    assert_eq!(session.falls(), 1);
    assert!(
        !session.sim().fallen(),
        "put back on its feet after the ball"
    );
    // Stiff from now on: the next ball passes without a fall.
    let second = session.play(&serves[1]).unwrap();
    assert!(!second.fell && second.stood_s.is_none());
    assert_eq!(second.contact_s, 0.0, "standing, only its feet touch");
    assert_eq!(session.contact_s(), first.contact_s);
    assert_eq!(session.falls(), 1);
    assert!(session.sim().pelvis_height() > 0.6);
}
