//! The reinforcement-learning layer over the batched simulator: decisions, observations,
//! rewards and episode ends for E environments of n pursuers.
//!
//! A decision holds each learned action for `substeps` physics steps while the guidance law is
//! evaluated at every physics step. After the decision every pursuer still in its episode gets
//! an observation, a reward ([`crate::env::reward`]) and its termination and truncation flags;
//! environments whose pursuers are all done, with no join of the schedule pending
//! ([`crate::perturbations::schedule`]: a joiner enters the episode with the outputs of the decision it joins
//! in, a leaver is terminated in the decision it leaves in), are reset in the same call when
//! [`AutoReset::SameStep`] is chosen (their last observations go to [`Outputs::final_obs`]).
//!
//! The outputs are written straight into caller-owned buffers ([`Outputs`]): the Python
//! binding hands in its numpy arrays, so a step copies nothing. [`OutputBuffers`] owns a set
//! for Rust callers.
//!
//! **Observation** (float32, [`obs_dim`] = 8 + 5 k, plus 2 with `observe_target_velocity`;
//! relative information only):
//!
//! | index | value | why |
//! |---|---|---|
//! | 0 | e_i / r_d, clamped to +-[`OBS_RANGE_LIMIT`] | distance to the desired circle |
//! | 1, 2 | cos sigma_i, sin sigma_i | bearing to the target without the wrap at +-pi |
//! | 3 | 1 if a nearest colliding pursuer exists, else 0 | the law's delta_i |
//! | 4 | d_ij / r_s | its radial separation (0 when absent) |
//! | 5 | psi_ij / pi | its angular spacing (0 when absent) |
//! | 6 | r_ij / r_s | its distance (0 when absent) |
//! | 7 | a_law / a_max | the law's command for the coming step, which a residual corrects |
//! | 8 + 5m .. | mask, x / r_s, y / r_s, cos dchi, sin dchi | the m-th nearest pursuer or obstacle within r_s in the pursuer's own frame (x ahead, y to the left), nearest first; zeros and mask 0 beyond the count |
//! | 8 + 5k, 9 + 5k | u_x / v, u_y / v, each clamped to +-1 | only with `observe_target_velocity`: the target's velocity in the pursuer's own frame (x ahead, y to the left), what a pursuer that knows it senses |
//!
//! An obstacle ([`crate::perturbations::obstacles`]) fills a neighbour slot like a pursuer: its position is
//! the nearest point of its disc (the pursuer itself when inside), sensed when that point is
//! within r_s and ranked by its distance among the pursuers, and dchi is the direction of its
//! velocity (0, the x axis, for a resting disc) less the pursuer's heading. A pursuer at that
//! point would be as close to collision as the disc is, so obs_dim and the meaning of a slot
//! do not change; the law's entries 3 to 7 know nothing of obstacles.
//!
//! Everything about the target and the other pursuers is what the pursuer senses: the truth by
//! default, else with the noise, dropout and delay of [`crate::perturbations::sensing`] (the same picture the
//! law uses). Rewards are computed from the true state.
//!
//! **Snapshots.** [`EnvBatch::snapshot`] turns the batch mid-episode into versioned bytes and
//! [`EnvBatch::restore`] puts a batch of the same configuration back into that state, so that
//! it steps to the same bits as the original ([`snapshot`] says what is kept and checked).
//!
//! The wing's files: [`config`] (the one schema, [`config::EnvConfig`], and its resolution),
//! [`episode`] (the episode's rules), [`reward`], `outputs.rs` (the outputs declared once),
//! [`snapshot`], and this file ([`EnvBatch`], observations).

pub mod config;
pub mod episode;
pub mod reward;

use crate::env::config::{AutoReset, EnvConfig, RunOptions};
use crate::env::episode::{CollisionPolicy, Episode};
use crate::env::reward::DecisionOutcome;
use crate::error::{require_len, EncircleError, Result};
use crate::laws::control::check_actions;
use crate::metrics::EpisodeSummary;
use crate::trajectory::CHUNK_PURSUER_STEPS;
use crate::world::settings::{MetricsMode, Settings};
use crate::world::{BatchSim, Stepper, World};

