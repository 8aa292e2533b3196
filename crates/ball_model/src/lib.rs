//! # ball_model
//!
//! The hybrid ball flight model HITTER's planner stands on: quadratic drag and
//! gravity in flight, a restitution map at the table bounce, a robust state
//! estimator for raw mocap samples, a predictor with exact event location, and
//! identification of the model parameters from recordings.
//!
//! Frame and units: the table frame has its origin at the centre of the table's
//! top surface, x along the long side, z up, our robot at the x < 0 end; SI
//! units; time in seconds; positions are the ball centre.
//!
//! ```
//! use ball_model::{BallParams, BallState, Predictor, StopReason};
//!
//! let predictor = Predictor::with_params(BallParams::default()).unwrap();
//! let ball = BallState::new(0.0, [1.4, 0.1, 0.3], [-5.5, -0.2, 1.2]);
//! let hit = predictor.predict_to_plane(&ball, -1.37).unwrap();
//! assert_eq!(hit.stop, StopReason::ReachedPlane);
//! assert_eq!(hit.bounces.len(), 1);
//! println!("crosses x=-1.37 at t={:.3} s, y={:.3} z={:.3}", hit.state.t, hit.state.p.y, hit.state.p.z);
//! ```

pub mod crossval;
pub mod dynamics;
pub mod estimator;
pub mod evaluation;
mod fit;
pub mod identify;
pub mod identify_prediction;
pub mod identify_spin;
pub mod params;
pub mod predictor;
pub mod synthetic;
pub mod trajectory;

pub use dynamics::{
    acceleration, bounce_velocity, decayed_spin, magnus_acceleration, spin_bounce_velocity,
    BallModel, BallState, Integrator,
};
pub use estimator::{
    BallEstimate, EstimateQuality, EstimateSource, Estimator, EstimatorError, EstimatorSettings,
    EstimatorStats, SampleEvent, Update,
};
pub use params::{BallParams, ParamsError, Table};
pub use predictor::{
    Bounce, Bounces, PredictError, Prediction, Predictor, PredictorError, PredictorSettings,
    StopReason, MAX_BOUNCES,
};
pub use trajectory::{Sample, Trajectory};
