//! Limits checked before anything is allocated, so that an oversized request is a typed
//! [`EncircleError::TooLarge`] instead of an allocation failure that aborts the process (Rust
//! aborts on out-of-memory; in Python that kills the interpreter with it).
//!
//! - **Memory**: every request whose size is known up front (a recorded run's steps x
//!   pursuers, a batch's environments x pursuers, a scenario's pursuers) is estimated in bytes
//!   with checked arithmetic and refused above the memory limit: [`DEFAULT_MAX_BYTES`] (8 GiB),
//!   or the environment variable `ENCIRCLE_MAX_BYTES` (a whole number of bytes, read once, at
//!   the first check), or whatever [`set_memory_limit`] set last (`encircle.set_memory_limit`
//!   in Python), which takes precedence over both.
//! - **Scenario files** and `EnvConfig` TOML text are at most [`MAX_SCENARIO_FILE_BYTES`] (1 MiB);
//!   parsing TOML holds tens of times the text in memory.
//! - **Threads**: at most [`MAX_THREADS`] (1024) worker threads per batch.
//! - **Work per call** of the RL layer ([`crate::env::EnvBatch`]): at most [`MAX_SUBSTEPS`]
//!   physics steps per decision and [`MAX_PURSUERS`] pursuers per environment, so that every
//!   `step` and `reset` ends in bounded time and answers an interrupt (Ctrl-C, checked
//!   between chunks of physics steps) within about a second. Fixed bounds, stated in the
//!   error with how to stay within them; a build with larger values raises them.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use crate::error::{number, EncircleError, Result};

/// The memory limit when neither `ENCIRCLE_MAX_BYTES` nor [`set_memory_limit`] says otherwise:
/// 8 GiB.
pub const DEFAULT_MAX_BYTES: u64 = 8 << 30;

/// The environment variable read (once) for the memory limit [bytes].
pub const MAX_BYTES_VAR: &str = "ENCIRCLE_MAX_BYTES";

/// Largest scenario file read: 1 MiB (tens of thousands of pursuers).
pub const MAX_SCENARIO_FILE_BYTES: u64 = 1 << 20;

/// Most worker threads of one batch.
pub const MAX_THREADS: usize = 1024;

/// Most physics steps in one decision (`decision_dt` / `dt`): a million steps of a small
/// swarm take about a second, and every decision of the committed studies takes at most a
/// few thousand.
pub const MAX_SUBSTEPS: usize = 1_000_000;

/// Most pursuers in one environment of the RL layer. The neighbour search of a dense swarm
/// (every pursuer within sensing range of the others) costs up to n^2 pair checks per
/// physics step, the unit of work between two interrupt checks: at 32768 pursuers about half
/// a second on one core, and a reset a little more. The committed studies use at most 1000.
pub const MAX_PURSUERS: usize = 1 << 15;

/// Upper bound of the memory one pursuer slot of a batch takes [bytes]: the engine's per-
/// pursuer buffers, the RL layer's outputs with the largest observation, and the Python
/// binding's copies of them (the test `batch_estimate_covers_the_buffers` keeps it honest).
pub const BATCH_BYTES_PER_PURSUER: usize = 2048;

/// Upper bound of the fixed memory of one environment of a batch [bytes].
pub const BATCH_BYTES_PER_ENV: usize = 1024;

/// Bytes of one recorded sample per pursuer: x, y, heading, e_i, theta_iT, sigma_i, and of
/// one step a, S_i and the nearest colliding pursuer, 8 bytes each, and the active flag.
pub const TRAJECTORY_BYTES_PER_PURSUER_STEP: usize = 9 * 8 + 1;

/// Bytes of one recorded sample shared by all pursuers: the target's x and y, the smallest
/// distance, and the time that the binding adds, 8 bytes each.
pub const TRAJECTORY_BYTES_PER_STEP: usize = 4 * 8;

/// 0: no override, use the environment variable or the default.
static OVERRIDE: AtomicU64 = AtomicU64::new(0);
static FROM_ENV: OnceLock<std::result::Result<u64, String>> = OnceLock::new();

/// Sets the memory limit [bytes] for every later check in this process; `None` returns to
/// `ENCIRCLE_MAX_BYTES` or the default.
pub fn set_memory_limit(bytes: Option<u64>) -> Result<()> {
    match bytes {
        Some(0) => Err(EncircleError::invalid(
            "memory limit",
            0,
            "must be a positive number of bytes (or None for the default)",
        )),
        Some(b) => {
            OVERRIDE.store(b, Ordering::Relaxed);
            Ok(())
        }
        None => {
            OVERRIDE.store(0, Ordering::Relaxed);
            Ok(())
        }
    }
}

