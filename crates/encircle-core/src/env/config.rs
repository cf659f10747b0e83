//! The one configuration schema of the RL environment: every option with its unit, its
//! default and its rule, stated once.
//!
//! [`EnvConfig`] is what an episode is (scenario, control, timing, collisions, reward). It is
//! the only place where these defaults live: the Python `encircle.EnvConfig`, the PettingZoo
//! env, `BatchEnv`, the SB3 `VecEnv`, training, evaluation and the CLI all read them from here.
//! It reads and writes TOML and JSON through serde (unknown keys are errors, absent keys take
//! their defaults), and [`EnvConfig::resolve`] validates it once, naming the public keyword of
//! the offending field.
//!
//! How a batch runs (worker threads, autoreset) is not part of the episode and lives in
//! [`RunOptions`].

use serde::{Deserialize, Serialize};

use crate::choice::choice_enum;
use crate::env::episode::{CollisionPolicy, Episode, Observation};
use crate::env::reward::RewardWeights;
use crate::error::{require_positive, EncircleError, Result};
use crate::geometry::neighbours::SearchMethod;
use crate::laws::control::{ControlMode, Residual, ResidualBase};
use crate::laws::guidance::GuidanceParams;
use crate::laws::LawKind;
use crate::perturbations::actuator::Actuator;
use crate::perturbations::obstacles::ObstacleSpec;
use crate::perturbations::schedule::{Event, Schedule};
use crate::perturbations::sensing::SensingConfig;
use crate::perturbations::target_motion::TargetMotion;
use crate::perturbations::Overrides;
use crate::safety::{FilterKind, SafetyFilter};
use crate::scenario::Scenario;
use crate::world::settings::{MetricsMode, Settings};

/// Most neighbours an observation can list.
pub const MAX_NEIGHBOURS: usize = 16;

choice_enum! {
    /// When finished environments start their next episode.
    #[derive(Default)]
    pub enum AutoReset as "autoreset_mode" {
        /// In the step that finished them; the last observation goes to the `final_obs`
        /// output.
        #[default]
        SameStep = "same-step",
        /// Only when the environment is reset by the caller.
        Disabled = "disabled",
    }
}

/// How a batch of environments runs; not part of what an episode is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunOptions {
    /// Worker threads; 0 uses rayon's global pool (all cores). Default 0.
    pub threads: usize,
    /// Autoreset mode. Default [`AutoReset::SameStep`].
    pub autoreset: AutoReset,
}

/// The control mode of every pursuer: one for all, or one each.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ControlSpec {
    /// The same mode for every pursuer.
    All(ControlMode),
    /// One mode per pursuer; the length must be the number of pursuers.
    Each(Vec<ControlMode>),
}

impl Default for ControlSpec {
    /// Residual for all: a zero action is exactly the paper's law, and a learner's actions
    /// act (under `"analytic"` they would be ignored).
    fn default() -> Self {
        Self::All(ControlMode::Residual)
    }
}

