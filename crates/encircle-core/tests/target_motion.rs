//! The moving target through every front of the engine: scenarios, the RL layer, snapshots,
//! recorded runs, and the law's target feed-forward.

use encircle_core::env::config::{ControlSpec, EnvConfig, RunOptions};
use encircle_core::env::{EnvBatch, OutputBuffers};
use encircle_core::geometry::kinematics::{advance, PursuerState, TargetState};
use encircle_core::geometry::Relative;
use encircle_core::laws::control::ControlMode;
use encircle_core::laws::guidance::{GuidanceLaw, GuidanceParams, SlidingModeLaw, TargetRate};
use encircle_core::laws::LawKind;
use encircle_core::perturbations::target_motion::TargetMotion;
use encircle_core::scenario::Scenario;
use encircle_core::trajectory::{simulate, Trajectory};
use std::f64::consts::PI;

fn run(scenario: &Scenario, feedforward: bool, seconds: f64) -> Trajectory {
    let settings = EnvConfig {
        scenario: scenario.clone(),
        control: ControlSpec::All(ControlMode::Analytic),
        target_feedforward: feedforward,
        ..Default::default()
    }
    .resolve_settings()
    .unwrap();
    let steps = (seconds / scenario.dt).round() as usize;
    simulate(
        &settings,
        &scenario.initial_states(0),
        scenario.target,
        steps,
    )
    .unwrap()
}

/// Three pursuers far apart (no repulsion) around a target moving at 0.2 v: the target moves
/// exactly, and the feed-forward holds the circle far more closely than the paper's law, which
/// lags behind the target by several metres.
#[test]
fn feedforward_lowers_the_tracking_error_on_a_constant_velocity_target() {
    let mut text = String::from(
        "duration = 90.0\n[target_motion]\nkind = \"constant-velocity\"\nspeed = 0.2\n",
    );
    for angle in [0.0, 2.1, 4.2] {
        text += &format!("[[pursuers]]\nrange = 400.0\nangle = {angle:?}\nbearing = 0.5\n");
    }
    let s = Scenario::from_toml(&text, "three.toml").unwrap();
    let paper = run(&s, false, 90.0);
    let ff = run(&s, true, 90.0);
    for traj in [&paper, &ff] {
        for k in [0, 1, 4500, 9000] {
            let t = k as f64 * 0.01;
            assert_eq!(traj.target_states[2 * k], 8.0 * t);
            assert_eq!(traj.target_states[2 * k + 1], 0.0);
        }
        assert!(!traj.summary.collision);
    }
    let (e_paper, e_ff) = (
        paper.summary.tracking_error.unwrap(),
        ff.summary.tracking_error.unwrap(),
    );
    assert!(
        e_ff < 0.1 * e_paper && e_paper > 3.0,
        "tracking error: {e_ff} m with feed-forward, {e_paper} m without"
    );
    // The feed-forward encloses within the 2 m tolerance; the paper's law never does.
    assert!(ff.summary.time_to_enclose.is_some());
    assert!(paper.summary.time_to_enclose.is_none());
}

/// Away from saturation the feed-forward law keeps S_i' = -K sign(S_i) for a moving target,
/// as the paper's law does for a stationary one; the paper's law does not.
#[test]
fn the_feedforward_law_slides_at_rate_k_on_a_moving_target() {
    let p = GuidanceParams {
        accel_max: 1e9,
        avoidance: false,
        ..Default::default()
    };
    let law = SlidingModeLaw::new(p).unwrap();
    let (ux, uy) = (8.0, -3.0);
    let sliding = |s: &PursuerState, t: &TargetState, ff: bool| {
        let rel = [Relative::new(s, t)];
        if ff {
            law.command_feedforward(0, &rel, &[true], None, (ux, uy))
        } else {
            law.command_in_swarm(0, &rel, &[true], None)
        }
    };
    for ff in [true, false] {
        let mut s = PursuerState {
            x: 400.0,
            y: 0.0,
            heading: PI + 0.6,
        };
        let mut t = TargetState {
            vx: ux,
            vy: uy,
            ..TargetState::at(0.0, 0.0)
        };
        let dt = 1e-4;
        let first = sliding(&s, &t, ff);
        let steps = 20_000; // 2 s, S stays > 0
        for _ in 0..steps {
            let c = sliding(&s, &t, ff);
            s = advance(s, p.speed, c.accel, dt);
            t.x += ux * dt;
            t.y += uy * dt;
        }
        // The rate of the true S = e' + lambda e, which the feed-forward law computes.
        let true_s = |s: &PursuerState, t: &TargetState| {
            let rel = Relative::new(s, t);
            let u = TargetRate::new(&rel, ux, uy);
            -p.speed * rel.bearing.cos() + u.radial + p.lam * (rel.range - p.radius)
        };
        let start = PursuerState {
            x: 400.0,
            y: 0.0,
            heading: PI + 0.6,
        };
        let start_t = TargetState {
            vx: ux,
            vy: uy,
            ..TargetState::at(0.0, 0.0)
        };
        assert!(first.sliding > 5.0);
        let rate = (true_s(&s, &t) - true_s(&start, &start_t)) / (steps as f64 * dt);
        if ff {
            assert!((first.sliding - true_s(&start, &start_t)).abs() < 1e-12);
            assert!((rate + p.k).abs() < 0.01, "dS/dt = {rate}");
        } else {
            assert!((rate + p.k).abs() > 0.5, "dS/dt = {rate}");
        }
    }
}

