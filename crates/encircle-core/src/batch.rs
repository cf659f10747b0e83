//! The batched simulator: E environments of n pursuers each, stepped together.
//!
//! Each environment ([`World`]) keeps its pursuers in struct-of-arrays buffers sized once at
//! construction; a step allocates nothing. Environments are independent, so they are stepped in
//! parallel with rayon, and each one has its own random stream ([`crate::scenario::env_rng`]):
//! results are bit-identical whatever the thread count or the batch size.
//!
//! One physics step of one environment, in order:
//! 1. the geometry of every active pursuer relative to the target;
//! 2. the nearest colliding pursuer of each (Algorithm 1);
//! 3. the guidance law ([`GuidanceLaw::command_in_swarm`]), then the control mode, then the
//!    safety filter if any ([`crate::safety`], on the neighbours' states at the start of the
//!    step) give the applied acceleration;
//! 4. the exact zero-order-hold arc moves every pursuer, the target moves
//!    ([`crate::target_motion`]);
//! 5. the metrics take the step, including the closest approach of every nearby pair and of
//!    every pursuer to every obstacle ([`crate::obstacles`]).
//!
//! With sensing perturbations ([`crate::sensing`]) steps 2 and 3 run on what each pursuer
//! perceives; with an actuator lag ([`crate::actuator`]) step 4 turns the pursuer by the lagged
//! acceleration. Both are skipped when off.

use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::actuator::lag_step;
use crate::control::check_actions;
use crate::error::{require_len, EncircleError, Result};
use crate::geometry::{closest_approach, distance_squared, Relative};
use crate::guidance::{Command, GuidanceLaw, GuidanceParams};
use crate::kinematics::{advance, wrap_angle, PursuerState, TargetState};
use crate::metrics::{summarize, AgentMetrics, AgentStep, EpisodeSummary, FilterStep};
use crate::neighbours::{Candidates, NeighbourSearch, Positions, SearchMethod};
use crate::obstacles::{DiscState, Obstacle, MAX_OBSTACLES};
use crate::safety::{filter, FilterOutcome, SafetyFilter};
use crate::scenario::{env_rng, Scenario};
use crate::schedule::{self, Schedule, ScheduleState};
use crate::sensing::{sensing_rng, Perception, SensingConfig};
use crate::settings::{MetricsMode, Settings};
use crate::target_motion::{self, MotionState, Pursuers, TargetMotion};

/// One environment: the state of its pursuers and target, what the last step did, and its
/// metrics. Fields are read through the accessors; [`BatchSim`] writes them.
///
/// Serialised (for env snapshots, see [`crate::env`]) with everything that determines its
/// future, the random stream's position included; the scratch buffers and the neighbour
/// grid, which every step rebuilds before reading, are skipped and remade by
/// [`BatchSim::restored_worlds`].
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct World {
    target: TargetState,
    motion: MotionState,
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
    active: Vec<bool>,
    accel: Vec<f64>,
    saturated: Vec<bool>,
    law_accel: Vec<f64>,
    sliding: Vec<f64>,
    nearest: Vec<Option<u32>>,
    step_min_distance: Vec<f64>,
    rel: Vec<Relative>,
    #[serde(skip)]
    scratch: Vec<PursuerState>,
    #[serde(skip)]
    prev_x: Vec<f64>,
    #[serde(skip)]
    prev_y: Vec<f64>,
    #[serde(skip)]
    prev_heading: Vec<f64>,
    /// The sensed neighbours' states handed to the safety filter (capacity n).
    #[serde(skip)]
    sensed_states: Vec<PursuerState>,
    #[serde(skip)]
    search: NeighbourSearch,
    /// Whether `rel`, `nearest` and `search` describe the current positions (set by
    /// `evaluate`, so that the next step does not sense the same state again).
    sensed: bool,
    /// The law's command for each pursuer at the state `evaluate` sensed, which the next
    /// physics step applies instead of computing it again; valid while `commanded` and
    /// `sensed` both hold (a restored world has `commanded` false and computes them).
    #[serde(skip)]
    commands: Vec<Command>,
    #[serde(skip)]
    commanded: bool,
    #[serde(with = "crate::metrics::snapshot_serde")]
    metrics: Vec<AgentMetrics>,
    /// The episode's obstacles, positions functions of `time` ([`crate::obstacles`]).
    #[serde(with = "crate::obstacles::snapshot_serde")]
    obstacles: Vec<Obstacle>,
    /// The obstacles at the last sensing (the start of a physics step).
    #[serde(skip)]
    obstacle_now: Vec<DiscState>,
    /// The obstacles at the end of the physics step, for the closest-approach pass.
    #[serde(skip)]
    obstacle_end: Vec<DiscState>,
    /// Whether each pursuer came within the collision radius of an obstacle's disc during
    /// the last [`BatchSim::step`].
    step_obstacle_hit: Vec<bool>,
    time: f64,
    steps: u64,
    rng: ChaCha8Rng,
    /// Progress through the schedule of joining and leaving pursuers.
    schedule: ScheduleState,
    /// The lagged acceleration at the end of the last physics step [m/s^2] (0 without a lag).
    lagged: Vec<f64>,
    /// What each pursuer perceives; `None` when sensing is exact.
    perception: Option<Perception>,
    /// Pursuers the schedule had brought in when the current decision began (those after
    /// joined during it).
    #[serde(skip)]
    entered_before: usize,
}