/// Declares [`EnvConfig`], its [`Default`] and [`FIELDS`] from one table: per field its Rust
/// docs and serde attributes, `name: type = default;`, then its unit, [`Group`],
/// [`ValueKind`], [`Choices`] and one-line meaning. It also defines `for_each_env_field!`,
/// which hands the table's names to a callback macro (the binding's getters); `$d` is a `$`
/// token, so that the inner macro can have its own metavariables.
macro_rules! env_fields {
    ($d:tt $(
        $(#[$meta:meta])*
        $name:ident: $ty:ty = $default:expr;
            $unit:literal, $group:ident, $kind:ident, $choices:expr,
            $doc:literal;
    )+) => {
        /// The RL environment's configuration. Field names are the public keyword names of
        /// `encircle.EnvConfig` and `encircle_v1.parallel_env`.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct EnvConfig {
            $( $(#[$meta])* pub $name: $ty, )+
        }

        impl Default for EnvConfig {
            fn default() -> Self {
                Self { $( $name: $default, )+ }
            }
        }

        /// Every field of [`EnvConfig`] with its unit, group, value type, choices and meaning,
        /// in declaration order, for generated documentation and the Python side. The
        /// defaults come from [`EnvConfig::default`].
        pub const FIELDS: [Field; [$(stringify!($name)),+].len()] = [$(
            Field {
                name: stringify!($name),
                unit: $unit,
                group: Group::$group,
                kind: ValueKind::$kind,
                choices: $choices,
                doc: $doc,
            },
        )+];

        /// Calls `$callback! { name, "meaning"; ... }` with every field of [`EnvConfig`],
        /// in declaration order.
        #[macro_export]
        macro_rules! for_each_env_field {
            ($d callback:ident) => {
                $d callback! { $( $name, $doc; )+ }
            };
        }
    };
}

env_fields! {
    $
    /// Where episodes start. Default the built-in `random-annulus`. Serialised as the name of
    /// an unchanged built-in scenario, else as the whole scenario table.
    #[serde(with = "scenario_serde")]
    // A built-in name always parses.
    scenario: Scenario = Scenario::builtin("random-annulus").expect("built-in scenario");
        "", Scenario, Str, Choices::Any,
        "where episodes start: a built-in name, a TOML path or a Scenario";
    /// Number of pursuers n. Default `None`: the scenario's.
    n_pursuers: Option<usize> = None;
        "", Scenario, Int, Choices::Any,
        "number of pursuers n; None = the scenario's";
    /// Control mode of each pursuer. Default `"residual"` for all.
    control: ControlSpec = ControlSpec::default();
        "", Control, Object, Choices::Names(&ControlMode::NAMES),
        "\"residual\" (law + action), \"direct\" or \"analytic\" (actions ignored), or a list with one per pursuer";
    /// Guidance parameters. Default `None`: the scenario's.
    params: Option<GuidanceParams> = None;
        "", Law, Object, Choices::Any,
        "GuidanceParams of the law; None = the scenario's";
    /// The guidance law. Default [`LawKind::SlidingMode`], the paper's.
    law: LawKind = LawKind::SlidingMode;
        "", Law, Str, Choices::Names(&LawKind::NAMES),
        "the analytic law, one of encircle._native.law_names() (the paper's \"sliding-mode\", its variants and the baselines; docs/safety.md)";
    /// Scale of a residual action [m/s^2]: action 1 adds this much. Default 10.
    residual_scale: f64 = 10.0;
        "m/s^2", Control, Float, Choices::Any,
        "a residual action of 1 adds this much acceleration";
    /// What a residual is added to: the law's saturated command or its demand. Default
    /// [`ResidualBase::Saturated`].
    residual_base: ResidualBase = ResidualBase::Saturated;
        "", Control, Str, Choices::Names(&ResidualBase::NAMES),
        "a residual is added to the law's \"saturated\" command or to its \"demand\"";
    /// Interval between learned decisions [s], a whole multiple of `dt`. Default 0.25.
    decision_dt: f64 = 0.25;
        "s", Episode, Float, Choices::Any,
        "interval between learned decisions, a whole multiple of dt";
    /// Physics step [s]. Default `None`: the scenario's (0.01 for the built-ins).
    dt: Option<f64> = None;
        "s", Scenario, Float, Choices::Any,
        "physics step; None = the scenario's";
    /// Episode length [s] before truncation, a whole multiple of `decision_dt`. Default 120.
    max_time: f64 = 120.0;
        "s", Episode, Float, Choices::Any,
        "episode length before truncation, a whole multiple of decision_dt";
    /// Pairs closer than this collide [m] (closest approach inside a step). Default 5.
    collision_radius: f64 = 5.0;
        "m", Episode, Float, Choices::Any,
        "pairs closer than this collide (closest approach inside a step)";
    /// |e_i| below this counts as enclosed [m]. Default 2 (2% of r_d).
    enclose_tolerance: f64 = 2.0;
        "m", Episode, Float, Choices::Any,
        "|e_i| below this counts as enclosed";
    /// Nearest pursuers listed in each observation, k <= 16. Default 4.
    neighbours: usize = 4;
        "", Observation, Int, Choices::Any,
        "nearest pursuers listed in each observation (at most 16)";
    /// Weight of the range reward term. Default 1.
    range_weight: f64 = 1.0;
        "", Reward, Float, Choices::Any,
        "weight of the range reward term";
    /// Penalty of a collision. Default 50.
    collision_penalty: f64 = 50.0;
        "", Reward, Float, Choices::Any,
        "penalty of a collision";
    /// Weight of the effort term, mean (a / a_max)^2. Default 0.1.
    effort_weight: f64 = 0.1;
        "", Reward, Float, Choices::Any,
        "weight of the effort term, mean (a / a_max)^2";
    /// Weight of the near-miss term. Default 0 (off).
    proximity_weight: f64 = 0.0;
        "", Reward, Float, Choices::Any,
        "weight of the near-miss term max(0, 1 - d / proximity_radius)^2";
    /// Distance below which the near-miss term grows [m], at most the sensing range r_s.
    /// Default 20.
    proximity_radius: f64 = 20.0;
        "m", Reward, Float, Choices::Any,
        "distance below which the near-miss term grows";
    /// What a collision does. Default [`CollisionPolicy::Terminate`].
    on_collision: CollisionPolicy = CollisionPolicy::Terminate;
        "", Episode, Str, Choices::Names(&CollisionPolicy::NAMES),
        "\"terminate\" the colliding pursuers, \"end\" the episode, or \"penalize\" only";
    /// The decentralised safety filter applied after the control mode ([`crate::safety`]):
    /// `None` (written `"none"`) = off, or its kind. Default `None`.
    #[serde(with = "filter_serde")]
    safety_filter: Option<FilterKind> = None;
        "", Filter, Str, Choices::NoneOr(&FilterKind::NAMES),
        "safety filter after the control mode: None/\"none\" (off) or the kind of filter (choices; docs/safety.md)";
    /// Neighbours farther than this are ignored by the safety filter [m]. Default `None`: the
    /// law's sensing range r_s.
    filter_range: Option<f64> = None;
        "m", Filter, Float, Choices::Any,
        "the safety filter ignores neighbours farther than this; None = the law's r_s";
    /// Distance the safety filter's escape must keep [m]. Default `None`: `collision_radius`.
    filter_margin: Option<f64> = None;
        "m", Filter, Float, Choices::Any,
        "distance the safety filter's escape must keep; None = collision_radius";
    /// Class-K gain gamma of the safety filter's condition h' >= -gamma h [1/s]. Default that
    /// of [`SafetyFilter::default`], 2.
    filter_gain: f64 = SafetyFilter::default().gain;
        "1/s", Filter, Float, Choices::Any,
        "gain gamma of the safety filter's condition h' >= -gamma h";
    /// Which per-pursuer metrics are kept. Default [`MetricsMode::Full`].
    metrics: MetricsMode = MetricsMode::Full;
        "", Episode, Str, Choices::Names(&MetricsMode::NAMES),
        "\"full\" (every episode metric) or \"light\" (collisions and separation only; no summary)";
    /// How the target moves ([`crate::perturbations::target_motion`]; speeds in units of the pursuers' v).
    /// Default `None`: the scenario's (the built-ins' targets are stationary but for
    /// `moving-target` and `evasive-target`).
    target_motion: Option<TargetMotion> = None;
        "", World, Object, Choices::Any,
        "how the target moves: None = the scenario's, or a table {kind = \"constant-velocity\", speed, heading [rad]} | {kind = \"waypoints\", speed, points [m], cyclic} | {kind = \"evasive\", speed, turn_rate [rad/s]}; speed in units of the pursuers' v";
    /// Whether the law knows the target's velocity: the target feed-forward of
    /// [`crate::laws::guidance`], a documented departure from the paper. Default false.
    target_feedforward: bool = false;
        "", World, Bool, Choices::Any,
        "the law knows the target's velocity (feed-forward, a departure from the paper; docs/moving-target.md)";
    /// Whether each observation ends with the target's velocity in the pursuer's frame,
    /// divided by v (2 more entries). Default false.
    observe_target_velocity: bool = false;
        "", Observation, Bool, Choices::Any,
        "observations end with the target's velocity in the pursuer's frame / v (2 entries)";
    /// Dynamic obstacles ([`crate::perturbations::obstacles`]): `{count, radius [m], speed [v], motion}`
    /// drawn at each reset or `{list = [...]}`. Default `None`: the scenario's (the built-ins
    /// have none, but `obstacles`).
    obstacles: Option<ObstacleSpec> = None;
        "", World, Object, Choices::Any,
        "moving discs: {count, radius [m], speed [v], motion = \"line\" | \"circle\"} drawn at each reset, or {list = [{radius, x, y, vx, vy} | {radius, cx, cy, orbit_radius, angular_speed, phase}]}; None = the scenario's";
    /// Pursuers joining and leaving mid-episode ([`crate::perturbations::schedule`]): a list of events
    /// `{time [s], join = k | leave = k | leave = [indices]}`. Default `None`: the
    /// scenario's (none for the built-ins but `join-leave`); `[]` is none.
    schedule: Option<Vec<Event>> = None;
        "s", World, Object, Choices::Any,
        "pursuers joining and leaving: a list of {time, join = k | leave = k | leave = [indices]}; None = the scenario's";
    /// Standard deviation of the Gaussian noise on every sensed range (neighbours, target)
    /// [m], >= 0 ([`crate::perturbations::sensing`]). Default 0 (exact).
    sensing_range_std: f64 = 0.0;
        "m", Perturbation, Float, Choices::Any,
        "std of the Gaussian noise on each sensed range (neighbours, target); 0 = exact";
    /// Standard deviation of the Gaussian noise on every sensed bearing [rad], >= 0. Default 0.
    sensing_bearing_std: f64 = 0.0;
        "rad", Perturbation, Float, Choices::Any,
        "std of the Gaussian noise on each sensed bearing (neighbours, target); 0 = exact";
    /// Probability that one measurement (a neighbour, the target) is lost in a physics step,
    /// in [0, 1]. Default 0.
    sensing_dropout: f64 = 0.0;
        "", Perturbation, Float, Choices::Any,
        "probability that one measurement (a neighbour, the target) is lost in a physics step";
    /// Age of the measurements [physics steps]. Default 0.
    sensing_delay: usize = 0;
        "steps", Perturbation, Int, Choices::Any,
        "age of the neighbour and target measurements in physics steps; own state is current";
    /// Time constant of the first-order actuator lag on the lateral acceleration [s], >= 0
    /// ([`crate::perturbations::actuator`]). Default 0: the paper's instantaneous actuator.
    actuator_tau: f64 = 0.0;
        "s", Perturbation, Float, Choices::Any,
        "time constant of the first-order lag on the lateral acceleration; 0 = instantaneous";
}

/// What part of an episode a field sets: the group of each [`FIELDS`] entry, so that a front
/// (evaluation, the CLI, `Scenario.run`) can take a whole group without listing its names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// The scenario and what overrides it: `scenario`, `n_pursuers`, `dt`.
    Scenario,
    /// The analytic law and its parameters.
    Law,
    /// The control mode and the residual action.
    Control,
    /// Timing, collisions, enclosing and the metrics kept.
    Episode,
    /// What each observation holds beyond the fixed entries.
    Observation,
    /// The reward's terms.
    Reward,
    /// The safety filter, which wraps any controller.
    Filter,
    /// The world an episode runs in, applied to any controller: the target's motion (and
    /// whether the law knows it), obstacles, the schedule of pursuers joining and leaving.
    World,
    /// Sensing and actuator perturbations, which a recorded run (`Scenario.run`) takes too.
    Perturbation,
}

impl Group {
    /// The groups' names, in the order of the variants: the vocabulary of
    /// `EnvConfig.fields()`.
    pub const NAMES: [&'static str; 9] = [
        "scenario",
        "law",
        "control",
        "episode",
        "observation",
        "reward",
        "filter",
        "world",
        "perturbation",
    ];

    /// The group's name.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

/// The type of a field's plain value, what a command line passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueKind {
    /// A whole number.
    Int,
    /// A real number.
    Float,
    /// `true` or `false`.
    Bool,
    /// A name (or, for `scenario`, a path or an engine object).
    Str,
    /// A table or a list (an engine object for `params`); no single plain value.
    Object,
}

impl ValueKind {
    /// The type's name as Python spells it, `"object"` for tables and lists.
    pub fn name(self) -> &'static str {
        match self {
            Self::Int => "int",
            Self::Float => "float",
            Self::Bool => "bool",
            Self::Str => "str",
            Self::Object => "object",
        }
    }
}

