//! The rigid transform from the mocap frame to the table frame, read from TOML or fitted to
//! markers on the table's corners.
//!
//! The table frame has its origin at the centre of the table top, x along the long side
//! (towards the opponent), y across, z up; SI units. A point maps as
//! `p_table = R · p_mocap + t`.

use std::path::Path;

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::CalibrationError;

/// Length of a regulation table (ITTF), m: along x.
pub const TABLE_LENGTH_M: f64 = 2.74;
/// Width of a regulation table, m: along y.
pub const TABLE_WIDTH_M: f64 = 1.525;

/// Norm tolerance of a quaternion in a file: looser values are typos, not rounding.
const UNIT_TOLERANCE: f64 = 1e-3;

/// A mocap-to-table rigid transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    rotation: UnitQuaternion<f64>,
    translation: Vector3<f64>,
}

/// The TOML form; every key is checked, unknown keys are errors.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationFile {
    rotation_wxyz: Option<[f64; 4]>,
    up_axis: Option<UpAxis>,
    translation: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum UpAxis {
    Y,
    Z,
}

impl Default for Calibration {
    /// [`Calibration::motive_y_up`]: Motive's default streaming frame, no translation.
    fn default() -> Self {
        Self::motive_y_up()
    }
}

impl Calibration {
    /// The identity: the mocap frame already is the table frame (Motive streaming "Up Axis"
    /// set to Z and the ground plane set on the table centre).
    #[must_use]
    pub fn identity() -> Self {
        Self::new(UnitQuaternion::identity(), Vector3::zeros())
    }

    /// Motive's default Y-up frame to z-up, no translation: +90° about x, so
    /// `(x, y, z)_table = (x, −z, y)_mocap` (both frames right-handed). Use it when Motive's
    /// ground plane was set at the table centre with its x axis along the table.
    #[must_use]
    pub fn motive_y_up() -> Self {
        let rotation =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        Self::new(rotation, Vector3::zeros())
    }

    /// A transform from its rotation and translation.
    #[must_use]
    pub fn new(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// Reads `rotation_wxyz = [w, x, y, z]` (or `up_axis = "y" | "z"`) and
    /// `translation = [x, y, z]` (m, default zero).
    /// # Errors
    /// Malformed TOML, unknown keys, non-finite values, a non-unit quaternion, or neither or
    /// both of `rotation_wxyz` and `up_axis`.
    pub fn from_toml_str(text: &str) -> Result<Self, CalibrationError> {
        let file: CalibrationFile = toml::from_str(text)?;
        let rotation = match (file.rotation_wxyz, file.up_axis) {
            (Some(q), None) => unit_quaternion(q)?,
            (None, Some(UpAxis::Y)) => Self::motive_y_up().rotation,
            (None, Some(UpAxis::Z)) => UnitQuaternion::identity(),
            _ => return Err(CalibrationError::RotationChoice),
        };
        let t = file.translation.unwrap_or([0.0; 3]);
        if t.iter().any(|v| !v.is_finite()) {
            return Err(CalibrationError::NonFinite {
                field: "translation",
            });
        }
        Ok(Self::new(rotation, Vector3::from(t)))
    }

    /// Reads a calibration file; see [`Calibration::from_toml_str`].
    /// # Errors
    /// The file cannot be read, or its content is refused.
    pub fn from_file(path: &Path) -> Result<Self, CalibrationError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The TOML form, readable by [`Calibration::from_toml_str`].
    #[must_use]
    pub fn to_toml_string(&self) -> String {
        let [w, x, y, z] = self.rotation_wxyz();
        let [tx, ty, tz] = self.translation();
        format!(
            "# mocap -> table: p_table = R p_mocap + t\nrotation_wxyz = [{w:?}, {x:?}, {y:?}, {z:?}]\ntranslation = [{tx:?}, {ty:?}, {tz:?}]\n"
        )
    }

    /// The rotation as `[w, x, y, z]`.
    #[must_use]
    pub fn rotation_wxyz(&self) -> [f64; 4] {
        let q = self.rotation.quaternion();
        [q.w, q.i, q.j, q.k]
    }

    /// The translation, m.
    #[must_use]
    pub fn translation(&self) -> [f64; 3] {
        self.translation.into()
    }

    /// The transform the other way, table frame to mocap frame (for a
    /// stand-in server that streams a table-frame simulation as Motive would).
    #[must_use]
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self::new(rotation, -(rotation * self.translation))
    }

