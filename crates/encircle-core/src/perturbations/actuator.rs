//! Actuator lag: a first-order lag on the lateral acceleration (issue 15; the paper's
//! actuator is instantaneous).
//!
//! With time constant tau [s] the acceleration a [m/s^2] that turns the pursuer follows the
//! command a_cmd (the output of the control mode and the safety filter, held over the physics
//! step) as `a' = (a_cmd - a) / tau`. Over a step of dt this is solved exactly:
//!
//! ```text
//! a(t)        = a_cmd + (a0 - a_cmd) exp(-t / tau)
//! mean of a   = a_cmd + (a0 - a_cmd) (tau / dt) (1 - exp(-dt / tau))
//! chi(dt)     = chi0 + (mean of a) dt / v          (chi' = a / v, integrated exactly)
//! ```
//!
//! The position is integrated along the arc of the step's mean turn rate ([`crate::geometry::kinematics::advance`]
//! with the mean acceleration), which ends at the exact heading. Its error against the exact
//! path is third order in dt per step: to leading order |a0 - a_cmd| dt^3 / (12 tau) [m] across
//! the track (8e-5 m for a 100 m/s^2 jump at tau = 0.1 s, dt = 0.01 s), hence second order over
//! an episode. tau = 0 is the paper's instantaneous model and skips all of this: the command
//! acts at once, bit-identical to a build without the lag.
//!
//! The engine reports the step's mean acceleration as the applied acceleration (outputs,
//! effort metrics), since that is what turned the pursuer; the saturation flag is the command's.
//! The lag state starts at 0 at every reset (the pursuers start on straight lines). The safety
//! filter chooses its command as if it acted at once; under a lag its guarantee does not hold.

use crate::error::{EncircleError, Result};

/// One step of the lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagStep {
    /// The acceleration at the end of the step [m/s^2], the next step's a0.
    pub end: f64,
    /// The mean acceleration over the step [m/s^2]: what turns the pursuer.
    pub mean: f64,
}

/// The lag's exact step of `dt` [s] from the acceleration `a0` [m/s^2] towards the command
/// `command` [m/s^2] held over the step, with time constant `tau` > 0 [s].
///
/// ```
/// use encircle_core::perturbations::actuator::lag_step;
/// let s = lag_step(0.0, 10.0, 1.0, 1.0);
/// assert!((s.end - 10.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-12);
/// assert!((s.mean - 10.0 * (-1.0f64).exp()).abs() < 1e-12); // 10 (1 - (1 - e^-1))
/// ```
#[inline]
pub fn lag_step(a0: f64, command: f64, tau: f64, dt: f64) -> LagStep {
    let x = dt / tau;
    // 1 - exp(-x), accurate for small x.
    let rise = -(-x).exp_m1();
    let gap = a0 - command;
    LagStep {
        end: command + gap * (1.0 - rise),
        mean: command + gap * rise / x,
    }
}

/// The pursuers' actuator: a first-order lag of time constant `tau` on the lateral
/// acceleration (a scenario file's `[actuator]` table).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// Time constant of the lag [s], >= 0; 0 (the default) is the paper's instantaneous
    /// actuator.
    pub tau: f64,
}

impl Actuator {
    /// Whether the actuator has no lag.
    pub fn is_instant(&self) -> bool {
        self.tau == 0.0
    }

    /// Checks the time constant (see [`validate_tau`]).
    pub fn validate(&self) -> Result<()> {
        validate_tau(self.tau)
    }
}

/// Checks `actuator_tau` [s]: finite and >= 0.
pub fn validate_tau(tau: f64) -> Result<()> {
    if tau.is_finite() && tau >= 0.0 {
        Ok(())
    } else {
        Err(EncircleError::invalid(
            "actuator_tau",
            tau,
            "must be finite and >= 0 (0 = the paper's instantaneous actuator)",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::kinematics::{advance, PursuerState};

    /// The step against the solution derived by hand: from a0 = -20 towards 30 m/s^2 at
    /// tau = 0.05 s over dt = 0.01 s, a(dt) = 30 - 50 e^-0.2, and the heading turns by
    /// (30 dt - 50 tau (1 - e^-0.2)) / v.
    #[test]
    fn matches_the_analytic_solution() {
        let (a0, cmd, tau, dt, v) = (-20.0, 30.0, 0.05, 0.01, 40.0);
        let s = lag_step(a0, cmd, tau, dt);
        let e = (-0.2f64).exp();
        assert!((s.end - (30.0 - 50.0 * e)).abs() < 1e-12);
        let turn = (30.0 * dt - 50.0 * tau * (1.0 - e)) / v;
        let start = PursuerState {
            x: 0.0,
            y: 0.0,
            heading: 0.3,
        };
        let next = advance(start, v, s.mean, dt);
        assert!((next.heading - (0.3 + turn)).abs() < 1e-15);
        // Many steps: a converges to the command as exp(-t / tau).
        let mut a = a0;
        for _ in 0..50 {
            a = lag_step(a, cmd, tau, dt).end;
        }
        assert!((a - (cmd + (a0 - cmd) * (-10.0f64).exp())).abs() < 1e-9);
    }

    /// The position after one step against a fine integration of the exact lagged path:
    /// the error is within the stated dt^3 bound.
    #[test]
    fn position_error_is_third_order() {
        let (a0, cmd, tau, dt, v) = (0.0, 50.0, 0.1, 0.01, 40.0);
        let start = PursuerState::default();
        let arc = advance(start, v, lag_step(a0, cmd, tau, dt).mean, dt);
        // Midpoint rule on the exact heading, 10^5 substeps.
        let m = 100_000;
        let h = dt / f64::from(m);
        let (mut x, mut y) = (0.0, 0.0);
        for k in 0..m {
            let t = (f64::from(k) + 0.5) * h;
            let chi = (cmd * t + (a0 - cmd) * tau * (1.0 - (-t / tau).exp())) / v;
            x += v * chi.cos() * h;
            y += v * chi.sin() * h;
        }
        let err = (arc.x - x).hypot(arc.y - y);
        let bound = (a0 - cmd).abs() * dt.powi(3) / (12.0 * tau);
        assert!(err < 1.1 * bound && err > 0.5 * bound, "{err} vs {bound}");
    }

    #[test]
    fn tiny_steps_and_zero_gap_are_exact() {
        assert_eq!(
            lag_step(5.0, 5.0, 0.2, 0.01),
            LagStep {
                end: 5.0,
                mean: 5.0
            }
        );
        let s = lag_step(0.0, 1.0, 1.0, 1e-12);
        assert!(s.mean.is_finite() && s.mean.abs() < 1e-11);
        assert!(validate_tau(-1.0)
            .unwrap_err()
            .to_string()
            .contains("actuator_tau"));
        assert!(validate_tau(f64::NAN).is_err() && validate_tau(0.0).is_ok());
    }
}
