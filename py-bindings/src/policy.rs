//! Observation builder and command sampler bindings.

use crate::util::{matrix, vector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use policy_runtime::commands::{sample_commands as sample, CommandConfig};
use policy_runtime::obs::{
    CriticExtras, ObsConfig, ObservationBuilder, RobotState, TaskCommand, ACTOR_DIM,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn builder(joint_order: &str, config: Option<&str>) -> PyResult<ObservationBuilder> {
    let c: ObsConfig = match config {
        Some(t) => toml::from_str(t)
            .map_err(|e| PyValueError::new_err(format!("observation config: {e}")))?,
        None => ObsConfig::default(),
    };
    match joint_order {
        "isaac" => Ok(ObservationBuilder::isaac_g1(c)),
        "sdk" => Ok(ObservationBuilder::g1(c, g1_model::JointOrder::sdk_order())),
        other => Err(PyValueError::new_err(format!(
            "joint_order must be 'isaac' or 'sdk', got {other:?}"
        ))),
    }
}

/// The name of every observation slot ("actor" or "critic"), in the runtime's layout.
#[pyfunction]
#[pyo3(signature = (kind="actor", joint_order="isaac", config=None))]
pub fn observation_names(
    kind: &str,
    joint_order: &str,
    config: Option<&str>,
) -> PyResult<Vec<String>> {
    let b = builder(joint_order, config)?;
    match kind {
        "actor" => Ok(b.actor_names()),
        "critic" => Ok(b.critic_names()),
        other => Err(PyValueError::new_err(format!(
            "kind must be 'actor' or 'critic', got {other:?}"
        ))),
    }
}

struct Inputs<'py> {
    q: crate::util::Matrix<'py>,
    dq: crate::util::Matrix<'py>,
    quat: crate::util::Matrix<'py>,
    ang: crate::util::Matrix<'py>,
    base: crate::util::Matrix<'py>,
    target: crate::util::Matrix<'py>,
    rpos: crate::util::Matrix<'py>,
    rvel: crate::util::Matrix<'py>,
    tts: Vec<f64>,
    prev: crate::util::Matrix<'py>,
}

#[allow(clippy::too_many_arguments)]
fn inputs<'py>(
    q: &Bound<'py, PyAny>,
    dq: &Bound<'py, PyAny>,
    base_quat_wxyz: &Bound<'py, PyAny>,
    base_ang_vel: &Bound<'py, PyAny>,
    base_pos: &Bound<'py, PyAny>,
    base_target_xy: &Bound<'py, PyAny>,
    racket_pos: &Bound<'py, PyAny>,
    racket_vel: &Bound<'py, PyAny>,
    time_to_strike: &Bound<'py, PyAny>,
    prev_action: &Bound<'py, PyAny>,
) -> PyResult<(Inputs<'py>, usize)> {
    let q = matrix(q, "q", 29)?;
    let n = q.view().nrows();
    let i = Inputs {
        dq: matrix(dq, "dq", 29)?,
        quat: matrix(base_quat_wxyz, "base_quat_wxyz", 4)?,
        ang: matrix(base_ang_vel, "base_ang_vel", 3)?,
        base: matrix(base_pos, "base_pos", 3)?,
        target: matrix(base_target_xy, "base_target_xy", 2)?,
        rpos: matrix(racket_pos, "racket_pos", 3)?,
        rvel: matrix(racket_vel, "racket_vel", 3)?,
        tts: vector(time_to_strike, "time_to_strike", n)?,
        prev: matrix(prev_action, "prev_action", 29)?,
        q,
    };
    for (name, m) in [
        ("dq", &i.dq),
        ("base_quat_wxyz", &i.quat),
        ("base_ang_vel", &i.ang),
        ("base_pos", &i.base),
        ("base_target_xy", &i.target),
        ("racket_pos", &i.rpos),
        ("racket_vel", &i.rvel),
        ("prev_action", &i.prev),
    ] {
        if m.view().nrows() != n {
            return Err(PyValueError::new_err(format!(
                "{name} has {} rows, q has {n}",
                m.view().nrows()
            )));
        }
    }
    Ok((i, n))
}

fn row_of<const N: usize>(m: &crate::util::Matrix<'_>, i: usize) -> [f64; N] {
    crate::util::row(&m.view(), i)
}

fn state_task(inp: &Inputs<'_>, i: usize) -> (RobotState, TaskCommand, [f32; 29]) {
    let state = RobotState {
        q: row_of(&inp.q, i),
        dq: row_of(&inp.dq, i),
        base_quat_wxyz: row_of(&inp.quat, i),
        base_ang_vel: row_of(&inp.ang, i),
        base_pos: row_of(&inp.base, i),
        base_lin_vel: [0.0; 3],
    };
    let task = TaskCommand {
        base_target_xy: row_of(&inp.target, i),
        racket_pos: row_of(&inp.rpos, i),
        racket_vel: row_of(&inp.rvel, i),
        time_to_strike: inp.tts[i],
    };
    let prev: [f64; 29] = row_of(&inp.prev, i);
    (state, task, prev.map(|x| x as f32))
}