/// What P_i perceives of P_j under perturbed sensing (NaN positions when it does not see it).
#[inline(never)]
fn perceived(p: &Perception, i: usize, j: usize) -> Sensed {
    let (x, y, heading) = p.perceived(i, j).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
    Sensed {
        rel: p.view(i).0[j],
        x,
        y,
        heading,
    }
}

/// What pursuer i sensed of pursuer j at the last sensing.
#[derive(Debug, Clone, Copy)]
pub struct Sensed {
    /// P_j's geometry relative to the target as P_i perceives it.
    pub rel: Relative,
    /// P_j's perceived position [m].
    pub x: f64,
    /// P_j's perceived position [m].
    pub y: f64,
    /// P_j's sensed heading [rad].
    pub heading: f64,
}

impl World {
    /// A world of `n` pursuers whose random streams are those of environment `stream` under
    /// seed 0.
    fn new(
        n: usize,
        search: SearchMethod,
        stream: u64,
        sensing: &SensingConfig,
        schedule: Option<&Schedule>,
    ) -> Self {
        Self {
            target: TargetState::default(),
            motion: MotionState::default(),
            x: vec![0.0; n],
            y: vec![0.0; n],
            heading: vec![0.0; n],
            active: vec![true; n],
            accel: vec![0.0; n],
            saturated: vec![false; n],
            law_accel: vec![0.0; n],
            sliding: vec![0.0; n],
            nearest: vec![None; n],
            step_min_distance: vec![f64::INFINITY; n],
            rel: vec![Relative::default(); n],
            scratch: vec![PursuerState::default(); n],
            prev_x: vec![0.0; n],
            prev_y: vec![0.0; n],
            prev_heading: vec![0.0; n],
            sensed_states: Vec::with_capacity(n),
            search: NeighbourSearch::new(search, n),
            sensed: false,
            commands: vec![Command::default(); n],
            commanded: false,
            metrics: vec![AgentMetrics::default(); n],
            obstacles: Vec::new(),
            obstacle_now: Vec::new(),
            obstacle_end: Vec::new(),
            step_obstacle_hit: vec![false; n],
            time: 0.0,
            steps: 0,
            rng: env_rng(0, stream),
            schedule: ScheduleState::new(schedule, n),
            lagged: vec![0.0; n],
            perception: (!sensing.is_exact())
                .then(|| Perception::new(n, sensing, sensing_rng(0, stream))),
            entered_before: 0,
        }
    }

