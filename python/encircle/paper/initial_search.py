"""Seeded search for the initial conditions of the built-in scenarios.

The paper (Ranjan, Sinha & Cao, "Self-organizing Multiagent Target Enclosing under Limited
Information and Safety Guarantees") gives only qualitative descriptions of its simulations.
:func:`search` looks for (range [m], polar angle [rad], bearing [rad]) triples with round numbers
that reproduce them with the paper's parameters (``encircle.GuidanceParams()``) at dt = 0.01 s;
:meth:`Outcome.report` prints them ready to paste into the Rust scenario table. The triples are
run as the ``[[pursuers]]`` of a scenario, so the engine places them exactly as it places the
built-ins: a pursuer at range r and polar angle phi about the target with bearing sigma (angle
from the line of sight to the heading) starts at (r cos phi, r sin phi) heading
phi + pi + sigma; sigma in (0, pi) circles clockwise.

Criteria, in order of preference (a candidate failing a hard criterion is discarded):

``paper-six`` (60 s, ranges 250-700 m)
    hard: clockwise order P2-P1-P3-P4-P5-P6 at the start and P2-P3-P1-P4-P6-P5 at 60 s, no
    collision (5 m), every pursuer enclosed (|e| < 2 m) by 50 s;
    soft: no rotation reversal, repulsion activates only for P3 and P6 (count of pursuers that
    match), P3's nearest colliding pursuer is only ever P1 and P6's only ever P5, minimum
    distance > 10 m, larger minimum distance, earlier enclosure.
``paper-join`` (60 s)
    P1-P4 on the circle (100 m, tangential, evenly spaced), P5 and P6 start away from it.
    hard: no collision, everyone enclosed, P1-P5 never have a nearest colliding pursuer, P6 has
    one and it is only ever P5, P6 ends immediately behind P5 (P5 next clockwise after P6);
    soft: enclosed by 35 s, no rotation reversal, minimum distance > 10 m, larger minimum
    distance, earlier enclosure.
``swarm-10`` / ``swarm-20`` (90 s)
    a one-line family: n pursuers at evenly spaced polar angles phi_k = phi_0 - 2 pi k / n
    (k = 0..n-1, i.e. clockwise), ranges linear in k from r_first to r_last, common bearing.
    hard: none (the swarm may collide; the report says how);
    soft: no collision, everyone enclosed, no rotation reversal, minimum distance > 10 m, larger
    minimum distance, earlier enclosure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

import encircle
from encircle.analysis import clockwise_order, format_order, nearest_sets, same_cycle, wrap_angle

__all__ = ["SEARCHES", "Outcome", "evaluate", "polar_scenario", "search", "swarm_family"]

Triple = tuple[float, float, float]
Sampler = Callable[[np.random.Generator], list[Triple]]
Score = Callable[["Outcome"], "tuple | None"]

DT = 0.01  # [s]
DURATION = {"paper-six": 60.0, "paper-join": 60.0, "swarm-10": 90.0, "swarm-20": 90.0}  # [s]
PAPER_SIX_START = (1, 0, 2, 3, 4, 5)  # P2-P1-P3-P4-P5-P6
PAPER_SIX_END = (1, 2, 0, 3, 5, 4)  # P2-P3-P1-P4-P6-P5
MIN_DISTANCE_GOAL = 10.0  # [m] comfortably above the 5 m collision radius
SIX_DEADLINE = 50.0  # [s] "well before" the end of the 60 s run
JOIN_DEADLINE = 35.0  # [s] last snapshot of the paper's joining figure
GRID = (10.0, 0.05, 0.05)  # [m, rad, rad]: the round numbers of range, polar angle, bearing


def polar_scenario(triples: Sequence[Triple], duration: float) -> encircle.Scenario:
    """A scenario of pursuers given as (range [m], polar angle [rad], bearing [rad]) about a
    target at the origin, with the paper's parameters, ``duration`` [s] and dt = 0.01 s."""
    pursuers = "".join(
        f"[[pursuers]]\nrange = {float(r)!r}\nangle = {float(phi)!r}\nbearing = {float(s)!r}\n"
        for r, phi, s in triples
    )
    text = f'name = "search"\nduration = {float(duration)!r}\ndt = {DT!r}\n{pursuers}'
    return encircle.Scenario.from_toml(text, "search.toml")