fn outputs_after(env: &mut EnvBatch, out: &mut OutputBuffers, decisions: usize) {
    for _ in 0..decisions {
        env.step(None, &mut out.view()).unwrap();
    }
}

#[test]
fn every_keyword_acts_in_the_rl_layer() {
    let base = EnvConfig::default();
    let motion = TargetMotion::ConstantVelocity {
        speed: 0.25,
        heading: PI / 2.0,
    };
    let moving = EnvConfig {
        target_motion: Some(motion.clone()),
        ..base.clone()
    };
    let mut env = EnvBatch::new(2, moving.clone(), RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(1), &mut out.view()).unwrap();
    outputs_after(&mut env, &mut out, 4);
    // One second at 10 m/s north.
    let t = env.sim().world(0).target();
    assert!(t.x.abs() < 1e-12 && t.y == 10.0 && t.vx == 10.0 * (PI / 2.0).cos());
    assert_eq!(t.vy, 10.0);
    assert_eq!(env.obs_dim(), 28);

    // observe_target_velocity: two entries more, the target's velocity in the own frame / v.
    let observing = EnvConfig {
        observe_target_velocity: true,
        ..moving.clone()
    };
    let mut env = EnvBatch::new(1, observing, RunOptions::default()).unwrap();
    let mut seen = OutputBuffers::for_env(&env);
    env.reset(Some(1), &mut seen.view()).unwrap();
    assert_eq!(env.obs_dim(), 30);
    let w = env.sim().world(0);
    for i in 0..env.num_pursuers() {
        let h = w.heading()[i];
        let row = &seen.obs[30 * i..30 * (i + 1)];
        // u = 0.25 v north: ahead 0.25 sin h, to the left 0.25 cos h.
        assert!((f64::from(row[28]) - 0.25 * h.sin()).abs() < 1e-6);
        assert!((f64::from(row[29]) - 0.25 * h.cos()).abs() < 1e-6);
    }
    // The first 28 entries are those of the env without the option.
    let mut plain_env = EnvBatch::new(1, moving.clone(), RunOptions::default()).unwrap();
    let mut plain = OutputBuffers::for_env(&plain_env);
    plain_env.reset(Some(1), &mut plain.view()).unwrap();
    for i in 0..6 {
        assert_eq!(
            &seen.obs[30 * i..30 * i + 28],
            &plain.obs[28 * i..28 * (i + 1)]
        );
    }

    // target_feedforward: the law's command changes on a moving target.
    let ff = EnvConfig {
        target_feedforward: true,
        ..moving
    };
    let mut ff_env = EnvBatch::new(1, ff, RunOptions::default()).unwrap();
    let mut ff_out = OutputBuffers::for_env(&ff_env);
    ff_env.reset(Some(1), &mut ff_out.view()).unwrap();
    assert_ne!(ff_out.law_accel, plain.law_accel);
}

