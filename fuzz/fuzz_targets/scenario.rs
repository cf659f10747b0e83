//! Scenario files end to end: any bytes are parsed and validated as a scenario file; a valid
//! scenario must write itself back to TOML that parses to an equal scenario, draw finite
//! initial states, and run a few steps without a panic and with finite states throughout.
//! Errors are fine (they are the point of validation); panics, aborts and non-finite states
//! are bugs.

#![no_main]

use encircle_core::env::config::{ControlSpec, EnvConfig};
use encircle_core::geometry::kinematics::steps_for;
use encircle_core::laws::control::ControlMode;
use encircle_core::scenario::Scenario;
use encircle_core::trajectory::simulate;
use libfuzzer_sys::fuzz_target;

/// Pursuer-steps simulated per input: enough to reach the law, the neighbour search and the
/// metrics, few enough for thousands of inputs per second.
const BUDGET: usize = 2_000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scenario) = Scenario::from_toml(text, "fuzz.toml") else {
        return;
    };
    let written = scenario.to_toml();
    let again = Scenario::from_toml(&written, "fuzz.toml")
        .unwrap_or_else(|e| panic!("to_toml output does not parse: {e}\n{written}"));
    assert_eq!(again, scenario, "to_toml does not round-trip");

    let n = scenario.num_pursuers();
    if n > BUDGET {
        return;
    }
    let seed = data.len() as u64;
    let initial = scenario.initial_states(seed);
    assert_eq!(initial.len(), n);
    for s in &initial {
        assert!(
            s.x.is_finite() && s.y.is_finite() && s.heading.is_finite(),
            "non-finite initial state {s:?}"
        );
    }
    let steps = steps_for(scenario.duration, scenario.dt).expect("validated duration and dt");
    // The scenario's own features act, as in `Scenario.run`; its joiners are not drawn here.
    let config = EnvConfig {
        scenario: Scenario {
            features: encircle_core::perturbations::Features {
                schedule: Vec::new(),
                ..scenario.features.clone()
            },
            ..scenario.clone()
        },
        control: ControlSpec::All(ControlMode::Analytic),
        ..EnvConfig::default()
    };
    let Ok(settings) = config.resolve_settings() else {
        return;
    };
    let steps = steps.min(BUDGET / n).max(1);
    if let Ok(traj) = simulate(&settings, &initial, scenario.target, steps) {
        let bad = traj.states.iter().position(|v| !v.is_finite());
        assert!(bad.is_none(), "non-finite state at flat index {bad:?}");
        assert!(
            traj.accel.iter().all(|a| a.is_finite()),
            "non-finite acceleration"
        );
    }
});
