//! `EnvBatch`: the RL layer of the engine, with its outputs in persistent numpy buffers.

use encircle_core::batch::{BatchConfig, ControlMode};
use encircle_core::env::{AutoReset, CollisionPolicy, EnvBatch, EnvConfig, RewardWeights};
use encircle_core::error::require_positive;
use encircle_core::neighbours::SearchMethod;
use encircle_core::scenario::Scenario;
use encircle_core::EncircleError;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::error::{detached, PyEncircleError, PyEncircleResult};
use crate::params::PyGuidanceParams;
use crate::scenario::PyScenario;

/// Output buffers handed to Python once and overwritten by every reset and step.
struct Buffers {
    obs: Py<PyArray3<f32>>,
    rewards: Py<PyArray2<f32>>,
    terminated: Py<PyArray2<bool>>,
    truncated: Py<PyArray2<bool>>,
    alive: Py<PyArray2<bool>>,
    collided: Py<PyArray2<bool>>,
    min_distance: Py<PyArray2<f64>>,
    accel: Py<PyArray2<f64>>,
    law_accel: Py<PyArray2<f64>>,
    reset_done: Py<PyArray1<bool>>,
    final_obs: Py<PyArray3<f32>>,
}

/// E environments of n pursuers as one RL environment (see `encircle.BatchEnv` for the
/// documented Python API). Outputs are attributes holding numpy arrays that every `reset` and
/// `step` overwrites in place.
#[pyclass(name = "EnvBatch", module = "encircle._native")]
pub struct PyEnvBatch {
    inner: EnvBatch,
    buffers: Buffers,
    scenario: PyScenario,
    control_names: Vec<&'static str>,
    actions: Vec<f64>,
}

fn parse_control(control: &Bound<'_, PyAny>, n: usize) -> PyEncircleResult<Vec<ControlMode>> {
    if let Ok(name) = control.extract::<String>() {
        return Ok(vec![ControlMode::parse(&name)?; n]);
    }
    let names: Vec<String> = control.extract().map_err(|_| {
        EncircleError::invalid(
            "control",
            control.repr().map_or("?".into(), |r| r.to_string()),
            "must be a string or a list of strings",
        )
    })?;
    if names.len() != n {
        return Err(EncircleError::ShapeMismatch {
            name: "control".into(),
            expected: format!("{n} entries, one per pursuer"),
            got: format!("{} entries", names.len()),
        }
        .into());
    }
    Ok(names
        .iter()
        .map(|s| ControlMode::parse(s))
        .collect::<Result<_, _>>()?)
}

/// How many `dt` fit in `interval`, which must be a whole multiple of it.
fn whole_steps(name: &str, interval: f64, dt: f64) -> PyEncircleResult<usize> {
    require_positive(name, interval)?;
    let steps = (interval / dt).round();
    if steps < 1.0 || ((steps * dt) - interval).abs() > 1e-9 * interval.max(1.0) {
        return Err(EncircleError::invalid(
            name,
            interval,
            &format!("must be a positive whole multiple of dt = {dt}"),
        )
        .into());
    }
    Ok(steps as usize)
}

fn control_name(mode: ControlMode) -> &'static str {
    ControlMode::NAMES[mode as usize]
}

impl Buffers {
    fn new(py: Python<'_>, e: usize, n: usize, d: usize) -> Self {
        Self {
            obs: PyArray3::zeros(py, [e, n, d], false).unbind(),
            rewards: PyArray2::zeros(py, [e, n], false).unbind(),
            terminated: PyArray2::zeros(py, [e, n], false).unbind(),
            truncated: PyArray2::zeros(py, [e, n], false).unbind(),
            alive: PyArray2::zeros(py, [e, n], false).unbind(),
            collided: PyArray2::zeros(py, [e, n], false).unbind(),
            min_distance: PyArray2::zeros(py, [e, n], false).unbind(),
            accel: PyArray2::zeros(py, [e, n], false).unbind(),
            law_accel: PyArray2::zeros(py, [e, n], false).unbind(),
            reset_done: PyArray1::zeros(py, e, false).unbind(),
            final_obs: PyArray3::zeros(py, [e, n, d], false).unbind(),
        }
    }

