//! One physics step of a [`World`] as named phases: sense, then per active pursuer command,
//! control, filter, actuate, move and record, then the clock, the obstacle contacts, the
//! target's move, the pair contacts, the schedule's events and the perception record. Each
//! phase is one short method; [`World::physics_step`] lists them in order.

use super::{Stepper, World};

use crate::geometry::kinematics::{advance, PursuerState};
use crate::geometry::neighbours::Positions;
use crate::geometry::{closest_approach, distance_squared, Relative};
use crate::laws::guidance::{Command, GuidanceLaw, GuidanceParams};
use crate::metrics::{AgentStep, FilterStep};
use crate::perturbations::actuator::lag_step;
use crate::perturbations::schedule::{self};
use crate::perturbations::target_motion::{self, Pursuers};
use crate::safety::{filter, FilterOutcome, SafetyFilter};
use crate::world::settings::{MetricsMode, Settings};

impl World {
    /// Steps 1 and 2: geometry and nearest colliding pursuers at the current positions, with
    /// a neighbour-search grid of cells `cell` [m] wide (see [`search_cell`]).
    fn sense(&mut self, p: &GuidanceParams, cell: f64) {
        for i in 0..self.x.len() {
            if self.active[i] {
                self.rel[i] =
                    Relative::from_parts(self.x[i], self.y[i], self.heading[i], &self.target);
            }
        }
        let pos = Positions {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        };
        self.search.rebuild(pos, cell);
        match &mut self.perception {
            None => {
                self.search
                    .nearest_colliding(pos, &self.rel, p.sensing_range, &mut self.nearest)
            }
            Some(perception) => perception.sense(
                &self.x,
                &self.y,
                &self.heading,
                &self.active,
                p.sensing_range,
                &mut self.nearest,
            ),
        }
        let t = self.time;
        self.obstacle_now.clear();
        self.obstacle_now
            .extend(self.obstacles.iter().map(|o| o.at(t)));
    }

    /// The law's command for active pursuer `i` at the last sensing, on what P_i perceives,
    /// with the target feed-forward when `feedforward`.
    // Called once per pursuer and physics step; left out of line, the call and its two
    // branches cost 29 instructions per agent-step (benchmarks/instructions.py).
    #[inline(always)]
    fn command(&self, law: &dyn GuidanceLaw, feedforward: bool, i: usize) -> Command {
        let (swarm, seen) = match &self.perception {
            None => (&self.rel[..], &self.active[..]),
            Some(p) => p.view(i),
        };
        let nearest_rel = self.nearest[i].map(|j| swarm[j as usize]);
        if feedforward {
            let velocity = (self.target.vx, self.target.vy);
            law.command_feedforward(i, swarm, seen, nearest_rel.as_ref(), velocity)
        } else {
            law.command_in_swarm(i, swarm, seen, nearest_rel.as_ref())
        }
    }

    /// The law at the current state, without moving: fills `law_accel`, `sliding`, `nearest`.
    pub(super) fn evaluate(&mut self, st: &Stepper<'_>) {
        let (law, set) = (st.law, st.set);
        self.sense(law.params(), st.cell);
        self.sensed = true;
        for i in 0..self.x.len() {
            let cmd = if self.active[i] {
                self.command(law, set.target_feedforward, i)
            } else {
                Default::default()
            };
            (self.law_accel[i], self.sliding[i]) = (cmd.accel, cmd.sliding);
            self.commands[i] = cmd;
        }
        self.commanded = true;
    }

    /// One physics step, as named phases: sense, then per active pursuer command, control,
    /// filter, actuate, move and record, then the clock, the obstacle contacts, the target's
    /// move, the pair contacts, the schedule's events and the perception record.
    pub(super) fn physics_step(&mut self, st: &Stepper<'_>, actions: &[f64]) {
        let (law, set) = (st.law, st.set);
        let p = law.params();
        let reuse = self.sense_phase(p, st.cell);
        let t_start = self.time;
        for i in 0..self.x.len() {
            if self.active[i] {
                self.pursuer_phases(law, set, actions[i], i, reuse, t_start);
            } else {
                self.accel[i] = 0.0;
                self.saturated[i] = false;
            }
        }
        if let (Some(s), MetricsMode::Full) = (&set.schedule, set.metrics) {
            self.schedule
                .observe_enclosure(s, t_start, &self.active, &self.metrics);
        }
        self.steps += 1;
        // A product, not a running sum: the clock must not drift over long episodes.
        self.time = self.steps as f64 * set.dt();
        self.obstacle_contacts(t_start, set.collision_radius);
        self.target_phase(set, p.speed);
        self.pair_contacts(set, st.cell, t_start);
        self.events_phase(set);
        // What the step left, for the sensing delay: after the target and the schedule moved.
        if let Some(p) = &mut self.perception {
            p.record(&self.x, &self.y, &self.heading, self.target);
        }
    }

