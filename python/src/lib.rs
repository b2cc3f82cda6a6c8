//! `vision_avoid._native`: the Rust side of the Python package. Two classes over the workspace's
//! environment registry (`experiments::envs`): `Env`, one environment, and `VecEnv`, N of them
//! stepped together with Gymnasium 1.x's next-step autoreset, on rayon threads with the GIL
//! released. The Python classes in `vision_avoid/` wrap them as `gymnasium.Env` and
//! `gymnasium.vector.VectorEnv`.
//!
//! The boundary: every call runs inside `catch_unwind`, so no panic crosses into Python (a panic
//! becomes a `RuntimeError` saying so); Rust errors become Python exceptions with the Rust
//! message — configuration and registry errors and bad actions `ValueError`, other environment
//! errors `RuntimeError`. A single env's observation leaves Rust as a NumPy array that takes over
//! the Rust buffer (`PyArray::from_vec`, no copy); a vector step creates its four result arrays
//! (observations, rewards, both flags) new in NumPy and has the sub-envs write into them, so each
//! step returns arrays no later step writes to (Gymnasium's semantics).

use experiments::envs::{self, GymEnv, RegistryError};
use numpy::{IntoPyArray, PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use rayon::prelude::*;
use rl_core::{EnvError, Space};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Mutex, MutexGuard};

type Slot = Mutex<Box<dyn GymEnv>>;

/// The environment of a slot borrowed mutably (no locking: `&mut` proves exclusivity).
fn env_mut(m: &mut Slot) -> &mut Box<dyn GymEnv> {
    m.get_mut().unwrap_or_else(|p| p.into_inner())
}

/// The environment of a shared slot.
fn env_ref(m: &Slot) -> MutexGuard<'_, Box<dyn GymEnv>> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
use std::time::Instant;

/// What failed, before it becomes a Python exception.
enum Failure {
    Value(String),
    Runtime(String),
}

impl From<RegistryError> for Failure {
    fn from(e: RegistryError) -> Self {
        Failure::Value(e.to_string())
    }
}

impl From<EnvError> for Failure {
    fn from(e: EnvError) -> Self {
        match e {
            EnvError::BadAction { .. } => Failure::Value(e.to_string()),
            _ => Failure::Runtime(e.to_string()),
        }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        match f {
            Failure::Value(m) => PyValueError::new_err(m),
            Failure::Runtime(m) => PyRuntimeError::new_err(m),
        }
    }
}

/// Run `f`, turning a panic into a [`Failure`] (the boundary: no unwinding into Python).
fn guard<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown payload".into());
        Err(Failure::Runtime(format!("internal error (a panic in Rust): {msg}")))
    })
}

fn parse_config(json: &str) -> Result<serde_json::Value, Failure> {
    serde_json::from_str(json).map_err(|e| Failure::Value(format!("configuration JSON: {e}")))
}

/// A space as Python data: `("discrete", n)` or `("box", shape, low, high)`.
fn space_tuple<'py>(py: Python<'py>, s: &Space) -> PyResult<Bound<'py, PyAny>> {
    Ok(match s {
        Space::Discrete(n) => ("discrete", *n).into_pyobject(py)?.into_any(),
        Space::Box { shape, low, high } => {
            ("box", shape.clone(), low.clone().into_pyarray(py), high.clone().into_pyarray(py))
                .into_pyobject(py)?
                .into_any()
        }
    })
}

fn obs_shape(s: &Space) -> Vec<usize> {
    match s {
        Space::Box { shape, .. } => shape.clone(),
        Space::Discrete(_) => vec![1],
    }
}

/// A flat buffer as a NumPy array of `shape` (the array owns the buffer: no copy).
fn to_array<'py>(py: Python<'py>, data: Vec<f32>, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    data.into_pyarray(py).reshape(shape.to_vec())
}

fn action_index(a: i64, n: usize) -> Result<usize, Failure> {
    usize::try_from(a).ok().filter(|&a| a < n).ok_or_else(|| {
        Failure::Value(
            EnvError::BadAction { action: a.to_string(), space: format!("Discrete({n})") }.to_string(),
        )
    })
}

fn n_actions(s: &Space) -> Result<usize, Failure> {
    s.n().ok_or_else(|| Failure::Runtime(format!("action space {s} is not discrete")))
}

