//! Pursuers joining and leaving mid-episode: the schedule adds and removes exactly the named
//! pursuers at the named physics steps, joiners stay out of the metrics until they join,
//! episodes end only when nobody is alive and no join is pending, and snapshots taken
//! mid-schedule restore to the same bits.

use encircle_core::env::config::{ControlSpec, EnvConfig, RunOptions};
use encircle_core::env::episode::CollisionPolicy;
use encircle_core::env::{EnvBatch, OutputBuffers};
use encircle_core::laws::control::ControlMode;
use encircle_core::perturbations::schedule::{Event, Leave};
use encircle_core::scenario::Scenario;

fn at(time: f64) -> Event {
    Event {
        time,
        join: None,
        leave: None,
        range: None,
        angle: None,
        bearing: None,
    }
}

/// The four pursuers of `join-leave` on the circle, analytic, dt = 0.01 s, decisions of
/// 0.25 s (25 physics steps), with `schedule`.
fn config(schedule: Vec<Event>) -> EnvConfig {
    EnvConfig {
        scenario: Scenario::builtin("join-leave").unwrap(),
        control: ControlSpec::All(ControlMode::Analytic),
        on_collision: CollisionPolicy::Penalize,
        max_time: 5.0,
        schedule: Some(schedule),
        ..EnvConfig::default()
    }
}

/// Joins at 1.0 s (physics step 100: the end of decision 4) two pursuers, given P4's entry,
/// P5's drawn; removes P1 at 1.3 s (step 130, inside decision 6 = steps 125..150).
fn two_join_one_leaves() -> Vec<Event> {
    vec![
        Event {
            join: Some(1),
            range: Some(400.0),
            angle: Some(0.5),
            bearing: Some(0.7),
            ..at(1.0)
        },
        Event {
            join: Some(1),
            ..at(1.0)
        },
        Event {
            leave: Some(Leave::Indices(vec![1])),
            ..at(1.3)
        },
    ]
}

#[test]
fn the_schedule_acts_at_the_named_physics_steps_on_the_named_pursuers() {
    let mut env = EnvBatch::new(1, config(two_join_one_leaves()), RunOptions::default()).unwrap();
    assert_eq!(env.num_pursuers(), 6);
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(3), &mut out.view()).unwrap();
    let present = [true, true, true, true, false, false];
    assert_eq!(env.sim().world(0).active(), present);
    assert_eq!(out.alive, present);
    for decision in 1..=3 {
        env.step(None, &mut out.view()).unwrap();
        assert_eq!(out.alive, present, "decision {decision}");
        assert_eq!(env.summary(0).unwrap().pursuers, 4);
        // Not in the metrics: no step recorded, no separation seen.
        let m = &env.sim().world(0).metrics()[4];
        assert_eq!((m.steps, m.min_distance), (0, f64::INFINITY));
    }
    // Decision 4 ends at physics step 100, when the joiners come in.
    env.step(None, &mut out.view()).unwrap();
    let w = env.sim().world(0);
    assert_eq!(w.steps(), 100);
    assert_eq!(out.alive, [true; 6]);
    assert_eq!(out.terminated, [false; 6]);
    assert_eq!((out.rewards[4], out.rewards[5]), (0.0, 0.0));
    assert_eq!(env.summary(0).unwrap().pursuers, 6);
    // The given entry exactly: polar (400 m, 0.5 rad) about the target at the origin.
    let s = w.state(4);
    assert_eq!((s.x, s.y), (400.0 * 0.5f64.cos(), 400.0 * 0.5f64.sin()));
    // The drawn one outside the circle, in [3 r_d, 5 r_d].
    let r = w.state(5).x.hypot(w.state(5).y);
    assert!((300.0..=500.0).contains(&r), "{r}");
    // Both are observed: the first entry is e_i / r_d = 3 for P4.
    let d = env.obs_dim();
    assert!((out.obs[4 * d] - 3.0).abs() < 1e-6, "{}", out.obs[4 * d]);
    env.step(None, &mut out.view()).unwrap();
    assert!(out.alive[1]);
    // Decision 6 holds physics step 130: P1 leaves, terminated, and only P1.
    env.step(None, &mut out.view()).unwrap();
    let mut expected = [true; 6];
    expected[1] = false;
    assert_eq!(out.alive, expected);
    assert_eq!(out.terminated, [false, true, false, false, false, false]);
    assert!(!out.collided[1]);
    let w = env.sim().world(0);
    assert_eq!(w.active(), expected);
    assert_eq!(
        w.schedule().left(),
        [false, true, false, false, false, false]
    );
}

