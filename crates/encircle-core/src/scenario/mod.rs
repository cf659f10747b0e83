//! Scenarios: initial conditions, the target, guidance parameters and a duration, built in or
//! loaded from TOML.
//!
//! A scenario file (every key but the pursuers is optional; units SI, angles in radians):
//!
//! ```toml
//! name = "two-pursuers"
//! description = "Two pursuers from the east"
//! duration = 60.0          # simulated time [s], default 60
//! dt = 0.01                # physics step [s], default 0.01
//!
//! [target]                 # default: stationary at the origin
//! x = 0.0
//! y = 0.0                  # vx, vy [m/s]: a constant velocity (default 0)
//!
//! [target_motion]          # or how the target moves, speeds in units of v (see
//! kind = "evasive"         # `crate::perturbations::target_motion`); not together with vx, vy
//! speed = 0.3
//! turn_rate = 0.5
//!
//! [params]                 # guidance parameters; omitted ones keep the paper's values
//! k = 10.0
//!
//! [[pursuers]]             # polar: range [m] and polar angle [rad] about the target, bearing sigma [rad]
//! range = 400.0
//! angle = 0.0
//! bearing = 0.3
//!
//! [[pursuers]]             # or Cartesian: x, y [m], heading chi [rad]
//! x = 0.0
//! y = 500.0
//! heading = -1.2
//! ```
//!
//! `[[schedule]]` tables (optional) add pursuers joining and leaving mid-episode in the RL
//! environment (see [`crate::perturbations::schedule`]); `encircle run` and [`crate::trajectory`] do not use
//! them.
//!
//! Instead of `[[pursuers]]`, a `[random_annulus]` table draws them from a seed:
//! `n` (default 6), `range = [200.0, 700.0]` [m], `bearing = [0.05, 1.5707963267948966]` [rad];
//! the polar angle is uniform on [0, 2 pi). `min_separation` [m] (default 0: off) redraws a
//! pursuer that starts closer than that to one drawn before it ([`RandomAnnulus`]).
//!
//! An `[obstacles]` table adds dynamic obstacles ([`crate::perturbations::obstacles`]): `count`, `radius` [m],
//! `speed` (in units of v) and `motion = "line"` or `"circle"`, drawn at each reset, or
//! `list = [{radius, x, y, vx, vy}, {radius, cx, cy, orbit_radius, angular_speed, phase}]`.
//!
//! A `[sensing]` table perturbs what the pursuers sense ([`crate::perturbations::sensing`]): `range_std` [m],
//! `bearing_std` [rad], `dropout` (a probability) and `delay` [physics steps]; an `[actuator]`
//! table gives their lateral acceleration a first-order lag `tau` [s] ([`crate::perturbations::actuator`]).
//! Both default to the paper's exact sensing and instantaneous actuator, and they act in the
//! RL environments and in `encircle run` alike. These tables, with `[target_motion]`,
//! `[obstacles]` and `[[schedule]]`, are the scenario's [`Features`]; what an `EnvConfig`
//! sets of them replaces the scenario's (the one rule of [`crate::perturbations`]).
//!
//! Every field is checked: `name` is an identifier (letters, digits, `_` and `-`, at most 64
//! characters: it names output folders, never a path), `dt <= duration` (a run has at least one
//! step), intervals are `[min, max]` with exactly two finite numbers, `min <= max` and a finite
//! span, ranges are >= 0, and coordinates at most [`MAX_COORDINATE`] in magnitude. A file is at
//! most [`crate::limits::MAX_SCENARIO_FILE_BYTES`]; parse errors give the line, the column, the
//! key and the parser's reason, never the file's text.

mod builtin;

pub use builtin::BUILTIN;

use std::f64::consts::{FRAC_PI_2, PI};
use std::io::Read;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{number, require_finite, require_non_negative, EncircleError, Result};
use crate::geometry::kinematics::{
    require_coordinates, InitialPursuer, PursuerState, TargetState, MAX_COORDINATE,
};
use crate::laws::guidance::GuidanceParams;
use crate::limits::{self, MAX_SCENARIO_FILE_BYTES};
use crate::perturbations::actuator::Actuator;
use crate::perturbations::obstacles::{Obstacle, ObstacleSpec};
use crate::perturbations::sensing::SensingConfig;
use crate::perturbations::target_motion::TargetMotion;
use crate::perturbations::Features;

/// Longest scenario name (it names output folders and files).
pub const MAX_NAME_LEN: usize = 64;

/// The random stream of environment `env_index` under `seed`: ChaCha8 keyed by the seed, one
/// stream per environment, so environment e draws the same numbers whatever the batch size
/// or thread count.
pub fn env_rng(seed: u64, env_index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(env_index);
    rng
}

