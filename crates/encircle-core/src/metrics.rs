//! Episode metrics, accumulated step by step so that no trajectory has to be stored.
//!
//! Conventions (see `docs/` and the research notes): a **collision** is any pair closer than
//! `collision_radius` [m] at any time, including the closest approach inside a step (relative
//! speed reaches 2v), or a pursuer closer than `collision_radius` to an obstacle's disc
//! ([`crate::perturbations::obstacles`]); **time to enclose** is the first time after which every |e_i| stays below
//! `enclose_tolerance` [m] to the end of the episode; **effort** is the L1 and L2 integral of
//! the applied acceleration and the L1 excess over the orbit's v^2 / r_d; **chattering** is the
//! number of sign changes of S_i per second; the **safety filter's intervention rate** is the
//! fraction of pursuer-steps (each physics step is one decision of the filter) in which it
//! changed the control mode's acceleration a_nom, and its **mean correction** the mean of
//! |a - a_nom| over all pursuer-steps, both 0 when the filter is off. The **tracking error**
//! is the RMS of e_i over time and pursuers, each pursuer counted from its arrival on the
//! circle (the start of its first step with |e_i| < `enclose_tolerance`) to the end: how
//! closely the circle is held once reached, the approach left out, so that a law that never
//! settles within the tolerance (a moving target) still gets a number; `None` when no
//! pursuer arrived.

use serde::{Deserialize, Serialize};

/// Running metrics of one pursuer. Serialised without the private state that tracks changes
/// between steps (what a summary shows); [`snapshot_serde`] keeps that too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgentMetrics {
    /// Smallest distance to any other pursuer so far, closest approach within steps [m].
    /// Exact below the neighbour-search cell (>= r_s) less 2 v dt: pairs farther apart than a
    /// cell at the start of a step are not measured, so infinity means no pursuer came within
    /// reach (JSON files write it as null).
    pub min_distance: f64,
    /// Time of the first collision [s], with a pursuer or an obstacle, if any.
    pub collision_time: Option<f64>,
    /// Time of the first collision with an obstacle [s], if any.
    pub obstacle_collision_time: Option<f64>,
    /// Start of the current uninterrupted stretch with |e_i| < tolerance [s].
    pub enclosed_since: Option<f64>,
    /// Integral of |a| [m/s].
    pub effort_l1: f64,
    /// Integral of a^2 [m^2/s^3].
    pub effort_l2: f64,
    /// Integral of max(|a| - v^2 / r_d, 0) [m/s].
    pub effort_excess: f64,
    /// Steps in which the law's demand exceeded a_max.
    pub saturated_steps: u64,
    /// Steps in which the repulsive term acted (delta_i = 1).
    pub repulsion_steps: u64,
    /// Number of 0 -> 1 switches of delta_i.
    pub repulsion_activations: u64,
    /// Number of changes of the nearest colliding pursuer from one pursuer to another.
    pub nearest_changes: u64,
    /// Number of reversals of the sense of rotation about the target (sign changes of
    /// sin(sigma); + is the paper's clockwise sense).
    pub rotation_reversals: u64,
    /// Number of sign changes of S_i.
    pub sliding_sign_changes: u64,
    /// Steps this pursuer was active.
    pub steps: u64,
    /// Steps in which the safety filter changed the acceleration.
    pub filter_interventions: u64,
    /// Sum over steps of the safety filter's |a - a_nom| [m/s^2].
    pub filter_correction: f64,
    /// Steps in which no acceleration met every constraint of the safety filter.
    pub filter_infeasible: u64,
    /// Start of the first step with |e_i| < tolerance [s]: the arrival on the circle.
    pub arrived_at: Option<f64>,
    /// Integral of e_i^2 since the arrival [m^2 s].
    pub tracking_sq: f64,
    /// Time since the arrival in which the pursuer was active [s].
    pub tracking_time: f64,
    #[serde(skip)]
    last_nearest: Option<u32>,
    #[serde(skip)]
    last_rotation: f64,
    #[serde(skip)]
    last_sliding_sign: f64,
}

impl Default for AgentMetrics {
    fn default() -> Self {
        Self {
            min_distance: f64::INFINITY,
            collision_time: None,
            obstacle_collision_time: None,
            enclosed_since: None,
            effort_l1: 0.0,
            effort_l2: 0.0,
            effort_excess: 0.0,
            saturated_steps: 0,
            repulsion_steps: 0,
            repulsion_activations: 0,
            nearest_changes: 0,
            rotation_reversals: 0,
            sliding_sign_changes: 0,
            steps: 0,
            filter_interventions: 0,
            filter_correction: 0.0,
            filter_infeasible: 0,
            arrived_at: None,
            tracking_sq: 0.0,
            tracking_time: 0.0,
            last_nearest: None,
            last_rotation: 0.0,
            last_sliding_sign: 0.0,
        }
    }
}

