//! Policy metadata (BeyondMimic-style `metadata_props` or a TOML sidecar) and
//! its validation against the robot model.

use crate::PolicyError;
use g1_model::{JointOrder, JointSpec, JOINTS, NUM_JOINTS};
use serde::Deserialize;
use std::path::Path;

/// What a policy says about itself, in the policy's own joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyMetadata {
    pub joint_names: Vec<String>,
    pub joint_stiffness: Vec<f64>,
    pub joint_damping: Vec<f64>,
    pub default_joint_pos: Vec<f64>,
    pub action_scale: Vec<f64>,
    /// Observation term names, when the exporter wrote them.
    pub observation_names: Option<Vec<String>>,
    /// Where the metadata came from (for messages).
    pub source: String,
}

/// The TOML sidecar: the same keys, as arrays (or comma-separated strings).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sidecar {
    joint_names: ListOrCsv<String>,
    joint_stiffness: ListOrCsv<f64>,
    joint_damping: ListOrCsv<f64>,
    default_joint_pos: ListOrCsv<f64>,
    action_scale: ListOrCsv<f64>,
    observation_names: Option<ListOrCsv<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum ListOrCsv<T> {
    List(Vec<T>),
    Csv(String),
}

impl<T: std::str::FromStr> ListOrCsv<T> {
    fn into_vec(self, key: &str, source: &str) -> Result<Vec<T>, PolicyError> {
        match self {
            ListOrCsv::List(v) => Ok(v),
            ListOrCsv::Csv(s) => parse_csv(&s, key, source),
        }
    }
}

fn parse_csv<T: std::str::FromStr>(
    s: &str,
    key: &str,
    source: &str,
) -> Result<Vec<T>, PolicyError> {
    s.split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            x.parse().map_err(|_| PolicyError::Metadata {
                origin: source.to_string(),
                message: format!("`{key}`: cannot parse {x:?}"),
            })
        })
        .collect()
}

fn scale_scalar(v: Vec<f64>, n: usize) -> Vec<f64> {
    // Some exporters write one action scale for every joint.
    if v.len() == 1 {
        vec![v[0]; n]
    } else {
        v
    }
}

impl PolicyMetadata {
    /// From ONNX `metadata_props` (comma-separated values).
    pub fn from_props(props: &[(String, String)], source: &str) -> Result<Self, PolicyError> {
        let get = |key: &str| {
            props
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        };
        let need = |key: &'static str| {
            get(key).ok_or_else(|| PolicyError::Metadata {
                origin: source.to_string(),
                message: format!("missing `{key}` (add BeyondMimic-style metadata_props to the ONNX file, or pass a TOML sidecar with --metadata)"),
            })
        };
        let names: Vec<String> = parse_csv(need("joint_names")?, "joint_names", source)?;
        let n = names.len();
        Ok(Self {
            joint_stiffness: parse_csv(need("joint_stiffness")?, "joint_stiffness", source)?,
            joint_damping: parse_csv(need("joint_damping")?, "joint_damping", source)?,
            default_joint_pos: parse_csv(need("default_joint_pos")?, "default_joint_pos", source)?,
            action_scale: scale_scalar(
                parse_csv(need("action_scale")?, "action_scale", source)?,
                n,
            ),
            observation_names: get("observation_names")
                .map(|s| parse_csv(s, "observation_names", source))
                .transpose()?,
            joint_names: names,
            source: source.to_string(),
        })
    }

    /// From a TOML sidecar file.
    pub fn from_toml_file(path: &Path) -> Result<Self, PolicyError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| PolicyError::Io {
            path: source.clone(),
            source: e,
        })?;
        let s: Sidecar = toml::from_str(&text).map_err(|e| PolicyError::Metadata {
            origin: source.clone(),
            message: e.to_string(),
        })?;
        let names = s.joint_names.into_vec("joint_names", &source)?;
        let n = names.len();
        Ok(Self {
            joint_stiffness: s.joint_stiffness.into_vec("joint_stiffness", &source)?,
            joint_damping: s.joint_damping.into_vec("joint_damping", &source)?,
            default_joint_pos: s.default_joint_pos.into_vec("default_joint_pos", &source)?,
            action_scale: scale_scalar(s.action_scale.into_vec("action_scale", &source)?, n),
            observation_names: s
                .observation_names
                .map(|o| o.into_vec("observation_names", &source))
                .transpose()?,
            joint_names: names,
            source,
        })
    }

    /// Checks the metadata against the G1 model and `action_dim`, and returns
    /// the policy's joint order (policy index → SDK joint).
    pub fn validate(&self, action_dim: usize) -> Result<JointOrder, PolicyError> {
        let bad = |message: String| {
            Err(PolicyError::Metadata {
                origin: self.source.clone(),
                message,
            })
        };
        let n = self.joint_names.len();
        if n != NUM_JOINTS {
            return bad(format!("{n} joint names, the G1 has {NUM_JOINTS}"));
        }
        if action_dim != n {
            return bad(format!(
                "the policy outputs {action_dim} actions for {n} joints"
            ));
        }
        for (key, len) in [
            ("joint_stiffness", self.joint_stiffness.len()),
            ("joint_damping", self.joint_damping.len()),
            ("default_joint_pos", self.default_joint_pos.len()),
            ("action_scale", self.action_scale.len()),
        ] {
            if len != n {
                return bad(format!("`{key}` has {len} values for {n} joints"));
            }
        }
        let order = match JointOrder::from_names(&self.joint_names) {
            Ok(order) => order,
            Err(e) => return bad(e.to_string()),
        };
        for (i, name) in self.joint_names.iter().enumerate() {
            let spec: &JointSpec = &JOINTS[order.sdk_index(i)];
            let (kp, kd, q0, s) = (
                self.joint_stiffness[i],
                self.joint_damping[i],
                self.default_joint_pos[i],
                self.action_scale[i],
            );
            if !(kp.is_finite() && kp >= 0.0 && kp <= 10.0 * spec.effort) {
                return bad(format!(
                    "`{name}`: stiffness {kp} N·m/rad is not in [0, {}]",
                    10.0 * spec.effort
                ));
            }
            if !(kd.is_finite() && kd >= 0.0 && kd <= spec.effort) {
                return bad(format!(
                    "`{name}`: damping {kd} N·m·s/rad is not in [0, {}]",
                    spec.effort
                ));
            }
            if !(q0.is_finite() && q0 >= spec.lower && q0 <= spec.upper) {
                return bad(format!(
                    "`{name}`: default position {q0} rad is outside [{}, {}]",
                    spec.lower, spec.upper
                ));
            }
            if !(s.is_finite() && s > 0.0 && s < 10.0) {
                return bad(format!("`{name}`: action scale {s} is not in (0, 10)"));
            }
        }
        Ok(order)
    }
}
