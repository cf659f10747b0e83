//! Sensing perturbations and actuator lag through the RL environment: each keyword acts,
//! leaves the episode's start alone, is bit-identical for a seed whatever the threads or batch
//! size, survives a snapshot, and the lag turns a pursuer by the hand-derived heading.

use encircle_core::env::config::{ControlSpec, EnvConfig, RunOptions};
use encircle_core::env::{EnvBatch, OutputBuffers};
use encircle_core::geometry::kinematics::wrap_angle;
use encircle_core::laws::control::ControlMode;

/// A keyword's name and how to set it.
type Change = fn(&mut EnvConfig);

fn config(change: impl FnOnce(&mut EnvConfig)) -> EnvConfig {
    let mut c = EnvConfig {
        n_pursuers: Some(6),
        ..EnvConfig::default()
    };
    change(&mut c);
    c
}

fn every_perturbation(c: &mut EnvConfig) {
    c.sensing_range_std = 1.0;
    c.sensing_bearing_std = 0.02;
    c.sensing_dropout = 0.1;
    c.sensing_delay = 4;
    c.actuator_tau = 0.2;
}

/// A batch of `envs` environments reset with `seed`.
fn started(config: EnvConfig, envs: usize, threads: usize, seed: u64) -> (EnvBatch, OutputBuffers) {
    let options = RunOptions {
        threads,
        ..RunOptions::default()
    };
    let mut env = EnvBatch::new(envs, config, options).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(seed), &mut out.view()).unwrap();
    (env, out)
}

/// Positions, headings and applied accelerations of environment `e`, as bits.
fn state_bits(env: &EnvBatch, e: usize) -> Vec<u64> {
    let w = env.sim().world(e);
    w.x()
        .iter()
        .chain(w.y())
        .chain(w.heading())
        .chain(w.accel())
        .map(|v| v.to_bits())
        .collect()
}

fn steps(env: &mut EnvBatch, out: &mut OutputBuffers, decisions: usize) {
    for _ in 0..decisions {
        env.step(None, &mut out.view()).unwrap();
    }
}

#[test]
fn each_keyword_acts_and_leaves_the_start_alone() {
    // 30 s of 12 pursuers from seed 2, which come within each other's sensing range: a lost
    // neighbour measurement needs that to matter (a lost measurement of the stationary
    // target keeps its true position).
    let swarm = |change: fn(&mut EnvConfig)| {
        config(|c| {
            c.n_pursuers = Some(12);
            change(c);
        })
    };
    let (mut base, mut base_out) = started(swarm(|_| {}), 1, 1, 2);
    let start = state_bits(&base, 0);
    steps(&mut base, &mut base_out, 120);
    let repulsion: u64 = base
        .sim()
        .world(0)
        .metrics()
        .iter()
        .map(|m| m.repulsion_steps)
        .sum();
    assert!(repulsion > 0, "the episode must have neighbours in range");
    let changes: [(&str, Change); 5] = [
        ("sensing_range_std", |c| c.sensing_range_std = 1.0),
        ("sensing_bearing_std", |c| c.sensing_bearing_std = 0.01),
        ("sensing_dropout", |c| c.sensing_dropout = 0.2),
        ("sensing_delay", |c| c.sensing_delay = 5),
        ("actuator_tau", |c| c.actuator_tau = 0.2),
    ];
    for (name, change) in changes {
        let (mut env, mut out) = started(swarm(change), 1, 1, 2);
        assert_eq!(state_bits(&env, 0), start, "{name} moved the start");
        steps(&mut env, &mut out, 120);
        assert_ne!(
            state_bits(&env, 0),
            state_bits(&base, 0),
            "{name} did nothing"
        );
        if name != "actuator_tau" {
            // Sensing reaches the observation (the law's command in it, the geometry).
            assert_ne!(out.obs, base_out.obs, "{name} is not observed");
        }
    }
}

