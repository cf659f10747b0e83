//! Pursuers joining and leaving mid-episode: a schedule of events, checked once, and its
//! state in each world.
//!
//! An event is a table (`[[schedule]]` in a scenario file, a list of dicts or TOML tables for
//! the `schedule` keyword of [`crate::env::config::EnvConfig`]):
//!
//! ```toml
//! [[schedule]]
//! time = 40.0      # [s]
//! join = 2         # two pursuers enter from outside the circle
//! [[schedule]]
//! time = 60.0
//! leave = 1        # one present pursuer, drawn from the env's stream, is removed
//! [[schedule]]
//! time = 70.0
//! leave = [0, 3]   # these pursuers are removed
//! ```
//!
//! **Pursuers.** The environment has n = (the scenario's pursuers) + (every joiner) pursuers
//! (PettingZoo's `possible_agents`); the joiners take the indices after the scenario's, in
//! the order of the events. Until it joins, a joiner is inactive: it does not move, nobody
//! senses it, and it is not in the episode's metrics. A joiner enters at range `range` [m],
//! polar angle `angle` [rad] about the target and bearing `bearing` [rad] (the keys of a polar
//! `[[pursuers]]` table); those not given are drawn from the environment's stream, in that
//! order for each joiner: range uniform in [3 r_d, 5 r_d] (outside the circle), polar angle
//! uniform in [0, 2 pi), bearing uniform in [0.05, pi/2] (inward, turning clockwise, as the
//! `random-annulus` draws). A leaver is removed as a collided pursuer is: it stops and is
//! nobody's neighbour; `leave = k` draws k of the pursuers present at that moment.
//!
//! **Times.** An event acts when the clock reaches it: at the first physics step boundary at
//! or after `time` (a time within 1e-9 relative of a boundary is that boundary), that is at
//! the end of the physics step that reaches it, inside a decision that spans it (or at the
//! reset for time 0). Events at the same boundary act in the order given. Times are in
//! [0, max_time): an event at or after the episode's end would never act.
//!
//! **Checks** ([`Schedule::resolve`], errors name `schedule[k].<key>` of the given list):
//! exactly one of `join` and `leave`; counts >= 1; `range`, `angle`, `bearing` only with
//! `join`, finite, the range >= 0, and not both a range and an angle for more than one joiner
//! (they would start at one point); a `leave` list names distinct pursuers that have entered
//! by then and that no earlier list removed; no event removes more pursuers than are present
//! if nobody collides. At run time a named pursuer that has already gone (a collision, or an
//! earlier drawn leave) is skipped, and a drawn leave takes at most the pursuers present.
//!
//! **Metric.** For each event, the time [s] from the event until every active pursuer is
//! within the enclosing tolerance at once (measured at physics steps; `None` if that never
//! happens, or while it has not yet): [`ScheduleState::reenclose_times`], reported as
//! `reenclose_times` of [`crate::metrics::EpisodeSummary`].

use std::f64::consts::{FRAC_PI_2, PI};

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{require_finite, require_non_negative, EncircleError, Result};
use crate::geometry::kinematics::{require_coordinates, InitialPursuer, PursuerState, TargetState};
use crate::metrics::AgentMetrics;

/// Range of a drawn joiner's entry, in units of r_d: outside the circle.
pub const JOIN_RANGE: [f64; 2] = [3.0, 5.0];

/// Bearing interval of a drawn joiner's entry [rad]: that of the default random annulus.
pub const JOIN_BEARING: [f64; 2] = [0.05, FRAC_PI_2];

/// Who leaves: a number drawn from the pursuers present, or a list of indices.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Leave {
    /// This many pursuers, drawn from those present.
    Count(usize),
    /// These pursuers.
    Indices(Vec<usize>),
}

