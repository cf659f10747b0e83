//! The world's features beyond the paper's setting, held together: how the target moves, the
//! obstacles, the schedule of joining and leaving pursuers, the sensing perturbations and the
//! actuator lag. A [`crate::scenario::Scenario`] holds one [`Features`] value (its
//! `[target_motion]`, `[obstacles]`, `[[schedule]]`, `[sensing]` and `[actuator]` tables), and
//! an [`crate::env::config::EnvConfig`] may override each feature, under one rule
//! ([`Features::overridden_by`]): **a feature the configuration sets replaces the
//! scenario's**; one it leaves unset (`None`, exact sensing, no lag) keeps the scenario's. Each
//! feature is replaced whole: any `sensing_*` keyword set replaces the scenario's whole
//! `[sensing]` table.
//! The RL environments and the recorded runs ([`crate::trajectory`]) merge them the same way.

pub mod actuator;
pub mod obstacles;
pub mod schedule;
pub mod sensing;
pub mod target_motion;

use crate::error::Result;
use crate::perturbations::actuator::Actuator;
use crate::perturbations::obstacles::ObstacleSpec;
use crate::perturbations::schedule::Event;
use crate::perturbations::sensing::SensingConfig;
use crate::perturbations::target_motion::TargetMotion;

/// The features of a world; each defaults to the paper's setting (off).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features {
    /// How the target moves; `None`: at the target's own velocity (stationary by default).
    pub target_motion: Option<TargetMotion>,
    /// Dynamic obstacles ([`crate::perturbations::obstacles`]); `None`: none.
    pub obstacles: Option<ObstacleSpec>,
    /// Pursuers joining and leaving mid-episode (empty: none).
    pub schedule: Vec<Event>,
    /// What the pursuers sense; default exact.
    pub sensing: SensingConfig,
    /// The pursuers' actuator lag; default none (the paper's instantaneous actuator).
    pub actuator: Actuator,
}

/// The features a configuration sets: `None` leaves the scenario's.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Overrides {
    /// Replaces the scenario's target motion.
    pub target_motion: Option<TargetMotion>,
    /// Replaces the scenario's obstacles.
    pub obstacles: Option<ObstacleSpec>,
    /// Replaces the scenario's schedule (`Some(vec![])`: none).
    pub schedule: Option<Vec<Event>>,
    /// Replaces the scenario's sensing.
    pub sensing: Option<SensingConfig>,
    /// Replaces the scenario's actuator.
    pub actuator: Option<Actuator>,
}

impl Features {
    /// These features with each one that `over` sets replaced (the module's one rule).
    pub fn overridden_by(self, over: Overrides) -> Self {
        Self {
            target_motion: over.target_motion.or(self.target_motion),
            obstacles: over.obstacles.or(self.obstacles),
            schedule: over.schedule.unwrap_or(self.schedule),
            sensing: over.sensing.unwrap_or(self.sensing),
            actuator: over.actuator.unwrap_or(self.actuator),
        }
    }

    /// Checks the features that stand alone: the obstacles, the sensing and the actuator
    /// (the target motion and the schedule are checked against their scenario by it).
    pub fn validate(&self) -> Result<()> {
        if let Some(obstacles) = &self.obstacles {
            obstacles.validate()?;
        }
        self.sensing.validate()?;
        self.actuator.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_the_configuration_sets_replaces_the_scenarios_feature() {
        let scenario = Features {
            schedule: vec![Event {
                time: 1.0,
                join: Some(1),
                leave: None,
                range: None,
                angle: None,
                bearing: None,
            }],
            actuator: Actuator { tau: 0.2 },
            ..Features::default()
        };
        let kept = scenario.clone().overridden_by(Overrides::default());
        assert_eq!(kept, scenario);
        let over = Overrides {
            schedule: Some(vec![]),
            actuator: Some(Actuator { tau: 0.5 }),
            sensing: Some(SensingConfig {
                dropout: 0.1,
                ..SensingConfig::default()
            }),
            ..Overrides::default()
        };
        let merged = scenario.overridden_by(over);
        assert!(merged.schedule.is_empty());
        assert_eq!(merged.actuator.tau, 0.5);
        assert_eq!(merged.sensing.dropout, 0.1);
        assert_eq!(merged.target_motion, None);
    }
}
