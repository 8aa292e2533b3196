//! `StrikeEnvBatch`: N training worlds (`rehearsal::training::StrikeEnv`)
//! stepped on worker threads with the GIL released.
//!
//! A world holds its planner and controllers as trait objects that are not
//! `Send`, so each worker thread builds and owns its worlds for their whole
//! life; the batch sends it actions and gets the results back over channels.

use g1_model::NUM_JOINTS;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehearsal::training::{EnvSettings, RewardTerms, RewardWeights, StrikeEnv};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;
use std::thread::JoinHandle;

const TERMS: usize = RewardTerms::NAMES.len();

/// One step's (or reset's) outputs of a worker's worlds, rows in world order.
#[derive(Default)]
struct Out {
    actor: Vec<f32>,
    critic: Vec<f32>,
    teacher: Vec<f32>,
    reward: Vec<f64>,
    terms: Vec<f64>,
    done: Vec<bool>,
    truncated: Vec<bool>,
    /// 0 not over, 1 missed, 2 hit not returned, 3 returned.
    outcome: Vec<u8>,
}

enum Job {
    Observe,
    /// Actions (rows of 29), which worlds let the teacher act instead, and
    /// the actions the observations show as the previous ones (if not those taken).
    Step(Vec<f32>, Vec<bool>, Option<Vec<f32>>),
}

struct Worker {
    jobs: Sender<Job>,
    /// In a mutex only so that the batch is `Sync` (one caller at a time anyway).
    results: Mutex<Receiver<Result<Out, String>>>,
    handle: Option<JoinHandle<()>>,
    worlds: usize,
}

fn outcome_code(o: Option<g1_sim::game::Outcome>) -> u8 {
    use g1_sim::game::Outcome;
    match o {
        None => 0,
        Some(Outcome::Missed) => 1,
        Some(Outcome::Returned) => 3,
        Some(_) => 2,
    }
}

fn run_job(envs: &mut [StrikeEnv], job: &Job, dims: (usize, usize)) -> Result<Out, String> {
    let n = envs.len();
    let mut out = Out {
        actor: vec![0.0; n * dims.0],
        critic: vec![0.0; n * dims.1],
        teacher: vec![0.0; n * NUM_JOINTS],
        reward: vec![0.0; n],
        terms: vec![0.0; n * TERMS],
        done: vec![false; n],
        truncated: vec![false; n],
        outcome: vec![0; n],
    };
    for (i, env) in envs.iter_mut().enumerate() {
        let actor = &mut out.actor[i * dims.0..(i + 1) * dims.0];
        let critic = &mut out.critic[i * dims.1..(i + 1) * dims.1];
        match job {
            Job::Observe => env.observe(actor, critic).map_err(|e| e.to_string())?,
            Job::Step(actions, expert, shown) => {
                let row = |m: &[f32]| -> [f32; NUM_JOINTS] {
                    std::array::from_fn(|k| m[i * NUM_JOINTS + k])
                };
                let a = row(actions);
                let shown = shown.as_deref().map(row);
                let taken = (!expert[i]).then_some(&a);
                let info = env
                    .step_observing(taken, shown.as_ref(), actor, critic)
                    .map_err(|e| format!("world {i}: {e}"))?;
                out.reward[i] = info.reward;
                out.terms[i * TERMS..(i + 1) * TERMS].copy_from_slice(&info.terms.values());
                out.done[i] = info.done;
                out.truncated[i] = info.truncated;
                out.outcome[i] = outcome_code(info.outcome);
            }
        }
        let mut t = [0.0f32; NUM_JOINTS];
        env.teacher_action(&mut t);
        out.teacher[i * NUM_JOINTS..(i + 1) * NUM_JOINTS].copy_from_slice(&t);
    }
    Ok(out)
}