/// One event of a schedule, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    /// When it happens [s], in [0, max_time).
    pub time: f64,
    /// Number of pursuers that enter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub join: Option<usize>,
    /// Who is removed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leave: Option<Leave>,
    /// A joiner's range from the target [m]; default drawn in [3 r_d, 5 r_d].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// A joiner's polar angle about the target [rad]; default drawn in [0, 2 pi).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle: Option<f64>,
    /// A joiner's bearing sigma [rad]; default drawn in [0.05, pi/2].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bearing: Option<f64>,
}

/// What a checked event does.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Pursuers `first .. first + count` enter; absent keys are drawn.
    Join {
        /// Index of the first joiner.
        first: usize,
        /// Number of joiners.
        count: usize,
        /// Range [m], or drawn.
        range: Option<f64>,
        /// Polar angle [rad], or drawn.
        angle: Option<f64>,
        /// Bearing [rad], or drawn.
        bearing: Option<f64>,
    },
    /// This many present pursuers, drawn, leave.
    LeaveDrawn(usize),
    /// These pursuers leave.
    LeaveNamed(Vec<usize>),
}

/// A checked event: the physics step count at which it acts, and what it does.
#[derive(Debug, Clone, PartialEq)]
pub struct Timed {
    /// It acts when the world's physics step count reaches this.
    pub step: u64,
    /// The time it acts [s] (`step` x dt).
    pub time: f64,
    /// What it does.
    pub action: Action,
}

/// A checked schedule, in the order the events act.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Pursuers present at the start (the scenario's).
    pub initial: usize,
    /// Pursuers in all, the joiners included.
    pub total: usize,
    /// The events, by step (events at one step in the order given).
    pub events: Vec<Timed>,
    /// Desired radius r_d [m], the unit of a drawn joiner's range.
    pub radius: f64,
}

/// The physics step count at which an event at `time` acts: the first boundary at or after
/// it, a time within 1e-9 relative of a boundary being that boundary.
fn step_of(time: f64, dt: f64) -> u64 {
    let x = time / dt;
    let nearest = x.round();
    let step = if (nearest - x).abs() <= 1e-9 * x.max(1.0) {
        nearest
    } else {
        x.ceil()
    };
    // time < max_time, whose step count fits (checked by the caller's resolve).
    step as u64
}

/// Checks one event on its own (time, exactly one of join and leave, coordinates).
fn check_event(k: usize, e: &Event, max_time: f64) -> Result<()> {
    let name = |key: &str| format!("schedule[{k}].{key}");
    if !(e.time.is_finite() && e.time >= 0.0 && e.time < max_time) {
        return Err(EncircleError::invalid(
            &name("time"),
            crate::error::number(e.time),
            &format!("must be in [0, max_time = {max_time}) s"),
        ));
    }
    match (e.join, &e.leave) {
        (Some(0), _) => return Err(EncircleError::invalid(&name("join"), 0, "must be >= 1")),
        (Some(_), None) => {}
        (None, Some(_)) => {
            if let Some(key) = [
                ("range", e.range),
                ("angle", e.angle),
                ("bearing", e.bearing),
            ]
            .iter()
            .find_map(|(key, v)| v.map(|_| *key))
            {
                return Err(EncircleError::invalid(
                    &name(key),
                    "given",
                    "is a joiner's entry: give it only with `join`",
                ));
            }
        }
        _ => {
            return Err(EncircleError::invalid(
                &format!("schedule[{k}]"),
                format!("time = {}", e.time),
                "needs exactly one of `join` (a count) and `leave` (a count or a list of pursuers)",
            ))
        }
    }
    if let Some(range) = e.range {
        require_non_negative(&name("range"), range)?;
        require_coordinates(&name("range"), &[range])?;
    }
    for (key, v) in [("angle", e.angle), ("bearing", e.bearing)] {
        if let Some(v) = v {
            require_finite(&name(key), &[v])?;
        }
    }
    if e.join.is_some_and(|j| j > 1) && e.range.is_some() && e.angle.is_some() {
        return Err(EncircleError::invalid(
                &name("angle"),
                crate::error::number(e.angle.unwrap_or_default()),
                "with a `range` too, it would start every joiner at one point: give it for `join = 1` only",
            ));
    }
    Ok(())
}