mod observation;
mod outputs;
pub mod snapshot;
use observation::write_observations;
pub use observation::{obs_dim, OBS_RANGE_LIMIT, TARGET_VELOCITY_ENTRIES};
pub use outputs::{
    EnvOutputs, OutputBuffers, OutputRole, OutputShape, OutputSpec, Outputs, OUTPUTS,
};
pub use snapshot::{SnapshotSetup, SNAPSHOT_VERSION};

impl OutputBuffers {
    /// Buffers for `env`'s shapes.
    pub fn for_env(env: &EnvBatch) -> Self {
        Self::new(env.num_envs(), env.num_pursuers(), env.obs_dim())
    }
}

/// One environment's world, state and outputs: what its share of a pass touches.
struct Slot<'a> {
    world: &'a mut World,
    alive: &'a mut [bool],
    elapsed: &'a mut u32,
    actions: &'a [f64],
    effort_before: &'a mut [f64],
    out: EnvOutputs<'a>,
}

/// Physics steps of a decision, counted from its start.
type Steps = std::ops::Range<usize>;

/// Every environment's [`Slot`], in order: one zip over the world list, the batch's state and
/// the outputs' shares ([`Outputs::per_env`]), written once for both the sequential iterators
/// and rayon's (the method names are the only difference).
macro_rules! slots {
    ($iter_mut:ident, $chunks:ident, $chunks_mut:ident, $per_env:ident, $worlds:expr,
     $alive:expr, $elapsed:expr, $actions:expr, $effort:expr, $out:expr, $n:expr, $d:expr) => {
        $worlds
            .$iter_mut()
            .zip($alive.$chunks_mut($n))
            .zip($elapsed.$iter_mut())
            .zip($actions.$chunks($n))
            .zip($effort.$chunks_mut($n))
            .zip($out.$per_env($n, $d))
            .map(
                |(((((world, alive), elapsed), actions), effort_before), out)| Slot {
                    world,
                    alive,
                    elapsed,
                    actions,
                    effort_before,
                    out,
                },
            )
    };
}
impl Slot<'_> {
    /// A new episode from the world's random stream, with fresh observations.
    fn begin_episode(self, st: &Stepper<'_>, ep: &Episode) {
        self.world.restart(&st.set.scenario, st);
        // The schedule's joiners are not in the episode until they join.
        self.alive.copy_from_slice(self.world.active());
        self.out.alive.copy_from_slice(self.alive);
        *self.elapsed = 0;
        *self.out.reset_done = true;
        write_observations(self.world, st.set.params(), ep.observation, self.out.obs);
        self.out.law_accel.copy_from_slice(self.world.law_accel());
    }

    /// Physics steps `steps` of one decision of this environment; after the last, rewards,
    /// episode ends, observations, and with same-step `autoreset` the next episode's start.
    fn decide(mut self, st: &Stepper<'_>, ep: &Episode, autoreset: bool, steps: Steps) {
        if steps.start == 0 {
            for (before, m) in self.effort_before.iter_mut().zip(self.world.metrics()) {
                *before = m.effort_l2;
            }
        }
        let last = steps.end == ep.substeps;
        self.world.decide(st, self.actions, steps, ep.substeps);
        if !last {
            return;
        }
        let entered = self.world.entered_before_decision();
        *self.out.reset_done = false;
        *self.elapsed += 1;
        self.finish(st.set, ep, entered);
        self.out.alive.copy_from_slice(self.alive);
        self.out.accel.copy_from_slice(self.world.accel());
        self.out.saturated.copy_from_slice(self.world.saturated());
        self.out.law_accel.copy_from_slice(self.world.law_accel());
        write_observations(self.world, st.set.params(), ep.observation, self.out.obs);
        for (i, &terminated) in self.out.terminated.iter().enumerate() {
            if terminated {
                self.world.deactivate(i);
            }
        }
        let pending = self
            .world
            .schedule()
            .joins_pending(st.set.schedule.as_ref());
        let over = !self.alive.iter().any(|&a| a) && !pending;
        if autoreset && over {
            self.out.final_obs.copy_from_slice(self.out.obs);
            // The finished decision's rewards and flags stay; only the episode restarts.
            self.begin_episode(st, ep);
        }
    }

    /// Rewards, collisions and episode ends of the environment's pursuers; `entered` were in
    /// the scene before the decision, so the schedule's joiners from there on joined in it.
    fn finish(&mut self, set: &Settings, ep: &Episode, entered: usize) {
        let world = &*self.world;
        let p = set.params();
        let a2 = p.accel_max * p.accel_max;
        let truncating = *self.elapsed >= ep.max_steps;
        let mut any_collision = false;
        for i in 0..self.alive.len() {
            self.out.min_distance[i] = world.step_min_distance()[i];
            self.out.collided[i] = self.alive[i]
                && (self.out.min_distance[i] < set.collision_radius
                    || world.step_obstacle_hit()[i]);
            any_collision |= self.out.collided[i];
        }
        for i in 0..self.alive.len() {
            if !self.alive[i] {
                self.out.rewards[i] = 0.0;
                self.out.terminated[i] = false;
                // A joiner enters the episode with this decision's outputs (and leaves it at
                // once if the episode truncates now).
                let joined = i >= entered && world.active()[i];
                self.out.truncated[i] = joined && truncating;
                self.alive[i] = joined && !truncating;
                continue;
            }
            let outcome = DecisionOutcome {
                abs_range_error: world.relative()[i].range_error(p.radius).abs(),
                radius: p.radius,
                collided: self.out.collided[i],
                mean_sq_accel: (world.metrics()[i].effort_l2 - self.effort_before[i])
                    / (ep.substeps as f64 * set.dt())
                    / a2,
                min_distance: self.out.min_distance[i],
            };
            self.out.rewards[i] = ep.reward.reward(&outcome) as f32;
            // A pursuer that the schedule removed in this decision is terminated too.
            let left = !world.active()[i];
            self.out.terminated[i] = left
                || match ep.on_collision {
                    CollisionPolicy::Terminate => self.out.collided[i],
                    CollisionPolicy::EndEpisode => any_collision,
                    CollisionPolicy::Penalize => false,
                };
            self.out.truncated[i] = truncating && !self.out.terminated[i];
            self.alive[i] = !(self.out.terminated[i] || self.out.truncated[i]);
        }
    }
}