impl Worker {
    /// Builds worlds `first..first + count` on a new thread.
    fn spawn(settings: EnvSettings, first: u64, count: usize) -> PyResult<(Self, (usize, usize))> {
        let (jobs, job_rx) = channel::<Job>();
        let (result_tx, results) = channel();
        let (ready_tx, ready_rx) = channel();
        let handle = std::thread::spawn(move || {
            let built: Result<Vec<StrikeEnv>, String> = (0..count as u64)
                .map(|i| StrikeEnv::new(&settings, first + i).map_err(|e| e.to_string()))
                .collect();
            let mut envs = match built {
                Ok(envs) => envs,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            let dims = envs[0].dims();
            if ready_tx.send(Ok(dims)).is_err() {
                return;
            }
            while let Ok(job) = job_rx.recv() {
                if result_tx.send(run_job(&mut envs, &job, dims)).is_err() {
                    return;
                }
            }
        });
        let dims = ready_rx
            .recv()
            .map_err(|_| PyRuntimeError::new_err("a training world's thread died"))?
            .map_err(PyValueError::new_err)?;
        Ok((
            Self {
                jobs,
                results: Mutex::new(results),
                handle: Some(handle),
                worlds: count,
            },
            dims,
        ))
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        // Closing the job channel ends the thread's loop.
        self.jobs = channel().0;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// N training worlds of HITTER's strike MDP (see `hitter_rs.train`).
#[pyclass(name = "StrikeEnvBatch", module = "hitter_rs._hitter_rs")]
pub struct PyStrikeEnvBatch {
    workers: Mutex<Vec<Worker>>,
    n: usize,
    actor_dim: usize,
    critic_dim: usize,
}

impl PyStrikeEnvBatch {
    /// Sends one job per worker and gathers the rows in world order.
    fn run(&self, py: Python<'_>, jobs: Vec<Job>) -> PyResult<Out> {
        let workers = self
            .workers
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the batch is poisoned"))?;
        py.detach(|| {
            for (w, job) in workers.iter().zip(jobs) {
                w.jobs
                    .send(job)
                    .map_err(|_| "a training world's thread died".to_string())?;
            }
            let mut all = Out::default();
            for w in workers.iter() {
                let o = w
                    .results
                    .lock()
                    .map_err(|_| "the batch is poisoned".to_string())?
                    .recv()
                    .map_err(|_| "a training world's thread died".to_string())??;
                all.actor.extend(o.actor);
                all.critic.extend(o.critic);
                all.teacher.extend(o.teacher);
                all.reward.extend(o.reward);
                all.terms.extend(o.terms);
                all.done.extend(o.done);
                all.truncated.extend(o.truncated);
                all.outcome.extend(o.outcome);
            }
            Ok::<_, String>(all)
        })
        .map_err(PyRuntimeError::new_err)
    }

    fn to_dict<'py>(&self, py: Python<'py>, o: Out) -> PyResult<Bound<'py, PyDict>> {
        let n = self.n;
        let d = PyDict::new(py);
        let m = |v: Vec<f32>, cols: usize| {
            numpy::ndarray::Array2::from_shape_vec((n, cols), v).expect("rows of the batch")
        };
        d.set_item("obs", m(o.actor, self.actor_dim).into_pyarray(py))?;
        d.set_item("critic_obs", m(o.critic, self.critic_dim).into_pyarray(py))?;
        d.set_item("teacher_action", m(o.teacher, NUM_JOINTS).into_pyarray(py))?;
        d.set_item("reward", o.reward.into_pyarray(py))?;
        d.set_item(
            "reward_terms",
            numpy::ndarray::Array2::from_shape_vec((n, TERMS), o.terms)
                .expect("rows of the batch")
                .into_pyarray(py),
        )?;
        d.set_item("done", o.done.into_pyarray(py))?;
        d.set_item("truncated", o.truncated.into_pyarray(py))?;
        d.set_item("outcome", o.outcome.into_pyarray(py))?;
        Ok(d)
    }
}

#[pymethods]
impl PyStrikeEnvBatch {
    /// `num_envs` worlds seeded from `seed` (training serves never repeat
    /// an evaluation seed's), on `threads` threads (default: the cores, at
    /// most one per world); `rewards` is TOML of the reward weights;
    /// `base` is `kinematic` or `fixed`; `world` is a world file (`hitter sim
    /// --world`: its `[random]` keys drawn anew for every served ball).
    #[new]
    #[pyo3(signature = (num_envs, seed=0, base="kinematic", rewards=None, threads=None, world=None))]
    fn new(
        num_envs: usize,
        seed: u64,
        base: &str,
        rewards: Option<&str>,
        threads: Option<usize>,
        world: Option<std::path::PathBuf>,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs > 4096 {
            return Err(PyValueError::new_err(format!(
                "num_envs must be 1 to 4096, got {num_envs}"
            )));
        }
        let base = match base {
            "kinematic" => g1_sim::BaseMode::Kinematic,
            "fixed" => g1_sim::BaseMode::Fixed,
            other => {
                return Err(PyValueError::new_err(format!(
                    "base must be 'kinematic' or 'fixed', got {other:?}"
                )))
            }
        };
        let rewards = match rewards {
            Some(t) => {
                RewardWeights::from_toml_str(t).map_err(|e| PyValueError::new_err(e.to_string()))?
            }
            None => RewardWeights::default(),
        };
        let world = match world {
            Some(path) => rehearsal::world::World::from_toml_file(&path)
                .map_err(|e| PyValueError::new_err(e.to_string()))?,
            None => Default::default(),
        };
        let settings = EnvSettings {
            seed,
            base,
            rewards,
            world,
            ..EnvSettings::default()
        };
        let threads = crate::util::thread_count(threads, num_envs);
        let mut workers = Vec::with_capacity(threads);
        let mut dims = (0, 0);
        let mut first = 0usize;
        for t in 0..threads {
            let count = num_envs / threads + usize::from(t < num_envs % threads);
            let (w, d) = Worker::spawn(settings.clone(), first as u64, count)?;
            dims = d;
            first += count;
            workers.push(w);
        }
        Ok(Self {
            workers: Mutex::new(workers),
            n: num_envs,
            actor_dim: dims.0,
            critic_dim: dims.1,
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    #[getter]
    fn actor_dim(&self) -> usize {
        self.actor_dim
    }

    #[getter]
    fn critic_dim(&self) -> usize {
        self.critic_dim
    }

    /// The observations of the current states (and the teacher's actions),
    /// without stepping: a dict like `step`'s with zero rewards.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let jobs = (0..self.workers_len()?).map(|_| Job::Observe).collect();
        let o = self.run(py, jobs)?;
        self.to_dict(py, o)
    }

    /// One 50 Hz step of every world: `actions` `(N, 29)` float32 raw
    /// actions (SDK order); rows where `expert` is True take the teacher's
    /// action instead. Returns a dict of arrays: `obs`, `critic_obs`,
    /// `teacher_action` (the label at the new state), `reward`,
    /// `reward_terms` `(N, 12)`, `done`, `truncated`, `outcome` (0 not over,
    /// 1 missed, 2 hit not returned, 3 returned). Finished worlds serve their
    /// next ball in the same step. `shown` `(N, 29)`: what the next
    /// observations show as the previous action instead of `actions` (an
    /// exploring learner's mean action).
    #[pyo3(signature = (actions, expert=None, shown=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
        expert: Option<PyReadonlyArray1<'py, bool>>,
        shown: Option<PyReadonlyArray2<'py, f32>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rows = |m: &PyReadonlyArray2<'py, f32>, name: &str| -> PyResult<Vec<f32>> {
            let a = m.as_array();
            if a.dim() != (self.n, NUM_JOINTS) {
                return Err(PyValueError::new_err(format!(
                    "{name} must be ({}, {NUM_JOINTS}), got {:?}",
                    self.n,
                    a.dim()
                )));
            }
            if a.iter().any(|v| !v.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "{name} contain NaN or infinity"
                )));
            }
            Ok(a.iter().copied().collect())
        };
        let flat = rows(&actions, "actions")?;
        let shown = shown.as_ref().map(|m| rows(m, "shown")).transpose()?;
        let expert: Vec<bool> = match &expert {
            Some(e) if e.len()? != self.n => {
                return Err(PyValueError::new_err(format!(
                    "expert must have {} entries, got {}",
                    self.n,
                    e.len()?
                )))
            }
            Some(e) => e.as_array().iter().copied().collect(),
            None => vec![false; self.n],
        };
        let workers = self.worker_sizes()?;
        let mut jobs = Vec::with_capacity(workers.len());
        let mut at = 0;
        for count in workers {
            let part = |m: &[f32]| m[at * NUM_JOINTS..(at + count) * NUM_JOINTS].to_vec();
            jobs.push(Job::Step(
                part(&flat),
                expert[at..at + count].to_vec(),
                shown.as_deref().map(part),
            ));
            at += count;
        }
        let o = self.run(py, jobs)?;
        self.to_dict(py, o)
    }

    /// The reward terms' names (columns of `reward_terms`).
    #[staticmethod]
    fn reward_names() -> Vec<&'static str> {
        RewardTerms::NAMES.to_vec()
    }

    /// The metadata a policy trained here must carry (ONNX `metadata_props`
    /// as Isaac Lab / BeyondMimic write them: comma-separated lists).
    #[staticmethod]
    fn student_metadata(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let m = StrikeEnv::student_metadata();
        let csv = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        let d = PyDict::new(py);
        d.set_item("joint_names", m.joint_names.join(","))?;
        d.set_item("joint_stiffness", csv(&m.joint_stiffness))?;
        d.set_item("joint_damping", csv(&m.joint_damping))?;
        d.set_item("default_joint_pos", csv(&m.default_joint_pos))?;
        d.set_item("action_scale", csv(&m.action_scale))?;
        d.set_item(
            "observation_names",
            m.observation_names.unwrap_or_default().join(","),
        )?;
        Ok(d)
    }
}

impl PyStrikeEnvBatch {
    fn workers_len(&self) -> PyResult<usize> {
        Ok(self.worker_sizes()?.len())
    }

    fn worker_sizes(&self) -> PyResult<Vec<usize>> {
        Ok(self
            .workers
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the batch is poisoned"))?
            .iter()
            .map(|w| w.worlds)
            .collect())
    }
}
