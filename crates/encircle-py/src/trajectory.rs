//! `Trajectory`: a recorded run as numpy arrays.

use encircle_core::metrics::{AgentMetrics, EpisodeSummary};
use encircle_core::trajectory::Trajectory;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pythonize::pythonize;

/// A recorded run. Arrays are created once and shared (not copied) on attribute access.
///
/// states (steps+1, n, 3) [m, m, rad]; accel (steps, n) [m/s^2] applied in each step;
/// sliding (steps, n) S_i [m/s]; nearest (steps, n) int64, -1 for none; range_error
/// (steps+1, n) e_i [m]; los_angle (steps+1, n) theta_iT [rad]; bearing (steps+1, n)
/// sigma_i = chi_i - theta_iT in [-pi, pi) [rad]; min_distance (steps+1,) [m]; active
/// (steps+1, n) bool, whether each pursuer is in the scene (a scenario's `[[schedule]]` brings
/// joiners in and takes leavers out); times (steps+1,) [s]; target (2,) [m] at the start;
/// target_states (steps+1, 2) the target's x, y [m]; obstacles (steps+1, m, 2) centres [m] and
/// obstacle_radius (m,) [m] of the run's m obstacles (m = 0 without).
#[pyclass(name = "Trajectory", module = "encircle._native", frozen)]
pub struct PyTrajectory {
    #[pyo3(get)]
    states: Py<PyArray3<f64>>,
    #[pyo3(get)]
    accel: Py<PyArray2<f64>>,
    #[pyo3(get)]
    sliding: Py<PyArray2<f64>>,
    #[pyo3(get)]
    nearest: Py<PyArray2<i64>>,
    #[pyo3(get)]
    range_error: Py<PyArray2<f64>>,
    #[pyo3(get)]
    los_angle: Py<PyArray2<f64>>,
    #[pyo3(get)]
    bearing: Py<PyArray2<f64>>,
    #[pyo3(get)]
    min_distance: Py<PyArray1<f64>>,
    #[pyo3(get)]
    active: Py<PyArray2<bool>>,
    #[pyo3(get)]
    times: Py<PyArray1<f64>>,
    #[pyo3(get)]
    target: Py<PyArray1<f64>>,
    #[pyo3(get)]
    target_states: Py<PyArray2<f64>>,
    #[pyo3(get)]
    obstacles: Py<PyArray3<f64>>,
    #[pyo3(get)]
    obstacle_radius: Py<PyArray1<f64>>,
    /// Physics step [s].
    #[pyo3(get)]
    dt: f64,
    /// Desired radius r_d [m].
    #[pyo3(get)]
    radius: f64,
    /// Number of pursuers.
    #[pyo3(get)]
    n: usize,
    /// Number of steps.
    #[pyo3(get)]
    steps: usize,
    summary: EpisodeSummary,
    agents: Vec<AgentMetrics>,
}

impl PyTrajectory {
    pub fn new(py: Python<'_>, traj: Trajectory) -> PyResult<Self> {
        let (n, steps) = (traj.n, traj.steps);
        let times: Vec<f64> = (0..=steps).map(|k| k as f64 * traj.dt).collect();
        Ok(Self {
            states: traj
                .states
                .into_pyarray(py)
                .reshape([steps + 1, n, 3])?
                .unbind(),
            accel: traj.accel.into_pyarray(py).reshape([steps, n])?.unbind(),
            sliding: traj.sliding.into_pyarray(py).reshape([steps, n])?.unbind(),
            nearest: traj.nearest.into_pyarray(py).reshape([steps, n])?.unbind(),
            range_error: traj
                .range_error
                .into_pyarray(py)
                .reshape([steps + 1, n])?
                .unbind(),
            los_angle: traj
                .los_angle
                .into_pyarray(py)
                .reshape([steps + 1, n])?
                .unbind(),
            bearing: traj
                .bearing
                .into_pyarray(py)
                .reshape([steps + 1, n])?
                .unbind(),
            min_distance: traj.min_distance.into_pyarray(py).unbind(),
            active: traj
                .active
                .into_pyarray(py)
                .reshape([steps + 1, n])?
                .unbind(),
            times: times.into_pyarray(py).unbind(),
            target: vec![traj.target.x, traj.target.y].into_pyarray(py).unbind(),
            target_states: traj
                .target_states
                .into_pyarray(py)
                .reshape([steps + 1, 2])?
                .unbind(),
            obstacles: traj
                .obstacles
                .into_pyarray(py)
                .reshape([steps + 1, traj.obstacle_radius.len(), 2])?
                .unbind(),
            obstacle_radius: traj.obstacle_radius.into_pyarray(py).unbind(),
            dt: traj.dt,
            radius: traj.radius,
            n,
            steps,
            summary: traj.summary,
            agents: traj.agents,
        })
    }
}

#[pymethods]
impl PyTrajectory {
    /// The episode metrics as a dict (see the docs for each field; SI units; an unreached
    /// minimum distance is inf, absent times are None).
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize(py, &self.summary)?)
    }

    /// The unit of each key of `metrics()`, in its order (SI; "" for counts, flags and
    /// fractions).
    #[staticmethod]
    fn metric_units(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let units = PyDict::new(py);
        for (name, unit) in EpisodeSummary::UNITS {
            units.set_item(name, unit)?;
        }
        Ok(units)
    }

    /// The per-pursuer metrics as a list of dicts.
    fn agent_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize(py, &self.agents)?)
    }

    fn __repr__(&self) -> String {
        format!(
            "Trajectory(n={}, steps={}, dt={})",
            self.n, self.steps, self.dt
        )
    }
}
