//! Synthetic recordings: flights drawn from the model itself, observed through
//! simulated mocap (Gaussian noise, dropouts, ghost markers). Used by the main
//! job before the simulator exists, and by tests that need known truth.

use crate::dynamics::BallState;
use crate::params::BallParams;
use crate::predictor::{Predictor, PredictorError, PredictorSettings};
use crate::trajectory::{Sample, Trajectory};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// How synthetic shots are drawn and observed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticSettings {
    /// Number of shots.
    pub shots: usize,
    /// Mocap rate, Hz. Default 360.
    pub rate_hz: f64,
    /// Position noise per axis (1σ), m. Default 0.001.
    pub noise: f64,
    /// Probability that a frame is missing (written as NaN). Default 0.02.
    pub dropout: f64,
    /// Probability that a frame is a ghost marker 0.1–0.5 m away. Default 0.005.
    pub ghost: f64,
    /// Seed of the random generator.
    pub seed: u64,
}

impl Default for SyntheticSettings {
    fn default() -> Self {
        Self {
            shots: 40,
            rate_hz: 360.0,
            noise: 0.001,
            dropout: 0.02,
            ghost: 0.005,
            seed: 7,
        }
    }
}

/// Draws shots from the opponent's side (x ≈ 1.4–1.6 m) that bounce once on our
/// half and fly on past our end line, as in human play.
pub fn shots(
    params: &BallParams,
    settings: &SyntheticSettings,
) -> Result<Vec<Trajectory>, PredictorError> {
    let fine = Predictor::new(
        *params,
        Default::default(),
        PredictorSettings {
            dt: 0.0005,
            ..Default::default()
        },
    )?;
    let mut rng = StdRng::seed_from_u64(settings.seed);
    let noise = Normal::new(0.0, settings.noise.max(0.0)).expect("finite sigma");
    let frame_dt = 1.0 / settings.rate_hz;
    let mut out = Vec::with_capacity(settings.shots);
    while out.len() < settings.shots {
        let start = BallState::new(
            0.0,
            [
                rng.random_range(1.4..1.6),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.15..0.4),
            ],
            [
                rng.random_range(-7.5..-4.5),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.5..1.5),
            ],
        );
        // Keep shots that bounce once on our half and reach the end line.
        let Ok(hit) = fine.predict_to_plane(&start, -1.6) else {
            continue;
        };
        let ok =
            hit.reached_plane() && hit.bounces.len() == 1 && hit.bounces.as_slice()[0].p.x < -0.1;
        if !ok {
            continue;
        }
        let mut samples = Vec::new();
        let mut t = rng.random_range(0.0..frame_dt);
        while t <= hit.state.t {
            let truth = fine
                .predict_until(&start, t)
                .map_err(|_| PredictorError::Settings {
                    name: "start",
                    value: f64::NAN,
                    reason: "non-finite",
                })?;
            let mut p: [f64; 3] = truth.state.p.into();
            if rng.random_bool(settings.dropout.clamp(0.0, 1.0)) {
                p = [f64::NAN; 3];
            } else if rng.random_bool(settings.ghost.clamp(0.0, 1.0)) {
                p[rng.random_range(0..3)] += rng.random_range(0.1..0.5);
            } else {
                p.iter_mut().for_each(|x| *x += noise.sample(&mut rng));
            }
            samples.push(Sample::new(t, p));
            t += frame_dt;
        }
        out.push(Trajectory {
            name: format!("synthetic/{:03}", out.len()),
            samples,
            spin: None,
            table: None,
        });
    }
    Ok(out)
}
