//! Unicycle kinematics of a constant-speed pursuer, integrated exactly under a zero-order hold.
//!
//! The paper's model is `x' = v cos(chi)`, `y' = v sin(chi)`, `chi' = a / v` with the speed `v`
//! [m/s] constant and the lateral acceleration `a` [m/s^2] the only input. Holding `a` constant
//! over a step of `dt` [s] makes the turn rate `omega = a / v` [rad/s] constant, so the pursuer
//! moves on an exact circular arc (a straight line when `a = 0`). We integrate that arc in closed
//! form instead of with Euler or RK4: there is no integration error to tune away, and a learned
//! policy sees the same discrete dynamics at every step size.

use std::f64::consts::PI;

use crate::error::{number, require_positive, EncircleError, Result};

/// Wraps an angle [rad] into `[-pi, pi)`, the paper's range for headings and angle differences.
///
/// ```
/// use encircle_core::geometry::kinematics::wrap_angle;
/// assert_eq!(wrap_angle(std::f64::consts::PI), -std::f64::consts::PI);
/// assert!((wrap_angle(7.0) - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-15);
/// ```
#[inline]
pub fn wrap_angle(angle: f64) -> f64 {
    if (-PI..PI).contains(&angle) {
        return angle;
    }
    let wrapped = angle - 2.0 * PI * ((angle + PI) / (2.0 * PI)).floor();
    // Rounding in the line above can land exactly on +pi (or a hair below -pi).
    if wrapped >= PI {
        wrapped - 2.0 * PI
    } else if wrapped < -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

/// The state of one pursuer in the inertial frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PursuerState {
    /// East position [m].
    pub x: f64,
    /// North position [m].
    pub y: f64,
    /// Heading `chi`, counter-clockwise from +x [rad], kept in `[-pi, pi)`.
    pub heading: f64,
}

/// The target. The paper's target is stationary; [`crate::perturbations::target_motion`] moves it. The
/// paper's law assumes it is stationary; its feed-forward variant ([`crate::laws::guidance`]) reads
/// the velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetState {
    /// East position [m].
    pub x: f64,
    /// North position [m].
    pub y: f64,
    /// East velocity [m/s] (default 0): in a scenario's `[target]` table, a constant velocity
    /// (see [`crate::perturbations::target_motion`]); during a run, the target's current velocity.
    #[serde(default)]
    pub vx: f64,
    /// North velocity [m/s] (default 0).
    #[serde(default)]
    pub vy: f64,
}

impl TargetState {
    /// A stationary target at `(x, y)` [m].
    pub fn at(x: f64, y: f64) -> Self {
        Self {
            x,
            y,
            vx: 0.0,
            vy: 0.0,
        }
    }
}

/// `sin(u) / u`, accurate near `u = 0` where the quotient loses all its digits.
#[inline]
fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 {
        // Taylor series: the next term, u^4/120, is below 1e-18 here.
        1.0 - u * u / 6.0
    } else {
        u.sin() / u
    }
}

/// Advances a pursuer by `dt` [s] at speed `speed` [m/s] with the lateral acceleration `accel`
/// [m/s^2] held constant (zero-order hold), exactly.
///
/// The chord of the arc has length `v dt sinc(omega dt / 2)` and points along the mean heading
/// `chi + omega dt / 2`; this form is exact for any turn rate and degrades gracefully to the
/// straight line as `omega -> 0`.
///
/// ```
/// use encircle_core::geometry::kinematics::{advance, PursuerState};
/// let s = advance(PursuerState { x: 0.0, y: 0.0, heading: 0.0 }, 40.0, 0.0, 0.5);
/// assert_eq!((s.x, s.y, s.heading), (20.0, 0.0, 0.0));
/// ```
#[inline]
pub fn advance(state: PursuerState, speed: f64, accel: f64, dt: f64) -> PursuerState {
    let turn = accel / speed * dt;
    let half = 0.5 * turn;
    let chord = speed * dt * sinc(half);
    let (sin_mid, cos_mid) = (state.heading + half).sin_cos();
    PursuerState {
        x: state.x + chord * cos_mid,
        y: state.y + chord * sin_mid,
        heading: wrap_angle(state.heading + turn),
    }
}

/// Largest magnitude of a coordinate or range [m]: squares of distances between such points
/// stay far from overflow and are exact to well below a metre.
pub const MAX_COORDINATE: f64 = 1e12;

/// One pursuer's initial condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitialPursuer {
    /// Relative to the target.
    Polar {
        /// r_iT [m].
        range: f64,
        /// Polar angle of the pursuer about the target, counter-clockwise from +x [rad].
        angle: f64,
        /// sigma_i [rad]; in (0, pi) the pursuer turns clockwise about the target.
        bearing: f64,
    },
    /// Inertial.
    Cartesian {
        /// x [m].
        x: f64,
        /// y [m].
        y: f64,
        /// chi [rad].
        heading: f64,
    },
}