/// One `[[pursuers]]` table as written: either the polar or the Cartesian keys. Parsed as one
/// struct (not an untagged enum) so that a misspelt key is reported by name.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PursuerEntry {
    #[serde(skip_serializing_if = "Option::is_none")]
    range: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    bearing: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    y: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    heading: Option<f64>,
}

impl PursuerEntry {
    fn parse(&self, k: usize) -> std::result::Result<InitialPursuer, String> {
        match *self {
            Self {
                range: Some(range),
                angle: Some(angle),
                bearing: Some(bearing),
                x: None,
                y: None,
                heading: None,
            } => Ok(InitialPursuer::Polar {
                range,
                angle,
                bearing,
            }),
            Self {
                x: Some(x),
                y: Some(y),
                heading: Some(heading),
                range: None,
                angle: None,
                bearing: None,
            } => Ok(InitialPursuer::Cartesian { x, y, heading }),
            _ => Err(format!(
                "pursuers[{k}] needs either range, angle and bearing, or x, y and heading"
            )),
        }
    }

    fn from(p: &InitialPursuer) -> Self {
        match *p {
            InitialPursuer::Polar {
                range,
                angle,
                bearing,
            } => Self {
                range: Some(range),
                angle: Some(angle),
                bearing: Some(bearing),
                ..Self::default()
            },
            InitialPursuer::Cartesian { x, y, heading } => Self {
                x: Some(x),
                y: Some(y),
                heading: Some(heading),
                ..Self::default()
            },
        }
    }
}

/// Pursuers drawn uniformly: range in `range` [m], polar angle in [0, 2 pi), bearing in
/// `bearing` [rad].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RandomAnnulus {
    /// Number of pursuers. Default 6.
    pub n: usize,
    /// Range interval [m]. Default [200, 700].
    pub range: [f64; 2],
    /// Bearing interval [rad]. Default [0.05, pi/2].
    pub bearing: [f64; 2],
    /// Smallest distance [m] between two starting pursuers. Default 0 (off: every seed draws
    /// what it drew before this option). A pursuer drawn closer than this to one drawn before
    /// it is drawn again, at most [`MAX_REDRAWS`] times (the last draw stands after that);
    /// validation refuses a separation whose discs would cover more than
    /// [`MAX_SEPARATION_COVER`] of the annulus, where redraws would run out.
    #[serde(skip_serializing_if = "is_zero")]
    pub min_separation: f64,
}

/// Redraws of one pursuer under [`RandomAnnulus::min_separation`].
pub const MAX_REDRAWS: usize = 1000;

/// The largest fraction of the annulus' area that `n` discs of diameter
/// [`RandomAnnulus::min_separation`] may cover (random sequential packing jams near 0.55, and
/// redraws grow fast well before).
pub const MAX_SEPARATION_COVER: f64 = 0.3;

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for RandomAnnulus {
    fn default() -> Self {
        Self {
            n: 6,
            range: [200.0, 700.0],
            bearing: [0.05, FRAC_PI_2],
            min_separation: 0.0,
        }
    }
}

impl RandomAnnulus {
    /// `Ok` if `min_separation` is finite, >= 0 and leaves room for `n` pursuers
    /// ([`MAX_SEPARATION_COVER`]).
    fn check_separation(&self) -> Result<()> {
        let s = self.min_separation;
        let area = PI * (self.range[1].powi(2) - self.range[0].powi(2));
        let cover = self.n as f64 * PI * (s / 2.0).powi(2);
        if !(s.is_finite() && s >= 0.0) || (s > 0.0 && cover > MAX_SEPARATION_COVER * area) {
            return Err(EncircleError::invalid(
                "random_annulus.min_separation",
                number(s),
                &format!(
                    "must be >= 0 [m] and small enough that {} discs of that diameter cover at                      most {MAX_SEPARATION_COVER} of the annulus {:?} m",
                    self.n, self.range
                ),
            ));
        }
        Ok(())
    }

    /// One pursuer's polar draw, in the fixed order (range, angle, bearing) that keeps seeds
    /// stable across versions.
    fn draw(&self, rng: &mut ChaCha8Rng) -> InitialPursuer {
        let range = rng.random_range(self.range[0]..=self.range[1]);
        let angle = rng.random_range(0.0..2.0 * PI);
        let bearing = rng.random_range(self.bearing[0]..=self.bearing[1]);
        InitialPursuer::Polar {
            range,
            angle,
            bearing,
        }
    }

