"""Statistics of recorded runs: the one home of the helpers that the reproduction study
(:mod:`encircle.paper.study`), the initial-condition search (:mod:`encircle.paper.initial_search`),
the command line and the evaluation share.

Everything here reads what the engine recorded, the arrays and metrics of an
:class:`encircle.Trajectory` (``los_angle``, ``bearing``, ``range_error``, ``sliding``,
``nearest``, ``metrics()``, ``agent_metrics()``), and summarises it; no dynamics are recomputed.
Only numpy is needed.

Conventions: pursuer index ``i`` is written ``P{i+1}``; clockwise about the target means
decreasing line-of-sight angle theta_iT; sigma_i = chi_i - theta_iT is the bearing, in (0, pi)
while P_i turns clockwise. Units are SI (m, s, m/s, m/s^2), angles in rad. Arrays indexed by
sample (``states``, ``range_error``, ``los_angle``, ``bearing``) have T+1 rows; arrays indexed
by step (``accel``, ``sliding``, ``nearest``) have T rows, row k holding the step that starts at
sample k.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from statistics import NormalDist
from typing import Any, Protocol

import numpy as np

from encircle.exceptions import ConfigError

__all__ = [
    "COLLISION_KINDS",
    "Z95",
    "AvoidanceEpisode",
    "CollisionAnatomy",
    "accel_total_variation",
    "avoidance_episodes",
    "classify_collision",
    "clockwise_order",
    "colliding_pair",
    "collision_anatomy",
    "format_order",
    "knife_edge_switches",
    "last_steps",
    "nearest_sets",
    "reach_time",
    "same_cycle",
    "steady_accel",
    "wilson_interval",
    "wrap_angle",
]

Z95 = NormalDist().inv_cdf(0.975)
"""Standard normal quantile of a two-sided 95 % interval, 1.959963984540054."""

COLLISION_KINDS = ("selected", "counter-rotating", "neither")
"""The kinds of first collision that :func:`classify_collision` tells apart."""


class Run(Protocol):
    """What the helpers read from a trajectory such as :class:`encircle.Trajectory`."""

    states: np.ndarray  # (T+1, n, 3): x [m], y [m], heading chi [rad]
    times: np.ndarray  # (T+1,) [s]
    accel: np.ndarray  # (T, n) applied lateral acceleration [m/s^2]
    sliding: np.ndarray  # (T, n) sliding variable S_i [m/s]
    nearest: np.ndarray  # (T, n) nearest colliding pursuer, -1 for none
    range_error: np.ndarray  # (T+1, n) e_i = r_iT - r_d [m]
    los_angle: np.ndarray  # (T+1, n) theta_iT [rad]
    bearing: np.ndarray  # (T+1, n) sigma_i [rad]
    dt: float  # [s]
    n: int
    steps: int

    def metrics(self) -> dict[str, Any]: ...

    def agent_metrics(self) -> list[dict[str, Any]]: ...


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion successes/trials (95 % by default).

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not empty at 0 or ``trials``
    successes. There the bound on the side of the estimate is exactly 0 (1): the formula's two
    terms cancel, so round-off is not reported. With no trials nothing is known: (0, 1).
    """
    if isinstance(trials, bool) or not isinstance(trials, Integral) or trials < 0:
        raise ConfigError(f"trials must be an int >= 0, got {trials!r}")
    if (
        isinstance(successes, bool)
        or not isinstance(successes, Integral)
        or not 0 <= successes <= trials
    ):
        raise ConfigError(f"successes must be an int in [0, trials = {trials}], got {successes!r}")
    if isinstance(z, bool) or not isinstance(z, Real) or not (math.isfinite(z) and z > 0):
        raise ConfigError(f"z must be a finite number > 0, got {z!r}")
    if trials == 0:
        return 0.0, 1.0
    n, p = int(trials), successes / trials
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == trials else min(1.0, centre + half)
    return lo, hi


def wrap_angle(angle: Any) -> Any:
    """Angle(s) [rad] wrapped to [-pi, pi); a float for a float, an array for an array."""
    return np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


def clockwise_order(traj: Any, k: int) -> list[int]:
    """Pursuer indices in clockwise order about the target at sample ``k`` (``traj.los_angle``).

    Clockwise means decreasing line-of-sight angle. The order is a cycle, so it is rotated to
    start at pursuer P2 (index 1) when there are at least two pursuers, which is how the paper
    writes its orderings (e.g. ``P2-P1-P3-P4-P5-P6``). Angles need not be wrapped. Compare two
    orders with :func:`same_cycle`. Pursuers not in the scene at sample ``k`` (``traj.active``,
    a schedule's joiners and leavers) are left out.
    """
    theta = np.mod(np.asarray(traj.los_angle, dtype=float)[k], 2.0 * np.pi)
    order = [int(i) for i in np.argsort(-theta, kind="stable")]
    active = getattr(traj, "active", None)
    if active is not None:
        order = [i for i in order if active[k][i]]
    if len(order) < 2 or 1 not in order:
        return order
    start = order.index(1)
    return order[start:] + order[:start]


