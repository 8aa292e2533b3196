//! Aiming the return: the outgoing ball velocity that lands on `p_l` after
//! `Δt`, the racket velocity that produces it, and the feasibility checks
//! (racket velocity limits, net clearance, landing box, no bounce on our side).

use crate::config::{PlannerConfig, ReturnModel};
use crate::racket::commanded_racket_velocity;
use ball_model::{BallState, Predictor, StopReason};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// A planned return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    /// Ball velocity right after the impact, m/s.
    pub v_out: Vector3<f64>,
    /// Planned landing point (ball centre at the table top), m.
    pub landing: Vector3<f64>,
    /// Planned flight time to the landing, s.
    pub flight_time: f64,
    /// Racket velocity at the impact, m/s.
    pub racket_vel: Vector3<f64>,
    /// Racket face normal (unit).
    pub normal: Vector3<f64>,
    /// True when the preferred landing point and flight time were infeasible
    /// and the search chose others.
    pub constrained: bool,
}

/// Why a candidate return is not allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Violation {
    /// The racket would need a velocity outside its limits.
    RacketVelocity,
    /// The return would pass too low over the net (or into it).
    NetClearance,
    /// The return would land outside the landing box.
    LandingBox,
    /// The return would bounce on our own half first.
    BouncesOnOurSide,
    /// The incoming and outgoing velocities coincide (no impact defined).
    Degenerate,
    /// The drag-aware aim did not converge.
    NoConvergence,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Violation::RacketVelocity => "the racket velocity would exceed its limits",
            Violation::NetClearance => "the return would not clear the net",
            Violation::LandingBox => "the return would land outside the landing box",
            Violation::BouncesOnOurSide => "the return would bounce on our side",
            Violation::Degenerate => "incoming and outgoing velocities coincide",
            Violation::NoConvergence => "the drag-aware aim did not converge",
        })
    }
}

/// The paper's gravity-only outgoing velocity (g pointing down):
/// `p_l = p_r + v_o Δt + ½ g Δt²`, so `v_o = (p_l - p_r)/Δt - ½ g Δt` with g = (0, 0, -g).
pub fn gravity_v_out(
    p_r: &Vector3<f64>,
    p_l: &Vector3<f64>,
    dt: f64,
    gravity: f64,
) -> Vector3<f64> {
    let mut v = (p_l - p_r) / dt;
    v.z += 0.5 * gravity * dt;
    v
}

/// Solves `fly(p_r, v_o, Δt) = p_l` under the drag model by Broyden's method
/// started from the gravity solution with the Jacobian `Δt I`. Converges to
/// `tol` metres in 3–5 flights.
pub fn drag_v_out(
    flight: &Predictor,
    p_r: &Vector3<f64>,
    p_l: &Vector3<f64>,
    dt: f64,
    tol: f64,
) -> Option<Vector3<f64>> {
    let mut v = gravity_v_out(p_r, p_l, dt, flight.params().gravity);
    let miss = |v: &Vector3<f64>| {
        flight
            .fly(
                &BallState {
                    t: 0.0,
                    p: *p_r,
                    v: *v,
                },
                dt,
            )
            .p
            - p_l
    };
    let mut f = miss(&v);
    let mut jac = Matrix3::identity() * dt;
    for _ in 0..12 {
        if !f.iter().all(|x| x.is_finite()) {
            return None;
        }
        if f.norm() < tol {
            return Some(v);
        }
        let step = -(jac.try_inverse()? * f);
        let v_new = v + step;
        let f_new = miss(&v_new);
        // Good Broyden update: J += ((ΔF - J Δv) Δvᵀ) / (Δv·Δv).
        let denom = step.dot(&step);
        if denom > 0.0 {
            jac += ((f_new - f) - jac * step) * step.transpose() / denom;
        }
        v = v_new;
        f = f_new;
    }
    (f.norm() < tol).then_some(v)
}

/// Aim tolerance of the drag-aware solution, m.
const AIM_TOLERANCE: f64 = 5e-4;

/// Plans the return from the racket position `p_r` for an incoming ball
/// velocity `v_in`: the preferred landing point and flight time when they are
/// feasible, otherwise the feasible candidate nearest to them (see
/// [`search_candidates`]).
///
/// `bias` is the racket's velocity along its normal beyond the commanded one
/// (m/s, [`crate::calibration`]): the command is the needed velocity less it.
pub fn plan_return(
    config: &PlannerConfig,
    flight: &Predictor,
    p_r: &Vector3<f64>,
    v_in: &Vector3<f64>,
    bias: f64,
) -> Result<Aim, Violation> {
    let r = config.ball.radius;
    let target = Vector3::new(config.landing_target[0], config.landing_target[1], r);
    let first = try_candidate(config, flight, p_r, v_in, &target, config.flight_time, bias);
    let Err(first_violation) = first else {
        return first;
    };
    let mut candidates = [Candidate::default(); MAX_CANDIDATES];
    let n = search_candidates(config, p_r, v_in, bias, &mut candidates);
    for c in &candidates[..n] {
        let aim = try_candidate(config, flight, p_r, v_in, &c.landing, c.flight_time, bias);
        if let Ok(mut aim) = aim {
            aim.constrained = true;
            return Ok(aim);
        }
    }
    Err(first_violation)
}

