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
//!    ([`crate::perturbations::target_motion`]);
//! 5. the metrics take the step, including the closest approach of every nearby pair and of
//!    every pursuer to every obstacle ([`crate::perturbations::obstacles`]).
//!
//! With sensing perturbations ([`crate::perturbations::sensing`]) steps 2 and 3 run on what each pursuer
//! perceives; with an actuator lag ([`crate::perturbations::actuator`]) step 4 turns the pursuer by the lagged
//! acceleration. Both are skipped when off.
//!
//! The wing's files: [`settings`] (the resolved [`settings::Settings`] a step reads), this
//! file ([`World`]: state and accessors), `phases.rs` (the physics step as named phases) and
//! `batch.rs` ([`BatchSim`]: E worlds, the thread-pool rule).

mod batch;
mod phases;
pub mod settings;

pub(crate) use batch::Stepper;
pub use batch::{run_in_parallel, BatchSim, PARALLEL_MIN_AGENT_STEPS};

use rand_chacha::ChaCha8Rng;

use crate::error::{EncircleError, Result};
use crate::geometry::kinematics::{wrap_angle, PursuerState, TargetState};
use crate::geometry::neighbours::{Candidates, NeighbourSearch, Positions, SearchMethod};
use crate::geometry::Relative;
use crate::laws::guidance::{Command, GuidanceParams};
use crate::metrics::AgentMetrics;
use crate::perturbations::obstacles::{DiscState, Obstacle, MAX_OBSTACLES};
use crate::perturbations::schedule::{self, Schedule, ScheduleState};
use crate::perturbations::sensing::{sensing_rng, Perception, SensingConfig};
use crate::perturbations::target_motion::{self, MotionState, Pursuers, TargetMotion};
use crate::scenario::{env_rng, Scenario};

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
    /// The episode's obstacles, positions functions of `time` ([`crate::perturbations::obstacles`]).
    #[serde(with = "crate::perturbations::obstacles::snapshot_serde")]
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
    /// [`crate::laws::control`]).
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
            let settings = crate::env::config::EnvConfig {
                law,
                ..crate::env::config::EnvConfig::analytic(n, scenario.params)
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
