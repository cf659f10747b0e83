//! What each pursuer perceives: Gaussian noise on the sensed range and bearing, dropout of
//! measurements, and a sensing delay (issue 15; the paper assumes exact, instantaneous sensing).
//!
//! With every setting 0 ([`SensingConfig::is_exact`]) nothing here runs: the engine senses the
//! true state as it always did, and trajectories are bit-identical to a build without this
//! module. Otherwise each world keeps a [`Perception`], and every physics step each active
//! observer P_i measures, independently:
//!
//! - **the target and every other active pursuer P_j**, by range and bearing from where P_i was
//!   when the measurement was taken. The range is the true distance plus N(0,
//!   `range_std`^2) [m], floored at 0 (a range cannot be negative); the bearing is the true
//!   direction of the line of sight (counter-clockwise from +x, so relative to P_i's own
//!   heading up to that exactly known heading) plus N(0, `bearing_std`^2) [rad]. The perceived
//!   position is the observer's position plus the measured range along the measured bearing.
//!   With both standard deviations 0 it is the true position, without a polar round trip.
//! - **dropout**: each of these measurements is lost with probability `dropout`. A lost
//!   pursuer is not seen this step (it is neither a candidate of Algorithm 1, nor in the
//!   observation's neighbour block, nor in the swarm a swarm law sums over); a lost target
//!   measurement keeps the target where P_i last perceived it (at the reset: its true start).
//! - **delay** d [physics steps]: the measurements are those taken d physics steps ago, of the
//!   state then, from the observer's position then; the observer's own position and heading
//!   are current (its own navigation is exact). The states of the last d + 1 steps are kept in
//!   a ring buffer sized once; for the first d steps of an episode the oldest state there is
//!   the initial one, as if the swarm had held it before t = 0.
//!
//! A neighbour's heading is sensed without noise (as it was d steps ago); the target's
//! velocity is the true one of d steps ago. What P_i perceives of P_j is expressed relative to
//! the target as P_i perceives it ([`Perception::view`]), so the law (Algorithm 1 and the
//! guidance command) runs unchanged on each observer's own picture. The RL observation reads
//! the same picture. The reward, the metrics, the safety filter and the collision test use the
//! true state.
//!
//! Random draws come from the world's sensing stream ([`sensing_rng`]), separate from the one
//! that draws initial conditions, so turning noise on does not change where an episode starts;
//! for a seed the draws, in a fixed order (observers by index, the target first, then the
//! others by index; dropout before noise, range before bearing), are the same whatever the
//! thread count or batch size. Algorithm 1 on perceived positions scans every pursuer (O(n^2)
//! per step; the neighbour grid is built on true positions and a perceived neighbour may lie
//! outside its cells), and the per-observer picture takes O(n^2) memory per world, counted by
//! [`crate::limits`].

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::error::{EncircleError, Result};
use crate::geometry::kinematics::TargetState;
use crate::geometry::neighbours::{colliding, precedes};
use crate::geometry::{distance_squared, Relative};

/// The sensing perturbations of an environment; all 0 (the default) is exact sensing. As the
/// `[sensing]` table of a scenario file its keys are `range_std`, `bearing_std`, `dropout` and
/// `delay`, each optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingConfig {
    /// Standard deviation of the noise on every sensed range [m] (>= 0).
    pub range_std: f64,
    /// Standard deviation of the noise on every sensed bearing [rad] (>= 0).
    pub bearing_std: f64,
    /// Probability that one measurement (a neighbour, the target) is lost in a physics step,
    /// in [0, 1].
    pub dropout: f64,
    /// Age of the measurements [physics steps].
    pub delay: usize,
}

/// Largest `sensing_delay` accepted [physics steps]: ten minutes at the built-ins' dt of 0.01 s.
pub const MAX_DELAY: usize = 60_000;

impl SensingConfig {
    /// Whether sensing is exact (every setting 0), so that no [`Perception`] is needed.
    pub fn is_exact(&self) -> bool {
        self.first_set().is_none()
    }