/// E environments as an RL environment.
#[derive(Debug)]
pub struct EnvBatch {
    sim: BatchSim,
    config: EnvConfig,
    episode: Episode,
    options: RunOptions,
    /// (E, n) in the current episode.
    alive: Vec<bool>,
    /// (E,) decisions taken in the current episode.
    elapsed: Vec<u32>,
    actions: Vec<f64>,
    effort_before: Vec<f64>,
    /// (E,) whether an interrupted [`EnvBatch::step_with`] left the environment in the middle
    /// of a decision (cleared by its reset).
    unfinished: Vec<bool>,
}

impl EnvBatch {
    /// `num_envs` environments of `config`; validates it and allocates every buffer. Call
    /// [`EnvBatch::reset`] before stepping.
    pub fn new(num_envs: usize, config: EnvConfig, options: RunOptions) -> Result<Self> {
        let (settings, episode) = config.resolve()?;
        let cells = num_envs * settings.num_pursuers();
        let sim = BatchSim::new(num_envs, settings, options.threads)?;
        Ok(Self {
            sim,
            config,
            episode,
            options,
            alive: vec![false; cells],
            elapsed: vec![0; num_envs],
            actions: vec![0.0; cells],
            effort_before: vec![0.0; cells],
            unfinished: vec![false; num_envs],
        })
    }