/// The memory limit in force [bytes]; an error when `ENCIRCLE_MAX_BYTES` is set but is not a
/// positive whole number.
pub fn memory_limit() -> Result<u64> {
    match OVERRIDE.load(Ordering::Relaxed) {
        0 => FROM_ENV
            .get_or_init(|| parse_limit(std::env::var(MAX_BYTES_VAR).ok().as_deref()))
            .clone()
            .map_err(|value| {
                EncircleError::invalid(
                    MAX_BYTES_VAR,
                    format!("{value:?}"),
                    "must be a positive whole number of bytes",
                )
            }),
        b => Ok(b),
    }
}

fn parse_limit(var: Option<&str>) -> std::result::Result<u64, String> {
    match var {
        None => Ok(DEFAULT_MAX_BYTES),
        Some(text) => match text.trim().parse::<u64>() {
            Ok(b) if b > 0 => Ok(b),
            _ => Err(text.chars().take(40).collect()),
        },
    }
}

/// `Ok` if `bytes` (`None`: too many to count) fit in the memory limit; `what` describes the
/// request in the error.
pub fn check_memory(what: &str, bytes: Option<u128>) -> Result<()> {
    let bytes = bytes.unwrap_or(u128::MAX);
    let limit = memory_limit()?;
    if bytes <= u128::from(limit) {
        Ok(())
    } else {
        Err(EncircleError::TooLarge {
            what: what.to_owned(),
            bytes,
            limit,
            hint: format!("; the limit is set by encircle.set_memory_limit or {MAX_BYTES_VAR}"),
        })
    }
}

/// `Ok` if a recorded run of `steps` steps of `n` pursuers fits in the memory limit, with the
/// simulator that records it (one environment, and `sensing_bytes` of perceived state).
pub fn check_trajectory(steps: usize, n: usize, sensing_bytes: u128) -> Result<()> {
    // Every factor is below 2^72 in u128: nothing can overflow, checked all the same.
    let per_sample =
        n as u128 * TRAJECTORY_BYTES_PER_PURSUER_STEP as u128 + TRAJECTORY_BYTES_PER_STEP as u128;
    let simulator = n as u128 * BATCH_BYTES_PER_PURSUER as u128 + BATCH_BYTES_PER_ENV as u128;
    check_memory(
        &format!("a trajectory of {steps} steps x {n} pursuers"),
        (steps as u128 + 1)
            .checked_mul(per_sample)
            .and_then(|b| b.checked_add(simulator)?.checked_add(sensing_bytes)),
    )
}

/// `Ok` if a batch of `num_envs` environments of `n` pursuers on `threads` worker threads
/// (0: the global pool) is within the memory and thread limits, and `n` fits the engine's
/// 32-bit pursuer indices.
pub fn check_batch(num_envs: usize, n: usize, threads: usize) -> Result<()> {
    if threads > MAX_THREADS {
        return Err(EncircleError::invalid(
            "threads",
            threads,
            &format!("must be at most {MAX_THREADS} (0 uses all cores)"),
        ));
    }
    let per_env = n as u128 * BATCH_BYTES_PER_PURSUER as u128 + BATCH_BYTES_PER_ENV as u128;
    check_memory(
        &format!("a batch of {num_envs} environments x {n} pursuers"),
        (num_envs as u128).checked_mul(per_env),
    )?;
    if u32::try_from(n).is_err() {
        return Err(EncircleError::invalid(
            "n_pursuers",
            n,
            "must fit the engine's 32-bit pursuer indices (at most 4294967295)",
        ));
    }
    Ok(())
}

