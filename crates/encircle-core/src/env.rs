//! The reinforcement-learning layer over the batched simulator: decisions, observations,
//! rewards and episode ends for E environments of n pursuers.
//!
//! A decision holds each learned action for `substeps` physics steps while the guidance law is
//! evaluated at every physics step. After the decision every pursuer still in its episode gets
//! an observation, a reward and its termination and truncation flags; environments whose
//! pursuers are all done are reset in the same call when [`AutoReset::SameStep`] is chosen
//! (their last observations are kept in [`EnvBatch::final_obs`]).
//!
//! **Observation** (float32, [`obs_dim`] = 8 + 5 k, relative information only):
//!
//! | index | value | why |
//! |---|---|---|
//! | 0 | e_i / r_d | distance to the desired circle |
//! | 1, 2 | cos sigma_i, sin sigma_i | bearing to the target without the wrap at +-pi |
//! | 3 | 1 if a nearest colliding pursuer exists, else 0 | the law's delta_i |
//! | 4 | d_ij / r_s | its radial separation (0 when absent) |
//! | 5 | psi_ij / pi | its angular spacing (0 when absent) |
//! | 6 | r_ij / r_s | its distance (0 when absent) |
//! | 7 | a_law / a_max | the law's command for the coming step, which a residual corrects |
//! | 8 + 5m .. | mask, x / r_s, y / r_s, cos dchi, sin dchi | the m-th nearest pursuer within r_s in the pursuer's own frame (x ahead, y to the left), nearest first; zeros and mask 0 beyond the count |
//!
//! **Reward** per pursuer and decision, with weights [`RewardWeights`]:
//! `w_range (1 - min(|e_i| / r_d, 1)) - w_collision [collided] - w_effort mean((a_i / a_max)^2)`,
//! the last averaged over the decision's physics steps. The range term is positive so that
//! leaving the episode early (by collision) never pays.

use crate::batch::{BatchConfig, BatchSim, World};
use crate::error::{EncircleError, Result};
use crate::geometry::{angular_spacing, distance_squared, radial_separation};
use crate::guidance::GuidanceParams;
use crate::scenario::Scenario;

/// What happens to pursuers that collide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CollisionPolicy {
    /// The colliding pursuers are terminated and leave the simulation; the others go on.
    #[default]
    Terminate,
    /// Any collision terminates every pursuer of the environment.
    EndEpisode,
    /// Collisions are only penalised.
    Penalize,
}

impl CollisionPolicy {
    /// Accepted names, in the order of the variants.
    pub const NAMES: [&'static str; 3] = ["terminate", "end", "penalize"];

    /// Parses `"terminate"`, `"end"` or `"penalize"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "terminate" => Ok(Self::Terminate),
            "end" => Ok(Self::EndEpisode),
            "penalize" => Ok(Self::Penalize),
            _ => Err(EncircleError::UnknownOption {
                what: "on_collision".into(),
                value: name.into(),
                allowed: Self::NAMES.join(", "),
            }),
        }
    }
}

/// When finished environments start their next episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AutoReset {
    /// In the step that finished them; the last observation goes to [`EnvBatch::final_obs`].
    #[default]
    SameStep,
    /// Only when [`EnvBatch::reset_env`] is called.
    Disabled,
}

impl AutoReset {
    /// Accepted names, in the order of the variants.
    pub const NAMES: [&'static str; 2] = ["same-step", "disabled"];

    /// Parses `"same-step"` or `"disabled"`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "same-step" => Ok(Self::SameStep),
            "disabled" => Ok(Self::Disabled),
            _ => Err(EncircleError::UnknownOption {
                what: "autoreset_mode".into(),
                value: name.into(),
                allowed: Self::NAMES.join(", "),
            }),
        }
    }
}

/// Reward weights (see the module docs for the formula).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Weight of the range shaping term. Default 1.
    pub range: f64,
    /// Penalty for colliding during a decision. Default 50.
    pub collision: f64,
    /// Weight of the mean squared normalised acceleration. Default 0.1.
    pub effort: f64,
    /// Weight of the near-miss penalty. Default 0 (off).
    pub proximity: f64,
    /// Distance [m] below which the near-miss penalty grows. Default 20.
    pub proximity_radius: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            range: 1.0,
            collision: 50.0,
            effort: 0.1,
            proximity: 0.0,
            proximity_radius: 20.0,
        }
    }
}

/// Configuration of an [`EnvBatch`].
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// The simulator (environments, parameters, physics step, control modes, ...).
    pub batch: BatchConfig,
    /// Where episodes start; its pursuer count must match the batch's.
    pub scenario: Scenario,
    /// Physics steps per decision (>= 1).
    pub substeps: usize,
    /// Decisions per episode before truncation (>= 1).
    pub max_steps: u32,
    /// Nearest pursuers in each observation (k).
    pub neighbours: usize,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Collision handling.
    pub on_collision: CollisionPolicy,
    /// Autoreset mode.
    pub autoreset: AutoReset,
}

