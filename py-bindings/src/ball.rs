//! Ball model bindings.

use crate::util::{matrix, parallel, row, thread_count, vector};
use ball_model::identify_prediction::{fit_recordings, Objective};
use ball_model::{
    BallEstimate, BallModel, BallParams, BallState, EstimateSource, Estimator, EstimatorSettings,
    Integrator, Predictor, PredictorSettings, Sample, StopReason, Table, Trajectory,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Ball flight and bounce parameters (same keys as the TOML files).
#[pyclass(name = "BallParams", module = "hitter_rs")]
#[derive(Clone, Copy)]
pub struct PyBallParams {
    pub inner: BallParams,
}

#[pymethods]
impl PyBallParams {
    /// Keyword arguments named as the TOML keys (`drag_k=0.12`,
    /// `magnus_k=0.002`, ...); missing keys take the defaults, an unknown key
    /// or an out-of-range value is a `ValueError` naming it.
    #[new]
    #[pyo3(signature = (**keys))]
    fn new(keys: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        // Through the TOML form, so that the keys, defaults and checks are
        // the ones of the files. `**{...}` can pass any string as a name:
        // only plain key names go into the TOML text.
        let mut text = String::new();
        for (key, value) in keys.into_iter().flat_map(|d| d.iter()) {
            let name: String = key.extract()?;
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(value_err(format!(
                    "BallParams: {name:?} is not a parameter name"
                )));
            }
            let value: f64 = value
                .extract()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    value_err(format!("BallParams: `{name}` must be a finite number"))
                })?;
            text.push_str(&format!("{name} = {value:?}\n"));
        }
        let inner = BallParams::from_toml_str(&text, "BallParams(...)").map_err(value_err)?;
        Ok(Self { inner })
    }

    /// Quadratic drag coefficient k, 1/m.
    #[getter]
    fn drag_k(&self) -> f64 {
        self.inner.drag_k
    }
    /// Horizontal table restitution Ch.
    #[getter]
    fn restitution_h(&self) -> f64 {
        self.inner.restitution_h
    }
    /// Vertical table restitution Cv.
    #[getter]
    fn restitution_v(&self) -> f64 {
        self.inner.restitution_v
    }
    /// Gravity, m/s² (along -z).
    #[getter]
    fn gravity(&self) -> f64 {
        self.inner.gravity
    }
    /// Ball radius, m.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius
    }
    /// Racket restitution C_r.
    #[getter]
    fn racket_restitution(&self) -> f64 {
        self.inner.racket_restitution
    }
    /// Spin model: Magnus coefficient k_m, 1/rad.
    #[getter]
    fn magnus_k(&self) -> f64 {
        self.inner.magnus_k
    }
    /// Spin model: spin decay rate in flight, 1/s.
    #[getter]
    fn spin_decay(&self) -> f64 {
        self.inner.spin_decay
    }
    /// Spin model: ball-table Coulomb friction μ.
    #[getter]
    fn table_friction(&self) -> f64 {
        self.inner.table_friction
    }
    /// Spin model: moment of inertia over m r².
    #[getter]
    fn spin_inertia_ratio(&self) -> f64 {
        self.inner.spin_inertia_ratio
    }
    /// Spin model: prior of the along-flight spin, ω∥ = gain · ω⊥_z, before the first bounce.
    #[getter]
    fn spin_parallel_gain(&self) -> f64 {
        self.inner.spin_parallel_gain
    }
    /// How far a prediction trusts the curvature seen in flight (see the TOML key).
    #[getter]
    fn spin_shrinkage(&self) -> f64 {
        self.inner.spin_shrinkage
    }

    /// Parses TOML text (the `hitter ball fit` format).
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Ok(Self {
            inner: BallParams::from_toml_str(text, "<string>").map_err(value_err)?,
        })
    }

    /// The TOML text. (`&self`: pyo3 methods take the object by reference.)
    #[allow(clippy::wrong_self_convention)]
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    fn __repr__(&self) -> String {
        let p = &self.inner;
        format!(
            "BallParams(drag_k={}, restitution_h={}, restitution_v={}, gravity={}, radius={}, racket_restitution={}, \
             magnus_k={}, spin_decay={}, table_friction={}, spin_inertia_ratio={}, spin_parallel_gain={}, \
             spin_shrinkage={})",
            p.drag_k, p.restitution_h, p.restitution_v, p.gravity, p.radius, p.racket_restitution,
            p.magnus_k, p.spin_decay, p.table_friction, p.spin_inertia_ratio, p.spin_parallel_gain,
            p.spin_shrinkage
        )
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}

