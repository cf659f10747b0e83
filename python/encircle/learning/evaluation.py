"""Monte Carlo evaluation of controllers on the same seeded episodes.

:func:`run_episodes` is a pure function from (controller, configuration, seeds) to one record
per episode, so a seed range can be split across processes or machines and the records
concatenated. Episode ``k`` of a run with seeds ``s_0, s_1, ...`` starts from the random stream
``(s_k, 0)``: every controller sees exactly the same initial conditions for the same seed.
Episodes are simulated ``batch`` at a time in one :class:`encircle._native.EnvBatch` (all cores);
learned policies act through :meth:`encircle.learning.policy.Policy.act`, which evaluates
observations in chunks of a fixed size, so an episode's record is the same whatever ``batch``.

Conventions (those of the multi-agent encirclement literature, see ``docs/results.md``): an
episode **collides** when any pair comes closer than ``collision_radius`` at any time (closest
approach inside each physics step included); it **succeeds** when it does not collide and every
pursuer is enclosed (|e_i| below ``enclose_tolerance`` and staying there) by the end. Collisions
are only recorded, never acted on (``on_collision="penalize"``), so every episode lasts
``max_time``. With a safety filter (``safety_filter``, see ``docs/safety.md``) every
controller's acceleration goes through it, and the records carry its intervention rate (fraction
of pursuer-steps it changed), mean correction |a - a_nom| [m/s^2] and infeasible steps (all 0
without a filter). With dynamic obstacles (``obstacles=``, see ``docs/environment.md``) a
pursuer that comes closer than ``collision_radius`` to an obstacle's disc collides too: the
record's ``collision`` (and ``colliding_pursuers``) count both kinds, and
``obstacle_collisions`` is the number of pursuers that hit an obstacle, so an episode with
``obstacle_collisions > 0`` always has ``collision``.

Each record also says whether its start is **unrecoverable**: a pair of the pursuers present at
t = 0 that no pair of bounded-turn manoeuvres can keep ``collision_radius`` apart
(:func:`encircle.unrecoverable_pair`, a proof; ``docs/swarm.md`` gives the test). No controller
avoids a collision from such a start, so the report gives the collision rate from the other
starts (``recoverable``) beside the raw one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from encircle import _native
from encircle._native import law_names, unrecoverable_pair
from encircle.analysis import wilson_interval  # re-exported: users import it from here
from encircle.config import FILTER_FIELDS, PERTURBATION_FIELDS, EnvConfig, env_config, group
from encircle.exceptions import PolicyError, UnknownOptionError
from encircle.learning.experiment import check_episodes

__all__ = [
    "Controller",
    "EpisodeRecord",
    "load_controller",
    "recoverable_cell",
    "report",
    "report_markdown",
    "run_episodes",
    "wilson_interval",
]

# The keywords of the world an episode runs in (the schema's groups "world" and
# "perturbation"), which an evaluation applies to any controller, learned ones included: the
# episodes' values replace those it was trained with (a learned one keeps its observation, so
# `observe_target_velocity`, of the group "observation", is not among them).
WORLD_FIELDS = group("world") + PERTURBATION_FIELDS


@dataclass(frozen=True)
class Controller:
    """What drives the pursuers: a law of the engine's registry (``name`` one of
    :func:`encircle.law_names`: the paper's law, without its repulsion, with its remedies, or the
    circular formation of the second baseline; see ``docs/safety.md``) or a policy.

    ``policy`` is an :class:`encircle.learning.policy.Policy`; ``env_config`` holds the keywords it
    was trained with (control mode, decision_dt, residual_scale, ...).
    """

    name: str
    policy: Any = None
    env_config: dict[str, Any] | None = None


def load_controller(spec: str, *, trust: bool = False) -> Controller:
    """A law's name (one of :func:`encircle.law_names`) or the path of a policy saved by
    :func:`encircle.learning.training.train` (``NAME.safetensors`` with ``NAME.json`` beside it),
    loaded by :func:`encircle.learning.policy.load_policy` without executing anything from the
    files. With ``trust=True`` an SB3 ``.zip`` is loaded by SB3 itself, which executes code
    stored in it."""
    if spec in law_names():
        return Controller(spec)
    path = Path(spec)
    # An empty name is the path `.`, which exists.
    if not spec or not path.exists():
        raise UnknownOptionError(
            f"unknown controller `{spec}`; expected one of: {', '.join(law_names())}, or a policy "
            "saved by encircle.learning.training (NAME.safetensors with NAME.json beside it)"
        )
    from encircle.learning.policy import load_policy

    policy = load_policy(path, trust=trust)
    if policy.action_dim != 1:
        raise PolicyError(
            f"policy `{policy.name}` gives {policy.action_dim} actions per pursuer; encircle "
            "takes one"
        )
    return Controller(policy.name, policy, policy.env_config)


@dataclass(frozen=True)
class EpisodeRecord:
    """The outcome of one episode (SI units)."""

    controller: str
    seed: int
    collision: bool
    success: bool
    min_distance: float
    time_to_enclose: float | None
    colliding_pursuers: int
    mean_effort_l1: float
    mean_effort_excess: float
    saturation_fraction: float
    rotation_reversals: int
    sliding_sign_changes_per_second: float
    filter_intervention_rate: float = 0.0
    filter_mean_correction: float = 0.0
    filter_infeasible_steps: int = 0
    tracking_error: float | None = None
    obstacle_collisions: int = 0
    # Per event of the schedule: from the event until every active pursuer is enclosed again
    # [s], None if never; empty without a schedule.
    reenclose_times: tuple[float | None, ...] = ()
    # Two pursuers of the start can no longer be kept collision_radius apart (proven).
    unrecoverable_start: bool = False


def run_episodes(
    controller: Controller,
    seeds: Sequence[int],
    *,
    config: EnvConfig | None = None,
    batch: int = 64,
    progress: Any = None,
    threads: int | None = None,
    **changes: Any,
) -> list[EpisodeRecord]:
    """Runs one episode per seed and returns their records, in seed order (a ``range`` of
    seeds is never materialised; more episodes than :func:`check_episodes` allows are refused).

    The episodes are those of ``config`` (an :class:`encircle.EnvConfig`, default the
    defaults) with the keywords ``changes`` applied: its scenario, ``n_pursuers``, ``params``,
    ``max_time``, ``collision_radius``, ``enclose_tolerance``, the safety filter
    (``safety_filter``, ``filter_range``, ``filter_margin``, ``filter_gain``), which wraps any
    controller, the law or a policy, and the world (``WORLD_FIELDS``: the target's motion and
    the law's target feed-forward, ``obstacles``, the ``schedule`` of pursuers joining and
    leaving, sensing noise, dropout and delay, the actuator lag). A learned controller keeps
    the rest of the configuration it was trained with (control mode, decision interval,
    residual scale, observation). ``progress`` is an optional callable taking the number of
    episodes just finished. ``threads`` are the engine's worker threads, as for
    :class:`encircle.BatchEnv` (a training run passes its ``env_threads``).
    """
    check_episodes("episodes", len(seeds))
    episodes = env_config("run_episodes", config, changes)
    records: list[EpisodeRecord] = []
    for start in range(0, len(seeds), batch):
        chunk = list(seeds[start : start + batch])
        records += _run_batch(controller, chunk, episodes, threads)
        if progress is not None:
            progress(len(chunk))
    return records


def controller_config(controller: Controller, episodes: EnvConfig) -> EnvConfig:
    """The configuration that runs ``controller`` on the episodes of ``episodes`` (with their
    safety filter, if any): collisions are only recorded (``on_collision="penalize"``), so every
    episode lasts ``max_time``."""
    evaluation = {
        "scenario": episodes.scenario,
        "n_pursuers": episodes.n_pursuers,
        "max_time": episodes.max_time,
        "collision_radius": episodes.collision_radius,
        "enclose_tolerance": episodes.enclose_tolerance,
        "on_collision": "penalize",
        # A policy trained with light metrics is still evaluated on every metric.
        "metrics": "full",
        **{name: getattr(episodes, name) for name in FILTER_FIELDS + WORLD_FIELDS},
    }
    if controller.policy is None:
        params = episodes.params or episodes.resolved_scenario.params
        # The law acts at every physics step whatever the decision interval; long decisions
        # only save Python round trips.
        dt = episodes.resolved_scenario.dt
        return episodes.replace(
            **evaluation,
            control="analytic",
            law=controller.name,
            # The law's name says whether the repulsion acts (the law without it switches it
            # off), whatever parameters the episodes carry (a sweep's base may switch it off).
            params=params.replace(avoidance=True),
            decision_dt=_longest_decision(episodes.max_time, dt),
        )
    trained = EnvConfig.from_dict(controller.env_config or {})
    if episodes.params is not None:
        evaluation["params"] = episodes.params
    return trained.replace(**evaluation)


def _run_batch(
    controller: Controller, seeds: list[int], episodes: EnvConfig, threads: int | None
) -> list[EpisodeRecord]:
    env = _native.EnvBatch(
        len(seeds),
        controller_config(controller, episodes),
        threads=threads,
        autoreset_mode="disabled",
    )
    env.reset(seed=list(seeds))
    unrecoverable = _unrecoverable_starts(env)
    n, d = env.n_pursuers, env.obs_dim
    for _ in range(env.max_steps):
        if controller.policy is None:
            env.step(None)
        else:
            actions = controller.policy.act(env.obs.reshape(-1, d))
            env.step(np.clip(actions, -1.0, 1.0).reshape(len(seeds), n))
    return [
        _record(controller.name, s, env.summary(e), unrecoverable[e]) for e, s in enumerate(seeds)
    ]


def _unrecoverable_starts(env: _native.EnvBatch) -> list[bool]:
    """Per environment just reset: whether its start is proven unrecoverable at the collision
    radius (among the pursuers present at t = 0)."""
    states, params, margin = env.states(), env.params, env.collision_radius
    flags = []
    for e in range(env.num_envs):
        present = np.asarray(env.active(e)) if env.has_schedule else slice(None)
        start = states[e][present]
        flags.append(len(start) > 1 and unrecoverable_pair(start, params, margin) is not None)
    return flags


def _longest_decision(max_time: float, dt: float) -> float:
    """The longest interval of whole steps `dt` up to 1 s that divides `max_time`."""
    for steps in range(max(1, round(1.0 / dt)), 0, -1):
        interval = steps * dt
        if abs(round(max_time / interval) * interval - max_time) < 1e-9 * max(1.0, max_time):
            return interval
    return dt


def _record(name: str, seed: int, m: dict[str, Any], unrecoverable: bool) -> EpisodeRecord:
    enclosed = m["time_to_enclose"] is not None
    return EpisodeRecord(
        controller=name,
        seed=seed,
        collision=bool(m["collision"]),
        success=bool(enclosed and not m["collision"]),
        min_distance=float(m["min_distance"]),
        time_to_enclose=m["time_to_enclose"],
        colliding_pursuers=int(m["colliding_pursuers"]),
        mean_effort_l1=float(m["mean_effort_l1"]),
        mean_effort_excess=float(m["mean_effort_excess"]),
        saturation_fraction=float(m["saturation_fraction"]),
        rotation_reversals=int(m["rotation_reversals"]),
        sliding_sign_changes_per_second=float(m["sliding_sign_changes_per_second"]),
        filter_intervention_rate=float(m["filter_intervention_rate"]),
        filter_mean_correction=float(m["filter_mean_correction"]),
        filter_infeasible_steps=int(m["filter_infeasible_steps"]),
        tracking_error=m["tracking_error"],
        obstacle_collisions=int(m["obstacle_collisions"]),
        reenclose_times=tuple(m["reenclose_times"]),
        unrecoverable_start=unrecoverable,
    )


def report(records: Iterable[EpisodeRecord], **settings: Any) -> dict[str, Any]:
    """Aggregates records of one controller into the evaluation report (JSON-ready)."""
    recs = list(records)
    n = len(recs)
    collisions = sum(r.collision for r in recs)
    successes = sum(r.success for r in recs)
    dist = np.array([r.min_distance for r in recs])
    times = np.array([r.time_to_enclose for r in recs if r.time_to_enclose is not None])
    recoverable = [r for r in recs if not r.unrecoverable_start]
    kept = sum(r.collision for r in recoverable)

    def mean(values: Iterable[float]) -> float:
        arr = np.fromiter(values, dtype=float)
        return float(arr.mean()) if arr.size else math.nan

    def finite(x: float) -> float | None:
        return x if math.isfinite(x) else None

    def quantile(q: float) -> float | None:
        # The empirical quantile, not an interpolated one: a pair that never came near reports
        # +inf, and interpolating between two infinities gives NaN.
        return finite(float(np.quantile(dist, q, method="inverted_cdf"))) if n else None

    return {
        "controller": recs[0].controller if recs else None,
        "episodes": n,
        **settings,
        "collision_rate": collisions / n if n else math.nan,
        "collision_rate_ci95": list(wilson_interval(collisions, n)),
        "collisions": collisions,
        "recoverable": {
            "unrecoverable_starts": n - len(recoverable),
            "collisions": kept,
            "collision_rate": kept / len(recoverable) if recoverable else math.nan,
            "collision_rate_ci95": list(wilson_interval(kept, len(recoverable))),
        },
        "success_rate": successes / n if n else math.nan,
        "success_rate_ci95": list(wilson_interval(successes, n)),
        "min_separation": {
            "min": finite(float(dist.min())) if n else None,
            "p5": quantile(0.05),
            "median": quantile(0.5),
        },
        "time_to_enclose": {
            "enclosed_fraction": times.size / n if n else math.nan,
            "median": float(np.median(times)) if times.size else None,
            "mean": float(times.mean()) if times.size else None,
        },
        "effort_l1": mean(r.mean_effort_l1 for r in recs),
        "effort_excess": mean(r.mean_effort_excess for r in recs),
        "saturation_fraction": mean(r.saturation_fraction for r in recs),
        "rotation_reversals": mean(r.rotation_reversals for r in recs),
        "sliding_sign_changes_per_second": mean(r.sliding_sign_changes_per_second for r in recs),
        # Over the episodes in which some pursuer reached the circle (None in the others).
        "tracking_error": mean(r.tracking_error for r in recs if r.tracking_error is not None),
        "filter": {
            "intervention_rate": mean(r.filter_intervention_rate for r in recs),
            "mean_correction": mean(r.filter_mean_correction for r in recs),
            "infeasible_steps": sum(r.filter_infeasible_steps for r in recs),
        },
    }


def report_markdown(reports: Sequence[dict[str, Any]]) -> str:
    """A markdown table comparing several reports."""
    head = (
        "| controller | episodes | collision rate [95% CI] | from recoverable starts"
        " | success rate"
        " | min sep. p5 / median [m] | time to enclose median [s] (enclosed)"
        " | effort excess [m/s] | saturated"
        " | reversals | S sign changes [1/s] | filter: intervened, mean correction [m/s^2] |"
    )
    rule = "|" + "---|" * 12
    rows = [head, rule]
    for r in reports:
        lo, hi = r["collision_rate_ci95"]
        sep, tte = r["min_separation"], r["time_to_enclose"]
        median_tte = "-" if tte["median"] is None else f"{tte['median']:.1f}"
        rows.append(
            f"| {r['controller']} | {r['episodes']} | {r['collision_rate']:.3f} "
            f"[{lo:.3f}, {hi:.3f}] | {recoverable_cell(r)} | {r['success_rate']:.3f} | "
            f"{_m(sep['p5'])} / "
            f"{_m(sep['median'])} | {median_tte} ({tte['enclosed_fraction']:.2f}) | "
            f"{r['effort_excess']:.0f} | {r['saturation_fraction']:.3f} | "
            f"{r['rotation_reversals']:.2f} | {r['sliding_sign_changes_per_second']:.1f} | "
            f"{_filter_cell(r)} |"
        )
    return "\n".join(rows) + "\n"


def recoverable_cell(report: dict[str, Any]) -> str:
    """Collisions over the starts not proven unrecoverable, e.g. ``2/498``."""
    r = report.get("recoverable")
    if r is None:
        return "-"
    return f"{r['collisions']}/{report['episodes'] - r['unrecoverable_starts']}"


def _filter_cell(report: dict[str, Any]) -> str:
    """The safety filter's intervention rate and mean correction (0 without a filter)."""
    f = report.get("filter")
    if f is None:
        return "-"
    return f"{f['intervention_rate']:.4f}, {f['mean_correction']:.3f}"


def _m(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def records_to_json(records: Iterable[EpisodeRecord]) -> list[dict[str, Any]]:
    """Records as plain dicts (infinite distances as None, as JSON has no infinity)."""
    out = []
    for r in records:
        row = asdict(r)
        if not math.isfinite(row["min_distance"]):
            row["min_distance"] = None
        out.append(row)
    return out
