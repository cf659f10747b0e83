//! A decentralised safety filter that wraps any controller: each pursuer replaces its nominal
//! lateral acceleration by the closest value in `[-a_max, a_max]` that satisfies a control
//! barrier condition for every neighbour it senses.
//!
//! # The barrier: escape circles
//!
//! A constant-speed pursuer with bounded turn rate cannot stop or slow down, and the plain
//! distance between two of them has relative degree 2 in the lateral accelerations. A
//! high-order CBF on the distance leaves no control authority in a head-on encounter (the
//! acceleration enters h'' through `(p_i - p_j) . n_i`, which is 0 there) and its feasibility
//! under `|a| <= a_max` is not guaranteed; a collision-cone CBF has relative degree 1 but the
//! same blind spot and the same lack of a feasibility guarantee. Instead the barrier here asks
//! whether the pair can still *escape*, in the spirit of backup control barrier functions
//! (Chen, Jankovic, Santillo & Ames, "Backup control barrier functions: formulation and
//! comparative study", CDC 2021, arXiv 2104.11332) and of gatekeeper (Agrawal, Chen & Panagou,
//! arXiv 2211.14361), whose decentralised form for Dubins vehicles, R3R (arXiv 2510.06436),
//! also uses loiter circles as the backup set. Here the backup is so simple that the barrier is
//! in closed form:
//!
//! The escape manoeuvre of a pursuer is its hardest turn, `a = -a_max` (right) or `+a_max`
//! (left). It moves on the circle of radius `R = v^2 / a_max` (32 m at v = 40 m/s,
//! a_max = 50 m/s^2) about the centre `c_i = p_i + turn R (-sin chi_i, cos chi_i)`
//! (turn = -1 right, +1 left), which stays fixed while it turns. If both pursuers of a pair
//! escape in the same sense, both move on equal circles at the same angular rate `v / R`, so
//! `p_i - p_j = (c_i - c_j) + w(t)` where `w` rotates at that rate with the constant length
//! `|w| = 2 R |sin((chi_i - chi_j) / 2)|`. Their smallest distance from then on is exactly
//! `| |c_i - c_j| - |w| |`, so
//!
//! ```text
//! h = | |c_i - c_j| - 2 R |sin((chi_i - chi_j) / 2)| | - D
//! ```
//!
//! is >= 0 exactly when the pair can keep a distance of at least D forever by escaping now.
//! Its rate is affine in both accelerations. With `beta_k = 1 - turn a_k / a_max` in `[0, 2]`
//! (0 = escaping), `c_k' = v beta_k t_k` (t_k the unit heading) and
//! `d/dt |w| = -turn v s cos(dchi / 2)(beta_i - beta_j)`, `s = sign(dchi)`,
//! `dchi = chi_i - chi_j` wrapped to `[-pi, pi)`, one gets
//!
//! ```text
//! h' = v (beta_i G_i - beta_j G_j),   G_k = sign(q) (u . t_k + turn s cos(dchi / 2)),
//! q = |c_i - c_j| - |w|,   u = (c_i - c_j) / |c_i - c_j|.
//! ```
//!
//! A pair uses the larger of its right and left barriers (the right one on a tie within
//! 10^-6 m, so that symmetric encounters agree); the pair's safe set is the union of the two.
//! The left escape matters: of 400 000 random pair geometries at 50 m (uniform headings and
//! direction), 6 % have h < 0 for the right escape alone, none for both.
//!
//! **Feasibility.** Escaping (`beta_i = 0`) makes the pursuer's own share of h' zero, for every
//! neighbour whose barrier uses that sense. So while every sensed pair has h >= 0 on the right
//! escape, `a = -a_max` satisfies all the constraints below and the interval is never empty
//! (likewise `+a_max` for the left one); it can be empty only where a pursuer's pairs use
//! opposite senses, or for a pair that enters the sensing range with h < 0. In discrete time the
//! escape is exact too: under the zero-order hold `a = +-a_max` moves the pursuer on that very
//! circle ([`crate::geometry::kinematics::advance`]), so h is then constant from step to step.
//!
//! # The condition, and who takes responsibility
//!
//! The class-K condition is `h' >= -gamma h` with a linear gain gamma [1/s]. In discrete time it
//! is applied with the exact decay of one held step, `gamma_dt = (1 - exp(-gamma dt)) / dt`,
//! which is gamma for small steps and never exceeds 1/dt, so that a step predicted to first
//! order cannot overshoot h = 0. The neighbour's acceleration is not known. Two kinds:
//!
//! - [`FilterKind::Reciprocal`] (default): every pursuer runs the same filter and takes half of
//!   the condition, `v beta_i G_i >= -gamma_dt h / 2` (the split of Wang, Ames & Egerstedt 2017,
//!   "Safety barrier certificates for collisions-free multirobot systems", IEEE T-RO 33(3)). The
//!   two halves add up to the pair's condition, and by the feasibility argument above the
//!   constraint set is never empty while every sensed pair is safe on the right escape.
//! - [`FilterKind::WorstCase`]: the neighbour may do anything in `[-a_max, a_max]`, so the
//!   pursuer takes the whole condition against the worst `beta_j`:
//!   `v beta_i G_i >= -gamma_dt h + 2 v max(G_j, 0)`. It covers neighbours that do not filter
//!   (a one-sided head-on that the reciprocal kind loses, in the tests), but its set is empty
//!   far more often.
//!
//! - [`FilterKind::Priority`] (off unless chosen; for swarms): the pair splits the condition
//!   unevenly by lateral order, `v beta_i G_i >= -w_i gamma_dt h` with
//!   `w_i = 1/2 + (1/2 - w_min) tanh(l_i / L)`, `l_i = (t_i + t_j) x (p_j - p_i) / 2` [m] the
//!   neighbour's offset to the left of the pair's mean heading, `w_min` = [`PRIORITY_FLOOR`]
//!   = 0.25 and `L` = [`PRIORITY_SCALE`] = 10 m. The pursuer on the right takes the larger
//!   share of the allowed decrease, i.e. it is the freer one; for the paper's clockwise swarm
//!   (target on every pursuer's right) that is the one nearer the target, so a pursuer already
//!   on the circle keeps its orbit more and one arriving from outside yields more. The neighbour
//!   computes `l_j = -l_i` and tanh is odd, so `w_i + w_j = 1` (to round-off), as for the
//!   halves; escaping (`beta_i = 0`) still meets `0 >= -w_i gamma_dt h` whenever h >= 0, so the
//!   feasibility argument above holds unchanged. Needs no target position: the order comes from
//!   the sensed states alone.
//!
//! # When the filter is guaranteed collision-free
//!
//! For the reciprocal and priority kinds: let every pursuer share v and a_max and run the
//! filter with the same configuration, and consider continuous time (dt -> 0). For a pair
//! within the sensing range whose two constraints hold (neither step infeasible), the shares
//! add up to the pair's condition `h' >= -gamma h`, so `h(t) >= h(t_0) e^(-gamma (t - t_0))`;
//! where the pair switches between its right and left barrier the larger one is kept, so the
//! union stays >= 0. And h >= 0 implies a distance >= D now (the escape starts where the
//! pursuers are). So the pair never comes closer than D provided (1) it had h >= 0 when it
//! entered the sensing range, which holds whatever the geometry when the range is at least
//! `4 R + D + 2 v dt` (h >= d - 4 R - D for either sense; 134 m with the defaults), and (2)
//! neither pursuer takes an infeasible step while the pair is sensed. (2) can fail only for a
//! pursuer whose pairs use opposite senses (the count is reported as infeasible steps). In
//! discrete time the condition is imposed once per held step, so h can dip by the
//! second-order error of one step. Not covered: neighbours that do not run the filter (use
//! [`FilterKind::WorstCase`]).
//!
//! Either way each constraint is a half-line in the one input a: with the right-hand side rhs,
//! `-turn (v G_i / a_max) a >= rhs - v G_i`. The filter intersects them with `[-a_max, a_max]`
//! in closed form (no QP) and returns the point of that interval closest to `a_nom`. When the intersection is empty it takes the least violation: the
//! smallest uniform relaxation t [m/s] of every constraint that makes it non-empty (found by
//! bisection, each trial an interval intersection), and the point of the relaxed interval
//! closest to `a_nom`; the outcome is then flagged as infeasible.
//!
//! The filter sees only what a pursuer senses: positions and headings of the neighbours within
//! [`SafetyFilter::sensing_range`] (default the law's r_s = 50 m), never their accelerations.
//! All pursuers are assumed to share the speed v and the bound a_max.
//!
//! # Moving obstacles
//!
//! An obstacle ([`crate::perturbations::obstacles`]) is a neighbour that moves on its own path. The filter
//! senses its centre p_o, its velocity u_o and its radius R_o when its edge is within the
//! sensing range, and models it as a point that goes on at u_o without reacting. The barrier
//! is the pursuer's escape circle against the obstacle where it is now: escaping on the circle
//! of centre c_i and radius R, the pursuer's smallest distance to a point at rest at p_o is
//! `| |c_i - p_o| - R |`, so
//!
//! ```text
//! h = | |c_i - p_o| - R | - D - R_o,
//! h' = sign(q) u . (v beta_i t_i - u_o),   q = |c_i - p_o| - R,   u = (c_i - p_o) / |c_i - p_o|,
//! ```
//!
//! with the obstacle's known velocity in the rate (a time-varying barrier with a measured
//! drift). The pursuer takes the whole condition `h' >= -gamma_dt h` under either kind: the
//! obstacle shares none of it, and its motion is sensed rather than assumed worst. The disc
//! radius adds to the margin D. Escaping zeroes the pursuer's own share, so the condition can
//! be infeasible when an obstacle moves towards the escape circle faster than the margin
//! allows; then the least violation is taken, as for pursuers.
//!
//! The wing also holds [`recoverable`]: whether a start can still be kept collision-free.

