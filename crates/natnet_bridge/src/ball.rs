//! Picks the ball among the unlabeled markers of a frame, in the table frame.
//!
//! A ball is a single passive marker: Motive streams it as an unlabeled marker, together
//! with ghosts (reflections, a marker of the robot that lost its rigid body, a stray
//! camera artefact). With a track (the last pick and the velocity of the last two picks,
//! younger than [`BallPickerConfig::track_timeout_s`]) the marker nearest the track's
//! prediction is taken if it is inside the gate. Without a track, only a marker inside the
//! play volume that was also seen on the previous frame near where it is now, and moved
//! (a confirmed candidate), starts one: a ghost rarely persists consistently for two
//! frames, a ball does; a static reflection or a robot marker persists but does not move,
//! and a ball in play always does (a ball held for a serve is acquired when it is tossed).

use nalgebra::Vector3;

/// Gravity in the table frame (z up), m/s²: the prediction includes it so that the gate
/// does not need to absorb ½·g·dt² after a few lost frames.
const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// The region where a ball in play can be, table frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlayVolume {
    /// |x| below this (the table is 2.74 m long; players and returns reach ~2.5 m behind
    /// each end line, so 4 m).
    pub half_x: f64,
    /// |y| below this (1.525 m wide; wide angles leave the sides by ~2 m, so 3 m).
    pub half_y: f64,
    /// z above this (the floor is ~−0.76 m; a ball below the table top is not in play).
    pub z_min: f64,
    /// z below this (lobs stay under ~3 m in a lab; higher markers are lights or ceiling).
    pub z_max: f64,
}

impl Default for PlayVolume {
    fn default() -> Self {
        Self {
            half_x: 4.0,
            half_y: 3.0,
            z_min: 0.0,
            z_max: 3.0,
        }
    }
}

impl PlayVolume {
    /// Whether `p` is inside.
    #[must_use]
    pub fn contains(&self, p: &[f64; 3]) -> bool {
        p[0].abs() < self.half_x
            && p[1].abs() < self.half_y
            && p[2] > self.z_min
            && p[2] < self.z_max
    }
}

/// Settings of the [`BallPicker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallPickerConfig {
    /// Gate radius around the prediction at any speed, m: marker noise (~1 mm), the bounce
    /// (vz reverses: 2·vz·dt ≈ 3 cm at 360 Hz) and a missed frame or two.
    pub gate_m: f64,
    /// Growth of the gate with speed × time since the last pick (dimensionless): 2 lets the
    /// velocity reverse completely between two picks (a paddle hit).
    pub gate_speed_gain: f64,
    /// A track older than this is dropped, s.
    pub track_timeout_s: f64,
    /// The fastest ball considered when confirming a new candidate, m/s (smashes ~30 m/s).
    pub max_speed_mps: f64,
    /// Extra distance allowed between a candidate and its confirmation, m (noise).
    pub confirm_slack_m: f64,
    /// A new track starts only on a candidate moving at least this fast, m/s.
    pub min_acquire_speed_mps: f64,
    /// A confirmation must come from a frame at most this much older, s (7 frames at
    /// 360 Hz, 2 at 100 Hz): across a longer gap any two markers would "confirm" each
    /// other.
    pub confirm_max_gap_s: f64,
    /// Where a new track may start.
    pub volume: PlayVolume,
}

impl Default for BallPickerConfig {
    fn default() -> Self {
        Self {
            gate_m: 0.15,
            gate_speed_gain: 2.0,
            track_timeout_s: 0.1,
            max_speed_mps: 30.0,
            confirm_slack_m: 0.02,
            min_acquire_speed_mps: 0.5,
            confirm_max_gap_s: 0.02,
            volume: PlayVolume::default(),
        }
    }
}

/// What the picker did, counted over its life.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BallPickerStats {
    /// Frames processed.
    pub frames: u64,
    /// Frames with a pick.
    pub picked: u64,
    /// Tracks started.
    pub acquired: u64,
    /// Markers not picked: ghosts beside the ball, outside the gate, outside the volume.
    pub rejected_markers: u64,
    /// Markers with a NaN or infinite coordinate.
    pub non_finite: u64,
    /// Frames with in-volume candidates but none confirmed by the previous frame.
    pub unconfirmed_frames: u64,
    /// Tracks dropped because time went backwards.
    pub time_resets: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pick {
    t: f64,
    p: Vector3<f64>,
}

/// Picks the ball; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct BallPicker {
    config: BallPickerConfig,
    last: Option<Pick>,
    before: Option<Pick>,
    /// In-volume candidates of the previous frame and its time (reused, no allocation once
    /// grown).
    previous: Vec<Vector3<f64>>,
    previous_t: Option<f64>,
    current: Vec<Vector3<f64>>,
    stats: BallPickerStats,
}