#[test]
fn same_bits_whatever_the_threads_or_the_batch_size() {
    let c = config(every_perturbation);
    let (mut small, mut small_out) = started(c.clone(), 3, 1, 11);
    // 400 x 6 pursuers x 25 physics steps per decision: the call runs on several threads.
    let (mut big, mut big_out) = started(c, 400, 2, 11);
    assert!(big.sim().parallel(big.episode().substeps));
    steps(&mut small, &mut small_out, 12);
    steps(&mut big, &mut big_out, 12);
    let d = small.obs_dim() * 6;
    for e in 0..3 {
        assert_eq!(
            state_bits(&small, e),
            state_bits(&big, e),
            "environment {e}"
        );
        assert_eq!(
            small_out.obs[e * d..(e + 1) * d],
            big_out.obs[e * d..(e + 1) * d]
        );
    }
}

#[test]
fn snapshots_keep_the_sensing_and_lag_state() {
    let (mut env, mut out) = started(config(every_perturbation), 2, 1, 3);
    steps(&mut env, &mut out, 10);
    let bytes = env.snapshot(&out.view()).unwrap();
    steps(&mut env, &mut out, 10);
    let (mut copy, mut copy_out) = started(config(every_perturbation), 2, 1, 999);
    copy.restore(&bytes, &mut copy_out.view()).unwrap();
    steps(&mut copy, &mut copy_out, 10);
    for e in 0..2 {
        assert_eq!(state_bits(&copy, e), state_bits(&env, e));
        assert_eq!(
            copy.sim().world(e).lagged_accel(),
            env.sim().world(e).lagged_accel()
        );
    }
    assert_eq!(copy_out.obs, out.obs);
    // A batch without the perturbations does not take the snapshot.
    let (mut plain, mut plain_out) = started(config(|_| {}), 2, 1, 3);
    assert!(plain.restore(&bytes, &mut plain_out.view()).is_err());
}

/// One pursuer under direct control with action 1 commands a = a_max = 50 m/s^2 throughout.
/// From a(0) = 0 the lag gives a(t) = 50 (1 - exp(-t / tau)) and the heading
/// chi(t) = chi(0) + (50 t - 50 tau (1 - exp(-t / tau))) / v, exactly at every step's end; the
/// applied acceleration of the last step is its mean, (chi(t) - chi(t - dt)) v / dt.
#[test]
fn the_lag_turns_the_pursuer_by_the_analytic_heading() {
    let tau = 0.3;
    let c = EnvConfig {
        n_pursuers: Some(1),
        control: ControlSpec::All(ControlMode::Direct),
        actuator_tau: tau,
        ..EnvConfig::default()
    };
    let (mut env, mut out) = started(c, 1, 1, 0);
    let p = *env.settings().params();
    let dt = env.settings().dt();
    let substeps = env.episode().substeps;
    let chi0 = env.sim().world(0).heading()[0];
    let turned = |t: f64| (50.0 * t - 50.0 * tau * (1.0 - (-t / tau).exp())) / p.speed;
    for k in 1..=8 {
        env.step(Some(&[1.0]), &mut out.view()).unwrap();
        let t = (k * substeps) as f64 * dt;
        let heading = env.sim().world(0).heading()[0];
        assert!(
            wrap_angle(heading - chi0 - turned(t)).abs() < 1e-9,
            "t = {t}"
        );
        let lagged = env.sim().world(0).lagged_accel()[0];
        assert!((lagged - 50.0 * (1.0 - (-t / tau).exp())).abs() < 1e-9);
        let mean = (turned(t) - turned(t - dt)) * p.speed / dt;
        assert!(
            (out.accel[0] - mean).abs() < 1e-6,
            "{} vs {mean}",
            out.accel[0]
        );
    }
}

#[test]
fn bad_values_name_the_keyword() {
    let cases: [(&str, Change); 5] = [
        ("sensing_range_std", |c| c.sensing_range_std = -0.1),
        ("sensing_bearing_std", |c| c.sensing_bearing_std = f64::NAN),
        ("sensing_dropout", |c| c.sensing_dropout = 1.01),
        ("sensing_delay", |c| c.sensing_delay = usize::MAX),
        ("actuator_tau", |c| c.actuator_tau = f64::INFINITY),
    ];
    for (name, change) in cases {
        let err = config(change).resolve().unwrap_err().to_string();
        assert!(err.contains(name), "{err}");
    }
}
