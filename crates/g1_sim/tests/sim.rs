//! Whole-simulator behaviour: standing, limits, the ball against the model,
//! racket impacts, the kinematic base, determinism, bad input.

use ball_model::{BallModel, BallParams, BallState, Integrator, Predictor, PredictorSettings};
use g1_sim::stand::{stand, Gains};
use g1_sim::{BaseMode, ContactKind, ModelSource, Sim, SimConfig, SimError};
use nalgebra::Vector3;

fn config(base: BaseMode) -> SimConfig {
    let mut c = SimConfig::default();
    c.robot.base = base;
    c
}

#[test]
fn standing_holds_the_pelvis_within_2cm_for_10s() {
    for base in [BaseMode::Fixed, BaseMode::Floating] {
        let r = stand(
            config(base),
            &ModelSource::Builtin,
            Gains::Standby,
            10.0,
            false,
        )
        .unwrap();
        assert!(r.finite, "{base:?}: state went non-finite");
        assert_eq!(r.steps, 5000);
        let drop = r.pelvis_z_start - r.pelvis_z_min;
        let rise = r.pelvis_z_max - r.pelvis_z_start;
        assert!(
            drop < 0.02 && rise < 0.02,
            "{base:?}: pelvis moved {drop} down, {rise} up"
        );
        assert!(
            r.max_limit_violation_rad < 1e-3,
            "{base:?}: limits broken by {}",
            r.max_limit_violation_rad
        );
        assert!(
            r.max_joint_error_rad < 0.1,
            "{base:?}: joint error {} at {}",
            r.max_joint_error_rad,
            r.worst_joint
        );
    }
}

#[test]
fn soft_training_gains_let_the_waist_sag_but_keep_the_limits() {
    // BeyondMimic's training gains cannot hold a fixed pose against gravity (a
    // policy offsets its targets); the simulator must still keep every joint limit.
    let r = stand(
        config(BaseMode::Fixed),
        &ModelSource::Builtin,
        Gains::Training,
        3.0,
        false,
    )
    .unwrap();
    assert!(r.finite);
    assert!(r.max_joint_error_rad > 0.1, "{}", r.max_joint_error_rad);
    assert!(
        r.max_limit_violation_rad < 1e-3,
        "{}",
        r.max_limit_violation_rad
    );
}

#[test]
fn a_ball_in_the_world_follows_the_model_through_a_bounce() {
    let mut sim = Sim::new(config(BaseMode::Fixed), &ModelSource::Builtin).unwrap();
    let start = BallState::new(0.0, [1.0, 0.3, 0.25], [-5.0, -0.2, 1.2]);
    sim.launch(&start).unwrap();
    let mut bounces = 0;
    for _ in 0..500 {
        sim.step();
        bounces += sim
            .drain_contacts()
            .filter(|c| c.kind == ContactKind::Table)
            .count();
    }
    assert_eq!(bounces, 1);
    let fine = PredictorSettings {
        dt: 0.0005,
        ..Default::default()
    };
    let predictor =
        Predictor::new(BallParams::default(), ball_model::Table::default(), fine).unwrap();
    let expected = predictor.predict_until(&start, 1.0).unwrap();
    let got = sim.ball().unwrap().state;
    assert!((got.t - 1.0).abs() < 1e-9);
    let err = (got.p - expected.state.p).norm();
    assert!(err < 0.01, "sim vs ball_model after 1 s: {err} m");
}

#[test]
fn mocap_frames_are_on_the_360hz_clock_and_near_the_ball() {
    let mut sim = Sim::new(config(BaseMode::Fixed), &ModelSource::Builtin).unwrap();
    let start = BallState::new(0.0, [1.0, 0.0, 0.3], [-5.0, 0.0, 1.0]);
    sim.launch(&start).unwrap();
    let mut frames = vec![];
    for _ in 0..250 {
        sim.step();
        frames.extend(sim.drain_mocap());
    }
    assert_eq!(frames.len(), 181); // t = 0 .. 0.5 s inclusive
    let predictor = Predictor::with_params(BallParams::default()).unwrap();
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.frame, i as u64);
        assert!((f.t - i as f64 / 360.0).abs() < 1e-12);
        let truth = predictor.predict_until(&start, f.t).unwrap().state.p;
        let seen = Vector3::from(f.ball.expect("no dropouts by default"));
        assert!(
            (seen - truth).norm() < 0.007,
            "frame {i}: {} m from the truth",
            (seen - truth).norm()
        );
    }
}