pub mod recoverable;

use serde::{Deserialize, Serialize};

use crate::error::{require_positive, EncircleError, Result};
use crate::geometry::kinematics::{wrap_angle, PursuerState};
use crate::perturbations::obstacles::DiscState;

/// Who takes responsibility for a pair's barrier condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// Each pursuer of a pair takes half, assuming the other runs the same filter (default).
    #[default]
    Reciprocal,
    /// Each pursuer takes all, against the neighbour's worst acceleration in `[-a_max, a_max]`.
    WorstCase,
    /// The pair splits the condition by lateral order: the pursuer on the right of the pair's
    /// mean heading takes the larger share of the allowed decrease (see "Priority by lateral
    /// order" in the module docs). Off unless chosen.
    Priority,
}

impl FilterKind {
    /// The names accepted by [`FilterKind::parse`].
    pub const NAMES: [&'static str; 3] = ["reciprocal", "worst-case", "priority"];

    /// Parses one of [`FilterKind::NAMES`].
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "reciprocal" => Ok(Self::Reciprocal),
            "worst-case" => Ok(Self::WorstCase),
            "priority" => Ok(Self::Priority),
            _ => Err(EncircleError::UnknownOption {
                what: "safety filter kind".into(),
                value: name.into(),
                allowed: Self::NAMES.join(", "),
            }),
        }
    }

    /// The name [`FilterKind::parse`] reads back.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reciprocal => "reciprocal",
            Self::WorstCase => "worst-case",
            Self::Priority => "priority",
        }
    }
}

/// Configuration of the escape-circle safety filter (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyFilter {
    /// Who takes responsibility for each pair. Default [`FilterKind::Reciprocal`].
    pub kind: FilterKind,
    /// Neighbours farther than this [m] are ignored. Default 50, the law's r_s.
    pub sensing_range: f64,
    /// Safety distance D [m] that the escape must keep. Default 5, the collision radius.
    pub margin: f64,
    /// Linear class-K gain gamma [1/s] of `h' >= -gamma h`: how fast a pair may use up its
    /// escape margin. Default 2.
    pub gain: f64,
}

