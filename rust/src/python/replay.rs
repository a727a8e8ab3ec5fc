use super::convert::{
    bools, check_shape, contiguous, count, floats_f64, integer, ints_i64, parse_seed, real, typed, zero_copy,
};
use crate::replay::{ReplayConfig, ReplayState, SequenceReplay};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::prelude::*;
use numpy::{Element, PyArray1};
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyValueError};
use std::sync::{Mutex, MutexGuard};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Version of the `state_dict` layout, checked on load.
const STATE_FORMAT: i64 = 1;

/// Prioritized replay of (H+1)-state windows of single env trajectories.
///
/// `capacity` counts stored env-steps over all envs (each env keeps
/// `capacity // num_envs`). See the module documentation of `skoop._native`.
///
/// One buffer may be used from several Python threads (a rollout adding while
/// a learner samples): calls take turns on a lock. No call holds it while it
/// waits for the GIL (the long ones take it with the GIL released, the short
/// ones never release the GIL), so two threads cannot wait on each other.
#[pyclass(name = "SequenceReplay", module = "skoop._native", frozen)]
pub struct PySequenceReplay {
    config: ReplayConfig,
    buf: Mutex<SequenceReplay>,
}

impl PySequenceReplay {
    fn wrap(buf: SequenceReplay) -> Self {
        Self { config: *buf.config(), buf: Mutex::new(buf) }
    }

    /// The buffer, for a short read or write with the GIL held. (A panic cannot
    /// reach here across the FFI boundary, but a poisoned lock is refused.)
    fn lock(&self) -> PyResult<MutexGuard<'_, SequenceReplay>> {
        self.buf.lock().map_err(|_| PyRuntimeError::new_err("SequenceReplay is unusable: a call on it failed midway"))
    }

    /// `f` on the buffer with the GIL released: the lock is taken and given back
    /// inside, so no thread ever holds it while waiting for the GIL.
    fn detached<T: Send>(&self, py: Python<'_>, f: impl FnOnce(&mut SequenceReplay) -> T + Send) -> PyResult<T> {
        py.detach(|| self.lock().map(|mut b| f(&mut b)))
    }
}

/// The prioritization exponent and the priority floor when not given (the PER paper's alpha).
const DEFAULT_ALPHA: f64 = 0.6;
const DEFAULT_EPS: f64 = 1e-6;

#[pymethods]
impl PySequenceReplay {
    #[new]
    #[pyo3(signature = (capacity, num_envs, state_dim, action_dim, horizon, alpha=None, eps=None))]
    #[pyo3(text_signature = "(capacity, num_envs, state_dim, action_dim, horizon, alpha=0.6, eps=1e-6)")]
    fn new(
        capacity: &Bound<'_, PyAny>,
        num_envs: &Bound<'_, PyAny>,
        state_dim: &Bound<'_, PyAny>,
        action_dim: &Bound<'_, PyAny>,
        horizon: &Bound<'_, PyAny>,
        alpha: Option<&Bound<'_, PyAny>>,
        eps: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let cfg = ReplayConfig {
            capacity: count("capacity", capacity, 1)?,
            num_envs: count("num_envs", num_envs, 1)?,
            state_dim: count("state_dim", state_dim, 1)?,
            action_dim: count("action_dim", action_dim, 1)?,
            horizon: count("horizon", horizon, 1)?,
            alpha: alpha.map_or(Ok(DEFAULT_ALPHA), |v| real("alpha", v))?,
            eps: eps.map_or(Ok(DEFAULT_EPS), |v| real("eps", v))?,
        };
        Ok(Self::wrap(SequenceReplay::new(cfg)?))
    }

    /// Appends one env-step of all envs: states float32[num_envs, state_dim],
    /// actions float32[num_envs, action_dim] (the action taken in each state),
    /// episode_starts bool[num_envs] (True where the state begins an episode).
    /// All three are numpy arrays of exactly these dtypes, borrowed without a
    /// copy; anything else is refused with a message saying what to pass.
    fn add(
        &self,
        py: Python<'_>,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        episode_starts: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let c = self.config;
        let s = zero_copy::<f32>(states, "states", "float32")?;
        check_shape("states", s.shape(), &[Some(c.num_envs), Some(c.state_dim)])?;
        let a = zero_copy::<f32>(actions, "actions", "float32")?;
        check_shape("actions", a.shape(), &[Some(c.num_envs), Some(c.action_dim)])?;
        let (e, e_shape) = bools(episode_starts, "episode_starts", true)?;
        check_shape("episode_starts", &e_shape, &[Some(c.num_envs)])?;
        let (s, a) = (contiguous(&s, "states")?, contiguous(&a, "actions")?);
        self.detached(py, |buf| buf.add(&s, &a, &e))??;
        Ok(())
    }

