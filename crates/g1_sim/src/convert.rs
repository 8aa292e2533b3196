//! Conversions between the project's f64 nalgebra types and rapier's f32 glam types.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// nalgebra vector -> rapier vector.
#[inline]
pub fn vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// rapier vector -> nalgebra vector.
#[inline]
pub fn vec_f64(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// nalgebra rotation -> rapier rotation.
#[inline]
pub fn rot(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

/// rapier rotation -> nalgebra rotation.
#[inline]
pub fn rot_f64(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(
        q.w as f64, q.x as f64, q.y as f64, q.z as f64,
    ))
}

/// nalgebra isometry -> rapier pose.
#[inline]
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vec(&iso.translation.vector), rot(&iso.rotation))
}

/// rapier pose -> nalgebra isometry.
#[inline]
pub fn pose_f64(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(vec_f64(p.translation)),
        rot_f64(p.rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_keep_f32_precision() {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let back = pose_f64(&pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).amax() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        let v = Vector3::new(1.0, 2.0, 3.0);
        let p = pose(&iso).transform_point(vec(&v));
        assert!((vec_f64(p) - iso.transform_point(&v.into()).coords).amax() < 1e-6);
    }
}
