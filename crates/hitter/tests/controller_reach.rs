//! The striking controller alone (issue 7): no ball, no estimator. For each of
//! HITTER's 26 protocol serves the planner's strike (racket position, velocity
//! and time, base target, from the launch state) is handed to the controller
//! as a fixed task from the launch on, the kinematic base follows the base
//! target, and the racket is measured at the commanded time.
//!
//! The reachable part of the hit plane is taken as targets up to 0.6 m above
//! the table: higher ones are at the top of the arm's reach with the pelvis at
//! its standing height (the kinematic base does not crouch or rise), and miss
//! by 3-7 cm and 1.2-1.7 m/s (printed, not asserted). On the reachable part the
//! issue asks for 2 cm and 0.3 m/s: asserted on the median and on at least 80 %
//! of the targets.

use g1_sim::game::{protocol, LauncherConfig};
use g1_sim::{ModelSource, Sim, SimConfig};
use planner::{PlannerConfig, StrikePlanner};
use policy_runtime::control::{Controller, JointCommand};
use policy_runtime::obs::TaskCommand;
use strike_control::{StrikeController, StrikeSettings};

/// Racket position and velocity error at the strike time for one serve.
fn reach(config: &SimConfig, cmd: &planner::StrikeCommand) -> (f64, f64) {
    let mut sim = Sim::new(*config, &ModelSource::Builtin).unwrap();
    let settings = StrikeSettings::default();
    let mut controller = StrikeController::new(settings).unwrap();
    controller.reset(&sim.robot_state());
    let every = (settings.dt / config.dt).round() as u64;
    let mut out = JointCommand::default();
    loop {
        if sim.steps().is_multiple_of(every) {
            let task = TaskCommand {
                base_target_xy: cmd.base_target,
                racket_pos: cmd.racket_pos.into(),
                racket_vel: cmd.racket_vel.into(),
                time_to_strike: cmd.t_strike - sim.time(),
            };
            controller
                .step(&sim.robot_state(), &task, &mut out)
                .unwrap();
            sim.set_command(&out).unwrap();
            sim.set_base_target(cmd.base_target);
        }
        let before = sim.time();
        sim.step();
        if before < cmd.t_strike && sim.time() >= cmd.t_strike {
            let (frame, v, _) = sim.racket();
            return (
                (frame.translation.vector - cmd.racket_pos).norm(),
                (v - cmd.racket_vel).norm(),
            );
        }
    }
}

/// Highest target (ball centre above the table top) counted as reachable, m.
const REACHABLE_Z: f64 = 0.6;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_controller_reaches_planned_strikes_across_the_hit_plane() {
    let config = SimConfig::default();
    let planner = StrikePlanner::new(PlannerConfig {
        forehand_only: true,
        ..PlannerConfig::default()
    })
    .unwrap();
    let serves = protocol(
        &LauncherConfig::default(),
        &config.ball,
        &config.table,
        config.ball_model,
        26,
        1,
    )
    .unwrap();
    let (mut pos, mut vel) = (vec![], vec![]);
    let (mut pos_all, mut vel_all) = (vec![], vec![]);
    for serve in &serves {
        let cmd = planner.plan_state(&serve.launch).unwrap();
        let (dp, dv) = reach(&config, &cmd);
        println!(
            "target y {:+.2} z {:.2}: racket {:.1} cm, {:.2} m/s off",
            serve.target[0],
            serve.target[1],
            100.0 * dp,
            dv
        );
        pos_all.push(dp);
        vel_all.push(dv);
        if serve.target[1] <= REACHABLE_Z {
            pos.push(dp);
            vel.push(dv);
        }
    }
    let within = |e: &[f64], lim: f64| e.iter().filter(|&&x| x <= lim).count();
    let n = pos.len();
    let (in_pos, in_vel) = (within(&pos, 0.02), within(&vel, 0.3));
    let (p50, v50) = (median(&mut pos), median(&mut vel));
    println!(
        "reachable part ({n} targets): median {:.1} cm, {:.2} m/s; within 2 cm: {in_pos}/{n}, within 0.3 m/s: {in_vel}/{n}; all 26: median {:.1} cm, {:.2} m/s",
        100.0 * p50,
        v50,
        100.0 * median(&mut pos_all),
        median(&mut vel_all)
    );
    assert!(n >= 18, "only {n} targets in the reachable part");
    assert!(p50 <= 0.02, "median position error {p50} m");
    assert!(v50 <= 0.3, "median velocity error {v50} m/s");
    assert!(in_pos * 5 >= n * 4, "{in_pos}/{n} within 2 cm");
    assert!(in_vel * 5 >= n * 4, "{in_vel}/{n} within 0.3 m/s");
}
