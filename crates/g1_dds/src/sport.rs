//! The `sport` service (Unitree's LocoClient): the base velocity command
//! the `--arm-sdk` mode walks the robot with, and the law that turns the
//! planner's base target into it.

use crate::idl::{sport_api, Request, RequestHeader, RequestIdentity};
use serde::{Deserialize, Serialize};

/// How the base follows the planner's target through `SetVelocity`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseFollow {
    /// Speed limit, m/s.
    pub max_speed: f64,
    /// Deceleration the speed leaves room for, m/s² (speed ≤ √(2 a d)).
    pub max_accel: f64,
    /// Heading gain, 1/s (the robot keeps facing +x).
    pub yaw_gain: f64,
    /// Closer than this to the target: stand still, m.
    pub deadband: f64,
    /// Near the target the speed is the distance over this, s: the base
    /// settles without overshooting, although the robot follows each command
    /// a period late and within its own acceleration limit (the distance over
    /// one period, as before, made the simulated base hunt around its target
    /// at up to 0.5 m/s and moved the racket at the strike).
    pub settle_time: f64,
    /// `duration` of each command, s: the robot stops by itself this long
    /// after the last one (a bridge that dies stops the base).
    pub duration: f64,
    /// Command period, s.
    pub period: f64,
}

impl Default for BaseFollow {
    /// The simulated kinematic pelvis' limits (1.5 m/s, 8 m/s²), 50 Hz.
    fn default() -> Self {
        Self {
            max_speed: 1.5,
            max_accel: 8.0,
            yaw_gain: 2.0,
            deadband: 0.005,
            settle_time: 0.1,
            duration: 0.1,
            period: 0.02,
        }
    }
}

impl BaseFollow {
    /// Body-frame velocity `[vx, vy, wz]` that takes the base at `xy` with
    /// heading `yaw` to `target`.
    pub fn velocity(&self, xy: [f64; 2], yaw: f64, target: [f64; 2]) -> [f64; 3] {
        let (dx, dy) = (target[0] - xy[0], target[1] - xy[1]);
        let dist = dx.hypot(dy);
        let (vx, vy) = if dist < self.deadband || !dist.is_finite() {
            (0.0, 0.0)
        } else {
            // The speed from which braking at max_accel, begun a period
            // late, still stops at the target: v T + v² / 2a = d.
            let late = self.max_accel * self.period;
            let braking = (late * late + 2.0 * self.max_accel * dist).sqrt() - late;
            let speed = self.max_speed.min(braking).min(dist / self.settle_time);
            (dx / dist * speed, dy / dist * speed)
        };
        let (s, c) = yaw.sin_cos();
        let wz = if yaw.is_finite() {
            -self.yaw_gain * yaw
        } else {
            0.0
        };
        [c * vx + s * vy, -s * vx + c * vy, wz]
    }
}

/// A `SetVelocity` call: body-frame `[vx, vy, wz]` for `duration` s; `id`
/// a monotonic nanosecond stamp.
pub fn set_velocity(velocity: [f64; 3], duration: f64, id: i64) -> Request {
    let v = velocity.map(|x| if x.is_finite() { x } else { 0.0 });
    Request {
        header: RequestHeader {
            identity: RequestIdentity {
                id,
                api_id: sport_api::SET_VELOCITY,
            },
            ..Default::default()
        },
        parameter: format!(
            "{{\"velocity\": [{:.4}, {:.4}, {:.4}], \"duration\": {:.3}}}",
            v[0], v[1], v[2], duration
        ),
        binary: Vec::new(),
    }
}

/// A `SetVelocity` call's parameters, as the robot (or simulator) reads them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct VelocityCommand {
    pub velocity: [f64; 3],
    pub duration: f64,
}

/// Reads a `sport` request: `Some` for a well-formed `SetVelocity`.
pub fn parse_set_velocity(request: &Request) -> Option<VelocityCommand> {
    if request.header.identity.api_id != sport_api::SET_VELOCITY {
        return None;
    }
    let v: VelocityCommand = serde_json::from_str(&request.parameter).ok()?;
    let finite = v.velocity.iter().all(|x| x.is_finite()) && v.duration.is_finite();
    (finite && v.duration >= 0.0).then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_points_at_the_target_in_the_body_frame() {
        let f = BaseFollow::default();
        let v = f.velocity([0.0, 0.0], 0.0, [0.0, 1.0]);
        assert!(v[0].abs() < 1e-12 && (v[1] - 1.5).abs() < 1e-12);
        // Turned 90° left, a target on the world's +y is straight ahead.
        let v = f.velocity([0.0, 0.0], std::f64::consts::FRAC_PI_2, [0.0, 1.0]);
        assert!((v[0] - 1.5).abs() < 1e-9 && v[1].abs() < 1e-9);
        assert_eq!(f.velocity([0.0, 0.0], 0.0, [0.001, 0.0]), [0.0, 0.0, 0.0]);
    }

    /// A base that takes each command a period late and within its
    /// acceleration limit (the simulator's kinematic pelvis behind
    /// `hitter sim serve`: 1.5 m/s, 8 m/s², 2 ms steps) comes to rest at
    /// the target. With the distance over one period as the speed near the
    /// target (the law before), it still hunted at 0.34 m/s after 3 s.
    #[test]
    fn a_base_a_period_late_comes_to_rest_on_its_target() {
        let f = BaseFollow::default();
        let dt = 0.002;
        let every = (f.period / dt).round() as usize;
        for target in [0.05, 0.2, 0.5, 1.0] {
            let (mut x, mut v, mut applied, mut pending) = (0.0f64, 0.0f64, 0.0, 0.0);
            let mut reversals = 0;
            for i in 0..(3.0 / dt) as usize {
                if i % every == 0 {
                    applied = pending;
                    pending = f.velocity([x, 0.0], 0.0, [target, 0.0])[0];
                }
                let dv = (applied - v).clamp(-f.max_accel * dt, f.max_accel * dt);
                if (v + dv) * v < 0.0 {
                    reversals += 1;
                }
                v += dv;
                x += v * dt;
            }
            assert_eq!(v, 0.0, "target {target}: still moving at {v} m/s");
            assert!(
                (x - target).abs() < f.deadband,
                "target {target}: rests at {x}"
            );
            assert!(reversals <= 1, "target {target}: {reversals} reversals");
        }
    }

    #[test]
    fn the_request_round_trips() {
        let r = set_velocity([0.5, -0.25, 0.1], 0.1, 7);
        let v = parse_set_velocity(&r).unwrap();
        assert_eq!(v.velocity, [0.5, -0.25, 0.1]);
        assert_eq!(v.duration, 0.1);
        let mut bad = r.clone();
        bad.parameter = "{\"velocity\": [1e999, 0, 0], \"duration\": 1}".into();
        assert_eq!(parse_set_velocity(&bad), None);
    }
}