/// One environment of the registry.
#[pyclass(module = "vision_avoid._native")]
struct Env {
    /// A mutex makes the class `Sync` (PyO3 asks it of every class); it is never contended
    /// beyond what Python's own calls do.
    inner: Slot,
    shape: Vec<usize>,
    n_actions: usize,
}

#[pymethods]
impl Env {
    /// Build registry environment `name` with the configuration `config_json` (a JSON object);
    /// `seed` seeds its stream until the first seeded reset.
    #[new]
    fn new(py: Python<'_>, name: &str, config_json: &str, seed: u64) -> PyResult<Self> {
        let built = py.detach(|| {
            guard(|| {
                let cfg = parse_config(config_json)?;
                let inner = envs::make(name, &cfg, seed)?;
                let shape = obs_shape(&inner.observation_space());
                let n_actions = n_actions(&inner.action_space())?;
                Ok(Env { inner: Mutex::new(inner), shape, n_actions })
            })
        });
        Ok(built?)
    }

    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        space_tuple(py, &env_ref(&self.inner).observation_space())
    }

    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        space_tuple(py, &env_ref(&self.inner).action_space())
    }

    /// Whether `render` returns a frame.
    fn has_frame(&self) -> bool {
        env_ref(&self.inner).has_frame()
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let inner = env_mut(&mut self.inner);
        let obs = py.detach(|| guard(|| Ok(inner.reset(seed)?)))?;
        to_array(py, obs, &self.shape)
    }

    /// `(obs, reward, terminated, truncated)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f32>>, f64, bool, bool)> {
        let a = action_index(action, self.n_actions)?;
        let inner = env_mut(&mut self.inner);
        let s = py.detach(|| guard(|| Ok(inner.step(a)?)))?;
        Ok((to_array(py, s.obs, &self.shape)?, s.reward, s.terminated, s.truncated))
    }

    /// The environment's whole state as bytes (`None` when the world does not support it).
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, pyo3::types::PyBytes>>> {
        let snap = guard(|| Ok(env_ref(&self.inner).snapshot()))?;
        Ok(snap.map(|b| pyo3::types::PyBytes::new(py, &b)))
    }

    /// Restore a `snapshot()`.
    fn restore(&mut self, bytes: &[u8]) -> PyResult<()> {
        let inner = env_mut(&mut self.inner);
        Ok(guard(|| Ok(inner.restore(bytes)?))?)
    }

    /// The RGB frame as a `height × width × 3` uint8 array, or `None`.
    fn render<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<u8>>>> {
        let inner = env_mut(&mut self.inner);
        let frame = py.detach(|| guard(|| Ok(inner.render()?)))?;
        match frame {
            None => Ok(None),
            Some(img) => {
                let shape = vec![img.height(), img.width(), img.channels()];
                Ok(Some(img.data().to_vec().into_pyarray(py).reshape(shape)?))
            }
        }
    }
}

/// Below this estimated work per vector step (ns), the sub-envs are stepped on the calling thread:
/// handing a CartPole step to another thread costs more than the step.
const PARALLEL_ABOVE_NS: f64 = 40_000.0;
/// The least work (ns) a rayon task gets when stepping in parallel.
const TASK_NS: f64 = 10_000.0;

/// N environments of one registry name, stepped together (Gymnasium's next-step autoreset).
#[pyclass(module = "vision_avoid._native")]
struct VecEnv {
    envs: Vec<Slot>,
    autoreset: Vec<bool>,
    started: bool,
    shape: Vec<usize>,
    obs_len: usize,
    n_actions: usize,
    /// Running estimate of one sub-env step (ns), from the measured steps.
    step_ns: f64,
    /// `None`: choose sequential or parallel from `step_ns`; `Some(true/false)`: always/never.
    parallel: Option<bool>,
}

