//! The resolved settings: what every physics step, every decision and every recorded run
//! reads, computed and checked once by [`crate::env::config::EnvConfig::resolve`] (or
//! [`crate::env::config::EnvConfig::resolve_settings`] for a recorded run, which takes no decisions).
//!
//! [`Settings`] is what a world needs to step: the law, the control modes, the filter and the
//! world's features (in its scenario). The RL layer adds its [`crate::env::episode::Episode`]
//! (decisions, rewards and episode ends). Neither is re-validated where it is used, and a
//! step reads both by reference, so nothing is copied per call.

use crate::choice::choice_enum;
use crate::geometry::neighbours::SearchMethod;
use crate::laws::control::{ControlMode, Residual};
use crate::laws::guidance::GuidanceParams;
use crate::laws::LawKind;
use crate::perturbations::schedule::Schedule;
use crate::safety::SafetyFilter;
use crate::scenario::Scenario;

choice_enum! {
    /// Which per-pursuer metrics the engine keeps during an episode.
    #[derive(Default)]
    pub enum MetricsMode as "metrics" {
        /// Everything an [`crate::metrics::EpisodeSummary`] reports: collisions and
        /// separation, effort, saturation, repulsion, reversals, chattering, enclosing, the
        /// safety filter's interventions. The default, and what evaluation and the CLI use.
        #[default]
        Full = "full",
        /// Only what training needs: collisions (their times) and the closest approach of
        /// every pair, which the step outputs and rewards carry anyway. The rest of the
        /// per-step bookkeeping is skipped, so an episode summary cannot be asked for. The
        /// default of `encircle train`.
        Light = "light",
    }
}

/// What every environment of a batch, and a recorded run, steps under.
///
/// Made and checked by [`crate::env::config::EnvConfig::resolve_settings`]; nothing checks it
/// again. The fields are public so that Rust callers (the benches, the tests) can vary one
/// field of a checked value, such as the neighbour search; such a caller owns that field's
/// validity.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The scenario with `n_pursuers`, `params`, `dt` and the configuration's world features
    /// merged in (see [`crate::scenario::Features::overridden_by`]): what actually runs.
    pub scenario: Scenario,
    /// The analytic law that commands every pursuer.
    pub law: LawKind,
    /// Control mode of each pursuer (n entries, the schedule's joiners included).
    pub control: Vec<ControlMode>,
    /// How a residual action acts (scale [m/s^2] and base).
    pub residual: Residual,
    /// Pairs closer than this collide [m].
    pub collision_radius: f64,
    /// |e_i| below this counts as enclosed [m].
    pub enclose_tolerance: f64,
    /// The safety filter with every parameter resolved, or `None` when it is off.
    pub safety: Option<SafetyFilter>,
    /// Neighbour search. [`SearchMethod::Auto`] unless a caller chooses.
    pub search: SearchMethod,
    /// Which per-pursuer metrics are kept.
    pub metrics: MetricsMode,
    /// Whether the law knows the target's velocity (the target feed-forward).
    pub target_feedforward: bool,
    /// The scenario's schedule of joining and leaving pursuers, checked, or `None`.
    pub schedule: Option<Schedule>,
}

impl Settings {
    /// The guidance parameters every pursuer uses (those of the law, after its preset).
    pub fn params(&self) -> &GuidanceParams {
        &self.scenario.params
    }

    /// Physics step [s].
    pub fn dt(&self) -> f64 {
        self.scenario.dt
    }

    /// Number of pursuers per environment n.
    pub fn num_pursuers(&self) -> usize {
        self.control.len()
    }

    /// Pursuers present at the start of an episode: all but the schedule's joiners.
    pub fn initial_pursuers(&self) -> usize {
        self.schedule
            .as_ref()
            .map_or(self.num_pursuers(), |s| s.initial)
    }

    /// The width [m] of the neighbour-search cells: wide enough for every query, the sensing
    /// range r_s for Algorithm 1 and the observations, collision_radius + 2 v dt for the
    /// closest-approach pass (two pursuers close by at most 2 v dt in one step), and the
    /// safety filter's range when it is on.
    pub fn search_cell(&self) -> f64 {
        let p = self.params();
        p.sensing_range
            .max(self.collision_radius + 2.0 * p.speed * self.dt())
            .max(self.safety.map_or(0.0, |s| s.sensing_range))
    }
}
