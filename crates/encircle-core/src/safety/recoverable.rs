//! Recoverable starts: whether two constant-speed pursuers with bounded lateral acceleration
//! can still be kept at least a distance D apart, whatever they do from now on.
//!
//! Both pursuers fly at the speed v [m/s] with `|a| <= a_max` [m/s^2], so each turns on
//! circles no tighter than `R = v^2 / a_max` [m] and its heading changes by at most `v s / R`
//! [rad] in `s` seconds. Two one-sided tests bracket the exact (hard) answer:
//!
//! - **Unrecoverable, proven** ([`pair_unrecoverable`]). Whatever either pursuer does, its unit
//!   heading `t(s)` stays within `|t(s) - t(0)| <= 2 sin(min(v s / R, pi) / 2)` of the initial
//!   one, so its position after `t` seconds lies within
//!   `dev(t) = 4 R (1 - cos(v t / (2 R)))` [m] (for `v t <= pi R`) of the straight-line point
//!   `p + v t t(0)`. The pair's distance at time t is therefore at most
//!   `U(t) = |p_j - p_i + v t (t_j(0) - t_i(0))| + 2 dev(t)`, for *every* pair of manoeuvres.
//!   If `U(t) < D` at some `t` in `[0, pi R / v]`, every pair of manoeuvres brings the two
//!   within D: the start is unrecoverable. The test evaluates U at the straight-line closest
//!   approach and on [`SAMPLES`] evenly spaced times; any one value below D is a proof, so
//!   sampling never makes the flag unsound, only (slightly) less complete.
//! - **Recoverable, certified** ([`pair_escape_certified`]). If both can escape in the same
//!   sense and keep D, the escape-circle barrier of [`crate::safety`] is `h >= 0` for that
//!   sense: the pair is recoverable by that very manoeuvre.
//!
//! Between the two lie pairs that neither test decides (for instance ones that could only
//! part by turning in opposite senses); [`classify_pair`] reports them as
//! [`Recovery::Undecided`]. A start of n pursuers is flagged unrecoverable when one of its
//! pairs is ([`unrecoverable_pair`]): no controller, however good, can then avoid a collision
//! at radius D, so a collision rate "from recoverable starts" leaves exactly those out.

use crate::geometry::kinematics::PursuerState;
use crate::safety::escape_barrier;

/// Evenly spaced times on `[0, pi R / v]` at which the bound U(t) is evaluated.
pub const SAMPLES: usize = 64;

/// What can be said about one pair (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Every pair of bounded-turn manoeuvres brings the two within D (proven).
    Unrecoverable,
    /// Both escaping in the same sense keeps them at least D apart (certified).
    Recoverable,
    /// Neither test decides.
    Undecided,
}

/// The largest distance [m] that pursuer `i`, having flown `t` seconds with any bounded turn,
/// can be from its straight-line point `p + v t t(0)`: `4 R (1 - cos(v t / (2 R)))` for
/// `v t <= pi R`.
fn deviation(radius: f64, speed: f64, t: f64) -> f64 {
    let half_turn = (speed * t / (2.0 * radius)).min(std::f64::consts::FRAC_PI_2);
    4.0 * radius * (1.0 - half_turn.cos())
}

/// An upper bound [m] on the distance of the pair at time `t` [s], valid for every pair of
/// manoeuvres with `|a| <= a_max` at the speed `speed`.
fn distance_bound(i: &PursuerState, j: &PursuerState, speed: f64, radius: f64, t: f64) -> f64 {
    let (si, ci) = i.heading.sin_cos();
    let (sj, cj) = j.heading.sin_cos();
    let dx = j.x - i.x + speed * t * (cj - ci);
    let dy = j.y - i.y + speed * t * (sj - si);
    dx.hypot(dy) + 2.0 * deviation(radius, speed, t)
}

