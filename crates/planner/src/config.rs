//! Planner configuration (TOML), every field with its default.

use crate::calibration::CalibrationSettings;
use ball_model::{BallParams, ParamsError, PredictorSettings, Table};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How the outgoing flight is modelled when aiming the return.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReturnModel {
    /// HITTER's closed form under gravity only: `v_o = (p_l - p_r)/Δt - ½ g Δt`.
    Gravity,
    /// Shooting on the full ball_model flight (drag), so the ball really lands
    /// on `p_l` at `Δt` (default).
    #[default]
    Drag,
}

/// Component-wise racket velocity limits, m/s (table frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocityLimits {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Default for VelocityLimits {
    /// A G1 lab's limits: vx ∈ [0, 6], vy ∈ [-0.5, 0.5], vz ∈ [0, 6] m/s.
    fn default() -> Self {
        Self {
            min: [0.0, -0.5, 0.0],
            max: [6.0, 0.5, 6.0],
        }
    }
}

impl VelocityLimits {
    /// True when `v` is inside the box (with a tolerance for rounding).
    pub fn contains(&self, v: &[f64; 3]) -> bool {
        (0..3).all(|i| v[i] >= self.min[i] - 1e-9 && v[i] <= self.max[i] + 1e-9)
    }
}

/// The region of the opponent's half the return may land in, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandingBox {
    pub x: [f64; 2],
    pub y: [f64; 2],
}

impl Default for LandingBox {
    /// The opponent's half (x ∈ [0, 1.37], |y| ≤ 0.7625) less 0.15 m margins.
    fn default() -> Self {
        Self {
            x: [0.15, 1.22],
            y: [-0.6125, 0.6125],
        }
    }
}

impl LandingBox {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x[0] - 1e-9
            && x <= self.x[1] + 1e-9
            && y >= self.y[0] - 1e-9
            && y <= self.y[1] + 1e-9
    }
}

/// Everything the strike planner and the rally state machine need.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Ball model (TOML table `[ball]`, same keys as `hitter ball` params).
    pub ball: BallParams,
    /// Predictor settings for the incoming ball (`[predictor]`).
    pub predictor: PredictorSettings,
    /// Table geometry (`[table]`).
    pub table: Table,
    /// The virtual hit plane `x = hit_plane_x`, m. Default -1.37 (our end line).
    pub hit_plane_x: f64,
    /// Preferred landing point (x, y) on the opponent's half, m. Default the
    /// centre of that half, (0.685, 0).
    pub landing_target: [f64; 2],
    /// Preferred flight time of the return, s. Default 0.48.
    pub flight_time: f64,
    /// Flight times the feasibility search may use, s. Default [0.3, 0.8].
    pub flight_time_range: [f64; 2],
    /// Where the return may land.
    pub landing_box: LandingBox,
    /// Outgoing flight model. Default drag.
    pub return_model: ReturnModel,
    /// Racket velocity limits.
    pub racket_velocity: VelocityLimits,
    /// Smallest height of the ball centre above the net top when the return
    /// crosses x = 0, m. Default 0.05.
    pub net_clearance: f64,
    /// Distance of the striking plane in front of the base, m. Default 0.4.
    pub strike_plane_offset: f64,
    /// Lateral distance of the racket from the base for a forehand (racket on
    /// the robot's right, y below the base), m. Default 0.3.
    pub forehand_offset: f64,
    /// Same for a backhand (racket on the robot's left), m. Default 0.25.
    pub backhand_offset: f64,
    /// Half width of the band around the base y in which the swing type is
    /// kept (hysteresis), m. Default 0.05.
    pub swing_hysteresis: f64,
    /// Plan forehands only (the base moves so the racket is on the robot's
    /// right): for controllers that strike with the right arm on its own side.
    /// Default false (HITTER: forehand and backhand).
    pub forehand_only: bool,
    /// The swing type is frozen this long before the strike, s. Default 0.3.
    pub commit_time: f64,
    /// Strikes sooner than this cannot be executed, s. Default 0.05.
    pub min_time_to_strike: f64,
    /// A ball unseen this long is lost, s. Default 0.15.
    pub dropout_timeout: f64,
    /// After the strike time, wait at most this long for the ball to leave, s. Default 0.6.
    pub struck_timeout: f64,
    /// On-line calibration of drag, the table's and the racket's restitution
    /// and the racket's velocity bias (`[calibration]`, see
    /// [`crate::calibration`]). On by default.
    pub calibration: CalibrationSettings,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            ball: BallParams::default(),
            predictor: PredictorSettings::default(),
            table: Table::default(),
            hit_plane_x: -1.37,
            landing_target: [0.685, 0.0],
            flight_time: 0.48,
            flight_time_range: [0.3, 0.8],
            landing_box: LandingBox::default(),
            return_model: ReturnModel::Drag,
            racket_velocity: VelocityLimits::default(),
            net_clearance: 0.05,
            strike_plane_offset: 0.4,
            forehand_offset: 0.3,
            backhand_offset: 0.25,
            swing_hysteresis: 0.05,
            forehand_only: false,
            commit_time: 0.3,
            min_time_to_strike: 0.05,
            dropout_timeout: 0.15,
            struck_timeout: 0.6,
            calibration: CalibrationSettings::default(),
        }
    }
}