impl BallPicker {
    /// A picker without a track.
    #[must_use]
    pub fn new(config: BallPickerConfig) -> Self {
        Self {
            config,
            last: None,
            before: None,
            previous: Vec::new(),
            previous_t: None,
            current: Vec::new(),
            stats: BallPickerStats::default(),
        }
    }

    /// The counters.
    #[must_use]
    pub fn stats(&self) -> BallPickerStats {
        self.stats
    }

    /// Whether a track exists (as of the last frame).
    #[must_use]
    pub fn tracking(&self) -> bool {
        self.last.is_some()
    }

    /// Picks the ball among `markers` (table frame) of the frame captured at `t` (s).
    pub fn pick(&mut self, t: f64, markers: &[[f64; 3]]) -> Option<[f64; 3]> {
        self.stats.frames += 1;
        self.expire(t);
        self.collect_candidates(markers);
        let finite = markers
            .iter()
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .count() as u64;
        self.stats.non_finite += markers.len() as u64 - finite;
        let chosen = match self.last {
            Some(last) => self.gated(t, last, markers),
            None => self.acquire(t),
        };
        std::mem::swap(&mut self.previous, &mut self.current);
        self.previous_t = Some(t);
        let picked = u64::from(chosen.is_some());
        self.stats.rejected_markers += finite - picked;
        let p = chosen?;
        self.stats.picked += 1;
        self.before = self.last;
        self.last = Some(Pick { t, p });
        Some(p.into())
    }

    /// Drops a stale track, and everything when time went backwards (a restarted server).
    fn expire(&mut self, t: f64) {
        let backwards = self.previous_t.is_some_and(|pt| t <= pt) || !t.is_finite();
        if backwards {
            self.stats.time_resets += u64::from(self.last.is_some() || self.previous_t.is_some());
            self.last = None;
            self.before = None;
            self.previous.clear();
            self.previous_t = None;
            return;
        }
        if self
            .last
            .is_some_and(|l| t - l.t > self.config.track_timeout_s)
        {
            self.last = None;
            self.before = None;
        }
    }

    fn collect_candidates(&mut self, markers: &[[f64; 3]]) {
        self.current.clear();
        let volume = self.config.volume;
        self.current.extend(
            markers
                .iter()
                .filter(|m| m.iter().all(|v| v.is_finite()) && volume.contains(m))
                .map(|m| Vector3::from(*m)),
        );
    }

    fn velocity(&self) -> Vector3<f64> {
        match (self.before, self.last) {
            (Some(b), Some(l)) if l.t > b.t => (l.p - b.p) / (l.t - b.t),
            _ => Vector3::zeros(),
        }
    }

