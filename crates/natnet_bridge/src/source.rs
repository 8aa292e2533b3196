//! NatNet frames to [`messages::MocapFrame`]s in the table frame, with latency statistics.

use std::collections::VecDeque;
use std::time::Instant;

use messages::MocapFrame;

use crate::ball::{BallPicker, BallPickerConfig};
use crate::calibration::Calibration;
use crate::client::NatNetFrame;

/// Samples kept per statistic: 10 s at 360 Hz, short enough that the drift between the two
/// hosts' clocks (tens of ppm) does not bias the transit estimate.
const WINDOW: usize = 3_600;

/// Median and 99th percentile of a window of samples, s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatencySummary {
    /// Samples in the window.
    pub samples: usize,
    /// Median, s.
    pub median_s: f64,
    /// 99th percentile, s.
    pub p99_s: f64,
}

/// Latency estimates of a stream.
///
/// NatNet gives, per frame, the camera mid-exposure, data-received and transmit ticks on
/// the server's clock. So the **server latency** (mid-exposure to transmit: exposure,
/// readout, reconstruction, solving) is exact. The network part (transmit to our receive)
/// is on two unsynchronised clocks; what is measurable is the **transit jitter**: the
/// receive-minus-transmit offset above its minimum over the window. The constant network
/// delay is not (on a switched LAN it is typically well under a millisecond, unverified).
/// Latency to our receive ≈ server latency + constant delay + transit jitter.
#[derive(Debug, Clone, Default)]
pub struct LatencyStats {
    server: VecDeque<f64>,
    offsets: VecDeque<f64>,
    epoch: Option<Instant>,
}

impl LatencyStats {
    /// Records one frame's timing.
    pub fn record(&mut self, frame: &NatNetFrame) {
        if let Some(latency) = frame.server_latency_s.filter(|l| l.is_finite()) {
            push(&mut self.server, latency);
        }
        let Some(transmit) = frame.transmit_time_s else {
            return;
        };
        let epoch = *self.epoch.get_or_insert(frame.received);
        let local = frame
            .received
            .saturating_duration_since(epoch)
            .as_secs_f64();
        push(&mut self.offsets, local - transmit);
    }

    /// The server latency (mid-exposure to transmit).
    #[must_use]
    pub fn server_latency(&self) -> LatencySummary {
        summary(self.server.iter().copied())
    }

    /// The transit jitter (receive − transmit above its minimum).
    #[must_use]
    pub fn transit_jitter(&self) -> LatencySummary {
        let min = self.offsets.iter().copied().fold(f64::INFINITY, f64::min);
        summary(self.offsets.iter().map(|o| o - min))
    }
}

fn push(window: &mut VecDeque<f64>, value: f64) {
    if window.len() == WINDOW {
        window.pop_front();
    }
    window.push_back(value);
}

fn summary(values: impl Iterator<Item = f64>) -> LatencySummary {
    let mut sorted: Vec<f64> = values.collect();
    if sorted.is_empty() {
        return LatencySummary::default();
    }
    sorted.sort_by(f64::total_cmp);
    LatencySummary {
        samples: sorted.len(),
        median_s: runtime::bench::quantile(&sorted, 0.5),
        p99_s: runtime::bench::quantile(&sorted, 0.99),
    }
}

/// Turns [`NatNetFrame`]s into [`MocapFrame`]s: markers and the base rigid body to the
/// table frame, the ball picked, `t` the capture's own clock
/// ([`NatNetFrame::capture_time_s`]).
#[derive(Debug, Clone)]
pub struct MocapSource {
    calibration: Calibration,
    picker: BallPicker,
    base_body: String,
    latency: LatencyStats,
    markers: Vec<[f64; 3]>,
}

impl MocapSource {
    /// A source with the robot's base streamed as the rigid body `base_body` (e.g.
    /// "pelvis").
    #[must_use]
    pub fn new(
        calibration: Calibration,
        picker: BallPickerConfig,
        base_body: impl Into<String>,
    ) -> Self {
        Self {
            calibration,
            picker: BallPicker::new(picker),
            base_body: base_body.into(),
            latency: LatencyStats::default(),
            markers: Vec::new(),
        }
    }