/// Actor observations `(N, 104)` float32 from `(N, ·)` inputs (SDK joint order in, policy order out).
#[pyfunction]
#[pyo3(signature = (q, dq, base_quat_wxyz, base_ang_vel, base_pos, base_target_xy, racket_pos, racket_vel, time_to_strike, prev_action, joint_order="isaac", config=None))]
#[allow(clippy::too_many_arguments)]
pub fn actor_observation_batch<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    dq: &Bound<'py, PyAny>,
    base_quat_wxyz: &Bound<'py, PyAny>,
    base_ang_vel: &Bound<'py, PyAny>,
    base_pos: &Bound<'py, PyAny>,
    base_target_xy: &Bound<'py, PyAny>,
    racket_pos: &Bound<'py, PyAny>,
    racket_vel: &Bound<'py, PyAny>,
    time_to_strike: &Bound<'py, PyAny>,
    prev_action: &Bound<'py, PyAny>,
    joint_order: &str,
    config: Option<&str>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let b = builder(joint_order, config)?;
    let (inp, n) = inputs(
        q,
        dq,
        base_quat_wxyz,
        base_ang_vel,
        base_pos,
        base_target_xy,
        racket_pos,
        racket_vel,
        time_to_strike,
        prev_action,
    )?;
    let mut out = Array2::<f32>::zeros((n, ACTOR_DIM));
    for i in 0..n {
        let (s, t, prev) = state_task(&inp, i);
        let row = out.row_mut(i).into_slice().expect("C-contiguous rows");
        b.actor(&s, &t, &prev, row)
            .map_err(|e| PyValueError::new_err(format!("row {i}: {e}")))?;
    }
    Ok(out.into_pyarray(py))
}

/// Critic observations: the actor inputs plus `base_lin_vel` (N, 3),
/// `body_poses` (N, 7·B), `time_left` (N,), `ref_q` and `ref_dq` (N, 29).
#[pyfunction]
#[pyo3(signature = (q, dq, base_quat_wxyz, base_ang_vel, base_pos, base_target_xy, racket_pos, racket_vel, time_to_strike, prev_action, base_lin_vel, body_poses, time_left, ref_q, ref_dq, joint_order="isaac", config=None))]
#[allow(clippy::too_many_arguments)]
pub fn critic_observation_batch<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    dq: &Bound<'py, PyAny>,
    base_quat_wxyz: &Bound<'py, PyAny>,
    base_ang_vel: &Bound<'py, PyAny>,
    base_pos: &Bound<'py, PyAny>,
    base_target_xy: &Bound<'py, PyAny>,
    racket_pos: &Bound<'py, PyAny>,
    racket_vel: &Bound<'py, PyAny>,
    time_to_strike: &Bound<'py, PyAny>,
    prev_action: &Bound<'py, PyAny>,
    base_lin_vel: &Bound<'py, PyAny>,
    body_poses: &Bound<'py, PyAny>,
    time_left: &Bound<'py, PyAny>,
    ref_q: &Bound<'py, PyAny>,
    ref_dq: &Bound<'py, PyAny>,
    joint_order: &str,
    config: Option<&str>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let b = builder(joint_order, config)?;
    let bodies = b.config().critic_bodies.len();
    let (inp, n) = inputs(
        q,
        dq,
        base_quat_wxyz,
        base_ang_vel,
        base_pos,
        base_target_xy,
        racket_pos,
        racket_vel,
        time_to_strike,
        prev_action,
    )?;
    let lin = matrix(base_lin_vel, "base_lin_vel", 3)?;
    let poses = matrix(body_poses, "body_poses", 7 * bodies)?;
    let left = vector(time_left, "time_left", n)?;
    let rq = matrix(ref_q, "ref_q", 29)?;
    let rdq = matrix(ref_dq, "ref_dq", 29)?;
    let mut out = Array2::<f32>::zeros((n, b.critic_dim()));
    let mut pose_buf = vec![[0.0f64; 7]; bodies];
    for (i, &time_left) in left.iter().enumerate() {
        let (mut s, t, prev) = state_task(&inp, i);
        s.base_lin_vel = row_of(&lin, i);
        for (k, p) in pose_buf.iter_mut().enumerate() {
            *p = std::array::from_fn(|j| poses.view()[[i, 7 * k + j]]);
        }
        let (ref_q, ref_dq): ([f64; 29], [f64; 29]) = (row_of(&rq, i), row_of(&rdq, i));
        let extras = CriticExtras {
            body_poses: &pose_buf,
            time_left,
            ref_q: &ref_q,
            ref_dq: &ref_dq,
        };
        let row = out.row_mut(i).into_slice().expect("C-contiguous rows");
        b.critic(&s, &t, &prev, &extras, row)
            .map_err(|e| PyValueError::new_err(format!("row {i}: {e}")))?;
    }
    Ok(out.into_pyarray(py))
}

/// Samples `n` task commands as in HITTER's MDP. `config`: TOML text of the
/// regions (see `policy_runtime::commands::CommandConfig`).
#[pyfunction]
#[pyo3(signature = (n, seed=0, config=None))]
pub fn sample_commands<'py>(
    py: Python<'py>,
    n: usize,
    seed: u64,
    config: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = match config {
        Some(t) => {
            CommandConfig::from_toml_str(t).map_err(|e| PyValueError::new_err(e.to_string()))?
        }
        None => CommandConfig::default(),
    };
    let cmds = sample(&c, n, seed);
    let d = PyDict::new(py);
    d.set_item(
        "swing",
        cmds.iter()
            .map(|c| c.swing as i8)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "base_target",
        Array2::from_shape_fn((n, 2), |(i, j)| cmds[i].base_target[j]).into_pyarray(py),
    )?;
    d.set_item(
        "racket_pos",
        Array2::from_shape_fn((n, 3), |(i, j)| cmds[i].racket_pos[j]).into_pyarray(py),
    )?;
    d.set_item(
        "racket_vel",
        Array2::from_shape_fn((n, 3), |(i, j)| cmds[i].racket_vel[j]).into_pyarray(py),
    )?;
    d.set_item(
        "time_to_strike",
        cmds.iter()
            .map(|c| c.time_to_strike)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(d)
}
