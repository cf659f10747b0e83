//! `Scenario`: built-in and TOML scenarios.

use encircle_core::env::config::{ControlSpec, EnvConfig};
use encircle_core::perturbations::obstacles::ObstacleSpec;
use encircle_core::scenario::{Scenario, BUILTIN};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pythonize::pythonize;

use crate::convert::{arg, from_python};
use crate::error::{detached_interruptible, guarded, PyEncircleError};
use crate::params::{params_arg, PyGuidanceParams};
use crate::trajectory::PyTrajectory;
use encircle_core::laws::guidance::GuidanceParams;

/// A scenario: initial conditions, target, guidance parameters, duration [s] and dt [s].
///
/// `Scenario(name_or_path)` takes a built-in name (`Scenario.builtin_names()`) or a path to a
/// TOML file; `Scenario.from_toml(text)` parses TOML text.
#[pyclass(name = "Scenario", module = "encircle._native", frozen)]
#[derive(Clone)]
pub struct PyScenario(pub Scenario);

#[pymethods]
impl PyScenario {
    #[new]
    fn new(#[pyo3(from_py_with = arg::name_or_path)] name_or_path: String) -> PyResult<Self> {
        guarded(|| {
            Ok(Self(
                Scenario::load(&name_or_path).map_err(PyEncircleError)?,
            ))
        })
    }

    /// Parses TOML text; `origin` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, origin="<string>".to_owned()), text_signature = "(text, origin='<string>')")]
    fn from_toml(
        #[pyo3(from_py_with = arg::text)] text: String,
        #[pyo3(from_py_with = arg::origin)] origin: String,
    ) -> PyResult<Self> {
        guarded(|| {
            Ok(Self(
                Scenario::from_toml(&text, &origin).map_err(PyEncircleError)?,
            ))
        })
    }