def same_cycle(a: Sequence[int], b: Sequence[int]) -> bool:
    """Whether ``b`` is a rotation of ``a`` (same cyclic order, same direction)."""
    a, b = list(a), list(b)
    if len(a) != len(b):
        return False
    if not a:
        return True
    if a[0] not in b:
        return False
    start = b.index(a[0])
    return b[start:] + b[:start] == a


def format_order(order: Sequence[int]) -> str:
    """An order as the paper writes it, e.g. ``P2-P1-P3``."""
    return "-".join(f"P{i + 1}" for i in order)


def last_steps(traj: Run, seconds: float) -> slice:
    """The step indices of the last ``seconds`` [s] of a run, at least the last step."""
    k = max(1, round(seconds / traj.dt))
    return slice(max(0, traj.steps - k), traj.steps)


def steady_accel(traj: Run, seconds: float = 5.0) -> float:
    """Mean applied lateral acceleration over the last ``seconds`` [s], all pursuers [m/s^2]."""
    return float(np.asarray(traj.accel)[last_steps(traj, seconds)].mean())


def reach_time(traj: Run, band: float) -> float | None:
    """The time [s] from which every |S_i| stays below ``band`` [m/s] to the end of the run.

    0.0 when it holds from the start, None when it does not hold in the last step.
    """
    off = np.nonzero(np.abs(traj.sliding).max(axis=1) >= band)[0]
    if len(off) == 0:
        return 0.0
    if off[-1] == traj.steps - 1:
        return None
    return float(traj.times[off[-1] + 1])


def accel_total_variation(traj: Run) -> float:
    """Total variation of the applied acceleration per second, mean over pursuers [m/s^3].

    sum_k |a_{k+1} - a_k| / T with T the simulated time; a measure of chattering.
    """
    span = float(traj.times[-1] - traj.times[0])
    return float(np.abs(np.diff(traj.accel, axis=0)).sum(axis=0).mean() / span)


def nearest_sets(traj: Run) -> list[list[int]]:
    """For each pursuer, the sorted indices of every pursuer that was ever its C_i."""
    return [sorted({int(j) for j in np.unique(column) if j >= 0}) for column in traj.nearest.T]


def knife_edge_switches(traj: Run, gap: float = 1e-6) -> int:
    """Switch-ons of a nearest colliding pursuer with |e_i - e_j| < ``gap`` [m] at the switch.

    Algorithm 1 needs d_ij = e_i - e_j > 0. Two pursuers that have both converged onto the
    circle have d_ij of the order of the floating-point error, so its sign is an accident.
    """
    nearest = np.asarray(traj.nearest)
    on = nearest >= 0
    starts = on.copy()
    starts[1:] &= ~on[:-1]
    ks, owners = np.nonzero(starts)
    error = np.asarray(traj.range_error)
    gaps = error[ks, owners] - error[ks, nearest[ks, owners]]
    return int((np.abs(gaps) < gap).sum())


def colliding_pair(traj: Run) -> tuple[int, int, int] | None:
    """(sample k, i, j) of the first collision, None without one.

    The engine reports the step in which each pursuer first came closer than the collision
    radius (``agent_metrics()[i]["collision_time"]``, its start time); the pair is the two
    pursuers that collided in the first such step, the closest two at its start should several
    pairs collide in that step. k is the sample at the start of the step.
    """
    t = traj.metrics()["first_collision_time"]
    if t is None:
        return None
    who = [i for i, a in enumerate(traj.agent_metrics()) if a["collision_time"] == t]
    k = min(traj.steps, round(t / traj.dt))
    xy = np.asarray(traj.states)[k, :, :2]
    i, j = min(
        itertools.combinations(who, 2), key=lambda p: float(np.hypot(*(xy[p[0]] - xy[p[1]])))
    )
    return k, i, j


def classify_collision(traj: Run, lookback: float = 3.0) -> str | None:
    """How the first collision came about (one of ``COLLISION_KINDS``), None without one.

    ``selected``: one of the pair had the other as its nearest colliding pursuer within the
    ``lookback`` seconds [s] before (Algorithm 1 picked exactly this pair, so with avoidance on
    the repulsion was acting on it; without, the choice is computed but not used);
    ``counter-rotating``: otherwise, one of the pair had sin(sigma) < 0 at contact (turning
    counter-clockwise, outside the paper's standing assumption sigma in (0, pi));
    ``neither``: Algorithm 1 selected neither for the other and both turned clockwise.
    """
    pair = colliding_pair(traj)
    if pair is None:
        return None
    k, i, j = pair
    nearest = np.asarray(traj.nearest)
    window = nearest[max(0, k - round(lookback / traj.dt)) : max(k, 1)]
    if (window[:, i] == j).any() or (window[:, j] == i).any():
        return "selected"
    sigma = np.asarray(traj.bearing)[k]
    if np.sin(sigma[i]) < 0 or np.sin(sigma[j]) < 0:
        return "counter-rotating"
    return "neither"