/// Checks one landing point and flight time under the configured model.
fn try_candidate(
    config: &PlannerConfig,
    flight: &Predictor,
    p_r: &Vector3<f64>,
    v_in: &Vector3<f64>,
    p_l: &Vector3<f64>,
    dt: f64,
    bias: f64,
) -> Result<Aim, Violation> {
    let v_out = match config.return_model {
        ReturnModel::Gravity => gravity_v_out(p_r, p_l, dt, config.ball.gravity),
        ReturnModel::Drag => {
            drag_v_out(flight, p_r, p_l, dt, AIM_TOLERANCE).ok_or(Violation::NoConvergence)?
        }
    };
    let (racket_vel, normal) =
        commanded_racket_velocity(v_in, &v_out, config.ball.racket_restitution, bias)
            .ok_or(Violation::Degenerate)?;
    if !config.racket_velocity.contains(&racket_vel.into()) {
        return Err(Violation::RacketVelocity);
    }
    if !config.landing_box.contains(p_l.x, p_l.y) {
        return Err(Violation::LandingBox);
    }
    check_net(config, flight, p_r, &v_out)?;
    Ok(Aim {
        v_out,
        landing: *p_l,
        flight_time: dt,
        racket_vel,
        normal,
        constrained: false,
    })
}

/// The return must reach x = 0 without touching our half and pass the net
/// top with the configured clearance.
fn check_net(
    config: &PlannerConfig,
    flight: &Predictor,
    p_r: &Vector3<f64>,
    v_out: &Vector3<f64>,
) -> Result<(), Violation> {
    let min_z = config.table.net_height + config.ball.radius + config.net_clearance;
    match config.return_model {
        ReturnModel::Gravity => {
            if v_out.x <= 0.0 {
                return Err(Violation::NetClearance);
            }
            let g = config.ball.gravity;
            let z_at = |x: f64| {
                let t = (x - p_r.x) / v_out.x;
                p_r.z + v_out.z * t - 0.5 * g * t * t
            };
            // A downward parabola is lowest at an end of the stretch over our
            // half: where it enters the table (or starts) and at the net.
            let entry = p_r.x.max(-0.5 * config.table.length);
            if z_at(entry) < config.ball.radius {
                return Err(Violation::BouncesOnOurSide);
            }
            (z_at(0.0) >= min_z)
                .then_some(())
                .ok_or(Violation::NetClearance)
        }
        ReturnModel::Drag => {
            let start = BallState {
                t: 0.0,
                p: *p_r,
                v: *v_out,
            };
            let out = flight
                .predict_to_plane(&start, 0.0)
                .map_err(|_| Violation::NetClearance)?;
            if !out.bounces.is_empty() {
                return Err(Violation::BouncesOnOurSide);
            }
            match out.stop {
                StopReason::ReachedPlane if out.state.p.z >= min_z => Ok(()),
                _ => Err(Violation::NetClearance),
            }
        }
    }
}

/// Candidates of the feasibility search: landing points on a 5 × 5 grid over
/// the landing box and 6 flight times over `flight_time_range`.
pub const MAX_CANDIDATES: usize = 150;

/// One candidate of the search.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Candidate {
    pub landing: Vector3<f64>,
    pub flight_time: f64,
    /// Distance from the preference: |Δp_l|² + (1 m/s · Δt)².
    pub cost: f64,
}

/// The feasibility search, a documented grid search instead of an
/// optimisation: each of the 150 grid candidates is screened with the
/// gravity-only closed form (racket limits, net, box: a few ns each); the
/// survivors are written to `out` sorted by their distance from the preferred
/// landing point and flight time, and the caller verifies them in that order
/// under the configured (drag) model. Returns how many survived. No allocation.
pub fn search_candidates(
    config: &PlannerConfig,
    p_r: &Vector3<f64>,
    v_in: &Vector3<f64>,
    bias: f64,
    out: &mut [Candidate; MAX_CANDIDATES],
) -> usize {
    const NX: usize = 5;
    const NY: usize = 5;
    const NT: usize = 6;
    let b = &config.landing_box;
    let [t0, t1] = config.flight_time_range;
    let lerp = |lo: f64, hi: f64, i: usize, n: usize| lo + (hi - lo) * i as f64 / (n - 1) as f64;
    let g = config.ball.gravity;
    let r = config.ball.radius;
    let net_z = config.table.net_height + r + config.net_clearance;
    let mut n = 0;
    for ix in 0..NX {
        for iy in 0..NY {
            for it in 0..NT {
                let p_l = Vector3::new(
                    lerp(b.x[0], b.x[1], ix, NX),
                    lerp(b.y[0], b.y[1], iy, NY),
                    r,
                );
                let dt = lerp(t0, t1, it, NT);
                let v_o = gravity_v_out(p_r, &p_l, dt, g);
                let Some((v_r, _)) =
                    commanded_racket_velocity(v_in, &v_o, config.ball.racket_restitution, bias)
                else {
                    continue;
                };
                let t_net = -p_r.x / v_o.x;
                let z_net = p_r.z + v_o.z * t_net - 0.5 * g * t_net * t_net;
                if !config.racket_velocity.contains(&v_r.into()) || v_o.x <= 0.0 || z_net < net_z {
                    continue;
                }
                let dx = p_l.xy()
                    - Vector3::new(config.landing_target[0], config.landing_target[1], 0.0).xy();
                out[n] = Candidate {
                    landing: p_l,
                    flight_time: dt,
                    cost: dx.norm_squared() + (dt - config.flight_time).powi(2),
                };
                n += 1;
            }
        }
    }
    out[..n].sort_unstable_by(|a, b| a.cost.total_cmp(&b.cost));
    n
}
