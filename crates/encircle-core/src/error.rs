//! The one error type of the engine.
//!
//! Every parameter is validated once, where it enters the engine; the message names the
//! parameter, the value it had and what is allowed, so the caller can fix the input without
//! reading the source. The binding crate maps each variant to one Python exception.

use thiserror::Error;

/// Everything that can go wrong in the engine.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EncircleError {
    /// A scalar parameter is outside its allowed range (not finite, not positive, ...).
    #[error("invalid parameter `{name}` = {value}: {allowed}")]
    InvalidParameter {
        /// The parameter's name as the user spells it.
        name: String,
        /// The rejected value, formatted.
        value: String,
        /// What the parameter accepts.
        allowed: String,
    },
    /// An input buffer has the wrong number of elements.
    #[error("`{name}` has shape {got}, expected {expected}")]
    ShapeMismatch {
        /// The argument's name.
        name: String,
        /// The shape that was expected, e.g. `(6, 3)`.
        expected: String,
        /// The shape that was given.
        got: String,
    },
    /// An input array holds a NaN or an infinity.
    #[error(
        "`{name}` holds a non-finite value {value} at index {index}: all entries must be finite"
    )]
    NonFinite {
        /// The argument's name.
        name: String,
        /// Flat index of the first offending entry.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A string option does not name a known choice.
    #[error("unknown {what} `{value}`; expected one of: {allowed}")]
    UnknownOption {
        /// What kind of option it was (e.g. "scenario", "control mode").
        what: String,
        /// The rejected string.
        value: String,
        /// The accepted strings, comma separated.
        allowed: String,
    },
    /// A keyword or key that the schema does not have.
    #[error("{owner} got an unknown keyword `{name}`; the keywords are: {allowed}")]
    UnknownField {
        /// What was given the keyword, e.g. `parallel_env()`.
        owner: String,
        /// The unknown keyword.
        name: String,
        /// The accepted keywords, comma separated.
        allowed: String,
    },
    /// A scenario file could not be read or parsed.
    #[error("scenario file `{path}`: {message}")]
    ScenarioFile {
        /// Path of the file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// An env snapshot cannot be loaded: not a snapshot, another format version, corrupt, or
    /// taken from an environment of another configuration (see [`crate::env`]).
    #[error("env snapshot: {problem}")]
    Snapshot {
        /// What is wrong, naming the mismatching field when there is one.
        problem: String,
    },
    /// A request would need more memory (or a bigger file) than its limit allows; see
    /// [`crate::limits`]. Nothing was allocated.
    #[error("{what} would need {}, more than the limit of {}{hint}", bytes_text(*.bytes), bytes_text(u128::from(*.limit)))]
    TooLarge {
        /// What was asked for, e.g. "a trajectory of 1000000000 steps x 6 pursuers".
        what: String,
        /// The bytes it would need; `u128::MAX` when even that count overflows.
        bytes: u128,
        /// The limit in force [bytes].
        limit: u64,
        /// How to change the limit, starting with "; " (empty for fixed limits).
        hint: String,
    },
    /// A request would take more work in one call than its bound allows; see
    /// [`crate::limits`]. Nothing was run.
    #[error("{what} is {amount}, more than the bound of {bound}{hint}")]
    TooMuchWork {
        /// What was asked for, e.g. "`decision_dt` / `dt`".
        what: String,
        /// How much work it is, with its unit.
        amount: String,
        /// The bound, with its unit.
        bound: String,
        /// Why the bound is there and how to stay within it or raise it, starting with "; ".
        hint: String,
    },
    /// A batch whose last step was interrupted in the middle of a decision was stepped or
    /// snapshotted before being reset.
    #[error(
        "environment {env} was left in the middle of a decision by an interrupted step (Ctrl-C): \
         reset it before stepping it or taking a snapshot"
    )]
    Unfinished {
        /// The first such environment.
        env: usize,
    },
    /// A long call was stopped between two chunks of steps by its caller (Ctrl-C in Python).
    #[error("interrupted after {done} steps")]
    Interrupted {
        /// Steps completed.
        done: usize,
    },
}

