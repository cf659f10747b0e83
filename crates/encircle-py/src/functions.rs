//! Module-level functions: the law and Algorithm 1 on one configuration, and a recorded run.

use encircle_core::env::config::EnvConfig;
use encircle_core::error::require_non_negative;
use encircle_core::geometry::kinematics::{PursuerState, TargetState};
use encircle_core::laws::guidance::GuidanceParams;
use encircle_core::laws::LawKind;
use encircle_core::limits;
use encircle_core::safety::recoverable;
use encircle_core::trajectory::simulate_with;
use encircle_core::world::BatchSim;
use encircle_core::EncircleError;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;

use crate::convert::{arg, states_from_array, target_from_tuple};
use crate::error::{detached, detached_interruptible, guarded, PyEncircleError};
use crate::params::params_arg;
use crate::trajectory::PyTrajectory;

/// One environment reset to `states`, with the law evaluated at that instant.
fn evaluated(
    states: &[PursuerState],
    target: TargetState,
    params: GuidanceParams,
) -> Result<BatchSim, EncircleError> {
    let settings = EnvConfig::analytic(states.len(), params).resolve_settings()?;
    let mut sim = BatchSim::new(1, settings, 0)?;
    sim.reset_env(0, states, target)?;
    sim.evaluate();
    Ok(sim)
}

/// The names of the analytic laws (controllers) in the core's registry, each a valid
/// `EnvConfig(law=...)`, the paper's law first (`EnvConfig.fields()` says what each is).
#[pyfunction]
pub fn law_names() -> Vec<&'static str> {
    LawKind::NAMES.to_vec()
}

/// The saturated lateral acceleration [m/s^2] the law commands for each pursuer.
///
/// `states` is an (n, 3) array of [x, y, heading] rows (m, m, rad); `target` the target
/// position [m].
#[pyfunction]
#[pyo3(signature = (states, params, target=(0.0, 0.0)), text_signature = "(states, params, target=(0.0, 0.0))")]
pub fn guidance_accel<'py>(
    py: Python<'py>,
    states: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = params_arg)] params: GuidanceParams,
    #[pyo3(from_py_with = arg::target)] target: (f64, f64),
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    guarded(|| {
        let states = states_from_array("states", states)?;
        let target = target_from_tuple(target)?;
        let accel = detached(py, move || {
            Ok(evaluated(&states, target, params)?
                .world(0)
                .law_accel()
                .to_vec())
        })?;
        Ok(accel.into_pyarray(py))
    })
}

/// The nearest colliding pursuer of each pursuer (Algorithm 1), -1 where there is none.
///
/// `sensing_range` r_s [m] must be finite and positive.
#[pyfunction]
#[pyo3(signature = (states, sensing_range, target=(0.0, 0.0)), text_signature = "(states, sensing_range, target=(0.0, 0.0))")]
pub fn nearest_colliding<'py>(
    py: Python<'py>,
    states: &Bound<'py, PyAny>,
    #[pyo3(from_py_with = arg::sensing_range)] sensing_range: f64,
    #[pyo3(from_py_with = arg::target)] target: (f64, f64),
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    guarded(|| {
        let states = states_from_array("states", states)?;
        let target = target_from_tuple(target)?;
        let params = GuidanceParams {
            sensing_range,
            ..GuidanceParams::default()
        };
        let nearest = detached(py, move || {
            let sim = evaluated(&states, target, params)?;
            Ok(sim
                .world(0)
                .nearest()
                .iter()
                .map(|c| c.map_or(-1, i64::from))
                .collect::<Vec<i64>>())
        })?;
        Ok(nearest.into_pyarray(py))
    })
}