    /// The `EnvConfig` keyword and value of the first setting that is not 0 (`None` when
    /// sensing is exact), to name in errors.
    pub fn first_set(&self) -> Option<(&'static str, f64)> {
        [
            ("sensing_range_std", self.range_std),
            ("sensing_bearing_std", self.bearing_std),
            ("sensing_dropout", self.dropout),
            ("sensing_delay", self.delay as f64),
        ]
        .into_iter()
        .find(|&(_, value)| value != 0.0)
    }

    /// Checks every setting; errors name the `EnvConfig` keyword.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("sensing_range_std", self.range_std),
            ("sensing_bearing_std", self.bearing_std),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(EncircleError::invalid(
                    name,
                    value,
                    "must be finite and >= 0",
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.dropout) {
            return Err(EncircleError::invalid(
                "sensing_dropout",
                self.dropout,
                "must be a probability in [0, 1]",
            ));
        }
        if self.delay > MAX_DELAY {
            return Err(EncircleError::invalid(
                "sensing_delay",
                self.delay,
                &format!("must be at most {MAX_DELAY} physics steps"),
            ));
        }
        Ok(())
    }

    /// Bytes one world's [`Perception`] holds for `n` pursuers (`None` on overflow).
    pub fn bytes_per_world(&self, n: usize) -> Option<u128> {
        let (n, slots) = (n as u128, self.delay as u128 + 1);
        // Per pair: a Relative (24), the perceived position (16), the seen flag (1); per
        // pursuer and slot: x, y, heading (24); per slot: the target (32); per pursuer: the
        // perceived target (32) and the sensed heading (8).
        let pairs = n.checked_mul(n)?.checked_mul(41)?;
        let history = slots.checked_mul(n.checked_mul(24)?.checked_add(32)?)?;
        pairs.checked_add(history)?.checked_add(n * 40)
    }
}

/// The sensing stream of environment `env_index` under `seed`: ChaCha8 keyed by the seed and
/// a domain tag (so it shares no key with [`crate::scenario::env_rng`], which draws initial
/// conditions), one stream per environment.
pub fn sensing_rng(seed: u64, env_index: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(b"sensing\0");
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(env_index);
    rng
}

/// One world's perception: the past states the delay reads, what each observer last perceived
/// of the target, and each observer's picture of the swarm at the last sensing. Sized once for
/// n pursuers and `delay`; serialised whole in env snapshots (it determines the future).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Perception {
    /// The settings, from the environment's configuration (not stored: a restored world
    /// gets them from its batch, [`Perception::check`]).
    #[serde(skip)]
    config: SensingConfig,
    n: usize,
    /// Ring buffer of the last `delay + 1` states, slot-major: x [m], y [m], heading [rad].
    past_x: Vec<f64>,
    past_y: Vec<f64>,
    past_heading: Vec<f64>,
    past_target: Vec<TargetState>,
    /// The slot holding the current state.
    newest: usize,
    /// Where each observer last perceived the target.
    target: Vec<TargetState>,
    /// The sensed heading of each pursuer [rad] (that of `delay` steps ago).
    heading: Vec<f64>,
    /// Row i, entry j: P_j's perceived position [m], whether P_i sees it, and its geometry
    /// relative to P_i's perceived target (entry i: P_i's own, from its true current state).
    seen_x: Vec<f64>,
    seen_y: Vec<f64>,
    seen: Vec<bool>,
    view: Vec<Relative>,
    rng: ChaCha8Rng,
}

impl Perception {
    /// A perception for `n` pursuers and `config.delay`, drawing from `rng`.
    pub fn new(n: usize, config: &SensingConfig, rng: ChaCha8Rng) -> Self {
        let slots = config.delay + 1;
        Self {
            config: *config,
            n,
            past_x: vec![0.0; slots * n],
            past_y: vec![0.0; slots * n],
            past_heading: vec![0.0; slots * n],
            past_target: vec![TargetState::default(); slots],
            newest: 0,
            target: vec![TargetState::default(); n],
            heading: vec![0.0; n],
            seen_x: vec![0.0; n * n],
            seen_y: vec![0.0; n * n],
            seen: vec![false; n * n],
            view: vec![Relative::default(); n * n],
            rng,
        }
    }

