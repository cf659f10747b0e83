//! Dynamic obstacles through the environment: collisions at the hand-computed time, the
//! observation, the safety filter, `on_collision`, the random draw and snapshots.

use encircle_core::env::config::{ControlSpec, EnvConfig, RunOptions};
use encircle_core::env::episode::CollisionPolicy;
use encircle_core::env::{EnvBatch, OutputBuffers};
use encircle_core::laws::control::ControlMode;
use encircle_core::perturbations::obstacles::{Motion, Obstacle, ObstacleSpec, RandomObstacles};
use encircle_core::safety::FilterKind;
use encircle_core::scenario::Scenario;
use std::f64::consts::PI;

/// A scenario of pursuers at Cartesian (x, y, heading) with the target at the origin.
fn scenario(pursuers: &[(f64, f64, f64)]) -> Scenario {
    let mut text = String::from("name = \"obstacle-test\"\nduration = 60.0\n");
    for (x, y, heading) in pursuers {
        text += &format!("[[pursuers]]\nx = {x:?}\ny = {y:?}\nheading = {heading:?}\n");
    }
    Scenario::from_toml(&text, "test").unwrap()
}

fn env(config: EnvConfig) -> (EnvBatch, OutputBuffers) {
    let mut env = EnvBatch::new(1, config, RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(0), &mut out.view()).unwrap();
    (env, out)
}

/// One pursuer at (0, 1000) flying east at v = 40 m/s (direct control, action 0: straight),
/// and a disc of radius 5 m coming west at 10 m/s from (400.2, 1000).
fn head_on(on_collision: CollisionPolicy) -> EnvConfig {
    EnvConfig {
        scenario: scenario(&[(0.0, 1000.0, 0.0)]),
        control: ControlSpec::All(ControlMode::Direct),
        on_collision,
        obstacles: Some(ObstacleSpec::List(vec![Obstacle::Line {
            radius: 5.0,
            x: 400.2,
            y: 1000.0,
            vx: -10.0,
            vy: 0.0,
        }])),
        ..Default::default()
    }
}

#[test]
fn a_pursuer_driven_into_an_obstacle_collides_at_the_hand_computed_time() {
    // The gap between centres is 400.2 - 50 t; contact when it falls below collision_radius
    // + radius = 10 m, at t = 7.804 s: in the physics step that starts at 7.80 s, which lies
    // in decision 32 (decisions of 0.25 s: [7.75, 8.0)).
    let (mut env, mut out) = env(head_on(CollisionPolicy::Penalize));
    for decision in 1..=31 {
        env.step(None, &mut out.view()).unwrap();
        assert!(!out.collided[0], "decision {decision}");
    }
    let summary = env.summary(0).unwrap();
    assert_eq!((summary.collision, summary.obstacle_collisions), (false, 0));
    env.step(None, &mut out.view()).unwrap();
    assert!(out.collided[0]);
    // Obstacles do not enter the pairwise separation.
    assert_eq!(out.min_distance[0], f64::INFINITY);
    let summary = env.summary(0).unwrap();
    assert_eq!((summary.collision, summary.obstacle_collisions), (true, 1));
    let t = summary.first_collision_time.unwrap();
    assert!((t - 7.80).abs() < 1e-9, "{t}");
    let agent = env.sim().world(0).metrics()[0];
    assert_eq!(agent.obstacle_collision_time, agent.collision_time);
}

#[test]
fn on_collision_acts_on_obstacle_collisions() {
    let mut rewards = vec![];
    for policy in [CollisionPolicy::Terminate, CollisionPolicy::Penalize] {
        let (mut env, mut out) = env(head_on(policy));
        for _ in 0..32 {
            env.step(None, &mut out.view()).unwrap();
        }
        assert!(out.collided[0]);
        assert_eq!(out.terminated[0], policy == CollisionPolicy::Terminate);
        rewards.push(out.rewards[0]);
    }
    let (mut env, mut out) = env(EnvConfig {
        obstacles: None,
        ..head_on(CollisionPolicy::Penalize)
    });
    for _ in 0..32 {
        env.step(None, &mut out.view()).unwrap();
    }
    assert!(!out.collided[0]);
    // The collision penalty (50) is what separates the two rewards.
    assert!((out.rewards[0] - rewards[1] - 50.0).abs() < 1e-3);
}

#[test]
fn obstacles_fill_the_neighbour_slots_by_distance() {
    // P0 at the origin heading east; a disc of radius 5 at (30, 0) moving north (its edge at
    // 25 m, dchi = pi/2), P1 at (0, 40) heading east; r_s = 50 m.
    let config = EnvConfig {
        scenario: scenario(&[(0.0, 0.0, 0.0), (0.0, 40.0, 0.0)]),
        obstacles: Some(ObstacleSpec::List(vec![Obstacle::Line {
            radius: 5.0,
            x: 30.0,
            y: 0.0,
            vx: 0.0,
            vy: 10.0,
        }])),
        ..Default::default()
    };
    let (env, out) = env(config);
    let d = env.obs_dim();
    let o = &out.obs[..d];
    let close = |a: f32, b: f64| (f64::from(a) - b).abs() < 1e-6;
    assert!(close(o[8], 1.0) && close(o[9], 0.5) && close(o[10], 0.0));
    assert!(close(o[11], 0.0) && close(o[12], 1.0));
    assert!(close(o[13], 1.0) && close(o[14], 0.0) && close(o[15], 0.8));
    assert!(close(o[16], 1.0) && close(o[17], 0.0));
    assert!(close(o[18], 0.0));
    // The law's entries do not know the obstacle: P0's nearest colliding neighbour is P1.
    let plain = EnvConfig {
        obstacles: None,
        ..env.config().clone()
    };
    let (_, without) = self::env(plain);
    assert_eq!(o[..8], without.obs[..8]);
    // P1 sees P0 at 40 m and the disc's edge at sqrt(30^2 + 40^2) - 5 = 45 m.
    let o1 = &out.obs[d..2 * d];
    assert!(close(o1[8], 1.0) && close(o1[10], -0.8));
    assert!(close(o1[13], 1.0) && close(o1[14], 0.9 * 0.6) && close(o1[15], -0.9 * 0.8));
}

