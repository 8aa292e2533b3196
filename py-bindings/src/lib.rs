//! `hitter_rs._hitter_rs`: the compiled part of the `hitter_rs` Python module.
//! The public API (docstrings, broadcasting helpers, type stubs) lives in
//! `python/hitter_rs/`. Batched calls release the GIL and split the work over
//! threads; float64 C-contiguous inputs are read in place, other layouts and
//! float32 are converted once.

mod ball;
mod plan;
mod policy;
mod train;
mod util;

use pyo3::prelude::*;

#[pymodule]
fn _hitter_rs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<ball::PyBallParams>()?;
    m.add_class::<ball::PyTable>()?;
    m.add_class::<ball::PyHitPrediction>()?;
    m.add_class::<ball::PyBallEstimate>()?;
    m.add_class::<ball::PyEstimator>()?;
    m.add_class::<ball::PyEstimatorBatch>()?;
    m.add_function(wrap_pyfunction!(ball::predict, m)?)?;
    m.add_function(wrap_pyfunction!(ball::predict_batch, m)?)?;
    m.add_function(wrap_pyfunction!(ball::fit_params, m)?)?;
    m.add_class::<plan::PyStrikeCommand>()?;
    m.add_class::<plan::PyPlanner>()?;
    m.add_function(wrap_pyfunction!(policy::observation_names, m)?)?;
    m.add_function(wrap_pyfunction!(policy::actor_observation_batch, m)?)?;
    m.add_function(wrap_pyfunction!(policy::critic_observation_batch, m)?)?;
    m.add_function(wrap_pyfunction!(policy::sample_commands, m)?)?;
    m.add_class::<train::PyStrikeEnvBatch>()?;
    m.add("ACTOR_DIM", policy_runtime::ACTOR_DIM)?;
    Ok(())
}