    /// Sense: the geometry and Algorithm 1 at the step's start (unless `evaluate` left them),
    /// and the start-of-step states that the safety filter and the closest-approach pass
    /// read. Returns whether the law's commands of `evaluate` are this step's: the state has
    /// not moved since it sensed and ran the law (a function of the sensed state alone), so
    /// reusing them is bit-identical and at one physics step per decision saves running the
    /// law twice.
    #[inline]
    fn sense_phase(&mut self, p: &GuidanceParams, cell: f64) -> bool {
        let reuse = self.sensed && self.commanded;
        if !self.sensed {
            self.sense(p, cell);
        }
        (self.sensed, self.commanded) = (false, false);
        self.prev_x.copy_from_slice(&self.x);
        self.prev_y.copy_from_slice(&self.y);
        self.prev_heading.copy_from_slice(&self.heading);
        reuse
    }

    /// One active pursuer's step: command (the law), control (the mode and the action),
    /// filter, actuate (the lag), move (the exact arc), record (its metrics).
    #[inline]
    fn pursuer_phases(
        &mut self,
        law: &dyn GuidanceLaw,
        set: &Settings,
        action: f64,
        i: usize,
        reuse: bool,
        t_start: f64,
    ) {
        let p = law.params();
        let cmd = if reuse {
            self.commands[i]
        } else {
            self.command(law, set.target_feedforward, i)
        };
        let applied = set.control[i].apply(&cmd, action, &set.residual, p.accel_max);
        let (nominal, saturated) = (applied.accel, applied.saturated);
        let filtered = set
            .safety
            .as_ref()
            .map(|safety| self.filter_phase(safety, p, nominal, set.dt(), i));
        let accel = self.actuate_phase(i, filtered.map_or(nominal, |f| f.accel), set);
        self.law_accel[i] = cmd.accel;
        self.sliding[i] = cmd.sliding;
        self.accel[i] = accel;
        self.saturated[i] = saturated;
        let next = advance(
            PursuerState {
                x: self.x[i],
                y: self.y[i],
                heading: self.heading[i],
            },
            p.speed,
            accel,
            set.dt(),
        );
        (self.x[i], self.y[i], self.heading[i]) = (next.x, next.y, next.heading);
        if set.metrics == MetricsMode::Full {
            let step = AgentStep {
                accel,
                saturated,
                sliding: cmd.sliding,
                nearest: if cmd.repulsion { self.nearest[i] } else { None },
                bearing: self.rel[i].bearing,
                abs_range_error: self.rel[i].range_error(p.radius).abs(),
                filter: filtered.map(|out| FilterStep {
                    correction: (out.accel - nominal).abs(),
                    intervened: out.intervened,
                    infeasible: out.infeasible,
                }),
            };
            let orbit = p.orbit_accel();
            self.metrics[i].record(&step, set.dt(), t_start, orbit, set.enclose_tolerance);
        } else {
            self.metrics[i].record_effort(accel, set.dt());
        }
    }

    /// Filter: the safety filter on pursuer i's `accel` [m/s^2], against the start-of-step
    /// states of the neighbours the search finds within its range and the obstacles.
    #[inline]
    fn filter_phase(
        &mut self,
        safety: &SafetyFilter,
        p: &GuidanceParams,
        accel: f64,
        dt: f64,
        i: usize,
    ) -> FilterOutcome {
        let start = Positions {
            x: &self.prev_x,
            y: &self.prev_y,
            active: &self.active,
        };
        let sensed = &mut self.sensed_states;
        let heading = &self.prev_heading;
        let range_sq = safety.sensing_range * safety.sensing_range;
        sensed.clear();
        self.search.for_each_candidate(start, i, |j| {
            // The filter skips farther ones too; not copying them is cheaper.
            if distance_squared(start.x[i], start.y[i], start.x[j], start.y[j]) <= range_sq {
                sensed.push(PursuerState {
                    x: start.x[j],
                    y: start.y[j],
                    heading: heading[j],
                });
            }
        });
        let own_state = PursuerState {
            x: start.x[i],
            y: start.y[i],
            heading: heading[i],
        };
        filter(
            safety,
            &own_state,
            p.speed,
            accel,
            p.accel_max,
            dt,
            sensed,
            &self.obstacle_now,
        )
    }