@dataclass
class Outcome:
    """What one run of the paper's law from a candidate start did."""

    triples: list[Triple]
    start: list[int]  # clockwise order at the start
    end: list[int]  # and at the end
    activations: list[int]  # switch-ons of the repulsion, per pursuer
    nearest: list[list[int]]  # every pursuer that was ever its C_i, per pursuer
    min_distance: float  # [m]
    collision: bool
    time_to_enclose: float | None  # [s]
    reversals: int

    def report(self) -> str:
        """Human-readable summary, with the triples as Rust tuples."""
        rows = ",\n".join(
            f"    ({r:.1f}, {phi:.2f}, {sigma:.2f})" for r, phi, sigma in self.triples
        )
        nearest = ", ".join(
            f"P{i + 1}<-{{{','.join(f'P{j + 1}' for j in js)}}}"
            for i, js in enumerate(self.nearest)
            if js
        )
        tte = "never" if self.time_to_enclose is None else f"{self.time_to_enclose:.2f} s"
        return (
            f"[\n{rows},\n]\n"
            f"  start {format_order(self.start)}, end {format_order(self.end)}\n"
            f"  repulsion activations {self.activations}; nearest colliding {nearest or 'none'}\n"
            f"  min distance {self.min_distance:.2f} m, collision {self.collision}, "
            f"enclosed by {tte}, rotation reversals {self.reversals}"
        )


def evaluate(triples: Sequence[Triple], duration: float) -> Outcome:
    """Simulates the paper's law from `triples` for `duration` [s] and summarises it."""
    traj = polar_scenario(triples, duration).run()
    metrics = traj.metrics()
    return Outcome(
        triples=list(triples),
        start=clockwise_order(traj, 0),
        end=clockwise_order(traj, traj.steps),
        activations=[int(a["repulsion_activations"]) for a in traj.agent_metrics()],
        nearest=nearest_sets(traj),
        min_distance=float(metrics["min_distance"]),
        collision=bool(metrics["collision"]),
        time_to_enclose=metrics["time_to_enclose"],
        reversals=int(metrics["rotation_reversals"]),
    )


def _tail(o: Outcome) -> tuple:
    """Shared tie-breakers: safe margin, larger margin, earlier enclosure."""
    tte = o.time_to_enclose if o.time_to_enclose is not None else math.inf
    return (o.min_distance > MIN_DISTANCE_GOAL, round(o.min_distance), -tte)


def score_paper_six(o: Outcome) -> tuple | None:
    """Ranking key for ``paper-six`` (None: a hard criterion fails)."""
    if (
        o.collision
        or o.time_to_enclose is None
        or o.time_to_enclose > SIX_DEADLINE
        or not same_cycle(o.start, PAPER_SIX_START)
        or not same_cycle(o.end, PAPER_SIX_END)
    ):
        return None
    expected = (False, False, True, False, False, True)  # only P3 and P6 are repelled
    matches = sum((a > 0) == e for a, e in zip(o.activations, expected, strict=True))
    partners = o.nearest[2] == [0] and o.nearest[5] == [4]
    return (o.reversals == 0, matches, partners, *_tail(o))


def score_paper_join(o: Outcome) -> tuple | None:
    """Ranking key for ``paper-join`` (None: a hard criterion fails)."""
    end = o.end
    if (
        o.collision
        or o.time_to_enclose is None
        or any(o.activations[:5])
        or o.nearest[5] != [4]
        or end[(end.index(5) + 1) % len(end)] != 4
    ):
        return None
    return (o.time_to_enclose <= JOIN_DEADLINE, o.reversals == 0, *_tail(o))


def score_swarm(o: Outcome) -> tuple:
    """Ranking key for the swarms (never discarded)."""
    return (not o.collision, o.time_to_enclose is not None, o.reversals == 0, *_tail(o))


def snap(value: float, step: float) -> float:
    """Rounds to a multiple of `step`, without float noise."""
    return round(round(value / step) * step, 10)


