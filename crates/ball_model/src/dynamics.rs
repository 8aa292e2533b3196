//! Flight dynamics and the table bounce map, and the explicit integrators.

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
        let accel = |v: &Vector3<f64>| acceleration(params, v) + bias;
        match self {
            Integrator::Euler => {
                let a = accel(&s.v);
                BallState {
                    t: s.t + dt,
                    p: s.p + s.v * dt,
                    v: s.v + a * dt,
                }
            }
            Integrator::Rk4 => {
                // y' = (v, a(v)); position stages follow from the velocity stages.
                let k1v = accel(&s.v);
                let k1p = s.v;
                let v2 = s.v + k1v * (0.5 * dt);
                let k2v = accel(&v2);
                let v3 = s.v + k2v * (0.5 * dt);
                let k3v = accel(&v3);
                let v4 = s.v + k3v * dt;
                let k4v = accel(&v4);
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

    #[test]
    fn drag_opposes_motion() {
        let params = BallParams::default();
        let v = Vector3::new(-6.0, 0.5, 1.0);
        let a = acceleration(&params, &v) - params.gravity_vector();
        assert!(a.dot(&v) < 0.0);
        assert!((a.norm() - params.drag_k * v.norm_squared()).abs() < 1e-12);
    }
}