    /// A prioritized minibatch: dict(states float32[B, H+1, d], actions
    /// float32[B, H, m], weights float32[B], ids int64[B]). The weights are
    /// (N P(i))^-beta normalised by their maximum in the batch.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        batch_size: &Bound<'py, PyAny>,
        beta: &Bound<'py, PyAny>,
        seed: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let batch_size = count("batch_size", batch_size, 1)?;
        let beta = real("beta", beta)?;
        let seed = parse_seed(seed)?;
        let b = self.detached(py, |buf| buf.sample(batch_size, beta, seed))??;
        let c = self.config;
        let (h, d, m) = (c.horizon, c.state_dim, c.action_dim);
        let out = PyDict::new(py);
        out.set_item("states", Array3::from_shape_vec((batch_size, h + 1, d), b.states).map_err(shape_bug)?.into_pyarray(py))?;
        out.set_item("actions", Array3::from_shape_vec((batch_size, h, m), b.actions).map_err(shape_bug)?.into_pyarray(py))?;
        out.set_item("weights", PyArray1::from_vec(py, b.weights))?;
        out.set_item("ids", PyArray1::from_vec(py, b.ids))?;
        Ok(out)
    }

    /// Sets priority (loss + eps)^alpha per window id (integers[k], reals[k]:
    /// array-likes that convert exactly to int64 and float64).
    /// Returns how many were written: ids of windows overwritten since they
    /// were sampled are skipped.
    fn update_priorities(&self, ids: &Bound<'_, PyAny>, losses: &Bound<'_, PyAny>) -> PyResult<usize> {
        let (ids, ids_shape) = ints_i64(ids, "ids")?;
        check_shape("ids", &ids_shape, &[None])?;
        let (losses, shape) = floats_f64(losses, "losses")?;
        check_shape("losses", &shape, &[Some(ids.len())])?;
        Ok(self.lock()?.update_priorities(&ids, &losses)?)
    }

    fn __len__(&self) -> PyResult<usize> {
        Ok(self.lock()?.len())
    }

    #[getter]
    fn capacity(&self) -> usize {
        self.config.capacity
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.config.num_envs
    }
    #[getter]
    fn state_dim(&self) -> usize {
        self.config.state_dim
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.config.action_dim
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.config.horizon
    }
    #[getter]
    fn alpha(&self) -> f64 {
        self.config.alpha
    }
    #[getter]
    fn eps(&self) -> f64 {
        self.config.eps
    }
    /// Env-steps appended so far (all envs at once count as one).
    #[getter]
    fn steps_added(&self) -> PyResult<u64> {
        Ok(self.lock()?.steps_added())
    }
    #[getter]
    fn slots_per_env(&self) -> PyResult<usize> {
        Ok(self.lock()?.slots_per_env())
    }
    #[getter]
    fn total_priority(&self) -> PyResult<f64> {
        Ok(self.lock()?.total_priority())
    }
    /// The priority the next new window will get (the current maximum).
    #[getter]
    fn new_window_priority(&self) -> PyResult<f64> {
        Ok(self.lock()?.new_window_priority())
    }

    /// The full state as a dict of numbers and numpy arrays, for checkpoints.
    fn state_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (st, s) = self.detached(py, |buf| (buf.state(), buf.slots_per_env()))?;
        let c = st.config;
        let n = c.num_envs;
        let d = PyDict::new(py);
        d.set_item("format", STATE_FORMAT)?;
        d.set_item("capacity", c.capacity)?;
        d.set_item("num_envs", n)?;
        d.set_item("state_dim", c.state_dim)?;
        d.set_item("action_dim", c.action_dim)?;
        d.set_item("horizon", c.horizon)?;
        d.set_item("alpha", c.alpha)?;
        d.set_item("eps", c.eps)?;
        d.set_item("steps_added", st.steps_added)?;
        d.set_item("states", Array3::from_shape_vec((s, n, c.state_dim), st.states).map_err(shape_bug)?.into_pyarray(py))?;
        d.set_item("actions", Array3::from_shape_vec((s, n, c.action_dim), st.actions).map_err(shape_bug)?.into_pyarray(py))?;
        d.set_item("episode_starts", Array2::from_shape_vec((s, n), st.episode_starts).map_err(shape_bug)?.into_pyarray(py))?;
        d.set_item("steps_in_episode", Array1::from_vec(st.steps_in_episode).into_pyarray(py))?;
        d.set_item("priorities", Array1::from_vec(st.priorities).into_pyarray(py))?;
        d.set_item("valid", Array1::from_vec(st.valid).into_pyarray(py))?;
        Ok(d)
    }

    /// Rebuilds a buffer from `state_dict()`'s output, checking its consistency.
    #[staticmethod]
    fn from_state_dict(state: &Bound<'_, PyDict>) -> PyResult<Self> {
        let format = integer_item(state, "format")?;
        if format != i128::from(STATE_FORMAT) {
            return Err(PyValueError::new_err(format!(
                "replay state has format {format}; this version reads format {STATE_FORMAT}"
            )));
        }
        let config = ReplayConfig {
            capacity: count_item(state, "capacity")?,
            num_envs: count_item(state, "num_envs")?,
            state_dim: count_item(state, "state_dim")?,
            action_dim: count_item(state, "action_dim")?,
            horizon: count_item(state, "horizon")?,
            alpha: real_item(state, "alpha")?,
            eps: real_item(state, "eps")?,
        };
        config.validate()?;
        let (s, n) = (config.slots(), config.num_envs);
        let st = ReplayState {
            config,
            steps_added: count_item(state, "steps_added")? as u64,
            states: flat::<f32>(state, "states", "float32", &[s, n, config.state_dim])?,
            actions: flat::<f32>(state, "actions", "float32", &[s, n, config.action_dim])?,
            episode_starts: flat_bools(state, "episode_starts", &[s, n])?,
            steps_in_episode: flat::<u64>(state, "steps_in_episode", "uint64", &[n])?,
            priorities: flat::<f64>(state, "priorities", "float64", &[s * n])?,
            valid: flat_bools(state, "valid", &[s * n])?,
        };
        Ok(Self::wrap(SequenceReplay::from_state(st)?))
    }

    /// Pickling (and so torch.save) goes through `state_dict`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyDict>,))> {
        let ctor = slf.get_type().getattr("from_state_dict")?;
        Ok((ctor, (slf.get().state_dict(slf.py())?,)))
    }

    fn __repr__(&self) -> PyResult<String> {
        let c = self.config;
        let buf = self.lock()?;
        Ok(format!(
            "SequenceReplay(capacity={}, num_envs={}, state_dim={}, action_dim={}, horizon={}, \
             alpha={}, eps={}; {} windows, {} steps added)",
            c.capacity, c.num_envs, c.state_dim, c.action_dim, c.horizon, c.alpha, c.eps,
            buf.len(), buf.steps_added()
        ))
    }
}

