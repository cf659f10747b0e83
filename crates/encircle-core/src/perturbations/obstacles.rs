//! Dynamic obstacles: discs that move on their own paths, which every pursuer must avoid.
//!
//! An obstacle is a disc of radius R [m] whose centre moves either on a straight line at
//! constant velocity ([`Obstacle::Line`]) or on a circle at constant angular speed
//! ([`Obstacle::Circle`]). Its position is an exact function of the time since the reset
//! ([`Obstacle::at`]), so nothing about it is integrated and a restored snapshot needs only the
//! list.
//!
//! **Collisions.** A pursuer collides with an obstacle when the closest approach of the two
//! centres inside a physics step is below `collision_radius` + R (the pursuer and the disc
//! centre each taken along the chord of its step, as for pairs of pursuers, see
//! [`crate::geometry::closest_approach`]; a circling obstacle's chord departs from its arc by
//! less than a millimetre at the built-in dt). The *clearance* is that distance less R.
//!
//! **Random obstacles** ([`RandomObstacles`], drawn from the environment's seeded stream at
//! each reset, after the pursuers' initial states, so that a run without obstacles draws
//! exactly what it drew before). With the target T, the desired radius r_d, the pursuers'
//! speed v and the scenario's duration D, every obstacle draws, in this order:
//! - `"line"`: a crossing point uniform in the disc of radius r_d about T (radius
//!   r_d sqrt(u), angle uniform in [0, 2 pi)), a direction uniform in [0, 2 pi) and a crossing
//!   time uniform in [0, D]; it moves at `speed` v along that direction and passes the
//!   crossing point at the crossing time, so it crosses the desired circle's region while
//!   the episode runs.
//! - `"circle"`: a centre uniform in the disc of radius r_d about T (as above), an orbit radius
//!   uniform in [r_d / 2, r_d], a sense (clockwise or counter-clockwise, each with probability
//!   1/2) and a phase uniform in [0, 2 pi); it moves at `speed` v along its orbit, whose circle
//!   crosses the desired one.

use std::f64::consts::PI;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{require_finite, require_non_negative, require_positive, EncircleError, Result};
use crate::geometry::kinematics::TargetState;
use crate::laws::guidance::GuidanceParams;

/// Most obstacles one environment can hold: each pursuer checks every obstacle every step.
pub const MAX_OBSTACLES: usize = 256;

/// One obstacle: a disc on a straight line or on a circle. Positions [m] are absolute (the
/// world frame of the target and the pursuers), time t [s] counts from the reset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawObstacle", into = "RawObstacle")]
pub enum Obstacle {
    /// Centre (x + vx t, y + vy t).
    Line {
        /// Disc radius [m].
        radius: f64,
        /// Centre at t = 0 [m].
        x: f64,
        /// Centre at t = 0 [m].
        y: f64,
        /// Velocity [m/s]; 0 (a resting disc) when not given.
        vx: f64,
        /// Velocity [m/s]; 0 when not given.
        vy: f64,
    },
    /// Centre (cx + rho cos(phase + omega t), cy + rho sin(phase + omega t)).
    Circle {
        /// Disc radius [m].
        radius: f64,
        /// Centre of the orbit [m].
        cx: f64,
        /// Centre of the orbit [m].
        cy: f64,
        /// Orbit radius rho [m].
        orbit_radius: f64,
        /// Angular speed omega [rad/s], > 0 counter-clockwise.
        angular_speed: f64,
        /// Angle of the centre on its orbit at t = 0 [rad]; 0 when not given.
        phase: f64,
    },
}

/// An obstacle at one instant: what a pursuer senses of it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DiscState {
    /// Centre [m].
    pub x: f64,
    /// Centre [m].
    pub y: f64,
    /// Velocity of the centre [m/s].
    pub vx: f64,
    /// Velocity of the centre [m/s].
    pub vy: f64,
    /// Disc radius [m].
    pub radius: f64,
}

impl DiscState {
    /// Distance [m] from (x, y) to the disc's edge, negative inside it.
    #[inline]
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        (self.x - x).hypot(self.y - y) - self.radius
    }
}

impl Obstacle {
    /// The disc radius [m].
    pub fn radius(&self) -> f64 {
        match *self {
            Self::Line { radius, .. } | Self::Circle { radius, .. } => radius,
        }
    }