    /// A mocap-frame point in the table frame.
    #[must_use]
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        (self.rotation * Vector3::from(p) + self.translation).into()
    }

    /// A mocap-frame pose (position, orientation `[w, x, y, z]` of the body in the mocap
    /// frame) in the table frame. The orientation is normalised; a zero or non-finite one
    /// is returned unchanged (callers check the tracking flag).
    #[must_use]
    pub fn pose(&self, position: [f64; 3], quat_wxyz: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        let [w, x, y, z] = quat_wxyz;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return (self.point(position), quat_wxyz);
        }
        let body = self.rotation * UnitQuaternion::from_quaternion(q);
        let q = body.quaternion();
        (self.point(position), [q.w, q.i, q.j, q.k])
    }
}

fn unit_quaternion(q: [f64; 4]) -> Result<UnitQuaternion<f64>, CalibrationError> {
    if q.iter().any(|v| !v.is_finite()) {
        return Err(CalibrationError::NonFinite {
            field: "rotation_wxyz",
        });
    }
    let [w, x, y, z] = q;
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        return Err(CalibrationError::NotUnit { norm });
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

/// A fitted calibration and how well it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationFit {
    /// The fitted transform.
    pub calibration: Calibration,
    /// Root-mean-square distance between the transformed mocap points and the table
    /// points, m. A few millimetres is normal; centimetres mean a swapped corner.
    pub rms_residual_m: f64,
    /// The largest of those distances, m.
    pub max_residual_m: f64,
}

/// The table's corners in the table frame at height `z` (e.g. the marker radius when the
/// markers sit on the top), in the order (+x, +y), (−x, +y), (−x, −y), (+x, −y):
/// anticlockwise seen from above, starting at the far left corner seen from the robot's
/// side (−x).
#[must_use]
pub fn table_corners(z: f64) -> [[f64; 3]; 4] {
    let (hx, hy) = (TABLE_LENGTH_M / 2.0, TABLE_WIDTH_M / 2.0);
    [[hx, hy, z], [-hx, hy, z], [-hx, -hy, z], [hx, -hy, z]]
}

/// Fits the calibration to markers on the four corners, in the order of
/// [`table_corners`], with the marker centres `marker_height_m` above the top.
/// # Errors
/// See [`fit_calibration`].
pub fn fit_table_corners(
    corners_mocap: &[[f64; 3]; 4],
    marker_height_m: f64,
) -> Result<CalibrationFit, CalibrationError> {
    fit_calibration(corners_mocap, &table_corners(marker_height_m))
}

/// Fits the calibration to four corner markers in any order (what a mocap
/// system reports for unlabeled markers): every assignment of markers to
/// corners is fitted and the best rigid fit kept. A rectangle looks the same
/// turned half way round, so the two ends of the table are told apart by
/// `robot_mocap`, a point known to be on our robot's side (x < 0), e.g. the
/// pelvis rigid body; without one the choice between the two is arbitrary.
/// # Errors
/// See [`fit_calibration`].
pub fn fit_unordered_corners(
    markers_mocap: &[[f64; 3]; 4],
    marker_height_m: f64,
    robot_mocap: Option<[f64; 3]>,
) -> Result<CalibrationFit, CalibrationError> {
    let mut best: Option<CalibrationFit> = None;
    for order in permutations4() {
        let ordered = order.map(|i| markers_mocap[i]);
        let Ok(fit) = fit_table_corners(&ordered, marker_height_m) else {
            continue;
        };
        if let Some(robot) = robot_mocap {
            if fit.calibration.point(robot)[0] >= 0.0 {
                continue;
            }
        }
        if best.is_none_or(|b| fit.rms_residual_m < b.rms_residual_m) {
            best = Some(fit);
        }
    }
    match best {
        Some(fit) => Ok(fit),
        None => fit_table_corners(markers_mocap, marker_height_m),
    }
}

/// The 24 orders of four items.
fn permutations4() -> impl Iterator<Item = [usize; 4]> {
    (0..4).flat_map(|a| {
        (0..4).flat_map(move |b| {
            (0..4).flat_map(move |c| {
                (0..4).filter_map(move |d| {
                    let p = [a, b, c, d];
                    let distinct = (0..4).all(|i| (i + 1..4).all(|j| p[i] != p[j]));
                    distinct.then_some(p)
                })
            })
        })
    })
}

/// Least-squares rigid transform (Kabsch/Umeyama without scale, nalgebra SVD) taking
/// `mocap[i]` to `table[i]`, at least three non-collinear points.
/// # Errors
/// Lists of different lengths, fewer than three points, non-finite values, or collinear
/// points.
pub fn fit_calibration(
    mocap: &[[f64; 3]],
    table: &[[f64; 3]],
) -> Result<CalibrationFit, CalibrationError> {
    check_points(mocap, table)?;
    let (cm, ct) = (centroid(mocap), centroid(table));
    let mut h = Matrix3::zeros();
    for (m, t) in mocap.iter().zip(table) {
        h += (Vector3::from(*m) - cm) * (Vector3::from(*t) - ct).transpose();
    }
    let rotation = kabsch_rotation(&h)?;
    let translation = ct - rotation * cm;
    let calibration =
        Calibration::new(UnitQuaternion::from_rotation_matrix(&rotation), translation);
    let (rms, max) = residuals(&calibration, mocap, table);
    Ok(CalibrationFit {
        calibration,
        rms_residual_m: rms,
        max_residual_m: max,
    })
}