/// A byte count for people: exact bytes and, from 1 KiB on, the binary-prefixed size.
fn bytes_text(bytes: u128) -> String {
    if bytes == u128::MAX {
        return "more than 2^128 bytes".into();
    }
    let units = ["KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut size = bytes as f64;
    let mut unit = "";
    for u in units {
        if size < 1024.0 {
            break;
        }
        size /= 1024.0;
        unit = u;
    }
    if unit.is_empty() {
        format!("{bytes} bytes")
    } else {
        format!("{bytes} bytes ({size:.1} {unit})")
    }
}

/// The engine's result type.
pub type Result<T> = std::result::Result<T, EncircleError>;

impl EncircleError {
    /// Shorthand for [`EncircleError::InvalidParameter`].
    pub fn invalid(name: &str, value: impl std::fmt::Display, allowed: &str) -> Self {
        Self::InvalidParameter {
            name: name.to_owned(),
            value: value.to_string(),
            allowed: allowed.to_owned(),
        }
    }

    /// A [`EncircleError::Snapshot`] saying what is wrong.
    pub fn snapshot(problem: impl Into<String>) -> Self {
        Self::Snapshot {
            problem: problem.into(),
        }
    }
}

/// A number for messages: plain decimals for everyday magnitudes, exponent form beyond
/// (1e308 rather than 309 digits).
pub fn number(value: f64) -> String {
    if value == 0.0 || !value.is_finite() || (1e-4..1e15).contains(&value.abs()) {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// `Ok` if `value` is finite and strictly positive.
pub fn require_positive(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(EncircleError::invalid(
            name,
            number(value),
            "must be finite and > 0",
        ))
    }
}

/// `Ok` if `value` is finite and not negative.
pub fn require_non_negative(name: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(EncircleError::invalid(
            name,
            number(value),
            "must be finite and >= 0",
        ))
    }
}

/// `Ok` if every entry of `values` is finite.
pub fn require_finite(name: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(EncircleError::NonFinite {
            name: name.to_owned(),
            index,
            value: values[index],
        }),
    }
}

/// `Ok` if `got == expected`, otherwise a [`EncircleError::ShapeMismatch`] rendered with `shape`.
pub fn require_len(name: &str, got: usize, expected: usize, shape: &str) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(EncircleError::ShapeMismatch {
            name: name.to_owned(),
            expected: shape.to_owned(),
            got: format!("{got} elements"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_parameter_value_and_rule() {
        let msg = require_positive("speed", -1.0).unwrap_err().to_string();
        assert_eq!(
            msg,
            "invalid parameter `speed` = -1: must be finite and > 0"
        );
        let msg = require_finite("actions", &[0.0, f64::NAN])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("`actions`") && msg.contains("NaN") && msg.contains("index 1"));
        assert!(require_non_negative("boundary_layer", 0.0).is_ok());
        assert!(require_non_negative("boundary_layer", f64::INFINITY).is_err());
        assert_eq!(
            [number(-0.1), number(1e308), number(2.5e-7), number(0.0)],
            ["-0.1", "1e308", "2.5e-7", "0"]
        );
    }

    #[test]
    fn too_large_states_both_sizes() {
        let err = EncircleError::TooLarge {
            what: "a trajectory".into(),
            bytes: 3 << 30,
            limit: 1 << 30,
            hint: "; raise it".into(),
        };
        assert_eq!(
            err.to_string(),
            "a trajectory would need 3221225472 bytes (3.0 GiB), more than the limit of \
             1073741824 bytes (1.0 GiB); raise it"
        );
        assert_eq!(bytes_text(100), "100 bytes");
        assert_eq!(bytes_text(u128::MAX), "more than 2^128 bytes");
    }
}