    /// Names of the built-in scenarios.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        BUILTIN.to_vec()
    }

    #[getter]
    fn name(&self) -> &str {
        &self.0.name
    }
    #[getter]
    fn description(&self) -> &str {
        &self.0.description
    }
    /// Simulated time [s].
    #[getter]
    fn duration(&self) -> f64 {
        self.0.duration
    }
    /// Physics step [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.0.dt
    }
    /// Target position [m].
    #[getter]
    fn target(&self) -> (f64, f64) {
        (self.0.target.x, self.0.target.y)
    }
    #[getter]
    fn params(&self) -> PyGuidanceParams {
        PyGuidanceParams(self.0.params)
    }
    #[getter]
    fn n_pursuers(&self) -> usize {
        self.0.num_pursuers()
    }
    /// Whether initial states depend on the seed.
    #[getter]
    fn is_random(&self) -> bool {
        matches!(
            self.0.layout,
            encircle_core::scenario::Layout::RandomAnnulus(_)
        )
    }

    /// How the target moves (a dict with its `kind`), or None: at its own velocity.
    #[getter]
    fn target_motion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize::pythonize(py, &self.0.features.target_motion)?)
    }

    /// The same scenario with the target moving by `motion`: None (at the target's own
    /// velocity), or a dict as the `[target_motion]` table of a scenario file, e.g.
    /// `{"kind": "constant-velocity", "speed": 0.2, "heading": 0.0}` (speeds in units of the
    /// pursuers' v, angles in radians).
    fn with_target_motion(&self, motion: &Bound<'_, PyAny>) -> PyResult<Self> {
        guarded(|| {
            let mut scenario = self.0.clone();
            scenario.features.target_motion = from_python("target_motion", motion)?;
            scenario.check_features().map_err(PyEncircleError)?;
            Ok(Self(scenario))
        })
    }

    /// The same scenario with other guidance parameters.
    fn with_params(&self, #[pyo3(from_py_with = params_arg)] params: GuidanceParams) -> Self {
        Self(Scenario {
            params,
            ..self.0.clone()
        })
    }

    /// The same scenario with `n` pursuers (random layouts only; fixed ones must match).
    fn with_n_pursuers(&self, #[pyo3(from_py_with = arg::n)] n: usize) -> PyResult<Self> {
        guarded(|| {
            Ok(Self(
                self.0
                    .clone()
                    .with_num_pursuers(n)
                    .map_err(PyEncircleError)?,
            ))
        })
    }

    /// The same scenario with the dynamic obstacles `obstacles`: None (none), or a dict
    /// `{count, radius, speed, motion}` or `{list: [...]}` as the `[obstacles]` table of a
    /// scenario file.
    fn with_obstacles(&self, obstacles: &Bound<'_, PyAny>) -> PyResult<Self> {
        guarded(|| {
            let mut scenario = self.0.clone();
            scenario.features.obstacles =
                from_python::<Option<ObstacleSpec>>("obstacles", obstacles)?;
            scenario.check_features().map_err(PyEncircleError)?;
            Ok(Self(scenario))
        })
    }

    /// The scenario's `[sensing]` table as a dict: `range_std` [m], `bearing_std` [rad],
    /// `dropout` (a probability) and `delay` [physics steps], all 0 for exact sensing.
    #[getter]
    fn sensing(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(pythonize(py, &self.0.features.sensing)?.unbind())
    }

    /// Time constant of the scenario's actuator lag [s] (its `[actuator]` table; 0: none).
    #[getter]
    fn actuator_tau(&self) -> f64 {
        self.0.features.actuator.tau
    }

    /// The scenario's obstacles as a dict (None without).
    #[getter]
    fn obstacles(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(pythonize(py, &self.0.features.obstacles)?.unbind())
    }

    /// Initial states for `seed`, an (n, 3) array of [x, y, heading] (m, m, rad).
    #[pyo3(signature = (seed=0))]
    fn initial_states<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::seed)] seed: u64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guarded(|| {
            let states = self.0.initial_states(seed);
            let flat: Vec<f64> = states.iter().flat_map(|s| [s.x, s.y, s.heading]).collect();
            flat.into_pyarray(py).reshape([states.len(), 3])
        })
    }

    /// Runs the scenario under the analytic law for its duration and step, or `duration` [s]
    /// and `dt` [s] when given (`dt <= duration`: at least one step); `collision_radius` [m]
    /// and `enclose_tolerance` [m] set the metrics (None: the defaults of `EnvConfig`). Ctrl-C
    /// interrupts it. The target moves as the scenario's `target_motion` says;
    /// `target_feedforward` gives the law its velocity (docs/moving-target.md; None: the
    /// default of `EnvConfig`). `perturbations` are the `EnvConfig` keywords of sensing and
    /// actuator (`sensing_range_std`, `sensing_bearing_std`, `sensing_dropout`,
    /// `sensing_delay`, `actuator_tau`; None: their defaults, off); the sensing stream is
    /// seeded with `seed`.
    #[pyo3(signature = (*, seed=0, duration=None, dt=None, collision_radius=None, enclose_tolerance=None, target_feedforward=None, **perturbations))]
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        py: Python<'_>,
        #[pyo3(from_py_with = arg::seed)] seed: u64,
        #[pyo3(from_py_with = arg::duration)] duration: Option<f64>,
        #[pyo3(from_py_with = arg::dt)] dt: Option<f64>,
        #[pyo3(from_py_with = arg::collision_radius)] collision_radius: Option<f64>,
        #[pyo3(from_py_with = arg::enclose_tolerance)] enclose_tolerance: Option<f64>,
        #[pyo3(from_py_with = arg::target_feedforward)] target_feedforward: Option<bool>,
        perturbations: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyTrajectory> {
        use encircle_core::laws::control::ControlMode;
        use encircle_core::trajectory::simulate_scenario;
        // The perturbation keywords on the defaults, then the run's own settings.
        let perturbed = crate::config::perturbations(py, "Scenario.run", perturbations)?;
        guarded(|| {
            let s = &self.0;
            let dt = dt.unwrap_or(s.dt);
            let duration = duration.unwrap_or(s.duration);
            let steps = encircle_core::geometry::kinematics::steps_for(duration, dt)
                .map_err(PyEncircleError)?;
            let config = EnvConfig {
                scenario: s.clone(),
                dt: Some(dt),
                // The scenario's schedule acts within the run's duration.
                max_time: duration,
                control: ControlSpec::All(ControlMode::Analytic),
                collision_radius: collision_radius.unwrap_or(perturbed.collision_radius),
                enclose_tolerance: enclose_tolerance.unwrap_or(perturbed.enclose_tolerance),
                target_feedforward: target_feedforward.unwrap_or(perturbed.target_feedforward),
                ..perturbed
            };
            let settings = config.resolve_settings().map_err(PyEncircleError)?;
            let traj = detached_interruptible(py, move |check| {
                simulate_scenario(&settings, seed, steps, check)
            })?;
            PyTrajectory::new(py, traj)
        })
    }

    /// The scenario as TOML text (the format `Scenario.from_toml` and scenario files use).
    fn to_toml(&self) -> PyResult<String> {
        guarded(|| Ok(self.0.to_toml()))
    }

    /// Pickling goes through the TOML text.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let from_toml = py.get_type::<Self>().getattr("from_toml")?;
        Ok((from_toml, (self.0.to_toml(), self.0.name.clone())))
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.0 == other.0
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, n_pursuers={}, duration={})",
            self.0.name,
            self.0.num_pursuers(),
            self.0.duration
        )
    }
}
