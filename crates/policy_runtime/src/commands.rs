//! Task commands sampled as in HITTER's MDP, for training environments.
//!
//! Each command: a swing type drawn uniformly; a base target; a racket target
//! on the striking plane `strike_plane_offset` in front of the base, whose
//! lateral offset and height come from the swing type's own region (the
//! forehand region lies to the robot's right, the backhand region to its
//! left, and the two do not overlap); a racket velocity and a time to strike
//! from ranges that also depend on the swing type. All regions are
//! configurable (TOML). Positions in the table frame, the base facing +x.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// A closed interval `[lo, hi]`.
pub type Range = [f64; 2];

/// Where and how one swing type strikes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwingRegion {
    /// Racket y minus base y, m.
    pub racket_dy: Range,
    /// Racket height above the table top, m.
    pub racket_z: Range,
    /// Racket velocity ranges, m/s.
    pub racket_vx: Range,
    pub racket_vy: Range,
    pub racket_vz: Range,
    /// Base target y ranges, m (table frame).
    pub base_y: Range,
}

/// The sampler's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandConfig {
    /// Base target x range, m.
    pub base_x: Range,
    /// Striking plane in front of the base, m. Default 0.4.
    pub strike_plane_offset: f64,
    /// Time to strike range, s.
    pub time_to_strike: Range,
    pub forehand: SwingRegion,
    pub backhand: SwingRegion,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            base_x: [-2.0, -1.6],
            strike_plane_offset: 0.4,
            time_to_strike: [0.2, 1.2],
            forehand: SwingRegion {
                racket_dy: [-0.7, -0.15],
                racket_z: [0.0, 0.5],
                racket_vx: [1.0, 4.0],
                racket_vy: [-0.5, 0.5],
                racket_vz: [0.0, 2.0],
                base_y: [-0.3, 0.7],
            },
            backhand: SwingRegion {
                racket_dy: [0.1, 0.5],
                racket_z: [0.0, 0.45],
                racket_vx: [0.5, 3.0],
                racket_vy: [-0.5, 0.5],
                racket_vz: [0.0, 1.5],
                base_y: [-0.7, 0.3],
            },
        }
    }
}

/// Errors of the configuration.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    #[error("command sampler config: {0}")]
    Invalid(String),
}

impl CommandConfig {
    /// Parses and checks the TOML form.
    pub fn from_toml_str(text: &str) -> Result<Self, CommandError> {
        let c: Self = toml::from_str(text).map_err(|e| CommandError::Invalid(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Every range ordered and finite; the forehand and backhand lateral regions disjoint.
    pub fn validate(&self) -> Result<(), CommandError> {
        let ok = |r: &Range| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1];
        let regions = [self.forehand, self.backhand];
        let all = [self.base_x, self.time_to_strike]
            .into_iter()
            .chain(regions.iter().flat_map(|g| {
                [
                    g.racket_dy,
                    g.racket_z,
                    g.racket_vx,
                    g.racket_vy,
                    g.racket_vz,
                    g.base_y,
                ]
            }));
        for r in all {
            if !ok(&r) {
                return Err(CommandError::Invalid(format!(
                    "range {r:?} is not finite and ordered"
                )));
            }
        }
        let (f, b) = (self.forehand.racket_dy, self.backhand.racket_dy);
        if f[1] >= b[0] {
            return Err(CommandError::Invalid(format!(
                "forehand racket_dy {f:?} must lie right of (below) backhand racket_dy {b:?} without overlap"
            )));
        }
        Ok(())
    }
}

/// One sampled command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledCommand {
    /// 0 forehand, 1 backhand.
    pub swing: u8,
    pub base_target: [f64; 2],
    pub racket_pos: [f64; 3],
    pub racket_vel: [f64; 3],
    pub time_to_strike: f64,
}

/// Draws `n` commands with a seeded generator (the same seed gives the same commands).
pub fn sample_commands(config: &CommandConfig, n: usize, seed: u64) -> Vec<SampledCommand> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut u = |r: Range| {
        if r[0] == r[1] {
            r[0]
        } else {
            rng.random_range(r[0]..=r[1])
        }
    };
    (0..n)
        .map(|_| {
            let swing = u([0.0, 1.0]) >= 0.5;
            let g = if swing {
                &config.backhand
            } else {
                &config.forehand
            };
            let base = [u(config.base_x), u(g.base_y)];
            SampledCommand {
                swing: swing as u8,
                base_target: base,
                racket_pos: [
                    base[0] + config.strike_plane_offset,
                    base[1] + u(g.racket_dy),
                    u(g.racket_z),
                ],
                racket_vel: [u(g.racket_vx), u(g.racket_vy), u(g.racket_vz)],
                time_to_strike: u(config.time_to_strike),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_follow_their_swing_regions() {
        let c = CommandConfig::default();
        let cmds = sample_commands(&c, 2000, 3);
        let fh = cmds.iter().filter(|s| s.swing == 0).count();
        assert!(
            (900..1100).contains(&fh),
            "swing not uniform: {fh} forehands of 2000"
        );
        for s in &cmds {
            let g = if s.swing == 0 {
                &c.forehand
            } else {
                &c.backhand
            };
            let dy = s.racket_pos[1] - s.base_target[1];
            assert!(dy >= g.racket_dy[0] && dy <= g.racket_dy[1]);
            assert!((s.racket_pos[0] - s.base_target[0] - 0.4).abs() < 1e-12);
            assert!(s.racket_vel[0] >= g.racket_vx[0] && s.racket_vel[0] <= g.racket_vx[1]);
        }
        assert_eq!(sample_commands(&c, 5, 9), sample_commands(&c, 5, 9));
    }

    #[test]
    fn overlapping_regions_are_rejected() {
        let mut c = CommandConfig::default();
        c.forehand.racket_dy = [-0.5, 0.2];
        assert!(c.validate().is_err());
    }
}
