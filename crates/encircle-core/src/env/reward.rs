//! The reward of one pursuer for one decision, term by term.
//!
//! With e_i the range error at the end of the decision, r_d the desired radius, a_max the
//! acceleration bound, d_i the pursuer's closest approach to any other during the decision:
//!
//! | term | formula | sign |
//! |---|---|---|
//! | range | `range_weight * (1 - min(|e_i| / r_d, 1))` | + (so an early exit never pays) |
//! | collision | `collision_penalty * [d_i < collision_radius]` | - |
//! | effort | `effort_weight * mean over the decision's physics steps of (a_i / a_max)^2` | - |
//! | near miss | `proximity_weight * max(0, 1 - d_i / proximity_radius)^2` | - |
//!
//! The reward is range - collision - effort - near miss. Every weight is finite and >= 0
//! (checked by [`RewardWeights::validate`]); `proximity_radius` is finite and > 0.

use crate::error::{require_non_negative, require_positive, Result};

/// The weights of the reward terms (see the module docs). The defaults live in
/// [`crate::env::config::EnvConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Weight of the range term (dimensionless).
    pub range: f64,
    /// Penalty of a collision during the decision.
    pub collision: f64,
    /// Weight of the mean squared normalised acceleration.
    pub effort: f64,
    /// Weight of the near-miss penalty.
    pub proximity: f64,
    /// Distance [m] below which the near-miss penalty grows, quadratically to 1 at contact.
    pub proximity_radius: f64,
}

/// What the reward is computed from, for one pursuer and one decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionOutcome {
    /// |e_i| at the end of the decision [m].
    pub abs_range_error: f64,
    /// Desired radius r_d [m].
    pub radius: f64,
    /// Whether the pursuer collided during the decision.
    pub collided: bool,
    /// Mean over the decision's physics steps of (a_i / a_max)^2 (dimensionless).
    pub mean_sq_accel: f64,
    /// Closest approach to any other pursuer during the decision [m] (+inf if none near).
    pub min_distance: f64,
}

/// The reward's terms, each with its sign applied.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    /// The range term (>= 0).
    pub range: f64,
    /// Minus the collision penalty (<= 0).
    pub collision: f64,
    /// Minus the effort term (<= 0).
    pub effort: f64,
    /// Minus the near-miss penalty (<= 0).
    pub proximity: f64,
}

impl RewardTerms {
    /// The reward: the sum of the terms.
    pub fn total(&self) -> f64 {
        self.range + self.collision + self.effort + self.proximity
    }
}

impl RewardWeights {
    /// Checks every weight; errors name the public keyword of the field.
    pub fn validate(&self) -> Result<()> {
        require_non_negative("range_weight", self.range)?;
        require_non_negative("collision_penalty", self.collision)?;
        require_non_negative("effort_weight", self.effort)?;
        require_non_negative("proximity_weight", self.proximity)?;
        require_positive("proximity_radius", self.proximity_radius)
    }

    /// The terms of the reward of `outcome`.
    pub fn terms(&self, outcome: &DecisionOutcome) -> RewardTerms {
        let closeness = (1.0 - outcome.min_distance / self.proximity_radius).max(0.0);
        RewardTerms {
            range: self.range * (1.0 - (outcome.abs_range_error / outcome.radius).min(1.0)),
            collision: -self.collision * f64::from(u8::from(outcome.collided)),
            effort: -self.effort * outcome.mean_sq_accel,
            proximity: -self.proximity * closeness * closeness,
        }
    }