/// The names a field accepts, taken from the choice enum that states them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choices {
    /// Any value of the field's type.
    Any,
    /// One of these names.
    Names(&'static [&'static str]),
    /// `"none"` (off, stored as `None`) or one of these names.
    NoneOr(&'static [&'static str]),
}

impl Choices {
    /// Every accepted name, or `None` when the field takes any value of its type.
    pub fn names(self) -> Option<Vec<&'static str>> {
        match self {
            Self::Any => None,
            Self::Names(names) => Some(names.to_vec()),
            Self::NoneOr(names) => Some([&["none"][..], names].concat()),
        }
    }
}

/// One field of [`EnvConfig`] as `EnvConfig.fields()` describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The public keyword.
    pub name: &'static str,
    /// Its SI unit, empty when it has none.
    pub unit: &'static str,
    /// What part of an episode it sets.
    pub group: Group,
    /// The type of its plain value.
    pub kind: ValueKind,
    /// The names it accepts, if it takes names.
    pub choices: Choices,
    /// Its meaning, one line.
    pub doc: &'static str,
}

/// The names of the fields of `group`, in declaration order.
pub fn group_fields(group: Group) -> impl Iterator<Item = &'static str> {
    FIELDS
        .iter()
        .filter(move |f| f.group == group)
        .map(|f| f.name)
}