    /// Fills `out` around `target`, redrawing a pursuer closer than `min_separation` to an
    /// earlier one (none is redrawn when it is 0, so the stream is the one of old).
    fn fill(&self, target: &TargetState, rng: &mut ChaCha8Rng, out: &mut [PursuerState]) {
        let min_sq = self.min_separation * self.min_separation;
        for k in 0..out.len() {
            for _ in 0..=MAX_REDRAWS {
                out[k] = self.draw(rng).state(target);
                let (placed, rest) = out.split_at(k);
                let p = &rest[0];
                if placed
                    .iter()
                    .all(|q| (p.x - q.x).powi(2) + (p.y - q.y).powi(2) >= min_sq)
                {
                    break;
                }
            }
        }
    }
}

/// The `[random_annulus]` table as written: intervals as lists, so that a list of the wrong
/// length is an error instead of being cut to two numbers.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomAnnulusEntry {
    n: Option<usize>,
    range: Option<Vec<f64>>,
    bearing: Option<Vec<f64>>,
    min_separation: Option<f64>,
}

impl RandomAnnulusEntry {
    fn parse(self) -> Result<RandomAnnulus> {
        let defaults = RandomAnnulus::default();
        let pair = |name: &str, given: Option<Vec<f64>>, default: [f64; 2]| match given {
            None => Ok(default),
            Some(v) => {
                <[f64; 2]>::try_from(v.as_slice()).map_err(|_| EncircleError::ShapeMismatch {
                    name: name.into(),
                    expected: "[min, max]: exactly 2 numbers".into(),
                    got: format!("{} numbers", v.len()),
                })
            }
        };
        Ok(RandomAnnulus {
            n: self.n.unwrap_or(defaults.n),
            range: pair("random_annulus.range", self.range, defaults.range)?,
            bearing: pair("random_annulus.bearing", self.bearing, defaults.bearing)?,
            min_separation: self.min_separation.unwrap_or(defaults.min_separation),
        })
    }
}

/// Where the pursuers start.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// A fixed list.
    Pursuers(Vec<InitialPursuer>),
    /// Drawn from the environment's random stream at each reset.
    RandomAnnulus(RandomAnnulus),
}

/// A scenario: everything needed to start a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// One line for people.
    pub description: String,
    /// The target.
    pub target: TargetState,
    /// Guidance parameters.
    pub params: GuidanceParams,
    /// Simulated time [s].
    pub duration: f64,
    /// Physics step [s].
    pub dt: f64,
    /// Initial conditions.
    pub layout: Layout,
    /// How the target moves, the obstacles, the schedule, the sensing and the actuator (the
    /// `[target_motion]`, `[obstacles]`, `[[schedule]]`, `[sensing]` and `[actuator]` tables;
    /// all off for the built-ins but `moving-target`, `evasive-target`, `obstacles` and
    /// `join-leave`).
    pub features: Features,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    #[serde(default)]
    description: String,
    #[serde(default)]
    target: Option<TargetState>,
    target_motion: Option<TargetMotion>,
    #[serde(default)]
    params: GuidanceParams,
    duration: Option<f64>,
    dt: Option<f64>,
    pursuers: Option<Vec<PursuerEntry>>,
    random_annulus: Option<RandomAnnulusEntry>,
    #[serde(default)]
    obstacles: Option<ObstacleSpec>,
    #[serde(default)]
    schedule: Vec<crate::perturbations::schedule::Event>,
    #[serde(default)]
    sensing: SensingConfig,
    actuator: Option<Actuator>,
}

/// What [`Scenario::to_toml`] writes: the same keys, every one given.
#[derive(Serialize)]
struct ScenarioOut<'a> {
    name: &'a str,
    description: &'a str,
    target: TargetState,
    #[serde(skip_serializing_if = "Option::is_none")]
    target_motion: Option<&'a TargetMotion>,
    params: GuidanceParams,
    duration: f64,
    dt: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pursuers: Option<Vec<PursuerEntry>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    random_annulus: Option<RandomAnnulus>,
    #[serde(skip_serializing_if = "Option::is_none")]
    obstacles: Option<&'a ObstacleSpec>,
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    schedule: &'a [crate::perturbations::schedule::Event],
    #[serde(skip_serializing_if = "SensingConfig::is_exact")]
    sensing: SensingConfig,
    #[serde(skip_serializing_if = "Option::is_none")]
    actuator: Option<Actuator>,
}

const DEFAULT_DURATION: f64 = 60.0;
const DEFAULT_DT: f64 = 0.01;

