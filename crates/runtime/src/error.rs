//! The runtime's errors.

use std::path::PathBuf;

/// Why a process role, the supervisor or the replay failed.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Transport(#[from] mocap_io::TransportError),
    #[error(transparent)]
    Log(#[from] mocap_io::LogError),
    #[error(transparent)]
    Planner(#[from] planner::PlannerError),
    #[error(transparent)]
    Config(#[from] planner::ConfigError),
    #[error(transparent)]
    Node(#[from] nodes::NodeError),
    #[error(transparent)]
    Control(#[from] policy_runtime::ControlError),
    #[error(transparent)]
    Data(#[from] ball_data::DataError),
    #[error(transparent)]
    Predictor(#[from] ball_model::PredictorError),
    #[error(transparent)]
    Estimator(#[from] ball_model::EstimatorError),
    #[error(transparent)]
    Predict(#[from] ball_model::PredictError),
    /// A file could not be read, written or created.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A setting out of its range.
    #[error("{0}")]
    Settings(String),
    /// A peer process did not do its part (did not connect, did not answer,
    /// failed) or a signal stopped the wait.
    #[error("{0}")]
    Peer(String),
    /// The input does not hold what the command needs.
    #[error("{0}")]
    Input(String),
}

impl RuntimeError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| RuntimeError::Io { path, source }
    }
}

/// The runtime's results.
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;
