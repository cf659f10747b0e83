//! The built-in scenarios ([`BUILTIN`]): the paper's two figures, two swarms on spirals, a
//! random annulus, a moving and an evasive target, obstacles, and pursuers joining and
//! leaving. Each is a [`Scenario`] made by [`Scenario::builtin`].

use std::f64::consts::{FRAC_PI_2, PI};

use super::{InitialPursuer, Layout, RandomAnnulus, Scenario};
use crate::error::{EncircleError, Result};
use crate::geometry::kinematics::wrap_angle;
use crate::perturbations::obstacles::{Motion, ObstacleSpec, RandomObstacles};
use crate::perturbations::target_motion::TargetMotion;
use crate::perturbations::Features;

/// Names of the built-in scenarios.
pub const BUILTIN: [&str; 9] = [
    "paper-six",
    "paper-join",
    "swarm-10",
    "swarm-20",
    "random-annulus",
    "moving-target",
    "evasive-target",
    "obstacles",
    "join-leave",
];

impl Scenario {
    /// The scenario with `features` instead of its own.
    fn featuring(self, features: Features) -> Self {
        Self { features, ..self }
    }

    /// A built-in scenario by name (see [`BUILTIN`]).
    pub fn builtin(name: &str) -> Result<Self> {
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
            "join-leave" => Self::new(
                "join-leave",
                "Four pursuers on the circle; two join from outside at 40 s, P1 leaves at 80 s",
                120.0,
                polar(&PAPER_JOIN[..4]),
            )
            .featuring(Features {
                schedule: join_leave_schedule(),
                ..Features::default()
            }),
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
            "moving-target" => Self::new(
                "moving-target",
                "The paper-join starts around a target moving east at 0.2 v",
                90.0,
                polar(&PAPER_JOIN),
            )
            .featuring(Features {
                target_motion: Some(TargetMotion::ConstantVelocity {
                    speed: 0.2,
                    heading: 0.0,
                }),
                ..Features::default()
            }),
            "evasive-target" => Self::new(
                "evasive-target",
                "The paper-join starts around a target fleeing the nearest pursuer at 0.3 v",
                90.0,
                polar(&PAPER_JOIN),
            )
            .featuring(Features {
                target_motion: Some(TargetMotion::Evasive {
                    speed: 0.3,
                    turn_rate: 0.5,
                }),
                ..Features::default()
            }),
            "obstacles" => Self::new(
                "obstacles",
                "The paper's six pursuers and three discs (r = 10 m) crossing at v / 2",
                60.0,
                polar(&PAPER_SIX),
            )
            .featuring(Features {
                obstacles: Some(ObstacleSpec::Random(RandomObstacles {
                    count: 3,
                    radius: 10.0,
                    speed: 0.5,
                    motion: Motion::Line,
                })),
                ..Features::default()
            }),
            _ => {
                return Err(EncircleError::UnknownOption {
                    what: "scenario".into(),
                    value: name.into(),
                    allowed: format!("{} or a path to a .toml file", BUILTIN.join(", ")),
                })
            }
        })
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

/// `join-leave`: two pursuers join at 40 s (entries drawn from the stream), P1 leaves at 80 s.
/// A layout of pursuers given as (range [m], polar angle [rad], bearing [rad]).
fn polar(list: &[(f64, f64, f64)]) -> Layout {
    Layout::Pursuers(
        list.iter()
            .map(|&(range, angle, bearing)| InitialPursuer::Polar {
                range,
                angle,
                bearing,
            })
            .collect(),
    )
}

fn join_leave_schedule() -> Vec<crate::perturbations::schedule::Event> {
    use crate::perturbations::schedule::{Event, Leave};
    let at = |time: f64| Event {
        time,
        join: None,
        leave: None,
        range: None,
        angle: None,
        bearing: None,
    };
    vec![
        Event {
            join: Some(2),
            ..at(40.0)
        },
        Event {
            leave: Some(Leave::Indices(vec![0])),
            ..at(80.0)
        },
    ]
}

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