/// Pursuer 0 on the desired circle (r_d = 100 m) flying clockwise under the law, one disc on
/// the same circle flying counter-clockwise at v / 2: head-on, and the law does not know it.
fn on_the_circle(safety: Option<FilterKind>) -> EnvConfig {
    EnvConfig {
        scenario: scenario(&[(100.0, 0.0, -PI / 2.0)]),
        control: ControlSpec::All(ControlMode::Analytic),
        safety_filter: safety,
        on_collision: CollisionPolicy::Penalize,
        obstacles: Some(ObstacleSpec::List(vec![Obstacle::Circle {
            radius: 5.0,
            cx: 0.0,
            cy: 0.0,
            orbit_radius: 100.0,
            angular_speed: 0.2,
            phase: PI,
        }])),
        max_time: 60.0,
        ..Default::default()
    }
}

#[test]
fn the_filter_avoids_a_head_on_obstacle_that_the_law_hits() {
    for (safety, hits) in [
        (None, true),
        (Some(FilterKind::Reciprocal), false),
        (Some(FilterKind::WorstCase), false),
    ] {
        let (mut env, mut out) = env(on_the_circle(safety));
        for _ in 0..100 {
            env.step(None, &mut out.view()).unwrap();
        }
        let summary = env.summary(0).unwrap();
        assert_eq!(
            summary.obstacle_collisions > 0,
            hits,
            "{safety:?}: {summary:?}"
        );
        if safety.is_some() {
            assert!(summary.filter_intervention_rate > 0.0);
        }
    }
}

#[test]
fn random_obstacles_are_drawn_at_each_reset_and_restored_from_snapshots() {
    let config = EnvConfig {
        obstacles: Some(ObstacleSpec::Random(RandomObstacles {
            count: 4,
            radius: 10.0,
            speed: 0.5,
            motion: Motion::Circle,
        })),
        ..Default::default()
    };
    let mut env = EnvBatch::new(2, config.clone(), RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(3), &mut out.view()).unwrap();
    let first = env.sim().world(0).obstacles().to_vec();
    assert_eq!(first.len(), 4);
    assert_ne!(first, env.sim().world(1).obstacles());
    // The pursuers are drawn first, as without obstacles.
    let mut plain = EnvBatch::new(2, EnvConfig::default(), RunOptions::default()).unwrap();
    let mut plain_out = OutputBuffers::for_env(&plain);
    plain.reset(Some(3), &mut plain_out.view()).unwrap();
    assert_eq!(plain.sim().world(0).x(), env.sim().world(0).x());
    for _ in 0..40 {
        env.step(None, &mut out.view()).unwrap();
    }
    let bytes = env.snapshot(&out.view()).unwrap();
    let mut copy = EnvBatch::new(2, config, RunOptions::default()).unwrap();
    let mut copy_out = OutputBuffers::for_env(&copy);
    copy.restore(&bytes, &mut copy_out.view()).unwrap();
    for _ in 0..40 {
        env.step(None, &mut out.view()).unwrap();
        copy.step(None, &mut copy_out.view()).unwrap();
        assert_eq!(out, copy_out);
    }
    env.reset_env(0, None, &mut out.view()).unwrap();
    assert_ne!(env.sim().world(0).obstacles(), first);
}

#[test]
fn a_scenario_file_takes_an_obstacles_table_and_the_keyword_overrides_it() {
    let text = "name = \"with-discs\"\n[random_annulus]\nn = 3\n\
                [obstacles]\ncount = 2\nradius = 7.0\nspeed = 0.25\nmotion = \"circle\"\n";
    let scenario = Scenario::from_toml(text, "test").unwrap();
    let random = ObstacleSpec::Random(RandomObstacles {
        count: 2,
        radius: 7.0,
        speed: 0.25,
        motion: Motion::Circle,
    });
    assert_eq!(scenario.features.obstacles, Some(random));
    assert_eq!(
        Scenario::from_toml(&scenario.to_toml(), "again").unwrap(),
        scenario
    );
    let (batch, _) = env(EnvConfig {
        scenario: scenario.clone(),
        ..Default::default()
    });
    assert_eq!(batch.sim().world(0).obstacles().len(), 2);
    let one = ObstacleSpec::List(vec![Obstacle::Line {
        radius: 1.0,
        x: 0.0,
        y: 0.0,
        vx: 0.0,
        vy: 0.0,
    }]);
    let (batch, _) = env(EnvConfig {
        scenario,
        obstacles: Some(one),
        ..Default::default()
    });
    assert_eq!(batch.sim().world(0).obstacles().len(), 1);
    let bad = text.replace("count = 2", "count = 0");
    let err = Scenario::from_toml(&bad, "test").unwrap_err().to_string();
    assert!(err.contains("`obstacles.count`"), "{err}");
}