/// The text of a configuration file.
fn read_config(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// `from`'s keys into `into`, tables key by key.
fn overlay(into: &mut toml::Table, from: toml::Table) {
    for (key, value) in from {
        match (into.get_mut(&key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(value)) => overlay(inner, value),
            (_, value) => {
                into.insert(key, value);
            }
        }
    }
}

/// Errors of the configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    Ball(#[from] ParamsError),
    #[error("cannot parse planner config from {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("planner setting `{name}` is invalid: {reason}")]
    Invalid { name: &'static str, reason: String },
}

impl PlannerConfig {
    /// Parses and validates the TOML form; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Reads and validates a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml_str(&read_config(path)?, &path.display().to_string())
    }

    /// Reads and validates a TOML file whose missing keys keep `base`'s
    /// values (not the defaults): a session's file that sets one key keeps
    /// the session's other choices, such as forehands only.
    pub fn from_toml_file_over(base: &Self, path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml_str_over(base, &read_config(path)?, &path.display().to_string())
    }

    /// As [`Self::from_toml_file_over`], from text.
    pub fn from_toml_str_over(base: &Self, text: &str, origin: &str) -> Result<Self, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            origin: origin.to_string(),
            message,
        };
        // The file on its own first, so that an unknown key or a wrong type is
        // reported with the file's own line.
        toml::from_str::<Self>(text).map_err(|e| parse(e.to_string()))?;
        let file: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let mut merged = toml::Table::try_from(base).map_err(|e| parse(e.to_string()))?;
        overlay(&mut merged, file);
        let c: Self = merged
            .try_into()
            .map_err(|e: toml::de::Error| parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// The TOML form.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("PlannerConfig always serialises")
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.ball.validate()?;
        self.table.validate()?;
        let bad = |name, reason: &str| {
            Err(ConfigError::Invalid {
                name,
                reason: reason.to_string(),
            })
        };
        let finite = [
            ("hit_plane_x", self.hit_plane_x),
            (
                "landing_target",
                self.landing_target[0] + self.landing_target[1],
            ),
            ("flight_time", self.flight_time),
            ("net_clearance", self.net_clearance),
            ("strike_plane_offset", self.strike_plane_offset),
            ("forehand_offset", self.forehand_offset),
            ("backhand_offset", self.backhand_offset),
            ("swing_hysteresis", self.swing_hysteresis),
            ("commit_time", self.commit_time),
            ("min_time_to_strike", self.min_time_to_strike),
            ("dropout_timeout", self.dropout_timeout),
            ("struck_timeout", self.struck_timeout),
        ];
        if let Some((name, _)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return bad(name, "must be finite");
        }
        if self.hit_plane_x >= 0.0 {
            return bad("hit_plane_x", "must be on our side (x < 0)");
        }
        let [t0, t1] = self.flight_time_range;
        if !(t0 > 0.0 && t1 >= t0 && t1 < 5.0) {
            return bad("flight_time_range", "must satisfy 0 < min <= max < 5 s");
        }
        if !(self.flight_time >= t0 && self.flight_time <= t1) {
            return bad("flight_time", "must lie inside flight_time_range");
        }
        let b = &self.landing_box;
        if !(b.x[0] > 0.0 && b.x[1] > b.x[0] && b.y[1] > b.y[0]) {
            return bad(
                "landing_box",
                "must be a non-empty box on the opponent's half (x > 0)",
            );
        }
        if !b.contains(self.landing_target[0], self.landing_target[1]) {
            return bad("landing_target", "must lie inside landing_box");
        }
        let v = &self.racket_velocity;
        if (0..3).any(|i| !(v.min[i].is_finite() && v.max[i].is_finite() && v.min[i] <= v.max[i])) {
            return bad("racket_velocity", "needs finite min <= max on every axis");
        }
        for (name, value) in [
            ("net_clearance", self.net_clearance),
            ("strike_plane_offset", self.strike_plane_offset),
            ("forehand_offset", self.forehand_offset),
            ("backhand_offset", self.backhand_offset),
            ("swing_hysteresis", self.swing_hysteresis),
            ("commit_time", self.commit_time),
            ("min_time_to_strike", self.min_time_to_strike),
        ] {
            if value < 0.0 {
                return bad(name, "must be >= 0");
            }
        }
        if self.dropout_timeout <= 0.0 || self.struck_timeout <= 0.0 {
            return bad("dropout_timeout", "timeouts must be positive");
        }
        self.calibration
            .validate()
            .map_err(|(name, reason)| ConfigError::Invalid {
                name,
                reason: format!("[calibration] {reason}"),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_and_partial_files() {
        let c = PlannerConfig::default();
        assert_eq!(
            PlannerConfig::from_toml_str(&c.to_toml_string(), "t").unwrap(),
            c
        );
        let partial = "flight_time = 0.5\n[ball]\ndrag_k = 0.12\n";
        let p = PlannerConfig::from_toml_str(partial, "t").unwrap();
        assert_eq!(p.flight_time, 0.5);
        assert_eq!(p.ball.drag_k, 0.12);
        assert_eq!(p.hit_plane_x, -1.37);
    }

    #[test]
    fn a_file_over_a_base_keeps_the_base_where_it_is_silent() {
        let base = PlannerConfig {
            forehand_only: true,
            commit_time: 0.25,
            ..PlannerConfig::default()
        };
        let text = "net_clearance = 0.1\n[ball]\ndrag_k = 0.12\n[calibration]\nenabled = false\n";
        let c = PlannerConfig::from_toml_str_over(&base, text, "t").unwrap();
        let want = PlannerConfig {
            net_clearance: 0.1,
            ball: BallParams {
                drag_k: 0.12,
                ..base.ball
            },
            calibration: CalibrationSettings {
                enabled: false,
                ..base.calibration
            },
            ..base
        };
        assert_eq!(c, want);
        // The file wins where it speaks; errors name the file and the key.
        let c = PlannerConfig::from_toml_str_over(&base, "forehand_only = false\n", "t").unwrap();
        assert!(!c.forehand_only);
        let e = PlannerConfig::from_toml_str_over(&base, "speed = 3\n", "c.toml").unwrap_err();
        assert!(
            e.to_string().contains("c.toml") && e.to_string().contains("speed"),
            "{e}"
        );
        let e = PlannerConfig::from_toml_str_over(&base, "flight_time = 2.0\n", "c.toml");
        assert!(e.is_err());
    }

    #[test]
    fn bad_values_are_rejected() {
        assert!(PlannerConfig::from_toml_str("hit_plane_x = 0.5\n", "t").is_err());
        assert!(PlannerConfig::from_toml_str("flight_time = 2.0\n", "t").is_err());
        assert!(PlannerConfig::from_toml_str("landing_target = [2.0, 0.0]\n", "t").is_err());
        let e = PlannerConfig::from_toml_str("speed = 3\n", "c.toml").unwrap_err();
        assert!(
            e.to_string().contains("c.toml") && e.to_string().contains("speed"),
            "{e}"
        );
    }
}
