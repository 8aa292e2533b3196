//! The two ends of the table. Each robot plays in its own table frame: ours
//! is the world frame (our end at x < 0), the opponent's is the world turned
//! half a turn about z, so it too sees its own end at x < 0 and can run the
//! same planner and controller unchanged. [`mirror_point`] and the other
//! `mirror_*` functions map between the two; each is its own inverse.

use crate::ball::Contact;
use g1_model::RobotState;
use nalgebra::{UnitQuaternion, Vector3};

/// Which robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Our robot, at the x < 0 end.
    Ours,
    /// The opponent G1, at the x > 0 end, facing -x.
    Theirs,
}

/// A point (or any vector) in the other end's frame: (x, y, z) -> (-x, -y, z).
pub fn mirror_point(p: [f64; 3]) -> [f64; 3] {
    [-p[0], -p[1], p[2]]
}

/// A horizontal (x, y) in the other end's frame.
pub fn mirror_xy(p: [f64; 2]) -> [f64; 2] {
    [-p[0], -p[1]]
}

/// An orientation (quaternion w, x, y, z) seen from the other end's frame:
/// half a turn about z in front of it, with w >= 0 (of the two quaternions
/// of a rotation), so mirroring twice gives back the same numbers.
pub fn mirror_quat_wxyz(q: [f64; 4]) -> [f64; 4] {
    let half_turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let m = half_turn * q;
    let sign = if m.w < 0.0 { -1.0 } else { 1.0 };
    [sign * m.w, sign * m.i, sign * m.j, sign * m.k]
}

/// A robot state in the other end's frame. Joint angles and rates and the
/// body-frame angular velocity do not depend on the table frame.
pub fn mirror_state(s: &RobotState) -> RobotState {
    RobotState {
        base_pos: mirror_point(s.base_pos),
        base_quat_wxyz: mirror_quat_wxyz(s.base_quat_wxyz),
        base_lin_vel: mirror_point(s.base_lin_vel),
        ..*s
    }
}

/// A ball contact in the other end's frame (what a referee of that end sees).
pub fn mirror_contact(c: &Contact) -> Contact {
    let v = |x: Vector3<f64>| Vector3::from(mirror_point(x.into()));
    let mut m = *c;
    m.p = mirror_point(c.p);
    m.after.p = v(c.after.p);
    m.after.v = v(c.after.v);
    if let crate::ContactKind::Racket {
        v_in,
        v_out,
        v_racket,
        normal,
    } = c.kind
    {
        m.kind = crate::ContactKind::Racket {
            v_in: mirror_point(v_in),
            v_out: mirror_point(v_out),
            v_racket: mirror_point(v_racket),
            normal: mirror_point(normal),
        };
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirroring_twice_is_the_identity_and_turns_facing_plus_x_into_minus_x() {
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7);
        let wxyz = [q.w, q.i, q.j, q.k];
        let back = mirror_quat_wxyz(mirror_quat_wxyz(wxyz));
        // Up to the quaternion's sign (q and -q are one rotation).
        let dot: f64 = back.iter().zip(&wxyz).map(|(a, b)| a * b).sum();
        assert!((dot.abs() - 1.0).abs() < 1e-12, "{back:?} vs {wxyz:?}");
        let identity = mirror_quat_wxyz([1.0, 0.0, 0.0, 0.0]);
        let turned = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            identity[0],
            identity[1],
            identity[2],
            identity[3],
        ));
        let forward = turned * Vector3::x();
        assert!((forward - (-Vector3::x())).norm() < 1e-12, "{forward}");
        assert_eq!(
            mirror_point(mirror_point([1.0, -2.0, 3.0])),
            [1.0, -2.0, 3.0]
        );
    }
}
