//! A single recorded run: every state, command and sliding variable, for plots and analysis.
//!
//! [`simulate`] runs one environment of the batched engine under the analytic law and copies
//! its buffers out after each step, so a recorded run and a batched run are the same physics.
//! Its memory is checked against [`crate::limits`] before anything is allocated, and
//! [`simulate_with`] lets the caller stop a long run between chunks of steps.

use crate::batch::{BatchConfig, BatchSim};
use crate::config::EnvConfig;
use crate::error::{number, require_positive, EncircleError, Result};
use crate::geometry::Relative;
use crate::guidance::GuidanceParams;
use crate::kinematics::{require_coordinates, PursuerState, TargetState, MAX_COORDINATE};
use crate::limits;
use crate::metrics::{AgentMetrics, EpisodeSummary};
use crate::neighbours::SearchMethod;
use crate::obstacles::Obstacle;
use crate::schedule::Schedule;
use crate::sensing::SensingConfig;
use crate::target_motion::TargetMotion;

/// Options of [`simulate`] besides the law's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Physics step [s]. Default: that of the built-in scenarios.
    pub dt: f64,
    /// Number of steps.
    pub steps: usize,
    /// Collision radius [m]. Default: [`EnvConfig`]'s.
    pub collision_radius: f64,
    /// Enclosing tolerance on |e_i| [m]. Default: [`EnvConfig`]'s.
    pub enclose_tolerance: f64,
    /// Neighbour search. Default auto.
    pub search: SearchMethod,
    /// How the target moves; `None` (the default): at its own velocity.
    pub target_motion: Option<TargetMotion>,
    /// The target feed-forward of the law ([`crate::guidance`]). Default: [`EnvConfig`]'s.
    pub target_feedforward: bool,
    /// Sensing noise, dropout and delay ([`crate::sensing`]). Default exact.
    pub sensing: SensingConfig,
    /// Time constant of the actuator lag [s] ([`crate::actuator`]). Default 0 (none).
    pub actuator_tau: f64,
    /// Seed of the sensing stream (stream 0, as [`crate::scenario::Scenario::initial_states`]
    /// draws with environment 0's). Default 0.
    pub seed: u64,
}

impl SimOptions {
    /// Defaults (those of [`EnvConfig`]) with the given step count.
    pub fn steps(steps: usize) -> Self {
        let d = EnvConfig::default();
        Self {
            dt: d.scenario.dt,
            steps,
            collision_radius: d.collision_radius,
            enclose_tolerance: d.enclose_tolerance,
            search: SearchMethod::Auto,
            target_motion: None,
            target_feedforward: d.target_feedforward,
            sensing: SensingConfig::default(),
            actuator_tau: d.actuator_tau,
            seed: 0,
        }
    }
}

/// A recorded run of `steps` steps of n pursuers. Arrays are flat, row-major.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Number of pursuers.
    pub n: usize,
    /// Number of steps.
    pub steps: usize,
    /// Physics step [s].
    pub dt: f64,
    /// Desired radius r_d [m].
    pub radius: f64,
    /// The target at the start.
    pub target: TargetState,
    /// (steps + 1, 2): the target's x [m], y [m] at each sample.
    pub target_states: Vec<f64>,
    /// (steps + 1, n, 3): x [m], y [m], heading [rad] at each sample.
    pub states: Vec<f64>,
    /// (steps, n): applied lateral acceleration in each step [m/s^2].
    pub accel: Vec<f64>,
    /// (steps, n): S_i in each step [m/s].
    pub sliding: Vec<f64>,
    /// (steps, n): nearest colliding pursuer in each step, -1 for none.
    pub nearest: Vec<i64>,
    /// (steps + 1, n): e_i at each sample [m].
    pub range_error: Vec<f64>,
    /// (steps + 1, n): theta_iT at each sample [rad].
    pub los_angle: Vec<f64>,
    /// (steps + 1, n): sigma_i = chi_i - theta_iT in [-pi, pi) at each sample [rad].
    pub bearing: Vec<f64>,
    /// (steps + 1,): smallest pairwise distance at each sample [m].
    pub min_distance: Vec<f64>,
    /// (m,): radius of each obstacle [m] (m = 0 without obstacles).
    pub obstacle_radius: Vec<f64>,
    /// (steps + 1, m, 2): x [m], y [m] of each obstacle's centre at each sample.
    pub obstacles: Vec<f64>,
    /// (steps + 1, n): whether each pursuer is in the scene at each sample (all true without
    /// a schedule of joining and leaving pursuers).
    pub active: Vec<bool>,
    /// Per-pursuer metrics at the end.
    pub agents: Vec<AgentMetrics>,
    /// Episode summary at the end.
    pub summary: EpisodeSummary,
}