impl Default for SafetyFilter {
    fn default() -> Self {
        Self {
            kind: FilterKind::Reciprocal,
            sensing_range: 50.0,
            margin: 5.0,
            gain: 2.0,
        }
    }
}

impl SafetyFilter {
    /// Checks every field; the error names the field, its value and the rule.
    pub fn validate(&self) -> Result<()> {
        require_positive("sensing_range", self.sensing_range)?;
        require_positive("margin", self.margin)?;
        require_positive("gain", self.gain)?;
        Ok(())
    }
}

/// What the filter did for one pursuer in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterOutcome {
    /// The acceleration to apply, in `[-a_max, a_max]` [m/s^2].
    pub accel: f64,
    /// Whether `accel` differs from the nominal command clamped to `[-a_max, a_max]`.
    pub intervened: bool,
    /// Whether no acceleration satisfied every constraint (the least violation was taken).
    pub infeasible: bool,
    /// The smallest barrier value h over the sensed neighbours [m]; infinity if none.
    pub barrier: f64,
}

/// One neighbour's constraint `slope * a >= bound` [m/s] on the pursuer's acceleration, and
/// the pair's barrier value h [m].
#[derive(Debug, Clone, Copy)]
struct Constraint {
    slope: f64,
    bound: f64,
    barrier: f64,
}

/// The trigonometry of a pair that both escape senses share: the sines and cosines of the
/// headings, and the wrapped heading difference with those of its half.
#[derive(Debug, Clone, Copy)]
struct PairAngles {
    own: (f64, f64),
    other: (f64, f64),
    dchi: f64,
    half: (f64, f64),
}

impl PairAngles {
    /// `own_sin_cos` is `own.heading.sin_cos()`, computed once per filter call.
    #[inline]
    fn new(own: &PursuerState, own_sin_cos: (f64, f64), other: &PursuerState) -> Self {
        let dchi = wrap_angle(own.heading - other.heading);
        Self {
            own: own_sin_cos,
            other: other.heading.sin_cos(),
            dchi,
            half: (0.5 * dchi).sin_cos(),
        }
    }
}

/// The escape-circle barrier of the pair (own, other) when both turn at a_max in the sense
/// `turn` (-1 right, +1 left), and its constraint on own's a.
#[cfg(test)]
fn branch(
    config: &SafetyFilter,
    own: &PursuerState,
    other: &PursuerState,
    speed: f64,
    accel_max: f64,
    decay: f64,
    turn: f64,
) -> Constraint {
    let angles = PairAngles::new(own, own.heading.sin_cos(), other);
    let share = match config.kind {
        FilterKind::Priority => priority_share(own, angles.own, other, angles.other),
        FilterKind::Reciprocal | FilterKind::WorstCase => 0.5,
    };
    branch_of(
        config, own, other, &angles, speed, accel_max, decay, turn, share,
    )
}

/// [`branch`] with the pair's trigonometry given; `share` is own's share of the allowed
/// decrease under [`FilterKind::Priority`] (unused by the other kinds).
#[inline]
#[allow(clippy::too_many_arguments)]
fn branch_of(
    config: &SafetyFilter,
    own: &PursuerState,
    other: &PursuerState,
    angles: &PairAngles,
    speed: f64,
    accel_max: f64,
    decay: f64,
    turn: f64,
    share: f64,
) -> Constraint {
    let radius = speed * speed / accel_max;
    let (si, ci) = angles.own;
    let (sj, cj) = angles.other;
    // Centres of the escape circles, p + turn R (-sin chi, cos chi).
    let dcx = (own.x - turn * radius * si) - (other.x - turn * radius * sj);
    let dcy = (own.y + turn * radius * ci) - (other.y + turn * radius * cj);
    let centres = dcx.hypot(dcy);
    let dchi = angles.dchi;
    let (half_sin, half_cos) = angles.half;
    let q = centres - 2.0 * radius * half_sin.abs();
    let barrier = q.abs() - config.margin;
    let side = if q >= 0.0 { 1.0 } else { -1.0 };
    // s cos(dchi / 2) with s = sign(dchi): |sin| has a kink at dchi = 0 where 0 is taken.
    let spin = if dchi > 0.0 {
        half_cos
    } else if dchi < 0.0 {
        -half_cos
    } else {
        0.0
    };
    let (ux, uy) = if centres > 0.0 {
        (dcx / centres, dcy / centres)
    } else {
        (0.0, 0.0)
    };
    let g_own = side * (ux * ci + uy * si + turn * spin);
    let g_other = side * (ux * cj + uy * sj + turn * spin);
    let rhs = match config.kind {
        FilterKind::Reciprocal => -0.5 * decay * barrier,
        FilterKind::WorstCase => -decay * barrier + 2.0 * speed * g_other.max(0.0),
        FilterKind::Priority => -share * decay * barrier,
    };
    // v G_i beta_i >= rhs with beta_i = 1 - turn a / a_max.
    Constraint {
        slope: -turn * speed * g_own / accel_max,
        bound: rhs - speed * g_own,
        barrier,
    }
}

/// The smallest share [`FilterKind::Priority`] gives a pursuer: the one that yields still
/// takes this much of the pair's allowed decrease, so that it can approach (with 0 it may
/// never, measured: pursuers hovered at the sensing range outside the circle).
pub const PRIORITY_FLOOR: f64 = 0.25;

/// The lateral offset [m] over which [`FilterKind::Priority`]'s share moves from even to
/// nearly [`PRIORITY_FLOOR`] : 1 - [`PRIORITY_FLOOR`] (tanh(1) = 0.76 of the way at one scale).
pub const PRIORITY_SCALE: f64 = 10.0;