#[test]
fn racket_impacts_follow_the_impact_model_within_5_percent() {
    let mut sim = Sim::new(config(BaseMode::Fixed), &ModelSource::Builtin).unwrap();
    let mut command = Gains::Standby.command();
    sim.set_command(&command).unwrap();
    for _ in 0..200 {
        sim.step();
    }
    // Swing the elbow and shoulder so the racket moves at the impact.
    command.q[25] -= 0.6;
    command.q[22] -= 0.5;
    sim.set_command(&command).unwrap();
    for _ in 0..20 {
        sim.step();
    }
    let (frame, v_racket, _) = sim.racket();
    let normal = frame.rotation * Vector3::z();
    let centre = frame.translation.vector;
    // A ball 0.25 m in front of the face, flying at it at 6 m/s, aimed where the
    // racket will be (racket velocity and gravity drop over the 40 ms flight).
    let t_fly = 0.25 / 6.0;
    let aim = centre + v_racket * t_fly + Vector3::new(0.0, 0.0, 0.5 * 9.81 * t_fly * t_fly);
    let p0 = aim + normal * 0.25;
    let v0 = -normal * 6.0;
    sim.launch(&BallState::new(0.0, p0.into(), v0.into()))
        .unwrap();
    let mut before = sim.racket();
    for _ in 0..100 {
        let ball_before = sim.ball().unwrap().state;
        sim.step();
        let after = sim.racket();
        let contact = sim
            .drain_contacts()
            .find(|c| matches!(c.kind, ContactKind::Racket { .. }));
        if let Some(c) = contact {
            // Measured independently of the contact record: the racket's
            // centre velocity by finite difference over the step, the ball's
            // velocity by flying its end-of-step state back to the contact time.
            let dt = sim.config().dt;
            let v_r = (after.0.translation.vector - before.0.translation.vector) / dt;
            let n = before.0.rotation * Vector3::z();
            let end = sim.ball().unwrap().state;
            let params = BallParams::default();
            let back = Integrator::Rk4.step(&params, &end, c.t - end.t);
            let v_in = Integrator::Rk4
                .step(&params, &ball_before, c.t - ball_before.t)
                .v;
            // The planner's impact law, an independent implementation of the same model.
            let expected = planner::outgoing_velocity(&v_in, &v_r, &n, params.racket_restitution);
            let rel = (back.v.norm() - expected.norm()).abs() / expected.norm();
            eprintln!(
                "impact: out {:.3} model {:.3} racket {:.3} m/s",
                back.v.norm(),
                expected.norm(),
                v_r.norm()
            );
            assert!(
                rel < 0.05,
                "outgoing speed {} vs model {} ({:.1}%)",
                back.v.norm(),
                expected.norm(),
                100.0 * rel
            );
            assert!(
                v_r.norm() > 0.3,
                "the racket should be moving, {} m/s",
                v_r.norm()
            );
            return;
        }
        before = after;
    }
    panic!("the ball never met the racket");
}

#[test]
fn the_kinematic_base_respects_its_speed_and_acceleration_limits() {
    let mut sim = Sim::new(config(BaseMode::Kinematic), &ModelSource::Builtin).unwrap();
    let start = sim.robot_state().base_pos;
    sim.set_base_target([start[0], start[1] + 0.6]);
    let limits = sim.config().robot.base_limits;
    let dt = sim.config().dt;
    let (mut prev_v, mut max_v, mut max_a) = (0.0_f64, 0.0_f64, 0.0_f64);
    for _ in 0..1500 {
        sim.step();
        let v = sim.robot_state().base_lin_vel[1];
        max_v = max_v.max(v.abs());
        max_a = max_a.max(((v - prev_v) / dt).abs());
        prev_v = v;
    }
    let end = sim.robot_state().base_pos;
    assert!((end[1] - start[1] - 0.6).abs() < 1e-3, "ended at {:?}", end);
    assert!(
        max_v <= limits.max_speed + 1e-9 && max_v > 0.5 * limits.max_speed,
        "{max_v}"
    );
    assert!(max_a <= limits.max_accel * 1.0001, "{max_a}");
}

