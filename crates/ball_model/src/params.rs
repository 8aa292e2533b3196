//! Ball and table parameters, with TOML round trip.
//!
//! The TOML form is the contract of `hitter ball predict --params` and of what
//! `hitter ball fit` writes: top-level keys `drag_k`, `restitution_h`,
//! `restitution_v` and optionally `gravity`, `radius`, `racket_restitution`,
//! and the spin model's `magnus_k`, `spin_decay`, `table_friction`,
//! `spin_inertia_ratio`, `spin_parallel_gain` (what `hitter ball fit --model
//! spin` adds; the no-spin model ignores them), and `spin_shrinkage`, which
//! both models use (what `hitter ball fit` fits with the prediction
//! objective). Missing keys take the defaults below; unknown keys are an
//! error.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors from building or reading parameters.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// A value is out of its physical range.
    #[error("parameter `{name}` = {value} is invalid: {reason}")]
    Invalid {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The TOML text could not be parsed (includes unknown keys).
    #[error("cannot parse ball parameters from {origin}: {message}")]
    Parse { origin: String, message: String },
    /// The file could not be read or written.
    #[error("cannot access {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Physical parameters of the ball flight and bounce model.
///
/// Flight: `a = -drag_k |v| v + (0, 0, -gravity)`.
/// Table bounce: `v+ = diag(restitution_h, restitution_h, -restitution_v) v-`.
///
/// Defaults: `drag_k`, `restitution_h` and `restitution_v` are what
/// `hitter ball fit` identifies on the G1 lab's Vicon recordings
/// (`shared/data/ball/pingpong-g1-vicon`, thrown balls with little spin, the
/// set-up closest to a HITTER deployment), rounded to 4 digits. They agree with
/// that lab's own identification (k ≈ 0.099, Cv ≈ 0.90) and lie inside the range
/// other labs report (k 0.10–0.14 1/m, Cv 0.86–0.92, Ch 0.68–0.96). Fits on the
/// spinning data sets give a larger `drag_k` (0.14–0.15) because Magnus
/// acceleration leaks into the drag rows; the README compares them. `racket_restitution` 0.85 is the G1 lab's identified value
/// used by HITTER. `radius` is the ITTF 40 mm ball.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallParams {
    /// Quadratic drag coefficient `k` in 1/m (`k = rho C_d A / (2 m)`).
    pub drag_k: f64,
    /// Horizontal (tangential) coefficient of restitution at the table, `Ch`.
    pub restitution_h: f64,
    /// Vertical (normal) coefficient of restitution at the table, `Cv`.
    pub restitution_v: f64,
    /// Gravitational acceleration magnitude in m/s² (acts along -z).
    pub gravity: f64,
    /// Ball radius in m; the ball centre meets the table at `z = radius`.
    pub radius: f64,
    /// Normal coefficient of restitution of the racket, `C_r` (used by the planner).
    pub racket_restitution: f64,
    /// Spin model: Magnus coefficient `k_m` of `a_M = k_m (ω × v)`, 1/rad.
    pub magnus_k: f64,
    /// Spin model: exponential spin decay rate in flight, `ω' = -spin_decay ω`, 1/s.
    pub spin_decay: f64,
    /// Spin model: Coulomb friction coefficient `μ` between ball and table.
    pub table_friction: f64,
    /// Spin model: the ball's moment of inertia over `m r²` (2/3 for a thin
    /// shell, which a table tennis ball is to within a few percent).
    pub spin_inertia_ratio: f64,
    /// Spin model: the prior of the spin component along the flight, which
    /// the flight cannot show (`ω × v` has no such part) but the bounce
    /// feels: `ω∥ = spin_parallel_gain · ω_z`, with `ω_z` the vertical
    /// component of the spin seen in flight (sidespin), before the first
    /// bounce. A property of a set-up (a launcher, a player's strokes), not of
    /// the ball: 0 (none) by default; `hitter ball fit --model spin` fits it
    /// from the bounces of recordings (SpinDOE's launcher: −0.6, TT3D's human
    /// play: 0.0) and then, by the prediction loss, within ±0.4 of that
    /// (SpinDOE: −0.5; docs/ball_model.md, identification).
    pub spin_parallel_gain: f64,
    /// How far a prediction trusts the curvature seen in flight: the spin
    /// across the flight (spin model) or the unexplained acceleration
    /// (no-spin model, with `residual_accel_gain`) is carried scaled by
    /// `max(0, 1 − c σ² / |x|²)`, `σ` the estimate's own 1σ per component.
    /// 0 carries it whole. Default 2 (the estimate's signal-to-noise: on
    /// human play the noisy spin of the first frames after a hit cost the
    /// 0.4–0.5 s predictions 1–2 cm); a property of a set-up (how much spin
    /// its balls carry against the mocap noise), which `hitter ball fit
    /// --objective prediction` fits.
    pub spin_shrinkage: f64,
}