/// `Ok` if a decision of `substeps` physics steps (`decision_dt` [s] over `dt` [s]) of `n`
/// pursuers is within the work bounds of one call.
pub fn check_decision(substeps: usize, decision_dt: f64, dt: f64, n: usize) -> Result<()> {
    if substeps > MAX_SUBSTEPS {
        return Err(EncircleError::TooMuchWork {
            what: format!(
                "a decision of `decision_dt` = {} s at `dt` = {} s",
                number(decision_dt),
                number(dt)
            ),
            amount: format!("{substeps} physics steps"),
            bound: format!("{MAX_SUBSTEPS} physics steps per decision"),
            hint: "; the bound keeps every step() call finite: use a larger `dt` or a shorter \
                   `decision_dt` (it is encircle_core::limits::MAX_SUBSTEPS, which a build can \
                   raise)"
                .into(),
        });
    }
    if n > MAX_PURSUERS {
        return Err(EncircleError::TooMuchWork {
            what: "`n_pursuers`".into(),
            amount: format!("{n} pursuers per environment"),
            bound: format!("{MAX_PURSUERS} pursuers"),
            hint: "; the neighbour search of a dense swarm costs up to n^2 pair checks per \
                   physics step, and the bound keeps one under a second so that a step answers \
                   Ctrl-C: use fewer pursuers per environment (it is \
                   encircle_core::limits::MAX_PURSUERS, which a build can raise)"
                .into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::kinematics::PursuerState;
    use crate::geometry::Relative;
    use crate::metrics::AgentMetrics;
    use std::mem::size_of;

    #[test]
    fn requests_are_checked_with_overflow_caught() {
        // The default limit; no test in this crate sets another.
        assert!(check_trajectory(1000, 6, 0).is_ok());
        let err = check_trajectory(1_000_000_000, 6, 0).unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, EncircleError::TooLarge { .. }));
        assert!(
            text.contains("1000000000 steps x 6 pursuers") && text.contains("470000013782 bytes"),
            "{text}"
        );
        assert!(check_trajectory(usize::MAX, usize::MAX, 0).is_err());
        let err = check_memory("everything", None).unwrap_err().to_string();
        assert!(err.contains("more than 2^128 bytes"), "{err}");
        assert!(matches!(
            check_batch(1 << 62, 6, 0),
            Err(EncircleError::TooLarge { .. })
        ));
        assert!(check_batch(64, 6, MAX_THREADS).is_ok());
        let err = check_batch(64, 6, MAX_THREADS + 1).unwrap_err().to_string();
        assert!(
            err.contains("`threads` = 1025") && err.contains("at most 1024"),
            "{err}"
        );
    }

    #[test]
    fn work_per_call_is_bounded() {
        assert!(check_decision(MAX_SUBSTEPS, 1e4, 1e-2, MAX_PURSUERS).is_ok());
        let err = check_decision(1 << 60, 1e9, 1e-9, 6)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`decision_dt` = 1000000000 s at `dt` = 1e-9 s")
                && err.contains("1152921504606846976 physics steps")
                && err.contains("bound of 1000000"),
            "{err}"
        );
        let err = check_decision(25, 0.25, 0.01, MAX_PURSUERS + 1).unwrap_err();
        assert!(matches!(err, EncircleError::TooMuchWork { .. }));
        assert!(err.to_string().contains("32769 pursuers"), "{err}");
    }

    #[test]
    fn limit_variable_is_parsed_strictly() {
        assert_eq!(parse_limit(None), Ok(DEFAULT_MAX_BYTES));
        assert_eq!(parse_limit(Some(" 4096 ")), Ok(4096));
        assert_eq!(parse_limit(Some("0")), Err("0".into()));
        assert_eq!(parse_limit(Some("8G")), Err("8G".into()));
        assert!(set_memory_limit(Some(0)).is_err());
    }

    #[test]
    fn batch_estimate_covers_the_buffers() {
        let f64s = size_of::<f64>();
        // The engine's World: nine f64 buffers, the active flags, the nearest colliding
        // pursuer, the geometry, a scratch state, the law's command, the metrics and the
        // grid's six u32 indices (four cells per pursuer, its cell, itself).
        let world = 9 * f64s
            + size_of::<bool>()
            + size_of::<Option<u32>>()
            + size_of::<Relative>()
            + size_of::<PursuerState>()
            + size_of::<crate::laws::guidance::Command>()
            + size_of::<AgentMetrics>()
            + 6 * size_of::<u32>();
        // The RL layer and the binding's copy: every output of the table (one of an
        // environment's counted per pursuer, an upper bound), and the layer's own actions and
        // effort.
        let d = crate::env::obs_dim(crate::env::config::MAX_NEIGHBOURS)
            + crate::env::TARGET_VELOCITY_ENTRIES;
        let outputs: usize = crate::env::OUTPUTS
            .iter()
            .map(|o| o.shape.per_env(1, d) * o.element_bytes)
            .sum();
        let rl = outputs + 2 * f64s;
        let binding = outputs + f64s;
        let total = world + rl + binding;
        assert!(
            total <= BATCH_BYTES_PER_PURSUER,
            "{total} bytes per pursuer"
        );
    }
}