@dataclass(frozen=True)
class AvoidanceEpisode:
    """A stretch of steps in which pursuer ``i`` kept pursuer ``j`` as its C_i.

    ``start`` and ``end`` [s]; ``gap`` = e_i - e_j [m] and ``sliding`` = S_i [m/s] at the
    start; ``pushed``: the largest e_i [m] from the start to some seconds after the end (how
    far out P_i was pushed).
    """

    i: int
    j: int
    start: float
    end: float
    gap: float
    sliding: float
    pushed: float


def avoidance_episodes(
    traj: Run, after: float = 5.0, limit: int | None = None
) -> list[AvoidanceEpisode]:
    """The avoidance episodes of a run in order of their start, at most ``limit`` of them.

    ``pushed`` looks ``after`` seconds [s] past the end of each episode.
    """
    nearest, error = np.asarray(traj.nearest), np.asarray(traj.range_error)
    sliding, times = np.asarray(traj.sliding), np.asarray(traj.times)
    reach = round(after / traj.dt)
    found = []
    for i in range(traj.n):
        column = nearest[:, i]
        changes = np.nonzero(np.diff(column))[0] + 1
        for start, end in itertools.pairwise([0, *changes.tolist(), len(column)]):
            j = int(column[start])
            if j < 0:
                continue
            found.append(
                AvoidanceEpisode(
                    i=i,
                    j=j,
                    start=float(times[start]),
                    end=float(times[end]),
                    gap=float(error[start, i] - error[start, j]),
                    sliding=float(sliding[start, i]),
                    pushed=float(error[start : end + reach, i].max()),
                )
            )
    found.sort(key=lambda e: e.start)
    return found[:limit]


@dataclass(frozen=True)
class CollisionAnatomy:
    """The numbers of a collision in which one pursuer of the pair avoided the other.

    ``avoider`` had ``other`` as its nearest colliding pursuer from sample ``k_on`` (the start
    of the last such stretch before contact, time ``t_on`` [s]) to the contact at sample ``k``
    (``t_hit`` [s]). At the switch-on: the radial gap ``gap_on`` = e_avoider - e_other [m], the
    avoider's S ``sliding_on`` [m/s], the range rate that S = 0 asks for ``demand_on`` [m/s]
    (compare with |e_dot| <= v) and its bearing ``sigma_on`` [rad]; at contact ``sigma_hit``
    [rad] and ``gap_hit`` [m]. ``accel_after``: the avoider's median applied acceleration from
    the switch-on to contact [m/s^2]; ``closest``: the run's minimum distance [m].
    """

    k: int
    k_on: int
    avoider: int
    other: int
    t_on: float
    t_hit: float
    gap_on: float
    gap_hit: float
    sliding_on: float
    demand_on: float
    sigma_on: float
    sigma_hit: float
    accel_after: float
    closest: float


def collision_anatomy(traj: Run, speed: float, lookback: float = 3.0) -> CollisionAnatomy | None:
    """What led to the first collision of a ``selected`` kind (see :func:`classify_collision`).

    ``speed`` is the pursuers' speed v [m/s]. None when the run has no collision or neither of
    the pair had the other as its nearest colliding pursuer within ``lookback`` [s] before it.
    """
    pair = colliding_pair(traj)
    if pair is None:
        return None
    k, i, j = pair
    nearest = np.asarray(traj.nearest)
    look = slice(max(0, k - round(lookback / traj.dt)), max(k, 1))
    if (nearest[look, i] == j).any():
        avoider, other = i, j
    elif (nearest[look, j] == i).any():
        avoider, other = j, i
    else:
        return None
    on = np.nonzero(nearest[:k, avoider] == other)[0]
    # The start of the last uninterrupted stretch of C_i = other before contact.
    breaks = np.nonzero(np.diff(on) > 1)[0]
    k_on = int(on[breaks[-1] + 1] if len(breaks) else on[0])
    err, sigma, sliding = traj.range_error, traj.bearing, traj.sliding
    # S_i = e_dot_i + lambda e_i - (eta / Delta^2) G d_ij with e_dot_i = -v cos(sigma_i), so the
    # range rate on S = 0 is the engine's e_dot minus its S.
    demand = -speed * math.cos(sigma[k_on, avoider]) - sliding[k_on, avoider]
    return CollisionAnatomy(
        k=k,
        k_on=k_on,
        avoider=avoider,
        other=other,
        t_on=float(traj.times[k_on]),
        t_hit=float(traj.times[k]),
        gap_on=float(err[k_on, avoider] - err[k_on, other]),
        gap_hit=float(err[k, avoider] - err[k, other]),
        sliding_on=float(sliding[k_on, avoider]),
        demand_on=float(demand),
        sigma_on=float(sigma[k_on, avoider]),
        sigma_hit=float(sigma[k, avoider]),
        accel_after=float(np.median(traj.accel[k_on:k, avoider])),
        closest=float(traj.metrics()["min_distance"]),
    )
