//! [`BatchSim`]: E worlds stepped together, on rayon's threads when the call's work is worth
//! it ([`run_in_parallel`]); the results do not depend on the threads.

use super::World;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{require_len, EncircleError, Result};
use crate::geometry::kinematics::{PursuerState, TargetState};
use crate::laws::control::check_actions;
use crate::laws::guidance::GuidanceLaw;
use crate::metrics::{summarize, EpisodeSummary};
use crate::perturbations::obstacles::{Obstacle, MAX_OBSTACLES};
use crate::perturbations::sensing::sensing_rng;
use crate::scenario::{env_rng, Scenario};
use crate::world::settings::Settings;

/// E environments stepped together.
#[derive(Debug)]
pub struct BatchSim {
    settings: Settings,
    /// Worker threads; 0 uses rayon's global pool.
    threads: usize,
    law: Box<dyn GuidanceLaw>,
    pub(super) worlds: Vec<World>,
    pool: Option<rayon::ThreadPool>,
    /// The actions of analytic-only batches stepped with `None`.
    zeros: Vec<f64>,
    /// Width of the neighbour-search cells [m], see [`Settings::search_cell`].
    cell: f64,
}

impl BatchSim {
    /// `num_envs` (>= 1) environments stepping under `settings` on `threads` worker threads
    /// (0: rayon's global pool); allocates every buffer, after checking its size.
    /// Environments start at the origin and must be reset before they are stepped; their
    /// random streams are seeded with 0.
    pub fn new(num_envs: usize, settings: Settings, threads: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(EncircleError::invalid("num_envs", 0, "must be >= 1"));
        }
        let n = settings.num_pursuers();
        crate::limits::check_batch(num_envs, n, threads)?;
        let law = settings.law.build(*settings.params())?;
        let features = &settings.scenario.features;
        if !features.sensing.is_exact() {
            crate::limits::check_memory(
                &format!("the sensing state of {num_envs} environments of {n} pursuers"),
                features
                    .sensing
                    .bytes_per_world(n)
                    .and_then(|b| b.checked_mul(num_envs as u128)),
            )?;
        }
        let worlds = (0..num_envs)
            .map(|e| {
                World::new(
                    n,
                    settings.search,
                    e as u64,
                    &features.sensing,
                    settings.schedule.as_ref(),
                )
            })
            .collect();
        let pool = match threads {
            0 => None,
            t => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| EncircleError::invalid("threads", t, &e.to_string()))?,
            ),
        };
        Ok(Self {
            cell: settings.search_cell(),
            settings,
            threads,
            law,
            worlds,
            pool,
            zeros: vec![0.0; n],
        })
    }

    /// The settings every environment steps under.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.worlds.len()
    }
    /// Pursuers per environment.
    pub fn num_pursuers(&self) -> usize {
        self.settings.num_pursuers()
    }
    /// Environment `e`.
    pub fn world(&self, e: usize) -> &World {
        &self.worlds[e]
    }
    /// All environments.
    pub fn worlds(&self) -> &[World] {
        &self.worlds
    }

    fn check_env(&self, e: usize) -> Result<()> {
        if e < self.worlds.len() {
            Ok(())
        } else {
            Err(EncircleError::invalid(
                "env",
                e,
                &format!("must be < num_envs = {}", self.worlds.len()),
            ))
        }
    }

    /// Deserialised worlds made ready to replace this batch's ([`BatchSim::replace_worlds`]):
    /// one per environment, each checked and given its buffers (see [`World`]).
    pub(crate) fn restored_worlds(&self, worlds: Vec<World>) -> Result<Vec<World>> {
        if worlds.len() != self.worlds.len() {
            return Err(EncircleError::snapshot(format!(
                "corrupt: {} worlds for {} environments",
                worlds.len(),
                self.worlds.len()
            )));
        }
        let n = self.num_pursuers();
        worlds
            .into_iter()
            .map(|w| {
                w.restored(
                    n,
                    self.settings.search,
                    self.cell,
                    self.settings.schedule.as_ref(),
                    &self.settings.scenario.features.sensing,
                )
            })
            .collect()
    }

    /// Replaces every world with `worlds` from [`BatchSim::restored_worlds`].
    pub(crate) fn replace_worlds(&mut self, worlds: Vec<World>) {
        self.worlds = worlds;
    }

    /// Re-seeds environment `e`'s random streams (initial conditions, sensing) to
    /// `(seed, stream)`.
    pub fn seed_env(&mut self, e: usize, seed: u64, stream: u64) -> Result<()> {
        self.check_env(e)?;
        self.worlds[e].rng = env_rng(seed, stream);
        if let Some(p) = &mut self.worlds[e].perception {
            p.seed(sensing_rng(seed, stream));
        }
        Ok(())
    }

    /// Sets environment `e`'s random stream (`e` < num_envs).
    pub(crate) fn set_rng(&mut self, e: usize, rng: ChaCha8Rng) {
        self.worlds[e].rng = rng;
    }

    /// Starts a new episode in environment `e` from explicit states: n of them, or with a
    /// schedule those present at the start ([`Settings::initial_pursuers`]).
    pub fn reset_env(
        &mut self,
        e: usize,
        states: &[PursuerState],
        target: TargetState,
    ) -> Result<()> {
        self.check_env(e)?;
        let initial = self.settings.initial_pursuers();
        require_len("states", states.len(), initial, &format!("({initial}, 3)"))?;
        for (k, s) in states.iter().enumerate() {
            crate::error::require_finite(&format!("states[{k}]"), &[s.x, s.y, s.heading])?;
        }
        crate::error::require_finite("target", &[target.x, target.y, target.vx, target.vy])?;
        let set = &self.settings;
        let motion = set.scenario.features.target_motion.as_ref();
        let (p, schedule) = (set.params(), set.schedule.as_ref());
        self.worlds[e].reset(states, target, motion, p, schedule);
        Ok(())
    }

    /// Replaces environment `e`'s obstacles by `obstacles` (each checked, at most
    /// [`MAX_OBSTACLES`]); they keep moving from their positions at the world's time. A reset
    /// from explicit states keeps them, a reset from a scenario draws the scenario's.
    pub fn set_obstacles(&mut self, e: usize, obstacles: &[Obstacle]) -> Result<()> {
        self.check_env(e)?;
        if obstacles.len() > MAX_OBSTACLES {
            return Err(EncircleError::invalid(
                "obstacles",
                format!("{} entries", obstacles.len()),
                &format!("must hold at most {MAX_OBSTACLES} obstacles"),
            ));
        }
        for (k, o) in obstacles.iter().enumerate() {
            o.validate(&format!("obstacles[{k}]"))?;
        }
        let world = &mut self.worlds[e];
        world.obstacles.clear();
        world.obstacles.extend_from_slice(obstacles);
        world.sensed = false;
        Ok(())
    }

    /// Starts a new episode in environment `e` from `scenario`, drawing from `e`'s stream.
    /// Allocation-free: the states are drawn straight into the environment's buffers.
    pub fn reset_env_from(&mut self, e: usize, scenario: &Scenario) -> Result<()> {
        self.check_env(e)?;
        let n = self.settings.initial_pursuers();
        if scenario.num_pursuers() != n {
            return Err(EncircleError::invalid(
                "scenario",
                &scenario.name,
                &format!(
                    "has {} pursuers, the batch {n} at the start",
                    scenario.num_pursuers()
                ),
            ));
        }
        let (worlds, stepper, _) = self.split_mut();
        worlds[e].restart(scenario, &stepper);
        Ok(())
    }

    /// Deactivates pursuer `i` of environment `e`: it stops moving and is no longer anyone's
    /// neighbour until the environment is reset.
    pub fn deactivate(&mut self, e: usize, i: usize) -> Result<()> {
        self.check_env(e)?;
        if i >= self.num_pursuers() {
            return Err(EncircleError::invalid(
                "pursuer",
                i,
                &format!("must be < n_pursuers = {}", self.num_pursuers()),
            ));
        }
        self.worlds[e].deactivate(i);
        Ok(())
    }

    /// Advances every environment by `substeps` physics steps, holding `actions` (E x n
    /// entries in [-1, 1], environment-major) throughout. Analytic pursuers ignore their
    /// action; `None` is allowed when every pursuer is analytic.
    pub fn step(&mut self, actions: Option<&[f64]>, substeps: usize) -> Result<()> {
        let n = self.num_pursuers();
        let envs = self.worlds.len();
        match actions {
            Some(actions) => {
                require_len(
                    "actions",
                    actions.len(),
                    envs * n,
                    &format!("({envs}, {n})"),
                )?;
                check_actions(actions, &self.settings.control, None)?;
            }
            None => {
                if let Some(i) = self.settings.control.iter().position(|c| c.uses_action()) {
                    return Err(EncircleError::invalid(
                        "actions",
                        "None",
                        &format!("pursuer {i} is not analytic and needs an action"),
                    ));
                }
            }
        }
        let parallel = self.parallel(substeps);
        let (worlds, stepper, pool) = self.split_mut();
        let zeros = &stepper.zeros;
        let work = |(e, world): (usize, &mut World)| {
            let a = actions.map_or(&zeros[..], |all| &all[e * n..(e + 1) * n]);
            world.advance(&stepper, a, substeps);
        };
        for_each_world(worlds, pool.filter(|_| parallel), work);
        Ok(())
    }

    /// Whether a call that takes `substeps` physics steps in every environment is worth
    /// spreading over threads (see [`run_in_parallel`]).
    pub fn parallel(&self, substeps: usize) -> bool {
        run_in_parallel(
            self.worlds.len(),
            self.num_pursuers(),
            substeps,
            self.threads,
        )
    }

    /// The worlds for writing, with what stepping them needs, and the thread pool to use:
    /// how the RL layer runs its own pass over the environments.
    pub(crate) fn split_mut(&mut self) -> (&mut [World], Stepper<'_>, Option<Pool<'_>>) {
        let stepper = Stepper {
            law: &*self.law,
            set: &self.settings,
            cell: self.cell,
            zeros: &self.zeros,
        };
        let pool = match (self.threads, &self.pool) {
            (1, _) => None,
            (_, Some(pool)) => Some(Pool::Own(pool)),
            (_, None) => Some(Pool::Global),
        };
        (&mut self.worlds, stepper, pool)
    }

    /// The smallest pairwise distance in environment `e` now [m]; see [`World::min_pair_distance`].
    pub fn min_pair_distance(&mut self, e: usize, cell: f64) -> f64 {
        self.worlds[e].min_pair_distance(cell)
    }

    /// Evaluates the law at every environment's current state without moving anything, so
    /// that [`World::law_accel`], [`World::sliding`] and [`World::nearest`] describe the state
    /// the next step starts from (after [`BatchSim::step`] they describe the last step's start).
    pub fn evaluate(&mut self) {
        let parallel = self.parallel(1);
        let (worlds, stepper, pool) = self.split_mut();
        for_each_world(worlds, pool.filter(|_| parallel), |(_, world)| {
            world.evaluate(&stepper)
        });
    }

    /// The episode summary of environment `e` so far.
    /// Joiners that have not entered yet are left out.
    pub fn summary(&self, e: usize) -> EpisodeSummary {
        let w = &self.worlds[e];
        let mut summary = summarize(
            &w.metrics[..w.schedule.entered()],
            w.time,
            self.settings.collision_radius,
            self.settings.enclose_tolerance,
        );
        summary.reenclose_times = w.schedule.reenclose_times().to_vec();
        summary
    }
}