/// Pursuers entered and present so far, and those a `leave` list removed, while the events
/// are put in time order.
struct Counts {
    entered: usize,
    present: usize,
    named_gone: Vec<bool>,
}

impl Counts {
    /// Event `k`'s action, checked against the pursuers present before it.
    fn action(&mut self, k: usize, e: &Event) -> Result<Action> {
        let name = |key: &str| format!("schedule[{k}].{key}");
        let (entered, present) = (self.entered, self.present);
        Ok(match (&e.join, &e.leave) {
            (Some(count), _) => {
                let first = self.entered;
                self.entered += count;
                self.present += count;
                Action::Join {
                    first,
                    count: *count,
                    range: e.range,
                    angle: e.angle,
                    bearing: e.bearing,
                }
            }
            (None, Some(Leave::Count(count))) => {
                if *count == 0 || *count > self.present {
                    return Err(EncircleError::invalid(
                        &name("leave"),
                        count,
                        &format!(
                            "must be in [1, {present}]: the pursuers present at {} s",
                            e.time
                        ),
                    ));
                }
                self.present -= count;
                Action::LeaveDrawn(*count)
            }
            (None, Some(Leave::Indices(list))) => {
                if list.is_empty() {
                    return Err(EncircleError::invalid(
                        &name("leave"),
                        "[]",
                        "must name at least one pursuer",
                    ));
                }
                for &i in list {
                    if i >= self.entered || self.named_gone[i] {
                        return Err(EncircleError::invalid(
                        &name("leave"),
                        i,
                        &format!(
                            "must name a pursuer present at {} s: one of 0..{entered} that no earlier \
                             `leave` list removed, each once",
                            e.time
                        ),
                    ));
                    }
                    self.named_gone[i] = true;
                }
                if list.len() > self.present {
                    return Err(EncircleError::invalid(
                        &name("leave"),
                        format!("{list:?}"),
                        &format!(
                            "removes more than the {present} pursuers present at {} s",
                            e.time
                        ),
                    ));
                }
                self.present -= list.len();
                Action::LeaveNamed(list.clone())
            }
            (None, None) => unreachable!("checked above"),
        })
    }
}

impl Schedule {
    /// Checks `events` (see the module documentation) for `initial` pursuers at the start,
    /// physics step `dt` [s], episodes of `max_time` [s] and desired radius `radius` [m];
    /// `None` for an empty list.
    pub fn resolve(
        events: &[Event],
        initial: usize,
        dt: f64,
        max_time: f64,
        radius: f64,
    ) -> Result<Option<Self>> {
        if events.is_empty() {
            return Ok(None);
        }
        for (k, e) in events.iter().enumerate() {
            check_event(k, e, max_time)?;
        }
        // Stable: events at one step keep the order given.
        let mut order: Vec<usize> = (0..events.len()).collect();
        order.sort_by_key(|&k| step_of(events[k].time, dt));
        let total = initial
            + events
                .iter()
                .map(|e| e.join.unwrap_or(0))
                .try_fold(0usize, usize::checked_add)
                .ok_or_else(|| EncircleError::invalid("schedule", "joins", "too many pursuers"))?;
        crate::limits::check_batch(1, total, 0)?;
        let mut counts = Counts {
            entered: initial,
            present: initial,
            named_gone: vec![false; total],
        };
        let mut timed = Vec::with_capacity(events.len());
        for k in order {
            let e = &events[k];
            let action = counts.action(k, e)?;
            let step = step_of(e.time, dt);
            timed.push(Timed {
                step,
                time: step as f64 * dt,
                action,
            });
        }
        Ok(Some(Self {
            initial,
            total,
            events: timed,
            radius,
        }))
    }

