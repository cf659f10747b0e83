//! numpy arrays and Python tuples to engine types, checked once at the boundary.

use encircle_core::error::{require_finite, EncircleError};
use encircle_core::kinematics::require_coordinates;
use encircle_core::kinematics::{PursuerState, TargetState};
use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pythonize::depythonize;
use serde::de::DeserializeOwned;

use crate::error::PyEncircleResult;

/// `repr(value)` for error messages ("?" when repr itself fails).
pub fn repr_of(value: &Bound<'_, PyAny>) -> String {
    value.repr().map_or("?".into(), |r| r.to_string())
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
/// `encircle_core::kinematics::MAX_COORDINATE` [m] in magnitude.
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