impl Scenario {
    fn new(name: &str, description: &str, duration: f64, layout: Layout) -> Self {
        Self {
            name: name.to_owned(),
            description: description.to_owned(),
            target: TargetState::default(),
            params: GuidanceParams::default(),
            duration,
            dt: DEFAULT_DT,
            layout,
            features: Features::default(),
        }
    }

    /// A built-in name, or else a path to a TOML file (a regular file of at most
    /// [`MAX_SCENARIO_FILE_BYTES`]).
    pub fn load(name_or_path: &str) -> Result<Self> {
        if BUILTIN.contains(&name_or_path)
            || !(name_or_path.ends_with(".toml") || Path::new(name_or_path).exists())
        {
            return Self::builtin(name_or_path);
        }
        let text = read_scenario_file(name_or_path)?;
        Self::from_toml(&text, name_or_path)
    }

    /// Parses a scenario from TOML text; `origin` names it in errors and, reduced to an
    /// identifier, is the default name.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let file_err = |message: String| EncircleError::ScenarioFile {
            path: origin.into(),
            message,
        };
        if text.len() as u64 > MAX_SCENARIO_FILE_BYTES {
            return Err(EncircleError::TooLarge {
                what: format!("scenario text `{origin}`"),
                bytes: text.len() as u128,
                limit: MAX_SCENARIO_FILE_BYTES,
                hint: String::new(),
            });
        }
        let raw: ScenarioFile = parse_toml(text).map_err(file_err)?;
        let layout = match (raw.pursuers, raw.random_annulus) {
            (Some(list), None) => Layout::Pursuers(
                list.iter()
                    .enumerate()
                    .map(|(k, p)| p.parse(k))
                    .collect::<std::result::Result<_, _>>()
                    .map_err(file_err)?,
            ),
            (None, Some(annulus)) => Layout::RandomAnnulus(annulus.parse()?),
            _ => {
                return Err(file_err(
                    "give exactly one of `[[pursuers]]` or `[random_annulus]`".into(),
                ))
            }
        };
        let scenario = Self {
            name: raw.name.unwrap_or_else(|| default_name(origin)),
            description: raw.description,
            target: raw.target.unwrap_or_default(),
            params: raw.params,
            duration: raw.duration.unwrap_or(DEFAULT_DURATION),
            dt: raw.dt.unwrap_or(DEFAULT_DT),
            layout,
            features: Features {
                target_motion: raw.target_motion,
                obstacles: raw.obstacles,
                schedule: raw.schedule,
                sensing: raw.sensing,
                actuator: raw.actuator.unwrap_or_default(),
            },
        };
        scenario.validate()?;
        Ok(scenario)
    }

    /// The scenario as TOML text that [`Scenario::from_toml`] reads back to an equal scenario.
    pub fn to_toml(&self) -> String {
        let (pursuers, random_annulus) = match &self.layout {
            Layout::Pursuers(list) => (Some(list.iter().map(PursuerEntry::from).collect()), None),
            Layout::RandomAnnulus(a) => (None, Some(*a)),
        };
        let f = &self.features;
        let file = ScenarioOut {
            name: &self.name,
            description: &self.description,
            target: self.target,
            target_motion: f.target_motion.as_ref(),
            params: self.params,
            duration: self.duration,
            dt: self.dt,
            pursuers,
            random_annulus,
            obstacles: f.obstacles.as_ref(),
            schedule: &f.schedule,
            sensing: f.sensing,
            actuator: (!f.actuator.is_instant()).then_some(f.actuator),
        };
        // Serialising plain numbers and strings cannot fail.
        toml::to_string(&file).unwrap_or_default()
    }

    /// Checks every field of the scenario (see the module documentation for the rules).
    pub fn validate(&self) -> Result<()> {
        validate_name(&self.name)?;
        self.params.validate()?;
        // Both positive, dt <= duration, and a countable number of steps.
        crate::geometry::kinematics::steps_for(self.duration, self.dt)?;
        let t = &self.target;
        require_finite("target", &[t.x, t.y, t.vx, t.vy])?;
        require_coordinates("target", &[t.x, t.y])?;
        self.check_features()?;
        match &self.layout {
            Layout::Pursuers(list) => {
                if list.is_empty() {
                    return Err(EncircleError::invalid(
                        "pursuers",
                        0,
                        "at least one pursuer is needed",
                    ));
                }
                for (k, p) in list.iter().enumerate() {
                    let name = format!("pursuers[{k}]");
                    match *p {
                        InitialPursuer::Polar {
                            range,
                            angle,
                            bearing,
                        } => {
                            require_non_negative(&format!("{name}.range"), range)?;
                            require_coordinates(&format!("{name}.range"), &[range])?;
                            require_finite(&name, &[angle, bearing])?;
                        }
                        InitialPursuer::Cartesian { x, y, heading } => {
                            require_finite(&name, &[x, y, heading])?;
                        }
                    }
                    let s = p.state(t);
                    require_coordinates(&name, &[s.x, s.y])?;
                }
            }
            Layout::RandomAnnulus(a) => {
                validate_count("random_annulus.n", a.n)?;
                require_interval("random_annulus.range", a.range)?;
                if a.range[0] < 0.0 || a.range[1] > MAX_COORDINATE {
                    return Err(EncircleError::invalid(
                        "random_annulus.range",
                        format!("{:?}", a.range),
                        &format!("must be [min, max] with 0 <= min <= max <= {MAX_COORDINATE:e}"),
                    ));
                }
                require_interval("random_annulus.bearing", a.bearing)?;
                a.check_separation()?;
            }
        }
        // Everything but the bound by the episode's length, which the RL configuration sets.
        crate::perturbations::schedule::Schedule::resolve(
            &self.features.schedule,
            self.num_pursuers(),
            self.dt,
            f64::INFINITY,
            self.params.radius,
        )?;
        Ok(())
    }

    /// Checks the scenario's features (see [`crate::perturbations`]) but its schedule, which
    /// depends on the episode's length: after a configuration has overridden them, too.
    pub fn check_features(&self) -> Result<()> {
        if let Some(motion) = &self.features.target_motion {
            check_target_motion("target_motion", motion, &self.target)?;
        }
        self.features.validate()
    }

    /// Number of pursuers.
    pub fn num_pursuers(&self) -> usize {
        match &self.layout {
            Layout::Pursuers(list) => list.len(),
            Layout::RandomAnnulus(a) => a.n,
        }
    }

    /// Replaces the number of pursuers of a random layout (fixed layouts keep theirs).
    pub fn with_num_pursuers(mut self, n: usize) -> Result<Self> {
        validate_count("n_pursuers", n)?;
        match &mut self.layout {
            Layout::RandomAnnulus(a) => a.n = n,
            Layout::Pursuers(list) if list.len() != n => {
                return Err(EncircleError::invalid(
                    "n_pursuers",
                    n,
                    &format!(
                        "scenario `{}` has exactly {} pursuers",
                        self.name,
                        list.len()
                    ),
                ))
            }
            Layout::Pursuers(_) => {}
        }
        self.validate()?;
        Ok(self)
    }

    /// Writes the initial states into `out` (length [`Scenario::num_pursuers`]), drawing from
    /// `rng` for random layouts.
    pub fn fill_initial_states(&self, rng: &mut ChaCha8Rng, out: &mut [PursuerState]) {
        match &self.layout {
            Layout::Pursuers(list) => {
                for (slot, p) in out.iter_mut().zip(list) {
                    *slot = p.state(&self.target);
                }
            }
            Layout::RandomAnnulus(a) => a.fill(&self.target, rng, out),
        }
    }

    /// The episode's obstacles into `out`, drawn from `rng` when they are random: what a reset
    /// draws after [`Scenario::fill_initial_states`] (nothing without obstacles).
    pub fn fill_obstacles(&self, rng: &mut ChaCha8Rng, out: &mut Vec<Obstacle>) {
        match &self.features.obstacles {
            Some(spec) => spec.fill(rng, &self.target, &self.params, self.duration, out),
            None => out.clear(),
        }
    }

    /// The initial states for `seed` (environment 0's stream).
    pub fn initial_states(&self, seed: u64) -> Vec<PursuerState> {
        let mut out = vec![PursuerState::default(); self.num_pursuers()];
        self.fill_initial_states(&mut env_rng(seed, 0), &mut out);
        out
    }
}