#[test]
fn events_act_at_physics_step_resolution_inside_a_decision() {
    // One decision of the whole 1.25 s (125 steps): the leave at 0.555 s rounds up to the
    // boundary of step 56, so P2 moves for 56 steps and then stops.
    let cfg = EnvConfig {
        decision_dt: 1.25,
        ..config(vec![Event {
            leave: Some(Leave::Indices(vec![2])),
            ..at(0.555)
        }])
    };
    let mut env = EnvBatch::new(1, cfg.clone(), RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(0), &mut out.view()).unwrap();
    env.step(None, &mut out.view()).unwrap();
    let stopped = env.sim().world(0).state(2);
    // The same pursuer without the event, stepped by decisions of 0.01 s for 56 steps.
    let mut free = EnvBatch::new(
        1,
        EnvConfig {
            decision_dt: 0.01,
            schedule: Some(Vec::new()),
            ..cfg
        },
        RunOptions::default(),
    )
    .unwrap();
    let mut free_out = OutputBuffers::for_env(&free);
    free.reset(Some(0), &mut free_out.view()).unwrap();
    for _ in 0..56 {
        free.step(None, &mut free_out.view()).unwrap();
    }
    let moved = free.sim().world(0).state(2);
    assert_eq!((stopped.x, stopped.y), (moved.x, moved.y));
    free.step(None, &mut free_out.view()).unwrap();
    assert_ne!(free.sim().world(0).state(2).x, stopped.x);
}

#[test]
fn an_episode_waits_for_a_pending_join_and_then_ends() {
    // Everybody leaves at 0.5 s; one joins at 1.0 s; the episode truncates at 1.5 s.
    let cfg = EnvConfig {
        max_time: 1.5,
        ..config(vec![
            Event {
                leave: Some(Leave::Count(4)),
                ..at(0.5)
            },
            Event {
                join: Some(1),
                ..at(1.0)
            },
        ])
    };
    let mut env = EnvBatch::new(1, cfg, RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(1), &mut out.view()).unwrap();
    env.step(None, &mut out.view()).unwrap();
    env.step(None, &mut out.view()).unwrap();
    assert_eq!(out.terminated, [true, true, true, true, false]);
    assert_eq!(
        env.sim().world(0).schedule().left(),
        [true; 4]
            .iter()
            .chain(&[false])
            .copied()
            .collect::<Vec<_>>()
    );
    // Nobody alive, a join pending: no reset.
    assert_eq!(
        (out.alive.iter().any(|&a| a), out.reset_done[0]),
        (false, false)
    );
    env.step(None, &mut out.view()).unwrap();
    env.step(None, &mut out.view()).unwrap();
    assert!(!out.reset_done[0]);
    assert_eq!(out.alive, [false, false, false, false, true]);
    for _ in 0..2 {
        env.step(None, &mut out.view()).unwrap();
    }
    // Decision 6 truncates the joiner; the episode restarts with the scenario's four.
    assert!(out.truncated[4] && out.reset_done[0]);
    assert_eq!(out.alive, [true, true, true, true, false]);
}

