//! Racket–ball impact (normal restitution `C_r`, no tangential friction) and
//! racket orientation.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Forehand (racket on the robot's right, y below the base) or backhand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Swing {
    Forehand,
    Backhand,
}

impl Swing {
    pub fn as_str(self) -> &'static str {
        match self {
            Swing::Forehand => "forehand",
            Swing::Backhand => "backhand",
        }
    }
}

/// Ball velocity after an impact with a racket moving at `v_racket` whose face
/// normal is `normal` (unit): the normal component of the relative velocity is
/// reversed and scaled by `c_r`, the tangential component is kept.
pub fn outgoing_velocity(
    v_in: &Vector3<f64>,
    v_racket: &Vector3<f64>,
    normal: &Vector3<f64>,
    c_r: f64,
) -> Vector3<f64> {
    let rel = v_in - v_racket;
    v_in - normal * ((1.0 + c_r) * rel.dot(normal))
}

/// HITTER's racket velocity for a wanted outgoing velocity: the face normal is
/// `u = (v_o - v_i)/|v_o - v_i|` and `v_r = ((v_o·u + C_r v_i·u) / (1 + C_r)) u`.
/// `None` when `v_o == v_i` (no impact needed, no normal defined).
pub fn racket_velocity(
    v_in: &Vector3<f64>,
    v_out: &Vector3<f64>,
    c_r: f64,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let d = v_out - v_in;
    let n = d.norm();
    if n.is_nan() || n <= 1e-9 {
        return None;
    }
    let u = d / n;
    let speed = (v_out.dot(&u) + c_r * v_in.dot(&u)) / (1.0 + c_r);
    Some((u * speed, u))
}

/// The racket velocity to command for a wanted outgoing velocity, and the
/// face normal: [`racket_velocity`] less `bias` along the normal, for a
/// racket that moves `bias` m/s faster along its normal than commanded
/// ([`crate::calibration`]).
pub fn commanded_racket_velocity(
    v_in: &Vector3<f64>,
    v_out: &Vector3<f64>,
    c_r: f64,
    bias: f64,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    racket_velocity(v_in, v_out, c_r).map(|(v, u)| (v - u * bias, u))
}

/// Racket orientation with its face normal along `normal`.
///
/// Racket frame: z is the face normal (the side that meets the ball), x points
/// from the face centre toward the grip, y = z × x. The grip points toward the
/// robot's body and down: toward +y for a forehand (the racket is on the right,
/// -y side, of the body), toward -y for a backhand, 30° below horizontal.
pub fn racket_orientation(normal: &Vector3<f64>, swing: Swing) -> UnitQuaternion<f64> {
    let z = normal.normalize();
    let side = match swing {
        Swing::Forehand => 1.0,
        Swing::Backhand => -1.0,
    };
    let reference = Vector3::new(0.0, side * 0.866, -0.5);
    let mut x = reference - z * reference.dot(&z);
    if x.norm() < 1e-6 {
        let down = Vector3::new(0.0, 0.0, -1.0);
        x = down - z * down.dot(&z);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hitter_racket_velocity_gives_the_wanted_ball_velocity() {
        let v_in = Vector3::new(-5.0, 0.3, 1.5);
        let v_out = Vector3::new(4.0, -0.2, 2.0);
        let (v_r, u) = racket_velocity(&v_in, &v_out, 0.85).unwrap();
        let got = outgoing_velocity(&v_in, &v_r, &u, 0.85);
        assert!((got - v_out).norm() < 1e-12, "{got:?}");
    }

    #[test]
    fn orientation_puts_the_normal_on_z() {
        let n = Vector3::new(0.9, 0.1, 0.3).normalize();
        for swing in [Swing::Forehand, Swing::Backhand] {
            let q = racket_orientation(&n, swing);
            assert!((q * Vector3::z() - n).norm() < 1e-12);
            let grip = q * Vector3::x();
            assert!(grip.z < 0.0, "grip points down");
            assert_eq!(grip.y > 0.0, swing == Swing::Forehand);
        }
    }
}
