//! The paper's sliding-mode law (`eqn:ctrl`), with or without its repulsion (`avoidance`).
//!
//! With e_i = r_iT - r_d, e_i' = -v cos(sigma_i), and the nearest colliding pursuer P_j
//! (delta_i = 1 when it exists, else 0), the sliding variable is (`eqn:slid_final`)
//!
//! ```text
//! S_i = e_i' + lambda e_i - delta_i (eta / Delta^2) G (e_i - e_j),   G = exp(-(e_i - e_j)^2 / (2 Delta^2))
//! ```
//!
//! and the lateral acceleration (`eqn:ctrl`, with the `sigma^2` of its exponent read as
//! `Delta^2`, as the derivation and every other occurrence have it) is
//!
//! ```text
//! a_i = [ -K sign(S_i) - v^2 sin^2(sigma_i) / r_iT + lambda v cos(sigma_i)
//!         + delta_i (eta v / Delta^2) G ((e_i - e_j)^2 / Delta^2 - 1) cos(sigma_i) ] / sin(sigma_i)
//! ```
//!
//! saturated to `[-a_max, a_max]`. Away from saturation it makes `S_i' = -K sign(S_i)` up to the
//! neighbour's own motion, which the law does not know. On the circle (e = 0, sigma = pi/2,
//! delta = 0) it gives the orbit's `a = -v^2 / r_d`.
//!
//! Choices where the paper is silent, each fixed here and documented on [`GuidanceParams`]:
//! - **sin(sigma) = 0** (heading straight at or away from the target): the paper notes the law
//!   saturates there. We divide by `sin(sigma)` floored in magnitude at [`SIN_BEARING_FLOOR`]
//!   with the sign of `sin(sigma)` (+ for an exact zero), so the demand becomes huge and the
//!   saturation decides; nothing is ever NaN.
//! - **sign(0) = 0**, the mathematical sign.
//! - **r_iT = 0**: the range in the centripetal term is floored at [`RANGE_FLOOR`] m.
//!
//! # Remedies (departures from the paper, each off by default)
//!
//! `docs/reproduction.md` traces the law's collisions on random starts to two failures: when the
//! repulsion switches on at a gap of tens of metres, S_i jumps by -145 to -275 m/s to a manifold
//! that a pursuer with |e_i'| <= v cannot reach, so the law saturates, turns the pursuer at the
//! target and into the orbit of the pursuer it avoids; and sense-of-rotation reversals
//! (sin(sigma) changing sign) precede most of the other collisions. Three options address them,
//! each a field of [`GuidanceParams`] whose zero value is the paper's law, bit for bit:
//!
//! - [`GuidanceParams::rotation_guard`] g [rad]: keeps sigma in the clockwise half (0, pi)
//!   that the paper's analysis assumes. With b the signed angular distance of sigma into that
//!   half (negative outside it), the law's demand is clamped so that b' >= -(omega / g) b
//!   wherever b < g, where omega = a_max / v + v |sin(sigma)| / r_iT is the fastest sigma can
//!   move: a control-barrier condition on b with the class-K gain omega / g, which with
//!   sigma' = a / v + v sin(sigma) / r_iT is a bound on a. Inside the half, b decays at most
//!   exponentially and never reaches 0, so the pursuer never reverses its sense of rotation; at
//!   b = g the bound lies at or beyond the saturation, so the guard switches on continuously.
//!   Outside it (a start the paper excludes, or a pursuer pushed across by a
//!   safety filter or a learned residual) the bound asks for a turn back into the half, at up
//!   to a_max.
//! - [`GuidanceParams::repulsion_ramp`] w_r [m]: delta_i in {0, 1} becomes the C1 weight
//!   `w = s^2 (3 - 2 s)`, `s = clamp((r_s - r_ij) / w_r, 0, 1)`: 0 when C_i enters the sensing
//!   range, 1 once it is w_r closer. S_i no longer jumps at the switch-on. The law treats w as
//!   constant (as it treats e_j), so w' is, like e_j', a disturbance it does not cancel.
//! - [`GuidanceParams::repulsion_bound`] B [m/s]: the repulsive term of S_i,
//!   `R = w (eta / Delta^2) G (e_i - e_j)`, becomes `B tanh(R / B)`, and its derivative in the
//!   bracket is scaled by `1 - tanh^2(R / B)` accordingly, so the law still cancels exactly what
//!   it cancels in the paper. |R| < B keeps the manifold S_i = 0 reachable (it needs
//!   |e_i'| = |lambda e_i - R| <= v) whenever |lambda e_i| + B <= v; for |R| << B the term is the
//!   paper's.
//!
//! [`GuidanceParams::remedied`] is the combination measured best in `docs/safety.md`.
//!
//! # Target feed-forward (a departure from the paper, off by default)
//!
//! The paper's target is stationary, so its law models e_i' = -v cos(sigma_i). For a target
//! moving at constant velocity u, with u_r and u_theta its components along and across the
//! pursuer's line of sight ([`TargetRate`]), the range dynamics are
//!
//! ```text
//! e_i'  = -v cos(sigma_i) + u_r
//! e_i'' = a_i sin(sigma_i) + (v sin(sigma_i) - u_theta)^2 / r_iT
//! ```
//!
//! (derived in `docs/moving-target.md`). The feed-forward variant
//! ([`GuidanceLaw::command_feedforward`], the `target_feedforward` keyword of
//! [`crate::env::config::EnvConfig`]) puts these in place of the stationary ones: S_i uses the true
//! e_i', the bracket's centripetal term becomes `-(v sin(sigma_i) - u_theta)^2 / r_iT`, its
//! `lambda v cos(sigma_i)` becomes `-lambda e_i'`, and the repulsive term's rate uses the true
//! e_i' as well, so that away from saturation S_i' = -K sign(S_i) holds for a constant-velocity
//! target as it does for a stationary one in the paper. With u = 0 it is the paper's law;
//! without the option the paper's law runs, bit for bit. The rotation guard keeps its
//! stationary-target bound.

