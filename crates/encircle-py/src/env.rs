//! `EnvBatch`: the RL layer of the engine, writing its outputs straight into persistent numpy
//! buffers.

use std::sync::{Mutex, MutexGuard, TryLockError};

use encircle_core::env::config::{AutoReset, EnvConfig, RunOptions};
use encircle_core::env::{EnvBatch, OutputRole, Outputs, OUTPUTS};
use encircle_core::EncircleError;
use numpy::{
    IntoPyArray, PyArray2, PyArray3, PyArrayMethods, PyReadwriteArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList, PyTuple};
use pythonize::pythonize;

use crate::config::{build, config_or_none, PyEnvConfig};
use crate::convert::{arg, snapshot_data};
use crate::error::{
    concurrent_use_error, detached, detached_interruptible, internal_error, read_only_buffer_error,
    PyEncircleError, PyEncircleResult,
};
use crate::params::PyGuidanceParams;
use crate::scenario::PyScenario;

/// The dimension of an output's numpy array.
macro_rules! output_dim {
    (PerPursuer) => {
        numpy::Ix2
    };
    (PerEnv) => {
        numpy::Ix1
    };
    (PerObservation) => {
        numpy::Ix3
    };
}

/// The shape of an output's numpy array for `e` environments, `n` pursuers and observations
/// of length `d`.
macro_rules! output_shape {
    (PerPursuer, $e:expr, $n:expr, $d:expr) => {
        [$e, $n]
    };
    (PerEnv, $e:expr, $n:expr, $d:expr) => {
        [$e]
    };
    (PerObservation, $e:expr, $n:expr, $d:expr) => {
        [$e, $n, $d]
    };
}

/// The class with one numpy buffer and getter per output of the core's table, and the
/// buffers borrowed as the core's [`Outputs`] (`encircle_core::for_each_output!` hands the
/// outputs in).
macro_rules! env_batch_class {
    ($($name:ident: $ty:ty, $shape:ident, $doc:expr;)+) => {
        /// E environments of n pursuers as one RL environment (see `encircle.BatchEnv` for the
        /// documented Python API). Outputs are attributes holding numpy arrays that every
        /// `reset` and `step` overwrites in place (`output_names()` lists them).
        ///
        /// Frozen, with the engine behind a lock that every call holds to its end (also while
        /// the GIL is released): a call from a second thread meanwhile gets
        /// `ConcurrentUseError` at once, where a mutable pyclass would raise pyo3's untyped
        /// "Already borrowed".
        #[pyclass(name = "EnvBatch", module = "encircle._native", frozen)]
        pub struct PyEnvBatch {
            engine: Mutex<Engine>,
            /// (E, n, 3) states, filled when `states()` is called.
            states: Py<PyArray3<f64>>,
            $(
                #[doc = $doc]
                #[pyo3(get)]
                $name: Py<numpy::PyArray<$ty, output_dim!($shape)>>,
            )+
        }

        /// The numpy buffers borrowed for writing, for the duration of one call.
        struct Borrowed<'py> {
            $( $name: PyReadwriteArray<'py, $ty, output_dim!($shape)>, )+
        }

        impl PyEnvBatch {
            /// A batch built for `inner`, with fresh output buffers handed to Python once and
            /// overwritten in place by every reset and step.
            fn wrap(py: Python<'_>, inner: EnvBatch) -> Self {
                let (e, n, d) = (inner.num_envs(), inner.num_pursuers(), inner.obs_dim());
                let actions = vec![0.0; e * n];
                Self {
                    engine: Mutex::new(Engine { inner, actions }),
                    states: PyArray3::zeros(py, [e, n, 3], false).unbind(),
                    $(
                        $name: numpy::PyArray::zeros(py, output_shape!($shape, e, n, d), false)
                            .unbind(),
                    )+
                }
            }

            /// The output buffers borrowed for writing.
            fn borrow<'py>(&self, py: Python<'py>) -> PyResult<Borrowed<'py>> {
                Ok(Borrowed { $( $name: writable(py, &self.$name, stringify!($name))?, )+ })
            }
        }

        impl Borrowed<'_> {
            /// The buffers as the core's output slices (they are C-contiguous: we made them).
            fn outputs(&mut self) -> PyResult<Outputs<'_>> {
                Ok(Outputs { $( $name: self.$name.as_slice_mut()?, )+ })
            }
        }
    };
}

