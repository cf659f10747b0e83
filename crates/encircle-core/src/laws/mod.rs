//! The registry of analytic laws: [`LawKind`], the one list of the controllers' names that
//! the configuration (`law`), the binding (`law_names()`) and every front use, and how each
//! name becomes a [`GuidanceLaw`].
//!
//! | name | law | parameters |
//! |---|---|---|
//! | `sliding-mode` | the paper's ([`crate::laws::guidance`]) | as given |
//! | `no-avoidance` | the paper's without the repulsion | `avoidance = false` |
//! | `remedied` | the paper's with its remedies | those of [`GuidanceParams::remedied`] |
//! | `circular-formation` | Sepulchre, Paley & Leonard ([`crate::laws::formation`]) | as given |
//!
//! Adding a law: a variant here (its name, docs, and its arm in [`LawKind::build`]), and the
//! law itself in its own module.
//!
//! The wing also holds each law, one file each: [`guidance`] (the paper's sliding-mode law,
//! avoidance and the remedies as parameters), [`formation`] (the circular formation), and
//! [`control`] (how a law's command and a learned action combine: law, residual, direct).

pub mod control;
pub mod formation;
pub mod guidance;

use crate::choice::choice_enum;
use crate::error::{EncircleError, Result};
use crate::laws::formation::{CircularFormationLaw, FormationParams};
use crate::laws::guidance::{law_for, GuidanceLaw, GuidanceParams};

choice_enum! {
    /// Which guidance law drives the pursuers of an environment: the registry of the analytic
    /// controllers, whose names ([`LawKind::NAMES`]) are the one list every front uses.
    #[derive(Default)]
    pub enum LawKind as "law" {
        /// The paper's law on the parameters as given, or its no-avoidance variant when
        /// `params.avoidance` is false ([`crate::laws::guidance::law_for`]); the default.
        #[default]
        SlidingMode = "sliding-mode",
        /// The paper's law without the repulsion: the parameters with `avoidance` false.
        NoAvoidance = "no-avoidance",
        /// The paper's law with the remedies of [`GuidanceParams::remedied`] switched on: the
        /// parameters with its `rotation_guard` and `repulsion_bound` (see
        /// [`LawKind::params`] for how they compose with given ones).
        Remedied = "remedied",
        /// The circular-formation law of Sepulchre, Paley & Leonard with its default gains
        /// ([`crate::laws::formation::CircularFormationLaw`]), a second baseline.
        CircularFormation = "circular-formation",
    }
}

impl LawKind {
    /// Whether the law is the paper's sliding-mode law (with or without its avoidance and
    /// remedies), which alone has a target feed-forward.
    pub fn is_sliding_mode(self) -> bool {
        self != Self::CircularFormation
    }

    /// The parameters this law runs on, given the resolved ones (`params`, else the
    /// scenario's): unchanged for `sliding-mode` and `circular-formation`, `avoidance` false
    /// for `no-avoidance`, and for `remedied` the remedies of [`GuidanceParams::remedied`]
    /// switched on. A given `rotation_guard` or `repulsion_bound` must then be 0 (off) or
    /// the preset's value: any other would be silently replaced, so it is refused.
    /// Idempotent, so `law = "remedied"` equals `law = "sliding-mode"` with
    /// `params = GuidanceParams::remedied()` bit for bit.
    pub fn params(self, params: GuidanceParams) -> Result<GuidanceParams> {
        match self {
            Self::SlidingMode | Self::CircularFormation => Ok(params),
            Self::NoAvoidance => Ok(GuidanceParams {
                avoidance: false,
                ..params
            }),
            Self::Remedied => {
                let preset = GuidanceParams::remedied();
                for (name, given, wanted) in [
                    (
                        "rotation_guard",
                        params.rotation_guard,
                        preset.rotation_guard,
                    ),
                    (
                        "repulsion_bound",
                        params.repulsion_bound,
                        preset.repulsion_bound,
                    ),
                ] {
                    if given != 0.0 && given != wanted {
                        return Err(EncircleError::invalid(
                            name,
                            given,
                            &format!(
                                "must be 0 or {wanted} under law \"remedied\", which sets it; \
                                 use law \"sliding-mode\" for another value"
                            ),
                        ));
                    }
                }
                Ok(GuidanceParams {
                    rotation_guard: preset.rotation_guard,
                    repulsion_bound: preset.repulsion_bound,
                    ..params
                })
            }
        }
    }

    /// The law of this kind with parameters `params` (passed through [`LawKind::params`]).
    pub fn build(self, params: GuidanceParams) -> Result<Box<dyn GuidanceLaw>> {
        let params = self.params(params)?;
        match self {
            Self::CircularFormation => Ok(Box::new(CircularFormationLaw::new(
                params,
                FormationParams::default(),
            )?)),
            _ => law_for(params),
        }
    }
}