    /// The reward of `outcome`: the sum of [`RewardWeights::terms`].
    pub fn reward(&self, outcome: &DecisionOutcome) -> f64 {
        self.terms(outcome).total()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const WEIGHTS: RewardWeights = RewardWeights {
        range: 1.0,
        collision: 50.0,
        effort: 0.1,
        proximity: 2.0,
        proximity_radius: 20.0,
    };

    fn outcome(e: f64, collided: bool, effort: f64, d: f64) -> DecisionOutcome {
        DecisionOutcome {
            abs_range_error: e,
            radius: 100.0,
            collided,
            mean_sq_accel: effort,
            min_distance: d,
        }
    }

    #[test]
    fn range_term_by_hand() {
        // |e| = 25 m of r_d = 100 m: 1 - 0.25.
        let t = WEIGHTS.terms(&outcome(25.0, false, 0.0, f64::INFINITY));
        assert_eq!(t.range, 0.75);
        // Beyond r_d the term is 0, never negative.
        assert_eq!(
            WEIGHTS
                .terms(&outcome(250.0, false, 0.0, f64::INFINITY))
                .range,
            0.0
        );
    }

    #[test]
    fn collision_term_by_hand() {
        let t = WEIGHTS.terms(&outcome(0.0, true, 0.0, 3.0));
        assert_eq!(t.collision, -50.0);
        assert_eq!(
            WEIGHTS.terms(&outcome(0.0, false, 0.0, 30.0)).collision,
            0.0
        );
    }

    #[test]
    fn effort_term_by_hand() {
        // Half of the physics steps at a_max, half at 0: mean (a / a_max)^2 = 0.5.
        let t = WEIGHTS.terms(&outcome(0.0, false, 0.5, f64::INFINITY));
        assert_eq!(t.effort, -0.05);
    }

    #[test]
    fn near_miss_term_by_hand() {
        // d = 15 m of R = 20 m: (1 - 0.75)^2 = 0.0625, times 2.
        let t = WEIGHTS.terms(&outcome(0.0, false, 0.0, 15.0));
        assert_eq!(t.proximity, -0.125);
        // Beyond R, and with nobody near (+inf), nothing.
        assert_eq!(
            WEIGHTS.terms(&outcome(0.0, false, 0.0, 20.0)).proximity,
            0.0
        );
        assert_eq!(
            WEIGHTS
                .terms(&outcome(0.0, false, 0.0, f64::INFINITY))
                .proximity,
            0.0
        );
        // At contact the full weight.
        assert_eq!(WEIGHTS.terms(&outcome(0.0, true, 0.0, 0.0)).proximity, -2.0);
    }

    #[test]
    fn total_by_hand() {
        // 0.9 - 50 - 0.1 * 0.2 - 2 * (1 - 4/20)^2 = 0.9 - 50 - 0.02 - 1.28.
        let r = WEIGHTS.reward(&outcome(10.0, true, 0.2, 4.0));
        assert!((r - (0.9 - 50.0 - 0.02 - 1.28)).abs() < 1e-12, "{r}");
    }

    #[test]
    fn invalid_weights_are_named() {
        for (w, name) in [
            (
                RewardWeights {
                    range: -1.0,
                    ..WEIGHTS
                },
                "range_weight",
            ),
            (
                RewardWeights {
                    collision: f64::NAN,
                    ..WEIGHTS
                },
                "collision_penalty",
            ),
            (
                RewardWeights {
                    effort: f64::INFINITY,
                    ..WEIGHTS
                },
                "effort_weight",
            ),
            (
                RewardWeights {
                    proximity: -0.5,
                    ..WEIGHTS
                },
                "proximity_weight",
            ),
            (
                RewardWeights {
                    proximity_radius: 0.0,
                    ..WEIGHTS
                },
                "proximity_radius",
            ),
        ] {
            let err = w.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("`{name}`")), "{err}");
        }
        assert!(WEIGHTS.validate().is_ok());
    }

    proptest! {
        /// Changing any weight whose term is non-zero changes the reward.
        #[test]
        fn every_weight_acts(
            e in 0.0f64..99.0,
            collided in any::<bool>(),
            effort in 0.01f64..1.0,
            d in 0.0f64..19.0,
            field in 0usize..4,
            delta in 0.1f64..10.0,
        ) {
            let o = outcome(e, collided, effort, d);
            let mut w = WEIGHTS;
            let term_nonzero = match field {
                0 => { w.range += delta; true }
                1 => { w.collision += delta; collided }
                2 => { w.effort += delta; true }
                _ => { w.proximity += delta; true }
            };
            prop_assume!(term_nonzero);
            prop_assert_ne!(w.reward(&o), WEIGHTS.reward(&o));
        }
    }
}