/// Own's share `w` in `[PRIORITY_FLOOR, 1 - PRIORITY_FLOOR]` of the pair's allowed decrease
/// under [`FilterKind::Priority`]: `w = 1/2 + (1/2 - w_min) tanh(l / L)` with the lateral
/// offset `l = (t_i + t_j) x (p_j - p_i) / 2` [m] (positive when the neighbour is on the left
/// of the pair's mean heading), `w_min` = [`PRIORITY_FLOOR`] and `L` = [`PRIORITY_SCALE`].
/// The neighbour computes `-l`, and tanh is odd, so the two shares add up to 1 (to round-off).
#[inline]
fn priority_share(
    own: &PursuerState,
    (si, ci): (f64, f64),
    other: &PursuerState,
    (sj, cj): (f64, f64),
) -> f64 {
    let (dx, dy) = (other.x - own.x, other.y - own.y);
    let lateral = 0.5 * (dy * (ci + cj) - dx * (si + sj));
    0.5 + (0.5 - PRIORITY_FLOOR) * (lateral / PRIORITY_SCALE).tanh()
}

/// Within this many metres the right escape wins a tie with the left one, so that symmetric
/// encounters (where both are equal up to round-off) agree on one sense.
const TIE: f64 = 1e-6;

/// The pair's barrier, the larger of the right and the left escape (the right one on a tie
/// within [`TIE`]), and the constraint of that branch.
#[cfg(test)]
fn constraint(
    config: &SafetyFilter,
    own: &PursuerState,
    other: &PursuerState,
    speed: f64,
    accel_max: f64,
    decay: f64,
) -> Constraint {
    constraint_of(
        config,
        own,
        own.heading.sin_cos(),
        other,
        speed,
        accel_max,
        decay,
    )
}

/// [`constraint`] with `own.heading.sin_cos()` given.
#[inline]
fn constraint_of(
    config: &SafetyFilter,
    own: &PursuerState,
    own_sin_cos: (f64, f64),
    other: &PursuerState,
    speed: f64,
    accel_max: f64,
    decay: f64,
) -> Constraint {
    let angles = PairAngles::new(own, own_sin_cos, other);
    let share = match config.kind {
        FilterKind::Priority => priority_share(own, own_sin_cos, other, angles.other),
        FilterKind::Reciprocal | FilterKind::WorstCase => 0.5,
    };
    let branch = |turn| {
        branch_of(
            config, own, other, &angles, speed, accel_max, decay, turn, share,
        )
    };
    let (right, left) = (branch(-1.0), branch(1.0));
    if left.barrier > right.barrier + TIE {
        left
    } else {
        right
    }
}

/// The pair's escape-circle barrier h [m] (see the module docs): the larger of the right and
/// the left escape's `| |c_i - c_j| - 2 R |sin((chi_i - chi_j) / 2)| | - margin`, with
/// `R = speed^2 / accel_max` [m]; h >= 0 exactly when both escaping in that sense keeps the
/// pair at least `margin` [m] apart. Symmetric in the pair.
pub fn escape_barrier(
    i: &PursuerState,
    j: &PursuerState,
    speed: f64,
    accel_max: f64,
    margin: f64,
) -> f64 {
    let config = SafetyFilter {
        margin,
        ..SafetyFilter::default()
    };
    let angles = PairAngles::new(i, i.heading.sin_cos(), j);
    let branch = |turn| branch_of(&config, i, j, &angles, speed, accel_max, 0.0, turn, 0.5).barrier;
    branch(-1.0).max(branch(1.0))
}

/// The escape-circle barrier of the pursuer against an obstacle `disc` in the sense `turn`
/// (-1 right, +1 left), and its constraint on the pursuer's a (see the module docs, "Moving
/// obstacles").
#[inline]
#[allow(clippy::too_many_arguments)]
fn obstacle_branch(
    config: &SafetyFilter,
    own: &PursuerState,
    (si, ci): (f64, f64),
    disc: &DiscState,
    speed: f64,
    accel_max: f64,
    decay: f64,
    turn: f64,
) -> Constraint {
    let radius = speed * speed / accel_max;
    let dcx = own.x - turn * radius * si - disc.x;
    let dcy = own.y + turn * radius * ci - disc.y;
    let centre = dcx.hypot(dcy);
    let q = centre - radius;
    let barrier = q.abs() - config.margin - disc.radius;
    let side = if q >= 0.0 { 1.0 } else { -1.0 };
    let (ux, uy) = if centre > 0.0 {
        (dcx / centre, dcy / centre)
    } else {
        (0.0, 0.0)
    };
    let g_own = side * (ux * ci + uy * si);
    // The disc's own motion, sensed, enters whole: it neither cooperates nor reacts.
    let rhs = -decay * barrier + side * (ux * disc.vx + uy * disc.vy);
    Constraint {
        slope: -turn * speed * g_own / accel_max,
        bound: rhs - speed * g_own,
        barrier,
    }
}

/// The larger of the right and the left escape's barrier against `disc` (the right one on a
/// tie within [`TIE`]), and the constraint of that branch.
#[inline]
fn obstacle_constraint(
    config: &SafetyFilter,
    own: &PursuerState,
    own_sin_cos: (f64, f64),
    disc: &DiscState,
    speed: f64,
    accel_max: f64,
    decay: f64,
) -> Constraint {
    let branch = |turn| {
        obstacle_branch(
            config,
            own,
            own_sin_cos,
            disc,
            speed,
            accel_max,
            decay,
            turn,
        )
    };
    let (right, left) = (branch(-1.0), branch(1.0));
    if left.barrier > right.barrier + TIE {
        left
    } else {
        right
    }
}

/// The interval of a satisfying every constraint relaxed by `relax` [m/s], intersected with
/// `[-a_max, a_max]`; `lo > hi` when it is empty.
#[inline]
fn interval(
    constraints: impl Iterator<Item = Constraint>,
    accel_max: f64,
    relax: f64,
) -> (f64, f64) {
    let (mut lo, mut hi) = (-accel_max, accel_max);
    for c in constraints {
        let bound = c.bound - relax;
        if c.slope > 0.0 {
            lo = lo.max(bound / c.slope);
        } else if c.slope < 0.0 {
            hi = hi.min(bound / c.slope);
        } else if bound > 0.0 {
            // 0 >= bound fails for every a.
            return (f64::INFINITY, f64::NEG_INFINITY);
        }
    }
    (lo, hi)
}