    /// A deserialised world made ready to step: checked against `n` pursuers (a corrupt
    /// snapshot is an error, never a panic later), its scratch buffers allocated and its
    /// neighbour grid rebuilt at its positions, as the last sensing left it.
    fn restored(
        mut self,
        n: usize,
        search: SearchMethod,
        cell: f64,
        schedule: Option<&Schedule>,
        sensing: &SensingConfig,
    ) -> Result<Self> {
        let lengths = [
            ("x", self.x.len()),
            ("y", self.y.len()),
            ("heading", self.heading.len()),
            ("active", self.active.len()),
            ("accel", self.accel.len()),
            ("saturated", self.saturated.len()),
            ("law_accel", self.law_accel.len()),
            ("sliding", self.sliding.len()),
            ("nearest", self.nearest.len()),
            ("step_min_distance", self.step_min_distance.len()),
            ("rel", self.rel.len()),
            ("metrics", self.metrics.len()),
            ("step_obstacle_hit", self.step_obstacle_hit.len()),
            ("lagged", self.lagged.len()),
        ];
        if let Some((name, len)) = lengths.iter().find(|(_, len)| *len != n) {
            return Err(EncircleError::snapshot(format!(
                "corrupt: a world's `{name}` has {len} entries for {n} pursuers"
            )));
        }
        if let Some(j) = self.nearest.iter().flatten().find(|&&j| j as usize >= n) {
            return Err(EncircleError::snapshot(format!(
                "corrupt: a nearest colliding pursuer {j} of {n} pursuers"
            )));
        }
        self.schedule.check(schedule, n)?;
        if self.obstacles.len() > MAX_OBSTACLES {
            return Err(EncircleError::snapshot(format!(
                "corrupt: {} obstacles, at most {MAX_OBSTACLES}",
                self.obstacles.len()
            )));
        }
        if let Some(k) =
            (0..self.obstacles.len()).find(|&k| self.obstacles[k].validate("obstacle").is_err())
        {
            return Err(EncircleError::snapshot(format!(
                "corrupt: obstacle {k} is not a valid obstacle"
            )));
        }
        self.obstacle_now = self.obstacles.iter().map(|o| o.at(self.time)).collect();
        self.obstacle_end = self.obstacle_now.clone();
        match (&mut self.perception, sensing.is_exact()) {
            (Some(p), false) => p.check(n, sensing)?,
            (None, true) => {}
            _ => {
                return Err(EncircleError::snapshot(
                    "corrupt: a world's sensing state does not match the configuration",
                ))
            }
        }
        self.scratch = vec![PursuerState::default(); n];
        self.prev_x = vec![0.0; n];
        self.prev_y = vec![0.0; n];
        self.prev_heading = vec![0.0; n];
        self.sensed_states = Vec::with_capacity(n);
        self.commands = vec![Command::default(); n];
        self.commanded = false;
        self.search = NeighbourSearch::new(search, n);
        let pos = Positions {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        };
        self.search.rebuild(pos, cell);
        Ok(self)
    }

    /// Starts a new episode from `scenario`, drawing from this world's stream, and evaluates
    /// the law at the new state. The scenario must have this world's pursuer count.
    pub(crate) fn restart(&mut self, scenario: &Scenario, stepper: &Stepper<'_>) {
        let mut drawn = std::mem::take(&mut self.scratch);
        let initial = scenario.num_pursuers();
        scenario.fill_initial_states(&mut self.rng, &mut drawn[..initial]);
        scenario.fill_obstacles(&mut self.rng, &mut self.obstacles);
        self.reset(
            &drawn[..initial],
            scenario.target,
            stepper.set.scenario.features.target_motion.as_ref(),
            stepper.law.params(),
            stepper.set.schedule.as_ref(),
        );
        self.scratch = drawn;
        self.evaluate(stepper);
    }

    /// Physics steps `steps` of a decision of `substeps` holding `actions`; after the last,
    /// the law evaluated at the new state (so the observation and the next step share the
    /// sensing). A decision taken in several parts is the same as in one.
    pub(crate) fn decide(
        &mut self,
        stepper: &Stepper<'_>,
        actions: &[f64],
        steps: std::ops::Range<usize>,
        substeps: usize,
    ) {
        if steps.start == 0 {
            self.entered_before = self.schedule.entered();
            self.begin_advance();
        }
        for _ in steps.clone() {
            self.physics_step(stepper, actions);
        }
        if steps.end == substeps {
            self.evaluate(stepper);
        }
    }

    /// Marks pursuer `i` as out of the simulation (it stops moving and is nobody's neighbour).
    pub(crate) fn deactivate(&mut self, i: usize) {
        self.active[i] = false;
        self.sensed = false;
    }

    /// Starts a new episode from `states` and `target`, the target moving by `motion`; all
    /// pursuers active, metrics cleared, the obstacles back at their t = 0 positions. With a
    /// schedule, `states` are those present at the start: the joiners wait inactive, and the
    /// events at time 0 act.
    fn reset(
        &mut self,
        states: &[PursuerState],
        target: TargetState,
        motion: Option<&TargetMotion>,
        p: &GuidanceParams,
        schedule: Option<&Schedule>,
    ) {
        self.step_obstacle_hit.fill(false);
        self.target = target;
        for (i, s) in states.iter().enumerate() {
            (self.x[i], self.y[i], self.heading[i]) = (s.x, s.y, wrap_angle(s.heading));
        }
        self.active.fill(true);
        self.accel.fill(0.0);
        self.saturated.fill(false);
        self.law_accel.fill(0.0);
        self.sliding.fill(0.0);
        self.nearest.fill(None);
        self.step_min_distance.fill(f64::INFINITY);
        self.metrics.fill(AgentMetrics::default());
        self.sensed = false;
        self.time = 0.0;
        self.steps = 0;
        let pursuers = schedule::Pursuers {
            x: &mut self.x,
            y: &mut self.y,
            heading: &mut self.heading,
            active: &mut self.active,
            metrics: &mut self.metrics,
        };
        self.schedule
            .begin(schedule, &self.target, &mut self.rng, pursuers);
        // After the schedule: an evasive target flees the pursuers present at the start.
        let pursuers = Pursuers {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        };
        self.motion = target_motion::start(motion, &mut self.target, p.speed, pursuers);
        self.lagged.fill(0.0);
        if let Some(p) = &mut self.perception {
            p.reset(&self.x, &self.y, &self.heading, self.target);
        }
    }

