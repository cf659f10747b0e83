//! `GuidanceParams`: the law's parameters as an immutable Python object.

use encircle_core::laws::guidance::GuidanceParams;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{arg, invalid};
use crate::error::{guarded, unexpected_keyword_error, PyEncircleError};

/// Parameters of the paper's sliding-mode guidance law (keyword-only; SI units).
///
/// speed [m/s] = 40, radius r_d [m] = 100, k [m/s^2] = 10, lam [1/s] = 0.9, eta [m^2/s] = 70000,
/// width Delta [m] = 100, sensing_range r_s [m] = 50, accel_max [m/s^2] = 50,
/// boundary_layer phi [m/s] = 0 (the paper's sign(S)), avoidance = True; the remedies, each off
/// at 0: rotation_guard g [rad] = 0, repulsion_ramp w_r [m] = 0, repulsion_bound B [m/s] = 0.
#[pyclass(name = "GuidanceParams", module = "encircle._native", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyGuidanceParams(pub GuidanceParams);

/// Argument `params`: a `GuidanceParams`.
pub fn params_arg(obj: &Bound<'_, PyAny>) -> PyResult<GuidanceParams> {
    obj.cast::<PyGuidanceParams>()
        .map(|p| p.get().0)
        .map_err(|_| invalid("params", obj, "must be a GuidanceParams"))
}

/// The constructor's keywords, in order.
const KEYWORDS: &str = "speed, radius, k, lam, eta, width, sensing_range, accel_max, \
                        boundary_layer, avoidance, rotation_guard, repulsion_ramp, repulsion_bound";

