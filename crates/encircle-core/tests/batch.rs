//! Integration tests of the batched engine: determinism, invariants, and the paper scenarios.

use encircle_core::env::config::{ControlSpec, EnvConfig};
use encircle_core::geometry::kinematics::PursuerState;
use encircle_core::geometry::neighbours::SearchMethod;
use encircle_core::laws::control::{ControlMode, ResidualBase};
use encircle_core::laws::guidance::GuidanceParams;
use encircle_core::scenario::Scenario;
use encircle_core::trajectory::simulate;
use encircle_core::world::settings::Settings;
use encircle_core::world::BatchSim;
use proptest::prelude::*;
use std::f64::consts::PI;

/// `n` pursuers under the analytic law with `params`, the rest the defaults.
fn analytic(n: usize, params: GuidanceParams) -> Settings {
    EnvConfig::analytic(n, params).resolve_settings().unwrap()
}

fn random_batch(
    num_envs: usize,
    n: usize,
    threads: usize,
    search: SearchMethod,
    seed: u64,
) -> BatchSim {
    let scenario = Scenario::builtin("random-annulus")
        .unwrap()
        .with_num_pursuers(n)
        .unwrap();
    let settings = Settings {
        search,
        ..analytic(n, GuidanceParams::default())
    };
    let mut sim = BatchSim::new(num_envs, settings, threads).unwrap();
    for e in 0..num_envs {
        sim.seed_env(e, seed, e as u64).unwrap();
        sim.reset_env_from(e, &scenario).unwrap();
    }
    sim
}

