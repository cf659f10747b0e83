//! Python arguments, numpy arrays and tuples to engine types, checked once at the boundary.
//!
//! pyo3's own conversions raise a bare `OverflowError` or `TypeError` (`BatchEnv(-1)`,
//! `GuidanceParams(k="10")`); the extractors here, used through `#[pyo3(from_py_with = ...)]`,
//! raise `encircle.ConfigError` naming the argument, the value and what it accepts instead.

use encircle_core::error::{require_finite, EncircleError};
use encircle_core::geometry::kinematics::{require_coordinates, PursuerState, TargetState};
use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::conversion::FromPyObjectOwned;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes};
use pythonize::depythonize;
use serde::de::DeserializeOwned;

use crate::error::{PyEncircleError, PyEncircleResult};

/// `repr(value)` for error messages ("?" when repr itself fails).
pub fn repr_of(value: &Bound<'_, PyAny>) -> String {
    value.repr().map_or("?".into(), |r| r.to_string())
}

/// `EncircleError::InvalidParameter` for argument `name` holding `value`.
pub(crate) fn invalid(name: &str, value: &Bound<'_, PyAny>, allowed: &str) -> PyErr {
    PyEncircleError(EncircleError::invalid(name, repr_of(value), allowed)).into()
}

/// An unsigned integer type that an argument converts to, with its largest value.
pub trait Whole: for<'py> FromPyObjectOwned<'py> {
    /// The type's largest value.
    const MAX: u64;
}

impl Whole for usize {
    const MAX: u64 = usize::MAX as u64;
}

impl Whole for u64 {
    const MAX: u64 = u64::MAX;
}

/// Argument `name` as a whole number of type `T` (an int, not a bool or a float).
pub fn whole<T: Whole>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<T> {
    let allowed = || format!("must be an int from 0 to {}", T::MAX);
    if obj.is_instance_of::<PyBool>() {
        return Err(invalid(name, obj, &allowed()));
    }
    obj.extract::<T>()
        .map_err(|_| invalid(name, obj, &allowed()))
}

/// [`whole`], or None for None.
pub fn whole_or_none<T: Whole>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<T>> {
    if obj.is_none() {
        Ok(None)
    } else {
        whole(obj, name).map(Some)
    }
}

/// Argument `name` as a real number (an int or a float; range and finiteness are checked by
/// whoever takes it).
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    obj.extract::<f64>()
        .map_err(|_| invalid(name, obj, "must be a real number (an int or a float)"))
}

/// [`real`], or None for None.
pub fn real_or_none(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<f64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        real(obj, name).map(Some)
    }
}

/// Argument `name` as a bool (True or False, not a number).
pub fn boolean(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    obj.extract::<bool>()
        .map_err(|_| invalid(name, obj, "must be True or False"))
}