use std::f64::consts::{FRAC_PI_2, PI};

use crate::error::{number, require_non_negative, require_positive, EncircleError, Result};
use crate::geometry::Relative;

/// Smallest |sin(sigma)| the law divides by.
pub const SIN_BEARING_FLOOR: f64 = 1e-9;
/// Smallest range [m] the centripetal term divides by.
pub const RANGE_FLOOR: f64 = 1e-9;
/// Largest value of any parameter (in its SI unit): with every parameter in
/// [[`MIN_PARAM`], [`MAX_PARAM`]] (or 0 where 0 is allowed), no product in the law overflows.
pub const MAX_PARAM: f64 = 1e9;
/// Smallest value of a parameter that must be positive (in its SI unit).
pub const MIN_PARAM: f64 = 1e-6;

/// Parameters of the guidance law. Defaults are the paper's simulation values. Every value is
/// at most [`MAX_PARAM`] = 1e9 and every one that must be positive at least [`MIN_PARAM`] =
/// 1e-6 (in its SI unit), so that the law stays finite.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceParams {
    /// Common constant speed v of every pursuer [m/s]. Default 40.
    pub speed: f64,
    /// Desired enclosing radius r_d [m]. Default 100.
    pub radius: f64,
    /// Reaching gain K [m/s^2]. Default 10 (the paper's simulations; its own sufficient
    /// condition K > (eta v / Delta^2)(1 - r_s^2 / Delta^2) asks for more than 210, see
    /// [`GuidanceParams::sufficient_gain`]).
    pub k: f64,
    /// Sliding-surface slope lambda [1/s]. Default 0.9.
    pub lam: f64,
    /// Height eta of the repulsive potential [m^2/s]. Default 70000.
    pub eta: f64,
    /// Width Delta of the repulsive potential [m]. Default 100.
    pub width: f64,
    /// Sensing range r_s [m]: pursuers farther than this are not seen. Default 50.
    pub sensing_range: f64,
    /// Saturation a_max of the lateral acceleration [m/s^2]. Default 50 (about 5 g). The paper
    /// gives none; a steady orbit needs v^2 / r_d = 16.
    pub accel_max: f64,
    /// Boundary-layer width phi [m/s]. Default 0: the paper's sign(S). When > 0, sign(S) is
    /// replaced by sat(S / phi), which removes chattering at the price of |S| <= phi instead
    /// of S = 0 (a departure from the paper, off by default).
    pub boundary_layer: f64,
    /// Whether the repulsive term acts (delta_i as in the paper). Default true; false gives
    /// the "no avoidance" comparison law, delta_i = 0 always.
    pub avoidance: bool,
    /// Rotation-sense guard angle g [rad], in [0, pi/2]. Default 0: off, the paper's law.
    /// Addresses sense-of-rotation reversals (sin(sigma) changing sign), which the paper's
    /// analysis excludes by assumption and which precede most collisions that are not a dive
    /// onto C_i: within g of sin(sigma) = 0 the demand is clamped so that the distance b of
    /// sigma to that zero shrinks at most at the rate omega b / g, omega = a_max / v +
    /// v |sin(sigma)| / r_iT the fastest sigma can move. A clockwise pursuer
    /// (sigma in (0, pi)) then never reverses its sense of rotation about the target; one
    /// outside that half is turned back into it (see the module docs).
    pub rotation_guard: f64,
    /// Width w_r [m] of the continuous switch-on of the repulsion, in [0, r_s]. Default 0: off,
    /// the paper's step delta_i in {0, 1}. Addresses the jump of S_i by up to -275 m/s when the
    /// repulsion switches on: delta_i is replaced by a C1 weight rising from 0 at r_ij = r_s to
    /// 1 at r_ij = r_s - w_r (see the module docs).
    pub repulsion_ramp: f64,
    /// Bound B [m/s] on the repulsive term's share of S_i, >= 0. Default 0: off (unbounded,
    /// the paper's term). Addresses the unreachable sliding manifold that makes the law
    /// saturate and dive into the pursuer it avoids: the term R becomes B tanh(R / B), so
    /// |R| < B and S_i = 0 stays reachable while |lambda e_i| + B <= v (see the module docs).
    pub repulsion_bound: f64,
}