    fn positions(&self) -> Positions<'_> {
        Positions {
            x: &self.x,
            y: &self.y,
            active: &self.active,
        }
    }

    /// `substeps` physics steps with `actions` (one per pursuer) held throughout.
    fn advance(&mut self, stepper: &Stepper<'_>, actions: &[f64], substeps: usize) {
        self.begin_advance();
        for _ in 0..substeps {
            self.physics_step(stepper, actions);
        }
    }

    /// Clears what a call's physics steps accumulate.
    fn begin_advance(&mut self) {
        self.step_min_distance.fill(f64::INFINITY);
        self.step_obstacle_hit.fill(false);
    }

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
    fn evaluate(&mut self, st: &Stepper<'_>) {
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
    fn physics_step(&mut self, st: &Stepper<'_>, actions: &[f64]) {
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
    /// below `collision_radius` + its radius collides with it (see [`crate::obstacles`]).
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

    /// The smallest distance between two active pursuers now [m] (see
    /// [`AgentMetrics::min_distance`] for when it is exact), and `INFINITY` if none is in reach.
    pub fn min_pair_distance(&mut self, cell: f64) -> f64 {
        self.sensed = false;
        self.search.rebuild(
            Positions {
                x: &self.x,
                y: &self.y,
                active: &self.active,
            },
            cell,
        );
        let pos = self.positions();
        let mut best = f64::INFINITY;
        for i in (0..self.x.len()).filter(|&i| self.active[i]) {
            self.search.for_each_later_candidate(pos, i, |j| {
                best = best.min(crate::geometry::distance_squared(
                    pos.x[i], pos.y[i], pos.x[j], pos.y[j],
                ));
            });
        }
        best.sqrt()
    }

    /// Geometry relative to the target at the last [`BatchSim::evaluate`] or step start.
    pub fn relative(&self) -> &[Relative] {
        &self.rel
    }

    /// Pursuer i's own geometry relative to the target as it perceives it at the last
    /// sensing (the true one when sensing is exact).
    pub fn sensed_own(&self, i: usize) -> Relative {
        match &self.perception {
            None => self.rel[i],
            Some(p) => p.view(i).0[i],
        }
    }

    /// What pursuer i sensed of pursuer j at the last sensing (the truth when sensing is
    /// exact); meaningful for the j that [`World::for_each_sensed`] visits and for
    /// [`World::nearest`].
    // Inlined: the observations call it per neighbour and decision, and LLVM kept it out of
    // line; the perceived case stays a call.
    #[inline(always)]
    pub fn sensed(&self, i: usize, j: usize) -> Sensed {
        match &self.perception {
            None => Sensed {
                rel: self.rel[j],
                x: self.x[j],
                y: self.y[j],
                heading: self.heading[j],
            },
            Some(p) => perceived(p, i, j),
        }
    }

    /// Calls `f(j)` for every pursuer j that P_i may sense within the search cell (>= r_s) at
    /// the positions of the last [`BatchSim::evaluate`] or step start: the neighbour search's
    /// candidates when sensing is exact, else every pursuer P_i saw at the last sensing
    /// (perceived positions may lie outside the grid's cells).
    pub fn for_each_sensed(&self, i: usize, mut f: impl FnMut(usize)) {
        // One loop over either kind of candidate, so that `f` is inlined (the observations
        // call it per neighbour).
        let candidates = match &self.perception {
            None => self.search.candidates(self.positions(), i),
            Some(p) => Candidates::among(p.view(i).1, i),
        };
        for j in candidates {
            f(j);
        }
    }

    /// What each pursuer perceives, or `None` when sensing is exact.
    pub fn perception(&self) -> Option<&Perception> {
        self.perception.as_ref()
    }

    /// The lagged acceleration at the end of the last physics step [m/s^2] (0 without an
    /// actuator lag).
    pub fn lagged_accel(&self) -> &[f64] {
        &self.lagged
    }

    /// Pursuer states now.
    pub fn state(&self, i: usize) -> PursuerState {
        PursuerState {
            x: self.x[i],
            y: self.y[i],
            heading: self.heading[i],
        }
    }
    /// The target now.
    pub fn target(&self) -> TargetState {
        self.target
    }
    /// x [m] of each pursuer.
    pub fn x(&self) -> &[f64] {
        &self.x
    }
    /// y [m] of each pursuer.
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    /// Heading [rad] of each pursuer.
    pub fn heading(&self) -> &[f64] {
        &self.heading
    }
    /// Which pursuers take part.
    pub fn active(&self) -> &[bool] {
        &self.active
    }
    /// Acceleration applied in the last physics step [m/s^2]: with an actuator lag, the
    /// step's mean of the lagged acceleration.
    pub fn accel(&self) -> &[f64] {
        &self.accel
    }
    /// Whether the actuator bound limited the controller in the last physics step (see
    /// [`crate::control`]).
    pub fn saturated(&self) -> &[bool] {
        &self.saturated
    }
    /// The law's (saturated) acceleration in the last physics step [m/s^2].
    pub fn law_accel(&self) -> &[f64] {
        &self.law_accel
    }
    /// S_i in the last physics step [m/s].
    pub fn sliding(&self) -> &[f64] {
        &self.sliding
    }
    /// The nearest colliding pursuer in the last physics step.
    pub fn nearest(&self) -> &[Option<u32>] {
        &self.nearest
    }
    /// Each pursuer's closest approach to any other during the last [`BatchSim::step`] [m].
    pub fn step_min_distance(&self) -> &[f64] {
        &self.step_min_distance
    }
    /// Running metrics of each pursuer.
    pub fn metrics(&self) -> &[AgentMetrics] {
        &self.metrics
    }
    /// Pursuers the schedule had brought in when the last decision began.
    pub fn entered_before_decision(&self) -> usize {
        self.entered_before
    }
    /// The episode's obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    /// The obstacles at the last [`BatchSim::evaluate`] or step start (what the observations
    /// and the safety filter sense).
    pub fn sensed_obstacles(&self) -> &[DiscState] {
        &self.obstacle_now
    }
    /// Whether each pursuer collided with an obstacle during the last [`BatchSim::step`].
    pub fn step_obstacle_hit(&self) -> &[bool] {
        &self.step_obstacle_hit
    }
    /// Simulated time since the reset [s].
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Physics steps since the reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Progress through the schedule of joining and leaving pursuers.
    pub fn schedule(&self) -> &ScheduleState {
        &self.schedule
    }
}

/// E environments stepped together.
#[derive(Debug)]
pub struct BatchSim {
    settings: Settings,
    /// Worker threads; 0 uses rayon's global pool.
    threads: usize,
    law: Box<dyn GuidanceLaw>,
    worlds: Vec<World>,
    pool: Option<rayon::ThreadPool>,
    /// The actions of analytic-only batches stepped with `None`.
    zeros: Vec<f64>,
    /// Width of the neighbour-search cells [m], see [`Settings::search_cell`].
    cell: f64,
}

impl BatchSim {
    /// `num_envs` (>= 1) environments stepping under `settings` on `threads` worker threads
    /// (0: rayon's global pool); allocates every buffer, after checking its size.
    /// Environments start at the origin and must be reset before they are stepped; their
    /// random streams are seeded with 0.
    pub fn new(num_envs: usize, settings: Settings, threads: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(EncircleError::invalid("num_envs", 0, "must be >= 1"));
        }
        let n = settings.num_pursuers();
        crate::limits::check_batch(num_envs, n, threads)?;
        let law = settings.law.build(*settings.params())?;
        let features = &settings.scenario.features;
        if !features.sensing.is_exact() {
            crate::limits::check_memory(
                &format!("the sensing state of {num_envs} environments of {n} pursuers"),
                features
                    .sensing
                    .bytes_per_world(n)
                    .and_then(|b| b.checked_mul(num_envs as u128)),
            )?;
        }
        let worlds = (0..num_envs)
            .map(|e| {
                World::new(
                    n,
                    settings.search,
                    e as u64,
                    &features.sensing,
                    settings.schedule.as_ref(),
                )
            })
            .collect();
        let pool = match threads {
            0 => None,
            t => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| EncircleError::invalid("threads", t, &e.to_string()))?,
            ),
        };
        Ok(Self {
            cell: settings.search_cell(),
            settings,
            threads,
            law,
            worlds,
            pool,
            zeros: vec![0.0; n],
        })
    }

    /// The settings every environment steps under.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.worlds.len()
    }
    /// Pursuers per environment.
    pub fn num_pursuers(&self) -> usize {
        self.settings.num_pursuers()
    }
    /// Environment `e`.
    pub fn world(&self, e: usize) -> &World {
        &self.worlds[e]
    }
    /// All environments.
    pub fn worlds(&self) -> &[World] {
        &self.worlds
    }

    fn check_env(&self, e: usize) -> Result<()> {
        if e < self.worlds.len() {
            Ok(())
        } else {
            Err(EncircleError::invalid(
                "env",
                e,
                &format!("must be < num_envs = {}", self.worlds.len()),
            ))
        }
    }

    /// Deserialised worlds made ready to replace this batch's ([`BatchSim::replace_worlds`]):
    /// one per environment, each checked and given its buffers (see [`World`]).
    pub(crate) fn restored_worlds(&self, worlds: Vec<World>) -> Result<Vec<World>> {
        if worlds.len() != self.worlds.len() {
            return Err(EncircleError::snapshot(format!(
                "corrupt: {} worlds for {} environments",
                worlds.len(),
                self.worlds.len()
            )));
        }
        let n = self.num_pursuers();
        worlds
            .into_iter()
            .map(|w| {
                w.restored(
                    n,
                    self.settings.search,
                    self.cell,
                    self.settings.schedule.as_ref(),
                    &self.settings.scenario.features.sensing,
                )
            })
            .collect()
    }

    /// Replaces every world with `worlds` from [`BatchSim::restored_worlds`].
    pub(crate) fn replace_worlds(&mut self, worlds: Vec<World>) {
        self.worlds = worlds;
    }

    /// Re-seeds environment `e`'s random streams (initial conditions, sensing) to
    /// `(seed, stream)`.
    pub fn seed_env(&mut self, e: usize, seed: u64, stream: u64) -> Result<()> {
        self.check_env(e)?;
        self.worlds[e].rng = env_rng(seed, stream);
        if let Some(p) = &mut self.worlds[e].perception {
            p.seed(sensing_rng(seed, stream));
        }
        Ok(())
    }

    /// Sets environment `e`'s random stream (`e` < num_envs).
    pub(crate) fn set_rng(&mut self, e: usize, rng: ChaCha8Rng) {
        self.worlds[e].rng = rng;
    }

    /// Starts a new episode in environment `e` from explicit states: n of them, or with a
    /// schedule those present at the start ([`Settings::initial_pursuers`]).
    pub fn reset_env(
        &mut self,
        e: usize,
        states: &[PursuerState],
        target: TargetState,
    ) -> Result<()> {
        self.check_env(e)?;
        let initial = self.settings.initial_pursuers();
        require_len("states", states.len(), initial, &format!("({initial}, 3)"))?;
        for (k, s) in states.iter().enumerate() {
            crate::error::require_finite(&format!("states[{k}]"), &[s.x, s.y, s.heading])?;
        }
        crate::error::require_finite("target", &[target.x, target.y, target.vx, target.vy])?;
        let set = &self.settings;
        let motion = set.scenario.features.target_motion.as_ref();
        let (p, schedule) = (set.params(), set.schedule.as_ref());
        self.worlds[e].reset(states, target, motion, p, schedule);
        Ok(())
    }

    /// Replaces environment `e`'s obstacles by `obstacles` (each checked, at most
    /// [`MAX_OBSTACLES`]); they keep moving from their positions at the world's time. A reset
    /// from explicit states keeps them, a reset from a scenario draws the scenario's.
    pub fn set_obstacles(&mut self, e: usize, obstacles: &[Obstacle]) -> Result<()> {
        self.check_env(e)?;
        if obstacles.len() > MAX_OBSTACLES {
            return Err(EncircleError::invalid(
                "obstacles",
                format!("{} entries", obstacles.len()),
                &format!("must hold at most {MAX_OBSTACLES} obstacles"),
            ));
        }
        for (k, o) in obstacles.iter().enumerate() {
            o.validate(&format!("obstacles[{k}]"))?;
        }
        let world = &mut self.worlds[e];
        world.obstacles.clear();
        world.obstacles.extend_from_slice(obstacles);
        world.sensed = false;
        Ok(())
    }

    /// Starts a new episode in environment `e` from `scenario`, drawing from `e`'s stream.
    /// Allocation-free: the states are drawn straight into the environment's buffers.
    pub fn reset_env_from(&mut self, e: usize, scenario: &Scenario) -> Result<()> {
        self.check_env(e)?;
        let n = self.settings.initial_pursuers();
        if scenario.num_pursuers() != n {
            return Err(EncircleError::invalid(
                "scenario",
                &scenario.name,
                &format!(
                    "has {} pursuers, the batch {n} at the start",
                    scenario.num_pursuers()
                ),
            ));
        }
        let (worlds, stepper, _) = self.split_mut();
        worlds[e].restart(scenario, &stepper);
        Ok(())
    }

    /// Deactivates pursuer `i` of environment `e`: it stops moving and is no longer anyone's
    /// neighbour until the environment is reset.
    pub fn deactivate(&mut self, e: usize, i: usize) -> Result<()> {
        self.check_env(e)?;
        if i >= self.num_pursuers() {
            return Err(EncircleError::invalid(
                "pursuer",
                i,
                &format!("must be < n_pursuers = {}", self.num_pursuers()),
            ));
        }
        self.worlds[e].deactivate(i);
        Ok(())
    }

    /// Advances every environment by `substeps` physics steps, holding `actions` (E x n
    /// entries in [-1, 1], environment-major) throughout. Analytic pursuers ignore their
    /// action; `None` is allowed when every pursuer is analytic.
    pub fn step(&mut self, actions: Option<&[f64]>, substeps: usize) -> Result<()> {
        let n = self.num_pursuers();
        let envs = self.worlds.len();
        match actions {
            Some(actions) => {
                require_len(
                    "actions",
                    actions.len(),
                    envs * n,
                    &format!("({envs}, {n})"),
                )?;
                check_actions(actions, &self.settings.control, None)?;
            }
            None => {
                if let Some(i) = self.settings.control.iter().position(|c| c.uses_action()) {
                    return Err(EncircleError::invalid(
                        "actions",
                        "None",
                        &format!("pursuer {i} is not analytic and needs an action"),
                    ));
                }
            }
        }
        let parallel = self.parallel(substeps);
        let (worlds, stepper, pool) = self.split_mut();
        let zeros = &stepper.zeros;
        let work = |(e, world): (usize, &mut World)| {
            let a = actions.map_or(&zeros[..], |all| &all[e * n..(e + 1) * n]);
            world.advance(&stepper, a, substeps);
        };
        for_each_world(worlds, pool.filter(|_| parallel), work);
        Ok(())
    }

    /// Whether a call that takes `substeps` physics steps in every environment is worth
    /// spreading over threads (see [`run_in_parallel`]).
    pub fn parallel(&self, substeps: usize) -> bool {
        run_in_parallel(
            self.worlds.len(),
            self.num_pursuers(),
            substeps,
            self.threads,
        )
    }

    /// The worlds for writing, with what stepping them needs, and the thread pool to use:
    /// how the RL layer runs its own pass over the environments.
    pub(crate) fn split_mut(&mut self) -> (&mut [World], Stepper<'_>, Option<Pool<'_>>) {
        let stepper = Stepper {
            law: &*self.law,
            set: &self.settings,
            cell: self.cell,
            zeros: &self.zeros,
        };
        let pool = match (self.threads, &self.pool) {
            (1, _) => None,
            (_, Some(pool)) => Some(Pool::Own(pool)),
            (_, None) => Some(Pool::Global),
        };
        (&mut self.worlds, stepper, pool)
    }

    /// The smallest pairwise distance in environment `e` now [m]; see [`World::min_pair_distance`].
    pub fn min_pair_distance(&mut self, e: usize, cell: f64) -> f64 {
        self.worlds[e].min_pair_distance(cell)
    }

    /// Evaluates the law at every environment's current state without moving anything, so
    /// that [`World::law_accel`], [`World::sliding`] and [`World::nearest`] describe the state
    /// the next step starts from (after [`BatchSim::step`] they describe the last step's start).
    pub fn evaluate(&mut self) {
        let parallel = self.parallel(1);
        let (worlds, stepper, pool) = self.split_mut();
        for_each_world(worlds, pool.filter(|_| parallel), |(_, world)| {
            world.evaluate(&stepper)
        });
    }

    /// The episode summary of environment `e` so far.
    /// Joiners that have not entered yet are left out.
    pub fn summary(&self, e: usize) -> EpisodeSummary {
        let w = &self.worlds[e];
        let mut summary = summarize(
            &w.metrics[..w.schedule.entered()],
            w.time,
            self.settings.collision_radius,
            self.settings.enclose_tolerance,
        );
        summary.reenclose_times = w.schedule.reenclose_times().to_vec();
        summary
    }
}