    /// Centre and velocity at time `t` [s] since the reset, exactly.
    #[inline]
    pub fn at(&self, t: f64) -> DiscState {
        match *self {
            Self::Line {
                radius,
                x,
                y,
                vx,
                vy,
            } => DiscState {
                x: x + vx * t,
                y: y + vy * t,
                vx,
                vy,
                radius,
            },
            Self::Circle {
                radius,
                cx,
                cy,
                orbit_radius,
                angular_speed,
                phase,
            } => {
                let (s, c) = (phase + angular_speed * t).sin_cos();
                let speed = orbit_radius * angular_speed;
                DiscState {
                    x: cx + orbit_radius * c,
                    y: cy + orbit_radius * s,
                    vx: -speed * s,
                    vy: speed * c,
                    radius,
                }
            }
        }
    }

    /// Checks the obstacle; `name` (e.g. `obstacles.list[2]`) prefixes the field in errors.
    pub fn validate(&self, name: &str) -> Result<()> {
        let field = |f: &str| format!("{name}.{f}");
        require_positive(&field("radius"), self.radius())?;
        match *self {
            Self::Line { x, y, vx, vy, .. } => {
                require_finite(&field("x, y"), &[x, y])?;
                require_finite(&field("vx, vy"), &[vx, vy])?;
            }
            Self::Circle {
                cx,
                cy,
                orbit_radius,
                angular_speed,
                phase,
                ..
            } => {
                require_finite(&field("cx, cy"), &[cx, cy])?;
                require_non_negative(&field("orbit_radius"), orbit_radius)?;
                require_finite(&field("angular_speed"), &[angular_speed])?;
                require_finite(&field("phase"), &[phase])?;
            }
        }
        Ok(())
    }
}

/// How random obstacles move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Straight lines through the desired circle's region.
    Line,
    /// Circles that cross the desired circle.
    Circle,
}

/// Obstacles drawn at each reset (see the module docs for the distribution).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomObstacles {
    /// Number of obstacles, 1 to [`MAX_OBSTACLES`].
    pub count: usize,
    /// Disc radius [m].
    pub radius: f64,
    /// Speed in units of the pursuers' speed v (dimensionless, >= 0).
    pub speed: f64,
    /// `"line"` or `"circle"`.
    pub motion: Motion,
}

/// The obstacles of an episode: drawn at each reset, or a fixed list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawSpec", into = "RawSpec")]
pub enum ObstacleSpec {
    /// `{count, radius, speed, motion}`.
    Random(RandomObstacles),
    /// `{list = [{radius, x, y, vx, vy} | {radius, cx, cy, orbit_radius, angular_speed,
    /// phase}, ...]}`.
    List(Vec<Obstacle>),
}

impl ObstacleSpec {
    /// Checks every field; errors name `obstacles.<field>`.
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::Random(r) => {
                if r.count == 0 || r.count > MAX_OBSTACLES {
                    return Err(EncircleError::invalid(
                        "obstacles.count",
                        r.count,
                        &format!("must be 1 to {MAX_OBSTACLES}"),
                    ));
                }
                require_positive("obstacles.radius", r.radius)?;
                require_non_negative("obstacles.speed", r.speed)?;
                require_finite("obstacles.speed", &[r.speed])?;
            }
            Self::List(list) => {
                if list.is_empty() || list.len() > MAX_OBSTACLES {
                    return Err(EncircleError::invalid(
                        "obstacles.list",
                        format!("{} entries", list.len()),
                        &format!("must hold 1 to {MAX_OBSTACLES} obstacles"),
                    ));
                }
                for (k, o) in list.iter().enumerate() {
                    o.validate(&format!("obstacles.list[{k}]"))?;
                }
            }
        }
        Ok(())
    }

    /// The episode's obstacles into `out` (cleared first; no allocation once it has the
    /// capacity): the list, or a draw from `rng` about `target` with the law's r_d and v over
    /// a scenario of `duration` [s] (see the module docs).
    pub fn fill(
        &self,
        rng: &mut ChaCha8Rng,
        target: &TargetState,
        params: &GuidanceParams,
        duration: f64,
        out: &mut Vec<Obstacle>,
    ) {
        out.clear();
        let r = match self {
            Self::List(list) => {
                out.extend_from_slice(list);
                return;
            }
            Self::Random(r) => r,
        };
        let rd = params.radius;
        let speed = r.speed * params.speed;
        // Uniform in the disc of radius r_d about the target.
        let in_disc = |rng: &mut ChaCha8Rng| {
            let rho = rd * rng.random_range(0.0..=1.0f64).sqrt();
            let (s, c) = rng.random_range(0.0..2.0 * PI).sin_cos();
            (target.x + rho * c, target.y + rho * s)
        };
        for _ in 0..r.count {
            let (px, py) = in_disc(rng);
            out.push(match r.motion {
                Motion::Line => {
                    let (s, c) = rng.random_range(0.0..2.0 * PI).sin_cos();
                    let crossing = rng.random_range(0.0..=duration);
                    let (vx, vy) = (speed * c, speed * s);
                    Obstacle::Line {
                        radius: r.radius,
                        x: px - vx * crossing,
                        y: py - vy * crossing,
                        vx,
                        vy,
                    }
                }
                Motion::Circle => {
                    let orbit_radius = rng.random_range(0.5 * rd..=rd);
                    let sense = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    let phase = rng.random_range(0.0..2.0 * PI);
                    Obstacle::Circle {
                        radius: r.radius,
                        cx: px,
                        cy: py,
                        orbit_radius,
                        angular_speed: sense * speed / orbit_radius,
                        phase,
                    }
                }
            });
        }
    }
}