    /// The finite marker nearest the track's prediction, if inside the gate.
    fn gated(&self, t: f64, last: Pick, markers: &[[f64; 3]]) -> Option<Vector3<f64>> {
        let dt = t - last.t;
        let v = self.velocity();
        let predicted = last.p + v * dt + 0.5 * GRAVITY * dt * dt;
        let gate = self.config.gate_m + self.config.gate_speed_gain * v.norm() * dt;
        markers
            .iter()
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .map(|m| Vector3::from(*m))
            .map(|m| ((m - predicted).norm(), m))
            .filter(|(d, _)| *d <= gate)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, m)| m)
    }

    /// Starts a track on the moving candidate best confirmed by the previous frame (the one
    /// that moved least), seeding the velocity with its confirmation.
    fn acquire(&mut self, t: f64) -> Option<Vector3<f64>> {
        let previous_t = self.previous_t?;
        let dt = t - previous_t;
        if dt > self.config.confirm_max_gap_s {
            self.stats.unconfirmed_frames += u64::from(!self.current.is_empty());
            return None;
        }
        let reach = self.config.max_speed_mps * dt + self.config.confirm_slack_m;
        let still = self.config.min_acquire_speed_mps * dt;
        let best = self
            .current
            .iter()
            .filter_map(|c| {
                self.previous
                    .iter()
                    .map(|p| ((c - p).norm(), *c, *p))
                    .filter(|(d, _, _)| *d >= still && *d <= reach)
                    .min_by(|a, b| a.0.total_cmp(&b.0))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, c, p)) = best else {
            self.stats.unconfirmed_frames += u64::from(!self.current.is_empty());
            return None;
        };
        self.stats.acquired += 1;
        // The confirmation becomes the pick before, so the velocity is known at once.
        self.last = Some(Pick { t: previous_t, p });
        Some(c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 360.0;

    /// A ball flying at (−6, 0.5, 2) m/s from (1.2, 0, 0.3) under gravity.
    fn ball(k: usize) -> [f64; 3] {
        let t = k as f64 * DT;
        [1.2 - 6.0 * t, 0.5 * t, 0.3 + 2.0 * t - 4.905 * t * t]
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        (Vector3::from(a) - Vector3::from(b)).norm() < 1e-9
    }

    #[test]
    fn a_lone_marker_needs_confirmation_then_is_tracked() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        assert_eq!(
            picker.pick(0.0, &[ball(0)]),
            None,
            "unconfirmed on the first frame"
        );
        for k in 1..50 {
            let got = picker.pick(k as f64 * DT, &[ball(k)]).expect("tracked");
            assert!(close(got, ball(k)));
        }
        assert_eq!(picker.stats().acquired, 1);
        assert_eq!(picker.stats().picked, 49);
    }

    #[test]
    fn ghosts_are_rejected_while_tracking() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        let mut seed = 7_u64;
        let mut random = move || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..200 {
            // Two ghosts a frame anywhere in the volume, one static ghost (a lost robot
            // marker), a NaN, one marker far outside the volume.
            let ghost = |r: &mut dyn FnMut() -> f64| [8.0 * r() - 4.0, 6.0 * r() - 3.0, 3.0 * r()];
            let g1 = ghost(&mut random);
            let g2 = ghost(&mut random);
            let markers = [
                g1,
                [-1.3, 0.2, 0.9],
                ball(k),
                [f64::NAN, 0.0, 0.0],
                g2,
                [0.0, 0.0, 9.0],
            ];
            // Ghosts that happen to land within the gate of the ball are possible; they are
            // not nearer the prediction than the ball itself.
            if let Some(p) = picker.pick(k as f64 * DT, &markers) {
                assert!(close(p, ball(k)), "frame {k}: picked {p:?}");
            }
        }
        let stats = picker.stats();
        assert!(stats.picked >= 198, "{stats:?}");
        assert_eq!(stats.non_finite, 200);
        assert!(stats.rejected_markers >= 4 * 198, "{stats:?}");
    }

    #[test]
    fn a_ghost_appearing_once_never_starts_a_track() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        for k in 0..100 {
            // A different random place each frame: never confirmed.
            let x = ((k * 37) % 80) as f64 / 10.0 - 4.0 + 0.05;
            let y = ((k * 53) % 60) as f64 / 10.0 - 3.0 + 0.05;
            assert_eq!(
                picker.pick(k as f64 * DT, &[[x, y, 1.0]]),
                None,
                "frame {k}"
            );
        }
        assert_eq!(picker.stats().acquired, 0);
        assert!(picker.stats().unconfirmed_frames >= 99);
    }

    #[test]
    fn a_static_marker_never_starts_a_track() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        for k in 0..20 {
            assert_eq!(picker.pick(k as f64 * DT, &[[-1.3, 0.2, 0.9]]), None);
        }
    }

    #[test]
    fn outside_the_volume_never_starts_a_track() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        for k in 0..20 {
            let p = [0.0, 0.0, -0.5]; // below the table top: a ball on the floor
            assert_eq!(picker.pick(k as f64 * DT, &[p]), None);
        }
    }

    #[test]
    fn a_lost_track_times_out_and_reacquires_elsewhere() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        for k in 0..10 {
            picker.pick(k as f64 * DT, &[ball(k)]);
        }
        assert!(picker.tracking());
        // The ball reappears 1 m away after 0.2 s (a new serve): outside the gate until
        // the track times out, then confirmed and acquired.
        let t0 = 10.0 * DT + 0.2;
        let serve = [-1.0, 0.3, 0.5];
        let tossed = [-1.0, 0.3, 0.51];
        assert_eq!(picker.pick(t0, &[serve]), None);
        assert_eq!(picker.pick(t0 + DT, &[tossed]), Some(tossed));
        assert_eq!(picker.stats().acquired, 2);
    }

    #[test]
    fn the_gate_follows_a_paddle_hit() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        let mut p = [1.0, 0.0, 0.4];
        let mut v = [-8.0, 0.0, 1.0];
        for k in 0..60 {
            if k == 30 {
                v = [12.0, 0.5, 2.0]; // the velocity reverses in one frame
            }
            for i in 0..3 {
                p[i] += v[i] * DT;
            }
            let got = picker.pick(k as f64 * DT, &[[0.5, 0.1, 0.6], p]);
            if k > 0 {
                assert_eq!(got, Some(p), "frame {k}");
            }
        }
    }

    #[test]
    fn time_going_backwards_resets() {
        let mut picker = BallPicker::new(BallPickerConfig::default());
        for k in 0..5 {
            picker.pick(k as f64 * DT, &[ball(k)]);
        }
        assert_eq!(picker.pick(0.0, &[ball(0)]), None);
        assert!(!picker.tracking());
        assert_eq!(picker.stats().time_resets, 1);
        assert_eq!(picker.pick(f64::NAN, &[ball(0)]), None);
    }
}