/// What stepping a world needs: the law, the settings and the search cell.
pub(crate) struct Stepper<'a> {
    pub(crate) law: &'a dyn GuidanceLaw,
    pub(crate) set: &'a Settings,
    /// Width of the neighbour-search cells [m] ([`Settings::search_cell`]).
    pub(crate) cell: f64,
    /// The actions of pursuers that take none.
    pub(crate) zeros: &'a [f64],
}

/// The thread pool a parallel pass runs on.
#[derive(Clone, Copy)]
pub(crate) enum Pool<'a> {
    /// The batch's own pool (`threads` > 1).
    Own(&'a rayon::ThreadPool),
    /// rayon's global pool (`threads` = 0).
    Global,
}

impl Pool<'_> {
    /// Runs `f` inside the pool.
    pub(crate) fn install<R: Send>(self, f: impl FnOnce() -> R + Send) -> R {
        match self {
            Self::Own(pool) => pool.install(f),
            Self::Global => f(),
        }
    }
}

/// Fewest agent-steps of one call that are spread over threads. Below it, handing the work
/// to rayon's workers and waking them costs more than it saves, and on a machine with as many
/// threads as cores the spinning workers slow the caller's sequential work down: measured in
/// `BENCHMARKS.md` (the threads section).
pub const PARALLEL_MIN_AGENT_STEPS: usize = 50_000;

