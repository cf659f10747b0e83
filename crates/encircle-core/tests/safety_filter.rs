//! The safety filter in the batched engine: it acts after every control mode, only on what a
//! pursuer senses, truthfully in the metrics, and without changing anything when off or idle.

use encircle_core::env::config::{ControlSpec, EnvConfig};
use encircle_core::geometry::kinematics::{PursuerState, TargetState};
use encircle_core::geometry::neighbours::SearchMethod;
use encircle_core::laws::control::ControlMode;
use encircle_core::laws::guidance::GuidanceParams;
use encircle_core::safety::{FilterKind, SafetyFilter};
use encircle_core::scenario::Scenario;
use encircle_core::world::BatchSim;
use std::f64::consts::PI;

/// Two pursuers head-on 60 m apart, 1 km from the target, and a third far from both.
fn head_on() -> [PursuerState; 3] {
    [
        PursuerState {
            x: -30.0,
            y: 1000.0,
            heading: 0.0,
        },
        PursuerState {
            x: 30.0,
            y: 1000.5,
            heading: PI,
        },
        PursuerState {
            x: 0.0,
            y: -1000.0,
            heading: 0.0,
        },
    ]
}

fn sim(mode: ControlMode, safety: Option<SafetyFilter>, start: &[PursuerState]) -> BatchSim {
    let config = EnvConfig {
        control: ControlSpec::All(mode),
        ..EnvConfig::analytic(start.len(), GuidanceParams::default())
    };
    let mut settings = config.resolve_settings().unwrap();
    settings.safety = safety;
    let mut sim = BatchSim::new(1, settings, 0).unwrap();
    sim.reset_env(0, start, TargetState::at(0.0, 0.0)).unwrap();
    sim
}

/// Runs `seconds` [s] with every action 0 and returns the sim.
fn run(
    mode: ControlMode,
    safety: Option<SafetyFilter>,
    start: &[PursuerState],
    seconds: f64,
) -> BatchSim {
    let mut sim = sim(mode, safety, start);
    let steps = (seconds / sim.settings().dt()).round() as usize;
    let actions = vec![0.0; start.len()];
    let actions = mode.uses_action().then_some(&actions[..]);
    sim.step(actions, steps).unwrap();
    sim
}

fn bits(sim: &BatchSim) -> Vec<u64> {
    let w = sim.world(0);
    w.x()
        .iter()
        .chain(w.y())
        .chain(w.heading())
        .chain(w.accel())
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn every_control_mode_is_filtered() {
    let filter = SafetyFilter::default();
    for mode in [
        ControlMode::Analytic,
        ControlMode::Residual,
        ControlMode::Direct,
    ] {
        let plain = run(mode, None, &head_on(), 3.0);
        let safe = run(mode, Some(filter), &head_on(), 3.0);
        let (p, s) = (plain.summary(0), safe.summary(0));
        assert_ne!(bits(&plain), bits(&safe), "{mode:?}");
        assert!(
            s.min_distance > filter.margin,
            "{mode:?}: {}",
            s.min_distance
        );
        assert!(s.filter_intervention_rate > 0.0 && s.filter_mean_correction > 0.0);
        assert_eq!(s.filter_infeasible_steps, 0, "{mode:?}");
        assert_eq!(
            (
                p.filter_intervention_rate,
                p.filter_mean_correction,
                p.filter_infeasible_steps
            ),
            (0.0, 0.0, 0)
        );
        if mode == ControlMode::Direct {
            // Straight lines: unfiltered, the pair collides.
            assert!(p.min_distance < 1.0, "{}", p.min_distance);
        }
    }
}

#[test]
fn the_far_pursuer_is_never_changed_and_the_rate_counts_pursuer_steps() {
    let safe = run(
        ControlMode::Direct,
        Some(SafetyFilter::default()),
        &head_on(),
        3.0,
    );
    let w = safe.world(0);
    // The third pursuer flew straight: its heading never changed.
    assert_eq!(w.heading()[2], 0.0);
    let m = w.metrics();
    assert_eq!(m[2].filter_interventions, 0);
    assert!(m[0].filter_interventions > 0 && m[1].filter_interventions > 0);
    let steps: u64 = m.iter().map(|a| a.steps).sum();
    let changed: u64 = m.iter().map(|a| a.filter_interventions).sum();
    assert_eq!(
        safe.summary(0).filter_intervention_rate,
        changed as f64 / steps as f64
    );
}

#[test]
fn a_filter_with_nobody_near_changes_nothing() {
    let apart = [
        PursuerState {
            x: 0.0,
            y: 300.0,
            heading: 0.0,
        },
        PursuerState {
            x: 0.0,
            y: -300.0,
            heading: PI,
        },
    ];
    for mode in [ControlMode::Analytic, ControlMode::Direct] {
        let plain = run(mode, None, &apart, 1.0);
        let safe = run(mode, Some(SafetyFilter::default()), &apart, 1.0);
        assert_eq!(bits(&plain), bits(&safe));
        let s = safe.summary(0);
        assert_eq!(
            (s.filter_intervention_rate, s.filter_infeasible_steps),
            (0.0, 0)
        );
    }
}

fn random(n: usize, threads: usize, search: SearchMethod, kind: FilterKind) -> BatchSim {
    let scenario = Scenario::builtin("random-annulus")
        .unwrap()
        .with_num_pursuers(n)
        .unwrap();
    let mut settings = EnvConfig::analytic(n, GuidanceParams::default())
        .resolve_settings()
        .unwrap();
    settings.search = search;
    settings.safety = Some(SafetyFilter {
        kind,
        sensing_range: 80.0,
        ..Default::default()
    });
    let mut sim = BatchSim::new(8, settings, threads).unwrap();
    for e in 0..8 {
        sim.seed_env(e, 7, e as u64).unwrap();
        sim.reset_env_from(e, &scenario).unwrap();
    }
    sim
}

/// The grid finds the same neighbours as the brute force (its cells cover the filter's range,
/// here wider than r_s), and threads do not change a bit.
#[test]
fn grid_brute_force_and_threads_agree_with_the_filter_on() {
    for kind in [FilterKind::Reciprocal, FilterKind::WorstCase] {
        let mut runs = [
            random(24, 1, SearchMethod::BruteForce, kind),
            random(24, 1, SearchMethod::Grid, kind),
            random(24, 2, SearchMethod::Grid, kind),
        ];
        for sim in &mut runs {
            sim.step(None, 3000).unwrap();
        }
        assert!(runs[0].summary(0).filter_intervention_rate > 0.0);
        for e in 0..8 {
            let (a, b, c) = (runs[0].world(e), runs[1].world(e), runs[2].world(e));
            for (x, y) in [(a, b), (a, c)] {
                assert_eq!(x.x(), y.x());
                assert_eq!(x.heading(), y.heading());
                assert_eq!(x.metrics(), y.metrics());
            }
        }
    }
}

#[test]
fn an_invalid_filter_is_refused() {
    let config = EnvConfig {
        safety_filter: Some(FilterKind::Reciprocal),
        filter_gain: 0.0,
        ..EnvConfig::analytic(2, GuidanceParams::default())
    };
    let err = config.resolve_settings().unwrap_err().to_string();
    assert!(err.contains("`filter_gain` = 0"), "{err}");
}