    /// The configuration as given.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }
    /// The settings every step reads: the scenario that runs, the law, the control modes.
    pub fn settings(&self) -> &Settings {
        self.sim.settings()
    }
    /// The episode's rules: decisions, rewards, episode ends, observations.
    pub fn episode(&self) -> &Episode {
        &self.episode
    }
    /// How the batch runs.
    pub fn options(&self) -> RunOptions {
        self.options
    }
    /// The simulator underneath (read-only).
    pub fn sim(&self) -> &BatchSim {
        &self.sim
    }
    /// Number of environments E.
    pub fn num_envs(&self) -> usize {
        self.sim.num_envs()
    }
    /// Pursuers per environment n.
    pub fn num_pursuers(&self) -> usize {
        self.sim.num_pursuers()
    }
    /// Observation length per pursuer.
    pub fn obs_dim(&self) -> usize {
        obs_dim(self.config.neighbours)
            + if self.config.observe_target_velocity {
                TARGET_VELOCITY_ENTRIES
            } else {
                0
            }
    }
    /// (E, n) whether each pursuer is in its current episode.
    pub fn alive(&self) -> &[bool] {
        &self.alive
    }
    /// (E,) decisions taken in each environment's current episode.
    pub fn elapsed(&self) -> &[u32] {
        &self.elapsed
    }

    /// Checks that `out` has this batch's shapes.
    pub fn check_outputs(&self, out: &Outputs<'_>) -> Result<()> {
        out.check_shapes(self.num_envs(), self.num_pursuers(), self.obs_dim())
    }

    fn check_env(&self, e: usize) -> Result<()> {
        if e < self.num_envs() {
            Ok(())
        } else {
            Err(EncircleError::invalid(
                "env",
                e,
                &format!("must be < num_envs = {}", self.num_envs()),
            ))
        }
    }

    /// Resets environment `e`; with `seed`, its random stream is first set to `(seed, stream)`.
    pub fn reset_env(
        &mut self,
        e: usize,
        seed: Option<(u64, u64)>,
        out: &mut Outputs<'_>,
    ) -> Result<()> {
        self.check_env(e)?;
        self.check_outputs(out)?;
        if let Some((seed, stream)) = seed {
            self.sim.seed_env(e, seed, stream)?;
        }
        self.unfinished[e] = false;
        let (n, d) = (self.num_pursuers(), self.obs_dim());
        let agents = e * n..(e + 1) * n;
        let mut env_out = out.env(e, n, d);
        // What the last decision wrote goes back to its initial value; the start writes the rest.
        env_out.clear();
        let (worlds, stepper, _) = self.sim.split_mut();
        Slot {
            world: &mut worlds[e],
            alive: &mut self.alive[agents.clone()],
            elapsed: &mut self.elapsed[e],
            actions: &self.actions[agents.clone()],
            effort_before: &mut self.effort_before[agents],
            out: env_out,
        }
        .begin_episode(&stepper, &self.episode);
        Ok(())
    }

    /// Resets every environment: with `seed`, environment e's stream becomes `(seed, e)`.
    pub fn reset(&mut self, seed: Option<u64>, out: &mut Outputs<'_>) -> Result<()> {
        for e in 0..self.num_envs() {
            self.reset_env(e, seed.map(|s| (s, e as u64)), out)?;
        }
        Ok(())
    }

    /// One decision for every environment. `actions` holds E x n values, checked by
    /// [`check_actions`] (finite and in [-1, 1] where they are used); `None` means all zeros.
    ///
    /// Each environment is advanced, rewarded, observed and (with same-step autoreset)
    /// restarted in one pass, on several threads when the call's work is worth it
    /// ([`crate::world::run_in_parallel`]); the results do not depend on it.
    pub fn step(&mut self, actions: Option<&[f64]>, out: &mut Outputs<'_>) -> Result<()> {
        self.step_with(actions, out, &mut |_| Ok(()))
    }

