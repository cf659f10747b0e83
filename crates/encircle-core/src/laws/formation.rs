//! A second classical baseline: the circular-formation law of Sepulchre, Paley & Leonard with
//! the target as the beacon and the pursuers evenly spaced on the circle (the splay state).
//!
//! Sepulchre, Paley & Leonard, "Stabilization of planar collective motion: all-to-all
//! communication", IEEE TAC 52(5):811-824, 2007, model N unit-speed particles
//! `r_k' = e^{i theta_k}`, `theta_k' = u_k` and treat the headings as phase oscillators. With a
//! constant turn rate omega_0 a particle circles the centre `c_k = r_k + i omega_0^-1 e^{i theta_k}`.
//! Their circular control (their eq. (19) with the centroid replaced by a fixed beacon c_0,
//! their symmetry-breaking variant) is
//!
//! ```text
//! u_k = omega_0 (1 + kappa <r_k - c_0, r_k'>)
//! ```
//!
//! and their splay-state control (eq. (37)) adds the gradient of the phase potential
//! `W = sum_{m=1}^{floor(N/2)} K_m U_m`, `U_m = (N / 2) |p_m|^2`,
//! `p_m = (1 / (m N)) sum_j e^{i m theta_j}`, whose minima (every p_m = 0) are the evenly
//! spaced phases:
//!
//! ```text
//! u_k = omega_0 (1 + kappa <r_k - c_0, r_k'>) + sum_{m=1}^{floor(N/2)} (K_m / (m N)) sum_j sin(m (theta_k - theta_j)).
//! ```
//!
//! (The equation numbers are the ones an independent implementation of the paper cites; the
//! paper's typeset text was not at hand, so the form is checked here instead.) With
//! `<a, b> = Re(conj(a) b)`, `dU_m / dtheta_k = -(1 / (m N)) sum_j sin(m (theta_k - theta_j))`,
//! so the sum is `-sum_m K_m dU_m / dtheta_k`, a descent on W.
//!
//! **Check.** At speed v the circle centre is `c_k = r_k + i (v / omega_0) e^{i theta_k}`. Write
//! `u_k = omega_0 + w_k`; then `c_k' = -(v / omega_0) w_k e^{i theta_k}`, and W is invariant
//! under a common rotation of the phases, so `sum_k dW/dtheta_k = 0`. With the law below,
//! `w_k = omega_0 kappa <r_k - c_0, e^{i theta_k}> / r_d - (K v / r_d) dW/dtheta_k` (all
//! K_m = K), and `V = (v kappa / r_d^3) (1/2) sum_k |c_k - c_0|^2 + (K v / r_d) W` has
//! `V' = -sum_k w_k^2 <= 0` for any kappa, K > 0 and either sign of omega_0.
//!
//! # In this engine's units
//!
//! The pursuers move at v [m/s] and the law commands `a_k = v u_k` [m/s^2], saturated to
//! `[-a_max, a_max]`. The circle has radius `v / |omega_0| = r_d`, and omega_0 = -v / r_d makes
//! it clockwise, the paper's sense. With the gains made dimensionless by r_d and v
//! ([`FormationParams`]), and `<r_k - c_0, e^{i theta_k}> = -r_kT cos(sigma_k)`:
//!
//! ```text
//! a_k = sat( -(v^2 / r_d) (1 - kappa (r_kT / r_d) cos(sigma_k))
//!            + K (v^2 / r_d) sum_{m=1}^{floor(N/2)} (1 / (m N)) sum_j sin(m (chi_k - chi_j)) ).
//! ```
//!
//! The single-pursuer part survives the saturation: omega_0 lies inside the saturation, and
//! sat is monotone, so `1 - sat(u)/omega_0` keeps the sign of `1 - u/omega_0` and `|c_k - c_0|`
//! still never grows. The law knows nothing of collisions (the paper's no-collision result
//! has no counterpart here), and its spacing term uses **every** pursuer's heading
//! (all-to-all), which is more information than the paper's law senses.
//!
//! # Wiring
//!
//! [`GuidanceLaw::command`] sees only a pursuer's own geometry and its nearest colliding
//! pursuer, which is enough for the beacon term but not for the spacing. The law therefore
//! implements [`GuidanceLaw::command_in_swarm`], which sees every pursuer; `command` alone
//! gives the law of a single pursuer (N = 1, no spacing term).

use serde::{Deserialize, Serialize};

