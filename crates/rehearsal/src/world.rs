//! The simulated world's physics and sensing, apart from the planner's
//! configuration (`hitter sim --world W.toml`, issue 20).
//!
//! Without a world file the simulated ball obeys the planner's own default
//! model exactly and mocap has no latency. A lab's world does neither: its
//! drag, bounce and racket rubber differ from any fitted default and its
//! cameras lag. A world file says how the simulated world differs; the
//! planner keeps predicting with its own configuration (`--config`):
//!
//! ```toml
//! [ball]          # the BallParams keys (drag_k, restitution_h, ...)
//! drag_k = 0.125
//! racket_restitution = 0.80
//!
//! [random]      # optional: drawn per ball from the seed
//! racket_restitution = [0.78, 0.90]
//!
//! [mocap]
//! rate_hz = 240.0       # frame rate
//! noise_std_m = 0.002   # ball position noise per axis, 1 sigma
//! latency_s = 0.008     # each frame is delivered this long after its time
//! dropout_prob = 0.02   # probability that a frame's ball is missing
//!
//! [racket]
//! oracle = false        # true: our racket strikes exactly as planned
//! ```
//!
//! Missing keys keep today's world (the defaults below); an unknown key is
//! an error naming the key and the file. The protocol's launcher stays aimed
//! with today's ball, as a lab sets its launcher up once: in another world
//! the same serves fly, bounce and arrive elsewhere.

use crate::error::{RehearsalError, Result};
use ball_model::BallParams;
use g1_sim::MocapConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The simulated world (the `[ball]` and `[mocap]` tables of a world file).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct World {
    /// How the simulated ball flies, bounces and leaves the racket. Default:
    /// [`BallParams::default`], the planner's own defaults.
    pub ball: BallParams,
    /// The simulated motion capture.
    pub mocap: WorldMocap,
    /// Ranges some ball keys are drawn from, per ball (uniformly, from the
    /// session's seed and the ball's index), replacing `[ball]`'s value.
    pub random: WorldRandom,
    /// Our racket.
    pub racket: WorldRacket,
}

/// `[racket]`: how our racket meets the ball.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldRacket {
    /// An oracle racket (`hitter sim --oracle-racket`): at each plan's strike
    /// time the ball, wherever it is, leaves as the plan's racket velocity
    /// and face normal make it (the world's racket restitution), and the
    /// arm's racket never touches it. What a session returns then is what
    /// its plans return executed exactly: the planner's own bound, with the
    /// controller's errors taken out. Default false (the arm's racket).
    pub oracle: bool,
}

impl WorldRacket {
    /// `oracle` or `arm`, as reports name it.
    pub fn as_str(&self) -> &'static str {
        if self.oracle {
            "oracle"
        } else {
            "arm"
        }
    }
}

/// `[random]`: ranges `[low, high]` of ball keys drawn per ball, so one
/// session covers a spread of worlds (`racket_restitution = [0.78, 0.90]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldRandom {
    pub drag_k: Option<[f64; 2]>,
    pub restitution_h: Option<[f64; 2]>,
    pub restitution_v: Option<[f64; 2]>,
    pub racket_restitution: Option<[f64; 2]>,
}

impl WorldRandom {
    fn keys(&self) -> [(&'static str, Option<[f64; 2]>); 4] {
        [
            ("drag_k", self.drag_k),
            ("restitution_h", self.restitution_h),
            ("restitution_v", self.restitution_v),
            ("racket_restitution", self.racket_restitution),
        ]
    }

    /// True when no key is drawn.
    pub fn is_empty(&self) -> bool {
        self.keys().iter().all(|(_, r)| r.is_none())
    }

    /// `ball` with the drawn keys set to `u`'s fractions of their ranges.
    fn apply(&self, ball: &BallParams, u: [f64; 4]) -> BallParams {
        let draw = |range: Option<[f64; 2]>, value: f64, u: f64| {
            range.map_or(value, |[lo, hi]| lo + (hi - lo) * u)
        };
        BallParams {
            drag_k: draw(self.drag_k, ball.drag_k, u[0]),
            restitution_h: draw(self.restitution_h, ball.restitution_h, u[1]),
            restitution_v: draw(self.restitution_v, ball.restitution_v, u[2]),
            racket_restitution: draw(self.racket_restitution, ball.racket_restitution, u[3]),
            ..*ball
        }
    }
}

/// The simulated motion capture of a [`World`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldMocap {
    /// Frame rate, Hz. Default 360 (HITTER's).
    pub rate_hz: f64,
    /// Ball position noise per axis (1σ), m. Default 0.001.
    pub noise_std_m: f64,
    /// Each frame reaches the planner this long after its time stamp, s
    /// (the stamp stays the capture time). Default 0.
    pub latency_s: f64,
    /// Probability that a frame's ball is missing (independent frames). Default 0.
    pub dropout_prob: f64,
}

impl Default for WorldMocap {
    fn default() -> Self {
        let m = MocapConfig::default();
        Self {
            rate_hz: m.rate,
            noise_std_m: m.ball_noise,
            latency_s: m.latency,
            dropout_prob: m.dropout_rate,
        }
    }
}