    /// Copies the engine's outputs into the numpy buffers.
    fn fill(&self, py: Python<'_>, env: &EnvBatch) -> PyResult<()> {
        fn copy<T: numpy::Element + Copy, D: numpy::ndarray::Dimension>(
            py: Python<'_>,
            dst: &Py<numpy::PyArray<T, D>>,
            src: &[T],
        ) -> PyResult<()> {
            dst.bind(py)
                .readwrite()
                .as_slice_mut()?
                .copy_from_slice(src);
            Ok(())
        }
        copy(py, &self.obs, &env.obs)?;
        copy(py, &self.rewards, &env.rewards)?;
        copy(py, &self.terminated, &env.terminated)?;
        copy(py, &self.truncated, &env.truncated)?;
        copy(py, &self.alive, &env.alive)?;
        copy(py, &self.collided, &env.collided)?;
        copy(py, &self.min_distance, &env.min_distance)?;
        copy(py, &self.accel, &env.accel)?;
        copy(py, &self.law_accel, &env.law_accel)?;
        copy(py, &self.reset_done, &env.reset_done)?;
        copy(py, &self.final_obs, &env.final_obs)
    }
}

#[pymethods]
impl PyEnvBatch {
    #[new]
    #[pyo3(signature = (
        num_envs, *, n_pursuers=None, scenario=None, control=None, params=None, residual_scale=10.0,
        decision_dt=0.25, dt=0.01, max_time=120.0, collision_radius=5.0, enclose_tolerance=2.0,
        neighbours=4, range_weight=1.0, collision_penalty=50.0, effort_weight=0.1,
        proximity_weight=0.0, proximity_radius=20.0,
        on_collision="terminate", autoreset_mode="same-step", threads=0
    ))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        n_pursuers: Option<usize>,
        scenario: Option<&Bound<'_, PyAny>>,
        control: Option<&Bound<'_, PyAny>>,
        params: Option<PyRef<'_, PyGuidanceParams>>,
        residual_scale: f64,
        decision_dt: f64,
        dt: f64,
        max_time: f64,
        collision_radius: f64,
        enclose_tolerance: f64,
        neighbours: usize,
        range_weight: f64,
        collision_penalty: f64,
        effort_weight: f64,
        proximity_weight: f64,
        proximity_radius: f64,
        on_collision: &str,
        autoreset_mode: &str,
        threads: usize,
    ) -> PyResult<Self> {
        let scenario = match scenario {
            None => Scenario::builtin("random-annulus").map_err(PyEncircleError)?,
            Some(s) => match s.cast::<PyScenario>() {
                Ok(obj) => obj.get().0.clone(),
                Err(_) => {
                    let name: String = s.extract().map_err(|_| {
                        PyEncircleError(EncircleError::invalid(
                            "scenario",
                            s.repr().map_or("?".into(), |r| r.to_string()),
                            "must be a Scenario, a built-in name or a TOML path",
                        ))
                    })?;
                    Scenario::load(&name).map_err(PyEncircleError)?
                }
            },
        };
        let scenario = match n_pursuers {
            Some(n) => scenario.with_num_pursuers(n).map_err(PyEncircleError)?,
            None => scenario,
        };
        let n = scenario.num_pursuers();
        let control = match control {
            Some(c) => parse_control(c, n)?,
            None => vec![ControlMode::Analytic; n],
        };
        let params = params.map_or(scenario.params, |p| p.0);
        require_positive("dt", dt).map_err(PyEncircleError)?;
        let substeps = whole_steps("decision_dt", decision_dt, dt)?;
        let max_steps = whole_steps("max_time", max_time, decision_dt)?;
        let max_steps = u32::try_from(max_steps).map_err(|_| {
            PyEncircleError(EncircleError::invalid(
                "max_time",
                max_time,
                "is too many decisions",
            ))
        })?;
        let config = EnvConfig {
            batch: BatchConfig {
                num_envs,
                params,
                dt,
                control: control.clone(),
                residual_scale,
                collision_radius,
                enclose_tolerance,
                search: SearchMethod::Auto,
                threads,
            },
            scenario: Scenario {
                params,
                dt,
                ..scenario.clone()
            },
            substeps,
            max_steps,
            neighbours,
            reward: RewardWeights {
                range: range_weight,
                collision: collision_penalty,
                effort: effort_weight,
                proximity: proximity_weight,
                proximity_radius,
            },
            on_collision: CollisionPolicy::parse(on_collision).map_err(PyEncircleError)?,
            autoreset: AutoReset::parse(autoreset_mode).map_err(PyEncircleError)?,
        };
        let inner = EnvBatch::new(config).map_err(PyEncircleError)?;
        let buffers = Buffers::new(py, num_envs, n, inner.obs_dim());
        Ok(Self {
            inner,
            buffers,
            scenario: PyScenario(scenario),
            control_names: control.into_iter().map(control_name).collect(),
            actions: Vec::with_capacity(num_envs * n),
        })
    }

    /// Resets every environment. `seed`: None (continue each stream), an int s (environment
    /// e uses stream (s, e)) or one int per environment (environment e uses (seed[e], 0)).
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let envs = self.inner.sim().num_envs();
        let seeds: Vec<Option<(u64, u64)>> = match seed {
            None => vec![None; envs],
            Some(s) => match s.extract::<u64>() {
                Ok(base) => (0..envs).map(|e| Some((base, e as u64))).collect(),
                Err(_) => {
                    let list: Vec<u64> = s.extract().map_err(|_| {
                        PyEncircleError(EncircleError::invalid(
                            "seed",
                            s.repr().map_or("?".into(), |r| r.to_string()),
                            "must be None, a non-negative int or a list of them",
                        ))
                    })?;
                    if list.len() != envs {
                        return Err(PyEncircleError(EncircleError::ShapeMismatch {
                            name: "seed".into(),
                            expected: format!("{envs} seeds"),
                            got: format!("{}", list.len()),
                        })
                        .into());
                    }
                    list.into_iter().map(|s| Some((s, 0))).collect()
                }
            },
        };
        let inner = &mut self.inner;
        detached(py, move || {
            for (e, s) in seeds.into_iter().enumerate() {
                inner.reset_env(e, s)?;
            }
            Ok(())
        })?;
        self.buffers.fill(py, &self.inner)
    }

    /// Resets environment `env` alone (stream (seed, 0) when `seed` is given).
    #[pyo3(signature = (env, seed=None))]
    fn reset_env(&mut self, py: Python<'_>, env: usize, seed: Option<u64>) -> PyResult<()> {
        if env >= self.inner.sim().num_envs() {
            return Err(PyEncircleError(EncircleError::invalid(
                "env",
                env,
                &format!("must be < num_envs = {}", self.inner.sim().num_envs()),
            ))
            .into());
        }
        self.inner
            .reset_env(env, seed.map(|s| (s, 0)))
            .map_err(PyEncircleError)?;
        self.buffers.fill(py, &self.inner)
    }

    /// One decision: `actions` is an (num_envs, n_pursuers) array in [-1, 1] (or None for
    /// all zeros); entries of analytic or finished pursuers are ignored.
    #[pyo3(signature = (actions=None))]
    fn step(&mut self, py: Python<'_>, actions: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let (envs, n) = (self.inner.sim().num_envs(), self.inner.sim().num_pursuers());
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
                self.actions.clear();
                self.actions.extend(array.as_array().iter().copied());
                true
            }
        };
        let (inner, buffer) = (&mut self.inner, &self.actions);
        detached(py, move || inner.step(given.then_some(&buffer[..])))?;
        self.buffers.fill(py, &self.inner)
    }

    /// (num_envs, n, 3) pursuer states now: x [m], y [m], heading [rad].
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let sim = self.inner.sim();
        let (envs, n) = (sim.num_envs(), sim.num_pursuers());
        let mut flat = Vec::with_capacity(envs * n * 3);
        for w in sim.worlds() {
            for i in 0..n {
                let s = w.state(i);
                flat.extend_from_slice(&[s.x, s.y, s.heading]);
            }
        }
        numpy::IntoPyArray::into_pyarray(flat, py).reshape([envs, n, 3])
    }

    /// Target position [m] of environment `env`.
    fn target(&self, env: usize) -> PyResult<(f64, f64)> {
        let sim = self.inner.sim();
        if env >= sim.num_envs() {
            return Err(PyEncircleError(EncircleError::invalid(
                "env",
                env,
                &format!("must be < num_envs = {}", sim.num_envs()),
            ))
            .into());
        }
        let t = sim.world(env).target();
        Ok((t.x, t.y))
    }

    /// Which pursuers of environment `env` are in the simulation (not terminated).
    fn active(&self, env: usize) -> Vec<bool> {
        self.inner.sim().world(env).active().to_vec()
    }

    /// Episode metrics of environment `env` so far, as a dict.
    fn summary<'py>(&self, py: Python<'py>, env: usize) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(&self.inner.summary(env))
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        py.import("json")?.call_method1("loads", (text,))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.sim().num_envs()
    }
    #[getter]
    fn n_pursuers(&self) -> usize {
        self.inner.sim().num_pursuers()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    /// Physics steps per decision.
    #[getter]
    fn substeps(&self) -> usize {
        self.inner.config().substeps
    }
    /// Decisions per episode.
    #[getter]
    fn max_steps(&self) -> u32 {
        self.inner.config().max_steps
    }
    /// Decisions taken in each environment's current episode.
    #[getter]
    fn elapsed(&self) -> Vec<u32> {
        self.inner.elapsed.clone()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.config().batch.dt
    }
    #[getter]
    fn params(&self) -> PyGuidanceParams {
        PyGuidanceParams(self.inner.config().batch.params)
    }
    #[getter]
    fn scenario(&self) -> PyScenario {
        self.scenario.clone()
    }
    #[getter]
    fn collision_radius(&self) -> f64 {
        self.inner.config().batch.collision_radius
    }
    /// Control mode of each pursuer.
    #[getter]
    fn control<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, &self.control_names)
    }
    #[getter]
    fn obs(&self, py: Python<'_>) -> Py<PyArray3<f32>> {
        self.buffers.obs.clone_ref(py)
    }
    #[getter]
    fn rewards(&self, py: Python<'_>) -> Py<PyArray2<f32>> {
        self.buffers.rewards.clone_ref(py)
    }
    #[getter]
    fn terminated(&self, py: Python<'_>) -> Py<PyArray2<bool>> {
        self.buffers.terminated.clone_ref(py)
    }
    #[getter]
    fn truncated(&self, py: Python<'_>) -> Py<PyArray2<bool>> {
        self.buffers.truncated.clone_ref(py)
    }
    #[getter]
    fn alive(&self, py: Python<'_>) -> Py<PyArray2<bool>> {
        self.buffers.alive.clone_ref(py)
    }
    #[getter]
    fn collided(&self, py: Python<'_>) -> Py<PyArray2<bool>> {
        self.buffers.collided.clone_ref(py)
    }
    #[getter]
    fn min_distance(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.buffers.min_distance.clone_ref(py)
    }
    #[getter]
    fn accel(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.buffers.accel.clone_ref(py)
    }
    #[getter]
    fn law_accel(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.buffers.law_accel.clone_ref(py)
    }
    #[getter]
    fn reset_done(&self, py: Python<'_>) -> Py<PyArray1<bool>> {
        self.buffers.reset_done.clone_ref(py)
    }
    #[getter]
    fn final_obs(&self, py: Python<'_>) -> Py<PyArray3<f32>> {
        self.buffers.final_obs.clone_ref(py)
    }
}