/// Every pursuer's metrics with their private tracking state, for env snapshots: with it, an
/// environment restored mid-episode counts switches and reversals exactly as the original.
pub(crate) mod snapshot_serde {
    use serde::{Deserialize, Deserializer, Serializer};

    use super::AgentMetrics;

    type Full = (AgentMetrics, Option<u32>, f64, f64);

    pub fn serialize<S: Serializer>(metrics: &[AgentMetrics], ser: S) -> Result<S::Ok, S::Error> {
        ser.collect_seq(
            metrics
                .iter()
                .map(|m| (m, m.last_nearest, m.last_rotation, m.last_sliding_sign)),
        )
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(de: D) -> Result<Vec<AgentMetrics>, D::Error> {
        let full = Vec::<Full>::deserialize(de)?;
        Ok(full
            .into_iter()
            .map(
                |(m, last_nearest, last_rotation, last_sliding_sign)| AgentMetrics {
                    last_nearest,
                    last_rotation,
                    last_sliding_sign,
                    ..m
                },
            )
            .collect())
    }
}

/// What one step contributes to a pursuer's metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentStep {
    /// Applied lateral acceleration [m/s^2].
    pub accel: f64,
    /// Whether the law's demand exceeded a_max.
    pub saturated: bool,
    /// S_i [m/s].
    pub sliding: f64,
    /// The nearest colliding pursuer used by the law (None when delta_i = 0).
    pub nearest: Option<u32>,
    /// sigma_i at the start of the step [rad]; its sign is the sense of rotation.
    pub bearing: f64,
    /// |e_i| at the start of the step [m].
    pub abs_range_error: f64,
    /// What the safety filter did, `None` when it is off.
    pub filter: Option<FilterStep>,
}

/// What the safety filter did to one pursuer in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterStep {
    /// |a - a_nom| [m/s^2]: the applied acceleration less the control mode's.
    pub correction: f64,
    /// Whether the filter changed the acceleration.
    pub intervened: bool,
    /// Whether no acceleration met every constraint.
    pub infeasible: bool,
}

/// Counts a sign change between `last` and `now`, ignoring exact zeros, and remembers `now`.
fn sign_change(last: &mut f64, now: f64) -> bool {
    if now == 0.0 {
        return false;
    }
    let s = now.signum();
    let changed = *last != 0.0 && s != *last;
    *last = s;
    changed
}

impl AgentMetrics {
    /// Adds one step of length `dt` [s] that starts at time `t_start` [s].
    pub fn record(
        &mut self,
        step: &AgentStep,
        dt: f64,
        t_start: f64,
        orbit_accel: f64,
        tolerance: f64,
    ) {
        let a = step.accel.abs();
        self.effort_l1 += a * dt;
        self.effort_l2 += a * a * dt;
        self.effort_excess += (a - orbit_accel.abs()).max(0.0) * dt;
        self.saturated_steps += u64::from(step.saturated);
        if let Some(j) = step.nearest {
            self.repulsion_steps += 1;
            match self.last_nearest {
                None => self.repulsion_activations += 1,
                Some(k) if k != j => self.nearest_changes += 1,
                Some(_) => {}
            }
        }
        self.last_nearest = step.nearest;
        // sigma in [-pi, pi): sin(sigma) has the sign of sigma, and is 0 at -pi.
        let rotation = if step.bearing == -std::f64::consts::PI {
            0.0
        } else {
            step.bearing
        };
        self.rotation_reversals += u64::from(sign_change(&mut self.last_rotation, rotation));
        self.sliding_sign_changes +=
            u64::from(sign_change(&mut self.last_sliding_sign, step.sliding));
        if step.abs_range_error < tolerance {
            self.enclosed_since.get_or_insert(t_start);
            self.arrived_at.get_or_insert(t_start);
        } else {
            self.enclosed_since = None;
        }
        if self.arrived_at.is_some() {
            self.tracking_sq += step.abs_range_error * step.abs_range_error * dt;
            self.tracking_time += dt;
        }
        if let Some(f) = step.filter {
            self.filter_interventions += u64::from(f.intervened);
            self.filter_correction += f.correction;
            self.filter_infeasible += u64::from(f.infeasible);
        }
        self.steps += 1;
    }