impl EnvConfig {
    /// `n` pursuers of the default scenario under the analytic law with `params`, every other
    /// field its default: what the recorded runs and the law's own functions step.
    pub fn analytic(n: usize, params: GuidanceParams) -> Self {
        Self {
            n_pursuers: Some(n),
            params: Some(params),
            control: ControlSpec::All(ControlMode::Analytic),
            ..Self::default()
        }
    }

    /// Validates every field and computes what it implies: the settings every step reads
    /// and the episode's decisions. Errors name the public keyword.
    pub fn resolve(&self) -> Result<(Settings, Episode)> {
        let settings = self.resolve_settings()?;
        if self.neighbours > MAX_NEIGHBOURS {
            return Err(EncircleError::invalid(
                "neighbours",
                self.neighbours,
                &format!("must be at most {MAX_NEIGHBOURS}"),
            ));
        }
        let dt = settings.dt();
        let (substeps, max_steps) = self.step_counts(dt)?;
        crate::limits::check_decision(substeps, self.decision_dt, dt, settings.num_pursuers())?;
        let episode = Episode {
            substeps,
            max_steps,
            reward: self.reward_weights(settings.params().sensing_range)?,
            on_collision: self.on_collision,
            observation: Observation {
                neighbours: self.neighbours,
                target_velocity: self.observe_target_velocity,
            },
        };
        Ok((settings, episode))
    }