pub fn params_or_default(p: Option<&PyBallParams>) -> BallParams {
    p.map_or_else(BallParams::default, |p| p.inner)
}

/// Table geometry (ITTF defaults).
#[pyclass(name = "Table", module = "hitter_rs", get_all)]
#[derive(Clone, Copy)]
pub struct PyTable {
    length: f64,
    width: f64,
    height: f64,
    net_height: f64,
    net_overhang: f64,
}

#[pymethods]
impl PyTable {
    #[new]
    fn new() -> Self {
        let t = Table::default();
        Self {
            length: t.length,
            width: t.width,
            height: t.height,
            net_height: t.net_height,
            net_overhang: t.net_overhang,
        }
    }
}

fn stop_name(s: StopReason) -> &'static str {
    match s {
        StopReason::ReachedPlane => "reached_plane",
        StopReason::Horizon => "horizon",
        StopReason::Receding => "receding",
        StopReason::Net => "net",
        StopReason::Floor => "floor",
        StopReason::MaxBounces => "max_bounces",
    }
}

/// Where and when a ball crosses the hit plane.
#[pyclass(name = "HitPrediction", module = "hitter_rs", get_all)]
#[derive(Clone)]
pub struct PyHitPrediction {
    /// True when the ball reaches the plane.
    valid: bool,
    /// Crossing time, s (same clock as the input state).
    t_hit: f64,
    p_hit: [f64; 3],
    v_hit: [f64; 3],
    bounces: usize,
    /// Why the prediction stopped.
    stop: &'static str,
}

#[pymethods]
impl PyHitPrediction {
    fn __repr__(&self) -> String {
        format!(
            "HitPrediction(valid={}, t_hit={:.6}, p_hit={:?}, v_hit={:?}, bounces={}, stop='{}')",
            self.valid, self.t_hit, self.p_hit, self.v_hit, self.bounces, self.stop
        )
    }
}

fn predictor(params: BallParams, integrator: &str) -> PyResult<Predictor> {
    let settings = match integrator {
        "rk4" => PredictorSettings::default(),
        "euler" => PredictorSettings::euler(),
        other => {
            return Err(PyValueError::new_err(format!(
                "integrator must be 'rk4' or 'euler', got {other:?}"
            )))
        }
    };
    debug_assert!(matches!(
        settings.integrator,
        Integrator::Rk4 | Integrator::Euler
    ));
    Predictor::new(params, Table::default(), settings).map_err(value_err)
}

fn to_py(p: &ball_model::Prediction) -> PyHitPrediction {
    PyHitPrediction {
        valid: p.reached_plane(),
        t_hit: p.state.t,
        p_hit: p.state.p.into(),
        v_hit: p.state.v.into(),
        bounces: p.bounces.len(),
        stop: stop_name(p.stop),
    }
}

fn state6(v: &[f64], t: f64) -> PyResult<BallState> {
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(
            "state must be 6 finite numbers x, y, z, vx, vy, vz",
        ));
    }
    Ok(BallState::new(t, [v[0], v[1], v[2]], [v[3], v[4], v[5]]))
}

