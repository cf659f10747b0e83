//! The world's features and their one merge rule (`perturbations`): a scenario's target
//! motion, obstacles, schedule, sensing and actuator reach the resolved settings as they are,
//! and each one an `EnvConfig` sets replaces the scenario's, the others staying.

use encircle_core::env::config::EnvConfig;
use encircle_core::perturbations::actuator::Actuator;
use encircle_core::perturbations::obstacles::{Motion, ObstacleSpec, RandomObstacles};
use encircle_core::perturbations::sensing::SensingConfig;
use encircle_core::perturbations::target_motion::TargetMotion;
use encircle_core::perturbations::Features;
use encircle_core::scenario::Scenario;

/// Four pursuers with every feature set by the scenario file.
fn scenario_with_every_feature() -> Scenario {
    let text = r#"
        [random_annulus]
        n = 4
        [target_motion]
        kind = "constant-velocity"
        speed = 0.2
        heading = 0.0
        [obstacles]
        count = 1
        radius = 5.0
        speed = 0.5
        motion = "line"
        [[schedule]]
        time = 10.0
        join = 1
        [sensing]
        dropout = 0.1
        [actuator]
        tau = 0.2
    "#;
    Scenario::from_toml(text, "every-feature.toml").unwrap()
}

fn resolved(config: &EnvConfig) -> Features {
    config.resolve_settings().unwrap().scenario.features
}

#[test]
fn a_scenarios_features_reach_the_settings() {
    let scenario = scenario_with_every_feature();
    let config = EnvConfig {
        scenario: scenario.clone(),
        ..EnvConfig::default()
    };
    assert_eq!(resolved(&config), scenario.features);
    assert_eq!(config.resolve_settings().unwrap().num_pursuers(), 5);
}

#[test]
fn each_feature_the_configuration_sets_replaces_the_scenarios() {
    let scenario = scenario_with_every_feature();
    let base = EnvConfig {
        scenario: scenario.clone(),
        ..EnvConfig::default()
    };
    let motion = TargetMotion::Evasive {
        speed: 0.3,
        turn_rate: 0.5,
    };
    let obstacles = ObstacleSpec::Random(RandomObstacles {
        count: 2,
        radius: 7.0,
        speed: 0.25,
        motion: Motion::Circle,
    });
    let overridden = [
        EnvConfig {
            target_motion: Some(motion.clone()),
            ..base.clone()
        },
        EnvConfig {
            obstacles: Some(obstacles.clone()),
            ..base.clone()
        },
        EnvConfig {
            schedule: Some(Vec::new()),
            ..base.clone()
        },
        EnvConfig {
            sensing_delay: 3,
            ..base.clone()
        },
        EnvConfig {
            actuator_tau: 0.5,
            ..base.clone()
        },
    ];
    let expected = [
        Features {
            target_motion: Some(motion),
            ..scenario.features.clone()
        },
        Features {
            obstacles: Some(obstacles),
            ..scenario.features.clone()
        },
        Features {
            schedule: Vec::new(),
            ..scenario.features.clone()
        },
        Features {
            sensing: SensingConfig {
                delay: 3,
                ..SensingConfig::default()
            },
            ..scenario.features.clone()
        },
        Features {
            actuator: Actuator { tau: 0.5 },
            ..scenario.features.clone()
        },
    ];
    for (config, want) in overridden.iter().zip(expected) {
        assert_eq!(resolved(config), want);
    }
}
