//! # policy_runtime
//!
//! Turns a trained whole-body policy into joint commands: HITTER's observation
//! vector ([`obs`]), policies as Isaac Lab / rsl_rl export them to ONNX
//! ([`onnx`], parsed with prost), allocation-free f32 MLP inference laid out
//! for the CPU ([`mlp`]), actions to joint targets and PD ([`control`]), and a
//! [`control::Controller`] interface shared by the MLP policy, a damping safe
//! stop and the model-based striking controller.
//!
//! Joint order: the robot side is the Unitree SDK motor order
//! ([`g1_model::JOINTS`]); a policy's own order comes from its metadata
//! (`joint_names`) and is remapped at the boundary.

pub mod commands;
pub mod control;
pub mod layout;
pub mod locomotion;
pub mod metadata;
pub mod mlp;
pub mod obs;
pub mod obs_csv;
pub mod onnx;
pub mod onnx_proto;

pub use control::{
    pd_torque, ActionMap, ControlError, Controller, Damping, JointCommand, MlpPolicy, PolicyRunner,
};
pub use layout::{ObsLayout, TermKind, TermSpec};
pub use locomotion::{GaitPhase, LocomotionPolicy};
pub use metadata::PolicyMetadata;
pub use mlp::{Kernel, Mlp, WeightPrecision};
pub use obs::{
    CriticExtras, ObsConfig, ObsInputs, ObservationBuilder, RobotState, TaskCommand, ACTOR_DIM,
};
pub use onnx::PolicyGraph;

use g1_model::JointOrder;
use std::path::Path;

/// Imports an ONNX graph; `source` names it in errors.
fn import_named(bytes: &[u8], source: &str) -> Result<PolicyGraph, PolicyError> {
    onnx::import(bytes).map_err(|e| match e {
        PolicyError::Model(m) => PolicyError::Model(format!("{source}: {m}")),
        other => other,
    })
}

/// Errors of the policy runtime.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("unsupported or malformed policy model: {0}")]
    Model(String),
    #[error("policy metadata ({origin}): {message}")]
    Metadata { origin: String, message: String },
    #[error("{what}: expected {expected} values, found {found}")]
    Shape {
        what: &'static str,
        expected: String,
        found: String,
    },
    #[error("non-finite value in the {0}")]
    NonFinite(&'static str),
    /// An input file's content (`origin`: file and line).
    #[error("{origin}: {message}")]
    Input { origin: String, message: String },
}

/// A loaded, validated policy: graph, metadata, joint remap and compiled MLP.
#[derive(Debug, Clone)]
pub struct Policy {
    graph: PolicyGraph,
    metadata: PolicyMetadata,
    order: JointOrder,
    mlp: Mlp,
}

impl Policy {
    /// Loads an ONNX file. Metadata comes from the file's `metadata_props`
    /// with the keys of `sidecar` (TOML) over them, when given; it is
    /// validated against the G1.
    pub fn load(
        path: &Path,
        sidecar: Option<&Path>,
        precision: WeightPrecision,
    ) -> Result<Self, PolicyError> {
        let text = sidecar.map(metadata::read_sidecar).transpose()?;
        let name = sidecar.map(|p| p.display().to_string());
        let sidecar = text.as_deref().zip(name.as_deref());
        Self::load_with_sidecar_text(path, sidecar, precision)
    }

    /// As [`Policy::load`] with the sidecar's text and name given.
    pub fn load_with_sidecar_text(
        path: &Path,
        sidecar: Option<(&str, &str)>,
        precision: WeightPrecision,
    ) -> Result<Self, PolicyError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let source = path.display().to_string();
        let graph = import_named(&bytes, &source)?;
        let metadata = PolicyMetadata::resolve(&graph.metadata, sidecar, &source)?;
        Self::from_parts(graph, metadata, precision)
    }

    /// As [`Policy::load`] from bytes; `source` names them in messages.
    /// `metadata`, when given, replaces the file's.
    pub fn from_bytes(
        bytes: &[u8],
        metadata: Option<PolicyMetadata>,
        precision: WeightPrecision,
        source: &str,
    ) -> Result<Self, PolicyError> {
        let graph = import_named(bytes, source)?;
        let metadata = match metadata {
            Some(m) => m,
            None => PolicyMetadata::from_props(&graph.metadata, source)?,
        };
        Self::from_parts(graph, metadata, precision)
    }

    fn from_parts(
        graph: PolicyGraph,
        metadata: PolicyMetadata,
        precision: WeightPrecision,
    ) -> Result<Self, PolicyError> {
        let order = metadata.validate(graph.output_dim)?;
        let mlp = Mlp::new(&graph, precision, Kernel::detect())?;
        Ok(Self {
            graph,
            metadata,
            order,
            mlp,
        })
    }

    /// The observation layout the policy's metadata gives, if any.
    pub fn observation_layout(&self) -> Result<Option<layout::ObsLayout>, PolicyError> {
        self.metadata
            .observation
            .as_deref()
            .map(|specs| layout::ObsLayout::from_specs(specs, &self.metadata.source))
            .transpose()
    }

    pub fn graph(&self) -> &PolicyGraph {
        &self.graph
    }
    pub fn metadata(&self) -> &PolicyMetadata {
        &self.metadata
    }
    /// The policy's joint order: its joint `i` is `joint_order().sdk(i)`.
    pub fn joint_order(&self) -> &JointOrder {
        &self.order
    }
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }
    pub fn mlp_mut(&mut self) -> &mut Mlp {
        &mut self.mlp
    }
}