#[pymethods]
impl PyGuidanceParams {
    /// `unknown` collects any other keyword, refused with `UnknownKeywordError` (pyo3 would
    /// raise a bare `TypeError`).
    #[new]
    #[pyo3(signature = (*, speed=40.0, radius=100.0, k=10.0, lam=0.9, eta=70000.0, width=100.0, sensing_range=50.0, accel_max=50.0, boundary_layer=0.0, avoidance=true, rotation_guard=0.0, repulsion_ramp=0.0, repulsion_bound=0.0, **unknown))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = arg::speed)] speed: f64,
        #[pyo3(from_py_with = arg::radius)] radius: f64,
        #[pyo3(from_py_with = arg::k)] k: f64,
        #[pyo3(from_py_with = arg::lam)] lam: f64,
        #[pyo3(from_py_with = arg::eta)] eta: f64,
        #[pyo3(from_py_with = arg::width)] width: f64,
        #[pyo3(from_py_with = arg::sensing_range)] sensing_range: f64,
        #[pyo3(from_py_with = arg::accel_max)] accel_max: f64,
        #[pyo3(from_py_with = arg::boundary_layer)] boundary_layer: f64,
        #[pyo3(from_py_with = arg::avoidance)] avoidance: bool,
        #[pyo3(from_py_with = arg::rotation_guard)] rotation_guard: f64,
        #[pyo3(from_py_with = arg::repulsion_ramp)] repulsion_ramp: f64,
        #[pyo3(from_py_with = arg::repulsion_bound)] repulsion_bound: f64,
        unknown: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        if let Some((key, _)) = unknown.and_then(|u| u.iter().next()) {
            return Err(unexpected_keyword_error(
                "GuidanceParams()",
                &key.repr()?.to_string(),
                KEYWORDS,
            ));
        }
        let p = GuidanceParams {
            speed,
            radius,
            k,
            lam,
            eta,
            width,
            sensing_range,
            accel_max,
            boundary_layer,
            avoidance,
            rotation_guard,
            repulsion_ramp,
            repulsion_bound,
        };
        guarded(|| {
            p.validate().map_err(PyEncircleError)?;
            Ok(Self(p))
        })
    }

    /// Common speed v [m/s].
    #[getter]
    fn speed(&self) -> f64 {
        self.0.speed
    }
    /// Desired radius r_d [m].
    #[getter]
    fn radius(&self) -> f64 {
        self.0.radius
    }
    /// Reaching gain K [m/s^2].
    #[getter]
    fn k(&self) -> f64 {
        self.0.k
    }
    /// Sliding-surface slope lambda [1/s].
    #[getter]
    fn lam(&self) -> f64 {
        self.0.lam
    }
    /// Repulsive height eta [m^2/s].
    #[getter]
    fn eta(&self) -> f64 {
        self.0.eta
    }
    /// Repulsive width Delta [m].
    #[getter]
    fn width(&self) -> f64 {
        self.0.width
    }
    /// Sensing range r_s [m].
    #[getter]
    fn sensing_range(&self) -> f64 {
        self.0.sensing_range
    }
    /// Saturation a_max [m/s^2].
    #[getter]
    fn accel_max(&self) -> f64 {
        self.0.accel_max
    }
    /// Boundary-layer width phi [m/s]; 0 is sign(S).
    #[getter]
    fn boundary_layer(&self) -> f64 {
        self.0.boundary_layer
    }
    /// Whether the repulsive term acts.
    #[getter]
    fn avoidance(&self) -> bool {
        self.0.avoidance
    }
    /// Rotation-sense guard angle g [rad]; 0 is off.
    #[getter]
    fn rotation_guard(&self) -> f64 {
        self.0.rotation_guard
    }
    /// Width w_r [m] of the continuous switch-on of the repulsion; 0 is the paper's step.
    #[getter]
    fn repulsion_ramp(&self) -> f64 {
        self.0.repulsion_ramp
    }
    /// Bound B [m/s] on the repulsive term of S; 0 is unbounded.
    #[getter]
    fn repulsion_bound(&self) -> f64 {
        self.0.repulsion_bound
    }

    /// The paper's parameters with the remedies measured best in docs/safety.md: the repulsion
    /// bound B = 50 m/s and the rotation guard g = 0.1 rad.
    #[staticmethod]
    fn remedied() -> Self {
        Self(GuidanceParams::remedied())
    }

    /// The paper's sufficient reaching gain (eta v / Delta^2)(1 - r_s^2 / Delta^2) [m/s^2].
    fn sufficient_gain(&self) -> f64 {
        self.0.sufficient_gain()
    }

    /// The lateral acceleration of the steady clockwise orbit, -v^2 / r_d [m/s^2].
    fn orbit_accel(&self) -> f64 {
        self.0.orbit_accel()
    }

    /// The parameters as a dict of keyword arguments.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = &self.0;
        let d = PyDict::new(py);
        d.set_item("speed", p.speed)?;
        d.set_item("radius", p.radius)?;
        d.set_item("k", p.k)?;
        d.set_item("lam", p.lam)?;
        d.set_item("eta", p.eta)?;
        d.set_item("width", p.width)?;
        d.set_item("sensing_range", p.sensing_range)?;
        d.set_item("accel_max", p.accel_max)?;
        d.set_item("boundary_layer", p.boundary_layer)?;
        d.set_item("avoidance", p.avoidance)?;
        d.set_item("rotation_guard", p.rotation_guard)?;
        d.set_item("repulsion_ramp", p.repulsion_ramp)?;
        d.set_item("repulsion_bound", p.repulsion_bound)?;
        Ok(d)
    }

    /// A copy with some fields replaced (same keywords as the constructor).
    #[pyo3(signature = (**changes))]
    fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Py<PyAny>> {
        let kwargs = self.to_dict(py)?;
        if let Some(changes) = changes {
            for (key, value) in changes.iter() {
                if !kwargs.contains(&key)? {
                    let allowed: Vec<String> =
                        kwargs.keys().iter().map(|k| k.to_string()).collect();
                    return Err(unexpected_keyword_error(
                        "GuidanceParams.replace()",
                        &key.repr()?.to_string(),
                        &allowed.join(", "),
                    ));
                }
                kwargs.set_item(key, value)?;
            }
        }
        Ok(py.get_type::<Self>().call((), Some(&kwargs))?.unbind())
    }

    /// Pickling: `__new__` takes the same keywords as the constructor.
    fn __getnewargs_ex__<'py>(&self, py: Python<'py>) -> PyResult<((), Bound<'py, PyDict>)> {
        Ok(((), self.to_dict(py)?))
    }

    fn __repr__(&self) -> String {
        let p = &self.0;
        format!(
            "GuidanceParams(speed={:?}, radius={:?}, k={:?}, lam={:?}, eta={:?}, width={:?}, sensing_range={:?}, accel_max={:?}, boundary_layer={:?}, avoidance={}, rotation_guard={:?}, repulsion_ramp={:?}, repulsion_bound={:?})",
            p.speed, p.radius, p.k, p.lam, p.eta, p.width, p.sensing_range, p.accel_max, p.boundary_layer,
            if p.avoidance { "True" } else { "False" },
            p.rotation_guard, p.repulsion_ramp, p.repulsion_bound
        )
    }
}