    /// Checks a deserialised perception against `n` pursuers and `config` (a corrupt snapshot
    /// is an error, never a panic later) and gives it `config`.
    pub fn check(&mut self, n: usize, config: &SensingConfig) -> Result<()> {
        let slots = config.delay + 1;
        let ok = self.n == n
            && self.past_x.len() == slots * n
            && self.past_y.len() == slots * n
            && self.past_heading.len() == slots * n
            && self.past_target.len() == slots
            && self.newest < slots
            && self.target.len() == n
            && self.heading.len() == n
            && [
                self.seen_x.len(),
                self.seen_y.len(),
                self.seen.len(),
                self.view.len(),
            ]
            .iter()
            .all(|&len| len == n * n);
        if ok {
            self.config = *config;
            Ok(())
        } else {
            Err(EncircleError::snapshot(format!(
                "corrupt: a world's sensing state does not fit {n} pursuers and a delay of {} steps",
                config.delay
            )))
        }
    }

    /// Replaces the random stream (on re-seeding the environment).
    pub fn seed(&mut self, rng: ChaCha8Rng) {
        self.rng = rng;
    }

    /// Starts an episode at the given state: every slot of the history holds it, and every
    /// observer perceives the target at its true position.
    pub fn reset(&mut self, x: &[f64], y: &[f64], heading: &[f64], target: TargetState) {
        for slot in 0..self.past_target.len() {
            self.write_slot(slot, x, y, heading, target);
        }
        self.newest = 0;
        self.target.fill(target);
        self.seen.fill(false);
    }

    /// Records the state after a physics step as the newest of the history.
    pub fn record(&mut self, x: &[f64], y: &[f64], heading: &[f64], target: TargetState) {
        self.newest = (self.newest + 1) % self.past_target.len();
        self.write_slot(self.newest, x, y, heading, target);
    }

    fn write_slot(&mut self, slot: usize, x: &[f64], y: &[f64], heading: &[f64], t: TargetState) {
        let rows = slot * self.n..(slot + 1) * self.n;
        self.past_x[rows.clone()].copy_from_slice(x);
        self.past_y[rows.clone()].copy_from_slice(y);
        self.past_heading[rows].copy_from_slice(heading);
        self.past_target[slot] = t;
    }

    /// A measurement from `(ox, oy)` of the point `(tx, ty)` [m]: the perceived point.
    fn measure(&mut self, o: (f64, f64), t: (f64, f64)) -> (f64, f64) {
        let config = self.config;
        if config.range_std == 0.0 && config.bearing_std == 0.0 {
            return t;
        }
        let (dx, dy) = (t.0 - o.0, t.1 - o.1);
        let mut range = dx.hypot(dy);
        let mut bearing = dy.atan2(dx);
        if config.range_std > 0.0 {
            range += config.range_std * self.rng.sample::<f64, _>(StandardNormal);
        }
        if config.bearing_std > 0.0 {
            bearing += config.bearing_std * self.rng.sample::<f64, _>(StandardNormal);
        }
        let range = range.max(0.0);
        let (sin_b, cos_b) = bearing.sin_cos();
        (o.0 + range * cos_b, o.1 + range * sin_b)
    }

    /// Whether a measurement is lost this step.
    fn lost(&mut self) -> bool {
        self.config.dropout > 0.0 && self.rng.random::<f64>() < self.config.dropout
    }