/// The obstacles of a world in env snapshots: each as its kind and six numbers, a form that
/// postcard (not self-describing) reads back, unlike the keyed file form.
pub(crate) mod snapshot_serde {
    use serde::{Deserialize, Deserializer, Serializer};

    use super::Obstacle;

    /// (circle?, [radius, x | cx, y | cy, vx | orbit_radius, vy | angular_speed, 0 | phase]).
    type Packed = (bool, [f64; 6]);

    pub fn serialize<S: Serializer>(list: &[Obstacle], ser: S) -> Result<S::Ok, S::Error> {
        ser.collect_seq(list.iter().map(|o| -> Packed {
            match *o {
                Obstacle::Line {
                    radius,
                    x,
                    y,
                    vx,
                    vy,
                } => (false, [radius, x, y, vx, vy, 0.0]),
                Obstacle::Circle {
                    radius,
                    cx,
                    cy,
                    orbit_radius,
                    angular_speed,
                    phase,
                } => (true, [radius, cx, cy, orbit_radius, angular_speed, phase]),
            }
        }))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<Vec<Obstacle>, D::Error> {
        let packed = Vec::<Packed>::deserialize(de)?;
        Ok(packed
            .into_iter()
            .map(|(circle, [radius, a, b, c, d, e])| match circle {
                false => Obstacle::Line {
                    radius,
                    x: a,
                    y: b,
                    vx: c,
                    vy: d,
                },
                true => Obstacle::Circle {
                    radius,
                    cx: a,
                    cy: b,
                    orbit_radius: c,
                    angular_speed: d,
                    phase: e,
                },
            })
            .collect())
    }
}

/// An obstacle as written in a file: the keys of either kind, checked by
/// [`Obstacle::try_from`].
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    radius: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    x: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    y: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    vx: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    vy: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cx: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cy: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    orbit_radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angular_speed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    phase: Option<f64>,
}

const LINE_KEYS: &str = "a line obstacle is {radius, x, y, vx, vy} (vx, vy default 0)";
const CIRCLE_KEYS: &str =
    "a circle obstacle is {radius, cx, cy, orbit_radius, angular_speed, phase} (phase default 0)";

impl TryFrom<RawObstacle> for Obstacle {
    type Error = String;

    fn try_from(r: RawObstacle) -> std::result::Result<Self, String> {
        let line = [r.x, r.y, r.vx, r.vy].iter().any(Option::is_some);
        let circle = [r.cx, r.cy, r.orbit_radius, r.angular_speed, r.phase]
            .iter()
            .any(Option::is_some);
        match (line, circle) {
            (true, false) => match (r.x, r.y) {
                (Some(x), Some(y)) => Ok(Self::Line {
                    radius: r.radius,
                    x,
                    y,
                    vx: r.vx.unwrap_or(0.0),
                    vy: r.vy.unwrap_or(0.0),
                }),
                _ => Err(format!("`x` and `y` are needed: {LINE_KEYS}")),
            },
            (false, true) => match (r.cx, r.cy, r.orbit_radius, r.angular_speed) {
                (Some(cx), Some(cy), Some(orbit_radius), Some(angular_speed)) => Ok(Self::Circle {
                    radius: r.radius,
                    cx,
                    cy,
                    orbit_radius,
                    angular_speed,
                    phase: r.phase.unwrap_or(0.0),
                }),
                _ => Err(format!(
                    "`cx`, `cy`, `orbit_radius` and `angular_speed` are needed: {CIRCLE_KEYS}"
                )),
            },
            _ => Err(format!("{LINE_KEYS}; {CIRCLE_KEYS}")),
        }
    }
}