/// Pursuer-steps between two calls of [`simulate_with`]'s `between_chunks`: a few
/// milliseconds of work, so Ctrl-C is answered at once without slowing the run.
pub const CHUNK_PURSUER_STEPS: usize = 1 << 16;

/// Runs the analytic law from `initial` for `options.steps` steps and records everything.
pub fn simulate(
    initial: &[PursuerState],
    target: TargetState,
    params: GuidanceParams,
    options: SimOptions,
) -> Result<Trajectory> {
    simulate_with(initial, target, params, options, &[], |_| Ok(()))
}

/// [`simulate`] among `obstacles` ([`crate::obstacles`], none for an empty slice), calling
/// `between_chunks(steps_done)` after every [`CHUNK_PURSUER_STEPS`] / n steps; an error from
/// it ends the run with that error. The run itself is the same whatever the chunks.
pub fn simulate_with(
    initial: &[PursuerState],
    target: TargetState,
    params: GuidanceParams,
    options: SimOptions,
    obstacles: &[Obstacle],
    between_chunks: impl FnMut(usize) -> Result<()>,
) -> Result<Trajectory> {
    simulate_scheduled(
        initial,
        target,
        params,
        options,
        obstacles,
        None,
        between_chunks,
    )
}

/// The run's size and options that are checked before anything is built.
fn check_shape(initial: &[PursuerState], options: &SimOptions) -> Result<()> {
    require_positive("dt", options.dt)?;
    if options.steps == 0 {
        return Err(EncircleError::invalid(
            "steps",
            0,
            "must be >= 1: a run has at least one step",
        ));
    }
    if initial.is_empty() {
        return Err(EncircleError::invalid(
            "states",
            "an empty array",
            "needs at least one pursuer, shape (n, 3)",
        ));
    }
    Ok(())
}

/// The memory of `bodies` recorded bodies over the run and the coordinates it can reach.
fn check_run(
    initial: &[PursuerState],
    target: TargetState,
    params: GuidanceParams,
    options: &SimOptions,
    bodies: usize,
) -> Result<()> {
    // An obstacle's samples take less room than a pursuer's.
    let sensing = if options.sensing.is_exact() {
        Some(0)
    } else {
        options.sensing.bytes_per_world(bodies)
    };
    limits::check_trajectory(options.steps, bodies, sensing.unwrap_or(u128::MAX))?;
    for (k, s) in initial.iter().enumerate() {
        require_coordinates(&format!("states[{k}]"), &[s.x, s.y])?;
    }
    require_coordinates("target", &[target.x, target.y])?;
    // Everything stays finite when nothing can travel further than the coordinates allow.
    // A target motion is slower than the pursuers (`TargetMotion::validate`).
    let target_speed = match options.target_motion {
        Some(_) => params.speed,
        None => target.vx.hypot(target.vy),
    };
    let travel = (params.speed + target_speed) * options.dt * options.steps as f64;
    if travel.is_nan() || travel > MAX_COORDINATE {
        return Err(EncircleError::invalid(
            "dt",
            number(options.dt),
            &format!(
                "{} steps of it at {} m/s cover {} m, more than {MAX_COORDINATE:e} m",
                options.steps,
                number(params.speed),
                number(travel)
            ),
        ));
    }
    Ok(())
}