/// What stepping a world needs: the law, the settings and the search cell.
pub(crate) struct Stepper<'a> {
    pub(crate) law: &'a dyn GuidanceLaw,
    pub(crate) set: &'a Settings,
    /// Width of the neighbour-search cells [m] ([`Settings::search_cell`]).
    pub(crate) cell: f64,
    /// The actions of pursuers that take none.
    pub(crate) zeros: &'a [f64],
}

/// The thread pool a parallel pass runs on.
#[derive(Clone, Copy)]
pub(crate) enum Pool<'a> {
    /// The batch's own pool (`threads` > 1).
    Own(&'a rayon::ThreadPool),
    /// rayon's global pool (`threads` = 0).
    Global,
}

impl Pool<'_> {
    /// Runs `f` inside the pool.
    pub(crate) fn install<R: Send>(self, f: impl FnOnce() -> R + Send) -> R {
        match self {
            Self::Own(pool) => pool.install(f),
            Self::Global => f(),
        }
    }
}

/// Fewest agent-steps of one call that are spread over threads. Below it, handing the work
/// to rayon's workers and waking them costs more than it saves, and on a machine with as many
/// threads as cores the spinning workers slow the caller's sequential work down: measured in
/// `BENCHMARKS.md` (the threads section).
pub const PARALLEL_MIN_AGENT_STEPS: usize = 50_000;

/// Whether a call of `envs` environments of `n` pursuers and `substeps` physics steps each
/// runs on several threads: only with more than one environment, `threads` != 1, and at least
/// [`PARALLEL_MIN_AGENT_STEPS`] agent-steps of work. The result is the same either way.
pub fn run_in_parallel(envs: usize, n: usize, substeps: usize, threads: usize) -> bool {
    envs > 1
        && threads != 1
        && envs.saturating_mul(n).saturating_mul(substeps) >= PARALLEL_MIN_AGENT_STEPS
}

/// Runs `work` on every (index, world): on `pool` when given, else in this thread. Worlds are
/// independent, so the result is the same either way.
fn for_each_world<F>(worlds: &mut [World], pool: Option<Pool<'_>>, work: F)
where
    F: Fn((usize, &mut World)) + Send + Sync,
{
    match pool {
        Some(pool) => pool.install(|| worlds.par_iter_mut().enumerate().for_each(work)),
        None => worlds.iter_mut().enumerate().for_each(work),
    }
}