/// Most neighbours an observation can list.
pub const MAX_NEIGHBOURS: usize = 16;

/// Length of one pursuer's observation for `k` neighbours.
pub const fn obs_dim(k: usize) -> usize {
    8 + 5 * k
}

/// E environments as an RL environment. All outputs are flat, environment-major buffers that
/// are overwritten by every call.
#[derive(Debug)]
pub struct EnvBatch {
    sim: BatchSim,
    config: EnvConfig,
    /// (E, n, obs_dim) observations after the last call.
    pub obs: Vec<f32>,
    /// (E, n) rewards of the last decision.
    pub rewards: Vec<f32>,
    /// (E, n) terminated in the last decision.
    pub terminated: Vec<bool>,
    /// (E, n) truncated in the last decision.
    pub truncated: Vec<bool>,
    /// (E, n) still in the episode (after autoreset: in the new one).
    pub alive: Vec<bool>,
    /// (E, n) collided in the last decision.
    pub collided: Vec<bool>,
    /// (E, n) closest approach to any other pursuer in the last decision [m].
    pub min_distance: Vec<f64>,
    /// (E, n) applied acceleration in the last physics step [m/s^2].
    pub accel: Vec<f64>,
    /// (E, n) the law's acceleration in the last physics step [m/s^2].
    pub law_accel: Vec<f64>,
    /// (E,) whether the environment was reset by the last call.
    pub reset_done: Vec<bool>,
    /// (E, n, obs_dim) the last observation of the episode that just ended, for environments
    /// with `reset_done` in same-step mode (stale elsewhere).
    pub final_obs: Vec<f32>,
    /// (E,) decisions taken in the current episode.
    pub elapsed: Vec<u32>,
    actions: Vec<f64>,
    effort_before: Vec<f64>,
}

impl EnvBatch {
    /// Validates `config` and allocates every buffer; call [`EnvBatch::reset`] before stepping.
    pub fn new(config: EnvConfig) -> Result<Self> {
        let n = config.batch.num_pursuers();
        if config.scenario.num_pursuers() != n {
            return Err(EncircleError::invalid(
                "n_pursuers",
                n,
                &format!(
                    "must match scenario `{}` ({} pursuers)",
                    config.scenario.name,
                    config.scenario.num_pursuers()
                ),
            ));
        }
        if config.substeps == 0 {
            return Err(EncircleError::invalid(
                "decision_dt",
                "0 physics steps",
                "must be at least one physics step dt",
            ));
        }
        if config.neighbours > MAX_NEIGHBOURS {
            return Err(EncircleError::invalid(
                "neighbours",
                config.neighbours,
                &format!("must be at most {MAX_NEIGHBOURS}"),
            ));
        }
        if config.max_steps == 0 {
            return Err(EncircleError::invalid(
                "max_time",
                "0 decisions",
                "must be at least one decision_dt",
            ));
        }
        for (name, w) in [
            ("reward range", config.reward.range),
            ("collision_penalty", config.reward.collision),
            ("effort_weight", config.reward.effort),
        ] {
            crate::error::require_non_negative(name, w)?;
        }
        let sim = BatchSim::new(config.batch.clone())?;
        let (e, d) = (config.batch.num_envs, obs_dim(config.neighbours));
        Ok(Self {
            sim,
            obs: vec![0.0; e * n * d],
            rewards: vec![0.0; e * n],
            terminated: vec![false; e * n],
            truncated: vec![false; e * n],
            alive: vec![false; e * n],
            collided: vec![false; e * n],
            min_distance: vec![f64::INFINITY; e * n],
            accel: vec![0.0; e * n],
            law_accel: vec![0.0; e * n],
            reset_done: vec![false; e],
            final_obs: vec![0.0; e * n * d],
            elapsed: vec![0; e],
            actions: vec![0.0; e * n],
            effort_before: vec![0.0; e * n],
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }
    /// The simulator underneath (read-only).
    pub fn sim(&self) -> &BatchSim {
        &self.sim
    }
    /// Observation length per pursuer.
    pub fn obs_dim(&self) -> usize {
        obs_dim(self.config.neighbours)
    }

    /// Resets environment `e`; with `seed`, its random stream is first set to `(seed, stream)`.
    pub fn reset_env(&mut self, e: usize, seed: Option<(u64, u64)>) -> Result<()> {
        if let Some((seed, stream)) = seed {
            self.sim.seed_env(e, seed, stream)?;
        }
        let n = self.sim.num_pursuers();
        let span = e * n..(e + 1) * n;
        self.rewards[span.clone()].fill(0.0);
        self.terminated[span.clone()].fill(false);
        self.truncated[span.clone()].fill(false);
        self.collided[span.clone()].fill(false);
        self.min_distance[span].fill(f64::INFINITY);
        self.start_episode(e)
    }

    /// A new episode in environment `e` from its random stream, with fresh observations.
    fn start_episode(&mut self, e: usize) -> Result<()> {
        self.sim.reset_env_from(e, &self.config.scenario)?;
        let (n, d) = (self.sim.num_pursuers(), self.obs_dim());
        self.alive[e * n..(e + 1) * n].fill(true);
        self.elapsed[e] = 0;
        self.reset_done[e] = true;
        self.sim.evaluate_env(e);
        let world = self.sim.world(e);
        write_observations(
            world,
            &self.config.batch.params,
            self.config.neighbours,
            &mut self.obs[e * n * d..(e + 1) * n * d],
        );
        self.law_accel[e * n..(e + 1) * n].copy_from_slice(world.law_accel());
        Ok(())
    }

    /// Resets every environment: with `seed`, environment e's stream becomes `(seed, e)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        for e in 0..self.sim.num_envs() {
            self.reset_env(e, seed.map(|s| (s, e as u64)))?;
        }
        Ok(())
    }

