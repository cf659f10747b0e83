//! Benchmarks of the batched step and of the nearest-colliding-pursuer query.
//!
//! Three modes share this binary:
//!
//! - `cargo bench -p encircle-core --bench step` runs the criterion benchmarks: the batched step
//!   (`batched_step/E{E}xn{n}_threads{t}`, throughput in agent-steps) and the
//!   nearest-colliding query (`nearest_colliding/{brute,grid}/n{n}`, throughput in pursuers
//!   queried, grid rebuild included).
//! - `cargo bench -p encircle-core --bench step -- --agent-steps [--seconds S] [--repeat R]
//!   [--quick] [--only SECTIONS]` prints rates directly, one JSON object per line:
//!   - `batch`: agent-steps/s of `BatchSim::step(None, substeps)` for (E, n) in {(1, 6),
//!     (64, 6), (1024, 6), (256, 20)}, one thread and all threads, 1 and 25 physics steps per
//!     call;
//!   - `kernel`: the bare law + arc (geometry, Algorithm 1, law, exact arc) against the full
//!     step with its metrics and closest-approach pass;
//!   - `query`: the nearest-colliding query, brute force against grid;
//!   - `crossover`: the full step, brute force against grid, for small n (where
//!     `SearchMethod::Auto` should switch);
//!   - `swarm`: one environment of n = 10 ... 4000 under each search method;
//!   - `scale`: one environment of 1000, 10,000 and 100,000 pursuers at constant density,
//!     seconds per physics step and resident memory.
//! - `... -- --batch E N THREADS SUBSTEPS [--seconds S] [--repeat R]` prints one `batch`
//!   figure, so that `benchmarks/run.py` can interleave it with its Python measurements; and
//!   `... -- --spin E N SECONDS` just steps, for profilers.
//!
//! Every figure is the best of `R` timed runs of at least `S` seconds each (the least disturbed
//! by other load on a shared machine), and the alternatives of one comparison are timed in
//! alternation. Episodes are `random-annulus` (pursuers 200-700 m from the target) under the
//! analytic law at dt = 0.01 s, reset every 12000 physics steps (the scenario's 120 s), resets
//! included in the time; swarms are reset every 100 steps so that they keep their density.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput};
use encircle_core::env::config::EnvConfig;
use encircle_core::geometry::kinematics::{advance, PursuerState, TargetState};
use encircle_core::geometry::neighbours::{NeighbourSearch, Positions, SearchMethod};
use encircle_core::geometry::Relative;
use encircle_core::laws::guidance::{law_for, GuidanceParams};
use encircle_core::scenario::{env_rng, Scenario};
use encircle_core::world::BatchSim;

/// Physics steps of one `random-annulus` episode (120 s at dt = 0.01 s).
const EPISODE_STEPS: u64 = 12_000;

fn annulus(n: usize) -> Scenario {
    Scenario::builtin("random-annulus")
        .unwrap()
        .with_num_pursuers(n)
        .unwrap()
}

/// A `random-annulus` layout of `n` pursuers whose outer radius grows with n so that the
/// density stays that of the built-in annulus (200-700 m) with 100 pursuers.
fn constant_density(n: usize) -> Scenario {
    let (inner, outer): (f64, f64) = (200.0, 700.0);
    let r = (inner * inner + (outer * outer - inner * inner) * n as f64 / 100.0).sqrt();
    let text = format!("[random_annulus]\nn = {n}\nrange = [{inner:.1}, {r:.3}]\n");
    Scenario::from_toml(&text, "constant-density").unwrap()
}

fn batch(scenario: &Scenario, num_envs: usize, threads: usize, search: SearchMethod) -> BatchSim {
    let n = scenario.num_pursuers();
    let mut settings = EnvConfig::analytic(n, GuidanceParams::default())
        .resolve_settings()
        .unwrap();
    settings.search = search;
    let mut sim = BatchSim::new(num_envs, settings, threads).unwrap();
    reset_all(&mut sim, scenario);
    sim
}

fn reset_all(sim: &mut BatchSim, scenario: &Scenario) {
    for e in 0..sim.num_envs() {
        sim.reset_env_from(e, scenario).unwrap();
    }
}

fn search_name(search: SearchMethod) -> &'static str {
    match search {
        SearchMethod::Auto => "auto",
        SearchMethod::BruteForce => "brute",
        SearchMethod::Grid => "grid",
    }
}

// ---------------------------------------------------------------------------------------------
// Criterion mode.
// ---------------------------------------------------------------------------------------------

