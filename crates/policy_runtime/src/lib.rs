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
pub mod metadata;
pub mod mlp;
pub mod obs;
pub mod obs_csv;
pub mod onnx;
pub mod onnx_proto;

pub use control::{
    pd_torque, ActionMap, ControlError, Controller, Damping, JointCommand, MlpPolicy,
};
pub use metadata::PolicyMetadata;
pub use mlp::{Kernel, Mlp, WeightPrecision};
pub use obs::{CriticExtras, ObsConfig, ObservationBuilder, RobotState, TaskCommand, ACTOR_DIM};
pub use onnx::PolicyGraph;

use g1_model::JointOrder;
use std::path::Path;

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
    /// Loads an ONNX file. Metadata comes from `sidecar` (TOML) when given,
    /// else from the file's `metadata_props`; both are validated against the G1.
    pub fn load(
        path: &Path,
        sidecar: Option<&Path>,
        precision: WeightPrecision,
    ) -> Result<Self, PolicyError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let metadata = sidecar.map(PolicyMetadata::from_toml_file).transpose()?;
        Self::from_bytes(&bytes, metadata, precision, &path.display().to_string())
    }

    /// As [`Policy::load`] from bytes; `source` names them in messages.
    pub fn from_bytes(
        bytes: &[u8],
        metadata: Option<PolicyMetadata>,
        precision: WeightPrecision,
        source: &str,
    ) -> Result<Self, PolicyError> {
        let graph = onnx::import(bytes).map_err(|e| match e {
            PolicyError::Model(m) => PolicyError::Model(format!("{source}: {m}")),
            other => other,
        })?;
        let metadata = match metadata {
            Some(m) => m,
            None => PolicyMetadata::from_props(&graph.metadata, source)?,
        };
        let order = metadata.validate(graph.output_dim)?;
        let mlp = Mlp::new(&graph, precision, Kernel::detect())?;
        Ok(Self {
            graph,
            metadata,
            order,
            mlp,
        })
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