impl Default for GuidanceParams {
    fn default() -> Self {
        Self {
            speed: 40.0,
            radius: 100.0,
            k: 10.0,
            lam: 0.9,
            eta: 70000.0,
            width: 100.0,
            sensing_range: 50.0,
            accel_max: 50.0,
            boundary_layer: 0.0,
            avoidance: true,
            rotation_guard: 0.0,
            repulsion_ramp: 0.0,
            repulsion_bound: 0.0,
        }
    }
}

impl GuidanceParams {
    /// Checks every field once; the error names the field, its value and the rule.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("speed", self.speed),
            ("radius", self.radius),
            ("k", self.k),
            ("lam", self.lam),
            ("width", self.width),
            ("sensing_range", self.sensing_range),
            ("accel_max", self.accel_max),
        ] {
            require_positive(name, value)?;
            require_magnitude(name, value, MIN_PARAM)?;
        }
        for (name, value) in [("eta", self.eta), ("boundary_layer", self.boundary_layer)] {
            require_non_negative(name, value)?;
            require_magnitude(name, value, 0.0)?;
        }
        require_non_negative("rotation_guard", self.rotation_guard)?;
        if self.rotation_guard > FRAC_PI_2 {
            return Err(EncircleError::invalid(
                "rotation_guard",
                self.rotation_guard,
                "must be <= pi/2 rad (within it sigma is near only one zero of sin(sigma))",
            ));
        }
        require_non_negative("repulsion_ramp", self.repulsion_ramp)?;
        if self.repulsion_ramp > self.sensing_range {
            return Err(EncircleError::invalid(
                "repulsion_ramp",
                self.repulsion_ramp,
                &format!(
                    "must be <= sensing_range = {} m (the weight reaches 1 inside the sensing range)",
                    self.sensing_range
                ),
            ));
        }
        require_non_negative("repulsion_bound", self.repulsion_bound)?;
        require_magnitude("repulsion_bound", self.repulsion_bound, 0.0)?;
        Ok(())
    }

    /// The paper's sufficient reaching gain (eta v / Delta^2)(1 - r_s^2 / Delta^2) [m/s^2]:
    /// 210 with the default parameters, against the K = 10 of its simulations.
    pub fn sufficient_gain(&self) -> f64 {
        let w2 = self.width * self.width;
        self.eta * self.speed / w2 * (1.0 - self.sensing_range * self.sensing_range / w2)
    }

    /// The paper's parameters with the remedies that measured best together in
    /// `docs/safety.md` (1000 random-annulus episodes of 120 s, seeds 20000-20999): the bound
    /// B = 50 m/s on the repulsive term and the rotation guard g = 0.1 rad; the continuous
    /// switch-on did not help on top of them and stays off.
    pub fn remedied() -> Self {
        Self {
            rotation_guard: 0.1,
            repulsion_bound: 50.0,
            ..Self::default()
        }
    }

    /// The lateral acceleration of a steady clockwise orbit on r_d, -v^2 / r_d [m/s^2].
    pub fn orbit_accel(&self) -> f64 {
        -self.speed * self.speed / self.radius
    }
}

/// `Ok` if `value` is 0 or in [`min`, [`MAX_PARAM`]] (`value` is finite and >= 0).
fn require_magnitude(name: &str, value: f64, min: f64) -> Result<()> {
    if value <= MAX_PARAM && (value == 0.0 || value >= min) {
        return Ok(());
    }
    let allowed = if min > 0.0 {
        format!("must be in [{}, {}]", number(min), number(MAX_PARAM))
    } else {
        format!("must be 0 or in (0, {}]", number(MAX_PARAM))
    };
    Err(EncircleError::invalid(name, number(value), &allowed))
}

/// What a law commands for one pursuer in one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// The lateral acceleration to apply, saturated to `[-a_max, a_max]` [m/s^2].
    pub accel: f64,
    /// The acceleration the law asked for before saturation (after the rotation guard, where
    /// it is on) [m/s^2].
    pub demand: f64,
    /// The sliding variable S_i [m/s].
    pub sliding: f64,
    /// Whether the repulsive term acted (delta_i = 1).
    pub repulsion: bool,
}

impl Command {
    /// Whether the demand exceeded the saturation.
    pub fn saturated(&self) -> bool {
        self.demand.abs() > self.accel.abs()
    }
}

/// The target's velocity resolved on a pursuer's line of sight [m/s]: what the feed-forward
/// variant of the law adds to the paper's range dynamics (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TargetRate {
    /// u_r, the target's velocity along the line of sight from the pursuer to the target
    /// (positive: moving away from the pursuer) [m/s].
    pub radial: f64,
    /// u_theta, its component across the line of sight, counter-clockwise positive [m/s].
    pub cross: f64,
}

impl TargetRate {
    /// The target velocity (`vx`, `vy`) [m/s] seen along the line of sight of `own`.
    #[inline]
    pub fn new(own: &Relative, vx: f64, vy: f64) -> Self {
        let (sin, cos) = own.los.sin_cos();
        Self {
            radial: vx * cos + vy * sin,
            cross: -vx * sin + vy * cos,
        }
    }
}

