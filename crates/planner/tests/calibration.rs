//! On-line calibration converges on a seeded mismatched world.
//!
//! A closed loop without the simulator: balls fly from the opponent's side
//! under the *world's* parameters (drag +15 %, `Ch` −5 %, `Cv` +5 % against
//! the planner's defaults), seen at 360 Hz with 2 mm noise; when the rally
//! machine's committed strike time comes, the ball meets a racket moving at
//! the commanded velocity plus the world's bias along the normal plus 0.2 m/s
//! of noise per axis, with the world's racket restitution (0.78 against the
//! planner's 0.85), and the return flies on (and bounces on the opponent's
//! half) under the world's parameters. The planner only sees the frames.

use ball_model::{BallParams, BallState, EstimatorSettings, Predictor, PredictorSettings};
use nalgebra::Vector3;
#[global_allocator]
static GLOBAL: alloc_counter::CountingAllocator = alloc_counter::CountingAllocator;

use planner::{outgoing_velocity, Frame, PlannerConfig, Rally, RallyState, StrikeCommand};

/// A small seeded generator (xorshift64*), Gaussian by Box–Muller.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

struct WorldBall {
    params: BallParams,
    racket_bias: f64,
    racket_noise: f64,
    mocap_noise: f64,
}

const RATE: f64 = 360.0;

fn world() -> WorldBall {
    let d = BallParams::default();
    WorldBall {
        params: BallParams {
            drag_k: d.drag_k * 1.15,
            restitution_h: d.restitution_h * 0.95,
            restitution_v: d.restitution_v * 1.05,
            racket_restitution: 0.78,
            ..d
        },
        racket_bias: -0.2,
        racket_noise: 0.2,
        mocap_noise: 0.002,
    }
}

/// A serve from the opponent's side that bounces once on our half and
/// reaches our end line (as `ball_model::synthetic` draws them).
fn serve(fine: &Predictor, rng: &mut Rng, t: f64) -> BallState {
    loop {
        let start = BallState::new(
            t,
            [
                rng.range(1.4, 1.6),
                rng.range(-0.3, 0.3),
                rng.range(0.2, 0.4),
            ],
            [
                rng.range(-6.5, -4.5),
                rng.range(-0.4, 0.4),
                rng.range(0.0, 1.5),
            ],
        );
        let Ok(hit) = fine.predict_to_plane(&start, -1.6) else {
            continue;
        };
        if hit.reached_plane() && hit.bounces.len() == 1 && hit.bounces.as_slice()[0].p.x < -0.1 {
            return start;
        }
    }
}

/// Plays `balls` balls; returns the rally machine and the strikes executed.
fn play(config: PlannerConfig, w: &WorldBall, balls: usize, seed: u64) -> (Rally, usize) {
    let mut rally = Rally::new(config, EstimatorSettings::default()).unwrap();
    let struck = play_on(&mut rally, w, balls, seed);
    (rally, struck)
}

/// Plays `balls` balls with `rally`; returns the strikes executed.
fn play_on(rally: &mut Rally, w: &WorldBall, balls: usize, seed: u64) -> usize {
    let fine = Predictor::new(
        w.params,
        Default::default(),
        PredictorSettings {
            dt: 0.0005,
            ..Default::default()
        },
    )
    .unwrap();
    let mut rng = Rng(seed);
    let mut t = 0.0;
    let mut struck = 0;
    for _ in 0..balls {
        let mut flight = serve(&fine, &mut rng, t);
        let mut command: Option<StrikeCommand> = None;
        let mut impact_at = None;
        let end = t + 2.0;
        while t < end {
            // The racket meets the ball at the committed strike time.
            if let Some(c) = command.filter(|c| impact_at.is_none() && c.t_strike <= t) {
                let at = fine.predict_until(&flight, c.t_strike).unwrap().state;
                let n = c.racket_normal;
                let noise = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * w.racket_noise;
                let v_racket = c.racket_vel + n * w.racket_bias + noise;
                let v_out = outgoing_velocity(&at.v, &v_racket, &n, w.params.racket_restitution);
                flight = BallState { v: v_out, ..at };
                impact_at = Some(c.t_strike);
                struck += 1;
            }
            let state = fine.predict_until(&flight, t).unwrap().state;
            // Leaving the table's surroundings: the frame goes blank.
            let seen = state.p.x.abs() < 2.5 && state.p.z > -0.5;
            let noisy =
                state.p + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * w.mocap_noise;
            let out = rally.step(&Frame {
                t,
                ball: seen.then(|| noisy.into()),
                base: Some([-1.8, 0.0, 0.8]),
            });
            if impact_at.is_none() && out.state == RallyState::Committed {
                command = out.command.ok().or(command);
            }
            t += 1.0 / RATE;
        }
        // Between balls: no ball in sight.
        for _ in 0..(0.5 * RATE) as usize {
            rally.step(&Frame {
                t,
                ball: None,
                base: Some([-1.8, 0.0, 0.8]),
            });
            t += 1.0 / RATE;
        }
    }
    struck
}

