//! A single recorded run: every state, command and sliding variable, for plots and analysis.
//!
//! [`simulate`] runs one environment of the batched engine under the analytic law and copies
//! its buffers out after each step, so a recorded run and a batched run are the same physics.
//! Its memory is checked against [`crate::limits`] before anything is allocated, and
//! [`simulate_with`] lets the caller stop a long run between chunks of steps.

use crate::error::{number, EncircleError, Result};
use crate::geometry::kinematics::{require_coordinates, PursuerState, TargetState, MAX_COORDINATE};
use crate::geometry::Relative;
use crate::limits;
use crate::metrics::{AgentMetrics, EpisodeSummary};
use crate::perturbations::obstacles::Obstacle;
use crate::world::settings::Settings;
use crate::world::BatchSim;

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

/// Runs the analytic law under `settings` (every pursuer analytic, see
/// [`crate::env::config::EnvConfig::analytic`]) from `initial` for `steps` steps and records
/// everything.
pub fn simulate(
    settings: &Settings,
    initial: &[PursuerState],
    target: TargetState,
    steps: usize,
) -> Result<Trajectory> {
    simulate_with(settings, initial, target, steps, &[], |_| Ok(()))
}

/// [`simulate`] among `obstacles` ([`crate::perturbations::obstacles`], none for an empty slice), calling
/// `between_chunks(steps_done)` after every [`CHUNK_PURSUER_STEPS`] / n steps; an error from
/// it ends the run with that error. The run itself is the same whatever the chunks.
pub fn simulate_with(
    settings: &Settings,
    initial: &[PursuerState],
    target: TargetState,
    steps: usize,
    obstacles: &[Obstacle],
    between_chunks: impl FnMut(usize) -> Result<()>,
) -> Result<Trajectory> {
    let start = Start {
        initial,
        target,
        obstacles,
        seed: 0,
        joiners: None,
    };
    record(settings, start, steps, between_chunks)
}

/// The settings' scenario run for `steps` steps as the RL env's environment 0 after
/// `reset(seed)`: its initial states, then its obstacles, then its joiners drawn from one
/// stream (environment 0's under `seed`, which also seeds the sensing), so that a recorded
/// run and an episode of the env are the same physics.
pub fn simulate_scenario(
    settings: &Settings,
    seed: u64,
    steps: usize,
    between_chunks: impl FnMut(usize) -> Result<()>,
) -> Result<Trajectory> {
    let s = &settings.scenario;
    let mut rng = crate::scenario::env_rng(seed, 0);
    let mut initial = vec![PursuerState::default(); s.num_pursuers()];
    s.fill_initial_states(&mut rng, &mut initial);
    let mut obstacles = Vec::new();
    s.fill_obstacles(&mut rng, &mut obstacles);
    let start = Start {
        initial: &initial,
        target: s.target,
        obstacles: &obstacles,
        seed,
        joiners: settings.schedule.as_ref().map(|_| rng),
    };
    record(settings, start, steps, between_chunks)
}

/// Where a recorded run starts.
struct Start<'a> {
    /// The pursuers present at the start.
    initial: &'a [PursuerState],
    target: TargetState,
    obstacles: &'a [Obstacle],
    /// Seed of the sensing stream (stream 0).
    seed: u64,
    /// The stream the schedule's joiners are drawn from, with a schedule.
    joiners: Option<rand_chacha::ChaCha8Rng>,
}