    /// Validates the fields a physics step reads and resolves them into [`Settings`]: what
    /// [`EnvConfig::resolve`] does but for the decisions, rewards and observations, which a
    /// recorded run does not take.
    pub fn resolve_settings(&self) -> Result<Settings> {
        let scenario = self.resolved_scenario()?;
        // The events are checked against the episode's length, so that comes first.
        require_positive("max_time", self.max_time)?;
        let schedule = Schedule::resolve(
            &scenario.features.schedule,
            scenario.num_pursuers(),
            scenario.dt,
            self.max_time,
            scenario.params.radius,
        )?;
        // The joiners add to the scenario's pursuers.
        let n = schedule
            .as_ref()
            .map_or(scenario.num_pursuers(), |s| s.total);
        let control = self.control_for(n)?;
        require_positive("residual_scale", self.residual_scale)?;
        require_positive("collision_radius", self.collision_radius)?;
        require_positive("enclose_tolerance", self.enclose_tolerance)?;
        let filter = self.filter_of(scenario.params.sensing_range)?;
        Ok(Settings {
            scenario,
            law: self.law,
            control,
            residual: Residual {
                scale: self.residual_scale,
                base: self.residual_base,
            },
            collision_radius: self.collision_radius,
            enclose_tolerance: self.enclose_tolerance,
            safety: self.safety_filter.map(|_| filter),
            search: SearchMethod::Auto,
            metrics: self.metrics,
            target_feedforward: self.target_feedforward,
            schedule,
        })
    }

    /// The scenario with this configuration's overrides (size, params, dt, the world's
    /// features, the law's parameters) applied and checked.
    fn resolved_scenario(&self) -> Result<Scenario> {
        let mut scenario = match self.n_pursuers {
            Some(0) => return Err(EncircleError::invalid("n_pursuers", 0, "must be >= 1")),
            Some(n) => {
                // Refused before anything of size n is allocated.
                crate::limits::check_batch(1, n, 0)?;
                self.scenario.clone().with_num_pursuers(n)?
            }
            None => self.scenario.clone(),
        };
        if let Some(params) = self.params {
            params.validate()?;
            scenario.params = params;
        }
        if let Some(dt) = self.dt {
            require_positive("dt", dt)?;
            scenario.dt = dt;
        }
        scenario.features = scenario.features.overridden_by(self.overrides());
        scenario.check_features()?;
        check_feedforward(self.target_feedforward, self.law)?;
        scenario.params = self.law.params(scenario.params)?;
        Ok(scenario)
    }

    /// The world features this configuration sets (see [`crate::perturbations`]: each replaces
    /// the scenario's).
    fn overrides(&self) -> Overrides {
        let sensing = self.sensing();
        let actuator = Actuator {
            tau: self.actuator_tau,
        };
        Overrides {
            target_motion: self.target_motion.clone(),
            obstacles: self.obstacles.clone(),
            schedule: self.schedule.clone(),
            sensing: (!sensing.is_exact()).then_some(sensing),
            actuator: (!actuator.is_instant()).then_some(actuator),
        }
    }

    /// The control mode of each of `n` pursuers.
    fn control_for(&self, n: usize) -> Result<Vec<ControlMode>> {
        match &self.control {
            ControlSpec::All(mode) => Ok(vec![*mode; n]),
            ControlSpec::Each(modes) if modes.len() == n => Ok(modes.clone()),
            ControlSpec::Each(modes) => Err(EncircleError::ShapeMismatch {
                name: "control".into(),
                expected: format!("{n} entries, one per pursuer"),
                got: format!("{} entries", modes.len()),
            }),
        }
    }

    /// Physics steps per decision at time step `dt` [s], and decisions per episode.
    fn step_counts(&self, dt: f64) -> Result<(usize, u32)> {
        let substeps = whole_steps("decision_dt", self.decision_dt, "dt", dt)?;
        let max_steps = whole_steps("max_time", self.max_time, "decision_dt", self.decision_dt)?;
        let max_steps = u32::try_from(max_steps).map_err(|_| {
            EncircleError::invalid(
                "max_time",
                self.max_time,
                &format!("is {max_steps} decisions; at most {} are allowed", u32::MAX),
            )
        })?;
        Ok((substeps, max_steps))
    }

    /// The reward's weights, checked, with a proximity radius within the sensing range r_s
    /// `sensing_range` [m].
    fn reward_weights(&self, sensing_range: f64) -> Result<RewardWeights> {
        let reward = RewardWeights {
            range: self.range_weight,
            collision: self.collision_penalty,
            effort: self.effort_weight,
            proximity: self.proximity_weight,
            proximity_radius: self.proximity_radius,
        };
        reward.validate()?;
        if self.proximity_radius > sensing_range {
            return Err(EncircleError::invalid(
                "proximity_radius",
                self.proximity_radius,
                &format!(
                    "must be at most the sensing range r_s = {sensing_range} m: farther pairs \
                     are not sensed"
                ),
            ));
        }
        Ok(reward)
    }