/// The first pair `(i, j)`, `i < j`, of `states` that no pair of manoeuvres at the speed
/// `params.speed` [m/s] with `|a| <= params.accel_max` [m/s^2] can keep `margin` [m] apart,
/// or None when no pair is proven so (a proof, never a guess: see
/// `encircle_core::safety::recoverable`). A start with such a pair is *unrecoverable*: every
/// controller collides from it at radius `margin`.
///
/// `states` is an (n, 3) array of [x, y, heading] rows (m, m, rad); `margin` >= 0.
#[pyfunction]
#[pyo3(signature = (states, params, margin), text_signature = "(states, params, margin)")]
pub fn unrecoverable_pair(
    py: Python<'_>,
    states: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = params_arg)] params: GuidanceParams,
    #[pyo3(from_py_with = arg::margin)] margin: f64,
) -> PyResult<Option<(usize, usize)>> {
    guarded(|| {
        let states = states_from_array("states", states)?;
        require_non_negative("margin", margin).map_err(PyEncircleError)?;
        let (speed, accel_max) = (params.speed, params.accel_max);
        detached(py, move || {
            Ok(recoverable::unrecoverable_pair(
                &states, speed, accel_max, margin,
            ))
        })
    })
}

/// Runs the analytic law for `steps` steps of `dt` [s] from `states` and records everything.
///
/// `dt` [s], `collision_radius` [m] and `enclose_tolerance` [m] (None: the defaults of
/// `EnvConfig` and the built-in scenarios) set the step and the metrics. `steps` >= 1; a run
/// that would need more memory than `memory_limit()` is refused with `ResourceError`. Ctrl-C
/// interrupts the run.
#[pyfunction]
#[pyo3(
    signature = (states, params, *, dt=None, steps, target=(0.0, 0.0), collision_radius=None, enclose_tolerance=None),
    text_signature = "(states, params, *, dt=None, steps, target=(0.0, 0.0), collision_radius=None, enclose_tolerance=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    states: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = params_arg)] params: GuidanceParams,
    #[pyo3(from_py_with = arg::dt)] dt: Option<f64>,
    #[pyo3(from_py_with = arg::steps)] steps: usize,
    #[pyo3(from_py_with = arg::target)] target: (f64, f64),
    #[pyo3(from_py_with = arg::collision_radius)] collision_radius: Option<f64>,
    #[pyo3(from_py_with = arg::enclose_tolerance)] enclose_tolerance: Option<f64>,
) -> PyResult<PyTrajectory> {
    guarded(|| {
        let states = states_from_array("states", states)?;
        let target = target_from_tuple(target)?;
        let defaults = EnvConfig::analytic(states.len(), params);
        let config = EnvConfig {
            dt: dt.or(defaults.dt),
            collision_radius: collision_radius.unwrap_or(defaults.collision_radius),
            enclose_tolerance: enclose_tolerance.unwrap_or(defaults.enclose_tolerance),
            ..defaults
        };
        let settings = config.resolve_settings().map_err(PyEncircleError)?;
        let traj = detached_interruptible(py, move |check| {
            simulate_with(&settings, &states, target, steps, &[], check)
        })?;
        PyTrajectory::new(py, traj)
    })
}

/// Sets the memory limit [bytes] that every later request is checked against before anything
/// is allocated (a run's steps x pursuers, a batch's environments x pursuers); None returns to
/// the environment variable `ENCIRCLE_MAX_BYTES` or the default of 8 GiB.
#[pyfunction]
#[pyo3(signature = (bytes))]
pub fn set_memory_limit(#[pyo3(from_py_with = arg::bytes)] bytes: Option<u64>) -> PyResult<()> {
    limits::set_memory_limit(bytes).map_err(|e| PyEncircleError(e).into())
}

/// The memory limit in force [bytes] (see `set_memory_limit`).
#[pyfunction]
pub fn memory_limit() -> PyResult<u64> {
    limits::memory_limit().map_err(|e| PyEncircleError(e).into())
}

/// Panics inside the panic guard: exists only so that the test suite can check that a panic
/// reaches Python as `encircle.InternalError`.
#[pyfunction]
pub fn _panic(message: &str) -> PyResult<()> {
    guarded(|| std::panic::panic_any(message.to_owned()))
}
