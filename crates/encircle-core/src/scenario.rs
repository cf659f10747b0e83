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
//! y = 0.0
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
//! Instead of `[[pursuers]]`, a `[random_annulus]` table draws them from a seed:
//! `n` (default 6), `range = [200.0, 700.0]` [m], `bearing = [0.05, 1.5707963267948966]` [rad];
//! the polar angle is uniform on [0, 2 pi).

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{require_positive, EncircleError, Result};
use crate::guidance::GuidanceParams;
use crate::kinematics::{wrap_angle, PursuerState, TargetState};

/// The random stream of environment `env_index` under `seed`: ChaCha8 keyed by the seed, one
/// stream per environment, so environment e draws the same numbers whatever the batch size
/// or thread count.
pub fn env_rng(seed: u64, env_index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(env_index);
    rng
}

/// One pursuer's initial condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitialPursuer {
    /// Relative to the target.
    Polar {
        /// r_iT [m].
        range: f64,
        /// Polar angle of the pursuer about the target, counter-clockwise from +x [rad].
        angle: f64,
        /// sigma_i [rad]; in (0, pi) the pursuer turns clockwise about the target.
        bearing: f64,
    },
    /// Inertial.
    Cartesian {
        /// x [m].
        x: f64,
        /// y [m].
        y: f64,
        /// chi [rad].
        heading: f64,
    },
}

impl InitialPursuer {
    /// The inertial state for a target at `target`.
    pub fn state(&self, target: &TargetState) -> PursuerState {
        match *self {
            Self::Cartesian { x, y, heading } => PursuerState {
                x,
                y,
                heading: wrap_angle(heading),
            },
            Self::Polar {
                range,
                angle,
                bearing,
            } => {
                // theta_iT points from the pursuer back to the target: the polar angle plus pi.
                let los = angle + PI;
                PursuerState {
                    x: target.x + range * angle.cos(),
                    y: target.y + range * angle.sin(),
                    heading: wrap_angle(los + bearing),
                }
            }
        }
    }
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomAnnulus {
    /// Number of pursuers. Default 6.
    pub n: usize,
    /// Range interval [m]. Default [200, 700].
    pub range: [f64; 2],
    /// Bearing interval [rad]. Default [0.05, pi/2].
    pub bearing: [f64; 2],
}

impl Default for RandomAnnulus {
    fn default() -> Self {
        Self {
            n: 6,
            range: [200.0, 700.0],
            bearing: [0.05, FRAC_PI_2],
        }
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
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    #[serde(default)]
    description: String,
    #[serde(default)]
    target: Option<TargetState>,
    #[serde(default)]
    params: GuidanceParams,
    duration: Option<f64>,
    dt: Option<f64>,
    pursuers: Option<Vec<PursuerEntry>>,
    random_annulus: Option<RandomAnnulus>,
}

/// Names of the built-in scenarios.
pub const BUILTIN: [&str; 5] = [
    "paper-six",
    "paper-join",
    "swarm-10",
    "swarm-20",
    "random-annulus",
];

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
        }
    }

    /// A built-in scenario by name (see [`BUILTIN`]).
    pub fn builtin(name: &str) -> Result<Self> {
        let polar = |list: &[(f64, f64, f64)]| {
            Layout::Pursuers(
                list.iter()
                    .map(|&(range, angle, bearing)| InitialPursuer::Polar {
                        range,
                        angle,
                        bearing,
                    })
                    .collect(),
            )
        };
        Ok(match name {
            "paper-six" => Self::new(
                "paper-six",
                "Six pursuers starting away from the target (the paper's first figure)",
                60.0,
                polar(&PAPER_SIX),
            ),
            "paper-join" => Self::new(
                "paper-join",
                "Four pursuers on the circle, two joining (the paper's second figure)",
                60.0,
                polar(&PAPER_JOIN),
            ),
            "swarm-10" => Self::new(
                "swarm-10",
                "Ten pursuers on a spiral of falling range",
                90.0,
                swarm(10),
            ),
            "swarm-20" => Self::new(
                "swarm-20",
                "Twenty pursuers on a spiral of falling range",
                90.0,
                swarm(20),
            ),
            "random-annulus" => Self::new(
                "random-annulus",
                "n pursuers drawn from the annulus 200-700 m with bearings in [0.05, pi/2]",
                120.0,
                Layout::RandomAnnulus(RandomAnnulus::default()),
            ),
            _ => {
                return Err(EncircleError::UnknownOption {
                    what: "scenario".into(),
                    value: name.into(),
                    allowed: format!("{} or a path to a .toml file", BUILTIN.join(", ")),
                })
            }
        })
    }

    /// A built-in name, or else a path to a TOML file.
    pub fn load(name_or_path: &str) -> Result<Self> {
        if BUILTIN.contains(&name_or_path)
            || !(name_or_path.ends_with(".toml") || Path::new(name_or_path).exists())
        {
            return Self::builtin(name_or_path);
        }
        let text =
            std::fs::read_to_string(name_or_path).map_err(|e| EncircleError::ScenarioFile {
                path: name_or_path.into(),
                message: e.to_string(),
            })?;
        Self::from_toml(&text, name_or_path)
    }

    /// Parses a scenario from TOML text; `origin` names it in errors and is the default name.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let file_err = |message: String| EncircleError::ScenarioFile {
            path: origin.into(),
            message,
        };
        let raw: ScenarioFile = toml::from_str(text).map_err(|e| file_err(e.to_string()))?;
        let layout = match (raw.pursuers, raw.random_annulus) {
            (Some(list), None) => Layout::Pursuers(
                list.iter()
                    .enumerate()
                    .map(|(k, p)| p.parse(k))
                    .collect::<std::result::Result<_, _>>()
                    .map_err(file_err)?,
            ),
            (None, Some(annulus)) => Layout::RandomAnnulus(annulus),
            _ => {
                return Err(file_err(
                    "give exactly one of `[[pursuers]]` or `[random_annulus]`".into(),
                ))
            }
        };
        let default_name = Path::new(origin)
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
        let scenario = Self {
            name: raw.name.unwrap_or(default_name),
            description: raw.description,
            target: raw.target.unwrap_or_default(),
            params: raw.params,
            duration: raw.duration.unwrap_or(DEFAULT_DURATION),
            dt: raw.dt.unwrap_or(DEFAULT_DT),
            layout,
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
        let file = ScenarioFile {
            name: Some(self.name.clone()),
            description: self.description.clone(),
            target: Some(self.target),
            params: self.params,
            duration: Some(self.duration),
            dt: Some(self.dt),
            pursuers,
            random_annulus,
        };
        // Serialising plain numbers and strings cannot fail.
        toml::to_string(&file).unwrap_or_default()
    }

    /// Checks every number in the scenario.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        require_positive("duration", self.duration)?;
        require_positive("dt", self.dt)?;
        let t = &self.target;
        crate::error::require_finite("target", &[t.x, t.y, t.vx, t.vy])?;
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
                    let s = p.state(t);
                    crate::error::require_finite(
                        &format!("pursuers[{k}]"),
                        &[s.x, s.y, s.heading],
                    )?;
                }
            }
            Layout::RandomAnnulus(a) => {
                if a.n == 0 {
                    return Err(EncircleError::invalid(
                        "random_annulus.n",
                        0,
                        "must be >= 1",
                    ));
                }
                let ordered = |v: [f64; 2]| v[0].is_finite() && v[1].is_finite() && v[0] <= v[1];
                if !(ordered(a.range) && a.range[0] >= 0.0) {
                    return Err(EncircleError::invalid(
                        "random_annulus.range",
                        format!("{:?}", a.range),
                        "must be [min, max] with 0 <= min <= max",
                    ));
                }
                if !ordered(a.bearing) {
                    return Err(EncircleError::invalid(
                        "random_annulus.bearing",
                        format!("{:?}", a.bearing),
                        "must be finite [min, max] with min <= max",
                    ));
                }
            }
        }
        Ok(())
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
            Layout::RandomAnnulus(a) => {
                for slot in out.iter_mut() {
                    // Fixed draw order (range, angle, bearing) keeps seeds stable across versions.
                    let range = rng.random_range(a.range[0]..=a.range[1]);
                    let angle = rng.random_range(0.0..2.0 * PI);
                    let bearing = rng.random_range(a.bearing[0]..=a.bearing[1]);
                    *slot = InitialPursuer::Polar {
                        range,
                        angle,
                        bearing,
                    }
                    .state(&self.target);
                }
            }
        }
    }

    /// The initial states for `seed` (environment 0's stream).
    pub fn initial_states(&self, seed: u64) -> Vec<PursuerState> {
        let mut out = vec![PursuerState::default(); self.num_pursuers()];
        self.fill_initial_states(&mut env_rng(seed, 0), &mut out);
        out
    }
}