#[test]
fn reenclose_times_measure_each_event() {
    // The four start on the circle: removing one leaves every other enclosed (0 s); a joiner
    // from 400 m needs its approach.
    let cfg = EnvConfig {
        max_time: 60.0,
        ..config(vec![
            Event {
                leave: Some(Leave::Indices(vec![0])),
                ..at(1.0)
            },
            Event {
                join: Some(1),
                range: Some(400.0),
                angle: Some(0.5),
                bearing: Some(0.7),
                ..at(2.0)
            },
        ])
    };
    let mut env = EnvBatch::new(1, cfg, RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&env);
    env.reset(Some(0), &mut out.view()).unwrap();
    for _ in 0..8 {
        env.step(None, &mut out.view()).unwrap();
    }
    assert_eq!(env.summary(0).unwrap().reenclose_times, [Some(0.0), None]);
    // 59 s of the 60 s episode (the 240th decision would truncate and restart it).
    for _ in 8..236 {
        env.step(None, &mut out.view()).unwrap();
    }
    let times = env.summary(0).unwrap().reenclose_times;
    let rejoin = times[1].unwrap();
    // 300 m to close at 40 m/s at the least.
    assert!(rejoin > 300.0 / 40.0 && rejoin < 57.0, "{times:?}");
    assert_eq!(times[0], Some(0.0));
}

#[test]
fn a_snapshot_mid_schedule_restores_to_the_same_bits() {
    let cfg = EnvConfig {
        control: ControlSpec::All(ControlMode::Residual),
        ..config(vec![
            Event {
                join: Some(2),
                ..at(1.0)
            },
            Event {
                leave: Some(Leave::Count(2)),
                ..at(2.0)
            },
        ])
    };
    let mut a = EnvBatch::new(2, cfg, RunOptions::default()).unwrap();
    let mut out = OutputBuffers::for_env(&a);
    a.reset(Some(5), &mut out.view()).unwrap();
    let actions: Vec<f64> = (0..12).map(|k| (k as f64 * 0.37).sin()).collect();
    for _ in 0..2 {
        a.step(Some(&actions), &mut out.view()).unwrap();
    }
    // Before the join: the joiners' draws and the drawn leavers are still to come.
    let bytes = a.snapshot(&out.view()).unwrap();
    let setup = EnvBatch::snapshot_setup(&bytes).unwrap();
    let mut b = EnvBatch::new(setup.num_envs, setup.config, setup.options).unwrap();
    let mut out_b = OutputBuffers::for_env(&b);
    b.restore(&bytes, &mut out_b.view()).unwrap();
    for _ in 0..30 {
        a.step(Some(&actions), &mut out.view()).unwrap();
        b.step(Some(&actions), &mut out_b.view()).unwrap();
        let bits = |o: &OutputBuffers| o.obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&out), bits(&out_b));
        assert_eq!(out, out_b);
    }
    for e in 0..2 {
        assert_eq!(a.summary(e).unwrap(), b.summary(e).unwrap());
        assert_eq!(a.sim().world(e).schedule(), b.sim().world(e).schedule());
    }
    // Two pursuers left each world, drawn from its own stream.
    for e in 0..2 {
        let left = a
            .sim()
            .world(e)
            .schedule()
            .left()
            .iter()
            .filter(|&&l| l)
            .count();
        assert_eq!(left, 2);
    }
}

#[test]
fn the_scenario_table_and_the_keyword_are_one_schedule() {
    let text = r#"
        name = "two"
        [[pursuers]]
        range = 100.0
        angle = 0.0
        bearing = 1.5707963267948966
        [[schedule]]
        time = 1.0
        join = 1
        [[schedule]]
        time = 2.0
        leave = [0]
    "#;
    let s = Scenario::from_toml(text, "two.toml").unwrap();
    assert_eq!(Scenario::from_toml(&s.to_toml(), "x").unwrap(), s);
    let from_file = EnvConfig {
        scenario: s.clone(),
        ..EnvConfig::default()
    };
    let r = from_file.resolve_settings().unwrap();
    assert_eq!(
        (r.num_pursuers(), r.schedule.as_ref().unwrap().events.len()),
        (2, 2)
    );
    // The keyword replaces the scenario's; `[]` removes it.
    let none = EnvConfig {
        schedule: Some(Vec::new()),
        ..from_file.clone()
    };
    assert_eq!(none.resolve_settings().unwrap().num_pursuers(), 1);
    let err = Scenario::from_toml(&text.replace("join = 1", "join = 1\nlave = 2"), "t.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("lave"), "{err}");
    // The episode's length bounds the times.
    let late = EnvConfig {
        max_time: 1.0,
        ..from_file
    };
    let err = late.resolve().unwrap_err().to_string();
    assert!(err.contains("`schedule[0].time`"), "{err}");
}