impl Trajectory {
    /// A trajectory of `n` pursuers over `steps` steps of `dt` [s] about the desired radius
    /// `radius` [m], with room for every sample and none recorded yet.
    fn empty(
        n: usize,
        steps: usize,
        dt: f64,
        radius: f64,
        obstacles: &[Obstacle],
        sim: &BatchSim,
    ) -> Self {
        let m = obstacles.len();
        Trajectory {
            n,
            steps,
            dt,
            radius,
            target: sim.world(0).target(),
            target_states: Vec::with_capacity((steps + 1) * 2),
            states: Vec::with_capacity((steps + 1) * n * 3),
            accel: Vec::with_capacity(steps * n),
            sliding: Vec::with_capacity(steps * n),
            nearest: Vec::with_capacity(steps * n),
            range_error: Vec::with_capacity((steps + 1) * n),
            los_angle: Vec::with_capacity((steps + 1) * n),
            bearing: Vec::with_capacity((steps + 1) * n),
            min_distance: Vec::with_capacity(steps + 1),
            obstacle_radius: obstacles.iter().map(Obstacle::radius).collect(),
            obstacles: Vec::with_capacity((steps + 1) * m * 2),
            active: Vec::with_capacity((steps + 1) * n),
            agents: Vec::new(),
            summary: sim.summary(0),
        }
    }
}

