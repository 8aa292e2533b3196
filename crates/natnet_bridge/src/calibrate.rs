//! `hitter mocap calibrate`: the mocap → table transform from four markers
//! on the table's corners, captured from the stream.

use crate::calibration::{fit_unordered_corners, CalibrationFit};
use crate::client::{NatNetClient, NatNetFrame};
use crate::error::Error;
use std::time::{Duration, Instant};

/// A marker farther than this from where it was in the first frame is not
/// the same marker, m.
const SAME_MARKER_M: f64 = 0.02;

/// The four corner markers, averaged over the frames that saw exactly four
/// markers where the first such frame saw them, and the robot's base (the
/// average of its rigid body, when streamed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerCapture {
    /// The corner markers, mocap frame, in no particular order.
    pub markers: [[f64; 3]; 4],
    /// Frames averaged.
    pub frames: usize,
    /// Frames refused (another number of markers, or a marker that moved).
    pub refused: usize,
    /// The base rigid body, mocap frame.
    pub robot: Option<[f64; 3]>,
}

/// Averages the corner markers of `frames` (see [`CornerCapture`]).
/// # Errors
/// [`Error::Setting`] when no frame saw exactly four markers.
pub fn average_corners(frames: &[NatNetFrame], base_body: &str) -> Result<CornerCapture, Error> {
    let mut reference: Option<[[f64; 3]; 4]> = None;
    let mut sum = [[0.0; 3]; 4];
    let (mut used, mut refused) = (0, 0);
    let (mut robot_sum, mut robot_n) = ([0.0; 3], 0);
    for f in frames {
        if let Some(b) = f.rigid_body(base_body).filter(|b| b.tracking_valid) {
            for (s, p) in robot_sum.iter_mut().zip(b.position) {
                *s += p;
            }
            robot_n += 1;
        }
        let Ok(markers) = <[[f64; 3]; 4]>::try_from(f.unlabeled_markers.as_slice()) else {
            refused += 1;
            continue;
        };
        let first = *reference.get_or_insert(markers);
        let Some(matched) = match_markers(&first, &markers) else {
            refused += 1;
            continue;
        };
        for (s, m) in sum.iter_mut().zip(matched) {
            for (sk, mk) in s.iter_mut().zip(m) {
                *sk += mk;
            }
        }
        used += 1;
    }
    if used == 0 {
        return Err(Error::Setting(format!(
            "no frame with exactly 4 unlabeled markers (in {} frames): put one marker on each \
             corner of the table and hide every other marker",
            frames.len()
        )));
    }
    Ok(CornerCapture {
        markers: sum.map(|s| s.map(|v| v / used as f64)),
        frames: used,
        refused,
        robot: (robot_n > 0).then(|| robot_sum.map(|v| v / f64::from(robot_n))),
    })
}

/// `markers` in the order of `reference` (each the one nearest its
/// reference marker), if every one is within [`SAME_MARKER_M`].
fn match_markers(reference: &[[f64; 3]; 4], markers: &[[f64; 3]; 4]) -> Option<[[f64; 3]; 4]> {
    let dist = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut out = [[0.0; 3]; 4];
    let mut taken = [false; 4];
    for (slot, r) in out.iter_mut().zip(reference) {
        let (i, d) = (0..4)
            .filter(|&i| !taken[i])
            .map(|i| (i, dist(r, &markers[i])))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        if d > SAME_MARKER_M || !d.is_finite() {
            return None;
        }
        taken[i] = true;
        *slot = markers[i];
    }
    Some(out)
}

/// Listens for `seconds`, averages the corners and fits the calibration.
/// # Errors
/// Network errors, no usable frame, or a fit that fails.
pub fn calibrate(
    client: &mut NatNetClient,
    seconds: f64,
    marker_height_m: f64,
    base_body: &str,
) -> Result<(CornerCapture, CalibrationFit), Error> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds < 3600.0) {
        return Err(Error::Setting(format!(
            "--seconds must be in (0, 3600), got {seconds}"
        )));
    }
    let start = Instant::now();
    let mut frames = Vec::new();
    while start.elapsed().as_secs_f64() < seconds {
        if let Some(f) = client.receive(Duration::from_millis(50))? {
            frames.push(f);
        }
    }
    let capture = average_corners(&frames, base_body)?;
    let fit = fit_unordered_corners(&capture.markers, marker_height_m, capture.robot)
        .map_err(Error::Calibration)?;
    Ok((capture, fit))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::client::RigidBodyPose;

    fn frame(markers: Vec<[f64; 3]>, robot: Option<[f64; 3]>) -> NatNetFrame {
        NatNetFrame {
            frame_number: 0,
            capture_time_s: 0.0,
            timestamp_s: 0.0,
            server_latency_s: None,
            transmit_time_s: None,
            unlabeled_markers: markers,
            rigid_bodies: robot
                .map(|p| RigidBodyPose {
                    id: 1,
                    name: Some("pelvis".into()),
                    position: p,
                    orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
                    tracking_valid: true,
                    mean_marker_error_m: 0.0,
                })
                .into_iter()
                .collect(),
            params: 0,
            received: Instant::now(),
        }
    }

    #[test]
    fn shuffled_frames_average_to_the_corners_and_fit() {
        // Motive's Y-up frame: table x along x, table y along -z, up along y.
        let corners = crate::calibration::table_corners(0.0).map(|[x, y, z]| [x, z, -y]);
        let robot = Some([-2.0, 0.8, 0.0]);
        let frames = vec![
            frame(corners.to_vec(), robot),
            frame(vec![corners[3], corners[1], corners[0], corners[2]], robot),
            frame(
                vec![corners[0], corners[1], corners[2], corners[3], [0.0; 3]],
                robot,
            ),
            frame(
                vec![corners[0], corners[1], corners[2], [5.0, 5.0, 5.0]],
                robot,
            ),
        ];
        let capture = average_corners(&frames, "pelvis").unwrap();
        assert_eq!((capture.frames, capture.refused), (2, 2));
        let fit = fit_unordered_corners(&capture.markers, 0.0, capture.robot).unwrap();
        assert!(fit.rms_residual_m < 1e-9, "{fit:?}");
        let p = fit.calibration.point([-2.0, 0.8, 0.0]);
        assert!(
            (p[0] + 2.0).abs() < 1e-9 && (p[2] - 0.8).abs() < 1e-9,
            "{p:?}"
        );
    }

    #[test]
    fn no_four_marker_frame_is_an_error() {
        let e = average_corners(&[frame(vec![[0.0; 3]; 3], None)], "pelvis").unwrap_err();
        assert!(e.to_string().contains("exactly 4"), "{e}");
    }
}