/// One sub-env's share of a vector step, as the zipped iterators hand it over: its slot and
/// autoreset flag, its row of the observation array and its action, and its reward and two flags
/// to write.
type StepItem<'a> =
    (((&'a mut Slot, &'a mut bool), (&'a mut [f32], &'a usize)), ((&'a mut f64, &'a mut bool), &'a mut bool));

/// One sub-env's step result (the observation is written into the shared buffer).
struct Out {
    reward: f64,
    terminated: bool,
    truncated: bool,
}

fn step_into(
    env: &mut dyn GymEnv,
    autoreset: &mut bool,
    action: usize,
    out: &mut [f32],
) -> Result<Out, EnvError> {
    let (obs, o) = if *autoreset {
        *autoreset = false;
        (env.reset(None)?, Out { reward: 0.0, terminated: false, truncated: false })
    } else {
        let s = env.step(action)?;
        *autoreset = s.terminated || s.truncated;
        (s.obs, Out { reward: s.reward, terminated: s.terminated, truncated: s.truncated })
    };
    if obs.len() != out.len() {
        return Err(EnvError::Other(format!(
            "observation of {} values, expected {} (the observation space's)",
            obs.len(),
            out.len()
        )));
    }
    out.copy_from_slice(&obs);
    Ok(o)
}

impl VecEnv {
    fn use_parallel(&self) -> bool {
        let n = self.envs.len();
        self.parallel.unwrap_or(n > 1 && self.step_ns * n as f64 > PARALLEL_ABOVE_NS) && n > 1
    }

    /// The N actions as indices, checked against the action space. A C-contiguous 1-D int64
    /// array (what a policy or `action_space.sample()` gives) is read in place; anything else
    /// goes through `numpy.ascontiguousarray(actions, dtype=numpy.int64).reshape(-1)` first.
    fn action_indices<'py>(&self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Vec<usize>> {
        let converted;
        let arr = match actions.cast::<PyArray1<i64>>() {
            Ok(a) if a.is_c_contiguous() => a,
            _ => {
                let np = py.import("numpy")?;
                converted = np
                    .call_method1("ascontiguousarray", (actions, np.getattr("int64")?))?
                    .call_method1("reshape", (-1,))?
                    .cast_into::<PyArray1<i64>>()?;
                &converted
            }
        };
        let n = self.envs.len();
        // SAFETY: the GIL is held from here until the actions are copied out below, so Python
        // cannot change the array meanwhile, and this crate holds no other view of it.
        let acts = unsafe { arr.as_slice() }.map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        if acts.len() != n {
            return Err(PyValueError::new_err(format!(
                "step got {} actions for {n} environments",
                acts.len()
            )));
        }
        Ok(acts.iter().map(|&a| action_index(a, self.n_actions)).collect::<Result<Vec<_>, _>>()?)
    }
}

#[pymethods]
impl VecEnv {
    /// `num_envs` copies of registry environment `name`; sub-env `i` is built with seed
    /// `seed + i`. `parallel`: `None` chooses by the measured cost of a step.
    #[new]
    #[pyo3(signature = (name, config_json, num_envs, seed, parallel=None))]
    fn new(
        py: Python<'_>,
        name: &str,
        config_json: &str,
        num_envs: usize,
        seed: u64,
        parallel: Option<bool>,
    ) -> PyResult<Self> {
        let built = py.detach(|| {
            guard(|| {
                if num_envs == 0 {
                    return Err(Failure::Value("num_envs = 0: expected at least 1 environment".into()));
                }
                let cfg = parse_config(config_json)?;
                let envs = (0..num_envs)
                    .into_par_iter()
                    .map(|i| envs::make(name, &cfg, seed.wrapping_add(i as u64)))
                    .collect::<Result<Vec<_>, _>>()?;
                let space = envs[0].observation_space();
                let shape = obs_shape(&space);
                let n_actions = n_actions(&envs[0].action_space())?;
                Ok(VecEnv {
                    autoreset: vec![false; num_envs],
                    started: false,
                    obs_len: shape.iter().product(),
                    shape,
                    n_actions,
                    envs: envs.into_iter().map(Mutex::new).collect(),
                    step_ns: 0.0,
                    parallel,
                })
            })
        });
        Ok(built?)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        space_tuple(py, &env_ref(&self.envs[0]).observation_space())
    }

    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        space_tuple(py, &env_ref(&self.envs[0]).action_space())
    }

    /// Reset every sub-env (`seeds`: one per sub-env, or `None`); returns the `(N, *shape)`
    /// observations.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let n = self.envs.len();
        if let Some(s) = &seeds
            && s.len() != n
        {
            return Err(PyValueError::new_err(format!("reset got {} seeds for {n} environments", s.len())));
        }
        let d = self.obs_len;
        // before the first step the cost is unknown: reset in parallel unless told not to
        let parallel = n > 1 && self.parallel.unwrap_or(self.step_ns == 0.0 || self.use_parallel());
        let envs = &mut self.envs;
        let buf = py.detach(|| {
            guard(|| {
                let mut buf = vec![0f32; n * d];
                let one = |(i, (slot, out)): (usize, (&mut Slot, &mut [f32]))| -> Result<(), Failure> {
                    let obs = env_mut(slot).reset(seeds.as_ref().map(|s| s[i])).map_err(|e| sub_env(i, e))?;
                    if obs.len() != d {
                        return Err(Failure::Runtime(format!(
                            "env {i}: observation of {} values, expected {d}",
                            obs.len()
                        )));
                    }
                    out.copy_from_slice(&obs);
                    Ok(())
                };
                if parallel {
                    envs.par_iter_mut().zip(buf.par_chunks_mut(d)).enumerate().try_for_each(one)?;
                } else {
                    envs.iter_mut().zip(buf.chunks_mut(d)).enumerate().try_for_each(one)?;
                }
                Ok(buf)
            })
        })?;
        self.autoreset.iter_mut().for_each(|a| *a = false);
        self.started = true;
        let mut shape = vec![n];
        shape.extend_from_slice(&self.shape);
        to_array(py, buf, &shape)
    }

    /// Step sub-env `i` with `actions[i]` (next-step autoreset: a sub-env that ended on the
    /// previous step is reset instead, its action ignored, reward 0, both flags false). `actions`
    /// is anything `numpy.ascontiguousarray(actions, dtype=numpy.int64).reshape(-1)` takes (a
    /// contiguous 1-D int64 array is read in place). Returns Gymnasium's 5-tuple `(obs, rewards,
    /// terminated, truncated, info)`: four new arrays, written in place by the sub-envs, and an
    /// empty info dict.
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.envs.len();
        if !self.started {
            return Err(PyRuntimeError::new_err(EnvError::NeedsReset.to_string()));
        }
        let acts = self.action_indices(py, actions)?;
        let d = self.obs_len;
        let mut shape = Vec::with_capacity(1 + self.shape.len());
        shape.push(n);
        shape.extend_from_slice(&self.shape);
        // The four result arrays, new on every step (Gymnasium semantics: a returned array is
        // never written again), filled in place by the sub-envs.
        let obs = PyArrayDyn::<f32>::zeros(py, shape.as_slice(), false);
        let rewards = PyArray1::<f64>::zeros(py, n, false);
        let terminated = PyArray1::<bool>::zeros(py, n, false);
        let truncated = PyArray1::<bool>::zeros(py, n, false);
        // SAFETY: the four arrays were created just above, C-contiguous, and no other reference
        // to them exists yet (they reach Python only when this call returns), so these are the
        // only views of their data while the sub-envs write into them.
        let (obs_buf, rew_buf, term_buf, trunc_buf) = unsafe {
            (
                obs.as_slice_mut()?,
                rewards.as_slice_mut()?,
                terminated.as_slice_mut()?,
                truncated.as_slice_mut()?,
            )
        };
        let parallel = self.use_parallel();
        let min_len = if self.step_ns > 0.0 { (TASK_NS / self.step_ns).ceil().max(1.0) as usize } else { 1 };
        let (envs, autoreset) = (&mut self.envs, &mut self.autoreset);
        let t0 = Instant::now();
        py.detach(|| {
            guard(|| {
                let one = |(i, (((slot, ar), (out, &a)), ((r, te), tr))): (usize, StepItem<'_>)| {
                    let o = step_into(env_mut(slot).as_mut(), ar, a, out).map_err(|e| sub_env(i, e))?;
                    (*r, *te, *tr) = (o.reward, o.terminated, o.truncated);
                    Ok::<(), Failure>(())
                };
                if parallel {
                    envs.par_iter_mut()
                        .zip(autoreset.par_iter_mut())
                        .zip(obs_buf.par_chunks_mut(d).zip(acts.par_iter()))
                        .zip(
                            rew_buf.par_iter_mut().zip(term_buf.par_iter_mut()).zip(trunc_buf.par_iter_mut()),
                        )
                        .enumerate()
                        .with_min_len(min_len)
                        .try_for_each(one)
                } else {
                    envs.iter_mut()
                        .zip(autoreset.iter_mut())
                        .zip(obs_buf.chunks_mut(d).zip(acts.iter()))
                        .zip(rew_buf.iter_mut().zip(term_buf.iter_mut()).zip(trunc_buf.iter_mut()))
                        .enumerate()
                        .try_for_each(one)
                }
            })
        })?;
        let elapsed = t0.elapsed().as_nanos() as f64;
        // per sub-env step: the parallel wall time times the threads that shared it
        let threads = if parallel { rayon::current_num_threads().min(n) as f64 } else { 1.0 };
        let sample = elapsed * threads / n as f64;
        self.step_ns = if self.step_ns == 0.0 { sample } else { 0.9 * self.step_ns + 0.1 * sample };
        PyTuple::new(
            py,
            [
                obs.into_any(),
                rewards.into_any(),
                terminated.into_any(),
                truncated.into_any(),
                PyDict::new(py).into_any(),
            ],
        )
    }

    /// Sub-env `i`'s RGB frame, or `None`.
    fn render<'py>(&mut self, py: Python<'py>, i: usize) -> PyResult<Option<Bound<'py, PyArrayDyn<u8>>>> {
        let n = self.envs.len();
        let env =
            env_mut(self.envs.get_mut(i).ok_or_else(|| PyValueError::new_err(format!("env {i} of {n}")))?);
        let frame = py.detach(|| guard(|| Ok(env.render()?)))?;
        match frame {
            None => Ok(None),
            Some(img) => {
                let shape = vec![img.height(), img.width(), img.channels()];
                Ok(Some(img.data().to_vec().into_pyarray(py).reshape(shape)?))
            }
        }
    }
}

