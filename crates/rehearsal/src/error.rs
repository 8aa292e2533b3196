//! The rehearsal's errors.

/// Why a session could not be played.
#[derive(Debug, thiserror::Error)]
pub enum RehearsalError {
    #[error(transparent)]
    Sim(#[from] g1_sim::SimError),
    #[error(transparent)]
    Aim(#[from] g1_sim::game::AimError),
    #[error(transparent)]
    Log(#[from] mocap_io::LogError),
    #[error(transparent)]
    Transport(#[from] mocap_io::TransportError),
    #[error(transparent)]
    Planner(#[from] planner::PlannerError),
    #[error(transparent)]
    Node(#[from] nodes::NodeError),
    #[error(transparent)]
    Control(#[from] policy_runtime::ControlError),
    #[error(transparent)]
    Policy(#[from] policy_runtime::PolicyError),
    #[error(transparent)]
    Predictor(#[from] ball_model::PredictorError),
    #[error(transparent)]
    Predict(#[from] ball_model::PredictError),
    #[error(transparent)]
    Runtime(#[from] runtime::RuntimeError),
    /// The session's log file could not be created.
    #[error("cannot create the log {path}: {source}")]
    CreateLog {
        path: std::path::PathBuf,
        #[source]
        source: mocap_io::LogError,
    },
    /// A setting out of its range.
    #[error("{0}")]
    Settings(String),
    /// [`crate::Session::advance_ball`] called again on a ball that is over.
    #[error("ball {0} is over; serve the next one")]
    BallOver(usize),
    /// A peer process did not answer or a signal stopped the wait.
    #[error("{0}")]
    Peer(String),
}

pub type Result<T, E = RehearsalError> = std::result::Result<T, E>;
