//! Control modes: how the guidance law's command and a learned action become the lateral
//! acceleration a pursuer applies, and the one rule set that actions are checked against.
//!
//! | mode | applied acceleration a [m/s^2] | saturated when |
//! |---|---|---|
//! | [`ControlMode::Analytic`] | the law's `sat(a_demand)`; the action is ignored | the law's demand exceeds a_max |
//! | [`ControlMode::Residual`] | `sat(a_base + action * residual_scale)`, a_base the law's saturated command (default) or its demand before saturation ([`ResidualBase`]) | `|a_base + action * residual_scale| > a_max` |
//! | [`ControlMode::Direct`] | `action * a_max` | the action is at its bound, `|action| = 1` |
//!
//! `sat` clamps to `[-a_max, a_max]`. Actions are in `[-1, 1]` and finite; an action that a
//! mode ignores (analytic pursuers, pursuers out of their episode) may be any number.

use crate::choice::choice_enum;
use crate::error::{EncircleError, Result};
use crate::laws::guidance::Command;

choice_enum! {
    /// What drives a pursuer.
    pub enum ControlMode as "control mode" {
        /// The guidance law alone; the action is ignored.
        Analytic = "analytic",
        /// `a = sat(a_law + action * residual_scale)`, action in [-1, 1].
        Residual = "residual",
        /// `a = action * accel_max`, action in [-1, 1].
        Direct = "direct",
    }
}

choice_enum! {
    /// What a residual action is added to.
    #[derive(Default)]
    pub enum ResidualBase as "residual_base" {
        /// The law's saturated command, within [-a_max, a_max] (the default). A residual then
        /// needs `residual_scale` up to 2 a_max to overrule a saturated law.
        #[default]
        Saturated = "saturated",
        /// The law's demand before saturation, which at the repulsion's switch-on can be
        /// several times a_max: the residual corrects what the law asks for, and the sum is
        /// saturated once.
        Demand = "demand",
    }
}

/// How a residual action acts: `a = sat(base + action * scale)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// Acceleration of a residual action of 1 [m/s^2].
    pub scale: f64,
    /// What the residual is added to.
    pub base: ResidualBase,
}

/// The acceleration a control mode applies, and whether the actuator bound was hit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Applied {
    /// Lateral acceleration applied this step [m/s^2], within `[-a_max, a_max]`.
    pub accel: f64,
    /// Whether the bound a_max limited what the controller asked for (see the module table).
    pub saturated: bool,
}

impl ControlMode {
    /// Whether the mode reads its action.
    pub fn uses_action(self) -> bool {
        self != Self::Analytic
    }

    /// The acceleration applied for the law's `command` and the `action` (in [-1, 1], checked
    /// by [`check_actions`]); `residual` and `accel_max` [m/s^2] as configured.
    #[inline]
    pub fn apply(
        self,
        command: &Command,
        action: f64,
        residual: &Residual,
        accel_max: f64,
    ) -> Applied {
        match self {
            Self::Analytic => Applied {
                accel: command.accel,
                saturated: command.saturated(),
            },
            Self::Residual => {
                let base = match residual.base {
                    ResidualBase::Saturated => command.accel,
                    ResidualBase::Demand => command.demand,
                };
                let demand = base + action * residual.scale;
                Applied {
                    accel: demand.clamp(-accel_max, accel_max),
                    saturated: demand.abs() > accel_max,
                }
            }
            Self::Direct => Applied {
                accel: action * accel_max,
                saturated: action.abs() >= 1.0,
            },
        }
    }
}