encircle_core::for_each_output!(env_batch_class);

/// Output buffer `name` borrowed for writing. A caller that set `flags.writeable = False` on
/// it gets `ConfigError` rather than its writeability back: the flag says the caller relies
/// on the array not changing, which the next call would break behind its back.
fn writable<'py, T: numpy::Element, D: numpy::ndarray::Dimension>(
    py: Python<'py>,
    array: &Py<numpy::PyArray<T, D>>,
    name: &str,
) -> PyResult<PyReadwriteArray<'py, T, D>> {
    array.bind(py).try_readwrite().map_err(|e| match e {
        numpy::BorrowError::NotWriteable => read_only_buffer_error(name),
        // Only this type borrows the buffers, under the engine's lock: no other borrow exists.
        e => internal_error(&format!("output buffer `{name}`: {e}")),
    })
}

/// What a call reads or changes besides the numpy buffers: the engine and the persistent
/// action buffer.
struct Engine {
    inner: EnvBatch,
    actions: Vec<f64>,
}

impl PyEnvBatch {
    /// The engine, for the duration of one call.
    fn engine(&self) -> PyResult<MutexGuard<'_, Engine>> {
        match self.engine.try_lock() {
            Ok(guard) => Ok(guard),
            Err(TryLockError::WouldBlock) => Err(concurrent_use_error("EnvBatch")),
            // Panics are caught inside the calls, so only a bug in the binding gets here.
            Err(TryLockError::Poisoned(_)) => Err(internal_error(
                "an earlier call on this EnvBatch panicked; its state is unknown",
            )),
        }
    }

    /// Restores `data` into this batch and its buffers.
    fn restore_from(&self, py: Python<'_>, data: &[u8]) -> PyResult<()> {
        let mut engine = self.engine()?;
        let mut borrowed = self.borrow(py)?;
        let mut out = borrowed.outputs()?;
        let inner = &mut engine.inner;
        detached(py, move || inner.restore(data, &mut out))
    }
}

fn env_index(inner: &EnvBatch, env: usize) -> PyEncircleResult<usize> {
    if env < inner.num_envs() {
        Ok(env)
    } else {
        Err(EncircleError::invalid(
            "env",
            env,
            &format!("must be < num_envs = {}", inner.num_envs()),
        )
        .into())
    }
}

fn parse_seeds(
    seed: Option<&Bound<'_, PyAny>>,
    envs: usize,
) -> PyEncircleResult<Vec<Option<(u64, u64)>>> {
    let Some(s) = seed else {
        return Ok(vec![None; envs]);
    };
    if let Ok(base) = s.extract::<u64>() {
        return Ok((0..envs).map(|e| Some((base, e as u64))).collect());
    }
    let list: Vec<u64> = s.extract().map_err(|_| {
        EncircleError::invalid(
            "seed",
            s.repr().map_or("?".into(), |r| r.to_string()),
            "must be None, a non-negative int or a list of them",
        )
    })?;
    if list.len() != envs {
        return Err(EncircleError::ShapeMismatch {
            name: "seed".into(),
            expected: format!("{envs} seeds"),
            got: format!("{}", list.len()),
        }
        .into());
    }
    Ok(list.into_iter().map(|s| Some((s, 0))).collect())
}