    /// One frame. The frame number is the server's, reinterpreted as unsigned (it wraps
    /// past 2³¹). The base is valid when its body is present, tracked and finite.
    pub fn process(&mut self, frame: &NatNetFrame) -> MocapFrame {
        self.latency.record(frame);
        self.markers.clear();
        let calibration = self.calibration;
        self.markers.extend(
            frame
                .unlabeled_markers
                .iter()
                .map(|m| calibration.point(*m)),
        );
        let ball = self.picker.pick(frame.capture_time_s, &self.markers);
        let mut out = MocapFrame {
            t: frame.capture_time_s,
            frame: u64::from(frame.frame_number as u32),
            ball: ball.unwrap_or([0.0; 3]),
            ball_valid: ball.is_some(),
            base_quat_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..MocapFrame::default()
        };
        if let Some(body) = frame.rigid_body(&self.base_body) {
            let (p, q) = calibration.pose(body.position, body.orientation_wxyz);
            let finite = p.iter().chain(&q).all(|v| v.is_finite());
            if body.tracking_valid && finite {
                out.base_pos = p;
                out.base_quat_wxyz = q;
                out.base_valid = true;
            }
        }
        out
    }

    /// The latency statistics.
    #[must_use]
    pub fn latency(&self) -> &LatencyStats {
        &self.latency
    }

    /// The ball picker (its counters).
    #[must_use]
    pub fn picker(&self) -> &BallPicker {
        &self.picker
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::client::RigidBodyPose;
    use std::sync::Arc;
    use std::time::Duration;

    fn frame(k: i32, received: Instant) -> NatNetFrame {
        let t = 100.0 + f64::from(k) / 360.0;
        // Motive y-up: the ball at table (0.5 − k·1 cm, 0.1, 0.3) is mocap (x, z, −y).
        let x = 0.5 - 0.01 * f64::from(k);
        NatNetFrame {
            frame_number: k,
            capture_time_s: t,
            timestamp_s: t,
            server_latency_s: Some(0.003),
            transmit_time_s: Some(t + 0.003),
            unlabeled_markers: vec![[x, 0.3, -0.1], [3.0, 0.0, 0.0]],
            rigid_bodies: vec![RigidBodyPose {
                id: 1,
                name: Some(Arc::from("pelvis")),
                position: [-2.0, 0.8, 0.0],
                orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
                tracking_valid: k % 2 == 0,
                mean_marker_error_m: 0.0,
            }],
            params: 0,
            received: received + Duration::from_secs_f64(f64::from(k) / 360.0 + 0.004),
        }
    }

    #[test]
    fn frames_come_out_in_the_table_frame() {
        let mut source = MocapSource::new(
            Calibration::motive_y_up(),
            BallPickerConfig::default(),
            "pelvis",
        );
        let start = Instant::now();
        let first = source.process(&frame(0, start));
        assert!(!first.ball_valid, "a new ball needs a second frame");
        assert!(first.base_valid);
        assert!((first.base_pos[2] - 0.8).abs() < 1e-12 && (first.base_pos[0] + 2.0).abs() < 1e-12);
        // The body is upright in the table frame: Motive's identity is +90° about x.
        let q = first.base_quat_wxyz;
        assert!((q[0] - q[1]).abs() < 1e-12 && q[2].abs() < 1e-12);
        let second = source.process(&frame(1, start));
        assert!(second.ball_valid && !second.base_valid);
        assert!((second.ball[0] - 0.49).abs() < 1e-12);
        assert!((second.ball[1] - 0.1).abs() < 1e-12);
        assert!((second.ball[2] - 0.3).abs() < 1e-12);
        assert_eq!(second.frame, 1);
        assert!((second.t - (100.0 + 1.0 / 360.0)).abs() < 1e-12);
        let latency = source.latency().server_latency();
        assert_eq!(latency.samples, 2);
        assert!((latency.median_s - 0.003).abs() < 1e-12);
        assert!(source.latency().transit_jitter().p99_s < 1e-6);
    }

    #[test]
    fn negative_frame_numbers_wrap() {
        let mut source = MocapSource::new(
            Calibration::identity(),
            BallPickerConfig::default(),
            "pelvis",
        );
        let out = source.process(&frame(-1, Instant::now()));
        assert_eq!(out.frame, u64::from(u32::MAX));
    }

    #[test]
    fn percentiles() {
        let s = summary((1..=100).map(f64::from));
        assert_eq!((s.samples, s.median_s, s.p99_s), (100, 51.0, 99.0));
    }
}