fn check_points(mocap: &[[f64; 3]], table: &[[f64; 3]]) -> Result<(), CalibrationError> {
    if mocap.len() != table.len() {
        return Err(CalibrationError::BadPoints(format!(
            "{} mocap points but {} table points",
            mocap.len(),
            table.len()
        )));
    }
    if mocap.len() < 3 {
        return Err(CalibrationError::BadPoints(format!(
            "{} points; at least 3 are needed",
            mocap.len()
        )));
    }
    if mocap.iter().chain(table).flatten().any(|v| !v.is_finite()) {
        return Err(CalibrationError::BadPoints(
            "a non-finite coordinate".into(),
        ));
    }
    Ok(())
}

fn centroid(points: &[[f64; 3]]) -> Vector3<f64> {
    let sum = points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + Vector3::from(*p));
    sum / points.len() as f64
}

/// R = V diag(1, 1, d) Uᵀ for H = U S Vᵀ, d fixing a reflection (planar points, such as the
/// four corners, have a zero singular value and need it).
fn kabsch_rotation(h: &Matrix3<f64>) -> Result<Rotation3<f64>, CalibrationError> {
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(CalibrationError::Degenerate);
    };
    let mut s: Vec<f64> = svd.singular_values.iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    // Rank below 2: the rotation about the points' line is free.
    if !(s[0] > 1e-12 && s[1] > 1e-9 * s[0]) {
        return Err(CalibrationError::Degenerate);
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    Ok(Rotation3::from_matrix_unchecked(r))
}

fn residuals(c: &Calibration, mocap: &[[f64; 3]], table: &[[f64; 3]]) -> (f64, f64) {
    let mut sum = 0.0_f64;
    let mut max = 0.0_f64;
    for (m, t) in mocap.iter().zip(table) {
        let e = (Vector3::from(c.point(*m)) - Vector3::from(*t)).norm();
        sum += e * e;
        max = max.max(e);
    }
    ((sum / mocap.len() as f64).sqrt(), max)
}

#[cfg(test)]
mod unordered_tests {
    use super::*;

    #[test]
    fn the_inverse_undoes_the_transform() {
        let c = Calibration::new(
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            Vector3::new(0.5, -1.0, 2.0),
        );
        let (p, q) = c.pose([1.0, 2.0, 3.0], [0.6, 0.0, 0.8, 0.0]);
        let (back_p, back_q) = c.inverse().pose(p, q);
        for (a, b) in back_p.iter().zip([1.0, 2.0, 3.0]) {
            assert!((a - b).abs() < 1e-12, "{back_p:?}");
        }
        // The same rotation (q and -q are one).
        let dot: f64 = back_q
            .iter()
            .zip([0.6, 0.0, 0.8, 0.0])
            .map(|(a, b)| a * b)
            .sum();
        assert!((dot.abs() - 1.0).abs() < 1e-12, "{back_q:?}");
    }

