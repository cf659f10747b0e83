//! The episode's rules that the RL layer adds to the [`crate::world::settings::Settings`]:
//! decisions, rewards, episode ends and what an observation holds, resolved once by
//! [`crate::env::config::EnvConfig::resolve`].

use crate::choice::choice_enum;
use crate::env::reward::RewardWeights;

choice_enum! {
    /// What happens to pursuers that collide.
    #[derive(Default)]
    pub enum CollisionPolicy as "on_collision" {
        /// The colliding pursuers are terminated and leave the simulation; the others go on.
        #[default]
        Terminate = "terminate",
        /// Any collision terminates every pursuer of the environment.
        EndEpisode = "end",
        /// Collisions are only penalised.
        Penalize = "penalize",
    }
}

/// What each observation holds beyond the fixed entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Observation {
    /// Nearest pursuers listed, k.
    pub neighbours: usize,
    /// Whether the target's velocity is appended.
    pub target_velocity: bool,
}

/// What the RL layer adds to the settings: decisions, rewards and episode ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Physics steps per decision (>= 1).
    pub substeps: usize,
    /// Decisions per episode before truncation (>= 1).
    pub max_steps: u32,
    /// The reward weights.
    pub reward: RewardWeights,
    /// What a collision does to the episode.
    pub on_collision: CollisionPolicy,
    /// What each observation holds.
    pub observation: Observation,
}