#[test]
fn same_seed_same_bits_other_seed_other_noise() {
    let run = |seed: u64| {
        let mut c = config(BaseMode::Floating);
        c.seed = seed;
        c.mocap.dropout_rate = 0.01;
        let mut sim = Sim::new(c, &ModelSource::Builtin).unwrap();
        sim.set_command(&Gains::Standby.command()).unwrap();
        sim.launch(&BallState::new(0.0, [1.0, 0.0, 0.3], [-5.0, 0.0, 1.0]))
            .unwrap();
        let mut frames = vec![];
        for _ in 0..600 {
            sim.step();
            frames.extend(sim.drain_mocap());
        }
        (sim.state_digest(), frames)
    };
    let (a, fa) = run(7);
    let (b, fb) = run(7);
    assert_eq!(a, b);
    assert_eq!(fa, fb);
    let (c, fc) = run(8);
    assert_eq!(a, c, "the physics does not depend on the seed");
    assert_ne!(fa, fc, "the mocap noise does");
}

#[test]
fn bad_input_is_refused_with_typed_errors() {
    let c = SimConfig {
        dt: 0.0,
        ..SimConfig::default()
    };
    assert!(matches!(
        Sim::new(c, &ModelSource::Builtin),
        Err(SimError::Config(_))
    ));
    let mut c = SimConfig::default();
    c.mocap.dropout_rate = 2.0;
    assert!(matches!(
        Sim::new(c, &ModelSource::Builtin),
        Err(SimError::Config(_))
    ));
    let missing = ModelSource::Urdf("/nonexistent/robot.urdf".into());
    let err = Sim::new(SimConfig::default(), &missing).err().unwrap();
    assert!(err.to_string().contains("/nonexistent/robot.urdf"), "{err}");
    let mut sim = Sim::new(SimConfig::default(), &ModelSource::Builtin).unwrap();
    let mut command = Gains::Standby.command();
    command.q[3] = f64::NAN;
    assert!(matches!(
        sim.set_command(&command),
        Err(SimError::BadCommand(_))
    ));
    let bad = BallState::new(0.0, [f64::INFINITY, 0.0, 0.0], [0.0; 3]);
    assert!(sim.launch(&bad).is_err());
}

/// The launcher's serves reach their targets in the simulator: aimed by the
/// model's predictor, flown by the sim's ball (its own step, contacts located
/// inside the step). With spin, the spin model's Magnus flight and friction
/// bounce in both.
#[test]
fn protocol_serves_cross_the_hit_plane_at_their_targets_in_the_sim() {
    use g1_sim::game::{protocol, LauncherConfig};
    let spinning = LauncherConfig {
        topspin: [-250.0, 250.0],
        sidespin: [-80.0, 80.0],
        ..LauncherConfig::default()
    };
    for (config, model) in [
        (LauncherConfig::default(), BallModel::NoSpin),
        (spinning, BallModel::Spin),
    ] {
        let serves = protocol(
            &config,
            &BallParams::default(),
            &ball_model::Table::default(),
            model,
            6,
            5,
        )
        .unwrap();
        let sim_config = SimConfig {
            ball_model: model,
            ..SimConfig::default()
        };
        for serve in serves {
            assert_eq!(serve.spin == Vector3::zeros(), model == BallModel::NoSpin);
            let mut sim = Sim::new(sim_config, &ModelSource::Builtin).unwrap();
            sim.remove_ball();
            sim.launch_spinning(&serve.launch, &serve.spin).unwrap();
            let mut crossing = None;
            let mut prev = sim.ball().unwrap().state;
            for _ in 0..1000 {
                sim.step();
                let now = sim.ball().unwrap().state;
                if prev.p.x > config.hit_plane_x && now.p.x <= config.hit_plane_x {
                    let u = (prev.p.x - config.hit_plane_x) / (prev.p.x - now.p.x);
                    crossing = Some(prev.p + (now.p - prev.p) * u);
                    break;
                }
                prev = now;
            }
            let p = crossing.expect("the serve reaches the hit plane");
            let miss = ((p.y - serve.target[0]).powi(2) + (p.z - serve.target[1]).powi(2)).sqrt();
            // The racket may touch it on the way; everything else is the model's flight.
            assert!(
                miss < 0.01,
                "{model:?} serve {} (spin {:?}): {miss} m from its target",
                serve.index,
                serve.spin
            );
        }
    }
    // A spinning serve needs the spin model, in the launcher and in the sim.
    let err = protocol(
        &spinning,
        &BallParams::default(),
        &ball_model::Table::default(),
        BallModel::NoSpin,
        1,
        5,
    )
    .unwrap_err();
    assert!(err.to_string().contains("spin ball model"), "{err}");
    let mut sim = Sim::new(SimConfig::default(), &ModelSource::Builtin).unwrap();
    let launch = BallState::new(0.0, [1.6, 0.0, 0.15], [-5.0, 0.0, 1.0]);
    let err = sim
        .launch_spinning(&launch, &Vector3::new(0.0, -100.0, 0.0))
        .unwrap_err();
    assert!(err.to_string().contains("ball_model"), "{err}");
}