/// Predicts one ball state `[x, y, z, vx, vy, vz]` (at t = 0) to the plane x = plane_x.
#[pyfunction]
#[pyo3(signature = (state, plane_x=-1.37, params=None, integrator="rk4"))]
pub fn predict(
    state: Vec<f64>,
    plane_x: f64,
    params: Option<PyRef<'_, PyBallParams>>,
    integrator: &str,
) -> PyResult<PyHitPrediction> {
    let pred = predictor(params_or_default(params.as_deref()), integrator)?;
    let s = state6(&state, 0.0)?;
    let out = pred.predict_to_plane(&s, plane_x).map_err(value_err)?;
    Ok(to_py(&out))
}

/// Predicts an `(N, 6)` array of states; returns a dict of arrays.
#[pyfunction]
#[pyo3(signature = (states, plane_x=-1.37, params=None, integrator="rk4", threads=None))]
pub fn predict_batch<'py>(
    py: Python<'py>,
    states: &Bound<'py, PyAny>,
    plane_x: f64,
    params: Option<PyRef<'_, PyBallParams>>,
    integrator: &str,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    if !plane_x.is_finite() {
        return Err(PyValueError::new_err("plane_x must be finite"));
    }
    let pred = predictor(params_or_default(params.as_deref()), integrator)?;
    let m = matrix(states, "states", 6)?;
    let view = m.view();
    let n = view.nrows();
    // One row of 9 numbers per state: t, p(3), v(3), valid, bounces.
    let mut out = vec![0.0f64; n * 9];
    let threads = thread_count(threads, n);
    py.detach(|| {
        parallel(n, 9, threads, &mut out, |range, chunk| {
            for (k, i) in range.enumerate() {
                let r: [f64; 6] = row(&view, i);
                let s = BallState::new(0.0, [r[0], r[1], r[2]], [r[3], r[4], r[5]]);
                let o = &mut chunk[k * 9..(k + 1) * 9];
                match pred.predict_to_plane(&s, plane_x) {
                    Ok(p) if p.reached_plane() => {
                        o[0] = p.state.t;
                        o[1..4].copy_from_slice(p.state.p.as_slice());
                        o[4..7].copy_from_slice(p.state.v.as_slice());
                        o[7] = 1.0;
                        o[8] = p.bounces.len() as f64;
                    }
                    Ok(p) => o[8] = p.bounces.len() as f64,
                    Err(_) => {}
                }
            }
        })
    });
    let d = PyDict::new(py);
    let col = |c: std::ops::Range<usize>| {
        Array2::from_shape_fn((n, c.len()), |(i, j)| out[i * 9 + c.start + j])
    };
    d.set_item(
        "t_hit",
        (0..n)
            .map(|i| out[i * 9])
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item("p_hit", col(1..4).into_pyarray(py))?;
    d.set_item("v_hit", col(4..7).into_pyarray(py))?;
    d.set_item(
        "valid",
        (0..n)
            .map(|i| out[i * 9 + 7] == 1.0)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "bounces",
        (0..n)
            .map(|i| out[i * 9 + 8] as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(d)
}

/// A ball state estimate from the estimator.
#[pyclass(name = "BallEstimate", module = "hitter_rs")]
#[derive(Clone, Copy)]
pub struct PyBallEstimate {
    pub inner: BallEstimate,
    params: BallParams,
    model: BallModel,
}

#[pymethods]
impl PyBallEstimate {
    /// Time of validity, s.
    #[getter]
    fn t(&self) -> f64 {
        self.inner.state.t
    }
    #[getter]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.state.p.as_slice().to_vec().into_pyarray(py)
    }
    #[getter]
    fn v<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.state.v.as_slice().to_vec().into_pyarray(py)
    }
    #[getter]
    fn accel<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.accel.as_slice().to_vec().into_pyarray(py)
    }
    #[getter]
    fn samples(&self) -> u32 {
        self.inner.quality.samples
    }
    #[getter]
    fn rms_residual(&self) -> f64 {
        self.inner.quality.rms_residual
    }
    #[getter]
    fn in_flight(&self) -> bool {
        self.inner.quality.in_flight
    }
    /// Estimated spin, rad/s, table frame: the component perpendicular to
    /// the velocity that the fit's residual acceleration implies (the
    /// parallel one is not observed in flight). Both models report it; only
    /// the `spin` model uses it, as its prior and to predict.
    #[getter]
    fn spin<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.spin.as_slice().to_vec().into_pyarray(py)
    }
    /// Standard deviation of each perpendicular spin component, rad/s.
    #[getter]
    fn spin_sigma(&self) -> f64 {
        self.inner.spin_sigma
    }
    /// The ball model that made the estimate: "nospin" or "spin".
    #[getter]
    fn model(&self) -> &'static str {
        model_name(self.model)
    }
    /// "fit" or "held_before_bounce".
    #[getter]
    fn source(&self) -> &'static str {
        match self.inner.quality.source {
            EstimateSource::Fit => "fit",
            EstimateSource::HeldBeforeBounce => "held_before_bounce",
        }
    }
    /// Predicts this estimate to the plane exactly as `hitter ball predict
    /// --model M` does for the estimator's model M (RK4; `nospin`: the
    /// residual acceleration term, `spin`: Magnus and the friction bounce).
    #[pyo3(signature = (plane_x=-1.37))]
    fn predict(&self, plane_x: f64) -> PyResult<PyHitPrediction> {
        let settings = PredictorSettings {
            model: self.model,
            ..PredictorSettings::default()
        };
        let pred = Predictor::new(self.params, Table::default(), settings).map_err(value_err)?;
        Ok(to_py(
            &pred
                .predict_estimate(&self.inner, plane_x)
                .map_err(value_err)?,
        ))
    }
    fn __repr__(&self) -> String {
        let s = &self.inner.state;
        format!(
            "BallEstimate(t={:.6}, p={:?}, v={:?}, in_flight={})",
            s.t,
            s.p.as_slice(),
            s.v.as_slice(),
            self.inner.quality.in_flight
        )
    }
}