@cache
def lone_sweep(r: float, sigma: float, duration: float) -> float:
    """Polar angle [rad] a lone pursuer starting at (r, 0, sigma) has swept after `duration`."""
    los = np.unwrap(polar_scenario([(r, 0.0, sigma)], duration).run().los_angle[:, 0])
    return float(los[-1] - los[0])


def cyclic_gap(a: float, b: float) -> float:
    """Clockwise angle [rad] from polar angle `a` to polar angle `b`, in [0, 2 pi)."""
    return (a - b) % (2.0 * math.pi)


def sample_paper_six(rng: np.random.Generator) -> list[Triple]:
    """Six pursuers, 250-700 m, starting clockwise in the order P2-P1-P3-P4-P5-P6.

    The swaps the paper reports (P1 overtakes P3, P5 overtakes P6) are seeded with the lone
    sweeps (`lone_sweep`): the leader (P3, P6) starts just clockwise of its partner but is
    placed so that, alone, it would end up only slightly ahead of it on the circle, so the two
    meet there and the law has to sort them out. Draws whose lone final angles would crowd the
    other pursuers (P2, P4, or the other pair) are redrawn.
    """
    duration = DURATION["paper-six"]

    def draw() -> Triple:
        return (snap(rng.uniform(250.0, 700.0), 10.0), 0.0, snap(rng.uniform(0.1, 1.2), 0.05))

    while True:
        gaps = rng.dirichlet(np.full(4, 4.0)) * 2.0 * math.pi  # P2 | P1,P3 | P4 | P5,P6
        phi = rng.uniform(-math.pi, math.pi)
        triples: dict[int, Triple] = {}
        final: dict[int, float] = {}
        for k, group in enumerate(((1,), (0, 2), (3,), (4, 5))):
            r, _, sigma = draw()
            sweep = lone_sweep(r, sigma, duration)
            triples[group[0]] = (r, snap(wrap_angle(phi), 0.05), sigma)
            final[group[0]] = triples[group[0]][1] + sweep
            if len(group) == 2:
                ahead = rng.uniform(0.0, 0.35)
                for _ in range(100):
                    r, _, sigma = draw()
                    sweep = lone_sweep(r, sigma, duration)
                    lead = snap(wrap_angle(final[group[0]] - ahead - sweep), 0.05)
                    if 0.1 <= cyclic_gap(phi, lead) <= min(0.8, 0.6 * gaps[k]):
                        triples[group[1]] = (r, lead, sigma)
                        final[group[1]] = lead + sweep
                        break
                else:
                    break
            phi -= gaps[k]
        if len(triples) < 6:
            continue
        lone = [final[i] for i in PAPER_SIX_START]
        gaps = [cyclic_gap(x, y) for x, y in zip(lone, lone[1:] + lone[:1], strict=True)]
        crowded = [gap < 0.6 for k, gap in enumerate(gaps) if k not in (1, 4)]
        if not any(crowded) and sum(gaps) < 2.0 * math.pi + 1e-9:
            return [triples[i] for i in range(6)]


def sample_paper_join(rng: np.random.Generator) -> list[Triple]:
    """P1-P4 tangential on the circle at 0, pi/2, pi, -pi/2; P5 and P6 from 150-500 m."""
    on_circle = [
        (100.0, k * math.pi / 2.0 if k < 3 else -math.pi / 2.0, math.pi / 2.0) for k in range(4)
    ]
    joiners = [
        (
            snap(rng.uniform(150.0, 500.0), 10.0),
            snap(rng.uniform(-math.pi, math.pi), 0.05),
            snap(rng.uniform(0.1, 1.2), 0.05),
        )
        for _ in range(2)
    ]
    return on_circle + joiners


def swarm_family(
    n: int, phi0: float, r_first: float, r_last: float, bearing: float
) -> list[Triple]:
    """n pursuers at phi_k = phi0 - 2 pi k / n [rad], range linear in k from r_first to r_last
    [m], all with the same bearing [rad]."""
    return [
        (
            r_first + (r_last - r_first) * k / (n - 1),
            float(wrap_angle(phi0 - 2.0 * math.pi * k / n)),
            bearing,
        )
        for k in range(n)
    ]