/// How an error names the state's field `key`.
fn field(key: &str) -> String {
    format!("replay state '{key}'")
}

fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| PyKeyError::new_err(format!("replay state is missing the key '{key}'")))
}

/// A count field of the state (0 allowed: `validate` judges each field).
fn count_item(d: &Bound<'_, PyDict>, key: &str) -> PyResult<usize> {
    count(&field(key), &item(d, key)?, 0)
}

fn integer_item(d: &Bound<'_, PyDict>, key: &str) -> PyResult<i128> {
    integer(&field(key), &item(d, key)?)
}

fn real_item(d: &Bound<'_, PyDict>, key: &str) -> PyResult<f64> {
    real(&field(key), &item(d, key)?)
}

fn flat<T: Element + Clone>(d: &Bound<'_, PyDict>, key: &str, dtype: &str, shape: &[usize]) -> PyResult<Vec<T>> {
    let obj = item(d, key)?;
    let name = field(key);
    let a = typed::<T>(&obj, &name, dtype)?;
    let expected: Vec<Option<usize>> = shape.iter().map(|&v| Some(v)).collect();
    check_shape(&name, a.shape(), &expected)?;
    Ok(contiguous(&a, &name)?.into_owned())
}

fn flat_bools(d: &Bound<'_, PyDict>, key: &str, shape: &[usize]) -> PyResult<Vec<bool>> {
    let name = field(key);
    let (values, got) = bools(&item(d, key)?, &name, false)?;
    let expected: Vec<Option<usize>> = shape.iter().map(|&v| Some(v)).collect();
    check_shape(&name, &got, &expected)?;
    Ok(values)
}

fn shape_bug(e: impl std::fmt::Display) -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err(format!("internal shape error: {e}"))
}