/// A guidance law: the lateral acceleration of one pursuer from its own geometry and that of
/// its nearest colliding pursuer, if any. Laws are stateless, so one instance serves every
/// pursuer of every environment, from any thread.
pub trait GuidanceLaw: Send + Sync + std::fmt::Debug {
    /// The parameters the law was built with.
    fn params(&self) -> &GuidanceParams;
    /// The command for a pursuer with geometry `own`, given its nearest colliding pursuer's.
    fn command(&self, own: &Relative, nearest: Option<&Relative>) -> Command;
    /// The command for pursuer `i` of a swarm whose geometry is `swarm` (one entry per
    /// pursuer, `active[j]` false for pursuers that take no part), given its nearest colliding
    /// pursuer's. Laws that need more than their own geometry and C_i, such as
    /// [`crate::laws::formation::CircularFormationLaw`], override it; the default is
    /// [`GuidanceLaw::command`] on `swarm[i]`.
    fn command_in_swarm(
        &self,
        i: usize,
        swarm: &[Relative],
        _active: &[bool],
        nearest: Option<&Relative>,
    ) -> Command {
        self.command(&swarm[i], nearest)
    }
    /// [`GuidanceLaw::command_in_swarm`] for a target moving at (`vx`, `vy`) [m/s] that the
    /// law knows: the target feed-forward (see the module docs). Only the sliding-mode laws
    /// have a feed-forward variant; [`crate::env::config::EnvConfig::resolve`] refuses the option
    /// for the others, whose default here is their ordinary command.
    fn command_feedforward(
        &self,
        i: usize,
        swarm: &[Relative],
        active: &[bool],
        nearest: Option<&Relative>,
        _velocity: (f64, f64),
    ) -> Command {
        self.command_in_swarm(i, swarm, active, nearest)
    }
}

/// The paper's law, `eqn:ctrl`; with `params.avoidance` false, the same law with the
/// repulsive term switched off (delta_i = 0 always): the baseline that shows what the
/// collision avoidance buys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingModeLaw {
    params: GuidanceParams,
}

impl SlidingModeLaw {
    /// Validates `params` and builds the law.
    pub fn new(params: GuidanceParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The nearest colliding pursuer the law avoids: none when avoidance is off.
    #[inline]
    fn avoided<'a>(&self, nearest: Option<&'a Relative>) -> Option<&'a Relative> {
        nearest.filter(|_| self.params.avoidance)
    }
}

impl GuidanceLaw for SlidingModeLaw {
    fn params(&self) -> &GuidanceParams {
        &self.params
    }

    #[inline]
    fn command(&self, own: &Relative, nearest: Option<&Relative>) -> Command {
        sliding_mode(&self.params, own, self.avoided(nearest), None)
    }

    #[inline]
    fn command_feedforward(
        &self,
        i: usize,
        swarm: &[Relative],
        _active: &[bool],
        nearest: Option<&Relative>,
        (vx, vy): (f64, f64),
    ) -> Command {
        let own = &swarm[i];
        sliding_mode(
            &self.params,
            own,
            self.avoided(nearest),
            Some(TargetRate::new(own, vx, vy)),
        )
    }
}

/// The sliding-mode law on `params`, with or without avoidance as `params.avoidance` says.
pub fn law_for(params: GuidanceParams) -> Result<Box<dyn GuidanceLaw>> {
    Ok(Box::new(SlidingModeLaw::new(params)?))
}