/// Checks the actions of one decision: E x n values, environment-major, for pursuers with
/// modes `control` (n of them). An action is checked only where it is used: its pursuer's
/// mode reads actions and `in_play` (E x n, or `None` for all) marks the pursuer as still in
/// its episode. Used actions must be finite and in [-1, 1].
pub fn check_actions(
    actions: &[f64],
    control: &[ControlMode],
    in_play: Option<&[bool]>,
) -> Result<()> {
    let n = control.len();
    for (k, &value) in actions.iter().enumerate() {
        let used = control[k % n].uses_action() && in_play.is_none_or(|alive| alive[k]);
        if !used {
            continue;
        }
        if !value.is_finite() {
            return Err(EncircleError::NonFinite {
                name: "actions".into(),
                index: k,
                value,
            });
        }
        if value.abs() > 1.0 {
            return Err(EncircleError::invalid(
                &format!("actions[{k}]"),
                value,
                "must be in [-1, 1]",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEN: Residual = Residual {
        scale: 10.0,
        base: ResidualBase::Saturated,
    };

    fn command(accel: f64, demand: f64) -> Command {
        Command {
            accel,
            demand,
            ..Default::default()
        }
    }

    #[test]
    fn analytic_ignores_the_action_and_reports_the_law() {
        let c = command(50.0, 80.0);
        let a = ControlMode::Analytic.apply(&c, 1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 50.0,
                saturated: true
            }
        );
        let a = ControlMode::Analytic.apply(&command(-16.0, -16.0), -1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: -16.0,
                saturated: false
            }
        );
    }

    #[test]
    fn residual_adds_after_the_law_and_saturates() {
        // -16 + 0.5 * 10 = -11, inside the bound.
        let a = ControlMode::Residual.apply(&command(-16.0, -16.0), 0.5, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: -11.0,
                saturated: false
            }
        );
        // 45 + 1 * 10 = 55 > 50.
        let a = ControlMode::Residual.apply(&command(45.0, 45.0), 1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 50.0,
                saturated: true
            }
        );
        // A saturated law pulled back inside by the residual is not saturated.
        let a = ControlMode::Residual.apply(&command(50.0, 90.0), -1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 40.0,
                saturated: false
            }
        );
    }

    #[test]
    fn residual_on_the_demand_corrects_what_the_law_asks_for() {
        let on_demand = Residual {
            base: ResidualBase::Demand,
            ..TEN
        };
        // The law asks for 90, saturated to 50: -1 * 10 on the demand leaves 80 -> 50, on the
        // saturated command 40.
        let a = ControlMode::Residual.apply(&command(50.0, 90.0), -1.0, &on_demand, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 50.0,
                saturated: true
            }
        );
        let a = ControlMode::Residual.apply(&command(50.0, 90.0), -1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 40.0,
                saturated: false
            }
        );
        // Inside the bound both agree.
        let a = ControlMode::Residual.apply(&command(-16.0, -16.0), 0.5, &on_demand, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: -11.0,
                saturated: false
            }
        );
        assert_eq!(ResidualBase::parse("demand").unwrap(), ResidualBase::Demand);
        assert!(ResidualBase::parse("raw").is_err());
    }

    #[test]
    fn direct_saturates_only_at_the_bound() {
        let a = ControlMode::Direct.apply(&command(50.0, 90.0), 0.25, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: 12.5,
                saturated: false
            }
        );
        let a = ControlMode::Direct.apply(&command(0.0, 0.0), -1.0, &TEN, 50.0);
        assert_eq!(
            a,
            Applied {
                accel: -50.0,
                saturated: true
            }
        );
    }

    #[test]
    fn one_rule_set_for_actions() {
        let modes = [ControlMode::Analytic, ControlMode::Residual];
        // The analytic pursuer's NaN is ignored; the residual one's 0.5 is fine.
        assert!(check_actions(&[f64::NAN, 0.5], &modes, None).is_ok());
        let err = check_actions(&[0.0, 1.5], &modes, None).unwrap_err();
        assert!(err.to_string().contains("actions[1]"), "{err}");
        let err = check_actions(&[0.0, f64::INFINITY], &modes, None).unwrap_err();
        assert!(matches!(err, EncircleError::NonFinite { index: 1, .. }));
        // Out of play: ignored.
        assert!(check_actions(&[0.0, 7.0], &modes, Some(&[true, false])).is_ok());
        assert_eq!(ControlMode::parse("direct").unwrap().name(), "direct");
        assert!(ControlMode::parse("nope").is_err());
    }
}