impl From<Obstacle> for RawObstacle {
    fn from(o: Obstacle) -> Self {
        match o {
            Obstacle::Line {
                radius,
                x,
                y,
                vx,
                vy,
            } => Self {
                radius,
                x: Some(x),
                y: Some(y),
                vx: Some(vx),
                vy: Some(vy),
                ..Default::default()
            },
            Obstacle::Circle {
                radius,
                cx,
                cy,
                orbit_radius,
                angular_speed,
                phase,
            } => Self {
                radius,
                cx: Some(cx),
                cy: Some(cy),
                orbit_radius: Some(orbit_radius),
                angular_speed: Some(angular_speed),
                phase: Some(phase),
                ..Default::default()
            },
        }
    }
}

/// The `obstacles` table as written: either `list` or the four keys of [`RandomObstacles`].
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    #[serde(skip_serializing_if = "Option::is_none")]
    list: Option<Vec<Obstacle>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    count: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    speed: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    motion: Option<Motion>,
}

impl TryFrom<RawSpec> for ObstacleSpec {
    type Error = String;

    fn try_from(r: RawSpec) -> std::result::Result<Self, String> {
        const KEYS: &str = "`obstacles` is {count, radius, speed, motion = \"line\" | \
                            \"circle\"} (drawn at each reset) or {list = [...]} (fixed)";
        match (r.list, r.count, r.radius, r.speed, r.motion) {
            (Some(list), None, None, None, None) => Ok(Self::List(list)),
            (None, Some(count), Some(radius), Some(speed), Some(motion)) => {
                Ok(Self::Random(RandomObstacles {
                    count,
                    radius,
                    speed,
                    motion,
                }))
            }
            _ => Err(KEYS.into()),
        }
    }
}