    /// Actuate: pursuer i's applied acceleration [m/s^2] through the actuator lag, if any.
    #[inline]
    fn actuate_phase(&mut self, i: usize, accel: f64, set: &Settings) -> f64 {
        let tau = set.scenario.features.actuator.tau;
        if tau > 0.0 {
            let lag = lag_step(self.lagged[i], accel, tau, set.dt());
            self.lagged[i] = lag.end;
            return lag.mean;
        }
        accel
    }

    /// The target moves; it reacts to the pursuers where they were at the start of the step,
    /// as they sensed it.
    #[inline]
    fn target_phase(&mut self, set: &Settings, speed: f64) {
        target_motion::step(
            set.scenario.features.target_motion.as_ref(),
            &mut self.motion,
            &mut self.target,
            speed,
            set.dt(),
            self.time,
            Pursuers {
                x: &self.prev_x,
                y: &self.prev_y,
                active: &self.active,
            },
        );
    }

    /// Contacts: the closest approach of every nearby pair in the step that started at
    /// `t_start` [s]. Pairs found from the start-of-step grid: a pair that comes within the
    /// collision radius during the step started within collision_radius + 2 v dt, which a
    /// cell [m] covers ([`Settings::search_cell`]), so no such pair is missed. Pairs that start farther apart
    /// than a cell are skipped, by brute force as by the grid: distances are exact below
    /// cell - 2 v dt, and a pursuer that nobody approached keeps +inf.
    #[inline]
    fn pair_contacts(&mut self, set: &Settings, cell: f64, t_start: f64) {
        let reach_sq = cell * cell;
        let pos = Positions {
            x: &self.prev_x,
            y: &self.prev_y,
            active: &self.active,
        };
        for i in 0..self.x.len() {
            if !self.active[i] {
                continue;
            }
            let (xs, ys, xe, ye) = (&self.prev_x, &self.prev_y, &self.x, &self.y);
            let (metrics, step_min) = (&mut self.metrics, &mut self.step_min_distance);
            self.search.for_each_later_candidate(pos, i, |j| {
                if distance_squared(xs[i], ys[i], xs[j], ys[j]) <= reach_sq {
                    let d = closest_approach(
                        (xs[i], ys[i]),
                        (xe[i], ye[i]),
                        (xs[j], ys[j]),
                        (xe[j], ye[j]),
                    );
                    metrics[i].observe_distance(d, t_start, set.collision_radius);
                    metrics[j].observe_distance(d, t_start, set.collision_radius);
                    step_min[i] = step_min[i].min(d);
                    step_min[j] = step_min[j].min(d);
                }
            });
        }
    }

    /// Events: the clock has reached the next step's start, so the schedule's events due
    /// then act (pursuers join and leave).
    #[inline]
    fn events_phase(&mut self, set: &Settings) {
        if let Some(s) = &set.schedule {
            let pursuers = schedule::Pursuers {
                x: &mut self.x,
                y: &mut self.y,
                heading: &mut self.heading,
                active: &mut self.active,
                metrics: &mut self.metrics,
            };
            self.schedule
                .apply_due(s, self.steps, &self.target, &mut self.rng, pursuers);
        }
    }

    /// The closest-approach pass against the obstacles for the physics step that started at
    /// `t_start` [s] and ends now: a pursuer whose closest approach to a disc's centre falls
    /// below `collision_radius` + its radius collides with it (see [`crate::perturbations::obstacles`]).
    fn obstacle_contacts(&mut self, t_start: f64, collision_radius: f64) {
        if self.obstacles.is_empty() {
            return;
        }
        let t = self.time;
        self.obstacle_end.clear();
        self.obstacle_end
            .extend(self.obstacles.iter().map(|o| o.at(t)));
        for i in (0..self.x.len()).filter(|&i| self.active[i]) {
            let (start, end) = ((self.prev_x[i], self.prev_y[i]), (self.x[i], self.y[i]));
            for (a, b) in self.obstacle_now.iter().zip(&self.obstacle_end) {
                let d = closest_approach(start, end, (a.x, a.y), (b.x, b.y));
                if d - a.radius < collision_radius {
                    self.metrics[i].observe_obstacle(t_start);
                    self.step_obstacle_hit[i] = true;
                }
            }
        }
    }
}