/// `Ok` if `motion` is valid and `target` has no velocity of its own: a target moves by its
/// `[target]` vx, vy [m/s] or by a motion, not both.
fn check_target_motion(name: &str, motion: &TargetMotion, target: &TargetState) -> Result<()> {
    motion.validate()?;
    if target.vx != 0.0 || target.vy != 0.0 {
        return Err(EncircleError::invalid(
            name,
            motion.kind(),
            &format!(
                "cannot be combined with the target's own velocity vx = {}, vy = {} m/s: give \
                 either `[target]` vx, vy (a constant velocity in m/s) or a target motion",
                number(target.vx),
                number(target.vy)
            ),
        ));
    }
    Ok(())
}

/// `Ok` if `n` pursuers can be simulated at all: at least one, and within the memory limit.
fn validate_count(name: &str, n: usize) -> Result<()> {
    if n == 0 {
        return Err(EncircleError::invalid(name, 0, "must be >= 1"));
    }
    limits::check_batch(1, n, 0).map_err(|e| match e {
        EncircleError::InvalidParameter { value, allowed, .. } => EncircleError::InvalidParameter {
            name: name.into(),
            value,
            allowed,
        },
        EncircleError::TooLarge {
            bytes, limit, hint, ..
        } => EncircleError::TooLarge {
            what: format!("`{name}` = {n} pursuers"),
            bytes,
            limit,
            hint,
        },
        other => other,
    })
}