    /// One sensing at the current state (`x`, `y`, `heading`, `active`): every active observer
    /// measures the target and the others (see the module docs), and its nearest colliding
    /// pursuer within `sensing_range` [m] is found by Algorithm 1 on its picture, into
    /// `nearest` (`None` for inactive pursuers). Allocation-free.
    pub fn sense(
        &mut self,
        x: &[f64],
        y: &[f64],
        heading: &[f64],
        active: &[bool],
        sensing_range: f64,
        nearest: &mut [Option<u32>],
    ) {
        let n = self.n;
        let slots = self.past_target.len();
        let old = (self.newest + 1) % slots;
        let rows = old * n..(old + 1) * n;
        self.heading.copy_from_slice(&self.past_heading[rows]);
        let past = self.past_target[old];
        let range_sq = sensing_range * sensing_range;
        for i in 0..n {
            let row = i * n..(i + 1) * n;
            self.seen[row].fill(false);
            nearest[i] = None;
            if !active[i] {
                continue;
            }
            let from = (self.past_x[old * n + i], self.past_y[old * n + i]);
            if !self.lost() {
                let (tx, ty) = self.measure(from, (past.x, past.y));
                self.target[i] = TargetState {
                    x: tx,
                    y: ty,
                    ..past
                };
            }
            let target = self.target[i];
            let own = Relative::from_parts(x[i], y[i], heading[i], &target);
            let ii = i * n + i;
            (self.seen_x[ii], self.seen_y[ii], self.seen[ii]) = (x[i], y[i], true);
            self.view[ii] = own;
            let mut best: Option<(f64, f64, usize)> = None;
            for j in (0..n).filter(|&j| j != i && active[j]) {
                if self.lost() {
                    continue;
                }
                let at = (self.past_x[old * n + j], self.past_y[old * n + j]);
                let (px, py) = self.measure(from, at);
                let rel = Relative::from_parts(px, py, self.heading[j], &target);
                let ij = i * n + j;
                (self.seen_x[ij], self.seen_y[ij], self.seen[ij]) = (px, py, true);
                self.view[ij] = rel;
                let dist_sq = || distance_squared(x[i], y[i], px, py);
                if let Some((d, psi)) = colliding(&own, &rel, dist_sq, range_sq) {
                    let cand = (d, psi, j);
                    if best.is_none_or(|b| precedes(cand, b)) {
                        best = Some(cand);
                    }
                }
            }
            nearest[i] = best.map(|(_, _, j)| j as u32);
        }
    }

    /// Observer i's picture at the last sensing: the geometry of every pursuer relative to the
    /// target as P_i perceives it (entry i is P_i's own), and which ones P_i sees.
    pub fn view(&self, i: usize) -> (&[Relative], &[bool]) {
        let row = i * self.n..(i + 1) * self.n;
        (&self.view[row.clone()], &self.seen[row])
    }

    /// Where P_i perceives P_j [m] and P_j's sensed heading [rad], or `None` when P_i does not
    /// see it (lost, inactive, or j = i).
    pub fn perceived(&self, i: usize, j: usize) -> Option<(f64, f64, f64)> {
        let ij = i * self.n + j;
        (i != j && self.seen[ij]).then(|| (self.seen_x[ij], self.seen_y[ij], self.heading[j]))
    }