/// Whether no pair of manoeuvres at speed `speed` [m/s] with `|a| <= accel_max` [m/s^2] can
/// keep `i` and `j` at least `margin` D [m] apart (a proof by the bound U(t) of the module
/// docs; `false` means "not proven", not "recoverable").
pub fn pair_unrecoverable(
    i: &PursuerState,
    j: &PursuerState,
    speed: f64,
    accel_max: f64,
    margin: f64,
) -> bool {
    let radius = speed * speed / accel_max;
    let horizon = std::f64::consts::PI * radius / speed;
    // The straight-line closest approach, where the bound is often smallest.
    let (si, ci) = i.heading.sin_cos();
    let (sj, cj) = j.heading.sin_cos();
    let (rx, ry, ux, uy) = (j.x - i.x, j.y - i.y, speed * (cj - ci), speed * (sj - si));
    let closing = ux * ux + uy * uy;
    let closest = if closing > 0.0 {
        (-(rx * ux + ry * uy) / closing).clamp(0.0, horizon)
    } else {
        0.0
    };
    let sampled = (0..=SAMPLES).map(|k| horizon * k as f64 / SAMPLES as f64);
    std::iter::once(closest)
        .chain(sampled)
        .any(|t| distance_bound(i, j, speed, radius, t) < margin)
}

/// Whether the pair can keep `margin` D [m] by both escaping in the same sense at once (the
/// escape-circle barrier of [`crate::safety`] is >= 0 for the better sense).
pub fn pair_escape_certified(
    i: &PursuerState,
    j: &PursuerState,
    speed: f64,
    accel_max: f64,
    margin: f64,
) -> bool {
    escape_barrier(i, j, speed, accel_max, margin) >= 0.0
}

/// [`Recovery`] of the pair `(i, j)`.
pub fn classify_pair(
    i: &PursuerState,
    j: &PursuerState,
    speed: f64,
    accel_max: f64,
    margin: f64,
) -> Recovery {
    if pair_unrecoverable(i, j, speed, accel_max, margin) {
        Recovery::Unrecoverable
    } else if pair_escape_certified(i, j, speed, accel_max, margin) {
        Recovery::Recoverable
    } else {
        Recovery::Undecided
    }
}