/// `Ok` if `name` is an identifier: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `_` or `-`.
fn validate_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        let shown: String = name.chars().take(MAX_NAME_LEN + 1).collect();
        Err(EncircleError::invalid(
            "name",
            format!("{shown:?}"),
            &format!(
                "must be 1 to {MAX_NAME_LEN} letters, digits, `_` or `-` (it names output \
                 folders, so never a path)"
            ),
        ))
    }
}

/// The name of a scenario read from `origin` without a `name`: the file stem reduced to an
/// identifier, or "scenario".
fn default_name(origin: &str) -> String {
    let stem = Path::new(origin)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name: String = stem
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
        .take(MAX_NAME_LEN)
        .collect();
    if name.is_empty() {
        "scenario".into()
    } else {
        name
    }
}

/// `Ok` if `v` is `[min, max]` with finite ends, `min <= max` and a finite span (a uniform
/// draw from it needs `max - min` finite).
fn require_interval(name: &str, v: [f64; 2]) -> Result<()> {
    if v[0].is_finite() && v[1].is_finite() && v[0] <= v[1] && (v[1] - v[0]).is_finite() {
        Ok(())
    } else {
        Err(EncircleError::invalid(
            name,
            format!("{v:?}"),
            "must be [min, max] with finite min <= max and a finite max - min",
        ))
    }
}

/// Reads a scenario file: a regular file of at most [`MAX_SCENARIO_FILE_BYTES`], checked
/// before and while reading (files under /proc report size 0).
fn read_scenario_file(path: &str) -> Result<String> {
    let file_err = |message: String| EncircleError::ScenarioFile {
        path: path.into(),
        message,
    };
    let too_large = |bytes: u64| EncircleError::TooLarge {
        what: format!("scenario file `{path}`"),
        bytes: u128::from(bytes),
        limit: MAX_SCENARIO_FILE_BYTES,
        hint: String::new(),
    };
    // Checked before opening, as opening a FIFO would block until someone writes to it.
    let meta = std::fs::metadata(path).map_err(|e| file_err(e.to_string()))?;
    if !meta.is_file() {
        return Err(file_err("is not a regular file".into()));
    }
    if meta.len() > MAX_SCENARIO_FILE_BYTES {
        return Err(too_large(meta.len()));
    }
    let file = std::fs::File::open(path).map_err(|e| file_err(e.to_string()))?;
    let mut text = String::new();
    file.take(MAX_SCENARIO_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| file_err(e.to_string()))?;
    if text.len() as u64 > MAX_SCENARIO_FILE_BYTES {
        return Err(too_large(text.len() as u64));
    }
    Ok(text)
}

/// Parses the TOML text into the file's schema. The error gives the line and column, the key
/// and the parser's reason with any quoted value left out, never a line of the text: a path
/// such as /proc/self/environ must not put the file's contents into a message.
fn parse_toml(text: &str) -> std::result::Result<ScenarioFile, String> {
    let position = |span: Option<std::ops::Range<usize>>| {
        span.map_or(String::new(), |s| {
            let before = &text.as_bytes()[..s.start.min(text.len())];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            let start = before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |p| p + 1);
            let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
            format!("line {line}, column {column}: ")
        })
    };
    let deserializer = toml::de::Deserializer::parse(text)
        .map_err(|e| format!("{}{}", position(e.span()), redact_values(e.message())))?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let key = if key == "." {
            String::new()
        } else {
            format!("`{key}`: ")
        };
        format!(
            "{}{key}{}",
            position(inner.span()),
            redact_values(inner.message())
        )
    })
}