#[test]
fn the_opponent_g1_mirrors_ours_and_its_racket_meets_balls_on_its_half() {
    use g1_sim::side::{mirror_state, Side};
    let mut sim = Sim::new(SimConfig::default(), &ModelSource::Builtin).unwrap();
    let err = sim.robot_state_of(Side::Theirs).unwrap_err();
    assert!(err.to_string().contains("add_opponent"), "{err}");
    sim.add_opponent().unwrap();
    assert!(sim.add_opponent().is_err(), "only one opponent");
    // Seen from its own end, it stands exactly where and how ours stands...
    let close = |a: &[f64], b: &[f64], tol: f64, what: &str| {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < tol, "{what}: {a:?} vs {b:?}");
        }
    };
    let check = |sim: &Sim, tol: f64| {
        let ours = sim.robot_state();
        let theirs = mirror_state(&sim.robot_state_of(Side::Theirs).unwrap());
        close(&ours.base_pos, &theirs.base_pos, tol, "base position");
        close(
            &ours.base_quat_wxyz,
            &theirs.base_quat_wxyz,
            tol,
            "base orientation",
        );
        close(&ours.q, &theirs.q, 100.0 * tol, "joint angles");
    };
    check(&sim, 1e-9);
    // ... and under the same commands it moves as ours does (rounding apart).
    let command = Gains::Standby.command();
    sim.set_command(&command).unwrap();
    sim.set_command_of(Side::Theirs, &command).unwrap();
    for _ in 0..300 {
        sim.step();
    }
    check(&sim, 1e-4);
    // A ball flown at its racket face from 0.25 m meets that racket.
    let (frame, _, _) = sim.racket_of(Side::Theirs).unwrap();
    let normal = frame.rotation * Vector3::z();
    let centre = frame.translation.vector;
    assert!(centre.x > 1.0, "its racket is at the far end: {centre}");
    let t_fly = 0.25 / 6.0;
    let aim = centre + Vector3::new(0.0, 0.0, 0.5 * 9.81 * t_fly * t_fly);
    let start = BallState::new(0.0, (aim + normal * 0.25).into(), (-normal * 6.0).into());
    sim.launch(&start).unwrap();
    let hit = (0..100).find_map(|_| {
        sim.step();
        sim.drain_contacts()
            .find(|c| matches!(c.kind, ContactKind::Racket { .. }))
    });
    let hit = hit.expect("the ball never met the opponent's racket");
    assert!(hit.p[0] > 1.0, "{hit:?}");
}

/// A lab's camera latency (issue 20): frames reach the caller `latency`
/// after their time stamps, which stay the capture times.
#[test]
fn mocap_latency_delays_the_frames_not_their_time_stamps() {
    let mut c = config(BaseMode::Fixed);
    c.mocap.latency = 0.008;
    let mut sim = Sim::new(c, &ModelSource::Builtin).unwrap();
    sim.launch(&BallState::new(0.0, [1.0, 0.0, 0.3], [-5.0, 0.0, 1.0]))
        .unwrap();
    let mut frames = vec![];
    for _ in 0..250 {
        sim.step();
        let now = sim.time();
        for f in sim.drain_mocap() {
            assert!(
                f.t + 0.008 <= now + 1e-9,
                "frame at {} delivered at {now}",
                f.t
            );
            // Delivered within one physics step of its due time.
            assert!(f.t + 0.008 > now - c.dt - 1e-9);
            frames.push(f);
        }
    }
    // t = 0 .. 0.492 s by the end of 0.5 s.
    assert_eq!(frames.len(), 178);
    for (i, f) in frames.iter().enumerate() {
        assert!((f.t - i as f64 / 360.0).abs() < 1e-12);
    }
    let mut bad = config(BaseMode::Fixed);
    bad.mocap.latency = -0.001;
    assert!(Sim::new(bad, &ModelSource::Builtin).is_err());
}