use crate::error::{require_positive, Result};
use crate::geometry::kinematics::wrap_angle;
use crate::geometry::Relative;
use crate::laws::guidance::{Command, GuidanceLaw, GuidanceParams};

/// Gains of the circular-formation law, dimensionless (scaled by r_d and v). The defaults were
/// chosen on 50 random-annulus starts (seeds 20000-20049) among kappa, K in {0.2, ..., 2}: all
/// 50 enclose, median 73 s, spacing within 0.015 rad; larger kappa slows the approach (the
/// pursuer holds r cos(sigma) = r_d / kappa), larger K unsettles the radius.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FormationParams {
    /// Beacon gain kappa (> 0): kappa / (r_d v) [s/m^2] in the paper's unscaled form. Default 0.5.
    pub beacon_gain: f64,
    /// Spacing gain K (> 0), the same for every harmonic m: K v / r_d [rad/s] unscaled.
    /// Default 0.5.
    pub spacing_gain: f64,
}

impl Default for FormationParams {
    fn default() -> Self {
        Self {
            beacon_gain: 0.5,
            spacing_gain: 0.5,
        }
    }
}

impl FormationParams {
    /// Checks every field; the error names the field, its value and the rule.
    pub fn validate(&self) -> Result<()> {
        require_positive("beacon_gain", self.beacon_gain)?;
        require_positive("spacing_gain", self.spacing_gain)?;
        Ok(())
    }
}

/// The circular-formation law (see the module docs). Uses `speed`, `radius` and `accel_max`
/// of its [`GuidanceParams`]; the sliding-mode parameters have no effect on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircularFormationLaw {
    params: GuidanceParams,
    formation: FormationParams,
}

impl CircularFormationLaw {
    /// Validates both parameter sets and builds the law.
    pub fn new(params: GuidanceParams, formation: FormationParams) -> Result<Self> {
        params.validate()?;
        formation.validate()?;
        Ok(Self { params, formation })
    }

    /// The gains.
    pub fn formation(&self) -> &FormationParams {
        &self.formation
    }

    /// The turn rate of the beacon term, omega_0 (1 - kappa (r / r_d) cos(sigma)) [rad/s].
    #[inline]
    fn beacon_rate(&self, own: &Relative) -> f64 {
        let p = &self.params;
        let omega0 = -p.speed / p.radius;
        omega0 * (1.0 - self.formation.beacon_gain * own.range / p.radius * own.bearing.cos())
    }

    #[inline]
    fn saturate(&self, rate: f64) -> Command {
        let demand = self.params.speed * rate;
        Command {
            accel: demand.clamp(-self.params.accel_max, self.params.accel_max),
            demand,
            sliding: 0.0,
            repulsion: false,
        }
    }
}

/// The heading chi = sigma + theta [rad] of a pursuer from its geometry.
#[inline]
fn heading(rel: &Relative) -> f64 {
    wrap_angle(rel.bearing + rel.los)
}

impl GuidanceLaw for CircularFormationLaw {
    fn params(&self) -> &GuidanceParams {
        &self.params
    }

    /// The law of a lone pursuer: the beacon term only.
    fn command(&self, own: &Relative, _nearest: Option<&Relative>) -> Command {
        self.saturate(self.beacon_rate(own))
    }