    /// One decision for every environment. `actions` holds E x n values in [-1, 1]; entries of
    /// pursuers no longer in their episode, and of analytic pursuers, are ignored (may be any
    /// number); `None` means all zeros.
    pub fn step(&mut self, actions: Option<&[f64]>) -> Result<()> {
        let n = self.sim.num_pursuers();
        let envs = self.sim.num_envs();
        match actions {
            Some(a) => {
                crate::error::require_len("actions", a.len(), envs * n, &format!("({envs}, {n})"))?;
                for (k, (&value, &alive)) in a.iter().zip(&self.alive).enumerate() {
                    let used = alive
                        && self.config.batch.control[k % n] != crate::batch::ControlMode::Analytic;
                    if used && !value.is_finite() {
                        return Err(EncircleError::NonFinite {
                            name: "actions".into(),
                            index: k,
                            value,
                        });
                    }
                    if used && value.abs() > 1.0 {
                        return Err(EncircleError::invalid(
                            &format!("actions[{k}]"),
                            value,
                            "must be in [-1, 1]",
                        ));
                    }
                    self.actions[k] = if used { value } else { 0.0 };
                }
            }
            None => self.actions.fill(0.0),
        }
        for (k, before) in self.effort_before.iter_mut().enumerate() {
            *before = self.sim.world(k / n).metrics()[k % n].effort_l2;
        }
        self.sim.step(Some(&self.actions), self.config.substeps)?;
        self.sim.evaluate();
        self.reset_done.fill(false);

        let d = self.obs_dim();
        let cfg = &self.config;
        let weights = cfg.reward;
        let params = cfg.batch.params;
        let decision_time = cfg.substeps as f64 * cfg.batch.dt;
        // Sequential: this is a few hundred nanoseconds per pursuer against `substeps`
        // physics steps, which run in parallel above.
        for e in 0..envs {
            let world = self.sim.world(e);
            let (agents, obs) = (e * n..(e + 1) * n, e * n * d..(e + 1) * n * d);
            self.elapsed[e] += 1;
            let out = EnvOutputs {
                rew: &mut self.rewards[agents.clone()],
                term: &mut self.terminated[agents.clone()],
                trunc: &mut self.truncated[agents.clone()],
                alive: &mut self.alive[agents.clone()],
                coll: &mut self.collided[agents.clone()],
                min_d: &mut self.min_distance[agents.clone()],
            };
            finish_decision(
                world,
                &params,
                cfg,
                weights,
                decision_time,
                &self.effort_before[agents.clone()],
                self.elapsed[e],
                out,
            );
            self.accel[agents.clone()].copy_from_slice(world.accel());
            self.law_accel[agents].copy_from_slice(world.law_accel());
            write_observations(world, &params, cfg.neighbours, &mut self.obs[obs]);
        }

        for e in 0..envs {
            for i in 0..n {
                if self.terminated[e * n + i] {
                    self.sim.deactivate(e, i)?;
                }
            }
            let done = !self.alive[e * n..(e + 1) * n].iter().any(|&a| a);
            if done && self.config.autoreset == AutoReset::SameStep {
                self.final_obs[e * n * d..(e + 1) * n * d]
                    .copy_from_slice(&self.obs[e * n * d..(e + 1) * n * d]);
                // The finished decision's rewards and flags stay; only the episode restarts.
                self.start_episode(e)?;
            }
        }
        Ok(())
    }

    /// A summary of environment `e`'s current episode (see [`crate::metrics::EpisodeSummary`]).
    pub fn summary(&self, e: usize) -> crate::metrics::EpisodeSummary {
        self.sim.summary(e)
    }
}

