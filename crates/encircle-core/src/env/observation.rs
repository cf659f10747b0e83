//! What each pursuer observes after a decision, written straight into the output buffer: the
//! fixed head (its range error, bearing, nearest colliding pursuer, the law's command), the
//! target's velocity when asked, and its k nearest neighbours and obstacles (see the
//! environment page for the layout). Everything but the reward's truth is what the pursuer
//! senses ([`crate::perturbations::sensing`]).

use crate::env::config::MAX_NEIGHBOURS;
use crate::env::episode::Observation;
use crate::geometry::{angular_spacing, distance_squared, radial_separation};
use crate::laws::guidance::GuidanceParams;
use crate::world::World;

/// Largest |e_i / r_d| an observation reports: a pursuer farther out sees this value, so that
/// an observation is always finite in float32.
pub const OBS_RANGE_LIMIT: f64 = 1e6;

/// Length of one pursuer's observation for `k` neighbours, without the target's velocity.
pub const fn obs_dim(k: usize) -> usize {
    8 + 5 * k
}

/// Entries that `observe_target_velocity` appends to an observation.
pub const TARGET_VELOCITY_ENTRIES: usize = 2;

/// Writes every pursuer's observation (zeros for inactive ones) from what it sensed at the
/// world's last evaluation (the true state unless sensing is perturbed, [`crate::perturbations::sensing`]).
pub(super) fn write_observations(
    world: &World,
    p: &GuidanceParams,
    what: Observation,
    out: &mut [f32],
) {
    let k = what.neighbours;
    let extra = if what.target_velocity {
        TARGET_VELOCITY_ENTRIES
    } else {
        0
    };
    let d = obs_dim(k) + extra;
    let n = world.x().len();
    let target = world.target();
    let (x, y, heading) = (world.x(), world.y(), world.heading());
    let obstacles = world.sensed_obstacles();
    for (i, o) in out.chunks_exact_mut(d).enumerate().take(n) {
        o.fill(0.0);
        if !world.active()[i] {
            continue;
        }
        let own = &world.sensed_own(i);
        let (sin_s, cos_s) = own.bearing.sin_cos();
        o[0] =
            (own.range_error(p.radius) / p.radius).clamp(-OBS_RANGE_LIMIT, OBS_RANGE_LIMIT) as f32;
        o[1] = cos_s as f32;
        o[2] = sin_s as f32;
        if let Some(j) = world.nearest()[i] {
            let c = world.sensed(i, j as usize);
            o[3] = 1.0;
            o[4] = (radial_separation(own, &c.rel) / p.sensing_range) as f32;
            o[5] = (angular_spacing(own, &c.rel) / std::f64::consts::PI) as f32;
            o[6] = (distance_squared(x[i], y[i], c.x, c.y).sqrt() / p.sensing_range) as f32;
        }
        o[7] = (world.law_accel()[i] / p.accel_max) as f32;
        let (sin_h, cos_h) = heading[i].sin_cos();
        if what.target_velocity {
            let (ux, uy) = (target.vx / p.speed, target.vy / p.speed);
            o[d - 2] = (ux * cos_h + uy * sin_h).clamp(-1.0, 1.0) as f32;
            o[d - 1] = (-ux * sin_h + uy * cos_h).clamp(-1.0, 1.0) as f32;
        }
        if k == 0 {
            continue;
        }
        // The k nearest within r_s, kept sorted in a small stack array: no allocation.
        let mut best = [(f64::INFINITY, usize::MAX); MAX_NEIGHBOURS];
        let kk = k.min(best.len());
        let range_sq = p.sensing_range * p.sensing_range;
        let mut insert = |dist_sq: f64, j: usize| {
            if dist_sq <= range_sq && (dist_sq, j) < best[kk - 1] {
                let mut slot = kk - 1;
                while slot > 0 && (dist_sq, j) < best[slot - 1] {
                    best[slot] = best[slot - 1];
                    slot -= 1;
                }
                best[slot] = (dist_sq, j);
            }
        };
        world.for_each_sensed(i, |j| {
            let s = world.sensed(i, j);
            insert(distance_squared(x[i], y[i], s.x, s.y), j)
        });
        // Obstacles after the pursuers (index n + k), by the distance to their edge.
        for (k, disc) in obstacles.iter().enumerate() {
            let edge = disc.clearance(x[i], y[i]).max(0.0);
            insert(edge * edge, n + k);
        }
        for (m, &(edge_sq, j)) in best[..kk]
            .iter()
            .enumerate()
            .filter(|(_, b)| b.1 != usize::MAX)
        {
            let ((dx, dy), other_heading) = if j < n {
                let s = world.sensed(i, j);
                ((s.x - x[i], s.y - y[i]), s.heading)
            } else {
                // The disc's nearest point, in the direction of its centre.
                let disc = &obstacles[j - n];
                let (cx, cy) = (disc.x - x[i], disc.y - y[i]);
                let centre = cx.hypot(cy);
                let scale = if centre > 0.0 {
                    edge_sq.sqrt() / centre
                } else {
                    0.0
                };
                ((cx * scale, cy * scale), disc.vy.atan2(disc.vx))
            };
            let (sin_d, cos_d) = (other_heading - heading[i]).sin_cos();
            let base = 8 + 5 * m;
            o[base] = 1.0;
            o[base + 1] = ((dx * cos_h + dy * sin_h) / p.sensing_range) as f32;
            o[base + 2] = ((-dx * sin_h + dy * cos_h) / p.sensing_range) as f32;
            o[base + 3] = cos_d as f32;
            o[base + 4] = sin_d as f32;
        }
    }
}