    /// The light-metrics step ([`crate::world::settings::MetricsMode::Light`]): only the integral of
    /// a^2 [m^2/s^3] that the reward's effort term reads, for an acceleration `accel` [m/s^2]
    /// held for `dt` [s].
    #[inline]
    pub fn record_effort(&mut self, accel: f64, dt: f64) {
        self.effort_l2 += accel * accel * dt;
    }

    /// Notes a collision with an obstacle in the step that started at `t` [s]; it is a
    /// collision too.
    #[inline]
    pub fn observe_obstacle(&mut self, t: f64) {
        self.obstacle_collision_time.get_or_insert(t);
        self.collision_time.get_or_insert(t);
    }

    /// Notes a separation of `distance` [m] to some pursuer at time `t` [s].
    #[inline]
    pub fn observe_distance(&mut self, distance: f64, t: f64, collision_radius: f64) {
        self.min_distance = self.min_distance.min(distance);
        if distance < collision_radius && self.collision_time.is_none() {
            self.collision_time = Some(t);
        }
    }
}

/// Summary of one episode across its pursuers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// Simulated time [s].
    pub duration: f64,
    /// Number of pursuers.
    pub pursuers: usize,
    /// Collision radius used [m].
    pub collision_radius: f64,
    /// Enclosing tolerance used [m].
    pub enclose_tolerance: f64,
    /// Smallest pairwise distance over the episode [m].
    pub min_distance: f64,
    /// Whether any pair came closer than the collision radius, or any pursuer that close to an
    /// obstacle's disc.
    pub collision: bool,
    /// Time of the first collision [s], with a pursuer or an obstacle.
    pub first_collision_time: Option<f64>,
    /// Number of pursuers involved in a collision (with a pursuer or an obstacle).
    pub colliding_pursuers: usize,
    /// Number of pursuers that collided with an obstacle (0 without obstacles); `collision`
    /// holds whenever it is > 0.
    pub obstacle_collisions: usize,
    /// First time after which every pursuer stays within tolerance [s]; None if never.
    pub time_to_enclose: Option<f64>,
    /// Mean over pursuers of the integral of |a| [m/s].
    pub mean_effort_l1: f64,
    /// Mean over pursuers of the integral of a^2 [m^2/s^3].
    pub mean_effort_l2: f64,
    /// Mean over pursuers of the integral of (|a| - v^2/r_d)^+ [m/s].
    pub mean_effort_excess: f64,
    /// Fraction of pursuer-steps with the demand beyond a_max.
    pub saturation_fraction: f64,
    /// Fraction of pursuer-steps with the repulsive term active.
    pub repulsion_fraction: f64,
    /// Total 0 -> 1 switches of delta over all pursuers.
    pub repulsion_activations: u64,
    /// Total changes of nearest colliding pursuer.
    pub nearest_changes: u64,
    /// Total reversals of the sense of rotation.
    pub rotation_reversals: u64,
    /// Sign changes of S per pursuer per second [1/s].
    pub sliding_sign_changes_per_second: f64,
    /// Fraction of pursuer-steps in which the safety filter changed the acceleration (0 when
    /// it is off).
    pub filter_intervention_rate: f64,
    /// Mean over pursuer-steps of the safety filter's |a - a_nom| [m/s^2] (0 when it is off).
    pub filter_mean_correction: f64,
    /// Pursuer-steps in which the safety filter found no acceleration meeting every
    /// constraint and took the least violation (0 when it is off).
    pub filter_infeasible_steps: u64,
    /// RMS of e_i over time and pursuers from each pursuer's arrival on the circle (see the
    /// module docs) [m]; None if no pursuer arrived.
    pub tracking_error: Option<f64>,
    /// Per event of the schedule of joining and leaving pursuers, in the order they act: the
    /// time from the event until every active pursuer was enclosed again [s], `None` if not
    /// (yet); empty without a schedule (see [`crate::perturbations::schedule`]).
    pub reenclose_times: Vec<Option<f64>>,
}