fn criterion_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("batched_step");
    for &(envs, n, threads) in &[
        (1, 6, 1),
        (64, 6, 1),
        (1024, 6, 1),
        (1024, 6, 0),
        (256, 20, 1),
        (256, 20, 0),
        (1, 1000, 1),
    ] {
        let mut sim = batch(&annulus(n), envs, threads, SearchMethod::Auto);
        group.throughput(Throughput::Elements((envs * n) as u64));
        let id = BenchmarkId::from_parameter(format!("E{envs}xn{n}_threads{threads}"));
        group.bench_function(id, |b| b.iter(|| sim.step(None, 1).unwrap()));
    }
    group.finish();
}

/// The pursuers of `scenario`'s first episode with their geometry, ready for the query.
/// The first state of a scenario, laid out as Algorithm 1 reads it.
struct QueryInput {
    x: Vec<f64>,
    y: Vec<f64>,
    active: Vec<bool>,
    rel: Vec<Relative>,
}

impl QueryInput {
    fn new(scenario: &Scenario) -> Self {
        let states = scenario.initial_states(0);
        let (x, y): (Vec<f64>, Vec<f64>) = states.iter().map(|s| (s.x, s.y)).unzip();
        let rel = states
            .iter()
            .map(|s| Relative::new(s, &scenario.target))
            .collect();
        Self {
            x,
            y,
            active: vec![true; states.len()],
            rel,
        }
    }

    /// One query as the engine runs it: grid rebuild, then every pursuer's C_i.
    fn run(&self, search: &mut NeighbourSearch, r_s: f64, out: &mut [Option<u32>]) {
        let pos = Positions {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        };
        search.rebuild(pos, r_s);
        search.nearest_colliding(pos, &self.rel, r_s, out);
        black_box(&*out);
    }
}

fn criterion_nearest(c: &mut Criterion) {
    let mut group = c.benchmark_group("nearest_colliding");
    let r_s = GuidanceParams::default().sensing_range;
    for &n in &[6usize, 20, 100, 1000, 4000] {
        let input = QueryInput::new(&annulus(n));
        let mut out = vec![None; n];
        group.throughput(Throughput::Elements(n as u64));
        for method in [SearchMethod::BruteForce, SearchMethod::Grid] {
            let mut search = NeighbourSearch::new(method, n);
            let id = BenchmarkId::new(search_name(method), format!("n{n}"));
            group.bench_function(id, |b| b.iter(|| input.run(&mut search, r_s, &mut out)));
        }
    }
    group.finish();
}

// ---------------------------------------------------------------------------------------------
// Direct agent-steps/s mode.
// ---------------------------------------------------------------------------------------------

struct Options {
    seconds: f64,
    repeat: usize,
    quick: bool,
    /// Sections to run (`batch`, `kernel`, `query`, `crossover`, `swarm`, `scale`); empty: all.
    only: Vec<String>,
}

impl Options {
    fn parse(args: &[String]) -> Self {
        let quick = args.iter().any(|a| a == "--quick");
        let value = |flag: &str| {
            args.iter()
                .position(|a| a == flag)
                .and_then(|k| args.get(k + 1))
                .map(|v| v.parse::<f64>().expect("a number after the flag"))
        };
        Self {
            seconds: value("--seconds").unwrap_or(if quick { 0.15 } else { 0.5 }),
            repeat: value("--repeat").map_or(if quick { 1 } else { 3 }, |r| r as usize),
            quick,
            only: args
                .iter()
                .position(|a| a == "--only")
                .and_then(|k| args.get(k + 1))
                .map_or(vec![], |v| v.split(',').map(str::to_owned).collect()),
        }
    }

    fn runs(&self, section: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|s| s == section)
    }
}

/// Work that is timed: each call does some and returns how many units (agent-steps, queries).
type Chunk<'a> = Box<dyn FnMut() -> u64 + 'a>;

