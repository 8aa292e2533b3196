//! When the robot is down: its pelvis low or tilted far from upright.
//!
//! The G1 stands with its pelvis ≈ 0.79 m above the floor and walks with it
//! at 0.69–0.76 m (holosoma's policy in MuJoCo sagged to 0.69 under a swing);
//! a robot whose pelvis is below [`FALL_HEIGHT`] or tilted more than
//! [`FALL_TILT`] from upright is not going to recover by itself.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// Pelvis height above the floor under which the robot is down, m.
pub const FALL_HEIGHT: f64 = 0.45;
/// Pelvis tilt (angle between its z axis and the vertical) over which the robot is down, rad.
pub const FALL_TILT: f64 = 1.0;

/// The tilt of a pelvis with orientation `rotation` from upright, rad.
pub fn tilt(rotation: &UnitQuaternion<f64>) -> f64 {
    let up = rotation.transform_vector(&Vector3::z());
    up.z.clamp(-1.0, 1.0).acos()
}

/// Whether a robot with its pelvis at `pelvis` (table frame) and the floor
/// `floor_depth` below the table-frame origin (the table height) is down.
pub fn is_down(pelvis: &Isometry3<f64>, floor_depth: f64) -> bool {
    let height = pelvis.translation.z + floor_depth;
    !(height >= FALL_HEIGHT && tilt(&pelvis.rotation) <= FALL_TILT)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standing_is_up_and_lying_is_down() {
        let standing = Isometry3::translation(-1.8, 0.0, 0.03);
        assert!(!is_down(&standing, 0.76));
        let mut low = standing;
        low.translation.z = -0.4;
        assert!(is_down(&low, 0.76));
        let mut tipped = standing;
        tipped.rotation = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1.2);
        assert!((tilt(&tipped.rotation) - 1.2).abs() < 1e-9);
        assert!(is_down(&tipped, 0.76));
        let mut nan = standing;
        nan.translation.z = f64::NAN;
        assert!(is_down(&nan, 0.76), "a NaN pose is not standing");
    }
}
