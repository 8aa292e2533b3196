//! Flight dynamics and the table bounce maps, and the explicit integrators.
//!
//! Two models share these pieces ([`BallModel`]): HITTER's no-spin model (drag,
//! gravity, `diag(Ch, Ch, -Cv)` bounce) and a spin model that adds the Magnus
//! acceleration `k_m (ω × v)`, exponential spin decay, and a rigid-ball bounce
//! with Coulomb friction that couples spin and tangential velocity.

use crate::params::BallParams;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Ball centre position and velocity at a time (table frame, SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BallState {
    /// Time of validity, s (mocap clock).
    pub t: f64,
    /// Ball centre position, m.
    pub p: Vector3<f64>,
    /// Ball velocity, m/s.
    pub v: Vector3<f64>,
}

impl BallState {
    /// A state from plain arrays.
    pub fn new(t: f64, p: [f64; 3], v: [f64; 3]) -> Self {
        Self {
            t,
            p: Vector3::from(p),
            v: Vector3::from(v),
        }
    }

    /// A state at t = 0 from `x,y,z,vx,vy,vz` (m, m/s), every number
    /// finite; the error says what is wrong with the text.
    pub fn parse_xyz_vxyz(text: &str) -> Result<Self, String> {
        let mut values = [0.0; 6];
        let mut n = 0;
        for field in text.split(',') {
            let f = field.trim();
            let v: f64 = f.parse().map_err(|_| {
                format!(
                    "cannot parse {:?} as a number",
                    f.chars().take(60).collect::<String>()
                )
            })?;
            if n < 6 {
                values[n] = v;
            }
            n += 1;
        }
        if n != 6 {
            return Err(format!("expected six numbers x,y,z,vx,vy,vz, got {n}"));
        }
        let [x, y, z, vx, vy, vz] = values;
        let s = Self::new(0.0, [x, y, z], [vx, vy, vz]);
        if !s.is_finite() {
            return Err("every number must be finite".into());
        }
        Ok(s)
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite()
            && self.p.iter().all(|x| x.is_finite())
            && self.v.iter().all(|x| x.is_finite())
    }
}

/// Flight acceleration `a = -k |v| v + g`.
#[inline]
pub fn acceleration(params: &BallParams, v: &Vector3<f64>) -> Vector3<f64> {
    let speed = v.norm();
    Vector3::new(
        -params.drag_k * speed * v.x,
        -params.drag_k * speed * v.y,
        -params.drag_k * speed * v.z - params.gravity,
    )
}

/// Table bounce `v+ = diag(Ch, Ch, -Cv) v-`.
#[inline]
pub fn bounce_velocity(params: &BallParams, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        params.restitution_h * v.x,
        params.restitution_h * v.y,
        -params.restitution_v * v.z,
    )
}

/// Which ball model predicts: HITTER's, or the one with spin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BallModel {
    /// Drag and gravity; bounce `diag(Ch, Ch, -Cv)` (HITTER).
    #[default]
    NoSpin,
    /// Adds Magnus acceleration, spin decay and a friction bounce; the spin
    /// comes from the estimator ([`crate::BallEstimate::spin`]).
    Spin,
}

/// Magnus acceleration `k_m (ω × v)`.
#[inline]
pub fn magnus_acceleration(
    params: &BallParams,
    w: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Vector3<f64> {
    w.cross(v) * params.magnus_k
}

/// Table bounce of a spinning ball: a rigid sphere (moment of inertia
/// `α m r²`, `α = spin_inertia_ratio`) meeting the table `z = radius` with
/// normal restitution `Cv` and Coulomb friction `μ` (`table_friction`).
///
/// The normal impulse per unit mass is `(1 + Cv) |v_z|`. Friction opposes the
/// slip of the contact point, `u = v_t + ω × (−r ẑ)`: if the largest friction
/// impulse `μ (1 + Cv) |v_z|` can stop the slip the ball leaves rolling
/// (`u = 0`, the tangential impulse is `−α/(1+α) u`), otherwise it slides the
/// whole contact (impulse `−μ (1 + Cv) |v_z| û`). The same impulse, applied at
/// the contact point, changes the spin: `Δω = −(ẑ × J) / (α r)`. The angular
/// momentum about the contact point is conserved (tested). Returns `(v+, ω+)`.
pub fn spin_bounce_velocity(
    params: &BallParams,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let r = params.radius;
    let alpha = params.spin_inertia_ratio;
    let normal_impulse = (1.0 + params.restitution_v) * v.z.abs();
    let slip = Vector3::new(v.x - r * w.y, v.y + r * w.x, 0.0);
    let slip_speed = slip.norm();
    // Δu = (1 + 1/α) J_t for a tangential impulse J_t.
    let stop_slip = slip_speed / (1.0 + 1.0 / alpha);
    let max_friction = params.table_friction * normal_impulse;
    let j = if stop_slip <= max_friction {
        -slip * (alpha / (1.0 + alpha))
    } else {
        -slip * (max_friction / slip_speed)
    };
    let v_out = Vector3::new(v.x + j.x, v.y + j.y, -params.restitution_v * v.z);
    let w_out = w - Vector3::new(-j.y, j.x, 0.0) / (alpha * r);
    (v_out, w_out)
}

/// Spin after flying `dt` seconds: `ω e^{−spin_decay dt}`.
#[inline]
pub fn decayed_spin(params: &BallParams, w: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    if params.spin_decay == 0.0 {
        *w
    } else {
        w * (-params.spin_decay * dt).exp()
    }
}

/// Explicit integration scheme of the predictor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Forward Euler, `p += v dt; v += a(v) dt` (HITTER's explicit step). First order.
    Euler,
    /// Classical fourth-order Runge–Kutta. Exact for drag-free flight.
    #[default]
    Rk4,
}