impl World {
    /// Parses a world file's text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let world: World = toml::from_str(text).map_err(|e| {
            RehearsalError::Settings(format!("world file {origin}: {}", e.to_string().trim_end()))
        })?;
        world
            .validate()
            .map_err(|e| RehearsalError::Settings(format!("world file {origin}: {e}")))?;
        Ok(world)
    }

    /// The world file's text, every key written out.
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string(self)
            .map_err(|e| RehearsalError::Settings(format!("cannot write the world as TOML: {e}")))
    }

    /// Reads a world file.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            RehearsalError::Settings(format!("cannot read world file {}: {e}", path.display()))
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The ball of protocol ball `index` in a session seeded `seed`:
    /// `[ball]` with the `[random]` keys drawn (`None` without `[random]`).
    pub fn ball_for(&self, seed: u64, index: usize) -> Option<BallParams> {
        use rand::{Rng, SeedableRng};
        if self.random.is_empty() {
            return None;
        }
        // Its own stream per ball, apart from the serves' and the noise's.
        let mut rng = rand::rngs::StdRng::seed_from_u64(
            seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (index as u64).wrapping_add(0x5eed_ba11),
        );
        let u = std::array::from_fn(|_| rng.random::<f64>());
        Some(self.random.apply(&self.ball, u))
    }

    /// Checks every value is physical.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.ball.validate().map_err(|e| format!("[ball] {e}"))?;
        for (name, range) in self.random.keys() {
            let Some([lo, hi]) = range else { continue };
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "[random] {name} = [{lo}, {hi}] must be [low, high] with low <= high"
                ));
            }
        }
        for u in [[0.0; 4], [1.0; 4]] {
            self.random
                .apply(&self.ball, u)
                .validate()
                .map_err(|e| format!("[random] a range reaches an unphysical ball: {e}"))?;
        }
        let m = &self.mocap;
        let check = |name: &str, v: f64, ok: bool, range: &str| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(format!("[mocap] {name} = {v} must be in {range}"))
            }
        };
        check(
            "rate_hz",
            m.rate_hz,
            m.rate_hz >= 30.0 && m.rate_hz <= 2000.0,
            "[30, 2000] Hz",
        )?;
        check(
            "noise_std_m",
            m.noise_std_m,
            (0.0..=0.05).contains(&m.noise_std_m),
            "[0, 0.05] m",
        )?;
        check(
            "latency_s",
            m.latency_s,
            (0.0..=0.2).contains(&m.latency_s),
            "[0, 0.2] s",
        )?;
        check(
            "dropout_prob",
            m.dropout_prob,
            (0.0..0.9).contains(&m.dropout_prob),
            "[0, 0.9)",
        )
    }

    /// The simulator's mocap settings for this world (the base pose's noise
    /// and the rest kept from `base`).
    pub fn mocap_config(&self, base: MocapConfig) -> MocapConfig {
        MocapConfig {
            rate: self.mocap.rate_hz,
            ball_noise: self.mocap.noise_std_m,
            latency: self.mocap.latency_s,
            dropout_rate: self.mocap.dropout_prob,
            // Independent frames: bursts of one.
            dropout_burst: 1.0,
            ..base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_written_world_reads_back() {
        let mut w = World::default();
        w.ball.drag_k = 0.125;
        w.mocap.latency_s = 0.008;
        w.racket.oracle = true;
        let text = w.to_toml_string().unwrap();
        assert_eq!(World::from_toml_str(&text, "written").unwrap(), w);
    }

    #[test]
    fn an_empty_file_is_todays_world() {
        let w = World::from_toml_str("", "empty.toml").unwrap();
        assert_eq!(w, World::default());
        assert_eq!(w.ball, BallParams::default());
        let m = w.mocap_config(MocapConfig::default());
        assert_eq!(m.rate, 360.0);
        assert_eq!(m.ball_noise, MocapConfig::default().ball_noise);
        assert_eq!(m.latency, 0.0);
        assert_eq!(m.dropout_rate, 0.0);
    }

    #[test]
    fn every_key_reads_and_missing_keys_keep_the_defaults() {
        let w = World::from_toml_str(
            "[ball]\ndrag_k = 0.125\nrestitution_h = 0.8\nracket_restitution = 0.8\n\
             [mocap]\nrate_hz = 240.0\nnoise_std_m = 0.002\nlatency_s = 0.008\ndropout_prob = 0.02\n\
             [racket]\noracle = true\n",
            "lab.toml",
        )
        .unwrap();
        assert!(w.racket.oracle);
        assert!(
            !World::default().racket.oracle,
            "today's racket is the arm's"
        );
        assert_eq!(w.ball.drag_k, 0.125);
        assert_eq!(w.ball.restitution_h, 0.8);
        assert_eq!(w.ball.racket_restitution, 0.8);
        assert_eq!(w.ball.restitution_v, BallParams::default().restitution_v);
        let m = w.mocap_config(MocapConfig::default());
        assert_eq!(
            (m.rate, m.ball_noise, m.latency, m.dropout_rate),
            (240.0, 0.002, 0.008, 0.02)
        );
        assert_eq!(m.base_noise, MocapConfig::default().base_noise);
    }

    #[test]
    fn random_ranges_draw_each_ball_within_them_and_reproducibly() {
        let w = World::from_toml_str(
            "[ball]\ndrag_k = 0.12\n[random]\nracket_restitution = [0.78, 0.90]\n",
            "spread.toml",
        )
        .unwrap();
        let drawn: Vec<f64> = (0..50)
            .map(|i| w.ball_for(1, i).unwrap().racket_restitution)
            .collect();
        assert!(drawn.iter().all(|c| (0.78..=0.90).contains(c)));
        let (lo, hi) = drawn
            .iter()
            .fold((1.0f64, 0.0f64), |(a, b), &c| (a.min(c), b.max(c)));
        assert!(lo < 0.80 && hi > 0.88, "spread {lo}..{hi}");
        assert_eq!(w.ball_for(1, 7), w.ball_for(1, 7));
        assert_ne!(w.ball_for(1, 7), w.ball_for(2, 7));
        assert_eq!(
            w.ball_for(1, 3).unwrap().drag_k,
            0.12,
            "undrawn keys keep [ball]"
        );
        assert_eq!(World::default().ball_for(1, 0), None);
    }

    #[test]
    fn bad_random_ranges_are_errors_naming_the_key() {
        for (text, key) in [
            ("[random]\ndrag_k = [0.2, 0.1]\n", "drag_k"),
            (
                "[random]\nracket_restitution = [0.8, 1.5]\n",
                "racket_restitution",
            ),
            ("[random]\nspin = [0.0, 1.0]\n", "spin"),
        ] {
            let e = World::from_toml_str(text, "bad.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains("bad.toml"), "{e}");
        }
    }

    /// The simulator obeys the world and the planner its own configuration:
    /// with a world drag 20 % above the planner's the simulated flight is
    /// the world's to a tenth of a millimetre, and the planner's model,
    /// flown from the same launch, is off by what that drag does.
    #[test]
    fn a_world_with_another_drag_flies_by_that_drag_not_by_the_planners() {
        use ball_model::{BallState, Predictor, PredictorSettings, Table};
        use g1_sim::{ModelSource, Sim, SimConfig};
        let planner_params = BallParams::default();
        let world = World::from_toml_str(
            &format!(
                "[ball]\ndrag_k = {}\n[mocap]\nnoise_std_m = 0.0\n",
                1.2 * planner_params.drag_k
            ),
            "drag.toml",
        )
        .unwrap();
        let config = SimConfig {
            ball: world.ball,
            mocap: world.mocap_config(MocapConfig::default()),
            ..SimConfig::default()
        };
        let mut sim = Sim::new(config, &ModelSource::Builtin).unwrap();
        let start = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.0]);
        sim.launch(&start).unwrap();
        let fine = PredictorSettings {
            dt: 0.0005,
            ..Default::default()
        };
        let world_model = Predictor::new(world.ball, Table::default(), fine).unwrap();
        let planner_model = Predictor::new(planner_params, Table::default(), fine).unwrap();
        let (mut worst_world, mut last_planner) = (0.0f64, 0.0);
        // 0.4 s: the ball crosses our end of the table, after its bounce.
        for _ in 0..200 {
            sim.step();
            for f in sim.drain_mocap() {
                let seen = nalgebra::Vector3::from(f.ball.expect("no dropouts"));
                let w = world_model.predict_until(&start, f.t).unwrap().state.p;
                let p = planner_model.predict_until(&start, f.t).unwrap().state.p;
                worst_world = worst_world.max((seen - w).norm());
                last_planner = (seen - p).norm();
            }
        }
        assert!(
            worst_world < 1e-4,
            "sim vs the world's model: {worst_world} m"
        );
        // What 20 % more drag does over 0.4 s of a 5.5 m/s flight: centimetres.
        assert!(
            last_planner > 0.01,
            "sim vs the planner's model: {last_planner} m"
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key_and_the_file() {
        for (text, needle) in [
            ("[ball]\ndrag = 0.1\n", "drag"),
            ("[mocap]\nrate = 240.0\n", "rate"),
            ("[wind]\nspeed = 3.0\n", "wind"),
            ("[mocap]\nlatency_s = -0.01\n", "latency_s"),
            ("[mocap]\nrate_hz = 1e9\n", "rate_hz"),
            ("[mocap]\ndropout_prob = 1.0\n", "dropout_prob"),
            ("[ball]\ndrag_k = -1.0\n", "drag_k"),
            ("[mocap]\nnoise_std_m = \"big\"\n", "noise_std_m"),
        ] {
            let e = World::from_toml_str(text, "lab.toml")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("lab.toml") && e.contains(needle),
                "{text:?}: {e}"
            );
        }
        let e = World::from_toml_file(Path::new("/nonexistent/w.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/w.toml"), "{e}");
    }
}