    /// Whether any event brings pursuers in.
    pub fn has_joins(&self) -> bool {
        self.events
            .iter()
            .any(|e| matches!(e.action, Action::Join { .. }))
    }
}

/// The pursuers of one world, as an event changes them.
pub(crate) struct Pursuers<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub heading: &'a mut [f64],
    pub active: &'a mut [bool],
    pub metrics: &'a mut [AgentMetrics],
}

/// One world's progress through the schedule. Saved in env snapshots.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ScheduleState {
    /// Events that have acted.
    applied: usize,
    /// Events whose re-enclosing time is known or will never be (the first `resolved`).
    resolved: usize,
    /// Pursuers that have entered the scene (the first `entered`).
    entered: usize,
    /// Per pursuer: removed by a `leave` event.
    left: Vec<bool>,
    /// Per event: time from the event until every active pursuer was enclosed again [s].
    reenclose: Vec<Option<f64>>,
}

impl ScheduleState {
    /// The state before the first episode of a world of `n` pursuers (empty without a
    /// schedule).
    pub(crate) fn new(schedule: Option<&Schedule>, n: usize) -> Self {
        match schedule {
            None => Self {
                entered: n,
                ..Self::default()
            },
            Some(s) => Self {
                entered: s.initial,
                left: vec![false; n],
                reenclose: vec![None; s.events.len()],
                ..Self::default()
            },
        }
    }

    /// Checks a deserialised state against `schedule` and `n` pursuers.
    pub(crate) fn check(&self, schedule: Option<&Schedule>, n: usize) -> Result<()> {
        let fresh = Self::new(schedule, n);
        let fits = self.left.len() == fresh.left.len()
            && self.reenclose.len() == fresh.reenclose.len()
            && self.resolved <= self.applied
            && self.applied <= self.reenclose.len()
            && self.entered <= n
            && (schedule.is_some() || self.entered == n);
        if fits {
            Ok(())
        } else {
            Err(EncircleError::snapshot(
                "corrupt: a world's schedule state does not fit the schedule",
            ))
        }
    }

    /// A new episode: the scenario's pursuers are active, the joiners wait, and the events at
    /// time 0 act.
    pub(crate) fn begin(
        &mut self,
        schedule: Option<&Schedule>,
        target: &TargetState,
        rng: &mut ChaCha8Rng,
        p: Pursuers<'_>,
    ) {
        let Some(s) = schedule else { return };
        *self = Self::new(schedule, p.active.len());
        p.active[s.initial..].fill(false);
        for i in s.initial..p.active.len() {
            // Parked on the target until they join: finite, and never sensed.
            (p.x[i], p.y[i], p.heading[i]) = (target.x, target.y, 0.0);
        }
        self.apply_due(s, 0, target, rng, p);
    }

    /// Applies the events due at physics step count `steps`; whether any acted.
    pub(crate) fn apply_due(
        &mut self,
        s: &Schedule,
        steps: u64,
        target: &TargetState,
        rng: &mut ChaCha8Rng,
        p: Pursuers<'_>,
    ) -> bool {
        let start = self.applied;
        while let Some(event) = s.events.get(self.applied).filter(|e| e.step == steps) {
            match &event.action {
                Action::Join {
                    first,
                    count,
                    range,
                    angle,
                    bearing,
                } => {
                    for i in *first..first + count {
                        // Fixed draw order (range, angle, bearing) keeps seeds stable.
                        let r = range.unwrap_or_else(|| {
                            s.radius * rng.random_range(JOIN_RANGE[0]..=JOIN_RANGE[1])
                        });
                        let a = angle.unwrap_or_else(|| rng.random_range(0.0..2.0 * PI));
                        let b = bearing
                            .unwrap_or_else(|| rng.random_range(JOIN_BEARING[0]..=JOIN_BEARING[1]));
                        let state: PursuerState = InitialPursuer::Polar {
                            range: r,
                            angle: a,
                            bearing: b,
                        }
                        .state(target);
                        (p.x[i], p.y[i], p.heading[i]) = (state.x, state.y, state.heading);
                        p.active[i] = true;
                        p.metrics[i] = AgentMetrics::default();
                    }
                    self.entered = first + count;
                }
                Action::LeaveDrawn(count) => {
                    for _ in 0..*count {
                        let present = p.active.iter().filter(|&&a| a).count();
                        if present == 0 {
                            break;
                        }
                        let pick = rng.random_range(0..present);
                        if let Some(i) = (0..p.active.len()).filter(|&i| p.active[i]).nth(pick) {
                            p.active[i] = false;
                            self.left[i] = true;
                        }
                    }
                }
                Action::LeaveNamed(list) => {
                    for &i in list {
                        if p.active[i] {
                            p.active[i] = false;
                            self.left[i] = true;
                        }
                    }
                }
            }
            self.applied += 1;
        }
        self.applied > start
    }

