//! Planner bindings.

use crate::util::{matrix, parallel, row, thread_count};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use planner::{PlannerConfig, StrikeCommand, StrikePlanner, Swing};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A planned strike. Times are seconds from the planned state.
#[pyclass(name = "StrikeCommand", module = "hitter_rs")]
#[derive(Clone, Copy)]
pub struct PyStrikeCommand {
    inner: StrikeCommand,
}

fn arr<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    v.to_vec().into_pyarray(py)
}

#[pymethods]
impl PyStrikeCommand {
    #[getter]
    fn t_strike(&self) -> f64 {
        self.inner.t_strike
    }
    #[getter]
    fn racket_pos<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.racket_pos.as_slice())
    }
    #[getter]
    fn racket_vel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.racket_vel.as_slice())
    }
    #[getter]
    fn racket_normal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.racket_normal.as_slice())
    }
    #[getter]
    fn racket_quat_wxyz<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let q = self.inner.racket_quat.into_inner();
        arr(py, &[q.w, q.i, q.j, q.k])
    }
    #[getter]
    fn base_target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, &self.inner.base_target)
    }
    /// "forehand" or "backhand".
    #[getter]
    fn swing(&self) -> &'static str {
        self.inner.swing.as_str()
    }
    #[getter]
    fn v_in<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.v_in.as_slice())
    }
    #[getter]
    fn v_out<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.v_out.as_slice())
    }
    #[getter]
    fn landing<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr(py, self.inner.landing.as_slice())
    }
    #[getter]
    fn flight_time(&self) -> f64 {
        self.inner.flight_time
    }
    #[getter]
    fn constrained(&self) -> bool {
        self.inner.constrained
    }
    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "StrikeCommand(t_strike={:.4}, racket_pos={:?}, racket_vel={:?}, swing='{}')",
            c.t_strike,
            c.racket_pos.as_slice(),
            c.racket_vel.as_slice(),
            c.swing.as_str()
        )
    }
}

/// HITTER's strike planner (the Rust `planner::StrikePlanner`).
#[pyclass(name = "Planner", module = "hitter_rs")]
pub struct PyPlanner {
    inner: StrikePlanner,
}

fn state(v: &[f64]) -> PyResult<ball_model::BallState> {
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(
            "state must be 6 finite numbers x, y, z, vx, vy, vz",
        ));
    }
    Ok(ball_model::BallState::new(
        0.0,
        [v[0], v[1], v[2]],
        [v[3], v[4], v[5]],
    ))
}

#[pymethods]
impl PyPlanner {
    /// `config`: planner TOML text (the `hitter plan --config` format), or None for defaults.
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&str>) -> PyResult<Self> {
        let c = match config {
            Some(text) => PlannerConfig::from_toml_str(text, "<config>")
                .map_err(|e| PyValueError::new_err(e.to_string()))?,
            None => PlannerConfig::default(),
        };
        Ok(Self {
            inner: StrikePlanner::new(c).map_err(|e| PyValueError::new_err(e.to_string()))?,
        })
    }

    /// Plans one ball state `[x, y, z, vx, vy, vz]` at t = 0; None when no strike is possible.
    fn plan(&self, state_: Vec<f64>) -> PyResult<Option<PyStrikeCommand>> {
        Ok(self
            .inner
            .plan_state(&state(&state_)?)
            .ok()
            .map(|inner| PyStrikeCommand { inner }))
    }

    /// Why `plan(state)` gives None (None when it gives a command).
    fn why_not(&self, state_: Vec<f64>) -> PyResult<Option<String>> {
        Ok(self
            .inner
            .plan_state(&state(&state_)?)
            .err()
            .map(|e| e.to_string()))
    }

    /// Plans an `(N, 6)` array of states; returns a dict of arrays
    /// (`t_strike`, `racket_pos`, `racket_vel`, `racket_normal`,
    /// `racket_quat_wxyz`, `base_target`, `swing` (0 forehand, 1 backhand),
    /// `feasible`). Rows without a strike are zero and `feasible` False.
    #[pyo3(signature = (states, threads=None))]
    fn plan_batch<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let m = matrix(states, "states", 6)?;
        let view = m.view();
        let n = view.nrows();
        const W: usize = 19;
        let mut out = vec![0.0f64; n * W];
        let threads = thread_count(threads, n);
        let planner = &self.inner;
        py.detach(|| {
            parallel(n, W, threads, &mut out, |range, chunk| {
                for (k, i) in range.enumerate() {
                    let s = crate::ball::state_from(&row(&view, i));
                    let o = &mut chunk[k * W..(k + 1) * W];
                    if let Ok(c) = planner.plan_state(&s) {
                        let q = c.racket_quat.into_inner();
                        o[0] = c.t_strike;
                        o[1..4].copy_from_slice(c.racket_pos.as_slice());
                        o[4..7].copy_from_slice(c.racket_vel.as_slice());
                        o[7..10].copy_from_slice(c.racket_normal.as_slice());
                        o[10..14].copy_from_slice(&[q.w, q.i, q.j, q.k]);
                        o[14..16].copy_from_slice(&c.base_target);
                        o[16] = (c.swing == Swing::Backhand) as u8 as f64;
                        o[17] = 1.0;
                    }
                }
            })
        });
        let col =
            |a: usize, b: usize| Array2::from_shape_fn((n, b - a), |(i, j)| out[i * W + a + j]);
        let d = PyDict::new(py);
        d.set_item(
            "t_strike",
            (0..n)
                .map(|i| out[i * W])
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item("racket_pos", col(1, 4).into_pyarray(py))?;
        d.set_item("racket_vel", col(4, 7).into_pyarray(py))?;
        d.set_item("racket_normal", col(7, 10).into_pyarray(py))?;
        d.set_item("racket_quat_wxyz", col(10, 14).into_pyarray(py))?;
        d.set_item("base_target", col(14, 16).into_pyarray(py))?;
        d.set_item(
            "swing",
            (0..n)
                .map(|i| out[i * W + 16] as i8)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "feasible",
            (0..n)
                .map(|i| out[i * W + 17] == 1.0)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        Ok(d)
    }
}