/// The first pair `(i, j)`, `i < j`, of `states` proven unrecoverable at `margin` D [m]
/// ([`pair_unrecoverable`]), or `None`: the start is then not proven unrecoverable. All
/// pursuers share `speed` [m/s] and `accel_max` [m/s^2]. Pairs farther apart than the two can
/// close in half a turn at full speed (`2 v (pi R / v) + D`) are skipped, since U(t) exceeds D
/// for them at every t.
pub fn unrecoverable_pair(
    states: &[PursuerState],
    speed: f64,
    accel_max: f64,
    margin: f64,
) -> Option<(usize, usize)> {
    let reach = 2.0 * std::f64::consts::PI * speed * speed / accel_max + margin;
    let reach_sq = reach * reach;
    (0..states.len()).find_map(|i| {
        (i + 1..states.len()).find_map(|j| {
            let (a, b) = (&states[i], &states[j]);
            let near = (a.x - b.x).powi(2) + (a.y - b.y).powi(2) <= reach_sq;
            (near && pair_unrecoverable(a, b, speed, accel_max, margin)).then_some((i, j))
        })
    })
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
    const D: f64 = 5.0;

    fn at(x: f64, y: f64, heading: f64) -> PursuerState {
        PursuerState { x, y, heading }
    }

    /// The smallest distance over `seconds` [s] when i and j hold the constant accelerations
    /// `a_i`, `a_j` (closest approach inside each step included).
    fn flown(i: PursuerState, j: PursuerState, a_i: f64, a_j: f64, seconds: f64) -> f64 {
        let dt = 0.005;
        let (mut i, mut j, mut min) = (i, j, f64::INFINITY);
        for _ in 0..(seconds / dt).round() as usize {
            let (ni, nj) = (advance(i, V, a_i, dt), advance(j, V, a_j, dt));
            let d = closest_approach((i.x, i.y), (ni.x, ni.y), (j.x, j.y), (nj.x, nj.y));
            min = min.min(d);
            (i, j) = (ni, nj);
        }
        min
    }

    #[test]
    fn the_deviation_bound_holds_for_the_hardest_turn() {
        // The hardest turns and a milder one stay within dev(t) of the straight-line point
        // at every t of the horizon.
        let radius = V * V / A_MAX;
        let start = at(0.0, 0.0, 0.4);
        let (s, c) = start.heading.sin_cos();
        for k in 1..=50 {
            let t = PI * radius / V * f64::from(k) / 50.0;
            for a in [-A_MAX, A_MAX, 20.0] {
                let end = advance(start, V, a, t);
                let off = (end.x - V * t * c).hypot(end.y - V * t * s);
                assert!(off <= deviation(radius, V, t) + 1e-9, "t {t}, a {a}: {off}");
            }
        }
    }

    #[test]
    fn constructed_pairs_are_classified() {
        // Already closer than D.
        let touching = (at(0.0, 0.0, 0.0), at(3.0, 0.0, 1.0));
        // Head-on 20 m apart at 80 m/s closing: a quarter second, too short to turn away.
        let head_on_near = (at(0.0, 0.0, 0.0), at(20.0, 0.5, PI));
        // Head-on 200 m apart: both escaping right part them.
        let head_on_far = (at(0.0, 0.0, 0.0), at(200.0, 0.0, PI));
        // Side by side 6 m apart, parallel: escaping the same way keeps 6 m.
        let parallel = (at(0.0, 0.0, 0.0), at(0.0, 6.0, 0.0));
        for ((i, j), expected) in [
            (touching, Recovery::Unrecoverable),
            (head_on_near, Recovery::Unrecoverable),
            (head_on_far, Recovery::Recoverable),
            (parallel, Recovery::Recoverable),
        ] {
            assert_eq!(classify_pair(&i, &j, V, A_MAX, D), expected, "{i:?} {j:?}");
            assert_eq!(classify_pair(&j, &i, V, A_MAX, D), expected, "{j:?} {i:?}");
        }
        let start = [at(500.0, 0.0, 0.0), head_on_near.0, head_on_near.1];
        assert_eq!(unrecoverable_pair(&start, V, A_MAX, D), Some((1, 2)));
        assert_eq!(
            unrecoverable_pair(&[head_on_far.0, head_on_far.1], V, A_MAX, D),
            None
        );
    }

    #[test]
    fn a_faster_turn_makes_a_near_pair_recoverable() {
        // Head-on 20 m apart: not enough room at a_max = 50 m/s^2 (R = 32 m), enough at
        // 500 m/s^2 (R = 3.2 m).
        let (i, j) = (at(0.0, 0.0, 0.0), at(20.0, 0.0, PI));
        assert!(pair_unrecoverable(&i, &j, V, A_MAX, D));
        assert!(!pair_unrecoverable(&i, &j, V, 500.0, D));
        assert!(pair_escape_certified(&i, &j, V, 500.0, D));
    }

    fn state(half_width: f64) -> impl Strategy<Value = PursuerState> {
        (-half_width..half_width, -half_width..half_width, -PI..PI)
            .prop_map(|(x, y, h)| at(x, y, h))
    }

    proptest! {
        // Proven pairs are a small corner of the square: many draws are rejected.
        #![proptest_config(ProptestConfig {
            cases: 128,
            max_global_rejects: 1 << 16,
            ..ProptestConfig::default()
        })]

        /// A proven-unrecoverable pair collides under every pair of constant turns tried (a
        /// grid of 7 x 7 accelerations in [-a_max, a_max]).
        #[test]
        fn proven_unrecoverable_pairs_collide_under_every_manoeuvre(i in state(12.0), j in state(12.0)) {
            prop_assume!(pair_unrecoverable(&i, &j, V, A_MAX, D));
            for ki in 0..7 {
                for kj in 0..7 {
                    let a_i = -A_MAX + A_MAX * f64::from(ki) / 3.0;
                    let a_j = -A_MAX + A_MAX * f64::from(kj) / 3.0;
                    let min = flown(i, j, a_i, a_j, PI * V / A_MAX);
                    prop_assert!(min < D, "a_i {a_i}, a_j {a_j}: {min}");
                }
            }
        }

        /// A certified pair keeps D when both escape in the sense the barrier picks.
        #[test]
        fn certified_pairs_keep_the_margin_by_escaping(i in state(40.0), j in state(40.0)) {
            prop_assume!(pair_escape_certified(&i, &j, V, A_MAX, D));
            let best = [-A_MAX, A_MAX]
                .map(|a| flown(i, j, a, a, 2.0 * PI * V / A_MAX))
                .into_iter()
                .fold(0.0, f64::max);
            prop_assert!(best >= D - 1e-6, "{best}");
        }
    }
}