/// The racket's normal velocity change at a typical closing speed, learned
/// and real.
fn normal_velocity_change(c: &planner::CalibrationEstimate, w: &WorldBall) -> (f64, f64) {
    let closing = 4.0;
    let learned = (1.0 + c.racket_restitution.mean) * (closing + c.racket_velocity_bias.mean);
    let real = (1.0 + w.params.racket_restitution) * (closing + w.racket_bias);
    (learned, real)
}

/// Bounds, each met on every seed (measured 2026-12-22 over seeds 1–8:
/// drag −10 … +3 %, `Ch` ±0.007, `Cv` ±0.008, the racket's normal velocity
/// change at 4 m/s within 0.1 m/s): drag within 12 % and within 3 of its
/// reported σ, the table's restitution within 0.015, the racket's normal
/// velocity change within 0.15 m/s, from 40 balls.
#[test]
fn calibration_converges_on_a_seeded_mismatched_world() {
    let w = world();
    let truth = w.params;
    for seed in [11, 3, 5, 7] {
        let (rally, struck) = play(PlannerConfig::default(), &w, 40, seed);
        let c = rally
            .calibration()
            .estimate(planner::ObservationKind::Return);
        assert!(struck >= 35, "seed {seed}: {struck} of 40 balls struck");
        let drag = c.drag_k.mean - truth.drag_k;
        assert!(
            drag.abs() < 0.12 * truth.drag_k && drag.abs() < 3.0 * c.drag_k.sigma,
            "seed {seed}: drag {:.4} ± {:.4} against {:.4}",
            c.drag_k.mean,
            c.drag_k.sigma,
            truth.drag_k
        );
        assert!(c.drag_k.n > 100, "seed {seed}: {} drag windows", c.drag_k.n);
        for (name, got, want) in [
            ("Ch", c.restitution_h, truth.restitution_h),
            ("Cv", c.restitution_v, truth.restitution_v),
        ] {
            assert!(
                (got.mean - want).abs() < 0.015 && got.n >= 40,
                "seed {seed}: {name} {got:?} against {want:.3}"
            );
        }
        assert!(c.racket_restitution.n >= 30, "seed {seed}: {c:?}");
        let (learned, real) = normal_velocity_change(&c, &w);
        assert!(
            (learned - real).abs() < 0.15,
            "seed {seed}: normal velocity change at 4 m/s: learned {learned:.2}, real {real:.2}"
        );
        // The planner plans with what it learned.
        let planned = rally.planner().config().ball;
        assert_eq!(planned.drag_k, c.drag_k.mean);
        assert_eq!(planned.restitution_v, c.restitution_v.mean);
        assert_eq!(planned.racket_restitution, c.racket_restitution.mean);
        assert_eq!(rally.planner().velocity_bias(), c.racket_velocity_bias.mean);
    }
}

#[test]
fn switched_off_the_planner_keeps_its_configuration_and_still_reports() {
    let mut config = PlannerConfig::default();
    config.calibration.enabled = false;
    let (rally, _) = play(config, &world(), 8, 5);
    assert_eq!(rally.planner().config().ball, config.ball);
    assert_eq!(rally.planner().velocity_bias(), 0.0);
    let c = rally
        .calibration()
        .estimate(planner::ObservationKind::Bounce);
    assert!(!c.enabled && c.restitution_v.n > 5, "{c:?}");
    assert!(
        c.restitution_v.mean > config.ball.restitution_v + 0.01,
        "{c:?}"
    );
}

#[test]
fn in_the_planners_own_world_the_estimates_stay_near_its_configuration() {
    let w = WorldBall {
        params: BallParams::default(),
        racket_bias: 0.0,
        ..world()
    };
    let d = BallParams::default();
    for seed in [3, 6] {
        let (rally, _) = play(PlannerConfig::default(), &w, 30, seed);
        let c = rally
            .calibration()
            .estimate(planner::ObservationKind::Return);
        let drag = c.drag_k.mean - d.drag_k;
        assert!(
            drag.abs() < 0.12 * d.drag_k && drag.abs() < 3.0 * c.drag_k.sigma,
            "seed {seed}: {c:?}"
        );
        assert!(
            (c.restitution_h.mean - d.restitution_h).abs() < 0.015,
            "seed {seed}: {c:?}"
        );
        assert!(
            (c.restitution_v.mean - d.restitution_v).abs() < 0.015,
            "seed {seed}: {c:?}"
        );
        let (learned, real) = normal_velocity_change(&c, &w);
        assert!(
            (learned - real).abs() < 0.15,
            "seed {seed}: {learned:.2} against {real:.2}"
        );
    }
}

/// Learning allocates nothing: the frames of balls that are bounced,
/// struck and returned (every kind of observation) after set-up.
#[test]
fn calibrating_does_not_allocate() {
    let mut rally = Rally::new(PlannerConfig::default(), EstimatorSettings::default()).unwrap();
    let before = alloc_counter::allocations();
    let struck = play_on(&mut rally, &world(), 4, 2);
    let n = alloc_counter::allocations() - before;
    assert_eq!(n, 0, "{n} allocations");
    let c = rally
        .calibration()
        .estimate(planner::ObservationKind::Return);
    assert!(
        struck > 0 && c.racket_restitution.n > 0 && c.restitution_v.n > 0 && c.drag_k.n > 0,
        "{c:?}"
    );
}