/// Best rate (units/s) of each alternative over `repeat` timed runs of at least `seconds`;
/// the runs alternate between the alternatives, so that a burst of load on the shared machine
/// hits all of them alike and their ratios stay meaningful.
fn alternate(seconds: f64, repeat: usize, chunks: &mut [Chunk<'_>]) -> Vec<f64> {
    for chunk in chunks.iter_mut() {
        chunk(); // warm-up: caches, pool threads, branch predictors
    }
    let budget = Duration::from_secs_f64(seconds);
    let mut best = vec![0.0f64; chunks.len()];
    for _ in 0..repeat.max(1) {
        for (chunk, best) in chunks.iter_mut().zip(&mut best) {
            let start = Instant::now();
            let mut units = 0u64;
            while start.elapsed() < budget {
                units += chunk();
            }
            *best = best.max(units as f64 / start.elapsed().as_secs_f64());
        }
    }
    best
}

/// `BatchSim::step(None, substeps)` calls on E x n, episodes reset every `window` physics
/// steps (resets timed too); counts agent-physics-steps.
fn episodes<'a>(
    scenario: Scenario,
    envs: usize,
    threads: usize,
    search: SearchMethod,
    substeps: usize,
    window: u64,
) -> Chunk<'a> {
    let n = scenario.num_pursuers();
    let mut sim = batch(&scenario, envs, threads, search);
    // About 20k agent-steps per chunk, so the clock is read rarely.
    let calls = (20_000 / (envs * n * substeps)).max(1) as u64;
    let mut since_reset = 0u64;
    Box::new(move || {
        let mut done = 0;
        for _ in 0..calls {
            if since_reset >= window {
                reset_all(&mut sim, &scenario);
                since_reset = 0;
            }
            sim.step(None, substeps).unwrap();
            since_reset += substeps as u64;
            done += substeps as u64;
        }
        done * (envs * n) as u64
    })
}

/// The bare physics of one environment: geometry, nearest colliding pursuer, law, exact arc.
/// No metrics, no closest-approach pass, no control modes: the floor under `BatchSim::step`.
struct Kernel {
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
    active: Vec<bool>,
    rel: Vec<Relative>,
    nearest: Vec<Option<u32>>,
    search: NeighbourSearch,
    target: TargetState,
}

impl Kernel {
    fn new(scenario: &Scenario, seed: u64) -> Self {
        let n = scenario.num_pursuers();
        let mut states = vec![PursuerState::default(); n];
        scenario.fill_initial_states(&mut env_rng(seed, 0), &mut states);
        Self {
            x: states.iter().map(|s| s.x).collect(),
            y: states.iter().map(|s| s.y).collect(),
            heading: states.iter().map(|s| s.heading).collect(),
            active: vec![true; n],
            rel: vec![Relative::default(); n],
            nearest: vec![None; n],
            search: NeighbourSearch::new(SearchMethod::Auto, n),
            target: scenario.target,
        }
    }

    fn step(&mut self, law: &dyn encircle_core::laws::guidance::GuidanceLaw, dt: f64) {
        let p = *law.params();
        for i in 0..self.x.len() {
            self.rel[i] = Relative::from_parts(self.x[i], self.y[i], self.heading[i], &self.target);
        }
        let pos = Positions {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        };
        self.search.rebuild(pos, p.sensing_range);
        self.search
            .nearest_colliding(pos, &self.rel, p.sensing_range, &mut self.nearest);
        for i in 0..self.x.len() {
            let j = self.nearest[i].map(|j| self.rel[j as usize]);
            let cmd = law.command(&self.rel[i], j.as_ref());
            let s = PursuerState {
                x: self.x[i],
                y: self.y[i],
                heading: self.heading[i],
            };
            let next = advance(s, p.speed, cmd.accel, dt);
            (self.x[i], self.y[i], self.heading[i]) = (next.x, next.y, next.heading);
        }
    }
}

/// [`Kernel::step`] on one environment of n pursuers, a new episode every 12000 steps.
fn kernel<'a>(n: usize) -> Chunk<'a> {
    let scenario = annulus(n);
    let law = law_for(GuidanceParams::default()).unwrap();
    let mut seed = 0;
    let mut kernel = Kernel::new(&scenario, seed);
    let steps = (20_000 / n).max(1) as u64;
    let mut since_reset = 0u64;
    Box::new(move || {
        for _ in 0..steps {
            kernel.step(&*law, 0.01);
        }
        since_reset += steps;
        if since_reset >= EPISODE_STEPS {
            seed += 1;
            kernel = Kernel::new(&scenario, seed);
            since_reset = 0;
        }
        steps * n as u64
    })
}

/// `rebuild` + `nearest_colliding` on the first state of a `random-annulus` episode of n
/// pursuers; counts pursuers queried.
fn query<'a>(n: usize, method: SearchMethod) -> Chunk<'a> {
    let input = QueryInput::new(&annulus(n));
    let r_s = GuidanceParams::default().sensing_range;
    let mut search = NeighbourSearch::new(method, n);
    let mut out = vec![None; n];
    let reps = (20_000 / n).max(1) as u64;
    Box::new(move || {
        for _ in 0..reps {
            input.run(&mut search, r_s, &mut out);
        }
        reps * n as u64
    })
}