/// `paper-six`: (range [m], polar angle [rad], bearing [rad]) of P1..P6. The paper gives only
/// the clockwise orderings, P2-P1-P3-P4-P5-P6 at the start and P2-P3-P1-P4-P6-P5 at the end;
/// these values were found by `python examples/search_initial_conditions.py --scenario
/// paper-six --trials 3000 --refine 1500 --seed 2` and reproduce both orderings without a
/// collision. P3 and P6 are repelled by P1 and P5 as in the paper, but P1 and P5 are also
/// briefly repelled by them after being overtaken (see `docs/reproduction.md`).
const PAPER_SIX: [(f64, f64, f64); 6] = [
    (520.0, -2.65, 0.55),
    (330.0, -1.15, 0.45),
    (280.0, 3.10, 1.10),
    (340.0, 0.75, 0.65),
    (540.0, 0.00, 0.85),
    (310.0, -0.50, 1.20),
];

/// `paper-join`: P1..P4 on the circle (r_d, tangent, evenly spaced); P5 and P6 join from
/// outside. Found by `python examples/search_initial_conditions.py --scenario paper-join
/// --trials 1500 --refine 500 --seed 1`: P5 joins without a nearest colliding pursuer, P6 has
/// P5 as its only one and settles behind it, all enclosed by 35 s.
const PAPER_JOIN: [(f64, f64, f64); 6] = [
    (100.0, 0.0, FRAC_PI_2),
    (100.0, FRAC_PI_2, FRAC_PI_2),
    (100.0, PI, FRAC_PI_2),
    (100.0, -FRAC_PI_2, FRAC_PI_2),
    (160.0, 1.75, 0.70),
    (500.0, 0.55, 0.70),
];

/// n pursuers evenly spaced in polar angle, numbered clockwise (angle -2 pi k / n), with range
/// falling linearly from 700 m (P1) to 550 m (Pn) and bearing 1.35 rad for all: the swarm
/// starts of `python examples/search_initial_conditions.py --scenario swarm-10`. With 10
/// pursuers the paper's law encloses without a collision; with 20 (spacing 31 m on the circle,
/// inside r_s = 50 m) no start of this or any other family searched is collision-free.
fn swarm(n: usize) -> Layout {
    Layout::Pursuers(
        (0..n)
            .map(|k| {
                let frac = if n > 1 {
                    k as f64 / (n - 1) as f64
                } else {
                    0.0
                };
                InitialPursuer::Polar {
                    range: 700.0 - 150.0 * frac,
                    angle: wrap_angle(-2.0 * PI * k as f64 / n as f64),
                    bearing: 1.35,
                }
            })
            .collect(),
    )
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
}
