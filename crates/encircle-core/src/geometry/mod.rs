//! The engagement geometry in the paper's conventions.
//!
//! | symbol | here | meaning | unit |
//! |---|---|---|---|
//! | r_iT | [`Relative::range`] | distance from pursuer i to the target | m |
//! | theta_iT | [`Relative::los`] | line-of-sight angle from P_i to the target, counter-clockwise from +x | rad |
//! | sigma_i | [`Relative::bearing`] | `chi_i - theta_iT`, wrapped to `[-pi, pi)` | rad |
//! | e_i | [`Relative::range_error`] | `r_iT - r_d` | m |
//! | d_ij | [`radial_separation`] | `r_iT - r_jT` | m |
//! | psi_ij | [`angular_spacing`] | `theta_iT - theta_jT`, wrapped to `[-pi, pi)` | rad |
//! | r_ij | [`distance`] | distance between P_i and P_j | m |
//!
//! `sigma` in `(0, pi)` means the pursuer revolves clockwise about the target (`theta' < 0`).
//!
//! The wing also holds [`kinematics`] (pursuer and target state, initial conditions, the exact
//! zero-order-hold arc, steps of a run) and [`neighbours`] (Algorithm 1, brute force and grid).

pub mod kinematics;
pub mod neighbours;

use crate::geometry::kinematics::{wrap_angle, PursuerState, TargetState};

/// What pursuer i knows of itself relative to the target, computed once per step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Relative {
    /// r_iT [m].
    pub range: f64,
    /// theta_iT [rad], the direction from the pursuer to the target. A pursuer exactly on the
    /// target has no line of sight; `atan2(0, 0) = 0` is used.
    pub los: f64,
    /// sigma_i [rad] in `[-pi, pi)`.
    pub bearing: f64,
}

impl Relative {
    /// The geometry of `pursuer` with respect to `target`.
    #[inline]
    pub fn new(pursuer: &PursuerState, target: &TargetState) -> Self {
        Self::from_parts(pursuer.x, pursuer.y, pursuer.heading, target)
    }

    /// The same as [`Relative::new`], from loose coordinates (x, y [m], heading [rad]).
    #[inline]
    pub fn from_parts(x: f64, y: f64, heading: f64, target: &TargetState) -> Self {
        let (dx, dy) = (target.x - x, target.y - y);
        let los = dy.atan2(dx);
        Self {
            range: dx.hypot(dy),
            los,
            bearing: wrap_angle(heading - los),
        }
    }

    /// e_i = r_iT - r_d [m] for the desired radius `radius` [m].
    #[inline]
    pub fn range_error(&self, radius: f64) -> f64 {
        self.range - radius
    }
}

/// d_ij = r_iT - r_jT [m]: positive when P_i is on the larger loiter circle.
#[inline]
pub fn radial_separation(i: &Relative, j: &Relative) -> f64 {
    i.range - j.range
}

/// psi_ij = theta_iT - theta_jT wrapped to `[-pi, pi)` [rad]. Exactly opposite pursuers get
/// `-pi`, the lower end of the range.
#[inline]
pub fn angular_spacing(i: &Relative, j: &Relative) -> f64 {
    wrap_angle(i.los - j.los)
}

/// Squared distance between two positions [m^2]; the sensing test compares it with r_s^2 so
/// that the brute-force and the grid neighbour searches decide on identical arithmetic.
#[inline]
pub fn distance_squared(xi: f64, yi: f64, xj: f64, yj: f64) -> f64 {
    let (dx, dy) = (xi - xj, yi - yj);
    dx * dx + dy * dy
}

/// r_ij [m].
#[inline]
pub fn distance(i: &PursuerState, j: &PursuerState) -> f64 {
    distance_squared(i.x, i.y, j.x, j.y).sqrt()
}

/// The smallest distance [m] between two pursuers during a step in which each moved from its
/// `start` to its `end` position.
///
/// Each pursuer is taken to move along the chord of its arc at a uniform rate. The chord of an
/// arc of length L and radius R departs from the arc by at most the sagitta L^2 / (8 R): with
/// the paper's numbers (L = 0.4 m at dt = 0.01 s, R >= v^2 / a_max = 32 m) that is under
/// 1 mm, far below any collision radius, so the chord keeps the test closed-form.
#[inline]
pub fn closest_approach(
    start_i: (f64, f64),
    end_i: (f64, f64),
    start_j: (f64, f64),
    end_j: (f64, f64),
) -> f64 {
    let (px, py) = (start_i.0 - start_j.0, start_i.1 - start_j.1);
    let (qx, qy) = (end_i.0 - end_j.0 - px, end_i.1 - end_j.1 - py);
    let qq = qx * qx + qy * qy;
    let tau = if qq > 0.0 {
        (-(px * qx + py * qy) / qq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (rx, ry) = (px + tau * qx, py + tau * qy);
    (rx * rx + ry * ry).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn clockwise_tangent_pursuer_has_bearing_half_pi() {
        // At (100, 0) heading -y, the pursuer circles the origin clockwise.
        let rel = Relative::new(
            &PursuerState {
                x: 100.0,
                y: 0.0,
                heading: -PI / 2.0,
            },
            &TargetState::at(0.0, 0.0),
        );
        assert_eq!(rel.range, 100.0);
        assert_eq!(rel.los, PI); // looking back at the origin along -x
        assert!((rel.bearing - PI / 2.0).abs() < 1e-15);
        assert_eq!(rel.range_error(100.0), 0.0);
    }

    #[test]
    fn heading_at_the_target_is_zero_bearing() {
        let rel = Relative::new(
            &PursuerState {
                x: 3.0,
                y: 4.0,
                heading: (-4.0f64).atan2(-3.0),
            },
            &TargetState::at(0.0, 0.0),
        );
        assert_eq!(rel.range, 5.0);
        assert_eq!(rel.bearing, 0.0);
    }

    #[test]
    fn angular_spacing_wraps_at_pi() {
        let a = Relative {
            range: 100.0,
            los: 3.0,
            bearing: 0.0,
        };
        let b = Relative {
            range: 90.0,
            los: -3.0,
            bearing: 0.0,
        };
        assert!((angular_spacing(&a, &b) - (6.0 - 2.0 * PI)).abs() < 1e-12);
        assert!((angular_spacing(&b, &a) - (2.0 * PI - 6.0)).abs() < 1e-12);
        assert_eq!(radial_separation(&a, &b), 10.0);
        let c = Relative {
            range: 1.0,
            los: PI / 2.0,
            bearing: 0.0,
        };
        let d = Relative {
            range: 1.0,
            los: -PI / 2.0,
            bearing: 0.0,
        };
        assert_eq!(angular_spacing(&c, &d), -PI);
    }

    #[test]
    fn closest_approach_finds_the_crossing_inside_the_step() {
        // Head-on at 80 m/s relative speed, 0.8 m apart at both ends of the step.
        let d = closest_approach((-0.4, 0.1), (0.4, 0.1), (0.4, -0.1), (-0.4, -0.1));
        assert!((d - 0.2).abs() < 1e-12);
        // Receding pair: the start is the closest point.
        let d = closest_approach((0.0, 0.0), (0.0, 1.0), (3.0, 0.0), (3.0, -1.0));
        assert!((d - 3.0).abs() < 1e-12);
    }
}
