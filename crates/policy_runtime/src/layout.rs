//! Observation layouts as data: named terms in order, each with its size,
//! scale and clip.
//!
//! A policy's observation is a concatenation of terms the runtime knows how
//! to compute ([`TermKind`]); which ones, in which order, scaled and clipped
//! how, is the policy's business and comes from its metadata or a TOML
//! sidecar (`[[observation]]` tables, see [`TermSpec`]). HITTER's 104-float
//! actor observation ([`ObsLayout::hitter_actor`]) and holosoma's 100-float
//! locomotion observation (`policies/holosoma_ppo_g1_29dof.toml`) are two
//! instances.

use crate::obs::{ObsConfig, Term};
use crate::PolicyError;
use g1_model::NUM_JOINTS;
use serde::{Deserialize, Serialize};

/// A quantity the runtime can put in an observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TermKind {
    /// Pelvis angular velocity, pelvis frame (3).
    BaseAngVel,
    /// Gravity direction (0, 0, −1) in the pelvis frame (3).
    ProjectedGravity,
    /// Pelvis forward axis, world xy (2).
    BaseForwardXy,
    /// Base target minus base position, world xy (2).
    BaseTargetDeltaXy,
    /// Racket target relative to the base, world axes (3).
    RacketTargetPos,
    /// Racket target velocity (3).
    RacketTargetVel,
    /// Time to strike, s (1).
    TimeToStrike,
    /// Joint positions minus the default pose, policy order (29).
    JointPosRel,
    /// Joint positions, policy order (29).
    JointPos,
    /// Joint velocities, policy order (29).
    JointVel,
    /// The previous raw action, policy order (29).
    Actions,
    /// (vx, vy) velocity command, pelvis frame (2).
    CommandLinVel,
    /// Yaw-rate command (1).
    CommandAngVel,
    /// sin of the two feet's gait phases (2).
    SinPhase,
    /// cos of the two feet's gait phases (2).
    CosPhase,
}

/// Every name a layout may use, with the quantity it means. `dof_pos` /
/// `dof_vel` are holosoma's (Isaac Gym's) names for HITTER's `joint_pos` /
/// `joint_vel` (positions relative to the default pose).
const NAMES: [(&str, TermKind); 17] = [
    ("base_ang_vel", TermKind::BaseAngVel),
    ("projected_gravity", TermKind::ProjectedGravity),
    ("base_forward_xy", TermKind::BaseForwardXy),
    ("base_target_delta_xy", TermKind::BaseTargetDeltaXy),
    ("racket_target_pos", TermKind::RacketTargetPos),
    ("racket_target_vel", TermKind::RacketTargetVel),
    ("time_to_strike", TermKind::TimeToStrike),
    ("joint_pos", TermKind::JointPosRel),
    ("dof_pos", TermKind::JointPosRel),
    ("joint_pos_abs", TermKind::JointPos),
    ("joint_vel", TermKind::JointVel),
    ("dof_vel", TermKind::JointVel),
    ("actions", TermKind::Actions),
    ("command_lin_vel", TermKind::CommandLinVel),
    ("command_ang_vel", TermKind::CommandAngVel),
    ("sin_phase", TermKind::SinPhase),
    ("cos_phase", TermKind::CosPhase),
];

impl TermKind {
    /// The quantity a layout name means.
    pub fn from_name(name: &str) -> Option<Self> {
        NAMES.iter().find(|(n, _)| *n == name).map(|(_, k)| *k)
    }

    /// Number of floats.
    pub fn size(self) -> usize {
        match self {
            TermKind::TimeToStrike | TermKind::CommandAngVel => 1,
            TermKind::BaseForwardXy
            | TermKind::BaseTargetDeltaXy
            | TermKind::CommandLinVel
            | TermKind::SinPhase
            | TermKind::CosPhase => 2,
            TermKind::BaseAngVel
            | TermKind::ProjectedGravity
            | TermKind::RacketTargetPos
            | TermKind::RacketTargetVel => 3,
            TermKind::JointPosRel | TermKind::JointPos | TermKind::JointVel | TermKind::Actions => {
                NUM_JOINTS
            }
        }
    }

    /// Whether the term needs the planner's task (racket, base target, time).
    pub fn needs_task(self) -> bool {
        matches!(
            self,
            TermKind::BaseTargetDeltaXy
                | TermKind::RacketTargetPos
                | TermKind::RacketTargetVel
                | TermKind::TimeToStrike
        )
    }
}

/// One term as a sidecar writes it:
/// `[[observation]]` / `name = "dof_vel"` / `scale = 0.05` / `clip = 100.0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermSpec {
    pub name: String,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub clip: Option<f64>,
    /// Checked against the term's size when given.
    #[serde(default)]
    pub size: Option<usize>,
}

fn one() -> f64 {
    1.0
}

/// One term of a layout.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutTerm {
    pub name: String,
    pub kind: TermKind,
    pub term: Term,
}

/// An observation layout: terms in order.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsLayout {
    terms: Vec<LayoutTerm>,
    dim: usize,
}