/// "nospin" (HITTER's model) or "spin".
fn parse_model(name: &str) -> PyResult<BallModel> {
    match name {
        "nospin" => Ok(BallModel::NoSpin),
        "spin" => Ok(BallModel::Spin),
        other => Err(PyValueError::new_err(format!(
            "model must be \"nospin\" or \"spin\", not {other:?}"
        ))),
    }
}

fn model_name(model: BallModel) -> &'static str {
    match model {
        BallModel::NoSpin => "nospin",
        BallModel::Spin => "spin",
    }
}

/// The model's estimator settings (`EstimatorSettings::for_model`), with at
/// most `window` samples when one is given: the no-spin model's window is the
/// last 31 samples, the spin model's the last 0.25 s (at most 120 samples).
fn estimator_settings(window: Option<usize>, model: BallModel) -> EstimatorSettings {
    let base = EstimatorSettings::for_model(model);
    let Some(window) = window else { return base };
    EstimatorSettings {
        window,
        post_bounce_samples: base.post_bounce_samples.min(window),
        min_samples: base.min_samples.min(window),
        ..base
    }
}

/// The robust ball state estimator, one sample at a time.
#[pyclass(name = "Estimator", module = "hitter_rs")]
pub struct PyEstimator {
    inner: Estimator,
    params: BallParams,
    model: BallModel,
}

#[pymethods]
impl PyEstimator {
    /// `model`: "nospin" (HITTER's) or "spin" (also estimates the spin
    /// perpendicular to the velocity, see `BallEstimate.spin`). `window`: at
    /// most this many samples in the fit; by default the model's window (the
    /// last 31 samples without spin, the last 0.25 s with it).
    #[new]
    #[pyo3(signature = (window=None, params=None, model="nospin"))]
    fn new(
        window: Option<usize>,
        params: Option<PyRef<'_, PyBallParams>>,
        model: &str,
    ) -> PyResult<Self> {
        let params = params_or_default(params.as_deref());
        let model = parse_model(model)?;
        Ok(Self {
            inner: Estimator::new(estimator_settings(window, model), params, Table::default())
                .map_err(value_err)?,
            params,
            model,
        })
    }