impl Integrator {
    /// Advances `s` by `dt` seconds of free flight (no events).
    #[inline]
    pub fn step(self, params: &BallParams, s: &BallState, dt: f64) -> BallState {
        self.step_biased(params, s, dt, &Vector3::zeros())
    }

    /// Like [`Integrator::step`] with a constant extra acceleration `bias`
    /// (m/s²) added to the flight model, e.g. the unexplained part of a fitted
    /// acceleration (spin).
    #[inline(always)]
    pub fn step_biased(
        self,
        params: &BallParams,
        s: &BallState,
        dt: f64,
        bias: &Vector3<f64>,
    ) -> BallState {
        self.step_with(s, dt, |_, v| acceleration(params, v) + bias)
    }

    /// Like [`Integrator::step`] for a spinning ball: `w` is the spin at `s.t`;
    /// the Magnus term uses the decayed spin at each stage time. Returns the
    /// new state and the spin at its time.
    #[inline(always)]
    pub fn step_spin(
        self,
        params: &BallParams,
        s: &BallState,
        w: &Vector3<f64>,
        dt: f64,
    ) -> (BallState, Vector3<f64>) {
        let next = self.step_with(s, dt, |tau, v| {
            acceleration(params, v) + magnus_acceleration(params, &decayed_spin(params, w, tau), v)
        });
        (next, decayed_spin(params, w, dt))
    }