    /// Where P_i perceives the target.
    pub fn target(&self, i: usize) -> TargetState {
        self.target[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(range_std: f64, bearing_std: f64, dropout: f64, delay: usize) -> SensingConfig {
        SensingConfig {
            range_std,
            bearing_std,
            dropout,
            delay,
        }
    }

    /// Two pursuers: P0 at the origin heading +x, P1 at (30, 40) (50 m away, bearing
    /// atan2(4, 3)); the target at (100, 0).
    fn two() -> ([f64; 2], [f64; 2], [f64; 2], TargetState) {
        (
            [0.0, 30.0],
            [0.0, 40.0],
            [0.0, 1.0],
            TargetState::at(100.0, 0.0),
        )
    }

    fn sensed(cfg: &SensingConfig, seed: u64) -> Perception {
        let (x, y, h, t) = two();
        let mut p = Perception::new(2, cfg, sensing_rng(seed, 0));
        p.reset(&x, &y, &h, t);
        p
    }

    #[test]
    fn noise_has_the_stated_moments() {
        // 40000 measurements of P1 by P0 (range 50 m, bearing atan2(4, 3)) and of the target
        // (range 100 m, bearing 0): the sample mean of the error is within 4 standard errors
        // of 0 and the sample std within 3% of the setting. Fixed seed: the test cannot flake.
        let cfg = config(2.0, 0.05, 0.0, 0);
        let (x, y, h, _) = two();
        let mut p = sensed(&cfg, 7);
        let (active, mut nearest) = ([true, true], [None, None]);
        let draws = 40_000;
        let (mut sr, mut sr2, mut sb, mut sb2) = (0.0, 0.0, 0.0, 0.0);
        let (mut tr, mut tb) = (0.0, 0.0);
        for _ in 0..draws {
            p.sense(&x, &y, &h, &active, 50.0, &mut nearest);
            let (px, py, _) = p.perceived(0, 1).unwrap();
            let er = px.hypot(py) - 50.0;
            let eb = py.atan2(px) - 4f64.atan2(3.0);
            (sr, sr2, sb, sb2) = (sr + er, sr2 + er * er, sb + eb, sb2 + eb * eb);
            let t = p.target(0);
            (tr, tb) = (tr + t.x.hypot(t.y) - 100.0, tb + t.y.atan2(t.x));
        }
        let m = f64::from(draws);
        let (mean_r, mean_b) = (sr / m, sb / m);
        let (std_r, std_b) = (
            (sr2 / m - mean_r * mean_r).sqrt(),
            (sb2 / m - mean_b * mean_b).sqrt(),
        );
        let se = 4.0 / m.sqrt();
        assert!(mean_r.abs() < 2.0 * se, "range mean {mean_r}");
        assert!(mean_b.abs() < 0.05 * se, "bearing mean {mean_b}");
        assert!((std_r / 2.0 - 1.0).abs() < 0.03, "range std {std_r}");
        assert!((std_b / 0.05 - 1.0).abs() < 0.03, "bearing std {std_b}");
        assert!((tr / m).abs() < 2.0 * se && (tb / m).abs() < 0.05 * se);
    }

    #[test]
    fn zero_noise_perceives_the_true_positions() {
        let cfg = config(0.0, 0.0, 0.0, 1);
        let (x, y, h, t) = two();
        let mut p = sensed(&cfg, 0);
        let mut nearest = [None, None];
        p.sense(&x, &y, &h, &[true, true], 50.0, &mut nearest);
        assert_eq!(p.perceived(0, 1), Some((30.0, 40.0, 1.0)));
        assert_eq!(p.perceived(0, 0), None);
        assert_eq!(p.target(1), t);
        assert_eq!(p.view(0).0[0], Relative::from_parts(0.0, 0.0, 0.0, &t));
        assert_eq!(p.view(0).0[1], Relative::from_parts(30.0, 40.0, 1.0, &t));
    }

    #[test]
    fn dropout_loses_measurements_at_the_stated_rate() {
        // 20000 steps x 2 observers x 2 measurements at p = 0.3: the lost fraction is within
        // 4 standard errors (sqrt(p (1 - p) / N) = 0.0016) of 0.3.
        let cfg = config(0.0, 0.0, 0.3, 0);
        let (x, y, h, t) = two();
        let mut p = sensed(&cfg, 3);
        let mut nearest = [None, None];
        let (mut lost, mut target_lost, steps) = (0u32, 0u32, 20_000u32);
        for step in 0..steps {
            // A target that moves each step shows which measurements were lost: a kept one
            // reads its current position.
            let moved = TargetState::at(100.0 + f64::from(step), 0.0);
            p.record(&x, &y, &h, moved);
            p.sense(&x, &y, &h, &[true, true], 50.0, &mut nearest);
            lost += u32::from(p.perceived(0, 1).is_none()) + u32::from(p.perceived(1, 0).is_none());
            target_lost += (0..2).map(|i| u32::from(p.target(i) != moved)).sum::<u32>();
        }
        let _ = t;
        let rate = f64::from(lost) / f64::from(2 * steps);
        let target_rate = f64::from(target_lost) / f64::from(2 * steps);
        assert!((rate - 0.3).abs() < 0.0065, "neighbour dropout {rate}");
        assert!(
            (target_rate - 0.3).abs() < 0.0065,
            "target dropout {target_rate}"
        );
        // A lost target keeps its last perceived position: never a position it did not have.
        assert!((0..2).all(|i| p.target(i).x >= 100.0 && p.target(i).y == 0.0));
    }

    #[test]
    fn delay_reads_exactly_the_state_d_steps_back() {
        let cfg = config(0.0, 0.0, 0.0, 3);
        let (mut x, y, h, t) = two();
        let mut p = sensed(&cfg, 0);
        let mut nearest = [None, None];
        // P1 moves 1 m in x per step; the target 2 m. After step k, P0 perceives P1 at
        // 30 + (k - 3) for k >= 3 and at its start before.
        for k in 1..=10u32 {
            x[1] = 30.0 + f64::from(k);
            let moved = TargetState::at(t.x + 2.0 * f64::from(k), 0.0);
            p.record(&x, &y, &h, moved);
            p.sense(&x, &y, &h, &[true, true], 50.0, &mut nearest);
            let back = f64::from(k.saturating_sub(3));
            assert_eq!(p.perceived(0, 1).unwrap().0, 30.0 + back, "step {k}");
            assert_eq!(p.target(0).x, t.x + 2.0 * back);
            // The observer's own position is current, the target the delayed one.
            let delayed = t.x + 2.0 * back;
            assert_eq!(p.view(1).0[1].range, (delayed - x[1]).hypot(40.0));
        }
    }

    #[test]
    fn algorithm_1_runs_on_the_perceived_picture() {
        // P0 at 110 m from the target, P1 at 100 m and 0.1 rad further counter-clockwise:
        // P1 is P0's nearest colliding pursuer (see neighbours.rs). Perceived exactly, P0
        // finds it; with everything lost, nobody.
        let t = TargetState::at(0.0, 0.0);
        let (x, y) = ([110.0, 100.0 * 0.1f64.cos()], [0.0, 100.0 * 0.1f64.sin()]);
        let h = [0.0, 0.0];
        for (dropout, expected) in [(0.0, Some(1)), (1.0, None)] {
            let cfg = config(0.0, 0.0, dropout, 0);
            let mut p = Perception::new(2, &cfg, sensing_rng(0, 0));
            p.reset(&x, &y, &h, t);
            let mut nearest = [None, None];
            p.sense(&x, &y, &h, &[true, true], 50.0, &mut nearest);
            assert_eq!(nearest, [expected, None]);
        }
    }

    #[test]
    fn streams_differ_from_the_initial_condition_stream() {
        let a: u64 = sensing_rng(5, 2).random();
        let b: u64 = crate::scenario::env_rng(5, 2).random();
        assert_ne!(a, b);
        assert_eq!(a, sensing_rng(5, 2).random::<u64>());
    }

    #[test]
    fn bad_settings_name_the_keyword() {
        for (cfg, name) in [
            (config(-1.0, 0.0, 0.0, 0), "sensing_range_std"),
            (config(f64::NAN, 0.0, 0.0, 0), "sensing_range_std"),
            (config(0.0, f64::INFINITY, 0.0, 0), "sensing_bearing_std"),
            (config(0.0, 0.0, 1.5, 0), "sensing_dropout"),
            (config(0.0, 0.0, 0.0, MAX_DELAY + 1), "sensing_delay"),
        ] {
            let err = cfg.validate().unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
        assert!(config(0.0, 0.0, 1.0, MAX_DELAY).validate().is_ok());
    }
}