    /// Adds a sample (time s, ball centre `[x, y, z]` m; NaN marks an invalid
    /// sample) and returns the current usable estimate, or None.
    fn push(&mut self, t: f64, p: [f64; 3]) -> Option<PyBallEstimate> {
        let (params, model) = (self.params, self.model);
        self.inner
            .push(t, p)
            .estimate
            .filter(|e| e.is_usable())
            .map(|inner| PyBallEstimate {
                inner,
                params,
                model,
            })
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Counts of sample events so far.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        for (k, v) in [
            ("accepted", s.accepted),
            ("invalid", s.invalid),
            ("duplicate", s.duplicate),
            ("out_of_order", s.out_of_order),
            ("outliers", s.outliers),
            ("gap_resets", s.gap_resets),
            ("outlier_resets", s.outlier_resets),
            ("bounces", s.bounces),
            ("time_jump_resets", s.time_jump_resets),
        ] {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
}

/// One estimator per environment, pushed together.
#[pyclass(name = "EstimatorBatch", module = "hitter_rs")]
pub struct PyEstimatorBatch {
    estimators: Vec<Estimator>,
    params: BallParams,
    model: BallModel,
}

#[pymethods]
impl PyEstimatorBatch {
    #[new]
    #[pyo3(signature = (n, window=None, params=None, model="nospin"))]
    fn new(
        n: usize,
        window: Option<usize>,
        params: Option<PyRef<'_, PyBallParams>>,
        model: &str,
    ) -> PyResult<Self> {
        let params = params_or_default(params.as_deref());
        let model = parse_model(model)?;
        let one = Estimator::new(estimator_settings(window, model), params, Table::default())
            .map_err(value_err)?;
        Ok(Self {
            estimators: vec![one; n],
            params,
            model,
        })
    }

    fn __len__(&self) -> usize {
        self.estimators.len()
    }

    /// Pushes one sample per environment (`t` (N,), `p` (N, 3); NaN rows are
    /// invalid samples). Returns `valid` (N,) bool, `t` (N,), `p` (N, 3), `v` (N, 3).
    fn push<'py>(
        &mut self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        p: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.estimators.len();
        let t = vector(t, "t", n)?;
        let m = matrix(p, "p", 3)?;
        let view = m.view();
        if view.nrows() != n {
            return Err(PyValueError::new_err(format!(
                "p must have {n} rows, got {}",
                view.nrows()
            )));
        }
        let mut out = vec![0.0f64; n * 8];
        for (i, est) in self.estimators.iter_mut().enumerate() {
            let o = &mut out[i * 8..(i + 1) * 8];
            if let Some(e) = est
                .push(t[i], row(&view, i))
                .estimate
                .filter(|e| e.is_usable())
            {
                o[0] = 1.0;
                o[1] = e.state.t;
                o[2..5].copy_from_slice(e.state.p.as_slice());
                o[5..8].copy_from_slice(e.state.v.as_slice());
            }
        }
        let d = PyDict::new(py);
        d.set_item(
            "valid",
            (0..n)
                .map(|i| out[i * 8] == 1.0)
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "t",
            (0..n)
                .map(|i| out[i * 8 + 1])
                .collect::<Vec<_>>()
                .into_pyarray(py),
        )?;
        d.set_item(
            "p",
            Array2::from_shape_fn((n, 3), |(i, j)| out[i * 8 + 2 + j]).into_pyarray(py),
        )?;
        d.set_item(
            "v",
            Array2::from_shape_fn((n, 3), |(i, j)| out[i * 8 + 5 + j]).into_pyarray(py),
        )?;
        Ok(d)
    }

    /// Forgets every sample of the given environments (all when None).
    #[pyo3(signature = (indices=None))]
    fn reset(&mut self, indices: Option<Vec<usize>>) -> PyResult<()> {
        match indices {
            None => self.estimators.iter_mut().for_each(Estimator::reset),
            Some(ix) => {
                for i in ix {
                    self.estimators
                        .get_mut(i)
                        .ok_or_else(|| PyValueError::new_err(format!("index {i} out of range")))?
                        .reset();
                }
            }
        }
        Ok(())
    }

    /// The current estimates (or None) of one environment.
    fn estimate(&self, i: usize) -> PyResult<Option<PyBallEstimate>> {
        let e = self
            .estimators
            .get(i)
            .ok_or_else(|| PyValueError::new_err(format!("index {i} out of range")))?;
        Ok(e.estimate()
            .filter(|e| e.is_usable())
            .map(|inner| PyBallEstimate {
                inner,
                params: self.params,
                model: self.model,
            }))
    }
}

/// Fits the ball parameters to trajectories, as `hitter ball fit`: a list of
/// `(T, 4)` arrays `[t, x, y, z]` in the table frame. `objective`
/// "prediction" (default) chooses the parameters that predict the
/// trajectories' crossings best (starting from HITTER's regression);
/// "regression" is HITTER's per-sample regression. `model` "nospin" or
/// "spin". Returns `(BallParams, report dict)`: the regression's figures
/// (when it had the data) and, for "prediction", `prediction_frames`,
/// `prediction_loss`, `prediction_median_error` (m) and `prediction_sigma`
/// (key name → 1σ).
#[pyfunction]
#[pyo3(signature = (trajectories, objective="prediction", model="nospin"))]
pub fn fit_params<'py>(
    py: Python<'py>,
    trajectories: Vec<PyReadonlyArray2<'py, f64>>,
    objective: &str,
    model: &str,
) -> PyResult<(PyBallParams, Bound<'py, PyDict>)> {
    let objective = match objective {
        "prediction" => Objective::Prediction,
        "regression" => Objective::Regression,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown objective {other:?}: use \"prediction\" or \"regression\""
            )))
        }
    };
    let model = parse_model(model)?;
    let trajs: Vec<Trajectory> = trajectories
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let v = a.as_array();
            if v.ncols() != 4 {
                return Err(PyValueError::new_err(format!(
                    "trajectory {k} must have shape (T, 4): t, x, y, z"
                )));
            }
            Ok(Trajectory {
                name: format!("trajectory {k}"),
                samples: v
                    .rows()
                    .into_iter()
                    .map(|r| Sample::new(r[0], [r[1], r[2], r[3]]))
                    .collect(),
                spin: None,
                table: None,
            })
        })
        .collect::<PyResult<_>>()?;
    let predictor = PredictorSettings {
        model,
        ..Default::default()
    };
    let estimator = EstimatorSettings::for_model(model);
    let fit = py
        .detach(|| fit_recordings(&trajs, model, objective, &predictor, &estimator))
        .map_err(value_err)?;
    let d = PyDict::new(py);
    if let Some(report) = &fit.regression {
        d.set_item("status", &report.status)?;
        d.set_item("drag_rms", report.drag.rms)?;
        d.set_item("drag_rows", report.drag.rows)?;
        d.set_item("bounce_h_rms", report.bounce_h.rms)?;
        d.set_item("bounce_v_rms", report.bounce_v.rms)?;
        d.set_item("bounces_used", report.bounces_used)?;
        d.set_item("trajectories_used", report.trajectories_used)?;
        d.set_item("at_bound", report.at_bound.to_vec())?;
    }
    if let Some(p) = &fit.prediction {
        d.set_item("prediction_frames", p.frames)?;
        d.set_item("prediction_loss", p.loss)?;
        d.set_item("prediction_median_error", p.median_error)?;
        let sigma = PyDict::new(py);
        for k in &p.keys {
            sigma.set_item(k.key.name(), k.sigma)?;
        }
        d.set_item("prediction_sigma", sigma)?;
    }
    Ok((PyBallParams { inner: fit.params }, d))
}

pub fn state_from(v: &[f64; 6]) -> BallState {
    BallState::new(0.0, [v[0], v[1], v[2]], [v[3], v[4], v[5]])
}

#[allow(dead_code)]
pub fn check_state(v: &[f64]) -> PyResult<BallState> {
    state6(v, 0.0)
}