impl EpisodeSummary {
    /// The unit of each field, under its serialised name, in field order: SI, as the field
    /// docs state them; "" for counts, flags and fractions. Displays of the metrics take their
    /// units from here.
    pub const UNITS: [(&'static str, &'static str); 24] = [
        ("duration", "s"),
        ("pursuers", ""),
        ("collision_radius", "m"),
        ("enclose_tolerance", "m"),
        ("min_distance", "m"),
        ("collision", ""),
        ("first_collision_time", "s"),
        ("colliding_pursuers", ""),
        ("obstacle_collisions", ""),
        ("time_to_enclose", "s"),
        ("mean_effort_l1", "m/s"),
        ("mean_effort_l2", "m^2/s^3"),
        ("mean_effort_excess", "m/s"),
        ("saturation_fraction", ""),
        ("repulsion_fraction", ""),
        ("repulsion_activations", ""),
        ("nearest_changes", ""),
        ("rotation_reversals", ""),
        ("sliding_sign_changes_per_second", "1/s"),
        ("filter_intervention_rate", ""),
        ("filter_mean_correction", "m/s^2"),
        ("filter_infeasible_steps", ""),
        ("tracking_error", "m"),
        ("reenclose_times", "s"),
    ];
}

/// Folds per-pursuer metrics into an episode summary.
pub fn summarize(
    agents: &[AgentMetrics],
    duration: f64,
    collision_radius: f64,
    enclose_tolerance: f64,
) -> EpisodeSummary {
    let n = agents.len().max(1) as f64;
    let steps: u64 = agents.iter().map(|a| a.steps).sum();
    let per_step = |f: fn(&AgentMetrics) -> u64| {
        if steps == 0 {
            0.0
        } else {
            agents.iter().map(f).sum::<u64>() as f64 / steps as f64
        }
    };
    let time_to_enclose = agents
        .iter()
        .try_fold(0.0f64, |acc, a| a.enclosed_since.map(|t| acc.max(t)));
    EpisodeSummary {
        duration,
        pursuers: agents.len(),
        collision_radius,
        enclose_tolerance,
        min_distance: agents
            .iter()
            .map(|a| a.min_distance)
            .fold(f64::INFINITY, f64::min),
        collision: agents.iter().any(|a| a.collision_time.is_some()),
        first_collision_time: agents
            .iter()
            .filter_map(|a| a.collision_time)
            .reduce(f64::min),
        colliding_pursuers: agents.iter().filter(|a| a.collision_time.is_some()).count(),
        obstacle_collisions: agents
            .iter()
            .filter(|a| a.obstacle_collision_time.is_some())
            .count(),
        time_to_enclose,
        mean_effort_l1: agents.iter().map(|a| a.effort_l1).sum::<f64>() / n,
        mean_effort_l2: agents.iter().map(|a| a.effort_l2).sum::<f64>() / n,
        mean_effort_excess: agents.iter().map(|a| a.effort_excess).sum::<f64>() / n,
        saturation_fraction: per_step(|a| a.saturated_steps),
        repulsion_fraction: per_step(|a| a.repulsion_steps),
        repulsion_activations: agents.iter().map(|a| a.repulsion_activations).sum(),
        nearest_changes: agents.iter().map(|a| a.nearest_changes).sum(),
        rotation_reversals: agents.iter().map(|a| a.rotation_reversals).sum(),
        sliding_sign_changes_per_second: if duration > 0.0 {
            agents.iter().map(|a| a.sliding_sign_changes).sum::<u64>() as f64 / n / duration
        } else {
            0.0
        },
        filter_intervention_rate: per_step(|a| a.filter_interventions),
        filter_mean_correction: if steps == 0 {
            0.0
        } else {
            agents.iter().map(|a| a.filter_correction).sum::<f64>() / steps as f64
        },
        filter_infeasible_steps: agents.iter().map(|a| a.filter_infeasible).sum(),
        tracking_error: {
            let time: f64 = agents.iter().map(|a| a.tracking_time).sum();
            (time > 0.0).then(|| (agents.iter().map(|a| a.tracking_sq).sum::<f64>() / time).sqrt())
        },
        reenclose_times: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(accel: f64, sliding: f64, nearest: Option<u32>, e: f64) -> AgentStep {
        AgentStep {
            accel,
            saturated: accel.abs() >= 50.0,
            sliding,
            nearest,
            bearing: 1.0,
            abs_range_error: e,
            filter: None,
        }
    }

    #[test]
    fn hand_built_sequence() {
        let mut m = AgentMetrics::default();
        let dt = 0.5;
        let seq = [
            step(-20.0, 1.0, None, 10.0),
            step(50.0, -1.0, Some(2), 10.0),
            step(-16.0, 1.0, Some(3), 1.0),
            step(-16.0, 0.0, None, 1.0),
            step(-16.0, -2.0, Some(3), 1.0),
        ];
        for (k, s) in seq.iter().enumerate() {
            m.record(s, dt, dt * k as f64, -16.0, 2.0);
        }
        assert!((m.effort_l1 - 0.5 * (20.0 + 50.0 + 16.0 * 3.0)).abs() < 1e-12);
        assert!((m.effort_l2 - 0.5 * (400.0 + 2500.0 + 256.0 * 3.0)).abs() < 1e-12);
        assert!((m.effort_excess - 0.5 * (4.0 + 34.0)).abs() < 1e-12);
        assert_eq!(m.saturated_steps, 1);
        assert_eq!(
            (
                m.repulsion_steps,
                m.repulsion_activations,
                m.nearest_changes
            ),
            (3, 2, 1)
        );
        // S: + - + 0 - : the zero is skipped, so three changes.
        assert_eq!(m.sliding_sign_changes, 3);
        assert_eq!(m.enclosed_since, Some(1.0));
        // Arrived at t = 1 with e = 1 for the three last steps of 0.5 s.
        assert_eq!(
            (m.arrived_at, m.tracking_sq, m.tracking_time),
            (Some(1.0), 1.5, 1.5)
        );
        m.observe_distance(3.0, 2.0, 5.0);
        m.observe_distance(1.0, 2.5, 5.0);
        assert_eq!((m.min_distance, m.collision_time), (1.0, Some(2.0)));

        let s = summarize(
            &[
                m,
                AgentMetrics {
                    enclosed_since: Some(2.0),
                    ..Default::default()
                },
            ],
            2.5,
            5.0,
            2.0,
        );
        assert_eq!(s.time_to_enclose, Some(2.0));
        assert!(s.collision && s.colliding_pursuers == 1 && s.min_distance == 1.0);
        let s = summarize(&[m, AgentMetrics::default()], 2.5, 5.0, 2.0);
        assert_eq!(s.time_to_enclose, None);
        // Tracking error: the RMS over the time since each arrival, pursuers pooled.
        assert_eq!(s.tracking_error, Some(1.0));
        let other = AgentMetrics {
            tracking_sq: 16.5,
            tracking_time: 1.5,
            ..Default::default()
        };
        let pooled = summarize(&[m, other], 2.5, 5.0, 2.0).tracking_error;
        assert_eq!(pooled, Some(6f64.sqrt()));
        let none = summarize(&[AgentMetrics::default()], 2.5, 5.0, 2.0);
        assert_eq!(none.tracking_error, None);
        // Filter off: its metrics are zero.
        assert_eq!(
            (
                s.filter_intervention_rate,
                s.filter_mean_correction,
                s.filter_infeasible_steps
            ),
            (0.0, 0.0, 0)
        );
    }

    #[test]
    fn filter_metrics_count_interventions_corrections_and_infeasible_steps() {
        let mut m = AgentMetrics::default();
        let filtered = |correction: f64, infeasible: bool| AgentStep {
            filter: Some(FilterStep {
                correction,
                intervened: correction > 0.0,
                infeasible,
            }),
            ..step(-16.0, 1.0, None, 10.0)
        };
        for s in [
            filtered(0.0, false),
            filtered(30.0, false),
            filtered(10.0, true),
            filtered(0.0, false),
        ] {
            m.record(&s, 0.01, 0.0, -16.0, 2.0);
        }
        let s = summarize(&[m, AgentMetrics::default()], 0.04, 5.0, 2.0);
        // 2 of 4 pursuer-steps changed, by 40 m/s^2 in all.
        assert_eq!(s.filter_intervention_rate, 0.5);
        assert_eq!(s.filter_mean_correction, 10.0);
        assert_eq!(s.filter_infeasible_steps, 1);
    }

    #[test]
    fn units_name_every_summary_field_once() {
        let mut s = summarize(&[AgentMetrics::default()], 1.0, 5.0, 2.0);
        // Absent times are left out when serialised; present ones name their fields.
        s.first_collision_time = Some(0.5);
        s.time_to_enclose = Some(0.5);
        s.tracking_error = Some(0.5);
        let fields: Vec<String> = toml::Table::try_from(&s).unwrap().keys().cloned().collect();
        let mut named: Vec<String> = EpisodeSummary::UNITS
            .iter()
            .map(|(name, _)| (*name).to_owned())
            .collect();
        let mut fields = fields;
        named.sort();
        fields.sort();
        assert_eq!(named, fields);
    }
}