#[test]
fn conflicting_or_bad_settings_are_refused_by_name() {
    let err = EnvConfig {
        target_feedforward: true,
        law: LawKind::CircularFormation,
        ..Default::default()
    }
    .resolve()
    .unwrap_err()
    .to_string();
    assert!(err.contains("`target_feedforward`"), "{err}");
    let err = EnvConfig {
        target_motion: Some(TargetMotion::Evasive {
            speed: 1.5,
            turn_rate: 0.5,
        }),
        ..Default::default()
    }
    .resolve()
    .unwrap_err()
    .to_string();
    assert!(err.contains("`target_motion.speed` = 1.5"), "{err}");
    // A target velocity of its own and a motion: refused in a file and through the keyword.
    let text = "[target]\nx = 0.0\ny = 0.0\nvx = 3.0\n[target_motion]\nkind = \"evasive\"\n\
                speed = 0.2\nturn_rate = 0.5\n[random_annulus]\n";
    let err = Scenario::from_toml(text, "both.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`target_motion`") && err.contains("vx = 3"),
        "{err}"
    );
    let moving_own = Scenario::from_toml(
        "[target]\nx = 0.0\ny = 0.0\nvx = 3.0\n[random_annulus]\n",
        "own.toml",
    )
    .unwrap();
    let err = EnvConfig {
        scenario: moving_own,
        target_motion: Some(TargetMotion::ConstantVelocity {
            speed: 0.1,
            heading: 0.0,
        }),
        ..Default::default()
    }
    .resolve()
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("`target_motion`") && err.contains("either"),
        "{err}"
    );
}

#[test]
fn scenario_files_and_configs_round_trip_the_motion() {
    let text = "[target_motion]\nkind = \"waypoints\"\nspeed = 0.2\npoints = [[100.0, 0.0], \
                [100.0, 100.0]]\ncyclic = false\n[random_annulus]\n";
    let s = Scenario::from_toml(text, "path.toml").unwrap();
    assert_eq!(Scenario::from_toml(&s.to_toml(), "again").unwrap(), s);
    for name in ["moving-target", "evasive-target"] {
        let config = EnvConfig {
            scenario: Scenario::builtin(name).unwrap(),
            ..Default::default()
        };
        let back = EnvConfig::from_toml(&config.to_toml().unwrap()).unwrap();
        assert_eq!(back, config);
        assert!(config
            .resolve()
            .unwrap()
            .0
            .scenario
            .features
            .target_motion
            .is_some());
    }
    let config = EnvConfig {
        target_motion: s.features.target_motion.clone(),
        target_feedforward: true,
        observe_target_velocity: true,
        ..Default::default()
    };
    assert_eq!(
        EnvConfig::from_toml(&config.to_toml().unwrap()).unwrap(),
        config
    );
}

/// A batch restored mid-episode steps to the same bits, the evasive target's heading included.
#[test]
fn snapshots_keep_the_target_motion() {
    let config = EnvConfig {
        scenario: Scenario::builtin("evasive-target").unwrap(),
        target_feedforward: true,
        observe_target_velocity: true,
        ..Default::default()
    };
    let mut env = EnvBatch::new(2, config.clone(), RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(4), &mut out.view()).unwrap();
    outputs_after(&mut env, &mut out, 20);
    let bytes = env.snapshot(&out.view()).unwrap();
    outputs_after(&mut env, &mut out, 20);
    let expected = (out.clone(), env.sim().world(1).target());
    let mut copy = EnvBatch::new(2, config, RunOptions::default()).unwrap();
    let mut copy_out = OutputBuffers::for_env(&copy);
    copy.restore(&bytes, &mut copy_out.view()).unwrap();
    outputs_after(&mut copy, &mut copy_out, 20);
    assert_eq!((copy_out, copy.sim().world(1).target()), expected);
}

/// The evasive preset's target runs from the pursuers at 0.3 v, turning at most 0.5 rad/s.
#[test]
fn the_evasive_preset_flees_within_its_bounds() {
    let s = Scenario::builtin("evasive-target").unwrap();
    let traj = run(&s, false, 30.0);
    let xy = &traj.target_states;
    let mut last_heading = None;
    for k in 1..=traj.steps {
        let (dx, dy) = (xy[2 * k] - xy[2 * k - 2], xy[2 * k + 1] - xy[2 * k - 1]);
        assert!(dx.hypot(dy) <= 12.0 * 0.01 * (1.0 + 1e-12));
        let heading = dy.atan2(dx);
        if let Some(h) = last_heading {
            let turn = encircle_core::geometry::kinematics::wrap_angle(heading - h).abs();
            assert!(turn <= 0.5 * 0.01 * (1.0 + 1e-6), "step {k}: {turn}");
        }
        last_heading = Some(heading);
    }
}