impl ObsLayout {
    /// A layout from its terms' specifications (`origin` names them in errors).
    pub fn from_specs(specs: &[TermSpec], origin: &str) -> Result<Self, PolicyError> {
        let bad = |message: String| PolicyError::Metadata {
            origin: origin.to_string(),
            message,
        };
        let mut terms = Vec::with_capacity(specs.len());
        for s in specs {
            let kind = TermKind::from_name(&s.name).ok_or_else(|| {
                let known: Vec<&str> = NAMES.iter().map(|(n, _)| *n).collect();
                bad(format!(
                    "observation term `{}` is not one the runtime computes; known: {}",
                    s.name,
                    known.join(", ")
                ))
            })?;
            if let Some(size) = s.size.filter(|&n| n != kind.size()) {
                return Err(bad(format!(
                    "observation term `{}` has {} floats, not {size}",
                    s.name,
                    kind.size()
                )));
            }
            if !(s.scale.is_finite()) || s.clip.is_some_and(|c| !(c.is_finite() && c > 0.0)) {
                return Err(bad(format!(
                    "observation term `{}`: scale {} / clip {:?} must be finite (clip positive)",
                    s.name, s.scale, s.clip
                )));
            }
            terms.push(LayoutTerm {
                name: s.name.clone(),
                kind,
                term: Term {
                    scale: s.scale,
                    clip: s.clip,
                },
            });
        }
        if terms.is_empty() {
            return Err(bad("the observation layout has no terms".into()));
        }
        Ok(Self::new(terms))
    }

    fn new(terms: Vec<LayoutTerm>) -> Self {
        let dim = terms.iter().map(|t| t.kind.size()).sum();
        Self { terms, dim }
    }

    /// HITTER's actor observation (Table I, 104 floats) with `config`'s scales.
    pub fn hitter_actor(config: &ObsConfig) -> Self {
        let c = config;
        let joint_pos = if c.joint_pos_relative {
            TermKind::JointPosRel
        } else {
            TermKind::JointPos
        };
        let terms = [
            ("base_ang_vel", TermKind::BaseAngVel, c.base_ang_vel),
            (
                "projected_gravity",
                TermKind::ProjectedGravity,
                c.projected_gravity,
            ),
            (
                "base_forward_xy",
                TermKind::BaseForwardXy,
                c.base_forward_xy,
            ),
            (
                "base_target_delta_xy",
                TermKind::BaseTargetDeltaXy,
                c.base_target_delta_xy,
            ),
            (
                "racket_target_pos",
                TermKind::RacketTargetPos,
                c.racket_target_pos,
            ),
            (
                "racket_target_vel",
                TermKind::RacketTargetVel,
                c.racket_target_vel,
            ),
            ("time_to_strike", TermKind::TimeToStrike, c.time_to_strike),
            ("joint_pos", joint_pos, c.joint_pos),
            ("joint_vel", TermKind::JointVel, c.joint_vel),
            ("actions", TermKind::Actions, c.actions),
        ];
        Self::new(
            terms
                .into_iter()
                .map(|(name, kind, term)| LayoutTerm {
                    name: name.to_string(),
                    kind,
                    term,
                })
                .collect(),
        )
    }

    /// The terms in order.
    pub fn terms(&self) -> &[LayoutTerm] {
        &self.terms
    }

    /// Number of floats.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The term names in order.
    pub fn names(&self) -> Vec<&str> {
        self.terms.iter().map(|t| t.name.as_str()).collect()
    }

    /// Whether any term needs the planner's task.
    pub fn needs_task(&self) -> bool {
        self.terms.iter().any(|t| t.kind.needs_task())
    }

    /// Whether the layout has a gait-phase term.
    pub fn has_phase(&self) -> bool {
        self.terms
            .iter()
            .any(|t| matches!(t.kind, TermKind::SinPhase | TermKind::CosPhase))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hitter_actor_is_104_floats_in_table_i_order() {
        let l = ObsLayout::hitter_actor(&ObsConfig::default());
        assert_eq!(l.dim(), 104);
        assert_eq!(l.names()[0], "base_ang_vel");
        assert_eq!(l.names()[9], "actions");
    }

    #[test]
    fn unknown_terms_and_wrong_sizes_are_refused() {
        let spec = |name: &str, size| TermSpec {
            name: name.into(),
            scale: 1.0,
            clip: None,
            size,
        };
        let e = ObsLayout::from_specs(&[spec("base_lin_acc", None)], "t").unwrap_err();
        assert!(e.to_string().contains("base_lin_acc"), "{e}");
        let e = ObsLayout::from_specs(&[spec("dof_pos", Some(12))], "t").unwrap_err();
        assert!(e.to_string().contains("29 floats, not 12"), "{e}");
        assert!(ObsLayout::from_specs(&[], "t").is_err());
        let l = ObsLayout::from_specs(&[spec("dof_pos", Some(29)), spec("sin_phase", None)], "t")
            .unwrap();
        assert_eq!(l.dim(), 31);
        assert!(l.has_phase() && !l.needs_task());
    }
}
