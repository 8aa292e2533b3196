//! Policy metadata (the ONNX file's `metadata_props`, a TOML sidecar, or the
//! two merged) and its validation against the robot model.
//!
//! Exporters spell the same facts differently: BeyondMimic writes
//! `joint_names`, `joint_stiffness`, `joint_damping` as comma-separated
//! strings; holosoma writes `dof_names`, `kp`, `kd` as JSON lists and leaves
//! the default pose and action scale to its Python config. Both spellings
//! are read; a sidecar fills in (or overrides) what the file lacks, and may
//! add the observation layout ([`crate::layout`]), a gait-phase period and
//! an action clip.

use crate::layout::TermSpec;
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
    /// The observation layout (term, scale, clip in order), when given.
    pub observation: Option<Vec<TermSpec>>,
    /// Period of the gait-phase clock, s (locomotion policies).
    pub gait_period: Option<f64>,
    /// Raw actions are clipped to ±this before use (and before they are fed back).
    pub action_clip: Option<f64>,
    /// Where the policy comes from and under which licence (a sidecar's `provenance`).
    pub provenance: Option<String>,
    /// Where the metadata came from (for messages).
    pub source: String,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum ListOrCsv<T> {
    List(Vec<T>),
    Csv(String),
    /// One value for every joint (`action_scale = 0.25`); after `Csv`, so a
    /// string is always read as a list.
    One(T),
}

/// A sidecar list: an array, a comma-separated string or one value.
fn list<'de, D, T>(d: D) -> Result<Option<Vec<T>>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: std::str::FromStr + Deserialize<'de>,
{
    Ok(Some(match ListOrCsv::<T>::deserialize(d)? {
        ListOrCsv::List(v) => v,
        ListOrCsv::One(v) => vec![v],
        ListOrCsv::Csv(s) => split_list(&s).map_err(serde::de::Error::custom)?,
    }))
}

/// A list written as `a, b, c` or as a JSON list `["a", "b"]` / `[1.5, 2]`.
fn split_list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>, String> {
    let s = s.trim();
    let body = match s.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
        Some(inner) => inner,
        None => s,
    };
    body.split(',')
        .map(|x| x.trim().trim_matches('"').trim())
        .filter(|x| !x.is_empty())
        .map(|x| x.parse().map_err(|_| format!("cannot parse {x:?}")))
        .collect()
}

/// [`split_list`] of metadata key `key` from `source`.
fn parse_list<T: std::str::FromStr>(
    s: &str,
    key: &str,
    source: &str,
) -> Result<Vec<T>, PolicyError> {
    split_list(s).map_err(|e| PolicyError::Metadata {
        origin: source.to_string(),
        message: format!("`{key}`: {e}"),
    })
}

fn scale_scalar(v: Vec<f64>, n: usize) -> Vec<f64> {
    // Some exporters write one action scale for every joint.
    if v.len() == 1 {
        vec![v[0]; n]
    } else {
        v
    }
}

/// Metadata gathered so far: from the file, then overridden by a sidecar
/// (which is this struct in TOML: every key optional, lists as arrays,
/// comma-separated strings or one value).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Partial {
    /// Free text: where the policy comes from and under which licence.
    #[serde(default)]
    provenance: Option<String>,
    #[serde(default, deserialize_with = "list")]
    joint_names: Option<Vec<String>>,
    #[serde(default, deserialize_with = "list")]
    joint_stiffness: Option<Vec<f64>>,
    #[serde(default, deserialize_with = "list")]
    joint_damping: Option<Vec<f64>>,
    #[serde(default, deserialize_with = "list")]
    default_joint_pos: Option<Vec<f64>>,
    #[serde(default, deserialize_with = "list")]
    action_scale: Option<Vec<f64>>,
    #[serde(default, deserialize_with = "list")]
    observation_names: Option<Vec<String>>,
    #[serde(default)]
    observation: Option<Vec<TermSpec>>,
    #[serde(default)]
    gait_period: Option<f64>,
    #[serde(default)]
    action_clip: Option<f64>,
}

impl Partial {
    /// From ONNX `metadata_props`, either spelling.
    fn from_props(props: &[(String, String)], source: &str) -> Result<Self, PolicyError> {
        let get = |keys: &[&str]| {
            props
                .iter()
                .find(|(k, _)| keys.contains(&k.as_str()))
                .map(|(_, v)| v.as_str())
        };
        let list_f64 = |keys: &[&str]| {
            get(keys)
                .map(|v| parse_list::<f64>(v, keys[0], source))
                .transpose()
        };
        Ok(Self {
            joint_names: get(&["joint_names", "dof_names"])
                .map(|v| parse_list(v, "joint_names", source))
                .transpose()?,
            joint_stiffness: list_f64(&["joint_stiffness", "kp"])?,
            joint_damping: list_f64(&["joint_damping", "kd"])?,
            default_joint_pos: list_f64(&["default_joint_pos"])?,
            action_scale: list_f64(&["action_scale"])?,
            observation_names: get(&["observation_names"])
                .map(|v| parse_list(v, "observation_names", source))
                .transpose()?,
            ..Self::default()
        })
    }

