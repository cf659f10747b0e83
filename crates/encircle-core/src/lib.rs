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
//! | module | concept |
//! |---|---|
//! | [`kinematics`] | pursuer and target state and initial conditions, the exact zero-order-hold arc, steps of a run |
//! | [`geometry`] | r_iT, theta_iT, sigma_i, e_i, d_ij, psi_ij, r_ij |
//! | [`neighbours`] | Algorithm 1 (nearest colliding pursuer), brute force and grid |
//! | [`guidance`] | the sliding-mode law, its no-avoidance variant and its remedies |
//! | [`formation`] | the circular formation law of Sepulchre, Paley & Leonard (a second baseline) |
//! | [`laws`] | the registry of analytic laws ([`laws::LawKind`]), the one list of their names |
//! | [`safety`] | the decentralised escape-circle safety filter |
//! | [`recoverable`] | whether a start can still be kept collision-free (proof and certificate) |
//! | [`obstacles`] | dynamic obstacles: discs on lines or circles, their random draw |
//! | [`sensing`] | what each pursuer perceives: sensing noise, dropout, delay |
//! | [`actuator`] | the first-order actuator lag on the lateral acceleration |
//! | [`scenario`] | built-in and TOML scenarios, seeded random initial conditions |
//! | [`target_motion`] | the target's motion: constant velocity, waypoints, evasive |
//! | [`schedule`] | pursuers joining and leaving mid-episode |
//! | [`batch`] | E environments x n pursuers stepped in parallel; one physics step as named phases |
//! | [`config`] | [`config::EnvConfig`], the one schema of the RL environment and its defaults |
//! | [`control`] | control modes: law, law + residual, direct; the rule set of actions |
//! | [`reward`] | the reward, term by term |
//! | [`env`] | the RL layer: decisions, observations, episode ends |
//! | [`metrics`] | per-pursuer and per-episode metrics |
//! | [`trajectory`] | one recorded run |
//! | [`limits`] | memory, file and thread limits checked before allocating |
//! | [`error`] | the error type |
//!
//! ```
//! use encircle_core::{config::EnvConfig, scenario::Scenario, trajectory::simulate};
//! let s = Scenario::builtin("paper-join").unwrap();
//! let settings = EnvConfig::analytic(6, s.params).resolve_settings().unwrap();
//! let traj = simulate(&settings, &s.initial_states(0), s.target, 100).unwrap();
//! assert_eq!(traj.states.len(), 101 * 6 * 3);
//! ```

// Struct-of-arrays loops index several buffers in lockstep; iterator zips of five slices would
// hide that more than they help.
#![allow(clippy::needless_range_loop)]

pub mod actuator;
pub mod batch;
mod choice;
pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod features;
pub mod formation;
pub mod geometry;
pub mod guidance;
pub mod kinematics;
pub mod laws;
pub mod limits;
pub mod metrics;
pub mod neighbours;
pub mod obstacles;
pub mod recoverable;
pub mod reward;
pub mod safety;
pub mod scenario;
pub mod schedule;
pub mod sensing;
pub mod settings;
pub mod target_motion;
pub mod trajectory;

pub use error::{EncircleError, Result};