impl Default for BallParams {
    fn default() -> Self {
        Self {
            drag_k: 0.1086,
            restitution_h: 0.8239,
            restitution_v: 0.8995,
            gravity: 9.81,
            radius: 0.02,
            racket_restitution: 0.85,
            magnus_k: SPIN_DEFAULTS[0],
            spin_decay: SPIN_DEFAULTS[1],
            table_friction: SPIN_DEFAULTS[2],
            spin_inertia_ratio: 2.0 / 3.0,
            spin_parallel_gain: 0.0,
            spin_shrinkage: 2.0,
        }
    }
}

impl BallParams {
    /// The parameters HITTER's paper reports for its set-up: `k` = 0.0988 1/m,
    /// `Ch` = 0.7646, `Cv` = 0.8975 (the other keys are the defaults). The
    /// plain method of `hitter ball eval --hitter-baseline` predicts with them.
    pub fn hitter_paper() -> Self {
        Self {
            drag_k: 0.0988,
            restitution_h: 0.7646,
            restitution_v: 0.8975,
            ..Self::default()
        }
    }
}

/// Defaults of `magnus_k`, `spin_decay`, `table_friction`: what
/// `hitter ball fit --model spin` identifies on SpinDOE's launcher shots with
/// measured spin (`shared/data/ball/cogsys-spindoe`), rounded; the decay is
/// not identifiable from one label per trajectory and stays 0.
const SPIN_DEFAULTS: [f64; 3] = [1.9e-3, 0.0, 0.24];

fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), ParamsError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(ParamsError::Invalid {
            name,
            value,
            reason,
        })
    }
}

impl BallParams {
    /// Checks every field is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), ParamsError> {
        check(
            "drag_k",
            self.drag_k,
            (0.0..=2.0).contains(&self.drag_k),
            "must be in [0, 2] 1/m",
        )?;
        let h = self.restitution_h;
        check(
            "restitution_h",
            h,
            (0.0..=1.5).contains(&h),
            "must be in [0, 1.5]",
        )?;
        let v = self.restitution_v;
        check(
            "restitution_v",
            v,
            (0.0..=1.0).contains(&v),
            "must be in [0, 1]",
        )?;
        let g = self.gravity;
        check(
            "gravity",
            g,
            g > 0.0 && g < 100.0,
            "must be in (0, 100) m/s^2",
        )?;
        let r = self.radius;
        check("radius", r, r > 0.0 && r < 0.5, "must be in (0, 0.5) m")?;
        let c = self.racket_restitution;
        check(
            "racket_restitution",
            c,
            (0.0..=1.0).contains(&c),
            "must be in [0, 1]",
        )?;
        let k = self.magnus_k;
        check(
            "magnus_k",
            k,
            (0.0..=0.05).contains(&k),
            "must be in [0, 0.05]",
        )?;
        let d = self.spin_decay;
        check(
            "spin_decay",
            d,
            (0.0..=10.0).contains(&d),
            "must be in [0, 10] 1/s",
        )?;
        let mu = self.table_friction;
        check(
            "table_friction",
            mu,
            (0.0..=2.0).contains(&mu),
            "must be in [0, 2]",
        )?;
        let a = self.spin_inertia_ratio;
        check(
            "spin_inertia_ratio",
            a,
            a > 0.0 && a <= 1.0,
            "must be in (0, 1]",
        )?;
        let g = self.spin_parallel_gain;
        check(
            "spin_parallel_gain",
            g,
            (-5.0..=5.0).contains(&g),
            "must be in [-5, 5]",
        )?;
        let c = self.spin_shrinkage;
        check(
            "spin_shrinkage",
            c,
            (0.0..=50.0).contains(&c),
            "must be in [0, 50]",
        )
    }

    /// Parses and validates the TOML form. `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ParamsError> {
        let params: Self = toml::from_str(text).map_err(|e| ParamsError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        params.validate()?;
        Ok(params)
    }

    /// Reads and validates a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The TOML form (all keys written).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("BallParams always serialises")
    }

    /// Gravity as a vector in the table frame.
    #[inline]
    pub fn gravity_vector(&self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(0.0, 0.0, -self.gravity)
    }
}