fn sub_env(i: usize, e: EnvError) -> Failure {
    match Failure::from(e) {
        Failure::Value(m) => Failure::Value(format!("env {i}: {m}")),
        Failure::Runtime(m) => Failure::Runtime(format!("env {i}: {m}")),
    }
}

/// Step registry environment `name` from Rust alone, `actions` in turn (resetting with `seed`,
/// then unseeded, when an episode ends); returns the seconds the steps took. The Python
/// benchmark sets this beside the same steps through Gymnasium.
#[pyfunction]
fn rust_step_seconds(
    py: Python<'_>,
    name: &str,
    config_json: &str,
    actions: Vec<i64>,
    seed: u64,
) -> PyResult<f64> {
    let secs = py.detach(|| {
        guard(|| {
            let cfg = parse_config(config_json)?;
            let mut env = envs::make(name, &cfg, seed)?;
            let n = n_actions(&env.action_space())?;
            let acts = actions.iter().map(|&a| action_index(a, n)).collect::<Result<Vec<_>, _>>()?;
            env.reset(Some(seed))?;
            let t0 = Instant::now();
            for a in acts {
                let s = env.step(a)?;
                if s.terminated || s.truncated {
                    env.reset(None)?;
                }
            }
            Ok(t0.elapsed().as_secs_f64())
        })
    })?;
    Ok(secs)
}