#[pymethods]
impl PyEnvBatch {
    /// `EnvBatch(num_envs, config=None, *, threads=None, autoreset_mode=None, **changes)`:
    /// `config` (an `EnvConfig`, default the defaults) with the keywords of `EnvConfig` in
    /// `changes` applied; `threads` (0 = all cores) and `autoreset_mode` ("same-step" or
    /// "disabled") say how the batch runs.
    #[new]
    #[pyo3(signature = (num_envs, config=None, *, threads=None, autoreset_mode=None, **changes))]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = arg::num_envs)] num_envs: usize,
        #[pyo3(from_py_with = config_or_none)] config: Option<EnvConfig>,
        #[pyo3(from_py_with = arg::threads)] threads: Option<usize>,
        #[pyo3(from_py_with = arg::autoreset_mode)] autoreset_mode: Option<String>,
        changes: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let config = build(py, "EnvBatch", &config.unwrap_or_default(), changes)?;
        let defaults = RunOptions::default();
        let options = RunOptions {
            threads: threads.unwrap_or(defaults.threads),
            autoreset: match autoreset_mode {
                Some(name) => AutoReset::parse(&name).map_err(PyEncircleError)?,
                None => defaults.autoreset,
            },
        };
        let inner = EnvBatch::new(num_envs, config, options).map_err(PyEncircleError)?;
        Ok(Self::wrap(py, inner))
    }

    /// The state of every environment mid-episode as bytes: worlds, clocks, random streams,
    /// metrics, episode flags, the last outputs and the configuration (a versioned format).
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let engine = self.engine()?;
        let mut borrowed = self.borrow(py)?;
        let out = borrowed.outputs()?;
        let inner = &engine.inner;
        let bytes = detached(py, move || inner.snapshot(&out))?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Puts every environment and output back into the state `data` (from `snapshot`) was
    /// taken in. `SnapshotError` says what does not fit (another configuration, batch size
    /// or autoreset mode, another format version, corrupt bytes); then nothing changes.
    fn restore(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = snapshot_data)] data: &[u8],
    ) -> PyResult<()> {
        self.restore_from(py, data)
    }

    /// A new batch in the state of `data` (from `snapshot`), with its configuration and run
    /// options; `threads` overrides the worker threads it ran with.
    #[staticmethod]
    #[pyo3(signature = (data, *, threads=None))]
    fn from_snapshot(
        py: Python<'_>,
        #[pyo3(from_py_with = snapshot_data)] data: &[u8],
        #[pyo3(from_py_with = arg::threads)] threads: Option<usize>,
    ) -> PyResult<Self> {
        let setup = EnvBatch::snapshot_setup(data).map_err(PyEncircleError)?;
        let options = RunOptions {
            threads: threads.unwrap_or(setup.options.threads),
            ..setup.options
        };
        let inner =
            EnvBatch::new(setup.num_envs, setup.config, options).map_err(PyEncircleError)?;
        let batch = Self::wrap(py, inner);
        batch.restore_from(py, data)?;
        Ok(batch)
    }

    /// Pickling and `copy.deepcopy` keep the episodes: `from_snapshot(snapshot())`.
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let data = slf.get().snapshot(py)?;
        let rebuild = slf.get_type().getattr("from_snapshot")?;
        Ok((rebuild, PyTuple::new(py, [data])?))
    }

    /// Resets every environment. `seed`: None (continue each stream), an int s (environment
    /// e uses stream (s, e)) or one int per environment (environment e uses (seed[e], 0)).
    #[pyo3(signature = (seed=None))]
    fn reset(&self, py: Python<'_>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let mut engine = self.engine()?;
        let seeds = parse_seeds(seed, engine.inner.num_envs())?;
        let mut borrowed = self.borrow(py)?;
        let mut out = borrowed.outputs()?;
        let inner = &mut engine.inner;
        // One environment's reset is bounded (`limits::MAX_PURSUERS`): Ctrl-C is answered
        // between two.
        detached_interruptible(py, move |check| {
            for (e, s) in seeds.into_iter().enumerate() {
                if e > 0 {
                    check(e)?;
                }
                inner.reset_env(e, s, &mut out)?;
            }
            Ok(())
        })
    }

    /// Resets environment `env` alone (stream (seed, 0) when `seed` is given).
    #[pyo3(signature = (env, seed=None))]
    fn reset_env(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = arg::env)] env: usize,
        #[pyo3(from_py_with = arg::seed_or_none)] seed: Option<u64>,
    ) -> PyResult<()> {
        let mut engine = self.engine()?;
        let env = env_index(&engine.inner, env)?;
        let mut borrowed = self.borrow(py)?;
        let mut out = borrowed.outputs()?;
        let inner = &mut engine.inner;
        detached(py, move || {
            inner.reset_env(env, seed.map(|s| (s, 0)), &mut out)
        })
    }

    /// One decision: `actions` is an (num_envs, n_pursuers) array in [-1, 1] (or None for
    /// all zeros); entries of analytic or finished pursuers are ignored. Ctrl-C interrupts a
    /// long decision between chunks of physics steps; the batch must then be reset.
    #[pyo3(signature = (actions=None))]
    fn step(&self, py: Python<'_>, actions: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let mut engine = self.engine()?;
        let (envs, n) = (engine.inner.num_envs(), engine.inner.num_pursuers());
        let given = match actions {
            None => false,
            Some(a) => {
                let array = a
                    .extract::<numpy::PyArrayLikeDyn<'_, f64, numpy::AllowTypeChange>>()
                    .map_err(|_| {
                        PyEncircleError(EncircleError::invalid(
                            "actions",
                            a.repr().map_or("?".into(), |r| r.to_string()),
                            "must be an array of numbers",
                        ))
                    })?;
                if array.shape() != [envs, n] {
                    return Err(PyEncircleError(EncircleError::ShapeMismatch {
                        name: "actions".into(),
                        expected: format!("({envs}, {n})"),
                        got: format!("{:?}", array.shape()),
                    })
                    .into());
                }
                // A persistent buffer: the step allocates nothing.
                for (slot, &value) in engine.actions.iter_mut().zip(array.as_array().iter()) {
                    *slot = value;
                }
                true
            }
        };
        let mut borrowed = self.borrow(py)?;
        let mut out = borrowed.outputs()?;
        let Engine { inner, actions } = &mut *engine;
        let buffer = &*actions;
        detached_interruptible(py, move |check| {
            inner.step_with(given.then_some(&buffer[..]), &mut out, check)
        })
    }

    /// (num_envs, n, 3) pursuer states now: x [m], y [m], heading [rad]. A persistent buffer,
    /// refilled by each call.
    fn states(&self, py: Python<'_>) -> PyResult<Py<PyArray3<f64>>> {
        let engine = self.engine()?;
        let mut array = writable(py, &self.states, "states()")?;
        let flat = array.as_slice_mut()?;
        for (w, rows) in engine
            .inner
            .sim()
            .worlds()
            .iter()
            .zip(flat.chunks_exact_mut(3 * engine.inner.num_pursuers()))
        {
            for (i, row) in rows.chunks_exact_mut(3).enumerate() {
                row.copy_from_slice(&[w.x()[i], w.y()[i], w.heading()[i]]);
            }
        }
        Ok(self.states.clone_ref(py))
    }

    /// Target position [m] of environment `env`.
    fn target(&self, #[pyo3(from_py_with = arg::env)] env: usize) -> PyResult<(f64, f64)> {
        let engine = self.engine()?;
        let t = engine
            .inner
            .sim()
            .world(env_index(&engine.inner, env)?)
            .target();
        Ok((t.x, t.y))
    }

    /// (m, 3) obstacles of environment `env` now: centre x [m], y [m] and radius [m]
    /// (m = 0 without obstacles).
    fn obstacles<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::env)] env: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let engine = self.engine()?;
        let world = engine.inner.sim().world(env_index(&engine.inner, env)?);
        let flat: Vec<f64> = world
            .obstacles()
            .iter()
            .flat_map(|o| {
                let disc = o.at(world.time());
                [disc.x, disc.y, disc.radius]
            })
            .collect();
        flat.into_pyarray(py).reshape([world.obstacles().len(), 3])
    }

    /// Which pursuers of environment `env` are in the simulation (not terminated).
    fn active(&self, #[pyo3(from_py_with = arg::env)] env: usize) -> PyResult<Vec<bool>> {
        let engine = self.engine()?;
        Ok(engine
            .inner
            .sim()
            .world(env_index(&engine.inner, env)?)
            .active()
            .to_vec())
    }

    /// Whether pursuers join or leave mid-episode (the configuration has a schedule).
    #[getter]
    fn has_schedule(&self) -> PyResult<bool> {
        let engine = self.engine()?;
        Ok(engine.inner.settings().schedule.is_some())
    }

    /// Which pursuers of environment `env` a `leave` event of the schedule removed in this
    /// episode (all false without a schedule).
    fn left(&self, #[pyo3(from_py_with = arg::env)] env: usize) -> PyResult<Vec<bool>> {
        let engine = self.engine()?;
        let n = engine.inner.num_pursuers();
        let world = engine.inner.sim().world(env_index(&engine.inner, env)?);
        let left = world.schedule().left();
        Ok(if left.is_empty() {
            vec![false; n]
        } else {
            left.to_vec()
        })
    }

    /// How many pursuers of environment `env` have entered the scene: the first this many
    /// (n without a schedule; the schedule's joiners follow the scenario's pursuers).
    fn entered(&self, #[pyo3(from_py_with = arg::env)] env: usize) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine
            .inner
            .sim()
            .world(env_index(&engine.inner, env)?)
            .schedule()
            .entered())
    }

    /// Whether a `join` event of the schedule has yet to act in environment `env` (the
    /// episode goes on until then even with no pursuer alive).
    fn joins_pending(&self, #[pyo3(from_py_with = arg::env)] env: usize) -> PyResult<bool> {
        let engine = self.engine()?;
        let world = engine.inner.sim().world(env_index(&engine.inner, env)?);
        Ok(world
            .schedule()
            .joins_pending(engine.inner.settings().schedule.as_ref()))
    }

    /// Episode metrics of environment `env` so far, as a dict (SI units; an unreached
    /// minimum distance is inf, absent times are None).
    fn summary<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::env)] env: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let engine = self.engine()?;
        let summary = engine.inner.summary(env).map_err(PyEncircleError)?;
        Ok(pythonize(py, &summary)?)
    }

    /// Episode metrics of every environment so far, columnar: a dict of (num_envs,) numpy
    /// arrays, one per metric of `summary` (absent times are NaN; `reenclose_times` is
    /// (num_envs, events)).
    fn summaries<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let engine = self.engine()?;
        let rows = (0..engine.inner.num_envs())
            .map(|e| {
                Ok(pythonize(
                    py,
                    &engine.inner.summary(e).map_err(PyEncircleError)?,
                )?)
            })
            .collect::<PyResult<Vec<_>>>()?;
        let columns = PyDict::new(py);
        let numpy = py.import("numpy")?;
        let nan = f64::NAN.into_pyobject(py)?;
        if let Some(first) = rows.first() {
            for key in first.cast::<PyDict>()?.keys() {
                let values = rows
                    .iter()
                    .map(|row| {
                        let v = row.get_item(&key)?;
                        let absent_nan = |v: Bound<'py, PyAny>| {
                            if v.is_none() {
                                nan.clone().into_any()
                            } else {
                                v
                            }
                        };
                        Ok(match v.cast::<PyList>() {
                            // Per-event times: a row of floats, NaN where absent.
                            Ok(list) => PyList::new(py, list.iter().map(absent_nan))?.into_any(),
                            Err(_) => absent_nan(v),
                        })
                    })
                    .collect::<PyResult<Vec<_>>>()?;
                columns.set_item(
                    &key,
                    numpy.call_method1("asarray", (PyList::new(py, values)?,))?,
                )?;
            }
        }
        Ok(columns)
    }

    /// The configuration as given.
    #[getter]
    fn config(&self) -> PyResult<PyEnvConfig> {
        let engine = self.engine()?;
        Ok(PyEnvConfig(engine.inner.config().clone()))
    }
    #[getter]
    fn num_envs(&self) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine.inner.num_envs())
    }
    #[getter]
    fn n_pursuers(&self) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine.inner.num_pursuers())
    }
    #[getter]
    fn obs_dim(&self) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine.inner.obs_dim())
    }
    /// Physics steps per decision.
    #[getter]
    fn substeps(&self) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine.inner.episode().substeps)
    }
    /// Decisions per episode.
    #[getter]
    fn max_steps(&self) -> PyResult<u32> {
        let engine = self.engine()?;
        Ok(engine.inner.episode().max_steps)
    }
    /// Decisions taken in each environment's current episode.
    #[getter]
    fn elapsed(&self) -> PyResult<Vec<u32>> {
        let engine = self.engine()?;
        Ok(engine.inner.elapsed().to_vec())
    }
    /// Physics step [s].
    #[getter]
    fn dt(&self) -> PyResult<f64> {
        let engine = self.engine()?;
        Ok(engine.inner.settings().dt())
    }
    /// The law's parameters in effect.
    #[getter]
    fn params(&self) -> PyResult<PyGuidanceParams> {
        let engine = self.engine()?;
        Ok(PyGuidanceParams(*engine.inner.settings().params()))
    }
    /// The scenario that runs (`n_pursuers`, `params` and `dt` applied).
    #[getter]
    fn scenario(&self) -> PyResult<PyScenario> {
        let engine = self.engine()?;
        Ok(PyScenario(engine.inner.settings().scenario.clone()))
    }
    /// [m]
    #[getter]
    fn collision_radius(&self) -> PyResult<f64> {
        let engine = self.engine()?;
        Ok(engine.inner.config().collision_radius)
    }
    /// Worker threads (0 = all cores).
    #[getter]
    fn threads(&self) -> PyResult<usize> {
        let engine = self.engine()?;
        Ok(engine.inner.options().threads)
    }
    /// "same-step" or "disabled".
    #[getter]
    fn autoreset_mode(&self) -> PyResult<&'static str> {
        let engine = self.engine()?;
        Ok(engine.inner.options().autoreset.name())
    }
    /// Control mode of each pursuer.
    #[getter]
    fn control(&self) -> PyResult<Vec<&'static str>> {
        let engine = self.engine()?;
        Ok(engine
            .inner
            .settings()
            .control
            .iter()
            .map(|m| m.name())
            .collect())
    }

    /// The names of the output arrays (attributes of the same names), in the core's table
    /// order; with `role`, only those of that role: "step" (returned by a step: obs, rewards,
    /// terminated, truncated), "info" (per-pursuer diagnostics, in the infos of `BatchEnv` and
    /// of every PettingZoo agent) or "episode" (the batch's episode bookkeeping, in `BatchEnv`'s
    /// infos).
    #[staticmethod]
    #[pyo3(signature = (role=None))]
    fn output_names(role: Option<&str>) -> PyEncircleResult<Vec<&'static str>> {
        if let Some(r) = role.filter(|r| !OutputRole::NAMES.contains(r)) {
            return Err(EncircleError::invalid(
                "role",
                format!("{r:?}"),
                &format!("must be None or one of {:?}", OutputRole::NAMES),
            )
            .into());
        }
        Ok(OUTPUTS
            .iter()
            .filter(|o| role.is_none_or(|r| o.role.name() == r))
            .map(|o| o.name)
            .collect())
    }
}