impl From<ObstacleSpec> for RawSpec {
    fn from(spec: ObstacleSpec) -> Self {
        match spec {
            ObstacleSpec::List(list) => Self {
                list: Some(list),
                ..Default::default()
            },
            ObstacleSpec::Random(r) => Self {
                count: Some(r.count),
                radius: Some(r.radius),
                speed: Some(r.speed),
                motion: Some(r.motion),
                ..Default::default()
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::env_rng;

    #[test]
    fn a_line_obstacle_moves_exactly() {
        let o = Obstacle::Line {
            radius: 3.0,
            x: 10.0,
            y: -5.0,
            vx: 4.0,
            vy: 2.5,
        };
        for t in [0.0, 0.01, 1.0, 37.25] {
            let s = o.at(t);
            assert_eq!((s.x, s.y), (10.0 + 4.0 * t, -5.0 + 2.5 * t));
            assert_eq!((s.vx, s.vy, s.radius), (4.0, 2.5, 3.0));
        }
    }

    #[test]
    fn a_circle_obstacle_stays_on_its_circle_with_the_stated_period() {
        let (cx, cy, rho, omega, phase) = (20.0, -30.0, 60.0, 0.4, 0.7);
        let o = Obstacle::Circle {
            radius: 5.0,
            cx,
            cy,
            orbit_radius: rho,
            angular_speed: omega,
            phase,
        };
        let period = 2.0 * PI / omega;
        let start = o.at(0.0);
        assert!((start.x - (cx + rho * phase.cos())).abs() < 1e-12);
        for k in 0..100 {
            let t = k as f64 * 0.37;
            let s = o.at(t);
            assert!(((s.x - cx).hypot(s.y - cy) - rho).abs() < 1e-9);
            // Speed rho |omega|, tangent to the orbit.
            assert!((s.vx.hypot(s.vy) - rho * omega).abs() < 1e-9);
            assert!(((s.x - cx) * s.vx + (s.y - cy) * s.vy).abs() < 1e-9);
            let later = o.at(t + period);
            assert!((later.x - s.x).abs() < 1e-9 && (later.y - s.y).abs() < 1e-9);
        }
        let half = o.at(period / 2.0);
        assert!((half.x - (2.0 * cx - start.x)).abs() < 1e-9);
    }

    #[test]
    fn random_obstacles_follow_the_stated_distribution() {
        let params = GuidanceParams::default();
        let target = TargetState::default();
        let rd = params.radius;
        for motion in [Motion::Line, Motion::Circle] {
            let spec = ObstacleSpec::Random(RandomObstacles {
                count: 200,
                radius: 8.0,
                speed: 0.5,
                motion,
            });
            spec.validate().unwrap();
            let mut rng = env_rng(7, 0);
            let mut out = Vec::new();
            spec.fill(&mut rng, &target, &params, 60.0, &mut out);
            assert_eq!(out.len(), 200);
            for o in &out {
                let s = o.at(0.0);
                assert!((s.vx.hypot(s.vy) - 0.5 * params.speed).abs() < 1e-9);
                match *o {
                    Obstacle::Line { x, y, vx, vy, .. } => {
                        // The line passes within r_d of the target.
                        let (speed, cross) = (vx.hypot(vy), x * vy - y * vx);
                        assert!((cross / speed).abs() <= rd + 1e-9);
                        // ... and comes within r_d of it during [0, 60] s.
                        let t = (-(x * vx + y * vy) / (speed * speed)).clamp(0.0, 60.0);
                        let closest = o.at(t);
                        assert!(closest.x.hypot(closest.y) <= rd + 1e-9, "{t}");
                    }
                    Obstacle::Circle {
                        cx,
                        cy,
                        orbit_radius,
                        ..
                    } => {
                        assert!(cx.hypot(cy) <= rd + 1e-9);
                        assert!((0.5 * rd..=rd).contains(&orbit_radius));
                    }
                }
            }
            let mut again = Vec::new();
            spec.fill(&mut env_rng(7, 0), &target, &params, 60.0, &mut again);
            assert_eq!(out, again);
        }
    }

    #[test]
    fn tables_parse_and_errors_name_the_key() {
        let spec: ObstacleSpec =
            toml::from_str("count = 3\nradius = 10.0\nspeed = 0.5\nmotion = \"circle\"").unwrap();
        assert!(matches!(
            spec,
            ObstacleSpec::Random(RandomObstacles {
                count: 3,
                motion: Motion::Circle,
                ..
            })
        ));
        let text = "list = [{radius = 2.0, x = 1.0, y = 2.0}, \
                    {radius = 3.0, cx = 0.0, cy = 0.0, orbit_radius = 50.0, angular_speed = 0.2}]";
        let spec: ObstacleSpec = toml::from_str(text).unwrap();
        let back: ObstacleSpec = toml::from_str(&toml::to_string(&spec).unwrap()).unwrap();
        assert_eq!(spec, back);
        let ObstacleSpec::List(list) = &spec else {
            panic!("{spec:?}")
        };
        assert_eq!(list[0].at(5.0).x, 1.0);
        for (bad, needle) in [
            ("count = 3", "`obstacles` is"),
            ("list = [{radius = 2.0, x = 1.0}]", "`x` and `y`"),
            (
                "list = [{radius = 2.0, x = 1.0, y = 0.0, cx = 1.0}]",
                "a line",
            ),
            ("list = [{radius = 2.0, cx = 1.0}]", "orbit_radius"),
            ("list = [{radius = 2.0, x = 1.0, y = 0.0, z = 1.0}]", "z"),
        ] {
            let err = toml::from_str::<ObstacleSpec>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
        for (spec, name) in [
            (
                ObstacleSpec::Random(RandomObstacles {
                    count: 0,
                    radius: 1.0,
                    speed: 0.5,
                    motion: Motion::Line,
                }),
                "obstacles.count",
            ),
            (
                ObstacleSpec::Random(RandomObstacles {
                    count: 2,
                    radius: -1.0,
                    speed: 0.5,
                    motion: Motion::Line,
                }),
                "obstacles.radius",
            ),
            (
                ObstacleSpec::Random(RandomObstacles {
                    count: 2,
                    radius: 1.0,
                    speed: f64::NAN,
                    motion: Motion::Line,
                }),
                "obstacles.speed",
            ),
            (ObstacleSpec::List(vec![]), "obstacles.list"),
            (
                ObstacleSpec::List(vec![Obstacle::Circle {
                    radius: 1.0,
                    cx: 0.0,
                    cy: 0.0,
                    orbit_radius: -2.0,
                    angular_speed: 1.0,
                    phase: 0.0,
                }]),
                "obstacles.list[0].orbit_radius",
            ),
        ] {
            let err = spec.validate().unwrap_err().to_string();
            assert!(err.contains(&format!("`{name}")), "{name}: {err}");
        }
    }
}