/// Run registry environment `name` from Rust alone: `reset(Some(seed))`, then `actions` in turn
/// (an ended episode is reset unseeded before the next action). Returns the reset observation and
/// one `(obs, reward, terminated, truncated)` per action, for tests that set Python beside Rust.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn rust_rollout(
    py: Python<'_>,
    name: &str,
    config_json: &str,
    seed: u64,
    actions: Vec<i64>,
) -> PyResult<(Vec<f32>, Vec<(Vec<f32>, f64, bool, bool)>)> {
    let out = py.detach(|| {
        guard(|| {
            let cfg = parse_config(config_json)?;
            let mut env = envs::make(name, &cfg, 0)?;
            let n = n_actions(&env.action_space())?;
            let first = env.reset(Some(seed))?;
            let mut steps = Vec::with_capacity(actions.len());
            let mut done = false;
            for &a in &actions {
                if done {
                    env.reset(None)?;
                }
                let s = env.step(action_index(a, n)?)?;
                done = s.terminated || s.truncated;
                steps.push((s.obs, s.reward, s.terminated, s.truncated));
            }
            Ok((first, steps))
        })
    })?;
    Ok(out)
}

/// The registered names with their one-line summaries and default configurations (JSON).
#[pyfunction]
fn registry() -> Vec<(&'static str, &'static str, String)> {
    envs::ENVS.iter().map(|e| (e.name, e.summary, e.defaults().to_string())).collect()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_function(wrap_pyfunction!(rust_step_seconds, m)?)?;
    m.add_function(wrap_pyfunction!(registry, m)?)?;
    m.add_function(wrap_pyfunction!(rust_rollout, m)?)?;
    Ok(())
}