/// The oracle racket (`hitter sim --oracle-racket`): the ball, flown at the
/// arm's racket, passes through it untouched, and at the planned time (inside
/// a physics step) leaves as the planner's impact law says.
#[test]
fn the_oracle_racket_strikes_at_its_time_as_planned_and_the_arm_never_touches() {
    let mut sim = Sim::new(config(BaseMode::Fixed), &ModelSource::Builtin).unwrap();
    sim.set_command(&Gains::Standby.command()).unwrap();
    for _ in 0..50 {
        sim.step();
    }
    sim.set_oracle_racket(true);
    // At the arm's racket face, 0.25 m out, at 6 m/s: the arm's racket would meet it.
    let (frame, _, _) = sim.racket();
    let normal = frame.rotation * Vector3::z();
    let p0 = frame.translation.vector + normal * 0.25;
    let t0 = sim.time();
    sim.launch(&BallState::new(t0, p0.into(), (-normal * 6.0).into()))
        .unwrap();
    for _ in 0..40 {
        sim.step();
    }
    assert!(
        sim.drain_contacts()
            .all(|c| !matches!(c.kind, ContactKind::Racket { .. })),
        "the arm's racket touched the ball"
    );
    // Strike between two physics steps.
    let dt = sim.config().dt;
    let t_strike = sim.time() + 2.5 * dt;
    let v_racket = Vector3::new(1.5, 0.2, 0.4);
    // A face the ball flies at.
    let v_now = sim.ball().unwrap().state.v;
    let plan_normal = (-v_now.normalize() + Vector3::new(0.0, 0.1, 0.2)).normalize();
    sim.set_oracle_strike(Some(g1_sim::OracleStrike {
        t: t_strike,
        velocity: v_racket,
        normal: plan_normal,
    }));
    let params = BallParams::default();
    let mut struck = None;
    for _ in 0..10 {
        let before = sim.ball().unwrap().state;
        sim.step();
        if let Some(c) = sim
            .drain_contacts()
            .find(|c| matches!(c.kind, ContactKind::Racket { .. }))
        {
            struck = Some((before, c));
        }
    }
    let (before, c) = struck.expect("the oracle struck");
    assert!(
        (c.t - t_strike).abs() < 1e-9,
        "struck at {} not {t_strike}",
        c.t
    );
    let v_in = Integrator::Rk4.step(&params, &before, c.t - before.t).v;
    let expected =
        planner::outgoing_velocity(&v_in, &v_racket, &plan_normal, params.racket_restitution);
    assert!(
        (c.after.v - expected).norm() < 1e-9,
        "{:?} vs the impact law's {expected:?}",
        c.after.v
    );
    // One strike per plan: the same plan later strikes nothing.
    sim.set_oracle_strike(Some(g1_sim::OracleStrike {
        t: sim.time() + dt,
        velocity: v_racket,
        normal: plan_normal,
    }));
    for _ in 0..5 {
        sim.step();
    }
    assert_eq!(
        sim.drain_contacts()
            .filter(|c| matches!(c.kind, ContactKind::Racket { .. }))
            .count(),
        0,
        "a second strike within the rearm time"
    );
}

#[test]
fn a_standing_robot_touches_the_floor_with_its_feet_only_and_a_limp_one_with_more() {
    let mut sim = Sim::new(config(BaseMode::Floating), &ModelSource::Builtin).unwrap();
    sim.set_command(&Gains::Standby.command()).unwrap();
    for _ in 0..500 {
        sim.step();
    }
    let standing = sim.world_contacts();
    assert_eq!(standing.feet_touching, [true, true], "{standing:?}");
    assert_eq!(standing.other_bodies, 0, "{standing:?}");
    for v in standing.feet_velocity {
        let speed = Vector3::from(v).norm();
        assert!(speed < 0.02, "a standing foot moves at {speed} m/s");
    }
    // Limp (no gains): the robot folds onto the floor within 3 s.
    sim.set_command(&g1_model::JointCommand::default()).unwrap();
    let mut most = 0;
    for _ in 0..1500 {
        sim.step();
        most = most.max(sim.world_contacts().other_bodies);
    }
    assert!(sim.fallen(), "a limp robot falls");
    assert!(
        most >= 2,
        "lying down, at most {most} bodies besides the feet touched"
    );
}

#[test]
fn g1s_sharing_a_world_each_hold_their_pose_and_bad_counts_are_refused() {
    let row = g1_sim::shared_world_bench(3, 0.2).unwrap();
    assert_eq!((row.robots, row.steps), (3, 100));
    assert!(row.finite && row.robot_steps_per_s > 0.0, "{row:?}");
    assert!(row.max_joint_error_rad < 0.1, "{row:?}");
    assert!(matches!(
        g1_sim::shared_world_bench(0, 1.0),
        Err(SimError::Config(_))
    ));
    assert!(matches!(
        g1_sim::shared_world_bench(2, f64::NAN),
        Err(SimError::Config(_))
    ));
}