fn print_batch(envs: usize, n: usize, threads: usize, substeps: usize, rate: f64) {
    println!(
        "{{\"kind\": \"batch\", \"envs\": {envs}, \"n\": {n}, \"threads\": {threads}, \
         \"substeps\": {substeps}, \"agent_steps_per_s\": {rate:.1}}}"
    );
}

fn agent_steps(opt: &Options) {
    let (secs, rep) = (opt.seconds, opt.repeat);
    println!(
        "{{\"kind\": \"config\", \"seconds\": {secs}, \"repeat\": {rep}, \"threads_all\": {}}}",
        rayon::current_num_threads()
    );
    if opt.runs("batch") {
        for &(envs, n) in &[(1usize, 6usize), (64, 6), (1024, 6), (256, 20)] {
            let configs = [(1usize, 1usize), (0, 1), (1, 25), (0, 25)];
            let mut chunks: Vec<Chunk> = configs
                .iter()
                .map(|&(t, sub)| {
                    episodes(annulus(n), envs, t, SearchMethod::Auto, sub, EPISODE_STEPS)
                })
                .collect();
            let rates = alternate(secs, rep, &mut chunks);
            for (&(t, sub), rate) in configs.iter().zip(rates) {
                print_batch(envs, n, t, sub, rate);
            }
        }
    }
    if opt.runs("kernel") {
        for n in [6usize, 20] {
            let full = episodes(annulus(n), 1, 1, SearchMethod::Auto, 1, EPISODE_STEPS);
            let rates = alternate(secs, rep, &mut [kernel(n), full]);
            println!(
                "{{\"kind\": \"kernel\", \"n\": {n}, \"kernel_agent_steps_per_s\": {:.1}, \
                 \"step_agent_steps_per_s\": {:.1}}}",
                rates[0], rates[1]
            );
        }
    }
    if opt.runs("query") {
        for &n in &[6usize, 20, 100, 1000, 4000] {
            let methods = [SearchMethod::BruteForce, SearchMethod::Grid];
            let mut chunks: Vec<Chunk> = methods.iter().map(|&m| query(n, m)).collect();
            for (m, rate) in methods.iter().zip(alternate(secs, rep, &mut chunks)) {
                println!(
                    "{{\"kind\": \"query\", \"n\": {n}, \"search\": \"{}\", \
                     \"queries_per_s\": {rate:.1}}}",
                    search_name(*m)
                );
            }
        }
    }
    // Where the grid starts to pay: whole episodes of one environment, brute force vs grid.
    if opt.runs("crossover") {
        for &n in &[6usize, 8, 12, 16, 24, 32, 48] {
            let mut chunks: Vec<Chunk> = [SearchMethod::BruteForce, SearchMethod::Grid]
                .iter()
                .map(|&m| episodes(annulus(n), 1, 1, m, 1, EPISODE_STEPS))
                .collect();
            let rates = alternate(secs, rep, &mut chunks);
            println!(
                "{{\"kind\": \"crossover\", \"n\": {n}, \"brute_agent_steps_per_s\": {:.1}, \
                 \"grid_agent_steps_per_s\": {:.1}}}",
                rates[0], rates[1]
            );
        }
    }
    if opt.runs("scale") {
        scale(opt);
    }
    // Swarms: the first second (100 steps) of episodes, so each keeps its initial density.
    if opt.runs("swarm") {
        let (window, secs) = if opt.quick { (20, 0.1) } else { (100, secs) };
        let rep = if opt.quick { 1 } else { rep.min(2) };
        for &n in &[10usize, 30, 100, 300, 1000, 2000, 4000] {
            let variants = [
                ("annulus", SearchMethod::Auto),
                ("annulus", SearchMethod::Grid),
                ("annulus", SearchMethod::BruteForce),
                ("constant-density", SearchMethod::Auto),
            ];
            let mut chunks: Vec<Chunk> = variants
                .iter()
                .map(|&(layout, m)| {
                    let s = match layout {
                        "annulus" => annulus(n),
                        _ => constant_density(n),
                    };
                    episodes(s, 1, 1, m, 1, window)
                })
                .collect();
            let rates = alternate(secs, rep, &mut chunks);
            for (&(layout, m), rate) in variants.iter().zip(rates) {
                println!(
                    "{{\"kind\": \"swarm\", \"layout\": \"{layout}\", \"n\": {n}, \
                     \"search\": \"{}\", \"agent_steps_per_s\": {rate:.1}}}",
                    search_name(m)
                );
            }
        }
    }
}

/// Resident memory of this process [bytes] (Linux `/proc/self/status` `VmRSS`; 0 elsewhere).
fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
            let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib * 1024)
        })
        .unwrap_or(0)
}