    #[test]
    fn shuffled_corners_fit_with_the_robot_on_its_side() {
        let truth = Calibration::motive_y_up();
        let inverse = |p: [f64; 3]| {
            let v = truth.rotation.inverse() * (Vector3::from(p) - truth.translation);
            [v.x, v.y, v.z]
        };
        let corners = table_corners(0.007).map(inverse);
        let shuffled = [corners[2], corners[0], corners[3], corners[1]];
        let robot = inverse([-2.0, 0.1, 0.8]);
        let fit = fit_unordered_corners(&shuffled, 0.007, Some(robot)).unwrap();
        assert!(fit.rms_residual_m < 1e-9, "{fit:?}");
        let p = fit.calibration.point(robot);
        assert!(
            (p[0] + 2.0).abs() < 1e-9 && (p[2] - 0.8).abs() < 1e-9,
            "{p:?}"
        );
        // The robot on the other side flips the table.
        let fit = fit_unordered_corners(&shuffled, 0.007, Some(inverse([2.0, 0.1, 0.8]))).unwrap();
        assert!(fit.calibration.point(inverse([2.0, 0.1, 0.8]))[0] < 0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn motive_y_up_maps_up_to_z() {
        let c = Calibration::default();
        let p = c.point([1.0, 2.0, 3.0]);
        let expect = [1.0, -3.0, 2.0];
        for k in 0..3 {
            assert!((p[k] - expect[k]).abs() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn toml_round_trip_and_shortcuts() {
        let c = Calibration::new(
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            Vector3::new(0.5, -1.0, 0.25),
        );
        let back = Calibration::from_toml_str(&c.to_toml_string()).unwrap();
        assert!((back.rotation.angle_to(&c.rotation)) < 1e-12);
        assert_eq!(back.translation(), c.translation());
        let y = Calibration::from_toml_str("up_axis = \"y\"\ntranslation = [0, 0, -0.76]").unwrap();
        assert_eq!(y.rotation, Calibration::motive_y_up().rotation);
        assert_eq!(y.translation(), [0.0, 0.0, -0.76]);
        let z = Calibration::from_toml_str("up_axis = \"z\"").unwrap();
        assert_eq!(z, Calibration::identity());
    }

    #[test]
    fn toml_refusals() {
        let bad = [
            ("rotation_wxyz = [1, 0, 0, 0]\nscale = 2", "unknown field"),
            ("rotation_wxyz = [nan, 0, 0, 0]", "non-finite"),
            (
                "rotation_wxyz = [1, 0, 0, 0]\ntranslation = [inf, 0, 0]",
                "non-finite",
            ),
            ("rotation_wxyz = [2, 0, 0, 0]", "norm"),
            ("translation = [0, 0, 0]", "exactly one"),
            (
                "rotation_wxyz = [1, 0, 0, 0]\nup_axis = \"z\"",
                "exactly one",
            ),
            ("up_axis = \"x\"", "unknown variant"),
            ("rotation_wxyz = [1, 0, 0]", "invalid"),
        ];
        for (text, why) in bad {
            let err = Calibration::from_toml_str(text)
                .expect_err(text)
                .to_string();
            assert!(err.contains(why), "{text}: {err}");
        }
    }

    #[test]
    fn fit_refuses_bad_points() {
        let line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(matches!(
            fit_calibration(&line, &line),
            Err(CalibrationError::Degenerate)
        ));
        assert!(fit_calibration(&line[..2], &line[..2]).is_err());
        assert!(fit_calibration(&line, &line[..2]).is_err());
        let nan = [[f64::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(fit_calibration(&nan, &line).is_err());
    }

    #[test]
    fn a_misplaced_corner_shows_in_the_residual() {
        let table = table_corners(0.0);
        let mut mocap = table;
        mocap[2][0] += 0.05;
        let fit = fit_calibration(&mocap, &table).unwrap();
        assert!(
            fit.rms_residual_m > 0.01 && fit.max_residual_m > 0.02,
            "{fit:?}"
        );
        // Two adjacent corners swapped: the cross-covariance of a rectangle has rank 1.
        mocap = table;
        mocap.swap(0, 1);
        assert!(matches!(
            fit_calibration(&mocap, &table),
            Err(CalibrationError::Degenerate)
        ));
    }

    fn transform() -> impl Strategy<Value = Calibration> {
        (
            prop::array::uniform3(-3.0..3.0_f64),
            -std::f64::consts::PI..std::f64::consts::PI,
            prop::array::uniform3(-5.0..5.0_f64),
        )
            .prop_filter("axis", |(a, _, _)| Vector3::from(*a).norm() > 1e-3)
            .prop_map(|(axis, angle, t)| {
                let axis = nalgebra::Unit::new_normalize(Vector3::from(axis));
                Calibration::new(
                    UnitQuaternion::from_axis_angle(&axis, angle),
                    Vector3::from(t),
                )
            })
    }

    proptest! {
        #[test]
        fn fit_recovers_a_random_rigid_transform(truth in transform(), noise in 0.0..0.002_f64) {
            let table = table_corners(0.007);
            let inverse = Calibration::new(truth.rotation.inverse(), -(truth.rotation.inverse() * truth.translation));
            // Markers seen by the mocap, with a deterministic ± noise per coordinate.
            let mut mocap = table.map(|p| inverse.point(p));
            for (i, p) in mocap.iter_mut().enumerate() {
                for (k, v) in p.iter_mut().enumerate() {
                    *v += if (i + k) % 2 == 0 { noise } else { -noise };
                }
            }
            let fit = fit_table_corners(&mocap, 0.007).unwrap();
            let angle = fit.calibration.rotation.angle_to(&truth.rotation);
            prop_assert!(angle < 1e-9 + 5.0 * noise, "angle {angle}");
            let dt = (fit.calibration.translation - truth.translation).norm();
            prop_assert!(dt < 1e-9 + 20.0 * noise, "translation error {dt}");
            prop_assert!(fit.rms_residual_m < 1e-9 + 2.0 * noise, "rms {}", fit.rms_residual_m);
        }
    }
}