    /// The safety filter's settings, their defaults taken from the law's sensing range
    /// `sensing_range` [m] and the collision radius; checked with the filter off too, so that a
    /// configuration never holds a bad value.
    fn filter_of(&self, sensing_range: f64) -> Result<SafetyFilter> {
        let filter = SafetyFilter {
            kind: self.safety_filter.unwrap_or_default(),
            sensing_range: self.filter_range.unwrap_or(sensing_range),
            margin: self.filter_margin.unwrap_or(self.collision_radius),
            gain: self.filter_gain,
        };
        for (name, value) in [
            ("filter_range", filter.sensing_range),
            ("filter_margin", filter.margin),
            ("filter_gain", filter.gain),
        ] {
            require_positive(name, value)?;
        }
        Ok(filter)
    }

    /// The sensing perturbations of the `sensing_*` fields.
    pub fn sensing(&self) -> SensingConfig {
        SensingConfig {
            range_std: self.sensing_range_std,
            bearing_std: self.sensing_bearing_std,
            dropout: self.sensing_dropout,
            delay: self.sensing_delay,
        }
    }

    /// The configuration as TOML text that [`EnvConfig::from_toml`] reads back to an equal one.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| EncircleError::invalid("config", "?", &e.to_string()))
    }

    /// Parses TOML text (unknown keys are errors, absent keys take their defaults) and
    /// validates the result. The text is at most [`crate::limits::MAX_SCENARIO_FILE_BYTES`]
    /// (1 MiB), as a scenario file: parsing holds several times the text in memory.
    pub fn from_toml(text: &str) -> Result<Self> {
        let limit = crate::limits::MAX_SCENARIO_FILE_BYTES;
        if text.len() as u64 > limit {
            return Err(EncircleError::TooLarge {
                what: "EnvConfig TOML text".into(),
                bytes: text.len() as u128,
                limit,
                hint: String::new(),
            });
        }
        let config: Self = toml::from_str(text).map_err(|e| EncircleError::ScenarioFile {
            path: "EnvConfig".into(),
            message: e.message().to_owned(),
        })?;
        config.resolve()?;
        Ok(config)
    }
}

/// How many `step`s fit in `interval`, which must be a positive whole multiple of it.
fn whole_steps(name: &str, interval: f64, step_name: &str, step: f64) -> Result<usize> {
    require_positive(name, interval)?;
    let steps = (interval / step).round();
    if steps < 1.0 || ((steps * step) - interval).abs() > 1e-9 * interval.max(1.0) {
        return Err(EncircleError::invalid(
            name,
            interval,
            &format!("must be a positive whole multiple of {step_name} = {step}"),
        ));
    }
    if steps >= usize::MAX as f64 {
        return Err(EncircleError::invalid(name, interval, "is too many steps"));
    }
    Ok(steps as usize)
}

/// `Ok` unless the target feed-forward is asked of a law that has none (only the sliding-mode
/// law, with or without its avoidance and remedies, has one).
pub fn check_feedforward(feedforward: bool, law: LawKind) -> Result<()> {
    if feedforward && !law.is_sliding_mode() {
        return Err(EncircleError::invalid(
            "target_feedforward",
            "true",
            &format!(
                "is only defined for the sliding-mode laws, not \"{}\"",
                law.name()
            ),
        ));
    }
    Ok(())
}

/// Parses the name of a safety filter: `"none"` (off) or a [`FilterKind`] name; the error
/// lists every allowed name.
pub fn parse_safety_filter(name: &str) -> Result<Option<FilterKind>> {
    if name == "none" {
        return Ok(None);
    }
    FilterKind::parse(name)
        .map(Some)
        .map_err(|_| EncircleError::UnknownOption {
            what: "safety_filter".into(),
            value: name.into(),
            allowed: Choices::NoneOr(&FilterKind::NAMES)
                .names()
                .unwrap_or_default()
                .join(", "),
        })
}