    /// Parses a sidecar's text.
    fn from_toml(text: &str, source: &str) -> Result<Self, PolicyError> {
        toml::from_str(text).map_err(|e| PolicyError::Metadata {
            origin: source.to_string(),
            message: e.to_string(),
        })
    }

    /// `over`'s keys replace ours.
    fn overlay(self, over: Partial) -> Partial {
        Partial {
            provenance: over.provenance.or(self.provenance),
            joint_names: over.joint_names.or(self.joint_names),
            joint_stiffness: over.joint_stiffness.or(self.joint_stiffness),
            joint_damping: over.joint_damping.or(self.joint_damping),
            default_joint_pos: over.default_joint_pos.or(self.default_joint_pos),
            action_scale: over.action_scale.or(self.action_scale),
            observation_names: over.observation_names.or(self.observation_names),
            observation: over.observation.or(self.observation),
            gait_period: over.gait_period.or(self.gait_period),
            action_clip: over.action_clip.or(self.action_clip),
        }
    }

    /// Every required key present, or an error naming the first missing one.
    fn finish(self, source: &str) -> Result<PolicyMetadata, PolicyError> {
        fn need<T>(v: Option<T>, key: &str, source: &str) -> Result<T, PolicyError> {
            v.ok_or_else(|| PolicyError::Metadata {
                origin: source.to_string(),
                message: format!("missing `{key}` (add BeyondMimic-style metadata_props to the ONNX file, or pass a TOML sidecar with --metadata)"),
            })
        }
        let joint_names = need(self.joint_names, "joint_names", source)?;
        let n = joint_names.len();
        Ok(PolicyMetadata {
            joint_stiffness: need(self.joint_stiffness, "joint_stiffness", source)?,
            joint_damping: need(self.joint_damping, "joint_damping", source)?,
            default_joint_pos: need(self.default_joint_pos, "default_joint_pos", source)?,
            action_scale: scale_scalar(need(self.action_scale, "action_scale", source)?, n),
            observation_names: self.observation_names,
            observation: self.observation,
            gait_period: self.gait_period,
            action_clip: self.action_clip,
            provenance: self.provenance,
            joint_names,
            source: source.to_string(),
        })
    }
}

impl PolicyMetadata {
    /// From ONNX `metadata_props` alone (either spelling, see the module docs).
    pub fn from_props(props: &[(String, String)], source: &str) -> Result<Self, PolicyError> {
        Partial::from_props(props, source)?.finish(source)
    }

    /// From a TOML sidecar file alone.
    pub fn from_toml_file(path: &Path) -> Result<Self, PolicyError> {
        let source = path.display().to_string();
        let text = read_sidecar(path)?;
        Partial::from_toml(&text, &source)?.finish(&source)
    }

    /// The file's `metadata_props` with a sidecar's keys over them (the
    /// sidecar's text and its name for messages). Without a sidecar, the
    /// file's alone.
    pub fn resolve(
        props: &[(String, String)],
        sidecar: Option<(&str, &str)>,
        source: &str,
    ) -> Result<Self, PolicyError> {
        let file = Partial::from_props(props, source)?;
        match sidecar {
            None => file.finish(source),
            Some((text, name)) => {
                let merged = file.overlay(Partial::from_toml(text, name)?);
                merged.finish(&format!("{source} with {name}"))
            }
        }
    }
}

/// A sidecar's text.
pub fn read_sidecar(path: &Path) -> Result<String, PolicyError> {
    std::fs::read_to_string(path).map_err(|e| PolicyError::Io {
        path: path.display().to_string(),
        source: e,
    })
}

/// A policy's stiffness above this many times the joint's effort limit
/// (N·m/rad per N·m) is taken for a unit or ordering mistake. The model
/// striking controller, which policies are distilled from, runs the right
/// shoulder at 440 N·m/rad on a 25 N·m joint (17.6x); BeyondMimic's gains
/// are below 1x. (The limits a real robot may take are the safety layer's.)
pub const MAX_STIFFNESS_PER_EFFORT: f64 = 20.0;

impl PolicyMetadata {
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
        if let Some(p) = self.gait_period.filter(|p| !(p.is_finite() && *p > 0.0)) {
            return bad(format!("`gait_period` {p} s is not a positive duration"));
        }
        if let Some(c) = self.action_clip.filter(|c| !(c.is_finite() && *c > 0.0)) {
            return bad(format!("`action_clip` {c} is not positive"));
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
            if !(kp.is_finite() && kp >= 0.0 && kp <= MAX_STIFFNESS_PER_EFFORT * spec.effort) {
                return bad(format!(
                    "`{name}`: stiffness {kp} N·m/rad is not in [0, {}]",
                    MAX_STIFFNESS_PER_EFFORT * spec.effort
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