/// [`boolean`], or None for None.
pub fn boolean_or_none(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<bool>> {
    if obj.is_none() {
        Ok(None)
    } else {
        boolean(obj, name).map(Some)
    }
}

/// Argument `name` as a point (x, y) of two real numbers.
pub fn point(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(f64, f64)> {
    obj.extract::<(f64, f64)>()
        .map_err(|_| invalid(name, obj, "must be a tuple (x, y) of two real numbers [m]"))
}

/// Argument `name` as a str.
pub fn text(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
    obj.extract::<String>()
        .map_err(|_| invalid(name, obj, "must be a str"))
}

/// [`text`], or None for None.
pub fn text_or_none(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Option<String>> {
    if obj.is_none() {
        Ok(None)
    } else {
        text(obj, name).map(Some)
    }
}

/// Argument `data`: the contents of a bytes object from `EnvBatch.snapshot()`.
pub fn snapshot_data<'a>(obj: &'a Bound<'_, PyAny>) -> PyResult<&'a [u8]> {
    obj.cast::<PyBytes>()
        .map(|b| b.as_bytes())
        .map_err(|_| invalid("data", obj, "must be bytes (from EnvBatch.snapshot())"))
}

/// One extractor per argument name, for `#[pyo3(from_py_with = arg::NAME)]` (which takes a
/// function of the object alone): `NAME: TYPE = HELPER` calls `HELPER(obj, "NAME")`;
/// `FN("NAME"): ...` names the function apart from the argument.
macro_rules! extractors {
    ($($fn:ident $(($name:literal))?: $ty:ty = $helper:ident;)+) => {
        $(
            #[doc = concat!("Argument `", stringify!($fn), "` through `", stringify!($helper), "`.")]
            pub fn $fn(obj: &Bound<'_, PyAny>) -> PyResult<$ty> {
                super::$helper(obj, extractors!(@name $fn $($name)?))
            }
        )+
    };
    (@name $fn:ident) => { stringify!($fn) };
    (@name $fn:ident $name:literal) => { $name };
}

/// The binding's arguments by name.
pub mod arg {
    use pyo3::prelude::*;

    extractors! {
        num_envs: usize = whole;
        threads: Option<usize> = whole_or_none;
        env: usize = whole;
        n: usize = whole;
        steps: usize = whole;
        seed: u64 = whole;
        seed_or_none("seed"): Option<u64> = whole_or_none;
        bytes: Option<u64> = whole_or_none;
        autoreset_mode: Option<String> = text_or_none;
        text: String = text;
        origin: String = text;
        name_or_path: String = text;
        speed: f64 = real;
        radius: f64 = real;
        k: f64 = real;
        lam: f64 = real;
        eta: f64 = real;
        width: f64 = real;
        sensing_range: f64 = real;
        accel_max: f64 = real;
        margin: f64 = real;
        boundary_layer: f64 = real;
        avoidance: bool = boolean;
        rotation_guard: f64 = real;
        repulsion_ramp: f64 = real;
        repulsion_bound: f64 = real;
        dt: Option<f64> = real_or_none;
        duration: Option<f64> = real_or_none;
        collision_radius: Option<f64> = real_or_none;
        enclose_tolerance: Option<f64> = real_or_none;
        target_feedforward: Option<bool> = boolean_or_none;
        target: (f64, f64) = point;
    }
}

/// The value of keyword `name` read into `T` through serde (a dict as the scenario-file table
/// of the same name, None as an absent one); the error names the keyword and the value.
pub fn from_python<T: DeserializeOwned>(
    name: &str,
    value: &Bound<'_, PyAny>,
) -> PyEncircleResult<T> {
    depythonize(value)
        .map_err(|e| EncircleError::invalid(name, repr_of(value), &e.to_string()).into())
}

/// An (n, 3) array of [x, y, heading] rows as pursuer states; any array-like of numbers is
/// accepted and converted to float64. Coordinates are finite and at most
/// `encircle_core::geometry::kinematics::MAX_COORDINATE` [m] in magnitude.
pub fn states_from_array(
    name: &str,
    obj: &Bound<'_, PyAny>,
) -> PyEncircleResult<Vec<PursuerState>> {
    const EXPECTED: &str = "(n, 3) with n >= 1: rows of [x, y, heading]";
    let array = obj
        .extract::<PyArrayLikeDyn<'_, f64, AllowTypeChange>>()
        .map_err(|_| EncircleError::ShapeMismatch {
            name: name.into(),
            expected: EXPECTED.into(),
            got: "something that is not a rectangular array of numbers".into(),
        })?;
    let shape = array.shape();
    if shape.len() != 2 || shape[1] != 3 || shape[0] == 0 {
        return Err(EncircleError::ShapeMismatch {
            name: name.into(),
            expected: EXPECTED.into(),
            got: format!("{shape:?}").replace('[', "(").replace(']', ")"),
        }
        .into());
    }
    let view = array.as_array();
    let flat: Vec<f64> = view.iter().copied().collect();
    require_finite(name, &flat)?;
    for (k, row) in flat.chunks_exact(3).enumerate() {
        require_coordinates(&format!("{name}[{k}]"), &row[..2])?;
    }
    Ok(flat
        .chunks_exact(3)
        .map(|r| PursuerState {
            x: r[0],
            y: r[1],
            heading: r[2],
        })
        .collect())
}

/// A stationary target at `(x, y)` [m].
pub fn target_from_tuple(target: (f64, f64)) -> PyEncircleResult<TargetState> {
    require_finite("target", &[target.0, target.1])?;
    require_coordinates("target", &[target.0, target.1])?;
    Ok(TargetState::at(target.0, target.1))
}