/// The run's size that is checked before anything is built.
fn check_shape(initial: &[PursuerState], steps: usize) -> Result<()> {
    if steps == 0 {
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
fn check_run(settings: &Settings, start: &Start<'_>, steps: usize, bodies: usize) -> Result<()> {
    let (params, dt) = (settings.params(), settings.dt());
    let features = &settings.scenario.features;
    // An obstacle's samples take less room than a pursuer's.
    let sensing = if features.sensing.is_exact() {
        Some(0)
    } else {
        features.sensing.bytes_per_world(bodies)
    };
    limits::check_trajectory(steps, bodies, sensing.unwrap_or(u128::MAX))?;
    for (k, s) in start.initial.iter().enumerate() {
        require_coordinates(&format!("states[{k}]"), &[s.x, s.y])?;
    }
    let target = start.target;
    require_coordinates("target", &[target.x, target.y])?;
    // Everything stays finite when nothing can travel further than the coordinates allow.
    // A target motion is slower than the pursuers (`TargetMotion::validate`).
    let target_speed = match features.target_motion {
        Some(_) => params.speed,
        None => target.vx.hypot(target.vy),
    };
    let travel = (params.speed + target_speed) * dt * steps as f64;
    if travel.is_nan() || travel > MAX_COORDINATE {
        return Err(EncircleError::invalid(
            "dt",
            number(dt),
            &format!(
                "{} steps of it at {} m/s cover {} m, more than {MAX_COORDINATE:e} m",
                steps,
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

/// Records a run under `settings` from `start`: `start.initial` holds the pursuers present at
/// the start, and the trajectory all of them, the schedule's joiners included (parked on the
/// target, inactive, until they join).
fn record(
    settings: &Settings,
    start: Start<'_>,
    steps: usize,
    mut between_chunks: impl FnMut(usize) -> Result<()>,
) -> Result<Trajectory> {
    check_shape(start.initial, steps)?;
    let initial = settings.initial_pursuers();
    if start.initial.len() != initial {
        return Err(EncircleError::invalid(
            "states",
            format!("{} pursuers", start.initial.len()),
            &format!("the run starts with {initial}"),
        ));
    }
    let n = settings.num_pursuers();
    check_run(settings, &start, steps, n + start.obstacles.len())?;
    let mut sim = BatchSim::new(1, settings.clone(), 0)?;
    sim.seed_env(0, start.seed, 0)?;
    // After seeding: a schedule draws its joiners from the stream its caller hands in.
    if let Some(rng) = start.joiners {
        sim.set_rng(0, rng);
    }
    sim.reset_env(0, start.initial, start.target)?;
    sim.set_obstacles(0, start.obstacles)?;
    let (params, dt) = (*settings.params(), settings.dt());
    let mut traj = Trajectory::empty(n, steps, dt, params.radius, start.obstacles, &sim);
    let cell = params.sensing_range.max(settings.collision_radius);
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
    use crate::env::config::EnvConfig;
    use crate::scenario::Scenario;

    /// The scenario's pursuers under the analytic law with the scenario's parameters.
    fn analytic(s: &Scenario) -> Settings {
        EnvConfig::analytic(s.num_pursuers(), s.params)
            .resolve_settings()
            .unwrap()
    }
    use std::f64::consts::FRAC_PI_2;

    /// The recorded bearing is sigma_i of the recorded state: pi/2 for the paper-join pursuers
    /// that start on the circle heading clockwise along it, and chi_i - theta_iT throughout.
    #[test]
    fn records_the_bearing_of_each_sample() {
        let s = Scenario::builtin("paper-join").unwrap();
        let traj = simulate(&analytic(&s), &s.initial_states(0), s.target, 200).unwrap();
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
        let settings = analytic(&s);
        let plain = simulate(&settings, &initial, s.target, 30_000).unwrap();
        let mut calls = vec![];
        let chunked = simulate_with(&settings, &initial, s.target, 30_000, &[], |done| {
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
        let stopped = simulate_with(&settings, &initial, s.target, 30_000, &[], |done| {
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
        let (settings, initial) = (analytic(&s), s.initial_states(0));
        for steps in [1_000_000_000, 1 << 63, usize::MAX] {
            let err = simulate(&settings, &initial, s.target, steps);
            assert!(
                matches!(err, Err(EncircleError::TooLarge { .. })),
                "{err:?}"
            );
        }
        let err = simulate(&settings, &initial, s.target, 0).unwrap_err();
        assert!(err.to_string().contains("`steps` = 0"), "{err}");
        let mut far = settings.clone();
        far.scenario.dt = 1e308;
        let err = simulate(&far, &initial, s.target, 1).unwrap_err();
        assert!(err.to_string().contains("`dt` = 1e308"), "{err}");
    }
}