def sampler_swarm(n: int) -> Sampler:
    """Samples the swarm family's parameters on a round grid (phi0 = 0), ranges 150-700 m and
    at least 100 m apart (equal ranges are the trivial, perfectly symmetric start)."""

    def sample(rng: np.random.Generator) -> list[Triple]:
        r_first, r_last = 0.0, 0.0
        while abs(r_last - r_first) < 100.0:
            r_first = snap(rng.uniform(150.0, 700.0), 50.0)
            r_last = snap(rng.uniform(150.0, 700.0), 50.0)
        bearing = snap(rng.uniform(0.05, 1.55), 0.05)
        return swarm_family(n, 0.0, r_first, r_last, bearing)

    return sample


def perturb(rng: np.random.Generator, triples: list[Triple], movable: range) -> list[Triple]:
    """One grid step (10 m, 0.05 rad or 0.05 rad) of one coordinate of one movable pursuer."""
    out = list(triples)
    i = int(rng.choice(movable))
    coord = int(rng.integers(3))
    step = rng.choice((-1.0, 1.0)) * GRID[coord]
    row = list(out[i])
    row[coord] = snap(row[coord] + step, GRID[coord])
    row[1] = snap(wrap_angle(row[1]), GRID[1])
    out[i] = (row[0], row[1], row[2])
    return out


# Per scenario: how to sample a start, how to rank an outcome, which pursuers refining moves.
SEARCHES: dict[str, tuple[Sampler, Score, range]] = {
    "paper-six": (sample_paper_six, score_paper_six, range(6)),
    "paper-join": (sample_paper_join, score_paper_join, range(4, 6)),
    "swarm-10": (sampler_swarm(10), score_swarm, range(0)),
    "swarm-20": (sampler_swarm(20), score_swarm, range(0)),
}


def search(
    scenario: str,
    trials: int,
    *,
    seed: int = 0,
    refine: int = 0,
    top: int = 3,
    log: Callable[[str], None] | None = None,
) -> list[tuple[tuple, int, Outcome]]:
    """The `top` best (key, trial, outcome) of `trials` samples and `refine` hill-climbing steps.

    Sampling is seeded by `seed`; each refining step moves one coordinate of one pursuer of
    the best candidate by one grid step and keeps the move if it ranks no lower. Progress goes
    to `log` ten times over the trials, and whenever refining finds a better key.
    """
    if scenario not in SEARCHES:
        raise encircle.UnknownOptionError(
            f"scenario must be one of {', '.join(SEARCHES)}, got {scenario!r}"
        )
    sample, score, movable = SEARCHES[scenario]
    rng = np.random.default_rng(seed)
    duration = DURATION[scenario]
    seen: set[tuple[Triple, ...]] = set()
    ranked: list[tuple[tuple, int, Outcome]] = []
    collided = 0
    for trial in range(1, trials + 1):
        triples = sample(rng)
        if tuple(triples) in seen:
            continue
        seen.add(tuple(triples))
        outcome = evaluate(triples, duration)
        collided += outcome.collision
        key = score(outcome)
        if key is not None:
            ranked.append((key, trial, outcome))
            ranked.sort(key=lambda item: item[0], reverse=True)
            del ranked[top:]
        if log is not None and trial % max(1, trials // 10) == 0:
            best = ranked[0][0] if ranked else None
            log(
                f"trial {trial}/{trials}: {len(seen)} distinct, {collided} collided,"
                f" best key {best}"
            )
    if ranked and movable:
        key, _, best = ranked[0]
        for step in range(1, refine + 1):
            triples = perturb(rng, best.triples, movable)
            if tuple(triples) in seen:
                continue
            seen.add(tuple(triples))
            outcome = evaluate(triples, duration)
            new_key = score(outcome)
            if new_key is not None and new_key >= key:
                if new_key > key and log is not None:
                    log(f"refine {step}: key {new_key}")
                key, best = new_key, outcome
                ranked.insert(0, (key, trials + step, best))
                del ranked[top:]
    return ranked
