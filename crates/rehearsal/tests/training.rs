//! The training environment on the real session loop: the teacher plays
//! (expert steps) and returns balls, its label turned back into a command is
//! its own command, bad actions are errors.

use g1_model::{JOINTS, NUM_JOINTS};
use g1_sim::game::Outcome;
use rehearsal::training::{EnvSettings, StrikeEnv};

#[test]
fn the_teacher_returns_balls_and_its_label_is_its_command() {
    let mut env = StrikeEnv::new(&EnvSettings::default(), 0).expect("env");
    let (actor_dim, critic_dim) = env.dims();
    assert_eq!(actor_dim, 104);
    let (mut actor, mut critic) = (vec![0.0; actor_dim], vec![0.0; critic_dim]);
    env.observe(&mut actor, &mut critic).unwrap();
    let mut outcomes = Vec::new();
    let mut checked = 0;
    let mut label = [0.0f32; NUM_JOINTS];
    // Two balls' worth of 50 Hz steps (each ball ends within 3.6 s).
    for _ in 0..400 {
        let info = env.step(None, &mut actor, &mut critic).unwrap();
        assert!(actor.iter().chain(&critic).all(|v| v.is_finite()));
        assert!(info.reward.is_finite());
        // On the kinematic pelvis the feet are dragged: no slip is counted.
        assert_eq!(info.terms.foot_slip, 0.0);
        assert!(info.terms.contacts >= 0.0 && info.terms.contacts.fract() == 0.0);
        if info.done {
            outcomes.push(info.outcome.expect("a finished ball has a verdict"));
            if outcomes.len() == 2 {
                break;
            }
        }
        // The label, turned back into a command, is the teacher's PD torque
        // at this tick: its target with its feed-forward folded in, at its gains.
        env.teacher_action(&mut label);
        let command = env.command_for(&label).unwrap();
        let teacher = *env.teacher_command();
        if teacher.kp.iter().all(|&kp| kp > 0.0) {
            checked += 1;
            for (k, joint) in JOINTS.iter().enumerate() {
                assert_eq!(command.kp[k], teacher.kp[k], "joint {k}");
                assert_eq!(command.kd[k], teacher.kd[k], "joint {k}");
                let folded = (teacher.q[k] + teacher.tau_ff[k] / teacher.kp[k])
                    .clamp(joint.lower, joint.upper);
                assert!(
                    (command.q[k] - folded).abs() < 1e-5,
                    "joint {k}: {} vs {folded}",
                    command.q[k]
                );
            }
        }
    }
    assert_eq!(outcomes.len(), 2, "two balls within 400 steps");
    assert!(checked > 100, "the teacher commanded on {checked} steps");
    assert!(
        outcomes.contains(&Outcome::Returned),
        "the teacher returns (returned {outcomes:?})"
    );
}

#[test]
fn a_non_finite_action_is_an_error_not_a_panic() {
    let mut env = StrikeEnv::new(&EnvSettings::default(), 1).expect("env");
    let (a, c) = env.dims();
    let (mut actor, mut critic) = (vec![0.0; a], vec![0.0; c]);
    let mut action = [0.0f32; NUM_JOINTS];
    action[22] = f32::NAN;
    let e = env
        .step(Some(&action), &mut actor, &mut critic)
        .unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
    // The world goes on after the refusal.
    action[22] = 0.0;
    env.step(Some(&action), &mut actor, &mut critic).unwrap();
}