    /// [`EnvBatch::step`], calling `between_chunks(physics_steps_done)` after every chunk of
    /// physics steps of about [`CHUNK_PURSUER_STEPS`] pursuer-steps over the batch (a decision
    /// within one chunk makes no call); an error from it ends the call with that error, and
    /// leaves every environment in the middle of the decision, refusing to step or snapshot
    /// until it is reset. The results do not depend on the chunks.
    pub fn step_with(
        &mut self,
        actions: Option<&[f64]>,
        out: &mut Outputs<'_>,
        between_chunks: &mut dyn FnMut(usize) -> Result<()>,
    ) -> Result<()> {
        self.check_finished()?;
        self.check_outputs(out)?;
        self.take_actions(actions)?;
        let substeps = self.episode.substeps;
        let cells = (self.num_envs() * self.num_pursuers()).max(1);
        let chunk = (CHUNK_PURSUER_STEPS / cells).max(1);
        let mut done = 0;
        while done < substeps {
            if done > 0 {
                if let Err(err) = between_chunks(done) {
                    self.unfinished.fill(true);
                    return Err(err);
                }
            }
            let end = substeps.min(done + chunk);
            self.decide(done..end, out);
            done = end;
        }
        Ok(())
    }

    /// Errors if an interrupted step left an environment in the middle of a decision.
    pub(crate) fn check_finished(&self) -> Result<()> {
        match self.unfinished.iter().position(|&u| u) {
            Some(env) => Err(EncircleError::Unfinished { env }),
            None => Ok(()),
        }
    }

    /// Checks `actions` and copies those that are used into the batch's action buffer.
    fn take_actions(&mut self, actions: Option<&[f64]>) -> Result<()> {
        let (envs, n) = (self.num_envs(), self.num_pursuers());
        match actions {
            Some(a) => {
                require_len("actions", a.len(), envs * n, &format!("({envs}, {n})"))?;
                let control = &self.sim.settings().control;
                check_actions(a, control, Some(&self.alive))?;
                for (k, (slot, &value)) in self.actions.iter_mut().zip(a).enumerate() {
                    let used = self.alive[k] && control[k % n].uses_action();
                    *slot = if used { value } else { 0.0 };
                }
            }
            None => self.actions.fill(0.0),
        }
        Ok(())
    }

    /// Physics steps `steps` of the decision in every environment, and after the last the
    /// rest of the decision: one pass over the environments.
    fn decide(&mut self, steps: std::ops::Range<usize>, out: &mut Outputs<'_>) {
        let (n, d) = (self.num_pursuers(), self.obs_dim());
        let parallel = self.sim.parallel(self.episode.substeps);
        let autoreset = self.options.autoreset == AutoReset::SameStep;
        let (worlds, stepper, pool) = self.sim.split_mut();
        let episode = &self.episode;
        let (alive, elapsed) = (&mut self.alive, &mut self.elapsed);
        let (actions, effort_before) = (&self.actions, &mut self.effort_before);
        match pool.filter(|_| parallel) {
            Some(pool) => pool.install(|| {
                use rayon::prelude::*;
                slots!(
                    par_iter_mut,
                    par_chunks,
                    par_chunks_mut,
                    par_per_env,
                    worlds,
                    alive,
                    elapsed,
                    actions,
                    effort_before,
                    out,
                    n,
                    d
                )
                .for_each(|slot| slot.decide(&stepper, episode, autoreset, steps.clone()));
            }),
            None => slots!(
                iter_mut,
                chunks,
                chunks_mut,
                per_env,
                worlds,
                alive,
                elapsed,
                actions,
                effort_before,
                out,
                n,
                d
            )
            .for_each(|slot| slot.decide(&stepper, episode, autoreset, steps.clone())),
        }
    }

    /// A summary of environment `e`'s current episode (see [`EpisodeSummary`]); an error
    /// under [`MetricsMode::Light`], which does not keep what a summary reports.
    pub fn summary(&self, e: usize) -> Result<EpisodeSummary> {
        self.check_env(e)?;
        if self.config.metrics == MetricsMode::Light {
            return Err(EncircleError::invalid(
                "metrics",
                "\"light\"",
                "\"full\" for an episode summary (light keeps only collisions and separation)",
            ));
        }
        Ok(self.sim.summary(e))
    }
}
