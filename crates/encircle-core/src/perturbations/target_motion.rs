//! How the target moves: at constant velocity, along a path of waypoints, or evading the
//! pursuers.
//!
//! The paper's target is stationary, and so are the built-in scenarios' unless they say
//! otherwise. A [`TargetMotion`] (the `target_motion` keyword of [`crate::env::config::EnvConfig`],
//! or a scenario file's `[target_motion]` table) makes it move; speeds are given in units of
//! the pursuers' speed v (dimensionless), so that a motion means the same chase whatever v is.
//!
//! | kind | keys | motion |
//! |---|---|---|
//! | `constant-velocity` | `speed`, `heading` [rad] | a straight line at `speed v` along `heading`, exactly: the position after k steps is the start plus the velocity times k dt |
//! | `waypoints` | `speed`, `points` [m], `cyclic` | straight legs at `speed v` from the start through `points` (relative to the start) in order; `cyclic = true` (the default) goes on from the last point to the first one again, else the target stops at the last point |
//! | `evasive` | `speed`, `turn_rate` [rad/s] | at `speed v`, turning at most at `turn_rate` towards the direction away from the nearest active pursuer; it starts heading away from the nearest one |
//!
//! Without a `target_motion` the target moves at the velocity of the scenario's `[target]`
//! table, `vx`, `vy` [m/s] (default 0): that is the same constant-velocity motion, written in
//! m/s instead of in units of v (`vx = speed v cos(heading)`, `vy = speed v sin(heading)`). A
//! scenario may give one or the other, not both.
//!
//! Every motion is integrated exactly over a physics step of dt: the straight legs in closed
//! form (the distance travelled is `speed v t` at time t, so a path does not accumulate
//! rounding), the evasive target on the exact arc of its turn rate held over the step
//! ([`crate::geometry::kinematics::advance`]), with the turn rate chosen at the start of the step from
//! the pursuers' positions then, as the pursuers sense the target. [`TargetState::vx`] and
//! [`TargetState::vy`] always hold the target's current velocity [m/s].

use serde::{Deserialize, Serialize};

use crate::error::{number, require_finite, EncircleError, Result};
use crate::geometry::kinematics::{advance, wrap_angle, PursuerState, TargetState, MAX_COORDINATE};
use crate::laws::guidance::MAX_PARAM;

/// Most waypoints a path may have.
pub const MAX_WAYPOINTS: usize = 1024;

/// How the target moves (see the module documentation). Speeds are in units of the pursuers'
/// speed v, in [0, 1): a target as fast as the pursuers cannot be enclosed by them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TargetMotion {
    /// A straight line at constant velocity.
    ConstantVelocity {
        /// Speed in units of v, in [0, 1).
        speed: f64,
        /// Direction of motion, counter-clockwise from +x [rad]. Default 0.
        #[serde(default)]
        heading: f64,
    },
    /// Straight legs through waypoints at constant speed.
    Waypoints {
        /// Speed in units of v, in (0, 1).
        speed: f64,
        /// The waypoints [m] relative to the target's start, 1 to [`MAX_WAYPOINTS`] of them.
        points: Vec<[f64; 2]>,
        /// Whether the path goes on from the last point to the first (true, the default) or
        /// the target stops at the last point.
        #[serde(default = "cyclic_default")]
        cyclic: bool,
    },
    /// Away from the nearest active pursuer at bounded turn rate.
    Evasive {
        /// Speed in units of v, in (0, 1).
        speed: f64,
        /// Largest turn rate [rad/s], > 0.
        turn_rate: f64,
    },
}

fn cyclic_default() -> bool {
    true
}

/// What a moving target remembers between steps; saved in env snapshots with its world.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MotionState {
    /// Where the target started [m]: straight-line motions are measured from it.
    pub origin_x: f64,
    /// See [`MotionState::origin_x`] [m].
    pub origin_y: f64,
    /// The evasive target's heading [rad].
    pub heading: f64,
}