/// `sign(s)` with sign(0) = 0, or `sat(s / phi)` inside a boundary layer of width `phi > 0`.
#[inline]
fn switching(s: f64, phi: f64) -> f64 {
    if phi > 0.0 {
        (s / phi).clamp(-1.0, 1.0)
    } else if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The C1 switch-on weight of the repulsion: 0 at `r_ij >= r_s`, 1 at `r_ij <= r_s - ramp`,
/// `s^2 (3 - 2 s)` in between; `ramp = 0` is the paper's step (1 for every sensed neighbour).
#[inline]
fn switch_on_weight(p: &GuidanceParams, own: &Relative, other: &Relative) -> f64 {
    if p.repulsion_ramp <= 0.0 {
        return 1.0;
    }
    // Positions relative to the target are -r (cos theta, sin theta).
    let (si, ci) = own.los.sin_cos();
    let (sj, cj) = other.los.sin_cos();
    let r_ij = (own.range * ci - other.range * cj).hypot(own.range * si - other.range * sj);
    let s = ((p.sensing_range - r_ij) / p.repulsion_ramp).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// The interval `[lo, hi]` [m/s^2] that [`GuidanceParams::rotation_guard`] allows. With `b`
/// the signed angular distance of sigma into the clockwise half (0, pi) (negative outside it)
/// and `d` = +1 where the nearest zero of sin(sigma) is 0, -1 where it is +-pi (the direction
/// of sigma into the half): `d sigma' >= -omega (b / g)` wherever `b < g`, with
/// `omega = a_max / v + v |sin(sigma)| / r_iT` the fastest sigma can move.
#[inline]
fn rotation_guard_interval(p: &GuidanceParams, own: &Relative, sin_s: f64) -> (f64, f64) {
    let g = p.rotation_guard;
    let sigma = own.bearing;
    let (b, inwards) = if sigma.abs() <= FRAC_PI_2 {
        (sigma, 1.0)
    } else if sigma > 0.0 {
        (PI - sigma, -1.0)
    } else {
        (-(PI + sigma), -1.0)
    };
    if b >= g {
        return (f64::NEG_INFINITY, f64::INFINITY);
    }
    // sigma' = a / v + drift / v with drift = v^2 sin(sigma) / r, and the fastest sigma can
    // move is (a_max + |drift|) / v, so the condition d sigma' >= -((a_max + |drift|) / v)(b / g)
    // reads d a >= -(a_max + |drift|) b / g - d drift.
    let v = p.speed;
    let drift = v * v * sin_s / own.range.max(RANGE_FLOOR);
    let bound = -(p.accel_max + drift.abs()) * b / g - inwards * drift;
    if inwards > 0.0 {
        (bound, f64::INFINITY)
    } else {
        (f64::NEG_INFINITY, -bound)
    }
}

/// `eqn:slid_final` and `eqn:ctrl` for one pursuer; `nearest` is C_i (None: delta_i = 0), with
/// the remedies of [`GuidanceParams`] where they are switched on, and with the target
/// feed-forward when `target` is given (None: the paper's stationary target).
#[inline]
fn sliding_mode(
    p: &GuidanceParams,
    own: &Relative,
    nearest: Option<&Relative>,
    target: Option<TargetRate>,
) -> Command {
    let v = p.speed;
    let (sin_s, cos_s) = own.bearing.sin_cos();
    let e = own.range - p.radius;
    let range = own.range.max(RANGE_FLOOR);
    // Separate expressions, not u = 0 in the moving ones: without the option the arithmetic
    // is the paper's, bit for bit.
    let (e_rate, mut bracket) = match target {
        None => (
            -v * cos_s,
            -v * v * sin_s * sin_s / range + p.lam * v * cos_s,
        ),
        Some(u) => {
            let e_rate = -v * cos_s + u.radial;
            let across = v * sin_s - u.cross;
            (e_rate, -across * across / range - p.lam * e_rate)
        }
    };
    let mut sliding = e_rate + p.lam * e;
    let mut repulsion = false;
    if let Some(j) = nearest {
        let weight = switch_on_weight(p, own, j);
        if weight > 0.0 {
            repulsion = true;
            let w2 = p.width * p.width;
            let diff = e - (j.range - p.radius);
            let gauss = (-diff * diff / (2.0 * w2)).exp();
            // The repulsive term R of S and its rate along the pursuer's own motion.
            let mut term = weight * (p.eta / w2 * gauss * diff);
            let mut term_rate = match target {
                None => weight * (p.eta * v / w2 * gauss * (diff * diff / w2 - 1.0) * cos_s),
                Some(_) => weight * (p.eta / w2 * gauss * (1.0 - diff * diff / w2) * e_rate),
            };
            if p.repulsion_bound > 0.0 {
                let t = (term / p.repulsion_bound).tanh();
                term = p.repulsion_bound * t;
                term_rate *= 1.0 - t * t;
            }
            sliding -= term;
            bracket += term_rate;
        }
    }
    bracket -= p.k * switching(sliding, p.boundary_layer);
    let divisor = if sin_s.abs() >= SIN_BEARING_FLOOR {
        sin_s
    } else if sin_s < 0.0 {
        -SIN_BEARING_FLOOR
    } else {
        SIN_BEARING_FLOOR
    };
    let mut demand = bracket / divisor;
    if p.rotation_guard > 0.0 {
        let (lo, hi) = rotation_guard_interval(p, own, sin_s);
        demand = demand.clamp(lo, hi);
    }
    Command {
        accel: demand.clamp(-p.accel_max, p.accel_max),
        demand,
        sliding,
        repulsion,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::kinematics::{advance, PursuerState, TargetState};
    use std::f64::consts::PI;

    fn rel(range: f64, bearing: f64) -> Relative {
        Relative {
            range,
            los: 0.0,
            bearing,
        }
    }

    #[test]
    fn on_the_circle_the_law_holds_the_orbit() {
        let law = SlidingModeLaw::new(GuidanceParams::default()).unwrap();
        let c = law.command(&rel(100.0, PI / 2.0), None);
        // S = -v cos(pi/2) = -2.4e-15, not exactly 0; so check with the boundary layer too.
        assert!(c.sliding.abs() < 1e-12);
        let smooth = SlidingModeLaw::new(GuidanceParams {
            boundary_layer: 1.0,
            ..Default::default()
        })
        .unwrap();
        let c = smooth.command(&rel(100.0, PI / 2.0), None);
        assert!((c.accel - (-16.0)).abs() < 1e-10, "a = {}", c.accel);
        assert!(!c.saturated());
    }

    #[test]
    fn hand_computed_value_with_repulsion() {
        // v = 40, r = 150 (e = 50), sigma = 1 rad, neighbour at r = 120 (e_j = 20, diff = 30).
        let p = GuidanceParams {
            accel_max: 1e9,
            ..Default::default()
        };
        let law = SlidingModeLaw::new(p).unwrap();
        let c = law.command(&rel(150.0, 1.0), Some(&rel(120.0, 0.3)));
        let (s, co) = (1f64.sin(), 1f64.cos());
        let g = (-900.0f64 / 20000.0).exp();
        let sliding = -40.0 * co + 0.9 * 50.0 - 7.0 * g * 30.0;
        let bracket = -10.0 * sliding.signum() - 1600.0 * s * s / 150.0
            + 36.0 * co
            + 280.0 * g * (0.09 - 1.0) * co;
        assert!((c.sliding - sliding).abs() < 1e-12);
        assert!((c.demand - bracket / s).abs() < 1e-10);
        assert!(c.repulsion);
        // The comparison law ignores the neighbour.
        let free = SlidingModeLaw::new(GuidanceParams {
            avoidance: false,
            ..p
        })
        .unwrap()
        .command(&rel(150.0, 1.0), Some(&rel(120.0, 0.3)));
        assert!((free.sliding - (-40.0 * co + 45.0)).abs() < 1e-12 && !free.repulsion);
    }

    #[test]
    fn saturation_is_never_exceeded_and_the_singularity_saturates() {
        let p = GuidanceParams::default();
        let law = SlidingModeLaw::new(p).unwrap();
        for k in 0..=400 {
            let sigma = -PI + 2.0 * PI * f64::from(k) / 400.0;
            for r in [1e-3, 10.0, 100.0, 700.0] {
                let c = law.command(&rel(r, sigma), Some(&rel(r * 0.9, 0.0)));
                assert!(c.accel.is_finite() && c.accel.abs() <= p.accel_max);
            }
        }
        // Heading straight at the target: the demand is enormous and saturates.
        let c = law.command(&rel(500.0, 0.0), None);
        assert_eq!(c.accel.abs(), p.accel_max);
        assert!(c.saturated());
        // Exactly on the target: still finite.
        assert!(law.command(&rel(0.0, 0.5), None).accel.is_finite());
    }

    /// With the repulsion off and no saturation, S decreases at rate K (S' = -K sign(S)).
    #[test]
    fn sliding_variable_decreases_at_rate_k() {
        let p = GuidanceParams {
            accel_max: 1e9,
            avoidance: false,
            ..Default::default()
        };
        let law = SlidingModeLaw::new(p).unwrap();
        let target = TargetState::at(0.0, 0.0);
        // 400 m out, bearing 0.6 rad: S > 0 well away from the singularity.
        let mut s = PursuerState {
            x: 400.0,
            y: 0.0,
            heading: PI + 0.6,
        };
        let dt = 1e-4;
        let first = law.command(&Relative::new(&s, &target), None);
        assert!(first.sliding > 5.0);
        let steps = 20_000; // 2 s
        for _ in 0..steps {
            let c = law.command(&Relative::new(&s, &target), None);
            s = advance(s, p.speed, c.accel, dt);
        }
        let last = law.command(&Relative::new(&s, &target), None);
        let rate = (last.sliding - first.sliding) / (steps as f64 * dt);
        assert!((rate + p.k).abs() < 0.01, "dS/dt = {rate}");
    }

    #[test]
    fn boundary_layer_makes_the_switching_linear() {
        assert_eq!(switching(0.5, 2.0), 0.25);
        assert_eq!(switching(-5.0, 2.0), -1.0);
        assert_eq!(switching(0.0, 0.0), 0.0);
        assert_eq!(switching(-1e-300, 0.0), -1.0);
    }

    #[test]
    fn invalid_parameters_are_named() {
        let err = SlidingModeLaw::new(GuidanceParams {
            width: 0.0,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("`width` = 0"));
        assert!(GuidanceParams {
            speed: f64::NAN,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!((GuidanceParams::default().sufficient_gain() - 210.0).abs() < 1e-9);
    }

    #[test]
    fn parameters_are_bounded_so_the_law_stays_finite() {
        let with = |f: fn(&mut GuidanceParams)| {
            let mut p = GuidanceParams::default();
            f(&mut p);
            p.validate()
        };
        let err = with(|p| p.width = 8e-116).unwrap_err().to_string();
        assert!(
            err.contains("`width` = 8e-116") && err.contains("[1e-6, 1000000000]"),
            "{err}"
        );
        assert!(with(|p| p.speed = 1e10).is_err());
        assert!(with(|p| p.eta = 1e300).is_err());
        assert!(with(|p| p.boundary_layer = 1e-300).is_ok());
        assert!(with(|p| p.eta = 0.0).is_ok());
        let extreme = GuidanceParams {
            speed: MAX_PARAM,
            k: MAX_PARAM,
            lam: MAX_PARAM,
            eta: MAX_PARAM,
            width: MIN_PARAM,
            sensing_range: MAX_PARAM,
            accel_max: MAX_PARAM,
            ..GuidanceParams::default()
        };
        extreme.validate().unwrap();
        assert!(extreme.sufficient_gain().is_finite());
        for (range, bearing, other) in [(1e-12, 0.0, 1e12), (1e12, 1e-12, 1e-12)] {
            let c = sliding_mode(&extreme, &rel(range, bearing), Some(&rel(other, 1.0)), None);
            assert!(c.accel.is_finite() && c.sliding.is_finite(), "{c:?}");
        }
    }

    /// The geometry of a pursuer at `range` [m] on the target's +x side, flying with bearing
    /// `bearing`, and of a neighbour at `range_j` [m] placed `gap` [m] away from it.
    fn pair_at_gap(range: f64, bearing: f64, range_j: f64, gap: f64) -> (Relative, Relative) {
        // Positions relative to the target are -r (cos theta, sin theta); own los = pi.
        let cos_psi = (range * range + range_j * range_j - gap * gap) / (2.0 * range * range_j);
        let own = rel(range, bearing);
        let own = Relative { los: PI, ..own };
        let other = Relative {
            range: range_j,
            los: PI - cos_psi.acos(),
            bearing: 1.0,
        };
        (own, other)
    }

    fn remedied_law(p: GuidanceParams) -> SlidingModeLaw {
        SlidingModeLaw::new(p).unwrap()
    }

    #[test]
    fn rotation_guard_clamps_a_turn_across_sigma_zero() {
        // 300 m out, heading almost at the target (sigma = 0.05) with K = 210: S > 0 and the
        // law turns right at -a_max, across sigma = 0.
        let own = rel(300.0, 0.05);
        let k210 = GuidanceParams {
            k: 210.0,
            ..Default::default()
        };
        let paper = remedied_law(k210).command(&own, None);
        assert_eq!(paper.accel, -50.0);
        let p = GuidanceParams {
            rotation_guard: 0.1,
            ..k210
        };
        let guarded = remedied_law(p).command(&own, None);
        // sigma' >= -omega b / g: a >= -(a_max + drift) b / g - drift, drift = v^2 sin / r.
        let drift = 1600.0 * 0.05f64.sin() / 300.0;
        let bound = -(50.0 + drift) * 0.05 / 0.1 - drift;
        assert!((guarded.accel - bound).abs() < 1e-12, "{}", guarded.accel);
        // Far from sin(sigma) = 0 the guard changes nothing, bit for bit.
        for sigma in [0.1, 0.5, 1.5, 3.0] {
            let own = rel(300.0, sigma);
            assert_eq!(
                remedied_law(p).command(&own, None),
                remedied_law(k210).command(&own, None),
                "sigma = {sigma}"
            );
        }
    }

    #[test]
    fn rotation_guard_turns_a_counter_clockwise_pursuer_back() {
        let p = GuidanceParams {
            rotation_guard: 0.1,
            ..Default::default()
        };
        // sigma = -0.5: outside the clockwise half; the guard asks for a left turn at a_max.
        assert_eq!(remedied_law(p).command(&rel(300.0, -0.5), None).accel, 50.0);
        // Near pi from outside (sigma = -pi + 0.3, just past pi): turn right.
        assert_eq!(
            remedied_law(p).command(&rel(300.0, -PI + 0.3), None).accel,
            -50.0
        );
    }

    #[test]
    fn rotation_guard_switches_on_at_the_saturation() {
        let p = GuidanceParams {
            rotation_guard: 0.1,
            ..Default::default()
        };
        // Just inside the band (b = g - 1e-9), near 0 and near pi, far and near the target: the
        // bounds are the saturation, up to the 1e-9 rad.
        for (sigma, range) in [
            (0.1 - 1e-9, 300.0),
            (PI - 0.1 + 1e-9, 300.0),
            (PI - 0.1 + 1e-9, 40.0),
        ] {
            let own = rel(range, sigma);
            let (lo, hi) = rotation_guard_interval(&p, &own, sigma.sin());
            assert!(
                lo <= -p.accel_max + 1e-6 && hi >= p.accel_max - 1e-6,
                "({lo}, {hi})"
            );
            assert!(lo.is_finite() || hi.is_finite());
        }
    }

    /// Counts the sign changes of sin(sigma) of one pursuer under `p` over `seconds` [s].
    fn reversals(p: GuidanceParams, start: PursuerState, seconds: f64) -> (u32, f64) {
        let law = remedied_law(p);
        let target = TargetState::at(0.0, 0.0);
        let mut s = start;
        let (mut count, mut last) = (0, Relative::new(&s, &target).bearing.sin());
        for _ in 0..(seconds / 0.01) as usize {
            let r = Relative::new(&s, &target);
            if r.bearing.sin() * last < 0.0 {
                count += 1;
            }
            last = r.bearing.sin();
            s = advance(s, p.speed, law.command(&r, None).accel, 0.01);
        }
        (count, Relative::new(&s, &target).bearing)
    }

    #[test]
    fn rotation_guard_prevents_the_reversals_of_k_210() {
        // The sufficient gain K = 210 makes the law bang-bang across sigma = 0
        // (docs/reproduction.md, finding 3).
        let start = PursuerState {
            x: 400.0,
            y: 0.0,
            heading: PI + 0.3,
        };
        let k210 = GuidanceParams {
            k: 210.0,
            ..Default::default()
        };
        assert!(reversals(k210, start, 30.0).0 > 0);
        let guarded = GuidanceParams {
            rotation_guard: 0.1,
            ..k210
        };
        assert_eq!(reversals(guarded, start, 30.0).0, 0);
        // From counter-clockwise, the guard brings it back once and then keeps it.
        let ccw = PursuerState {
            heading: PI - 0.5,
            ..start
        };
        let (count, end) = reversals(guarded, ccw, 30.0);
        assert_eq!(count, 1);
        assert!(end > 0.0 && end < PI, "sigma = {end}");
    }

    #[test]
    fn repulsion_ramp_weights_the_switch_on() {
        // e = 50, sigma = 1, C_i at r = 120 (e_i - e_j = 30) and 45 m away.
        let (own, other) = pair_at_gap(150.0, 1.0, 120.0, 45.0);
        let p = GuidanceParams {
            repulsion_ramp: 20.0,
            accel_max: 1e9,
            ..Default::default()
        };
        let ramped = remedied_law(p).command(&own, Some(&other));
        let step = remedied_law(GuidanceParams {
            repulsion_ramp: 0.0,
            ..p
        })
        .command(&own, Some(&other));
        let free = remedied_law(p).command(&own, None);
        // s = (50 - 45) / 20 = 0.25, w = s^2 (3 - 2 s) = 0.15625.
        let w = 0.15625;
        assert!((ramped.sliding - (free.sliding + w * (step.sliding - free.sliding))).abs() < 1e-9);
        assert!(ramped.repulsion);
        // Once the neighbour is w_r inside the range the weight is 1: the paper's term, bit for
        // bit (the radii keep it at least 30 m away; 31 m is 19 m inside).
        let p = GuidanceParams {
            repulsion_ramp: 15.0,
            ..p
        };
        let (own, other) = pair_at_gap(150.0, 1.0, 120.0, 31.0);
        assert_eq!(
            remedied_law(p).command(&own, Some(&other)),
            remedied_law(GuidanceParams {
                repulsion_ramp: 0.0,
                ..p
            })
            .command(&own, Some(&other))
        );
        // At the edge of the range S does not jump: it is the value without the neighbour.
        let (own, other) = pair_at_gap(150.0, 1.0, 120.0, 50.0 - 1e-9);
        let edge = remedied_law(p).command(&own, Some(&other));
        assert!((edge.sliding - free.sliding).abs() < 1e-9);
    }

    #[test]
    fn repulsion_bound_caps_the_term_and_its_rate() {
        let p = GuidanceParams {
            repulsion_bound: 20.0,
            accel_max: 1e9,
            ..Default::default()
        };
        let (own, other) = (rel(150.0, 1.0), rel(120.0, 0.3));
        let bounded = remedied_law(p).command(&own, Some(&other));
        let (s, co) = (1f64.sin(), 1f64.cos());
        let g = (-900.0f64 / 20000.0).exp();
        let term = 7.0 * g * 30.0;
        let t = (term / 20.0).tanh();
        let sliding = -40.0 * co + 45.0 - 20.0 * t;
        let bracket = -10.0 * sliding.signum() - 1600.0 * s * s / 150.0
            + 36.0 * co
            + (1.0 - t * t) * 280.0 * g * (0.09 - 1.0) * co;
        assert!((bounded.sliding - sliding).abs() < 1e-12);
        assert!((bounded.demand - bracket / s).abs() < 1e-9);
        // The repulsive share of S stays below B whatever the gap.
        let free = remedied_law(p).command(&own, None).sliding;
        for r_j in [55.0, 80.0, 100.0, 130.0, 149.0] {
            let c = remedied_law(p).command(&own, Some(&rel(r_j, 0.3)));
            assert!((free - c.sliding).abs() <= 20.0, "r_j = {r_j}");
        }
        // At zero gap the term vanishes and the bound changes nothing, bit for bit.
        assert_eq!(
            remedied_law(p).command(&own, Some(&rel(150.0, 0.3))),
            remedied_law(GuidanceParams {
                repulsion_bound: 0.0,
                ..p
            })
            .command(&own, Some(&rel(150.0, 0.3)))
        );
    }

    #[test]
    fn remedied_preset_switches_on_only_remedies() {
        let r = GuidanceParams::remedied();
        r.validate().unwrap();
        assert!(r.rotation_guard > 0.0 && r.repulsion_bound > 0.0);
        let paper_fields = GuidanceParams {
            rotation_guard: 0.0,
            repulsion_ramp: 0.0,
            repulsion_bound: 0.0,
            ..r
        };
        assert_eq!(paper_fields, GuidanceParams::default());
    }

    #[test]
    fn remedy_parameters_are_validated() {
        for (p, name) in [
            (
                GuidanceParams {
                    rotation_guard: -0.1,
                    ..Default::default()
                },
                "`rotation_guard` = -0.1",
            ),
            (
                GuidanceParams {
                    rotation_guard: 2.0,
                    ..Default::default()
                },
                "`rotation_guard` = 2",
            ),
            (
                GuidanceParams {
                    repulsion_ramp: 60.0,
                    ..Default::default()
                },
                "`repulsion_ramp` = 60",
            ),
            (
                GuidanceParams {
                    repulsion_bound: f64::NAN,
                    ..Default::default()
                },
                "`repulsion_bound` = NaN",
            ),
        ] {
            let msg = p.validate().unwrap_err().to_string();
            assert!(msg.contains(name), "{msg}");
        }
        assert!(GuidanceParams {
            rotation_guard: FRAC_PI_2,
            repulsion_ramp: 50.0,
            ..Default::default()
        }
        .validate()
        .is_ok());
    }
}