/// serde's "invalid type: string \"...\", expected f64" with the value left out.
fn redact_values(reason: &str) -> String {
    for prefix in ["invalid type: ", "invalid value: "] {
        if let Some((unexpected, expected)) = reason
            .strip_prefix(prefix)
            .and_then(|rest| rest.rsplit_once(", expected "))
        {
            let kind = unexpected.split(['"', '`']).next().unwrap_or("").trim();
            return format!("{prefix}{kind}, expected {expected}");
        }
    }
    reason.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_load_and_validate() {
        for name in BUILTIN {
            let s = Scenario::load(name).unwrap();
            s.validate().unwrap();
            assert_eq!(s.initial_states(7).len(), s.num_pursuers());
        }
        let err = Scenario::load("paper-seven").unwrap_err().to_string();
        assert!(err.contains("paper-seven") && err.contains("paper-six"));
    }

    #[test]
    fn huge_polar_angles_give_a_finite_heading() {
        // Found by the API fuzzer: angle + pi + bearing overflowed to inf.
        let s = InitialPursuer::Polar {
            range: 0.0,
            angle: 8.988465674311579e307,
            bearing: 8.98846567431158e307,
        }
        .state(&TargetState::default());
        assert!(
            s.x.is_finite() && s.y.is_finite() && s.heading.is_finite(),
            "{s:?}"
        );
    }

    #[test]
    fn polar_initial_condition_has_the_requested_bearing() {
        let target = TargetState::at(10.0, -5.0);
        let s = InitialPursuer::Polar {
            range: 300.0,
            angle: 0.5,
            bearing: 0.3,
        }
        .state(&target);
        let rel = crate::geometry::Relative::new(&s, &target);
        assert!((rel.range - 300.0).abs() < 1e-9 && (rel.bearing - 0.3).abs() < 1e-12);
    }

    #[test]
    fn random_annulus_is_seeded_and_in_range() {
        let s = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(50)
            .unwrap();
        let a = s.initial_states(3);
        assert_eq!(a, s.initial_states(3));
        assert_ne!(a, s.initial_states(4));
        for p in &a {
            let rel = crate::geometry::Relative::new(p, &s.target);
            assert!((200.0 - 1e-9..=700.0 + 1e-9).contains(&rel.range));
            assert!((0.05 - 1e-9..=FRAC_PI_2 + 1e-9).contains(&rel.bearing));
        }
    }

    #[test]
    fn toml_round_trip_and_errors() {
        let text = r#"
            name = "pair"
            duration = 30.0
            [params]
            k = 20.0
            [[pursuers]]
            range = 400.0
            angle = 0.0
            bearing = 0.3
            [[pursuers]]
            x = 0.0
            y = 500.0
            heading = -1.2
        "#;
        let s = Scenario::from_toml(text, "pair.toml").unwrap();
        assert_eq!(
            (s.name.as_str(), s.duration, s.params.k, s.params.radius),
            ("pair", 30.0, 20.0, 100.0)
        );
        assert_eq!(s.num_pursuers(), 2);
        let bad = Scenario::from_toml("[params]\nkk = 1.0\n[random_annulus]\n", "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(bad.contains("bad.toml") && bad.contains("kk"), "{bad}");
        let neg = Scenario::from_toml("dt = -1.0\n[random_annulus]\n", "neg.toml")
            .unwrap_err()
            .to_string();
        assert!(neg.contains("`dt` = -1"), "{neg}");
        let both = Scenario::from_toml("", "empty.toml")
            .unwrap_err()
            .to_string();
        assert!(both.contains("exactly one"), "{both}");
    }

    #[test]
    fn min_separation_keeps_pursuers_apart_and_zero_changes_nothing() {
        let base = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(40)
            .unwrap();
        let off = annulus("n = 40\nmin_separation = 0.0").unwrap();
        assert_eq!(off.initial_states(7), base.initial_states(7));
        let closest = |s: &[PursuerState]| {
            let mut best = f64::INFINITY;
            for (i, a) in s.iter().enumerate() {
                for b in &s[i + 1..] {
                    best = best.min((a.x - b.x).hypot(a.y - b.y));
                }
            }
            best
        };
        let on = annulus("n = 40\nmin_separation = 30.0").unwrap();
        for seed in 0..50 {
            assert!(closest(&on.initial_states(seed)) >= 30.0, "seed {seed}");
        }
        // Without it some seed of 50 starts a pair closer than 30 m.
        assert!((0..50).any(|seed| closest(&base.initial_states(seed)) < 30.0));
        for bad in ["-1.0", "nan", "400.0"] {
            let err = annulus(&format!("n = 40\nmin_separation = {bad}")).unwrap_err();
            assert!(
                err.to_string().contains("random_annulus.min_separation"),
                "{err}"
            );
        }
        let back = Scenario::from_toml(&on.to_toml(), "back.toml").unwrap();
        assert_eq!(back, on);
    }

    fn annulus(table: &str) -> Result<Scenario> {
        Scenario::from_toml(&format!("[random_annulus]\n{table}\n"), "a.toml")
    }

    #[test]
    fn names_are_identifiers_never_paths() {
        for bad in ["../../x", "/tmp/x", "a b", "", "x.y", &"n".repeat(65)] {
            let text = format!("name = {bad:?}\n[random_annulus]\n");
            let err = Scenario::from_toml(&text, "n.toml").unwrap_err();
            assert!(
                matches!(&err, EncircleError::InvalidParameter { name, .. } if name == "name"),
                "{bad:?}: {err}"
            );
        }
        let s = Scenario::from_toml("name = \"ok_name-2\"\n[random_annulus]\n", "n.toml");
        assert_eq!(s.unwrap().name, "ok_name-2");
        // Without a name, the file stem reduced to an identifier.
        let s = Scenario::from_toml("[random_annulus]\n", "/tmp/../my run (1).toml").unwrap();
        assert_eq!(s.name, "myrun1");
        assert_eq!(
            Scenario::from_toml("[random_annulus]\n", "<string>")
                .unwrap()
                .name,
            "string"
        );
    }

    #[test]
    fn random_annulus_intervals_are_exact_finite_and_sampleable() {
        let err = annulus("range = [200.0, 700.0, 900.0]")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`random_annulus.range`") && err.contains("3 numbers"),
            "{err}"
        );
        let err = annulus("bearing = [0.1]").unwrap_err().to_string();
        assert!(
            err.contains("`random_annulus.bearing`") && err.contains("1 numbers"),
            "{err}"
        );
        for table in [
            "bearing = [-1e308, 1e308]",
            "bearing = [1.0, 0.5]",
            "range = [-1.0, 5.0]",
            "range = [0.0, 1e300]",
        ] {
            let err = annulus(table).unwrap_err();
            assert!(
                matches!(err, EncircleError::InvalidParameter { .. }),
                "{table}: {err}"
            );
        }
        // A degenerate interval is a valid constant.
        let s = annulus("range = [300.0, 300.0]\nbearing = [0.5, 0.5]").unwrap();
        assert_eq!(s.initial_states(1).len(), 6);
    }

    #[test]
    fn every_field_is_checked() {
        let polar =
            |range: f64| format!("[[pursuers]]\nrange = {range:?}\nangle = 0.0\nbearing = 0.3\n");
        let err = Scenario::from_toml(&polar(-5.0), "p.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("`pursuers[0].range` = -5"), "{err}");
        let err = Scenario::from_toml(&polar(1e13), "p.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("pursuers[0].range"), "{err}");
        let err = Scenario::from_toml(&format!("dt = 2.0\nduration = 1.0\n{}", polar(300.0)), "p")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`dt` = 2") && err.contains("at least one step"),
            "{err}"
        );
        let err = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`n_pursuers` = 0"), "{err}");
        let err = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(1 << 33)
            .unwrap_err();
        assert!(matches!(err, EncircleError::TooLarge { .. }), "{err}");
    }

    #[test]
    fn parse_errors_give_position_and_reason_never_the_text() {
        let err = Scenario::from_toml("SECRET=abc123 xyz\n", "env")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("line 1, column") && !err.contains("abc123"),
            "{err}"
        );
        let text = "[[pursuers]]\nrange = 300.0\nangle = 0.0\nbearing = \"hunter2\"\n";
        let err = Scenario::from_toml(text, "b.toml").unwrap_err().to_string();
        assert!(
            err.contains("line 4, column 11") && err.contains("`pursuers[0].bearing`"),
            "{err}"
        );
        assert!(!err.contains("hunter2"), "{err}");
        let err = Scenario::from_toml("name = 5\n", "i.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`name`: invalid type: integer, expected a string"),
            "{err}"
        );
    }

    #[test]
    fn scenario_files_are_size_limited_regular_files() {
        let dir = std::env::temp_dir().join(format!("encircle-scenario-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.toml");
        let filler = "# padding\n".repeat(120_000);
        std::fs::write(&big, format!("{filler}[random_annulus]\n")).unwrap();
        let err = Scenario::load(big.to_str().unwrap()).unwrap_err();
        assert!(matches!(err, EncircleError::TooLarge { .. }), "{err}");
        let err = Scenario::from_toml(&filler, "text").unwrap_err();
        assert!(matches!(err, EncircleError::TooLarge { .. }), "{err}");
        let folder = dir.join("folder.toml");
        std::fs::create_dir_all(&folder).unwrap();
        let err = Scenario::load(folder.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a regular file"), "{err}");
        #[cfg(unix)]
        for special in ["/dev/zero", "/dev/null"] {
            let err = Scenario::load(special).unwrap_err().to_string();
            assert!(err.contains("not a regular file"), "{special}: {err}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