/// [`simulate_with`] under a schedule of joining and leaving pursuers ([`crate::schedule`]),
/// whose draws come from `rng` (the RL env's: environment 0's stream after the initial
/// states): `initial` holds the pursuers present at the start, and the trajectory all of
/// them, the joiners included (parked on the target, inactive, until they join).
pub fn simulate_scheduled(
    initial: &[PursuerState],
    target: TargetState,
    params: GuidanceParams,
    options: SimOptions,
    obstacles: &[Obstacle],
    schedule: Option<(Schedule, rand_chacha::ChaCha8Rng)>,
    mut between_chunks: impl FnMut(usize) -> Result<()>,
) -> Result<Trajectory> {
    check_shape(initial, &options)?;
    let (schedule, rng) = schedule.unzip();
    if let Some(s) = schedule.as_ref().filter(|s| s.initial != initial.len()) {
        return Err(EncircleError::invalid(
            "states",
            format!("{} pursuers", initial.len()),
            &format!("the schedule starts with {}", s.initial),
        ));
    }
    let n = schedule.as_ref().map_or(initial.len(), |s| s.total);
    check_run(initial, target, params, &options, n + obstacles.len())?;
    let config = BatchConfig {
        dt: options.dt,
        collision_radius: options.collision_radius,
        enclose_tolerance: options.enclose_tolerance,
        search: options.search,
        target_motion: options.target_motion,
        target_feedforward: options.target_feedforward,
        schedule,
        sensing: options.sensing,
        actuator_tau: options.actuator_tau,
        ..BatchConfig::analytic(1, n, params)
    };
    let mut sim = BatchSim::new(config)?;
    sim.seed_env(0, options.seed, 0)?;
    // After seeding: a schedule draws its joiners from the stream its caller hands in.
    if let Some(rng) = rng {
        sim.set_rng(0, rng);
    }
    sim.reset_env(0, initial, target)?;
    sim.set_obstacles(0, obstacles)?;
    let steps = options.steps;
    let mut traj = Trajectory::empty(n, steps, options.dt, params.radius, obstacles, &sim);
    let cell = params.sensing_range.max(options.collision_radius);
    let record_sample = |sim: &mut BatchSim, traj: &mut Trajectory| {
        let world = sim.world(0);
        let t = world.target();
        traj.target_states.extend_from_slice(&[t.x, t.y]);
        for i in 0..n {
            let s = world.state(i);
            traj.states.extend_from_slice(&[s.x, s.y, s.heading]);
            let rel = Relative::new(&s, &t);
            traj.range_error.push(rel.range_error(params.radius));
            traj.los_angle.push(rel.los);
            traj.bearing.push(rel.bearing);
        }
        traj.active.extend_from_slice(world.active());
        traj.min_distance.push(sim.min_pair_distance(0, cell));
        let world = sim.world(0);
        for o in world.obstacles() {
            let disc = o.at(world.time());
            traj.obstacles.extend_from_slice(&[disc.x, disc.y]);
        }
    };
    record_sample(&mut sim, &mut traj);
    let chunk = (CHUNK_PURSUER_STEPS / n).max(1);
    for k in 0..steps {
        if k > 0 && k % chunk == 0 {
            between_chunks(k)?;
        }
        sim.step(None, 1)?;
        let world = sim.world(0);
        traj.accel.extend_from_slice(world.accel());
        traj.sliding.extend_from_slice(world.sliding());
        traj.nearest
            .extend(world.nearest().iter().map(|c| c.map_or(-1, i64::from)));
        record_sample(&mut sim, &mut traj);
    }
    traj.agents = sim.world(0).metrics().to_vec();
    traj.summary = sim.summary(0);
    Ok(traj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use std::f64::consts::FRAC_PI_2;

    /// The recorded bearing is sigma_i of the recorded state: pi/2 for the paper-join pursuers
    /// that start on the circle heading clockwise along it, and chi_i - theta_iT throughout.
    #[test]
    fn records_the_bearing_of_each_sample() {
        let s = Scenario::builtin("paper-join").unwrap();
        let traj = simulate(
            &s.initial_states(0),
            s.target,
            s.params,
            SimOptions::steps(200),
        )
        .unwrap();
        assert_eq!(traj.bearing.len(), 201 * traj.n);
        for i in 0..4 {
            assert!((traj.bearing[i] - FRAC_PI_2).abs() < 1e-12);
        }
        for (k, sigma) in traj.bearing.iter().enumerate() {
            let state = PursuerState {
                x: traj.states[3 * k],
                y: traj.states[3 * k + 1],
                heading: traj.states[3 * k + 2],
            };
            assert_eq!(*sigma, Relative::new(&state, &traj.target).bearing);
        }
    }

    #[test]
    fn chunks_are_reported_and_do_not_change_the_run() {
        let s = Scenario::builtin("paper-six").unwrap();
        let initial = s.initial_states(0);
        let options = SimOptions::steps(30_000);
        let plain = simulate(&initial, s.target, s.params, options.clone()).unwrap();
        let mut calls = vec![];
        let chunked = simulate_with(&initial, s.target, s.params, options.clone(), &[], |done| {
            calls.push(done);
            Ok(())
        })
        .unwrap();
        assert_eq!(plain.states, chunked.states);
        assert_eq!(plain.summary, chunked.summary);
        let chunk = CHUNK_PURSUER_STEPS / 6;
        assert_eq!(
            calls,
            (1..)
                .map(|c| c * chunk)
                .take_while(|&k| k < 30_000)
                .collect::<Vec<_>>()
        );
        let stopped = simulate_with(&initial, s.target, s.params, options, &[], |done| {
            Err(EncircleError::Interrupted { done })
        });
        assert_eq!(
            stopped.unwrap_err(),
            EncircleError::Interrupted { done: chunk }
        );
    }

    #[test]
    fn oversized_or_empty_runs_are_refused_before_allocating() {
        let s = Scenario::builtin("paper-six").unwrap();
        let initial = s.initial_states(0);
        for steps in [1_000_000_000, 1 << 63, usize::MAX] {
            let err = simulate(&initial, s.target, s.params, SimOptions::steps(steps));
            assert!(
                matches!(err, Err(EncircleError::TooLarge { .. })),
                "{err:?}"
            );
        }
        let err = simulate(&initial, s.target, s.params, SimOptions::steps(0)).unwrap_err();
        assert!(err.to_string().contains("`steps` = 0"), "{err}");
        let far = SimOptions {
            dt: 1e308,
            ..SimOptions::steps(1)
        };
        let err = simulate(&initial, s.target, s.params, far).unwrap_err();
        assert!(err.to_string().contains("`dt` = 1e308"), "{err}");
    }
}