    fn command_in_swarm(
        &self,
        i: usize,
        swarm: &[Relative],
        active: &[bool],
        _nearest: Option<&Relative>,
    ) -> Command {
        let own = &swarm[i];
        let n = active.iter().filter(|&&a| a).count();
        let chi = heading(own);
        let mut spacing = 0.0;
        for m in 1..=n / 2 {
            let mf = m as f64;
            let sum: f64 = swarm
                .iter()
                .zip(active)
                .filter(|(_, &a)| a)
                .map(|(other, _)| (mf * (chi - heading(other))).sin())
                .sum();
            spacing += sum / (mf * n as f64);
        }
        let p = &self.params;
        let rate =
            self.beacon_rate(own) + self.formation.spacing_gain * p.speed / p.radius * spacing;
        self.saturate(rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::kinematics::{advance, PursuerState, TargetState};
    use crate::laws::guidance::SlidingModeLaw;
    use std::f64::consts::PI;

    fn law() -> CircularFormationLaw {
        CircularFormationLaw::new(GuidanceParams::default(), FormationParams::default()).unwrap()
    }

    /// Runs the swarm for `seconds` [s] from `start` and returns the final geometry.
    fn run(start: &[PursuerState], seconds: f64) -> Vec<Relative> {
        let (law, target) = (law(), TargetState::at(0.0, 0.0));
        let mut states = start.to_vec();
        let active = vec![true; states.len()];
        let mut rel = vec![Relative::default(); states.len()];
        for _ in 0..(seconds / 0.01).round() as usize {
            for (r, s) in rel.iter_mut().zip(&states) {
                *r = Relative::new(s, &target);
            }
            for (i, s) in states.iter_mut().enumerate() {
                let a = law.command_in_swarm(i, &rel, &active, None).accel;
                *s = advance(*s, 40.0, a, 0.01);
            }
        }
        states.iter().map(|s| Relative::new(s, &target)).collect()
    }

    fn polar(range: f64, angle: f64, bearing: f64) -> PursuerState {
        // The line of sight to the target points at angle + pi.
        PursuerState {
            x: range * angle.cos(),
            y: range * angle.sin(),
            heading: wrap_angle(angle + PI + bearing),
        }
    }

    #[test]
    fn a_single_pursuer_converges_to_the_clockwise_circle() {
        for start in [
            polar(400.0, 0.0, 0.3),
            polar(600.0, 2.0, -1.0),
            polar(30.0, 4.0, 2.0),
        ] {
            let end = run(&[start], 120.0);
            assert!((end[0].range - 100.0).abs() < 0.5, "r = {}", end[0].range);
            assert!(
                (end[0].bearing - PI / 2.0).abs() < 0.01,
                "sigma = {}",
                end[0].bearing
            );
        }
    }

    #[test]
    fn four_pursuers_space_evenly_on_the_circle() {
        let start = [
            polar(300.0, 0.0, 0.5),
            polar(250.0, 0.4, 0.8),
            polar(400.0, 2.5, 0.2),
            polar(350.0, 2.9, 1.2),
        ];
        let end = run(&start, 120.0);
        let mut angles: Vec<f64> = end.iter().map(|r| r.los).collect();
        angles.sort_by(f64::total_cmp);
        for k in 0..4 {
            let gap = if k < 3 {
                angles[k + 1] - angles[k]
            } else {
                angles[0] + 2.0 * PI - angles[3]
            };
            assert!((gap - PI / 2.0).abs() < 0.05, "gap {k} = {gap}");
            assert!((end[k].range - 100.0).abs() < 1.0, "r = {}", end[k].range);
        }
    }

    #[test]
    fn the_splay_circle_is_an_equilibrium_and_inactive_pursuers_do_not_count() {
        let target = TargetState::at(0.0, 0.0);
        let mut rel: Vec<Relative> = (0..4)
            .map(|k| Relative::new(&polar(100.0, PI / 2.0 * f64::from(k), PI / 2.0), &target))
            .collect();
        rel.push(Relative::new(&polar(300.0, 0.1, 0.2), &target));
        let active = [true, true, true, true, false];
        for i in 0..4 {
            let c = law().command_in_swarm(i, &rel, &active, None);
            assert!((c.accel + 16.0).abs() < 1e-9, "a = {}", c.accel);
            assert!(!c.repulsion && c.sliding == 0.0);
        }
        // Alone, the swarm law is the beacon law of `command`.
        let lone = law().command_in_swarm(0, &rel[4..], &[true], None);
        assert_eq!(lone, law().command(&rel[4], None));
        // Far out and heading in, the demand saturates.
        let c = law().command(&Relative::new(&polar(1000.0, 0.0, 0.05), &target), None);
        assert!(c.saturated() && c.accel == 50.0);
    }

    #[test]
    fn other_laws_keep_the_default_swarm_command() {
        let sliding = SlidingModeLaw::new(GuidanceParams::default()).unwrap();
        let target = TargetState::at(0.0, 0.0);
        let rel = [
            Relative::new(&polar(150.0, 0.0, 1.0), &target),
            Relative::new(&polar(120.0, 0.2, 1.0), &target),
        ];
        assert_eq!(
            sliding.command_in_swarm(0, &rel, &[true, true], Some(&rel[1])),
            sliding.command(&rel[0], Some(&rel[1]))
        );
    }

    #[test]
    fn gains_are_validated() {
        let err = CircularFormationLaw::new(
            GuidanceParams::default(),
            FormationParams {
                spacing_gain: -1.0,
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("`spacing_gain` = -1"));
        let parsed: FormationParams = toml::from_str("beacon_gain = 2.0").unwrap();
        assert_eq!(parsed.beacon_gain, 2.0);
        assert!(toml::from_str::<FormationParams>("gain = 2.0").is_err());
    }
}