    /// Notes the physics step that starts at `t_start` [s], whose enclosing state the metrics
    /// have just recorded: if every active pursuer is enclosed (and one is), the events still
    /// waiting for it are re-enclosed.
    pub(crate) fn observe_enclosure(
        &mut self,
        s: &Schedule,
        t_start: f64,
        active: &[bool],
        metrics: &[AgentMetrics],
    ) {
        if self.resolved == self.applied {
            return;
        }
        let mut any = false;
        for (a, m) in active.iter().zip(metrics) {
            if *a {
                if m.enclosed_since.is_none() {
                    return;
                }
                any = true;
            }
        }
        if !any {
            return;
        }
        for k in self.resolved..self.applied {
            self.reenclose[k] = Some((t_start - s.events[k].time).max(0.0));
        }
        self.resolved = self.applied;
    }

    /// Pursuers that have entered the scene: the first this many.
    pub fn entered(&self) -> usize {
        self.entered
    }

    /// Whether an event that brings pursuers in has yet to act.
    pub fn joins_pending(&self, schedule: Option<&Schedule>) -> bool {
        schedule.is_some_and(|s| {
            s.events[self.applied..]
                .iter()
                .any(|e| matches!(e.action, Action::Join { .. }))
        })
    }

    /// Per pursuer: removed by a `leave` event in this episode (empty without a schedule).
    pub fn left(&self) -> &[bool] {
        &self.left
    }