impl InitialPursuer {
    /// The inertial state for a target at `target`.
    pub fn state(&self, target: &TargetState) -> PursuerState {
        match *self {
            Self::Cartesian { x, y, heading } => PursuerState {
                x,
                y,
                heading: wrap_angle(heading),
            },
            Self::Polar {
                range,
                angle,
                bearing,
            } => {
                // theta_iT points from the pursuer back to the target: the polar angle plus pi.
                let los = angle + PI;
                // Two huge (valid, finite) angles can overflow their sum: wrap them first then.
                let heading = if (los + bearing).is_finite() {
                    wrap_angle(los + bearing)
                } else {
                    wrap_angle(wrap_angle(los) + wrap_angle(bearing))
                };
                PursuerState {
                    x: target.x + range * angle.cos(),
                    y: target.y + range * angle.sin(),
                    heading,
                }
            }
        }
    }
}

/// `Ok` if every value is at most [`MAX_COORDINATE`] in magnitude.
pub fn require_coordinates(name: &str, values: &[f64]) -> Result<()> {
    match values
        .iter()
        .find(|v| v.is_nan() || v.abs() > MAX_COORDINATE)
    {
        None => Ok(()),
        Some(v) => Err(EncircleError::invalid(
            name,
            number(*v),
            &format!("coordinates must be at most {MAX_COORDINATE:e} m in magnitude"),
        )),
    }
}

/// The number of steps of `dt` [s] in `duration` [s], rounded: both positive, `dt <=
/// duration` (at least one step).
pub fn steps_for(duration: f64, dt: f64) -> Result<usize> {
    require_positive("duration", duration)?;
    require_positive("dt", dt)?;
    if dt > duration {
        return Err(EncircleError::invalid(
            "dt",
            number(dt),
            &format!(
                "must be at most duration = {}: a run has at least one step",
                number(duration)
            ),
        ));
    }
    let steps = (duration / dt).round();
    // Beyond 2^53 steps the count is not even exact; the memory limit refuses far fewer.
    if steps > 2f64.powi(53) {
        return Err(EncircleError::invalid(
            "duration",
            number(duration),
            &format!("is more than 2^53 steps of dt = {}", number(dt)),
        ));
    }
    Ok(steps as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_for_needs_at_least_one_step() {
        assert_eq!(steps_for(60.0, 0.01), Ok(6000));
        assert_eq!(steps_for(0.015, 0.01), Ok(2));
        assert!(steps_for(0.005, 0.01)
            .unwrap_err()
            .to_string()
            .contains("at most duration"));
        assert!(steps_for(1e308, 1e-308).is_err());
        assert!(steps_for(f64::INFINITY, 0.01).is_err());
    }

    #[test]
    fn wrap_covers_the_half_open_range() {
        assert_eq!(wrap_angle(-PI), -PI);
        assert_eq!(wrap_angle(PI), -PI);
        assert_eq!(wrap_angle(3.0 * PI), -PI);
        assert!((wrap_angle(-3.5 * PI) - 0.5 * PI).abs() < 1e-12);
        for k in -50..50 {
            let a = wrap_angle(0.37 * f64::from(k));
            assert!((-PI..PI).contains(&a));
        }
    }

    /// A constant turn traces the exact circle of radius v^2/|a| about the centre of curvature.
    #[test]
    fn constant_turn_traces_the_exact_circle() {
        let (v, a, dt): (f64, f64, f64) = (40.0, -16.0, 0.01);
        let radius = v * v / a.abs(); // 100 m
        let start = PursuerState {
            x: 0.0,
            y: 100.0,
            heading: 0.0,
        };
        // Turning right (a < 0) from heading +x at (0, 100): the centre is at the origin.
        let mut s = start;
        let period = 2.0 * PI * radius / v;
        let steps = (period / dt).round() as usize;
        for _ in 0..steps {
            s = advance(s, v, a, dt);
            let r = (s.x * s.x + s.y * s.y).sqrt();
            assert!((r - radius).abs() < 1e-9, "r = {r}");
            // The heading stays tangent, clockwise: chi = theta - pi/2.
            let theta = s.y.atan2(s.x);
            assert!(wrap_angle(theta - PI / 2.0 - s.heading).abs() < 1e-9);
        }
        // After (almost exactly) one period the pursuer is back where it started.
        let phase_error = (steps as f64 * dt - period) * v;
        assert!(
            ((s.x - start.x).powi(2) + (s.y - start.y).powi(2)).sqrt() < phase_error.abs() + 1e-6
        );
    }

    #[test]
    fn tiny_turns_match_the_straight_line_limit() {
        let s0 = PursuerState {
            x: 1.0,
            y: 2.0,
            heading: 0.3,
        };
        let straight = advance(s0, 40.0, 0.0, 0.01);
        let almost = advance(s0, 40.0, 1e-12, 0.01);
        assert!((straight.x - almost.x).abs() < 1e-12 && (straight.y - almost.y).abs() < 1e-12);
        assert!((straight.x - (1.0 + 0.4 * 0.3f64.cos())).abs() < 1e-15);
    }
}
