//! The one place where engine errors become Python exceptions.
//!
//! The exception classes live in `encircle/exceptions.py`, because the tree needs multiple
//! inheritance (a `ConfigError` is both an `EncircleError` and a `ValueError`), which
//! `create_exception!` cannot express. They are looked up once and cached.
//!
//! No Rust panic reaches Python: every entry point that does work runs inside [`guarded`] or
//! [`detached`], which turn a panic (always a bug) into `encircle.InternalError`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use encircle_core::EncircleError;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

/// An engine error on its way to Python (a local type, as the orphan rule requires).
pub struct PyEncircleError(pub EncircleError);

impl From<EncircleError> for PyEncircleError {
    fn from(err: EncircleError) -> Self {
        Self(err)
    }
}

fn exceptions_module(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    static MODULE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    MODULE
        .get_or_try_init(py, || {
            Ok::<_, PyErr>(py.import("encircle.exceptions")?.into_any().unbind())
        })
        .map(|m| m.bind(py))
}

/// An instance of the exception class `name` of `encircle.exceptions` with `message`.
fn exception(name: &str, message: String) -> PyErr {
    Python::attach(|py| {
        match exceptions_module(py).and_then(|m| m.getattr(name)) {
            Ok(class) => match class.cast_into::<PyType>() {
                Ok(class) => PyErr::from_type(class, message),
                Err(e) => PyErr::from(e),
            },
            // The exceptions module always exists; if it cannot be imported, say so.
            Err(e) => PyRuntimeError::new_err(format!("{message} (and: {e})")),
        }
    })
}

impl From<PyEncircleError> for PyErr {
    /// Each variant to its exception class.
    fn from(err: PyEncircleError) -> Self {
        let class = match err.0 {
            EncircleError::InvalidParameter { .. } => "ConfigError",
            EncircleError::ShapeMismatch { .. } => "ShapeError",
            EncircleError::NonFinite { .. } => "NonFiniteError",
            EncircleError::UnknownOption { .. } => "UnknownOptionError",
            EncircleError::UnknownField { .. } => "UnknownKeywordError",
            EncircleError::ScenarioFile { .. } => "ScenarioError",
            EncircleError::TooLarge { .. } | EncircleError::TooMuchWork { .. } => "ResourceError",
            EncircleError::Unfinished { .. } => "ConfigError",
            EncircleError::Snapshot { .. } => "SnapshotError",
            // Reached only when the interruption did not come from a Python signal handler.
            EncircleError::Interrupted { .. } => {
                return PyKeyboardInterrupt::new_err(err.0.to_string())
            }
        };
        exception(class, err.0.to_string())
    }
}

/// Shorthand for results that cross into Python.
pub type PyEncircleResult<T> = Result<T, PyEncircleError>;

/// `encircle.ConcurrentUseError` for a call on `object` while another thread's call on it runs.
pub fn concurrent_use_error(object: &str) -> PyErr {
    exception(
        "ConcurrentUseError",
        format!(
            "this {object} is in use by another thread: one env may be used by one thread at a \
             time (give each thread its own env)"
        ),
    )
}

/// `encircle.UnknownKeywordError` for keyword `name` (its repr) given to `owner`, in the
/// wording of the `TypeError` that Python and pyo3 raise for a constructor's unknown keyword
/// (so that `GuidanceParams(kk=1)` and `GuidanceParams().replace(kk=1)` read alike).
pub fn unexpected_keyword_error(owner: &str, name: &str, allowed: &str) -> PyErr {
    exception(
        "UnknownKeywordError",
        format!("{owner} got an unexpected keyword argument {name}; the keywords are: {allowed}"),
    )
}

/// `encircle.ConfigError` for output buffer `name`, which the caller made read-only.
pub fn read_only_buffer_error(name: &str) -> PyErr {
    exception(
        "ConfigError",
        format!(
            "the output buffer `{name}` was made read-only (flags.writeable = False), but the env \
             writes the outputs of every reset and step into its buffers in place: leave them \
             writeable and keep a frozen copy with `.copy()` instead"
        ),
    )
}

/// `encircle.InternalError` with `message`: a bug, never the caller's fault.
pub fn internal_error(message: &str) -> PyErr {
    exception(
        "InternalError",
        format!("internal error in the encircle engine (please report): {message}"),
    )
}

/// `encircle.InternalError` for a caught panic.
fn panic_error(panic: Box<dyn std::any::Any + Send>) -> PyErr {
    let what = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    internal_error(&what)
}

/// Runs `work` (an entry point's body, with the GIL held); a panic inside becomes
/// `encircle.InternalError` instead of pyo3's `PanicException`, a `BaseException` that
/// `except Exception` misses.
pub fn guarded<T>(work: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(work)).unwrap_or_else(|panic| Err(panic_error(panic)))
}

/// Runs `work` with the GIL released; a panic inside becomes `encircle.InternalError`.
pub fn detached<T: Send>(
    py: Python<'_>,
    work: impl FnOnce() -> Result<T, EncircleError> + Send,
) -> PyResult<T> {
    match py.detach(|| catch_unwind(AssertUnwindSafe(work))) {
        Ok(result) => result.map_err(|e| PyEncircleError(e).into()),
        Err(panic) => Err(panic_error(panic)),
    }
}

/// [`detached`] for long calls: `work` gets a check to call between chunks of steps, which
/// takes the GIL for a moment and runs Python's signal handlers, so that Ctrl-C stops the call
/// with `KeyboardInterrupt` (or whatever the handler raises).
pub fn detached_interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(
            &mut (dyn FnMut(usize) -> Result<(), EncircleError> + Send),
        ) -> Result<T, EncircleError>
        + Send,
) -> PyResult<T> {
    let mut raised: Option<PyErr> = None;
    let outcome = detached(py, || {
        let mut check = |done: usize| {
            Python::attach(|py| py.check_signals()).map_err(|err| {
                raised = Some(err);
                EncircleError::Interrupted { done }
            })
        };
        work(&mut check)
    });
    match (outcome, raised) {
        (Err(_), Some(err)) => Err(err),
        (outcome, _) => outcome,
    }
}