    /// Per event, in the order they act: the time from the event until every active
    /// pursuer was enclosed again [s]; `None` if not (yet).
    pub fn reenclose_times(&self) -> &[Option<f64>] {
        &self.reenclose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(time: f64) -> Event {
        Event {
            time,
            join: None,
            leave: None,
            range: None,
            angle: None,
            bearing: None,
        }
    }

    #[test]
    fn times_round_up_to_the_next_physics_step() {
        assert_eq!(step_of(40.0, 0.01), 4000);
        assert_eq!(step_of(0.0, 0.01), 0);
        assert_eq!(step_of(0.015, 0.01), 2);
        assert_eq!(step_of(0.3, 0.1), 3);
    }

    #[test]
    fn joiners_take_the_indices_after_the_scenarios_in_time_order() {
        let events = vec![
            Event {
                join: Some(1),
                ..event(50.0)
            },
            Event {
                join: Some(2),
                ..event(40.0)
            },
            Event {
                leave: Some(Leave::Indices(vec![5, 0])),
                ..event(45.0)
            },
        ];
        let s = Schedule::resolve(&events, 4, 0.01, 120.0, 100.0)
            .unwrap()
            .unwrap();
        assert_eq!((s.initial, s.total), (4, 7));
        let steps: Vec<u64> = s.events.iter().map(|e| e.step).collect();
        assert_eq!(steps, [4000, 4500, 5000]);
        assert!(matches!(
            s.events[0].action,
            Action::Join {
                first: 4,
                count: 2,
                ..
            }
        ));
        assert!(matches!(
            s.events[2].action,
            Action::Join {
                first: 6,
                count: 1,
                ..
            }
        ));
        assert_eq!(s.events[1].action, Action::LeaveNamed(vec![5, 0]));
    }

    #[test]
    fn every_rule_names_the_event_and_key() {
        let bad = [
            (
                Event {
                    join: Some(1),
                    ..event(120.0)
                },
                "schedule[0].time",
            ),
            (
                Event {
                    join: Some(1),
                    ..event(-1.0)
                },
                "schedule[0].time",
            ),
            (
                Event {
                    join: Some(1),
                    ..event(f64::NAN)
                },
                "schedule[0].time",
            ),
            (event(10.0), "schedule[0]"),
            (
                Event {
                    join: Some(1),
                    leave: Some(Leave::Count(1)),
                    ..event(10.0)
                },
                "schedule[0]",
            ),
            (
                Event {
                    join: Some(0),
                    ..event(10.0)
                },
                "schedule[0].join",
            ),
            (
                Event {
                    leave: Some(Leave::Count(0)),
                    ..event(10.0)
                },
                "schedule[0].leave",
            ),
            (
                Event {
                    leave: Some(Leave::Count(5)),
                    ..event(10.0)
                },
                "schedule[0].leave",
            ),
            (
                Event {
                    leave: Some(Leave::Indices(vec![])),
                    ..event(10.0)
                },
                "schedule[0].leave",
            ),
            (
                Event {
                    leave: Some(Leave::Indices(vec![4])),
                    ..event(10.0)
                },
                "schedule[0].leave",
            ),
            (
                Event {
                    leave: Some(Leave::Indices(vec![1, 1])),
                    ..event(10.0)
                },
                "schedule[0].leave",
            ),
            (
                Event {
                    leave: Some(Leave::Count(1)),
                    bearing: Some(0.3),
                    ..event(10.0)
                },
                "schedule[0].bearing",
            ),
            (
                Event {
                    join: Some(1),
                    range: Some(-3.0),
                    ..event(10.0)
                },
                "schedule[0].range",
            ),
            (
                Event {
                    join: Some(1),
                    angle: Some(f64::INFINITY),
                    ..event(10.0)
                },
                "schedule[0].angle",
            ),
            (
                Event {
                    join: Some(2),
                    range: Some(400.0),
                    angle: Some(0.0),
                    ..event(10.0)
                },
                "schedule[0].angle",
            ),
        ];
        for (e, name) in bad {
            let err = Schedule::resolve(std::slice::from_ref(&e), 4, 0.01, 120.0, 100.0)
                .unwrap_err()
                .to_string();
            assert!(err.contains(&format!("`{name}`")), "{e:?}: {err}");
        }
        // A pursuer named twice across lists, and one named before it has joined.
        let twice = [
            Event {
                leave: Some(Leave::Indices(vec![2])),
                ..event(10.0)
            },
            Event {
                leave: Some(Leave::Indices(vec![2])),
                ..event(20.0)
            },
        ];
        let err = Schedule::resolve(&twice, 4, 0.01, 120.0, 100.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`schedule[1].leave`"), "{err}");
        let early = [
            Event {
                leave: Some(Leave::Indices(vec![4])),
                ..event(10.0)
            },
            Event {
                join: Some(1),
                ..event(20.0)
            },
        ];
        let err = Schedule::resolve(&early, 4, 0.01, 120.0, 100.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`schedule[0].leave`"), "{err}");
        // Leaving more than are present after earlier leaves.
        let many = [
            Event {
                leave: Some(Leave::Count(3)),
                ..event(10.0)
            },
            Event {
                leave: Some(Leave::Indices(vec![0, 1])),
                ..event(20.0)
            },
        ];
        let err = Schedule::resolve(&many, 4, 0.01, 120.0, 100.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`schedule[1].leave`"), "{err}");
        assert_eq!(Schedule::resolve(&[], 4, 0.01, 120.0, 100.0).unwrap(), None);
    }
}