fn bits(sim: &BatchSim, e: usize) -> Vec<u64> {
    let w = sim.world(e);
    w.x()
        .iter()
        .chain(w.y())
        .chain(w.heading())
        .chain(w.accel())
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn bit_identical_across_thread_counts_and_batch_sizes() {
    let mut one = random_batch(16, 6, 1, SearchMethod::Auto, 99);
    let mut two = random_batch(16, 6, 2, SearchMethod::Auto, 99);
    let mut big = random_batch(64, 6, 0, SearchMethod::Auto, 99);
    // Calls large enough to run on several threads (and one step at a time on one).
    assert!(two.parallel(600) && big.parallel(600) && !one.parallel(600));
    for _ in 0..600 {
        one.step(None, 1).unwrap();
    }
    two.step(None, 600).unwrap();
    big.step(None, 600).unwrap();
    for e in 0..16 {
        assert_eq!(bits(&one, e), bits(&two, e), "env {e}: 1 vs 2 threads");
        assert_eq!(bits(&one, e), bits(&big, e), "env {e}: batch 16 vs 64");
    }
    // Substeps are the same physics as repeated single steps.
    let mut sub = random_batch(16, 6, 1, SearchMethod::Auto, 99);
    for _ in 0..120 {
        sub.step(None, 5).unwrap();
    }
    assert_eq!(bits(&one, 3), bits(&sub, 3));
}

#[test]
fn grid_and_brute_force_give_the_same_run() {
    let mut brute = random_batch(2, 40, 1, SearchMethod::BruteForce, 5);
    let mut grid = random_batch(2, 40, 1, SearchMethod::Grid, 5);
    for _ in 0..2000 {
        brute.step(None, 1).unwrap();
        grid.step(None, 1).unwrap();
        assert_eq!(brute.world(1).nearest(), grid.world(1).nearest());
    }
    assert_eq!(bits(&brute, 0), bits(&grid, 0));
    assert_eq!(brute.summary(1), grid.summary(1));
}

#[test]
fn actions_are_validated() {
    let n = 3;
    let config = EnvConfig {
        control: ControlSpec::All(ControlMode::Residual),
        ..EnvConfig::analytic(n, GuidanceParams::default())
    };
    let mut sim = BatchSim::new(2, config.resolve_settings().unwrap(), 0).unwrap();
    let msg = sim.step(Some(&[0.0; 5]), 1).unwrap_err().to_string();
    assert!(msg.contains("`actions`") && msg.contains("(2, 3)"), "{msg}");
    let mut bad = [0.0; 6];
    bad[4] = f64::NAN;
    assert!(sim
        .step(Some(&bad), 1)
        .unwrap_err()
        .to_string()
        .contains("index 4"));
    bad[4] = 1.5;
    assert!(sim
        .step(Some(&bad), 1)
        .unwrap_err()
        .to_string()
        .contains("[-1, 1]"));
    assert!(sim
        .step(None, 1)
        .unwrap_err()
        .to_string()
        .contains("not analytic"));
    assert!(BatchSim::new(0, analytic(1, GuidanceParams::default()), 0).is_err());
}

#[test]
fn residual_and_direct_modes_apply_the_action() {
    let modes = vec![
        ControlMode::Analytic,
        ControlMode::Residual,
        ControlMode::Direct,
    ];
    let p = GuidanceParams::default();
    let config = EnvConfig {
        control: ControlSpec::Each(modes),
        residual_scale: 4.0,
        residual_base: ResidualBase::Saturated,
        ..EnvConfig::analytic(3, p)
    };
    let mut sim = BatchSim::new(1, config.resolve_settings().unwrap(), 0).unwrap();
    let far = |k: f64| PursuerState {
        x: 300.0 * k.cos(),
        y: 300.0 * k.sin(),
        heading: k + PI + 0.5,
    };
    sim.reset_env(0, &[far(0.0), far(2.0), far(4.0)], Default::default())
        .unwrap();
    sim.step(Some(&[0.9, 0.5, -0.25]), 1).unwrap();
    let w = sim.world(0);
    assert_eq!(w.accel()[0], w.law_accel()[0]);
    assert_eq!(
        w.accel()[1],
        (w.law_accel()[1] + 2.0).clamp(-p.accel_max, p.accel_max)
    );
    assert_eq!(w.accel()[2], -0.25 * p.accel_max);
}

/// The default control mode is residual because a zero residual is the paper's law: a rollout
/// of zeros must reproduce the analytic run bit for bit, over either residual base.
#[test]
fn zero_residual_is_the_analytic_law_bit_for_bit() {
    let (envs, n, steps) = (8, 6, 3000);
    let mut analytic = random_batch(envs, n, 1, SearchMethod::Auto, 5);
    analytic.step(None, steps).unwrap();
    for base in [ResidualBase::Saturated, ResidualBase::Demand] {
        let scenario = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(n)
            .unwrap();
        let config = EnvConfig {
            control: ControlSpec::All(ControlMode::Residual),
            residual_scale: 10.0,
            residual_base: base,
            ..EnvConfig::analytic(n, GuidanceParams::default())
        };
        let mut residual = BatchSim::new(envs, config.resolve_settings().unwrap(), 1).unwrap();
        for e in 0..envs {
            residual.seed_env(e, 5, e as u64).unwrap();
            residual.reset_env_from(e, &scenario).unwrap();
        }
        residual.step(Some(&vec![0.0; envs * n]), steps).unwrap();
        for e in 0..envs {
            assert_eq!(bits(&analytic, e), bits(&residual, e), "{base:?}, env {e}");
        }
    }
}

#[test]
fn deactivated_pursuers_stop_and_vanish_from_neighbourhoods() {
    let mut sim = random_batch(1, 6, 1, SearchMethod::Auto, 1);
    sim.deactivate(0, 2).unwrap();
    let before = sim.world(0).state(2);
    sim.step(None, 10).unwrap();
    assert_eq!(sim.world(0).state(2), before);
    assert!(sim.world(0).nearest().iter().all(|c| *c != Some(2)));
}

/// Issue 13: a pair that starts inside the collision radius collides at t = 0, even in the
/// shortest run (one step; a run of no steps is refused).
#[test]
fn a_collision_at_the_start_is_counted_in_a_one_step_run() {
    let start = [
        PursuerState {
            x: 300.0,
            y: 0.0,
            heading: PI / 2.0,
        },
        PursuerState {
            x: 301.0,
            y: 0.0,
            heading: -PI / 2.0,
        },
    ];
    let p = GuidanceParams::default();
    let settings = analytic(2, p);
    let traj = simulate(&settings, &start, Default::default(), 1).unwrap();
    assert!(traj.summary.collision);
    assert_eq!(traj.summary.first_collision_time, Some(0.0));
    assert!(simulate(&settings, &start, Default::default(), 0).is_err());
}

/// Issue 13: a pursuer far beyond any sensible range still gets finite observations, its range
/// error clamped to +-OBS_RANGE_LIMIT radii.
#[test]
fn a_far_pursuer_has_finite_observations() {
    use encircle_core::env::config::{EnvConfig, RunOptions};
    use encircle_core::env::{EnvBatch, OutputBuffers, OBS_RANGE_LIMIT};
    let text = "[[pursuers]]\nrange = 1e12\nangle = 0.0\nbearing = 0.0\n\
                [[pursuers]]\nrange = 300.0\nangle = 1.0\nbearing = 0.0\n";
    let config = EnvConfig {
        scenario: Scenario::from_toml(text, "far").unwrap(),
        ..EnvConfig::default()
    };
    let mut env = EnvBatch::new(1, config, RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(0), &mut out.view()).unwrap();
    env.step(None, &mut out.view()).unwrap();
    assert!(out.obs.iter().all(|v| v.is_finite()));
    assert_eq!(f64::from(out.obs[0]), OBS_RANGE_LIMIT);
}

/// The paper's figures and the ten-pursuer swarm: no collision at the default 5 m radius, and
/// the law encloses. (`swarm-20` collides: see `docs/reproduction.md`.)
#[test]
fn paper_scenarios_enclose_without_collision() {
    for name in ["paper-six", "paper-join", "swarm-10"] {
        let s = Scenario::builtin(name).unwrap();
        let steps = (s.duration / s.dt).round() as usize;
        let settings = EnvConfig {
            scenario: s.clone(),
            control: ControlSpec::All(ControlMode::Analytic),
            ..EnvConfig::default()
        }
        .resolve_settings()
        .unwrap();
        let traj = simulate(&settings, &s.initial_states(0), s.target, steps).unwrap();
        let m = &traj.summary;
        assert!(!m.collision, "{name}: min distance {}", m.min_distance);
        assert!(traj.accel.iter().all(|a| a.abs() <= s.params.accel_max));
        let last = &traj.range_error[steps * traj.n..];
        assert!(
            last.iter().all(|e| e.abs() < 10.0),
            "{name}: final e = {last:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Whatever the start and gains, states stay finite, the speed is the constant v, headings
    /// stay wrapped and the acceleration bound holds.
    #[test]
    fn invariants_hold(seed in 0u64..1000, n in 1usize..12, k in 1.0f64..300.0, accel_max in 5.0f64..200.0, phi in 0.0f64..5.0) {
        let params = GuidanceParams { k, accel_max, boundary_layer: phi, ..GuidanceParams::default() };
        let scenario = Scenario::builtin("random-annulus").unwrap().with_num_pursuers(n).unwrap();
        let mut sim = BatchSim::new(1, analytic(n, params), 0).unwrap();
        sim.seed_env(0, seed, 0).unwrap();
        sim.reset_env_from(0, &scenario).unwrap();
        for _ in 0..200 {
            let before: Vec<PursuerState> = (0..n).map(|i| sim.world(0).state(i)).collect();
            sim.step(None, 1).unwrap();
            let w = sim.world(0);
            for (i, prev) in before.iter().enumerate() {
                let s = w.state(i);
                prop_assert!(s.x.is_finite() && s.y.is_finite());
                prop_assert!((-PI..PI).contains(&s.heading));
                prop_assert!(w.accel()[i].abs() <= accel_max);
                // The chord is at most the arc length v dt, and equal to it on a straight line.
                let moved = ((s.x - prev.x).powi(2) + (s.y - prev.y).powi(2)).sqrt();
                prop_assert!(moved <= params.speed * 0.01 + 1e-9 && moved > 0.99 * params.speed * 0.01);
            }
        }
    }
}