impl TargetMotion {
    /// The motion's kind as its `kind` key names it.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::ConstantVelocity { .. } => "constant-velocity",
            Self::Waypoints { .. } => "waypoints",
            Self::Evasive { .. } => "evasive",
        }
    }

    /// Checks every key; errors name `target_motion.KEY`.
    pub fn validate(&self) -> Result<()> {
        let speed = match self {
            Self::ConstantVelocity { speed, .. }
            | Self::Waypoints { speed, .. }
            | Self::Evasive { speed, .. } => *speed,
        };
        let moving = !matches!(self, Self::ConstantVelocity { .. });
        let ok =
            speed.is_finite() && speed < 1.0 && if moving { speed > 0.0 } else { speed >= 0.0 };
        if !ok {
            let allowed = if moving { "(0, 1)" } else { "[0, 1)" };
            return Err(EncircleError::invalid(
                "target_motion.speed",
                number(speed),
                &format!(
                    "must be in {allowed} for kind `{}` (units of the pursuers' speed v: a \
                     target as fast as they are cannot be enclosed)",
                    self.kind()
                ),
            ));
        }
        match self {
            Self::ConstantVelocity { heading, .. } => {
                require_finite("target_motion.heading", &[*heading])?;
            }
            Self::Waypoints { points, cyclic, .. } => {
                if points.is_empty() || points.len() > MAX_WAYPOINTS {
                    return Err(EncircleError::invalid(
                        "target_motion.points",
                        format!("{} points", points.len()),
                        &format!("must hold 1 to {MAX_WAYPOINTS} points [x, y] [m]"),
                    ));
                }
                for (k, p) in points.iter().enumerate() {
                    if let Some(v) = p
                        .iter()
                        .find(|v| !v.is_finite() || v.abs() > MAX_COORDINATE)
                    {
                        return Err(EncircleError::invalid(
                            &format!("target_motion.points[{k}]"),
                            number(*v),
                            &format!(
                                "must be finite and at most {MAX_COORDINATE:e} m in magnitude"
                            ),
                        ));
                    }
                }
                if *cyclic && cycle_length(points) <= 0.0 {
                    return Err(EncircleError::invalid(
                        "target_motion.points",
                        format!("{points:?}"),
                        "a cyclic path needs at least two different points",
                    ));
                }
            }
            Self::Evasive { turn_rate, .. } => {
                if !(turn_rate.is_finite() && *turn_rate > 0.0 && *turn_rate <= MAX_PARAM) {
                    return Err(EncircleError::invalid(
                        "target_motion.turn_rate",
                        number(*turn_rate),
                        &format!("must be in (0, {}] rad/s", number(MAX_PARAM)),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Length [m] of the closed loop p_0 -> p_1 -> ... -> p_{m-1} -> p_0.
fn cycle_length(points: &[[f64; 2]]) -> f64 {
    (0..points.len())
        .map(|k| leg_length(points[k], points[(k + 1) % points.len()]))
        .sum()
}

fn leg_length(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}

/// Where the target is after travelling `s` [m] along the path that starts at `start` and
/// runs through `points` (absolute [m]), and its unit direction of motion there (zero once a
/// path that is not cyclic has ended).
fn along_path(start: [f64; 2], points: &[[f64; 2]], cyclic: bool, s: f64) -> ([f64; 2], [f64; 2]) {
    let on_leg = |a: [f64; 2], b: [f64; 2], s: f64| {
        let len = leg_length(a, b);
        let dir = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        ([a[0] + s * dir[0], a[1] + s * dir[1]], dir)
    };
    let mut left = s;
    let mut from = start;
    for &to in points {
        let len = leg_length(from, to);
        if left < len {
            return on_leg(from, to, left);
        }
        left -= len;
        from = to;
    }
    if !cyclic {
        return (from, [0.0, 0.0]);
    }
    // On the loop from the last point back through the first: whole laps are dropped.
    let lap = cycle_length(points);
    left %= lap;
    let m = points.len();
    for k in 0..m {
        let (a, b) = (points[(k + m - 1) % m], points[k]);
        let len = leg_length(a, b);
        if left < len {
            return on_leg(a, b, left);
        }
        left -= len;
    }
    // Rounding can leave `left` a hair below `lap` after every leg: the lap's end, which is
    // the next lap's start (its first leg of positive length; a valid cycle has one).
    (0..m)
        .map(|k| (points[(k + m - 1) % m], points[k]))
        .find(|&(a, b)| leg_length(a, b) > 0.0)
        .map_or((points[m - 1], [0.0, 0.0]), |(a, b)| on_leg(a, b, 0.0))
}

/// The direction [rad] from the nearest active pursuer to the target (the smallest index on
/// ties), or `None` when no pursuer is active.
fn away_from_nearest(target: &TargetState, x: &[f64], y: &[f64], active: &[bool]) -> Option<f64> {
    let mut best: Option<(f64, usize)> = None;
    for i in (0..x.len()).filter(|&i| active[i]) {
        let d = (x[i] - target.x).powi(2) + (y[i] - target.y).powi(2);
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, i));
        }
    }
    best.map(|(_, i)| (target.y - y[i]).atan2(target.x - x[i]))
}

/// The pursuers a motion reacts to: positions [m] and which take part.
#[derive(Debug, Clone, Copy)]
pub struct Pursuers<'a> {
    /// x [m] of each pursuer.
    pub x: &'a [f64],
    /// y [m] of each pursuer.
    pub y: &'a [f64],
    /// Which pursuers take part.
    pub active: &'a [bool],
}

/// Starts the motion of `target` (placed at its start) for pursuers at `pursuers` moving at
/// `v` [m/s]: sets the target's velocity and returns the state [`step`] needs. `None` keeps
/// the target's own velocity (m/s).
pub fn start(
    motion: Option<&TargetMotion>,
    target: &mut TargetState,
    v: f64,
    pursuers: Pursuers<'_>,
) -> MotionState {
    let mut state = MotionState {
        origin_x: target.x,
        origin_y: target.y,
        heading: 0.0,
    };
    match motion {
        None => {}
        Some(&TargetMotion::ConstantVelocity { speed, heading }) => {
            let (sin, cos) = heading.sin_cos();
            (target.vx, target.vy) = (speed * v * cos, speed * v * sin);
        }
        Some(TargetMotion::Waypoints {
            speed,
            points,
            cyclic,
        }) => {
            let (_, dir) = along_path([0.0, 0.0], points, *cyclic, 0.0);
            (target.vx, target.vy) = (speed * v * dir[0], speed * v * dir[1]);
        }
        Some(&TargetMotion::Evasive { speed, .. }) => {
            state.heading =
                away_from_nearest(target, pursuers.x, pursuers.y, pursuers.active).unwrap_or(0.0);
            let (sin, cos) = state.heading.sin_cos();
            (target.vx, target.vy) = (speed * v * cos, speed * v * sin);
        }
    }
    state
}

/// Moves `target` over one physics step of `dt` [s] that ends at time `time` [s] since the
/// start; `pursuers` are the pursuers' positions at the start of the step and `v` [m/s] their
/// speed.
pub fn step(
    motion: Option<&TargetMotion>,
    state: &mut MotionState,
    target: &mut TargetState,
    v: f64,
    dt: f64,
    time: f64,
    pursuers: Pursuers<'_>,
) {
    match motion {
        None | Some(TargetMotion::ConstantVelocity { .. }) => {
            // A product, not a running sum: the line is exact however long the episode.
            target.x = state.origin_x + target.vx * time;
            target.y = state.origin_y + target.vy * time;
        }
        Some(TargetMotion::Waypoints {
            speed,
            points,
            cyclic,
        }) => {
            let origin = [state.origin_x, state.origin_y];
            // The path is walked relative to the start, from [0, 0], and then shifted.
            let (pos, dir) = along_path([0.0, 0.0], points, *cyclic, speed * v * time);
            (target.x, target.y) = (origin[0] + pos[0], origin[1] + pos[1]);
            (target.vx, target.vy) = (speed * v * dir[0], speed * v * dir[1]);
        }
        Some(&TargetMotion::Evasive { speed, turn_rate }) => {
            let max_turn = turn_rate * dt;
            let turn = away_from_nearest(target, pursuers.x, pursuers.y, pursuers.active)
                .map_or(0.0, |away| {
                    wrap_angle(away - state.heading).clamp(-max_turn, max_turn)
                });
            let u = speed * v;
            let next = advance(
                PursuerState {
                    x: target.x,
                    y: target.y,
                    heading: state.heading,
                },
                u,
                turn / dt * u,
                dt,
            );
            (target.x, target.y, state.heading) = (next.x, next.y, next.heading);
            let (sin, cos) = state.heading.sin_cos();
            (target.vx, target.vy) = (u * cos, u * sin);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    const NOBODY: Pursuers<'static> = Pursuers {
        x: &[],
        y: &[],
        active: &[],
    };

    fn parse(text: &str) -> std::result::Result<TargetMotion, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    #[test]
    fn tables_parse_with_their_defaults_and_refuse_unknown_keys() {
        assert_eq!(
            parse("kind = \"constant-velocity\"\nspeed = 0.2").unwrap(),
            TargetMotion::ConstantVelocity {
                speed: 0.2,
                heading: 0.0
            }
        );
        assert_eq!(
            parse("kind = \"waypoints\"\nspeed = 0.2\npoints = [[100.0, 0.0], [0, 100]]").unwrap(),
            TargetMotion::Waypoints {
                speed: 0.2,
                points: vec![[100.0, 0.0], [0.0, 100.0]],
                cyclic: true
            }
        );
        let err =
            parse("kind = \"evasive\"\nspeed = 0.3\nturn_rate = 0.5\nturnrate = 1").unwrap_err();
        assert!(err.contains("turnrate"), "{err}");
        let err = parse("kind = \"orbit\"\nspeed = 0.3").unwrap_err();
        assert!(err.contains("orbit") && err.contains("evasive"), "{err}");
        let back: TargetMotion = toml::from_str(
            &toml::to_string(&TargetMotion::Evasive {
                speed: 0.3,
                turn_rate: 0.5,
            })
            .unwrap(),
        )
        .unwrap();
        assert_eq!(
            back,
            TargetMotion::Evasive {
                speed: 0.3,
                turn_rate: 0.5
            }
        );
    }

    #[test]
    fn every_key_is_checked_and_named() {
        let cases = [
            (
                TargetMotion::ConstantVelocity {
                    speed: 1.0,
                    heading: 0.0,
                },
                "`target_motion.speed` = 1",
            ),
            (
                TargetMotion::ConstantVelocity {
                    speed: 0.1,
                    heading: f64::NAN,
                },
                "`target_motion.heading`",
            ),
            (
                TargetMotion::Evasive {
                    speed: 0.0,
                    turn_rate: 1.0,
                },
                "`target_motion.speed` = 0",
            ),
            (
                TargetMotion::Evasive {
                    speed: 0.2,
                    turn_rate: 0.0,
                },
                "`target_motion.turn_rate` = 0",
            ),
            (
                TargetMotion::Waypoints {
                    speed: 0.2,
                    points: vec![],
                    cyclic: false,
                },
                "`target_motion.points`",
            ),
            (
                TargetMotion::Waypoints {
                    speed: 0.2,
                    points: vec![[1.0, f64::INFINITY]],
                    cyclic: false,
                },
                "`target_motion.points[0]`",
            ),
            (
                TargetMotion::Waypoints {
                    speed: 0.2,
                    points: vec![[5.0, 5.0], [5.0, 5.0]],
                    cyclic: true,
                },
                "two different points",
            ),
        ];
        for (motion, expected) in cases {
            let err = motion.validate().unwrap_err().to_string();
            assert!(err.contains(expected), "{expected}: {err}");
        }
        TargetMotion::ConstantVelocity {
            speed: 0.0,
            heading: 0.0,
        }
        .validate()
        .unwrap();
    }

    /// x_k = x_0 + u (k dt), bit for bit, with u = speed v (cos h, sin h).
    #[test]
    fn constant_velocity_moves_exactly() {
        let motion = TargetMotion::ConstantVelocity {
            speed: 0.25,
            heading: FRAC_PI_2 / 3.0,
        };
        let (v, dt) = (40.0, 0.01);
        let mut target = TargetState::at(3.0, -7.0);
        let mut state = start(Some(&motion), &mut target, v, NOBODY);
        let (ux, uy) = (10.0 * (PI / 6.0).cos(), 10.0 * (PI / 6.0).sin());
        assert_eq!((target.vx, target.vy), (ux, uy));
        for k in 1..=100_000u64 {
            let t = k as f64 * dt;
            step(Some(&motion), &mut state, &mut target, v, dt, t, NOBODY);
            assert_eq!((target.x, target.y), (3.0 + ux * t, -7.0 + uy * t));
        }
        // 1000 s at 10 m/s: 10 km along the heading.
        assert!((target.x - 3.0 - 10_000.0 * (PI / 6.0).cos()).abs() < 1e-9);
    }

    /// A square of side 100 m at 10 m/s: a corner every 10 s, then the loop again.
    #[test]
    fn waypoints_are_visited_at_their_times() {
        let points = vec![[100.0, 0.0], [100.0, 100.0], [0.0, 100.0], [0.0, 0.0]];
        let (v, dt) = (40.0, 0.01);
        for cyclic in [true, false] {
            let motion = TargetMotion::Waypoints {
                speed: 0.25,
                points: points.clone(),
                cyclic,
            };
            motion.validate().unwrap();
            let mut target = TargetState::at(50.0, 50.0);
            let mut state = start(Some(&motion), &mut target, v, NOBODY);
            assert_eq!((target.vx, target.vy), (10.0, 0.0));
            for k in 1..=8000u64 {
                let t = k as f64 * dt;
                step(Some(&motion), &mut state, &mut target, v, dt, t, NOBODY);
                if k % 1000 == 0 {
                    let visit = (k / 1000 - 1) as usize;
                    let p = if cyclic || visit < 4 {
                        points[visit % 4]
                    } else {
                        points[3]
                    };
                    assert!(
                        (target.x - 50.0 - p[0]).abs() < 1e-9
                            && (target.y - 50.0 - p[1]).abs() < 1e-9,
                        "cyclic {cyclic}, t = {t}: ({}, {})",
                        target.x,
                        target.y
                    );
                }
                // Mid-leg: 10 m/s along the leg.
                if k == 1500 {
                    assert_eq!((target.vx, target.vy), (0.0, 10.0));
                }
            }
            let speed = target.vx.hypot(target.vy);
            assert_eq!(speed, if cyclic { 10.0 } else { 0.0 });
        }
    }

    /// The evasive target keeps its speed, never turns faster than its bound, and ends up
    /// running straight away from a pursuer that stays put.
    #[test]
    fn evasive_target_respects_its_bounds() {
        let motion = TargetMotion::Evasive {
            speed: 0.3,
            turn_rate: 0.5,
        };
        let (v, dt) = (40.0, 0.01);
        // Two pursuers; the nearer one is to the north-east, so the target starts heading
        // south-west, then the far one (inactive) is ignored.
        let (x, y, active) = ([30.0, -5.0], [30.0, 0.0], [true, false]);
        let pursuers = Pursuers {
            x: &x,
            y: &y,
            active: &active,
        };
        let mut target = TargetState::at(0.0, 0.0);
        let mut state = start(Some(&motion), &mut target, v, pursuers);
        assert!((state.heading - (-3.0 * PI / 4.0)).abs() < 1e-15);
        // Now a pursuer due south: the target must turn to head north, at 0.5 rad/s at most.
        let (x, y) = ([0.0, 0.0], [-200.0, 0.0]);
        let south = Pursuers {
            x: &x,
            y: &y,
            active: &active,
        };
        let mut last = state.heading;
        for k in 1..=2000u64 {
            let (px, py) = (target.x, target.y);
            step(
                Some(&motion),
                &mut state,
                &mut target,
                v,
                dt,
                k as f64 * dt,
                south,
            );
            let moved = (target.x - px).hypot(target.y - py);
            assert!(moved <= 12.0 * dt * (1.0 + 1e-12), "step {k}: {moved}");
            let turned = wrap_angle(state.heading - last).abs();
            assert!(turned <= 0.5 * dt * (1.0 + 1e-9), "step {k}: {turned}");
            assert!((target.vx.hypot(target.vy) - 12.0).abs() < 1e-12);
            last = state.heading;
        }
        // The turn of 3 pi / 4 takes 4.7 s; after 20 s the target runs straight away from the
        // pursuer.
        let away = (target.y + 200.0).atan2(target.x);
        assert!(
            (state.heading - away).abs() < 1e-9,
            "{} {away}",
            state.heading
        );
        assert!(away > 1.0 && away < 2.0);
    }
}