/// The per-pursuer outputs of one environment for one decision.
struct EnvOutputs<'a> {
    rew: &'a mut [f32],
    term: &'a mut [bool],
    trunc: &'a mut [bool],
    alive: &'a mut [bool],
    coll: &'a mut [bool],
    min_d: &'a mut [f64],
}

#[allow(clippy::too_many_arguments)]
fn finish_decision(
    world: &World,
    params: &GuidanceParams,
    cfg: &EnvConfig,
    w: RewardWeights,
    decision_time: f64,
    effort_before: &[f64],
    elapsed: u32,
    out: EnvOutputs<'_>,
) {
    let n = out.rew.len();
    let a2 = params.accel_max * params.accel_max;
    let mut any_collision = false;
    for i in 0..n {
        out.min_d[i] = world.step_min_distance()[i];
        out.coll[i] = out.alive[i] && out.min_d[i] < cfg.batch.collision_radius;
        any_collision |= out.coll[i];
    }
    let truncating = elapsed >= cfg.max_steps;
    for i in 0..n {
        if !out.alive[i] {
            out.rew[i] = 0.0;
            out.term[i] = false;
            out.trunc[i] = false;
            continue;
        }
        let e = world.relative()[i].range_error(params.radius).abs();
        let effort = (world.metrics()[i].effort_l2 - effort_before[i]) / decision_time / a2;
        let reward = w.range * (1.0 - (e / params.radius).min(1.0))
            - w.collision * f64::from(u8::from(out.coll[i]))
            - w.effort * effort;
        out.rew[i] = reward as f32;
        out.term[i] = match cfg.on_collision {
            CollisionPolicy::Terminate => out.coll[i],
            CollisionPolicy::EndEpisode => any_collision,
            CollisionPolicy::Penalize => false,
        };
        out.trunc[i] = truncating && !out.term[i];
        out.alive[i] = !(out.term[i] || out.trunc[i]);
    }
}

/// Writes every pursuer's observation (zeros for inactive ones) from the world's state at its
/// last evaluation.
fn write_observations(world: &World, p: &GuidanceParams, k: usize, out: &mut [f32]) {
    let d = obs_dim(k);
    let n = world.x().len();
    let rel = world.relative();
    let (x, y, heading) = (world.x(), world.y(), world.heading());
    for (i, o) in out.chunks_exact_mut(d).enumerate().take(n) {
        o.fill(0.0);
        if !world.active()[i] {
            continue;
        }
        let own = &rel[i];
        let (sin_s, cos_s) = own.bearing.sin_cos();
        o[0] = (own.range_error(p.radius) / p.radius) as f32;
        o[1] = cos_s as f32;
        o[2] = sin_s as f32;
        if let Some(j) = world.nearest()[i] {
            let j = j as usize;
            o[3] = 1.0;
            o[4] = (radial_separation(own, &rel[j]) / p.sensing_range) as f32;
            o[5] = (angular_spacing(own, &rel[j]) / std::f64::consts::PI) as f32;
            o[6] = (distance_squared(x[i], y[i], x[j], y[j]).sqrt() / p.sensing_range) as f32;
        }
        o[7] = (world.law_accel()[i] / p.accel_max) as f32;
        if k == 0 {
            continue;
        }
        // The k nearest within r_s, kept sorted in a small stack array: no allocation.
        let mut best = [(f64::INFINITY, usize::MAX); MAX_NEIGHBOURS];
        let kk = k.min(best.len());
        let range_sq = p.sensing_range * p.sensing_range;
        world.for_each_candidate(i, |j| {
            let dist_sq = distance_squared(x[i], y[i], x[j], y[j]);
            if dist_sq <= range_sq && (dist_sq, j) < best[kk - 1] {
                let mut slot = kk - 1;
                while slot > 0 && (dist_sq, j) < best[slot - 1] {
                    best[slot] = best[slot - 1];
                    slot -= 1;
                }
                best[slot] = (dist_sq, j);
            }
        });
        let (sin_h, cos_h) = heading[i].sin_cos();
        for (m, &(_, j)) in best[..kk]
            .iter()
            .enumerate()
            .filter(|(_, b)| b.1 != usize::MAX)
        {
            let (dx, dy) = (x[j] - x[i], y[j] - y[i]);
            let (sin_d, cos_d) = (heading[j] - heading[i]).sin_cos();
            let base = 8 + 5 * m;
            o[base] = 1.0;
            o[base + 1] = ((dx * cos_h + dy * sin_h) / p.sensing_range) as f32;
            o[base + 2] = ((-dx * sin_h + dy * cos_h) / p.sensing_range) as f32;
            o[base + 3] = cos_d as f32;
            o[base + 4] = sin_d as f32;
        }
    }
}