/// Table geometry in the table frame (origin at the centre of the top surface).
///
/// Defaults are the ITTF regulation table: 2.74 m × 1.525 m, top 0.76 m above
/// the floor, net 0.1525 m high overhanging each side line by 0.1525 m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Table {
    /// Length along x, m.
    pub length: f64,
    /// Width along y, m.
    pub width: f64,
    /// Height of the top surface above the floor, m.
    pub height: f64,
    /// Height of the net top above the table surface, m.
    pub net_height: f64,
    /// How far the net extends beyond each side line, m.
    pub net_overhang: f64,
    /// Whether a net stands on the table (a launcher set-up may have none:
    /// SpinDOE's recordings cross the net line below its top).
    pub has_net: bool,
}

impl Default for Table {
    fn default() -> Self {
        Self {
            length: 2.74,
            width: 1.525,
            height: 0.76,
            net_height: 0.1525,
            net_overhang: 0.1525,
            has_net: true,
        }
    }
}

impl Table {
    /// True when (x, y) lies over the table top (edges included).
    #[inline]
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        x.abs() <= 0.5 * self.length && y.abs() <= 0.5 * self.width
    }

    /// The regulation table with its net taken down.
    pub fn without_net() -> Self {
        Self {
            has_net: false,
            ..Self::default()
        }
    }

    /// The floor height in the table frame.
    #[inline]
    pub fn floor_z(&self) -> f64 {
        -self.height
    }

    /// Checks the geometry is finite and positive.
    pub fn validate(&self) -> Result<(), ParamsError> {
        // Physical ranges, generous around the ITTF table (2.74 x 1.525 m,
        // 0.76 m high, net 0.1525 m): 1e-300 lengths and 1e300 heights passed.
        for (name, value, low, high, reason) in [
            ("length", self.length, 0.5, 10.0, "must be in (0.5, 10] m"),
            ("width", self.width, 0.3, 5.0, "must be in (0.3, 5] m"),
            ("height", self.height, 0.1, 3.0, "must be in (0.1, 3] m"),
            (
                "net_height",
                self.net_height,
                0.0,
                1.0,
                "must be in (0, 1] m",
            ),
        ] {
            check(name, value, value > low && value <= high, reason)?;
        }
        check(
            "net_overhang",
            self.net_overhang,
            (0.0..=1.0).contains(&self.net_overhang),
            "must be in [0, 1] m",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip() {
        let p = BallParams {
            drag_k: 0.123,
            ..Default::default()
        };
        let back = BallParams::from_toml_str(&p.to_toml_string(), "test").unwrap();
        assert_eq!(p, back);
    }

    #[test]
    fn missing_keys_take_defaults() {
        let p = BallParams::from_toml_str("drag_k = 0.2\n", "test").unwrap();
        assert_eq!(p.drag_k, 0.2);
        assert_eq!(p.restitution_v, BallParams::default().restitution_v);
    }

    #[test]
    fn unknown_key_is_an_error() {
        let err = BallParams::from_toml_str("drag_k = 0.2\nspin = 3\n", "p.toml").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("p.toml") && msg.contains("spin"), "{msg}");
    }

    #[test]
    fn out_of_range_is_an_error() {
        let err = BallParams::from_toml_str("restitution_v = 1.7\n", "p.toml").unwrap_err();
        assert!(matches!(
            err,
            ParamsError::Invalid {
                name: "restitution_v",
                ..
            }
        ));
        assert!(BallParams::from_toml_str("gravity = nan\n", "p.toml").is_err());
    }
}