    /// One step of `p' = v, v' = accel(τ, v)` (`τ` = time since `s.t`).
    #[inline(always)]
    fn step_with(
        self,
        s: &BallState,
        dt: f64,
        accel: impl Fn(f64, &Vector3<f64>) -> Vector3<f64>,
    ) -> BallState {
        match self {
            Integrator::Euler => {
                let a = accel(0.0, &s.v);
                BallState {
                    t: s.t + dt,
                    p: s.p + s.v * dt,
                    v: s.v + a * dt,
                }
            }
            Integrator::Rk4 => {
                // y' = (v, a(v)); position stages follow from the velocity stages.
                let k1v = accel(0.0, &s.v);
                let k1p = s.v;
                let v2 = s.v + k1v * (0.5 * dt);
                let k2v = accel(0.5 * dt, &v2);
                let v3 = s.v + k2v * (0.5 * dt);
                let k3v = accel(0.5 * dt, &v3);
                let v4 = s.v + k3v * dt;
                let k4v = accel(dt, &v4);
                let sixth = dt / 6.0;
                BallState {
                    t: s.t + dt,
                    p: s.p + (k1p + 2.0 * v2 + 2.0 * v3 + v4) * sixth,
                    v: s.v + (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * sixth,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_is_exact_without_drag() {
        let params = BallParams {
            drag_k: 0.0,
            ..Default::default()
        };
        let s0 = BallState::new(0.0, [0.0, 0.0, 0.3], [-5.0, 1.0, 2.0]);
        let dt = 0.137;
        let s1 = Integrator::Rk4.step(&params, &s0, dt);
        let z = 0.3 + 2.0 * dt - 0.5 * params.gravity * dt * dt;
        assert!((s1.p.z - z).abs() < 1e-14);
        assert!((s1.p.x - (-5.0 * dt)).abs() < 1e-14);
        assert!((s1.v.z - (2.0 - params.gravity * dt)).abs() < 1e-14);
    }

    fn spin_params() -> BallParams {
        BallParams {
            table_friction: 0.3,
            ..Default::default()
        }
    }

    /// Angular momentum about the contact point, per unit mass:
    /// `α r² ω + (r ẑ) × v` (the contact impulse has no moment about it).
    fn contact_momentum(p: &BallParams, v: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
        let r = p.radius;
        let l = w * (p.spin_inertia_ratio * r * r) + Vector3::new(0.0, 0.0, r).cross(v);
        Vector3::new(l.x, l.y, 0.0)
    }

    #[test]
    fn spin_bounce_conserves_angular_momentum_about_the_contact() {
        let p = spin_params();
        for (v, w) in [
            ([-5.0, 0.3, -2.0], [0.0, 0.0, 0.0]),     // no spin: slides
            ([-5.0, 0.3, -2.0], [0.0, -300.0, 40.0]), // heavy backspin
            ([-3.0, 0.0, -3.0], [0.0, 150.0, 0.0]),   // topspin
            ([-1.0, 0.5, -4.0], [60.0, 10.0, 0.0]),   // steep, rolls
        ] {
            let (v, w) = (Vector3::from(v), Vector3::from(w));
            let (v1, w1) = spin_bounce_velocity(&p, &v, &w);
            let (l0, l1) = (contact_momentum(&p, &v, &w), contact_momentum(&p, &v1, &w1));
            assert!((l0 - l1).norm() < 1e-12, "{l0} vs {l1}");
            assert!((v1.z + p.restitution_v * v.z).abs() < 1e-12);
            assert_eq!(w1.z, w.z, "the table cannot change spin about z");
        }
    }

    #[test]
    fn steep_bounce_leaves_rolling_and_shallow_one_slides() {
        let p = spin_params();
        let rolling = |v: &Vector3<f64>, w: &Vector3<f64>| {
            Vector3::new(v.x - p.radius * w.y, v.y + p.radius * w.x, 0.0).norm()
        };
        // Steep: friction is large enough to stop the slip.
        let (v, w) = (Vector3::new(-1.0, 0.0, -4.0), Vector3::zeros());
        let (v1, w1) = spin_bounce_velocity(&p, &v, &w);
        assert!(rolling(&v1, &w1) < 1e-12);
        assert!(
            (v1.x + 0.6).abs() < 1e-12,
            "rolls at 1/(1+α) of v_t: {}",
            v1.x
        );
        // Shallow, no spin: slides, loses μ (1 + Cv) |v_z| of v_t, gains topspin.
        let (v, w) = (Vector3::new(-6.0, 0.0, -1.5), Vector3::zeros());
        let (v1, w1) = spin_bounce_velocity(&p, &v, &w);
        let loss = p.table_friction * (1.0 + p.restitution_v) * 1.5;
        assert!((v1.x - (-6.0 + loss)).abs() < 1e-12);
        assert!(
            w1.y < 0.0,
            "topspin for a ball moving toward -x is ω_y < 0: {w1}"
        );
        // Topspin comes off faster than no spin (less slip, it ends rolling);
        // backspin slides too, with the same largest impulse, but keeps less spin.
        let (back, w_back) = spin_bounce_velocity(&p, &v, &Vector3::new(0.0, 200.0, 0.0));
        let top = spin_bounce_velocity(&p, &v, &Vector3::new(0.0, -200.0, 0.0)).0;
        assert!(top.x.abs() > v1.x.abs() + 0.03, "{} vs {}", top.x, v1.x);
        assert!((back.x - v1.x).abs() < 1e-12);
        assert!(w_back.y < 200.0 && w_back.y > 0.0);
    }

    #[test]
    fn magnus_lifts_a_backspin_ball() {
        let p = BallParams::default();
        // Toward -x with backspin: the bottom moves forward (-x), ω_y > 0.
        let a = magnus_acceleration(
            &p,
            &Vector3::new(0.0, 200.0, 0.0),
            &Vector3::new(-8.0, 0.0, 0.0),
        );
        assert!(a.z > 0.0 && a.x == 0.0 && a.y == 0.0);
        assert!((a.z - p.magnus_k * 1600.0).abs() < 1e-12);
    }

    #[test]
    fn drag_opposes_motion() {
        let params = BallParams::default();
        let v = Vector3::new(-6.0, 0.5, 1.0);
        let a = acceleration(&params, &v) - params.gravity_vector();
        assert!(a.dot(&v) < 0.0);
        assert!((a.norm() - params.drag_k * v.norm_squared()).abs() < 1e-12);
    }
}