/// The safety filter in a configuration file: absent or `"none"` (off), or a kind's name.
mod filter_serde {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serializer};

    use crate::safety::FilterKind;

    pub fn serialize<S: Serializer>(kind: &Option<FilterKind>, ser: S) -> Result<S::Ok, S::Error> {
        ser.serialize_str(kind.map_or("none", FilterKind::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<Option<FilterKind>, D::Error> {
        let name = Option::<String>::deserialize(de)?;
        match name {
            None => Ok(None),
            Some(name) => super::parse_safety_filter(&name).map_err(D::Error::custom),
        }
    }
}

/// A scenario in a configuration file: the name of an unchanged built-in, or its whole table.
mod scenario_serde {
    use serde::de::Error as _;
    use serde::ser::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::scenario::Scenario;

    pub fn serialize<S: Serializer>(scenario: &Scenario, ser: S) -> Result<S::Ok, S::Error> {
        if Scenario::builtin(&scenario.name).is_ok_and(|b| b == *scenario) {
            return ser.serialize_str(&scenario.name);
        }
        // The scenario's own file format is the one serde form it has.
        let table: toml::Table = toml::from_str(&scenario.to_toml()).map_err(S::Error::custom)?;
        table.serialize(ser)
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Name(String),
        Table(toml::Table),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<Scenario, D::Error> {
        match Raw::deserialize(de)? {
            Raw::Name(name) => Scenario::load(&name).map_err(D::Error::custom),
            Raw::Table(table) => {
                let text = toml::to_string(&table).map_err(D::Error::custom)?;
                Scenario::from_toml(&text, "scenario").map_err(D::Error::custom)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_resolve() {
        let (r, e) = EnvConfig::default().resolve().unwrap();
        assert_eq!((e.substeps, e.max_steps, r.num_pursuers()), (25, 480, 6));
        assert_eq!(r.control, vec![ControlMode::Residual; 6]);
    }

    #[test]
    fn overrides_reach_the_resolved_scenario() {
        let config = EnvConfig {
            params: Some(GuidanceParams {
                k: 5.0,
                ..Default::default()
            }),
            dt: Some(0.05),
            n_pursuers: Some(9),
            ..Default::default()
        };
        let (r, e) = config.resolve().unwrap();
        assert_eq!((r.scenario.params.k, r.scenario.dt), (5.0, 0.05));
        assert_eq!((r.num_pursuers(), e.substeps), (9, 5));
    }

    #[test]
    fn fields_table_matches_the_schema() {
        let text = EnvConfig {
            n_pursuers: Some(6),
            params: Some(GuidanceParams::default()),
            dt: Some(0.01),
            filter_range: Some(50.0),
            filter_margin: Some(5.0),
            target_motion: Some(TargetMotion::Evasive {
                speed: 0.3,
                turn_rate: 0.5,
            }),
            obstacles: Some(ObstacleSpec::List(vec![
                crate::perturbations::obstacles::Obstacle::Line {
                    radius: 1.0,
                    x: 0.0,
                    y: 0.0,
                    vx: 1.0,
                    vy: 0.0,
                },
            ])),
            schedule: Some(Vec::new()),
            ..Default::default()
        }
        .to_toml()
        .unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        let mut names: Vec<_> = FIELDS.iter().map(|f| f.name).collect();
        let mut keys: Vec<_> = table.keys().map(String::as_str).collect();
        names.sort_unstable();
        keys.sort_unstable();
        assert_eq!(names, keys);
    }

    #[test]
    fn every_law_name_resolves_and_the_remedied_law_is_its_preset() {
        for name in LawKind::NAMES {
            let law = LawKind::parse(name).unwrap();
            assert_eq!(law.name(), name);
            EnvConfig {
                law,
                ..Default::default()
            }
            .resolve()
            .unwrap();
        }
        let resolved = |law, params| {
            EnvConfig {
                law,
                params,
                ..Default::default()
            }
            .resolve_settings()
            .unwrap()
            .scenario
            .params
        };
        let remedied = resolved(LawKind::Remedied, None);
        assert_eq!(remedied, GuidanceParams::remedied());
        assert_eq!(
            resolved(LawKind::Remedied, Some(remedied)),
            resolved(LawKind::SlidingMode, Some(GuidanceParams::remedied()))
        );
        // Other parameters compose; a remedy set to another value is refused.
        let k5 = GuidanceParams {
            k: 5.0,
            ..Default::default()
        };
        assert_eq!(resolved(LawKind::Remedied, Some(k5)).k, 5.0);
        assert!(!resolved(LawKind::NoAvoidance, None).avoidance);
        let err = EnvConfig {
            law: LawKind::Remedied,
            params: Some(GuidanceParams {
                rotation_guard: 0.2,
                ..Default::default()
            }),
            ..Default::default()
        }
        .resolve()
        .unwrap_err()
        .to_string();
        assert!(err.contains("`rotation_guard`"), "{err}");
    }

    #[test]
    fn the_groups_partition_the_fields() {
        let perturbations: Vec<_> = group_fields(Group::Perturbation).collect();
        assert_eq!(
            perturbations,
            [
                "sensing_range_std",
                "sensing_bearing_std",
                "sensing_dropout",
                "sensing_delay",
                "actuator_tau"
            ]
        );
        let total: usize = (0..Group::NAMES.len())
            .map(|i| FIELDS.iter().filter(|f| f.group as usize == i).count())
            .sum();
        assert_eq!(total, FIELDS.len());
        let filter = FIELDS.iter().find(|f| f.name == "safety_filter").unwrap();
        let names = filter.choices.names().unwrap();
        assert_eq!((names[0], &names[1..]), ("none", &FilterKind::NAMES[..]));
    }

    #[test]
    fn the_safety_filter_resolves_its_defaults_and_names() {
        assert_eq!(
            EnvConfig::default().resolve_settings().unwrap().safety,
            None
        );
        let config = EnvConfig {
            safety_filter: Some(FilterKind::WorstCase),
            collision_radius: 3.0,
            ..Default::default()
        };
        let safety = config.resolve_settings().unwrap().safety.unwrap();
        assert_eq!(
            (
                safety.kind,
                safety.sensing_range,
                safety.margin,
                safety.gain
            ),
            (
                FilterKind::WorstCase,
                50.0,
                3.0,
                SafetyFilter::default().gain
            )
        );
        assert_eq!(
            EnvConfig::from_toml(&config.to_toml().unwrap()).unwrap(),
            config
        );
        let off = EnvConfig::from_toml("safety_filter = \"none\"").unwrap();
        assert_eq!(off, EnvConfig::default());
        let err = EnvConfig::from_toml("safety_filter = \"qp\"")
            .unwrap_err()
            .to_string();
        let allowed = format!("none, {}", FilterKind::NAMES.join(", "));
        assert!(err.contains(&allowed), "{err}");
        let err = parse_safety_filter("cbf").unwrap_err();
        assert!(matches!(err, EncircleError::UnknownOption { .. }));
    }

    #[test]
    fn toml_round_trip_and_unknown_keys() {
        let mut config = EnvConfig {
            control: ControlSpec::Each(vec![ControlMode::Residual; 6]),
            on_collision: CollisionPolicy::Penalize,
            proximity_weight: 2.0,
            ..Default::default()
        };
        let back = EnvConfig::from_toml(&config.to_toml().unwrap()).unwrap();
        assert_eq!(back, config);
        // A changed scenario is written whole.
        config.scenario.duration = 30.0;
        let text = config.to_toml().unwrap();
        assert!(text.contains("duration"), "{text}");
        assert_eq!(EnvConfig::from_toml(&text).unwrap(), config);
        let err = EnvConfig::from_toml("colision_radius = 3.0")
            .unwrap_err()
            .to_string();
        assert!(err.contains("colision_radius"), "{err}");
    }

    #[test]
    fn every_rule_names_its_keyword() {
        let bad: Vec<(EnvConfig, &str)> = vec![
            (
                EnvConfig {
                    residual_scale: 0.0,
                    ..Default::default()
                },
                "residual_scale",
            ),
            (
                EnvConfig {
                    decision_dt: 0.015,
                    ..Default::default()
                },
                "decision_dt",
            ),
            (
                EnvConfig {
                    dt: Some(-1.0),
                    ..Default::default()
                },
                "dt",
            ),
            (
                EnvConfig {
                    max_time: 0.3,
                    ..Default::default()
                },
                "max_time",
            ),
            (
                EnvConfig {
                    max_time: 1e12,
                    ..Default::default()
                },
                "max_time",
            ),
            (
                EnvConfig {
                    collision_radius: f64::NAN,
                    ..Default::default()
                },
                "collision_radius",
            ),
            (
                EnvConfig {
                    enclose_tolerance: 0.0,
                    ..Default::default()
                },
                "enclose_tolerance",
            ),
            (
                EnvConfig {
                    neighbours: 17,
                    ..Default::default()
                },
                "neighbours",
            ),
            (
                EnvConfig {
                    range_weight: -1.0,
                    ..Default::default()
                },
                "range_weight",
            ),
            (
                EnvConfig {
                    collision_penalty: f64::NAN,
                    ..Default::default()
                },
                "collision_penalty",
            ),
            (
                EnvConfig {
                    effort_weight: -0.1,
                    ..Default::default()
                },
                "effort_weight",
            ),
            (
                EnvConfig {
                    proximity_weight: f64::INFINITY,
                    ..Default::default()
                },
                "proximity_weight",
            ),
            (
                EnvConfig {
                    proximity_radius: 0.0,
                    ..Default::default()
                },
                "proximity_radius",
            ),
            (
                EnvConfig {
                    proximity_radius: 60.0,
                    ..Default::default()
                },
                "proximity_radius",
            ),
            (
                EnvConfig {
                    filter_range: Some(0.0),
                    ..Default::default()
                },
                "filter_range",
            ),
            (
                EnvConfig {
                    filter_margin: Some(f64::NAN),
                    ..Default::default()
                },
                "filter_margin",
            ),
            (
                EnvConfig {
                    filter_gain: -2.0,
                    ..Default::default()
                },
                "filter_gain",
            ),
            (
                EnvConfig {
                    n_pursuers: Some(0),
                    ..Default::default()
                },
                "n_pursuers",
            ),
            (
                EnvConfig {
                    obstacles: Some(ObstacleSpec::List(vec![])),
                    ..Default::default()
                },
                "obstacles",
            ),
            (
                EnvConfig {
                    control: ControlSpec::Each(vec![ControlMode::Direct; 2]),
                    ..Default::default()
                },
                "control",
            ),
            (
                EnvConfig {
                    params: Some(GuidanceParams {
                        speed: 0.0,
                        ..Default::default()
                    }),
                    ..Default::default()
                },
                "speed",
            ),
        ];
        for (config, name) in bad {
            let err = config.resolve().unwrap_err().to_string();
            assert!(err.contains(&format!("`{name}")), "{name}: {err}");
        }
    }
}
