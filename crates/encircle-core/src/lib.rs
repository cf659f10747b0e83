//! # encircle-core
//!
//! A pure-Rust engine for self-organizing multi-agent target enclosing after Ranjan, Sinha &
//! Cao, "Self-organizing Multiagent Target Enclosing under Limited Information and Safety
//! Guarantees" (IEEE TAES 2024): n constant-speed unicycle pursuers with bounded lateral
//! acceleration settle on a circle of radius r_d about a target, each avoiding at most one
//! "nearest colliding pursuer" through a sliding-mode law with a Gaussian repulsive potential.
//!
//! Units are SI throughout (m, s, m/s, m/s^2) and angles are in radians.
//!
//! The crate is in wings, each a folder (or a file) whose module documentation maps it; no
//! wing imports one that imports it back (`tests/architecture.rs`).
//!
//! | wing | what it holds |
//! |---|---|
//! | [`geometry`] | r_iT, theta_iT, sigma_i, e_i, d_ij, psi_ij ([`geometry`]); pursuer and target state, the exact zero-order-hold arc ([`geometry::kinematics`]); Algorithm 1 and the neighbour grid ([`geometry::neighbours`]) |
//! | [`laws`] | the registry of analytic laws, the one list of their names ([`laws::LawKind`]); the sliding-mode law with avoidance as a parameter and its remedies ([`laws::guidance`]); the circular formation ([`laws::formation`]); control modes: law, law + residual, direct ([`laws::control`]) |
//! | [`safety`] | the decentralised escape-circle safety filter; whether a start is recoverable ([`safety::recoverable`]) |
//! | [`perturbations`] | the world's features and their one merge rule ([`perturbations::Features`]): target motion, obstacles, schedule, sensing, actuator, one file each |
//! | [`scenario`] | built-in and TOML scenarios, seeded random initial conditions |
//! | [`world`] | E environments x n pursuers stepped in parallel, the physics step as named phases; the resolved [`world::settings::Settings`] every step reads |
//! | [`metrics`] | per-pursuer and per-episode metrics |
//! | [`env`] | the RL layer: the one configuration schema ([`env::config::EnvConfig`]), decisions, observations, rewards ([`env::reward`]), episode ends, snapshots ([`env::snapshot`]) |
//! | [`trajectory`] | one recorded run |
//! | [`limits`] | memory, file and thread limits checked before allocating |
//! | [`error`] | the error type |
//!
//! ```
//! use encircle_core::{env::config::EnvConfig, scenario::Scenario, trajectory::simulate};
//! let s = Scenario::builtin("paper-join").unwrap();
//! let settings = EnvConfig::analytic(6, s.params).resolve_settings().unwrap();
//! let traj = simulate(&settings, &s.initial_states(0), s.target, 100).unwrap();
//! assert_eq!(traj.states.len(), 101 * 6 * 3);
//! ```

// Struct-of-arrays loops index several buffers in lockstep; iterator zips of five slices would
// hide that more than they help.
#![allow(clippy::needless_range_loop)]

mod choice;
pub mod env;
pub mod error;
pub mod geometry;
pub mod laws;
pub mod limits;
pub mod metrics;
pub mod perturbations;
pub mod safety;
pub mod scenario;
pub mod trajectory;
pub mod world;

pub use error::{EncircleError, Result};