/// Bisection steps of the least-violation search: the bracket shrinks by 2^-60.
const RELAX_ITERATIONS: usize = 60;

/// The safety filter for one pursuer: the acceleration in `[-a_max, a_max]` closest to `a_nom`
/// that satisfies the escape-circle barrier condition for every neighbour within
/// `config.sensing_range` (see the module docs).
///
/// `own` and every entry of `neighbours` are states (x, y [m], heading [rad]); the pursuer
/// itself must not be among `neighbours`, which may hold pursuers out of range (they are
/// skipped). `speed` v [m/s] and `accel_max` a_max [m/s^2] are shared by all pursuers, `dt` [s]
/// is the physics step over which the result is held. `obstacles` are the obstacles' states
/// at the start of the step (see "Moving obstacles" above; those whose edge is beyond the
/// sensing range are skipped), empty without obstacles. All inputs are taken as finite and
/// positive where they must be; validate `config` with [`SafetyFilter::validate`] once. Allocates
/// nothing.
#[allow(clippy::too_many_arguments)]
pub fn filter(
    config: &SafetyFilter,
    own: &PursuerState,
    speed: f64,
    a_nom: f64,
    accel_max: f64,
    dt: f64,
    neighbours: &[PursuerState],
    obstacles: &[DiscState],
) -> FilterOutcome {
    let nominal = a_nom.clamp(-accel_max, accel_max);
    let range_sq = config.sensing_range * config.sensing_range;
    let in_range = |other: &PursuerState| {
        let (dx, dy) = (own.x - other.x, own.y - other.y);
        dx * dx + dy * dy <= range_sq
    };
    let disc_in_range = |disc: &DiscState| disc.clearance(own.x, own.y) <= config.sensing_range;
    if !neighbours.iter().any(in_range) && !obstacles.iter().any(disc_in_range) {
        // Nobody sensed: no constraint, the nominal command stands.
        return FilterOutcome {
            accel: nominal,
            intervened: false,
            infeasible: false,
            barrier: f64::INFINITY,
        };
    }
    let decay = (-(-config.gain * dt).exp_m1()) / dt;
    let own_sin_cos = own.heading.sin_cos();
    let sensed = || {
        neighbours
            .iter()
            .filter(move |&other| in_range(other))
            .map(move |other| {
                constraint_of(config, own, own_sin_cos, other, speed, accel_max, decay)
            })
            .chain(
                obstacles
                    .iter()
                    .filter(move |&disc| disc_in_range(disc))
                    .map(move |disc| {
                        obstacle_constraint(config, own, own_sin_cos, disc, speed, accel_max, decay)
                    }),
            )
    };
    // One pass for the barrier and the unrelaxed interval, as `interval(sensed(), a_max, 0)`.
    let (mut barrier, mut lo, mut hi, mut empty) = (f64::INFINITY, -accel_max, accel_max, false);
    for c in sensed() {
        barrier = barrier.min(c.barrier);
        if c.slope > 0.0 {
            lo = lo.max(c.bound / c.slope);
        } else if c.slope < 0.0 {
            hi = hi.min(c.bound / c.slope);
        } else if c.bound > 0.0 {
            empty = true;
        }
    }
    if empty {
        (lo, hi) = (f64::INFINITY, f64::NEG_INFINITY);
    }
    let infeasible = lo > hi;
    if infeasible {
        // The violation of constraint k at a is bound_k - slope_k a; the box endpoints bound
        // the smallest uniform relaxation that admits some a from above.
        let worst = |a: f64| sensed().map(|c| c.bound - c.slope * a).fold(0.0, f64::max);
        let (mut low, mut high) = (0.0, worst(-accel_max).min(worst(accel_max)));
        for _ in 0..RELAX_ITERATIONS {
            let mid = 0.5 * (low + high);
            let (l, h) = interval(sensed(), accel_max, mid);
            if l <= h {
                high = mid;
            } else {
                low = mid;
            }
        }
        (lo, hi) = interval(sensed(), accel_max, high);
        if lo > hi {
            // Round-off at the last bisection step: the two ends coincide up to it.
            let mid = 0.5 * (lo + hi);
            (lo, hi) = (mid, mid);
        }
    }
    // max/min rather than clamp: never a panic, whatever the bounds.
    let accel = nominal.max(lo).min(hi).max(-accel_max).min(accel_max);
    FilterOutcome {
        accel,
        intervened: accel != nominal,
        infeasible,
        barrier,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::closest_approach;
    use crate::geometry::kinematics::advance;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    const V: f64 = 40.0;
    const A_MAX: f64 = 50.0;
    const DT: f64 = 0.01;

    fn at(x: f64, y: f64, heading: f64) -> PursuerState {
        PursuerState { x, y, heading }
    }

    /// Runs pursuers from `start` with constant nominal accelerations for `seconds` [s]; those
    /// with `filtered[i]` go through the filter. Returns the smallest distance between any two
    /// (closest approach inside steps) and the number of infeasible filter calls.
    fn encounter(
        config: &SafetyFilter,
        start: &[PursuerState],
        nominal: &[f64],
        filtered: &[bool],
        seconds: f64,
    ) -> (f64, usize) {
        let mut states = start.to_vec();
        let n = states.len();
        let (mut min, mut infeasible) = (f64::INFINITY, 0);
        let mut others = Vec::with_capacity(n);
        let mut accel = vec![0.0; n];
        for _ in 0..(seconds / DT).round() as usize {
            for i in 0..n {
                accel[i] = nominal[i];
                if filtered[i] {
                    others.clear();
                    others.extend((0..n).filter(|&j| j != i).map(|j| states[j]));
                    let out = filter(config, &states[i], V, nominal[i], A_MAX, DT, &others, &[]);
                    accel[i] = out.accel;
                    infeasible += usize::from(out.infeasible);
                }
            }
            let before = states.clone();
            for i in 0..n {
                states[i] = advance(states[i], V, accel[i], DT);
            }
            for i in 0..n {
                for j in i + 1..n {
                    let d = closest_approach(
                        (before[i].x, before[i].y),
                        (states[i].x, states[i].y),
                        (before[j].x, before[j].y),
                        (states[j].x, states[j].y),
                    );
                    min = min.min(d);
                }
            }
        }
        (min, infeasible)
    }

    /// Unfiltered, the pursuers collide; all filtered, they keep more than the margin.
    fn assert_filter_separates(start: &[PursuerState], nominal: &[f64]) {
        assert_kind_separates(FilterKind::Reciprocal, start, nominal);
    }

    /// [`assert_filter_separates`] with the filter of kind `kind`.
    fn assert_kind_separates(kind: FilterKind, start: &[PursuerState], nominal: &[f64]) {
        let config = SafetyFilter {
            kind,
            ..SafetyFilter::default()
        };
        let none = vec![false; start.len()];
        let all = vec![true; start.len()];
        let (unfiltered, _) = encounter(&config, start, nominal, &none, 3.0);
        assert!(unfiltered < 1.0, "unfiltered min distance {unfiltered}");
        let (filtered, infeasible) = encounter(&config, start, nominal, &all, 3.0);
        assert!(filtered > config.margin, "filtered min distance {filtered}");
        assert_eq!(infeasible, 0);
    }

    #[test]
    fn head_on() {
        assert_filter_separates(&[at(0.0, 0.0, 0.0), at(60.0, 0.0, PI)], &[0.0, 0.0]);
    }

    #[test]
    fn crossing() {
        assert_filter_separates(
            &[at(0.0, -40.0, PI / 2.0), at(-40.0, 0.0, 0.0)],
            &[0.0, 0.0],
        );
    }

    /// The paper's collision: a pursuer orbiting r_d = 100 m clockwise overtakes, on the
    /// inside, one that dives from 140 m across its circle just ahead of it.
    #[test]
    fn overtaking() {
        let (ahead, behind): (f64, f64) = (-0.3, 0.0);
        let diving = at(140.0 * ahead.cos(), 140.0 * ahead.sin(), ahead + PI + 0.3);
        let orbiting = at(
            100.0 * behind.cos(),
            100.0 * behind.sin(),
            behind - PI / 2.0,
        );
        assert_filter_separates(&[diving, orbiting], &[0.0, -16.0]);
    }

    #[test]
    fn three_way() {
        let start: Vec<_> = (0..3)
            .map(|k| {
                let a = PI / 2.0 + 2.0 * PI * f64::from(k) / 3.0;
                at(28.0 * a.cos(), 28.0 * a.sin(), a + PI)
            })
            .collect();
        assert_filter_separates(&start, &[0.0; 3]);
    }

    /// The constructed encounters of the reciprocal kind under the priority split.
    #[test]
    fn priority_separates_the_constructed_encounters() {
        constructed_encounters(FilterKind::Priority);
    }

    /// Head-on, crossing, overtaking (the paper's dive) and three-way, all filtered by `kind`.
    fn constructed_encounters(kind: FilterKind) {
        assert_kind_separates(kind, &[at(0.0, 0.0, 0.0), at(60.0, 0.0, PI)], &[0.0, 0.0]);
        assert_kind_separates(
            kind,
            &[at(0.0, -40.0, PI / 2.0), at(-40.0, 0.0, 0.0)],
            &[0.0, 0.0],
        );
        let (ahead, behind): (f64, f64) = (-0.3, 0.0);
        let diving = at(140.0 * ahead.cos(), 140.0 * ahead.sin(), ahead + PI + 0.3);
        let orbiting = at(100.0 * behind.cos(), 100.0 * behind.sin(), -PI / 2.0);
        assert_kind_separates(kind, &[diving, orbiting], &[0.0, -16.0]);
        let three: Vec<_> = (0..3)
            .map(|k| {
                let a = PI / 2.0 + 2.0 * PI * f64::from(k) / 3.0;
                at(28.0 * a.cos(), 28.0 * a.sin(), a + PI)
            })
            .collect();
        assert_kind_separates(kind, &three, &[0.0; 3]);
    }

    /// Clockwise on the circle of radius r [m] at the angle `angle` [rad] about the origin.
    fn on_circle(r: f64, angle: f64) -> PursuerState {
        at(r * angle.cos(), r * angle.sin(), angle - PI / 2.0)
    }

    /// Neighbours on the circle r_d = 100 m at the spacing of 40 pursuers (15.7 m), each at
    /// its orbit command -v^2 / r_d: no kind changes a command, and they keep their spacing.
    #[test]
    fn on_circle_neighbours_are_left_alone() {
        let spacing = 2.0 * PI / 40.0;
        let start: Vec<_> = (0..3)
            .map(|k| on_circle(100.0, -spacing * f64::from(k)))
            .collect();
        let orbit = -V * V / 100.0;
        for kind in [FilterKind::Reciprocal, FilterKind::Priority] {
            let config = SafetyFilter {
                kind,
                ..Default::default()
            };
            for i in 0..3 {
                let others: Vec<_> = (0..3).filter(|&j| j != i).map(|j| start[j]).collect();
                let out = filter(&config, &start[i], V, orbit, A_MAX, DT, &others, &[]);
                assert!(
                    !out.intervened && out.barrier > 0.0,
                    "{kind:?} {i}: {out:?}"
                );
            }
            let (min, infeasible) = encounter(&config, &start, &[orbit; 3], &[true; 3], 3.0);
            assert!(
                min > 15.0 && infeasible == 0,
                "{kind:?}: {min}, {infeasible}"
            );
        }
    }

    /// A pursuer 8 m outside the circle and 0.05 rad behind an orbiter dives onto the circle
    /// at 0.1 rad: the orbiter (on the right of the pair, nearer the target) has priority, so
    /// the priority split corrects its orbit command by a quarter less than the reciprocal one
    /// (14.8 against 19.5 m/s^2), and the pair keeps the margin.
    #[test]
    fn priority_lets_the_inside_pursuer_keep_its_orbit() {
        let orbiter = on_circle(100.0, 0.0);
        let mut arriving = on_circle(108.0, 0.05);
        arriving.heading -= 0.1;
        let orbit = -V * V / 100.0;
        let correction = |kind| {
            let config = SafetyFilter {
                kind,
                ..Default::default()
            };
            let out = filter(&config, &orbiter, V, orbit, A_MAX, DT, &[arriving], &[]);
            (out.accel - orbit).abs()
        };
        let (reciprocal, priority) = (
            correction(FilterKind::Reciprocal),
            correction(FilterKind::Priority),
        );
        assert!(priority < 0.8 * reciprocal, "{priority} vs {reciprocal}");
        let share = |a: &PursuerState, b: &PursuerState| {
            priority_share(a, a.heading.sin_cos(), b, b.heading.sin_cos())
        };
        assert!(share(&orbiter, &arriving) > 0.5 && share(&arriving, &orbiter) < 0.5);
        let config = SafetyFilter {
            kind: FilterKind::Priority,
            ..Default::default()
        };
        let (min, infeasible) = encounter(
            &config,
            &[orbiter, arriving],
            &[orbit, 0.0],
            &[true; 2],
            3.0,
        );
        assert!(
            min > config.margin && infeasible == 0,
            "{min}, {infeasible}"
        );
    }

    /// Against a neighbour that does not filter, only the worst-case kind keeps the margin.
    #[test]
    fn worst_case_covers_a_neighbour_that_does_not_filter() {
        let start = [at(0.0, 0.0, 0.0), at(60.0, 2.0, PI)];
        let nominal = [0.0, 15.0];
        let one_sided = [true, false];
        let reciprocal = SafetyFilter::default();
        let worst = SafetyFilter {
            kind: FilterKind::WorstCase,
            ..reciprocal
        };
        let (r, _) = encounter(&reciprocal, &start, &nominal, &one_sided, 3.0);
        let (w, _) = encounter(&worst, &start, &nominal, &one_sided, 3.0);
        assert!(r < 5.0 && w > 5.0, "reciprocal {r}, worst-case {w}");
    }

    /// Both escaping, the pair moves on fixed circles and h stays constant, also in discrete
    /// time; and h' = v (beta_i G_i - beta_j G_j) matches a finite difference for any a_i, a_j.
    #[test]
    fn barrier_is_constant_under_the_escape_and_its_rate_is_exact() {
        let config = SafetyFilter::default();
        let decay = 1.0;
        for turn in [-1.0, 1.0] {
            let (mut i, mut j) = (at(0.0, 0.0, 0.3), at(35.0, 12.0, 2.5));
            let h0 = branch(&config, &i, &j, V, A_MAX, decay, turn).barrier;
            for _ in 0..1000 {
                i = advance(i, V, turn * A_MAX, DT);
                j = advance(j, V, turn * A_MAX, DT);
            }
            let h1 = branch(&config, &i, &j, V, A_MAX, decay, turn).barrier;
            assert!((h1 - h0).abs() < 1e-9, "turn {turn}: {h0} -> {h1}");
        }
        let (i, j) = (at(0.0, 0.0, 0.3), at(35.0, 12.0, 2.5));
        for turn in [-1.0, 1.0] {
            for (a_i, a_j) in [(0.0, 0.0), (20.0, -35.0), (-50.0, 10.0)] {
                let ci = branch(&config, &i, &j, V, A_MAX, decay, turn);
                let cj = branch(&config, &j, &i, V, A_MAX, decay, turn);
                // v G beta from each side's constraint: slope = -turn v G / a_max.
                let share =
                    |c: &Constraint, a: f64| -turn * c.slope * A_MAX * (1.0 - turn * a / A_MAX);
                let rate = share(&ci, a_i) + share(&cj, a_j);
                let step = 1e-6;
                let h = branch(
                    &config,
                    &advance(i, V, a_i, step),
                    &advance(j, V, a_j, step),
                    V,
                    A_MAX,
                    decay,
                    turn,
                )
                .barrier;
                let numeric = (h - ci.barrier) / step;
                assert!((numeric - rate).abs() < 1e-3, "{numeric} vs {rate}");
            }
        }
    }

    #[test]
    fn neighbours_beyond_the_sensing_range_are_ignored() {
        // Head-on 60 m apart: outside the default 50 m, inside 100 m.
        let (own, other) = (at(0.0, 0.0, 0.0), at(60.0, 0.0, PI));
        let near = SafetyFilter::default();
        let out = filter(&near, &own, V, 0.0, A_MAX, DT, &[other], &[]);
        assert_eq!(
            (out.accel, out.intervened, out.barrier),
            (0.0, false, f64::INFINITY)
        );
        let far = SafetyFilter {
            sensing_range: 100.0,
            ..near
        };
        let out = filter(&far, &own, V, 0.0, A_MAX, DT, &[other], &[]);
        assert!(out.intervened && out.accel < 0.0 && out.barrier.is_finite());
    }

    /// The gain enters through the exact decay of one held step, (1 - exp(-gamma dt)) / dt.
    #[test]
    fn gain_and_step_set_the_permitted_approach() {
        let (own, other) = (at(0.0, 0.0, 0.0), at(45.0, 0.0, PI));
        let run = |gain: f64, dt: f64| {
            let config = SafetyFilter {
                gain,
                ..Default::default()
            };
            filter(&config, &own, V, 0.0, A_MAX, dt, &[other], &[]).accel
        };
        // A larger gain lets the pair use more of its margin: a milder correction.
        assert!(run(1.0, DT) < run(4.0, DT) && run(4.0, DT) < 0.0);
        // A long step decays less than gamma per second would: a stronger correction.
        assert!(run(4.0, 1.0) < run(4.0, DT));
    }

    #[test]
    fn infeasible_takes_the_least_violation() {
        // Parallel, 3 m apart side by side: h < 0 for both escapes, every a violates.
        let own = at(0.0, 0.0, 0.0);
        let others = [at(0.0, 3.0, 0.0), at(30.0, -8.0, 2.0)];
        let config = SafetyFilter::default();
        let out = filter(&config, &own, V, 10.0, A_MAX, DT, &others, &[]);
        assert!(out.infeasible && out.barrier < 0.0);
        let decay = (-(-config.gain * DT).exp_m1()) / DT;
        let worst = |a: f64| {
            others
                .iter()
                .map(|o| {
                    let c = constraint(&config, &own, o, V, A_MAX, decay);
                    c.bound - c.slope * a
                })
                .fold(0.0, f64::max)
        };
        let best = (0..=10_000)
            .map(|k| worst(-A_MAX + 2.0 * A_MAX * f64::from(k) / 10_000.0))
            .fold(f64::INFINITY, f64::min);
        assert!(
            worst(out.accel) <= best + 1e-6,
            "{} vs {best}",
            worst(out.accel)
        );
    }

    #[test]
    fn kinds_parse_and_config_validates() {
        for name in FilterKind::NAMES {
            assert_eq!(FilterKind::parse(name).unwrap().name(), name);
        }
        let err = FilterKind::parse("qp").unwrap_err().to_string();
        assert!(
            err.contains("`qp`") && err.contains("reciprocal, worst-case"),
            "{err}"
        );
        let bad = SafetyFilter {
            margin: 0.0,
            ..Default::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`margin` = 0"));
        let parsed: SafetyFilter = toml::from_str("kind = \"worst-case\"\ngain = 3.0").unwrap();
        assert_eq!(
            parsed,
            SafetyFilter {
                kind: FilterKind::WorstCase,
                gain: 3.0,
                ..Default::default()
            }
        );
        assert!(toml::from_str::<SafetyFilter>("margn = 3.0").is_err());
    }

    fn state() -> impl Strategy<Value = PursuerState> {
        (-70.0..70.0f64, -70.0..70.0f64, -PI..PI).prop_map(|(x, y, heading)| at(x, y, heading))
    }

    proptest! {
        #[test]
        fn output_is_within_the_saturation(
            others in proptest::collection::vec(state(), 0..6),
            a_nom in -200.0..200.0f64,
            worst in any::<bool>(),
            heading in -PI..PI,
        ) {
            let config = SafetyFilter {
                kind: if worst { FilterKind::WorstCase } else { FilterKind::Reciprocal },
                ..Default::default()
            };
            let out = filter(&config, &at(0.0, 0.0, heading), V, a_nom, A_MAX, DT, &others, &[]);
            prop_assert!(out.accel.abs() <= A_MAX, "{}", out.accel);
        }

        /// The two shares of a pair add up to 1, so the pair's condition h' >= -gamma h holds
        /// when both satisfy theirs, as under the reciprocal split.
        #[test]
        fn priority_shares_add_up_to_one(i in state(), j in state()) {
            let share = |a: &PursuerState, b: &PursuerState| {
                priority_share(a, a.heading.sin_cos(), b, b.heading.sin_cos())
            };
            let (wi, wj) = (share(&i, &j), share(&j, &i));
            let allowed = PRIORITY_FLOOR..=1.0 - PRIORITY_FLOOR;
            prop_assert!(allowed.contains(&wi) && (wi + wj - 1.0).abs() < 1e-15, "{wi} {wj}");
        }

        /// The result does not depend on the order of the neighbours, so a grid search and a
        /// brute-force scan give the same bits.
        #[test]
        fn the_order_of_the_neighbours_does_not_matter(
            others in proptest::collection::vec(state(), 1..6),
            a_nom in -A_MAX..A_MAX,
            rotate in 0usize..6,
        ) {
            let config = SafetyFilter::default();
            let own = at(0.0, 0.0, 0.4);
            let mut shuffled = others.clone();
            shuffled.reverse();
            let k = rotate % shuffled.len();
            shuffled.rotate_left(k);
            let a = filter(&config, &own, V, a_nom, A_MAX, DT, &others, &[]);
            let b = filter(&config, &own, V, a_nom, A_MAX, DT, &shuffled, &[]);
            prop_assert_eq!(a.accel.to_bits(), b.accel.to_bits());
            prop_assert_eq!((a.intervened, a.infeasible), (b.intervened, b.infeasible));
        }

        #[test]
        fn a_command_that_satisfies_every_constraint_is_unchanged(
            others in proptest::collection::vec(state(), 0..6),
            a_nom in -A_MAX..A_MAX,
            heading in -PI..PI,
        ) {
            let config = SafetyFilter::default();
            let own = at(0.0, 0.0, heading);
            let decay = (-(-config.gain * DT).exp_m1()) / DT;
            let sensed: Vec<_> = others
                .iter()
                .filter(|o| o.x * o.x + o.y * o.y <= config.sensing_range * config.sensing_range)
                .map(|o| constraint(&config, &own, o, V, A_MAX, decay))
                .collect();
            let out = filter(&config, &own, V, a_nom, A_MAX, DT, &others, &[]);
            if sensed.iter().all(|c| c.slope * a_nom >= c.bound) {
                prop_assert_eq!(out.accel, a_nom);
                prop_assert!(!out.intervened);
            } else if !out.infeasible {
                // Otherwise the result satisfies them all, up to round-off.
                for c in &sensed {
                    prop_assert!(c.slope * out.accel >= c.bound - 1e-9 * c.bound.abs().max(1.0));
                }
            }
            // While every pair is safe on the right escape and picks it, a = -a_max is in
            // the set, so the filter is never infeasible.
            let all_right = others
                .iter()
                .filter(|o| o.x * o.x + o.y * o.y <= config.sensing_range * config.sensing_range)
                .all(|o| {
                    let right = branch(&config, &own, o, V, A_MAX, decay, -1.0);
                    let left = branch(&config, &own, o, V, A_MAX, decay, 1.0);
                    right.barrier >= 0.0 && left.barrier <= right.barrier + TIE
                });
            if all_right {
                prop_assert!(!out.infeasible);
            }
        }
    }
}