/// `scale`: one environment of 1000, 10,000 and 100,000 pursuers at the constant density of
/// the built-in annulus with 100 pursuers (grid search, one thread): time per physics step and
/// the memory the environment holds (resident set before and after building it).
fn scale(opt: &Options) {
    let sizes: &[usize] = if opt.quick {
        &[1000, 10_000]
    } else {
        &[1000, 10_000, 100_000]
    };
    for &n in sizes {
        let before = resident_bytes();
        let scenario = constant_density(n);
        let mut sim = batch(&scenario, 1, 1, SearchMethod::Auto);
        let bytes = resident_bytes().saturating_sub(before);
        sim.step(None, 1).unwrap(); // warm-up
        let budget = Duration::from_secs_f64(opt.seconds.max(0.5));
        let mut best = f64::INFINITY;
        for _ in 0..opt.repeat.max(1) {
            let (start, mut steps) = (Instant::now(), 0u32);
            while steps < 3 || start.elapsed() < budget {
                sim.step(None, 1).unwrap();
                steps += 1;
            }
            best = best.min(start.elapsed().as_secs_f64() / f64::from(steps));
        }
        println!(
            "{{\"kind\": \"scale\", \"n\": {n}, \"seconds_per_step\": {best:.6e}, \
             \"agent_steps_per_s\": {:.1}, \"resident_bytes\": {bytes}}}",
            n as f64 / best
        );
    }
}

/// `--batch E N THREADS SUBSTEPS`: one timed figure of the (E, n) batch (best of `--repeat`
/// runs of `--seconds`), for `benchmarks/run.py` to interleave with its Python measurements.
fn one_batch(args: &[String], opt: &Options) {
    let k = args.iter().position(|a| a == "--batch").unwrap();
    let num = |o: usize| {
        args.get(k + o)
            .and_then(|v| v.parse::<usize>().ok())
            .expect("--batch E N THREADS SUBSTEPS")
    };
    let (envs, n, threads, substeps) = (num(1), num(2), num(3), num(4));
    let chunk = episodes(
        annulus(n),
        envs,
        threads,
        SearchMethod::Auto,
        substeps,
        EPISODE_STEPS,
    );
    let rate = alternate(opt.seconds, opt.repeat, &mut [chunk])[0];
    print_batch(envs, n, threads, substeps, rate);
}

/// `--spin E N SECONDS [WINDOW [SKIP]]`: steps one batch (one thread) for a while and prints
/// nothing but the rate, for profilers (`perf record`, `valgrind --tool=callgrind`). Episodes
/// are reset every WINDOW steps (default 12000); the first SKIP steps of each (default 0) are
/// stepped untimed, to look at one phase of the episode.
fn spin(args: &[String]) {
    let k = args.iter().position(|a| a == "--spin").unwrap();
    let num = |o: usize| args[k + o].parse::<f64>().expect("--spin E N SECONDS");
    let opt = |o: usize, default: u64| {
        args.get(k + o)
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(default)
    };
    let (envs, n, seconds) = (num(1) as usize, num(2) as usize, num(3));
    let (window, skip) = (opt(4, EPISODE_STEPS).max(1), opt(5, 0));
    let scenario = annulus(n);
    let mut sim = batch(&scenario, envs, 1, SearchMethod::Auto);
    let (mut busy, mut steps, mut since_reset) = (Duration::ZERO, 0u64, 0u64);
    while busy.as_secs_f64() < seconds {
        if since_reset == window {
            reset_all(&mut sim, &scenario);
            since_reset = 0;
        }
        if since_reset < skip {
            sim.step(None, 1).unwrap();
            since_reset += 1;
            continue;
        }
        let chunk = (window - since_reset).min(1000);
        let start = Instant::now();
        for _ in 0..chunk {
            sim.step(None, 1).unwrap();
        }
        busy += start.elapsed();
        steps += chunk;
        since_reset += chunk;
    }
    let rate = (steps * (envs * n) as u64) as f64 / busy.as_secs_f64();
    println!("{{\"kind\": \"spin\", \"agent_steps_per_s\": {rate:.1}}}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--spin") {
        spin(&args);
        return;
    }
    if args.iter().any(|a| a == "--batch") {
        one_batch(&args, &Options::parse(&args));
        return;
    }
    if args.iter().any(|a| a == "--agent-steps") {
        agent_steps(&Options::parse(&args));
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    criterion_step(&mut c);
    criterion_nearest(&mut c);
    c.final_summary();
}
