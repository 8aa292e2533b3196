//! Simulated motion capture: ball and base at a fixed rate with Gaussian noise
//! and dropout bursts, from a seeded generator.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Mocap settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MocapConfig {
    /// Frame rate, Hz.
    pub rate: f64,
    /// Standard deviation of the ball position noise per axis, m.
    pub ball_noise: f64,
    /// Standard deviation of the base position noise per axis, m.
    pub base_noise: f64,
    /// Probability that a dropout burst starts at a frame.
    pub dropout_rate: f64,
    /// Mean burst length, frames (geometric distribution, at least 1).
    pub dropout_burst: f64,
    /// Each frame is delivered this long after its time, s (its time stamp
    /// stays the capture time): a lab's camera and network latency. Default 0.
    pub latency: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            rate: 360.0,
            ball_noise: 0.001,
            base_noise: 0.001,
            dropout_rate: 0.0,
            dropout_burst: 3.0,
            latency: 0.0,
        }
    }
}

/// One mocap frame (table frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MocapSample {
    /// Time, s.
    pub t: f64,
    /// Frame number from 0.
    pub frame: u64,
    /// Ball centre, when seen.
    pub ball: Option<[f64; 3]>,
    /// Pelvis position, m.
    pub base_pos: [f64; 3],
    /// Pelvis orientation, quaternion w, x, y, z.
    pub base_quat_wxyz: [f64; 4],
}

/// The frame clock, noise and dropout state.
#[derive(Debug, Clone)]
pub struct MocapSim {
    config: MocapConfig,
    rng: StdRng,
    next_frame: u64,
    dropout_left: u32,
    ball_noise: Normal<f64>,
    base_noise: Normal<f64>,
}

impl MocapSim {
    /// A mocap clock starting at t = 0 with its own seeded generator.
    pub fn new(config: MocapConfig, seed: u64) -> Self {
        Self {
            config,
            rng: StdRng::seed_from_u64(seed ^ 0x6d6f_6361_7000),
            next_frame: 0,
            dropout_left: 0,
            ball_noise: Normal::new(0.0, config.ball_noise.max(0.0)).expect("finite sigma"),
            base_noise: Normal::new(0.0, config.base_noise.max(0.0)).expect("finite sigma"),
        }
    }

    /// Time of the next frame, s.
    pub fn next_time(&self) -> f64 {
        self.next_frame as f64 / self.config.rate
    }

    /// Produces the frame at [`MocapSim::next_time`] from the true ball centre
    /// (None when there is no ball) and base pose.
    pub fn sample(
        &mut self,
        ball: Option<Vector3<f64>>,
        base_pos: Vector3<f64>,
        base_quat_wxyz: [f64; 4],
    ) -> MocapSample {
        let t = self.next_time();
        let frame = self.next_frame;
        self.next_frame += 1;
        if self.dropout_left == 0 && self.rng.random::<f64>() < self.config.dropout_rate {
            // Geometric burst length with the configured mean (>= 1 frame).
            let p = 1.0 / self.config.dropout_burst.max(1.0);
            let mut n = 1;
            while self.rng.random::<f64>() > p && n < 1000 {
                n += 1;
            }
            self.dropout_left = n;
        }
        let seen = if self.dropout_left > 0 {
            self.dropout_left -= 1;
            false
        } else {
            true
        };
        let mut noise3 = |d: &Normal<f64>| {
            Vector3::new(
                d.sample(&mut self.rng),
                d.sample(&mut self.rng),
                d.sample(&mut self.rng),
            )
        };
        let ball_noise = self.ball_noise;
        let base_noise = self.base_noise;
        let ball = ball
            .filter(|_| seen)
            .map(|p| (p + noise3(&ball_noise)).into());
        let base_pos = (base_pos + noise3(&base_noise)).into();
        MocapSample {
            t,
            frame,
            ball,
            base_pos,
            base_quat_wxyz,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_and_dropouts_have_the_configured_statistics() {
        let config = MocapConfig {
            dropout_rate: 0.02,
            dropout_burst: 4.0,
            ..MocapConfig::default()
        };
        let mut m = MocapSim::new(config, 7);
        let n = 36_000;
        let (mut seen, mut sum2) = (0usize, 0.0);
        for i in 0..n {
            let s = m.sample(
                Some(Vector3::zeros()),
                Vector3::zeros(),
                [1.0, 0.0, 0.0, 0.0],
            );
            assert_eq!(s.frame, i as u64);
            assert!((s.t - i as f64 / 360.0).abs() < 1e-12);
            if let Some(b) = s.ball {
                seen += 1;
                sum2 += b[0] * b[0];
            }
        }
        let sigma = (sum2 / seen as f64).sqrt();
        assert!((sigma - 0.001).abs() < 5e-5, "sigma {sigma}");
        // Expected dropped fraction r·L / (1 + r·L) ≈ 7.4% for r = 0.02, L = 4.
        let dropped = 1.0 - seen as f64 / n as f64;
        assert!((dropped - 0.074).abs() < 0.015, "dropped {dropped}");
    }

    #[test]
    fn same_seed_same_frames() {
        let mut a = MocapSim::new(MocapConfig::default(), 3);
        let mut b = MocapSim::new(MocapConfig::default(), 3);
        for _ in 0..100 {
            let p = Some(Vector3::new(0.1, 0.2, 0.3));
            assert_eq!(
                a.sample(p, Vector3::zeros(), [1.0, 0.0, 0.0, 0.0]),
                b.sample(p, Vector3::zeros(), [1.0, 0.0, 0.0, 0.0])
            );
        }
    }
}