/// Whether a call of `envs` environments of `n` pursuers and `substeps` physics steps each
/// runs on several threads: only with more than one environment, `threads` != 1, and at least
/// [`PARALLEL_MIN_AGENT_STEPS`] agent-steps of work. The result is the same either way.
pub fn run_in_parallel(envs: usize, n: usize, substeps: usize, threads: usize) -> bool {
    envs > 1
        && threads != 1
        && envs.saturating_mul(n).saturating_mul(substeps) >= PARALLEL_MIN_AGENT_STEPS
}

/// Runs `work` on every (index, world): on `pool` when given, else in this thread. Worlds are
/// independent, so the result is the same either way.
fn for_each_world<F>(worlds: &mut [World], pool: Option<Pool<'_>>, work: F)
where
    F: Fn((usize, &mut World)) + Send + Sync,
{
    match pool {
        Some(pool) => pool.install(|| worlds.par_iter_mut().enumerate().for_each(work)),
        None => worlds.iter_mut().enumerate().for_each(work),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::LawKind;

    /// The perceived-geometry path with nothing perturbed (a perception forced onto worlds
    /// whose sensing is exact) gives the exact path's bits, for both kinds of law: the
    /// per-observer picture, Algorithm 1 on it and the swarm law's view are the same
    /// arithmetic on the same numbers.
    #[test]
    fn the_perceived_path_without_perturbations_is_the_exact_path() {
        // 12 pursuers from seed 2 come within each other's sensing range.
        let scenario = Scenario::builtin("random-annulus")
            .unwrap()
            .with_num_pursuers(12)
            .unwrap();
        let n = scenario.num_pursuers();
        for law in [LawKind::SlidingMode, LawKind::CircularFormation] {
            let settings = crate::config::EnvConfig {
                law,
                ..crate::config::EnvConfig::analytic(n, scenario.params)
            }
            .resolve_settings()
            .unwrap();
            let mut exact = BatchSim::new(2, settings.clone(), 0).unwrap();
            let mut forced = BatchSim::new(2, settings, 0).unwrap();
            for w in &mut forced.worlds {
                w.perception = Some(Perception::new(
                    n,
                    &SensingConfig::default(),
                    sensing_rng(0, 0),
                ));
            }
            for sim in [&mut exact, &mut forced] {
                for e in 0..2 {
                    sim.seed_env(e, 2, e as u64).unwrap();
                    sim.reset_env_from(e, &scenario).unwrap();
                }
                sim.step(None, 3000).unwrap();
            }
            let mut repulsions = 0;
            for (a, b) in exact.worlds().iter().zip(forced.worlds()) {
                assert_eq!((a.x(), a.y(), a.heading()), (b.x(), b.y(), b.heading()));
                assert_eq!((a.accel(), a.nearest()), (b.accel(), b.nearest()));
                repulsions += a.metrics().iter().map(|m| m.repulsion_steps).sum::<u64>();
            }
            // The test covers Algorithm 1's choices, not only the attraction.
            assert!(law == LawKind::CircularFormation || repulsions > 0);
        }
    }

    #[test]
    fn threads_are_used_only_when_the_call_is_worth_it() {
        // 1024 x 6 at one physics step per call: sequential.
        assert!(!run_in_parallel(1024, 6, 1, 0));
        // The same at 25 physics steps per call: parallel, unless one thread is asked for.
        assert!(run_in_parallel(1024, 6, 25, 0));
        assert!(run_in_parallel(1024, 6, 25, 2));
        assert!(!run_in_parallel(1024, 6, 25, 1));
        // One environment is never split, however large.
        assert!(!run_in_parallel(1, 100_000, 25, 0));
        assert!(!run_in_parallel(usize::MAX, usize::MAX, usize::MAX, 1));
        assert!(run_in_parallel(usize::MAX, usize::MAX, usize::MAX, 0));
    }
}
