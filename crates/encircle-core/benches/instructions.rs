//! Workloads for instruction counting under valgrind's callgrind (`benchmarks/instructions.py`).
//!
//! Instruction counts repeat exactly for the same binary and input, whatever else a shared
//! machine is doing, so they can gate CI where wall-clock rates cannot. Each workload is set up
//! (allocation, reset, a warm-up) outside [`measured`], and only the calls made inside it are
//! counted: the script runs
//!
//! ```text
//! valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*instructions::measured*' \
//!     target/release/deps/instructions-HASH WORKLOAD
//! ```
//!
//! and divides the total by the units this binary prints (`{"workload": ..., "units": ...}`):
//! agent-steps for the steps (one pursuer advanced by one physics step of dt = 0.01 s),
//! pursuers queried for the nearest-colliding query. `--list` prints the workload names.
//! Episodes are `random-annulus` (pursuers 200-700 m from the target) under one thread.

use std::hint::black_box;

use encircle_core::env::config::{ControlSpec, EnvConfig, RunOptions};
use encircle_core::env::{EnvBatch, OutputBuffers};
use encircle_core::geometry::neighbours::{NeighbourSearch, Positions, SearchMethod};
use encircle_core::geometry::Relative;
use encircle_core::laws::control::ControlMode;
use encircle_core::laws::guidance::GuidanceParams;
use encircle_core::scenario::Scenario;
use encircle_core::world::settings::MetricsMode;
use encircle_core::world::BatchSim;

/// Physics steps run before counting starts, so that the count is of a typical step rather
/// than of the first (pursuers far apart, every cache cold).
const WARM_UP_STEPS: u64 = 25;

/// Calls counted per step workload: enough to average over the repulsion's switching.
const COUNTED_STEPS: u64 = 20;

/// Queries counted per nearest-colliding workload.
const COUNTED_QUERIES: u64 = 20;

/// The one function whose instructions callgrind collects (`--toggle-collect`).
#[inline(never)]
fn measured(calls: u64, mut f: impl FnMut()) {
    for _ in 0..calls {
        f();
    }
}

fn annulus(n: usize) -> Scenario {
    Scenario::builtin("random-annulus")
        .and_then(|s| s.with_num_pursuers(n))
        .expect("the built-in annulus takes any pursuer count")
}

/// `BatchSim::step(None, 1)` under the analytic law: the engine's physics and metrics.
fn batch_step(envs: usize, n: usize) -> u64 {
    let scenario = annulus(n);
    let settings = EnvConfig::analytic(n, GuidanceParams::default())
        .resolve_settings()
        .expect("valid settings");
    let mut sim = BatchSim::new(envs, settings, 1).expect("a valid batch");
    for e in 0..envs {
        sim.reset_env_from(e, &scenario).expect("a valid reset");
    }
    for _ in 0..WARM_UP_STEPS {
        sim.step(None, 1).expect("a step");
    }
    measured(COUNTED_STEPS, || sim.step(None, 1).expect("a step"));
    COUNTED_STEPS * (envs * n) as u64
}

/// `EnvBatch::step` with residual control and zero actions (the training path: physics,
/// rewards, observations, autoreset), one decision of `decision_dt` [s] per call: 0.25 s (the
/// default, 25 physics steps) or 0.01 s (one physics step, where the per-call work weighs most).
fn env_step(envs: usize, n: usize, metrics: MetricsMode, decision_dt: f64) -> u64 {
    let config = EnvConfig {
        n_pursuers: Some(n),
        control: ControlSpec::All(ControlMode::Residual),
        metrics,
        decision_dt,
        ..EnvConfig::default()
    };
    let options = RunOptions {
        threads: 1,
        ..RunOptions::default()
    };
    let mut env = EnvBatch::new(envs, config, options).expect("a valid env");
    let substeps = env.episode().substeps as u64;
    let mut buffers = OutputBuffers::for_env(&env);
    env.reset(Some(0), &mut buffers.view()).expect("a reset");
    for _ in 0..WARM_UP_STEPS.div_ceil(substeps) {
        env.step(None, &mut buffers.view()).expect("a step");
    }
    measured(COUNTED_STEPS, || {
        env.step(None, &mut buffers.view()).expect("a step");
    });
    COUNTED_STEPS * substeps * (envs * n) as u64
}

/// Algorithm 1 for every pursuer of one `random-annulus` world, rebuild included.
fn nearest_colliding(method: SearchMethod, n: usize) -> u64 {
    let scenario = annulus(n);
    let states = scenario.initial_states(0);
    let (x, y): (Vec<f64>, Vec<f64>) = states.iter().map(|s| (s.x, s.y)).unzip();
    let rel: Vec<Relative> = states
        .iter()
        .map(|s| Relative::new(s, &scenario.target))
        .collect();
    let active = vec![true; n];
    let pos = Positions {
        x: &x,
        y: &y,
        active: &active,
    };
    let r_s = GuidanceParams::default().sensing_range;
    let mut search = NeighbourSearch::new(method, n);
    let mut out = vec![None; n];
    measured(COUNTED_QUERIES, || {
        search.rebuild(pos, r_s);
        search.nearest_colliding(pos, &rel, r_s, &mut out);
        black_box(&out);
    });
    COUNTED_QUERIES * n as u64
}

/// Name, units and runner of every workload.
type Workload = (&'static str, &'static str, fn() -> u64);

const WORKLOADS: [Workload; 7] = [
    ("batch_step/1024x6", "agent-step", || batch_step(1024, 6)),
    ("batch_step/16x100", "agent-step", || batch_step(16, 100)),
    ("env_step/64x6", "agent-step", || {
        env_step(64, 6, MetricsMode::Full, 0.25)
    }),
    ("env_step/64x6/light", "agent-step", || {
        env_step(64, 6, MetricsMode::Light, 0.25)
    }),
    ("env_step/256x6/one-step", "agent-step", || {
        env_step(256, 6, MetricsMode::Full, 0.01)
    }),
    ("nearest_colliding/brute/n100", "pursuer", || {
        nearest_colliding(SearchMethod::BruteForce, 100)
    }),
    ("nearest_colliding/grid/n1000", "pursuer", || {
        nearest_colliding(SearchMethod::Grid, 1000)
    }),
];

fn main() {
    // `cargo bench` passes `--bench`; the workload is the first other argument.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    match args.first().map(String::as_str) {
        None | Some("--list") => {
            for (name, _, _) in WORKLOADS {
                println!("{name}");
            }
        }
        Some(wanted) => {
            let Some((name, unit, run)) = WORKLOADS.iter().find(|(name, _, _)| *name == wanted)
            else {
                eprintln!("unknown workload {wanted:?}; `--list` prints the names");
                std::process::exit(2);
            };
            let units = run();
            println!("{{\"workload\": \"{name}\", \"unit\": \"{unit}\", \"units\": {units}}}");
        }
    }
}
