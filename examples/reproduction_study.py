"""Reproduction study: the paper's simulations and the choices it leaves open.

Runs, through encircle's public Python API, the four paper scenarios (``paper-six``,
``paper-join``, ``swarm-10``, ``swarm-20``) with the paper's parameters, then one-factor-at-a-time
sweeps away from them (the paper's K = 10 against its sufficient gain K = 210; the sign law
against a boundary layer phi; dt = 0.01 s against 0.001 s; the saturation a_max) on ``paper-six``
and the swarms, and on ``random-annulus`` (n = 6) over many seeds for a collision rate with a
Wilson 95 % interval. Writes every table as markdown (to stdout and ``OUT/study_tables.md``) and
the figures of ``docs/reproduction.md`` into ``OUT``.

Usage::

    python examples/reproduction_study.py --out docs/figures           # the full study, ~2 min
    python examples/reproduction_study.py --out /tmp/quick --quick     # tiny run (tests)

Everything is deterministic: re-running regenerates every number and figure. Units are SI:
m, s, m/s^2; angles in rad.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from tqdm import tqdm

import encircle
from encircle import plotting

PAPER_SCENARIOS = ("paper-six", "paper-join", "swarm-10", "swarm-20")
SWEEP_SCENARIOS = ("paper-six", "swarm-10", "swarm-20")
RANDOM_SCENARIO = "random-annulus"
RANDOM_N = 6
# The paper's clockwise orderings of its six-pursuer figure, before and after.
PAPER_SIX_START = "P2-P1-P3-P4-P5-P6"
PAPER_SIX_END = "P2-P3-P1-P4-P6-P5"
JOIN_SNAPSHOT_TIMES = (0.0, 15.0, 35.0)  # [s], the panels of the paper's joining figure
COLLISION_RADIUS = 5.0  # [m], the engine's default and the CLI's
STEADY_WINDOW = 5.0  # [s], "steady state" = the last 5 s of a run
# |S_i| below this for every pursuer counts as "on the sliding manifold" [m/s]. The sign law
# at dt = 0.01 s chatters with |S| of order K dt = 0.1 m/s, well below it.
SLIDING_BAND = 1.0
ZOOM_SPAN = 2.0  # [s], width of the chattering close-up
CLOSE_SPAN = 0.1  # [s], width of the step-by-step close-up inside it
AVOID_LOOKBACK = 3.0  # [s] before a collision in which the pair's repulsion counts as involved
KNIFE_EDGE = 1e-6  # [m], a radial gap this small at a switch-on of delta_i is round-off
EPISODE_AFTER = 5.0  # [s] after an avoidance episode in which its push-out is measured
RADIAL_BEARING = 0.05  # [rad], |sigma| below this = heading (almost) straight at the target
APPROACH_SPAN = 8.0  # [s], the approach phase of paper-six
SETTLE_FROM = 15.0  # [s], by when K = 210 has brought every pursuer near the circle
SWARM_EPISODES = 6  # first avoidance episodes of swarm-20 listed
ANATOMY_SPAN = 4.0  # [s] before the collision shown in the collision anatomy figure
GIF_SECONDS = 10.0  # [s] of animation per scenario, whatever the simulated duration
Z95 = 1.959963984540054  # standard normal quantile for a two-sided 95 % interval
DPI = 120


@dataclass(frozen=True)
class Variant:
    """One point of a sweep: changes to the paper's guidance parameters and the step."""

    label: str
    changes: dict[str, Any] = field(default_factory=dict)
    dt: float = 0.01  # [s]


# One factor at a time, each away from the paper's values (first row).
VARIANTS = (
    Variant("paper: K=10, sign, dt=0.01, a_max=50"),
    Variant("K = 210 (sufficient gain)", {"k": 210.0}),
    Variant("phi = 0.5 m/s", {"boundary_layer": 0.5}),
    Variant("phi = 2 m/s", {"boundary_layer": 2.0}),
    Variant("phi = 5 m/s", {"boundary_layer": 5.0}),
    Variant("dt = 0.001 s", dt=0.001),
    Variant("a_max = 20 m/s^2", {"accel_max": 20.0}),
    Variant("a_max = 30 m/s^2", {"accel_max": 30.0}),
    Variant("a_max = 100 m/s^2", {"accel_max": 100.0}),
    # Not the paper's law: the attractive term alone, to see what the repulsion buys.
    Variant("no avoidance (delta_i = 0)", {"avoidance": False}),
)
# A denser grid of phi [m/s] for the boundary-layer trade-off figure (paper-six).
PHI_GRID = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)


@dataclass
class Config:
    """What a run of the study covers; ``--quick`` shrinks everything for the tests."""

    out: Path
    seeds: int = 50
    duration: float | None = None  # [s]; None = each scenario's own
    gif: bool = True
    gif_seconds: float = GIF_SECONDS
    # Scenarios that get an overview figure and a GIF (drawing dominates the quick run's time).
    drawn: Sequence[str] = PAPER_SCENARIOS
    variants: Sequence[Variant] = VARIANTS
    phi_grid: Sequence[float] = PHI_GRID
    command: str = "python examples/reproduction_study.py"  # as run, for the tables' header


def run(
    name: str, variant: Variant, config: Config, seed: int = 0, n: int | None = None
) -> encircle.Trajectory:
    """One simulation of scenario `name` under `variant`."""
    scenario = encircle.Scenario(name)
    if n is not None:
        scenario = scenario.with_n_pursuers(n)
    scenario = scenario.with_params(scenario.params.replace(**variant.changes))
    return scenario.run(
        seed=seed, duration=config.duration, dt=variant.dt, collision_radius=COLLISION_RADIUS
    )


def analyse(traj: encircle.Trajectory) -> dict[str, Any]:
    """The engine's metrics plus the analysis quantities of the study.

    Added: ``steady_accel`` (mean a over the last 5 s, all pursuers), ``band_lo`` / ``band_hi``
    (5th / 95th percentile of a there: the chattering band), ``steady_error`` (mean |e_i| there
    [m]), ``tv_accel`` (total variation of a per second, sum_k |a_{k+1} - a_k| / T, mean over
    pursuers [m/s^3]), ``reach_time`` (first time after which every |S_i| < ``SLIDING_BAND``
    [s], None if never), the clockwise orders, and per pursuer the set of its nearest
    colliding pursuers.
    """
    m = traj.metrics()
    # Each property access copies the array out of the engine: read every one once.
    accel, sliding, error = traj.accel, traj.sliding, traj.range_error
    nearest, times, dt = traj.nearest, traj.times, traj.dt
    span = float(times[-1] - times[0])
    tail = max(1, min(len(accel), round(STEADY_WINDOW / dt)))
    steady = accel[-tail:]
    m["steady_accel"] = float(steady.mean())
    m["band_lo"], m["band_hi"] = (float(q) for q in np.percentile(steady, [5.0, 95.0]))
    m["steady_error"] = float(np.abs(error[-tail:]).mean())
    m["tv_accel"] = float(np.abs(np.diff(accel, axis=0)).sum(axis=0).mean() / span)
    off = np.nonzero(np.abs(sliding).max(axis=1) >= SLIDING_BAND)[0]
    if len(off) == 0:
        m["reach_time"] = 0.0
    elif off[-1] == len(sliding) - 1:
        m["reach_time"] = None
    else:
        m["reach_time"] = float(times[off[-1] + 1])
    m["initial_order"] = plotting.format_order(plotting.clockwise_order(traj, 0))
    m["final_order"] = plotting.format_order(plotting.clockwise_order(traj, traj.steps))
    m["nearest_sets"] = {
        i: sorted({int(j) for j in np.unique(nearest[:, i]) if j >= 0}) for i in range(traj.n)
    }
    m["collision_kind"] = classify_collision(traj, m, nearest)
    m["knife_edge_switches"] = knife_edge_switches(nearest, error)
    return m


def knife_edge_switches(nearest: np.ndarray, error: np.ndarray) -> int:
    """Switch-ons of delta_i decided by round-off: |e_i - e_j| < ``KNIFE_EDGE`` at the switch.

    Algorithm 1 needs d_ij = e_i - e_j > 0. Two pursuers that have both converged onto the
    circle have d_ij of the order of the floating-point error, so its sign is an accident.
    """
    on = nearest >= 0
    starts = np.zeros_like(on)
    starts[0] = on[0]
    starts[1:] = on[1:] & ~on[:-1]
    ks, owners = np.nonzero(starts)
    gaps = error[ks, owners] - error[ks, nearest[ks, owners]]
    return int((np.abs(gaps) < KNIFE_EDGE).sum())


def bearings(traj: encircle.Trajectory) -> np.ndarray:
    """sigma_i = chi_i - theta_iT wrapped to [-pi, pi), (T+1, n) [rad]."""
    return np.mod(traj.states[:, :, 2] - traj.los_angle + np.pi, 2.0 * np.pi) - np.pi


def colliding_pair(traj: encircle.Trajectory, m: dict[str, Any]) -> tuple[int, int, int] | None:
    """(sample k, i, j) of the first collision: the closest pair at the sample of first contact."""
    t = m["first_collision_time"]
    if t is None:
        return None
    k = min(traj.steps, round(t / traj.dt))
    xy = traj.states[k, :, :2]
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    i, j = np.unravel_index(int(gaps.argmin()), gaps.shape)
    return k, int(i), int(j)


def classify_collision(
    traj: encircle.Trajectory, m: dict[str, Any], nearest: np.ndarray
) -> str | None:
    """How the first collision came about, None without one.

    ``selected``: one of the pair had the other as its nearest colliding pursuer within the
    ``AVOID_LOOKBACK`` seconds before (Algorithm 1 picked exactly this pair, so with avoidance
    on the repulsion was acting on it; without, the choice is computed but not used);
    ``counter-rotating``: otherwise, one of the pair had sin(sigma) < 0 at contact (turning
    counter-clockwise, outside the paper's standing assumption sigma in (0, pi));
    ``neither``: Algorithm 1 selected neither for the other and both turned clockwise.
    """
    pair = colliding_pair(traj, m)
    if pair is None:
        return None
    k, i, j = pair
    window = nearest[max(0, k - round(AVOID_LOOKBACK / traj.dt)) : max(k, 1)]
    if (window[:, i] == j).any() or (window[:, j] == i).any():
        return "selected"
    sigma = bearings(traj)[k]
    if np.sin(sigma[i]) < 0 or np.sin(sigma[j]) < 0:
        return "counter-rotating"
    return "neither"


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default).

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not empty at k = 0, which
    is the interesting case here.
    """
    if n == 0:
        return 0.0, 1.0
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At k = 0 (k = n) the bound is exactly 0 (1); say so rather than print round-off.
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


# ---------------------------------------------------------------------------------------------
# Tables


def fmt(value: Any, spec: str = ".2f") -> str:
    """A table cell: '-' for None (e.g. never enclosed), yes/no for flags."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return format(value, spec)
    return str(value)


def markdown(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# (key, header, format) of the per-run columns shared by the scenario and sweep tables.
RUN_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("collision", "collision", ""),
    ("first_collision_time", "first contact [s]", ".2f"),
    ("min_distance", "min dist [m]", ".2f"),
    ("time_to_enclose", "enclosed at [s]", ".2f"),
    ("reach_time", "on S=0 at [s]", ".2f"),
    ("steady_accel", "steady a [m/s^2]", ".2f"),
    ("band", "a band p5..p95 [m/s^2]", ""),
    ("steady_error", "steady mean abs e [m]", ".3f"),
    ("saturation_fraction", "saturated", ".3f"),
    ("sliding_sign_changes_per_second", "S sign changes [1/s]", ".1f"),
    ("tv_accel", "TV(a) [m/s^3]", ".0f"),
    ("rotation_reversals", "reversals", ""),
    ("repulsion_activations", "repulsion on", ""),
    ("knife_edge_switches", "knife-edge on", ""),
)


def run_cells(m: dict[str, Any]) -> list[str]:
    """The RUN_COLUMNS cells of one analysed run."""
    cells = []
    for key, _, spec in RUN_COLUMNS:
        if key == "band":
            cells.append(f"{m['band_lo']:.1f} .. {m['band_hi']:.1f}")
        else:
            cells.append(fmt(m[key], spec))
    return cells


def scenario_table(results: dict[str, dict[str, Any]]) -> str:
    """The four paper scenarios with the paper's parameters."""
    headers = ["scenario", *(h for _, h, _ in RUN_COLUMNS)]
    return markdown(headers, ([name, *run_cells(m)] for name, m in results.items()))


def ordering_table(results: dict[str, dict[str, Any]]) -> str:
    """Orders and who avoided whom, for the scenarios small enough to read them."""
    rows = []
    for name, m in results.items():
        if m["pursuers"] > 6:
            continue
        avoiders = [
            f"P{i + 1} <- {', '.join(f'P{j + 1}' for j in js)}"
            for i, js in m["nearest_sets"].items()
            if js
        ]
        rows.append([name, m["initial_order"], m["final_order"], "; ".join(avoiders) or "nobody"])
    headers = ["scenario", "initial order", "final order", "nearest colliding pursuers"]
    return markdown(headers, rows)


def sweep_table(rows: list[tuple[Variant, dict[str, Any]]]) -> str:
    """One scenario under every variant; with at most six pursuers also the final order."""
    orders = all(m["pursuers"] <= 6 for _, m in rows)
    headers = ["variant", *(h for _, h, _ in RUN_COLUMNS)] + (["final order"] if orders else [])
    body = ([v.label, *run_cells(m)] + ([m["final_order"]] if orders else []) for v, m in rows)
    return markdown(headers, body)


def random_table(rows: list[tuple[Variant, list[dict[str, Any]]]]) -> str:
    """Aggregates over the seeds of ``random-annulus``.

    The first row is the reference of the paired column: the median, over the seeds that both
    the variant and the reference enclose, of the difference of their times to enclose.
    """
    headers = [
        "variant",
        "collisions",
        "rate [95% Wilson]",
        "kind: C_i pair / counter-rot. / neither",
        "min dist: min / median [m]",
        "closer than 1 m",
        "enclosed",
        "median enclosed at [s]",
        "paired change [s]",
        "mean S sign changes [1/s]",
        "mean TV(a) [m/s^3]",
        "runs with reversals",
        "mean repulsion on",
        "runs with knife-edge switch-ons",
    ]
    reference = [m["time_to_enclose"] for m in rows[0][1]] if rows else []
    body = []
    for variant, runs in rows:
        n = len(runs)
        hits = sum(bool(m["collision"]) for m in runs)
        lo, hi = wilson(hits, n)
        kinds = [m["collision_kind"] for m in runs]
        dmin = np.array([m["min_distance"] for m in runs])
        enclosed = [m["time_to_enclose"] for m in runs if m["time_to_enclose"] is not None]
        paired = [
            m["time_to_enclose"] - ref
            for m, ref in zip(runs, reference, strict=True)
            if m["time_to_enclose"] is not None and ref is not None
        ]
        body.append(
            [
                variant.label,
                f"{hits}/{n}",
                f"{hits / n:.2f} [{lo:.2f}, {hi:.2f}]",
                " / ".join(
                    str(kinds.count(kind)) for kind in ("selected", "counter-rotating", "neither")
                ),
                f"{dmin.min():.2f} / {np.median(dmin):.2f}",
                f"{int((dmin < 1.0).sum())}/{n}",
                f"{len(enclosed)}/{n}",
                fmt(float(np.median(enclosed)) if enclosed else None),
                f"{np.median(paired):+.2f} ({len(paired)})" if paired else "-",
                f"{np.mean([m['sliding_sign_changes_per_second'] for m in runs]):.1f}",
                f"{np.mean([m['tv_accel'] for m in runs]):.0f}",
                f"{sum(m['rotation_reversals'] > 0 for m in runs)}/{n}",
                f"{np.mean([m['repulsion_activations'] for m in runs]):.1f}",
                f"{sum(m['knife_edge_switches'] > 0 for m in runs)}/{n}",
            ]
        )
    return markdown(headers, body)


def phi_table(rows: list[tuple[float, dict[str, Any]]]) -> str:
    """The boundary-layer grid on paper-six."""
    headers = [
        "phi [m/s]",
        "enclosed at [s]",
        "on S=0 at [s]",
        "steady mean abs e [m]",
        "a band p5..p95 [m/s^2]",
        "S sign changes [1/s]",
        "TV(a) [m/s^3]",
        "min dist [m]",
    ]
    body = [
        [
            f"{phi:g}",
            fmt(m["time_to_enclose"]),
            fmt(m["reach_time"]),
            f"{m['steady_error']:.4f}",
            f"{m['band_lo']:.2f} .. {m['band_hi']:.2f}",
            f"{m['sliding_sign_changes_per_second']:.1f}",
            f"{m['tv_accel']:.0f}",
            f"{m['min_distance']:.2f}",
        ]
        for phi, m in rows
    ]
    return markdown(headers, body)


def episodes(traj: encircle.Trajectory, limit: int | None = None) -> list[dict[str, Any]]:
    """The avoidance episodes of a run in time order: stretches of one unchanged C_i.

    Each has the avoider ``i``, its nearest colliding pursuer ``j``, the start and end [s], the
    radial gap e_i - e_j and S_i at the start, and the largest e_i from the start to
    ``EPISODE_AFTER`` seconds after the end [m] (how far the pursuer was pushed out).
    """
    nearest, error, sliding, times = traj.nearest, traj.range_error, traj.sliding, traj.times
    after = round(EPISODE_AFTER / traj.dt)
    found = []
    for i in range(traj.n):
        column = nearest[:, i]
        changes = np.nonzero(np.diff(column))[0] + 1
        bounds = [0, *changes.tolist(), len(column)]
        for start, end in itertools.pairwise(bounds):
            j = int(column[start])
            if j < 0:
                continue
            found.append(
                {
                    "i": i,
                    "j": j,
                    "start": float(times[start]),
                    "end": float(times[end]),
                    "gap": float(error[start, i] - error[start, j]),
                    "sliding": float(sliding[start, i]),
                    "pushed": float(error[start : end + after, i].max()),
                }
            )
    found.sort(key=lambda e: e["start"])
    return found[:limit]


def episode_table(runs: dict[str, list[dict[str, Any]]]) -> str:
    """Avoidance episodes of several runs, one row each."""
    headers = [
        "run",
        "P_i <- C_i",
        "from [s]",
        "to [s]",
        "gap e_i - e_j at switch-on [m]",
        "S_i at switch-on [m/s]",
        f"max e_i until {EPISODE_AFTER:g} s after [m]",
    ]
    rows = [
        [
            name,
            f"P{e['i'] + 1} <- P{e['j'] + 1}",
            f"{e['start']:.2f}",
            f"{e['end']:.2f}",
            f"{e['gap']:.1f}",
            f"{e['sliding']:.1f}",
            f"{e['pushed']:.1f}",
        ]
        for name, found in runs.items()
        for e in found
    ]
    return markdown(headers, rows)


def bearing_table(rows: list[tuple[str, encircle.Trajectory]]) -> str:
    """How much of a run the pursuers spend pointing at the target, or turning the wrong way."""
    headers = [
        "run",
        # No "|" here: it would split the markdown cell.
        f"share of abs(sigma) < {RADIAL_BEARING:g} rad, first {APPROACH_SPAN:g} s",
        "share of sigma < 0 (counter-clockwise), whole run",
        f"max e_i from {SETTLE_FROM:g} s on [m]",
        "reversals",
    ]
    body = []
    for label, traj in rows:
        sigma = bearings(traj)
        head = sigma[: max(1, round(APPROACH_SPAN / traj.dt))]
        late = traj.range_error[traj.times >= SETTLE_FROM]  # empty in runs shorter than that
        body.append(
            [
                label,
                f"{np.mean(np.abs(head) < RADIAL_BEARING):.3f}",
                f"{np.mean(sigma < 0):.3f}",
                fmt(float(late.max()) if late.size else None, ".1f"),
                str(traj.metrics()["rotation_reversals"]),
            ]
        )
    return markdown(headers, body)


def chattering_table(rows: list[tuple[str, encircle.Trajectory]]) -> str:
    """P1's applied a and S over the last ``CLOSE_SPAN`` seconds: the numbers of chattering.png."""
    headers = [
        "run",
        f"a_1 min .. max, last {CLOSE_SPAN:g} s [m/s^2]",
        f"S_1 min .. max, last {CLOSE_SPAN:g} s [m/s]",
        "steps between sign changes of S_1 (mean)",
    ]
    body = []
    for label, traj in rows:
        window = zoom_window(traj, CLOSE_SPAN)
        accel, sliding = traj.accel[window, 0], traj.sliding[window, 0]
        flips = np.count_nonzero(np.diff(np.sign(sliding)))
        body.append(
            [
                label,
                f"{accel.min():.2f} .. {accel.max():.2f}",
                f"{sliding.min():.3g} .. {sliding.max():.3g}",
                f"{(len(sliding) - 1) / flips:.2f}" if flips else "no change",
            ]
        )
    return markdown(headers, body)


# ---------------------------------------------------------------------------------------------
# Figures


def new_figure(size: tuple[float, float]) -> Figure:
    """A pyplot-free figure, like encircle.plotting's."""
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def zoom_window(traj: encircle.Trajectory, span: float = ZOOM_SPAN) -> slice:
    """The step indices of the last `span` seconds (steady state)."""
    k = max(1, round(span / traj.dt))
    return slice(max(0, traj.steps - k), traj.steps)


def plot_chattering(
    panels: Sequence[tuple[str, encircle.Trajectory]], params: encircle.GuidanceParams, path: Path
) -> None:
    """a_1 over the last 2 s, and a_1 and S_1 over the last 0.1 s, of each run (one row each).

    All runs use ``params`` but for the boundary layer or the step. Drawn as steps because the
    engine holds a constant over each step (zero-order hold).
    """
    fig = new_figure((13.0, 2.4 * len(panels) + 0.9))
    grid = fig.add_gridspec(len(panels), 3, width_ratios=(3, 2, 2))
    orbit = params.orbit_accel()
    levels = (orbit - params.k, orbit + params.k)
    first: list[Any] = [None, None, None]
    for row, (label, traj) in enumerate(panels):
        accel, sliding, times = traj.accel[:, 0], traj.sliding[:, 0], traj.times
        wide = zoom_window(traj, ZOOM_SPAN)
        close = zoom_window(traj, CLOSE_SPAN)
        axes = [fig.add_subplot(grid[row, c], sharex=first[c]) for c in range(3)]
        if row == 0:
            first = axes
        for ax, window in ((axes[0], wide), (axes[1], close)):
            # Above the orbit line: the boundary layer's a sits exactly on it.
            ax.step(times[window], accel[window], where="post", lw=1.2, color="C0", zorder=3)
            ax.axhline(orbit, color="k", ls="--", lw=1.0, zorder=2)
            for level in levels:
                ax.axhline(level, color="0.5", ls=":", lw=1.0)
            ax.set_ylim(levels[0] - 3.0, levels[1] + 3.0)
            ax.set_ylabel("$a_1$ [m/s$^2$]")
        axes[2].step(times[close], sliding[close], where="post", lw=0.8, color="C1", marker=".",
                     ms=2)  # fmt: skip
        axes[2].axhline(0.0, color="0.5", lw=0.8)
        axes[2].set_ylabel("$S_1$ [m/s]")
        axes[0].set_title(f"{label}: $a_1$, last {ZOOM_SPAN:g} s", fontsize=10, loc="left")
        axes[1].set_title(f"$a_1$, last {CLOSE_SPAN:g} s", fontsize=10, loc="left")
        axes[2].set_title(f"$S_1$, last {CLOSE_SPAN:g} s", fontsize=10, loc="left")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            if row == len(panels) - 1:
                ax.set_xlabel("time [s]")
    handles = [
        Line2D([], [], color="C0", lw=1.2, label="$a_1$ (held over each step)"),
        Line2D([], [], color="k", ls="--", lw=1.0, label=f"orbit $-v^2/r_d$ = {orbit:g} m/s$^2$"),
        Line2D([], [], color="0.5", ls=":", lw=1.0, label=f"orbit $\\pm$ K (K = {params.k:g})"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=9)
    fig.suptitle("paper-six at steady state, pursuer P1 (the others look the same)")
    fig.savefig(path)


def plot_phi_tradeoff(rows: list[tuple[float, dict[str, Any]]], path: Path) -> None:
    """What a boundary layer buys (less chattering) and costs (slower convergence)."""
    phis = [phi for phi, _ in rows]
    # The sign law (phi = 0) cannot sit on a log axis; it is drawn at the left edge instead.
    x_sign = min(p for p in phis if p > 0) / 3.0 if any(p > 0 for p in phis) else 0.01
    xs = [phi if phi > 0 else x_sign for phi in phis]
    fig = new_figure((11.0, 6.5))
    grid = fig.add_gridspec(2, 2)
    panels = (
        ("sliding_sign_changes_per_second", "sign changes of $S$ [1/s]", "(a) chattering of S"),
        ("tv_accel", "TV($a$) per second [m/s$^3$]", "(b) total variation of $a$"),
        ("time_to_enclose", "time to enclose [s]", "(c) time to enclose (all $|e_i| < 2$ m)"),
        ("steady_error", "mean $|e_i|$, last 5 s [m]", "(d) steady-state range error"),
    )
    for idx, (key, ylabel, title) in enumerate(panels):
        ax = fig.add_subplot(grid[idx // 2, idx % 2])
        ys = [m[key] if m[key] is not None else np.nan for _, m in rows]
        ax.plot(xs, ys, marker="o", color="C0")
        ax.plot(xs[0], ys[0], marker="s", ms=9, mfc="none", mec="C3", ls="none", label="sign law")
        ax.set_xscale("log")
        ax.set_xticks(xs, ["sign" if p == 0 else f"{p:g}" for p in phis])
        ax.minorticks_off()
        ax.set_xlabel("boundary layer $\\phi$ [m/s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title, loc="left", fontsize=10)
        if key == "steady_error":
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("paper-six: boundary layer sat($S/\\phi$) against the sign law (dt = 0.01 s)")
    fig.savefig(path)


def plot_gain(
    low: encircle.Trajectory,
    high: encircle.Trajectory,
    labels: Sequence[str],
    orbit: float,
    path: Path,
) -> None:
    """e_i(t) and a_i(t) of paper-six for K = 10 against K = 210."""
    fig = new_figure((12.0, 7.0))
    grid = fig.add_gridspec(3, 2, height_ratios=(1.0, 1.0, 0.8))
    colours = [f"C{i}" for i in range(low.n)]
    for col, (traj, label) in enumerate(zip((low, high), labels, strict=True)):
        ax_e = fig.add_subplot(grid[0, col])
        ax_a = fig.add_subplot(grid[1, col], sharex=ax_e)
        ax_z = fig.add_subplot(grid[2, col])
        t_step = traj.times[:-1]
        accel = traj.accel
        for i, c in enumerate(colours):
            ax_e.plot(traj.times, traj.range_error[:, i], color=c, lw=1.0, label=f"P{i + 1}")
            ax_a.plot(t_step, accel[:, i], color=c, lw=0.6)
        window = zoom_window(traj)
        ax_z.step(traj.times[window], accel[window, 0], where="post", lw=0.8, color="C0")
        for ax in (ax_a, ax_z):
            ax.axhline(orbit, color="k", ls="--", lw=1.0)
        ax_e.set_title(f"{label}: range errors", loc="left", fontsize=10)
        ax_e.set_ylabel("$e_i$ [m]")
        ax_a.set_title(f"lateral accelerations (dashed: orbit, {orbit:g})", loc="left", fontsize=10)
        ax_a.set_ylabel("$a_i$ [m/s$^2$]")
        ax_z.set_title(f"$a_1$, last {ZOOM_SPAN:g} s", loc="left", fontsize=10)
        ax_z.set_ylabel("$a_1$ [m/s$^2$]")
        ax_z.set_xlabel("time [s]")
        ax_a.set_xlabel("time [s]")
        for ax in (ax_e, ax_a, ax_z):
            ax.grid(True, alpha=0.3)
        if col == 1:
            ax_e.legend(fontsize=8, ncols=3, loc="upper right")
    fig.suptitle("paper-six: the simulations' K = 10 against the sufficient condition's K = 210")
    fig.savefig(path)


def plot_collision_rates(rows: list[tuple[Variant, list[dict[str, Any]]]], path: Path) -> None:
    """Collision rate with its Wilson 95 % interval, one bar per variant."""
    fig = new_figure((9.0, 0.45 * len(rows) + 1.6))
    ax = fig.add_subplot()
    ys = np.arange(len(rows))[::-1]
    for y, (_variant, runs) in zip(ys, rows, strict=True):
        n = len(runs)
        hits = sum(bool(m["collision"]) for m in runs)
        lo, hi = wilson(hits, n)
        p = hits / n
        ax.errorbar(
            p, y, xerr=[[p - lo], [hi - p]], fmt="o", color="C3", ecolor="k", capsize=4, ms=6
        )
        ax.annotate(f"{hits}/{n}", (hi, y), xytext=(6, 0), textcoords="offset points",
                    va="center", fontsize=8)  # fmt: skip
    ax.set_yticks(ys, [v.label for v, _ in rows])
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel(f"collision rate (any pair closer than {COLLISION_RADIUS:g} m), 95% Wilson")
    n_runs = len(rows[0][1]) if rows else 0
    ax.set_title(f"random-annulus, n = {RANDOM_N}, {n_runs} seeds each")
    ax.grid(True, axis="x", alpha=0.3)
    fig.savefig(path)


def collision_anatomy(
    traj: encircle.Trajectory, m: dict[str, Any], params: encircle.GuidanceParams
) -> dict[str, Any]:
    """The numbers of a ``selected`` collision: who avoided whom, and what the law demanded.

    ``avoider`` had ``other`` as its nearest colliding pursuer from ``t_on`` (the start of the
    last such stretch before contact) on. At that instant: the radial gap ``gap_on`` =
    e_avoider - e_other [m], the avoider's ``sliding_on`` S [m/s], the range rate the manifold
    S = 0 asks for, ``demand_on`` = -lambda e + (eta/Delta^2) G (e_i - e_j) [m/s] (compare with
    |e_dot| <= v), its bearing ``sigma_on`` [rad] and, at contact, ``sigma_hit`` and ``gap_hit``.
    """
    k, i, j = colliding_pair(traj, m) or (0, 0, 0)
    nearest = traj.nearest
    look = slice(max(0, k - round(AVOID_LOOKBACK / traj.dt)), max(k, 1))
    avoider, other = (i, j) if (nearest[look, i] == j).any() else (j, i)
    on = np.nonzero(nearest[:k, avoider] == other)[0]
    # The start of the last uninterrupted stretch of delta = 1 towards `other`.
    breaks = np.nonzero(np.diff(on) > 1)[0]
    k_on = int(on[breaks[-1] + 1] if len(breaks) else on[0])
    err, sigma = traj.range_error, bearings(traj)
    gap = float(err[k_on, avoider] - err[k_on, other])
    width2 = params.width**2
    demand = (
        -params.lam * err[k_on, avoider]
        + params.eta / width2 * math.exp(-(gap**2) / (2.0 * width2)) * gap
    )
    return {
        "k": k,
        "k_on": k_on,
        "avoider": avoider,
        "other": other,
        "t_on": float(traj.times[k_on]),
        "t_hit": float(traj.times[k]),
        "gap_on": gap,
        "gap_hit": float(err[k, avoider] - err[k, other]),
        "sliding_on": float(traj.sliding[k_on, avoider]),
        "demand_on": float(demand),
        "sigma_on": float(sigma[k_on, avoider]),
        "sigma_hit": float(sigma[k, avoider]),
        "accel_after": float(np.median(traj.accel[k_on:k, avoider])),
        "closest": float(m["min_distance"]),
    }


def pick_anatomy(
    runs: Sequence[dict[str, Any]],
    variant: Variant,
    config: Config,
    params: encircle.GuidanceParams,
) -> tuple[int, encircle.Trajectory, dict[str, Any]] | None:
    """The closest ``selected`` collision in which the avoider keeps turning clockwise.

    Clockwise (sigma in (0, pi)) at the switch and at contact is the paper's own setting, so
    the example cannot be blamed on a reversed pursuer; failing that, any ``selected`` one.
    """
    candidates = sorted(
        (m["min_distance"], seed)
        for seed, m in enumerate(runs)
        if m["collision_kind"] == "selected"
    )
    fallback = None
    for _, seed in candidates:
        traj = run(RANDOM_SCENARIO, variant, config, seed=seed, n=RANDOM_N)
        info = collision_anatomy(traj, analyse(traj), params)
        if 0.0 < info["sigma_on"] < math.pi and 0.0 < info["sigma_hit"] < math.pi:
            return seed, traj, info
        fallback = fallback or (seed, traj, info)
    return fallback


def plot_anatomy(traj: encircle.Trajectory, info: dict[str, Any], title: str, path: Path) -> None:
    """The last seconds before a ``selected`` collision: plan view and the pair's signals."""
    a, b, k = info["avoider"], info["other"], info["k"]
    k0 = max(0, k - round(ANATOMY_SPAN / traj.dt))
    k1 = min(traj.steps, k + round(0.5 / traj.dt))
    span = slice(k0, k1 + 1)
    t = traj.times[span]
    pair = ((a, f"P{a + 1} (avoider)", "C3"), (b, f"P{b + 1} (its C_i)", "C0"))
    fig = new_figure((13.0, 7.5))
    grid = fig.add_gridspec(4, 2, width_ratios=(1.0, 1.3))
    plan = fig.add_subplot(grid[:, 0])
    states = traj.states
    plan.add_patch(Circle((0.0, 0.0), traj.radius, fill=False, ls="--", lw=1.0, ec="k"))
    for idx, label, colour in pair:
        plan.plot(states[span, idx, 0], states[span, idx, 1], color=colour, lw=1.2, label=label)
        plan.plot(*states[k0, idx, :2], marker="s", mfc="none", mec=colour, ms=7)
        plan.plot(*states[k, idx, :2], marker="o", color=colour, ms=7, mec="k")
    plan.plot(*states[info["k_on"], a, :2], marker="^", color="C3", ms=9, mec="k", ls="none",
              label="$\\delta_i$ switches on")  # fmt: skip
    xy = states[span][:, [a, b], :2].reshape(-1, 2)
    centre, half = (xy.min(0) + xy.max(0)) / 2.0, 0.6 * float(np.ptp(xy, axis=0).max())
    plan.set_xlim(centre[0] - half, centre[0] + half)
    plan.set_ylim(centre[1] - half, centre[1] + half)
    plan.set_aspect("equal")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.set_title(f"last {ANATOMY_SPAN:g} s (square: start, circle: contact)", fontsize=10)
    plan.legend(fontsize=8, loc="best")
    plan.grid(True, alpha=0.3)

    sigma = bearings(traj)
    gaps = np.linalg.norm(states[span, a, :2] - states[span, b, :2], axis=-1)
    t_step = traj.times[k0:k1]
    rows = (
        ("$r_{iT}$ [m]", lambda idx: (t, traj.range_error[span, idx] + traj.radius)),
        ("$\\sigma_i$ [rad]", lambda idx: (t, sigma[span, idx])),
        ("$a_i$ [m/s$^2$]", lambda idx: (t_step, traj.accel[k0:k1, idx])),
    )
    axes = []
    for r, (ylabel, series) in enumerate(rows):
        ax = fig.add_subplot(grid[r, 1], sharex=axes[0] if axes else None)
        for idx, label, colour in pair:
            ax.plot(*series(idx), color=colour, lw=1.2, label=label)
        ax.set_ylabel(ylabel)
        axes.append(ax)
    axes[0].axhline(traj.radius, color="k", ls="--", lw=0.8)
    axes[1].axhline(math.pi / 2, color="k", ls="--", lw=0.8)
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[0].legend(fontsize=8, loc="best")
    ax = fig.add_subplot(grid[3, 1], sharex=axes[0])
    ax.plot(t, gaps, color="k", lw=1.2)
    ax.axhline(COLLISION_RADIUS, color="k", ls="--", lw=0.8, label="collision radius")
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("$r_{ij}$ [m]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8)
    axes.append(ax)
    for ax in axes:
        ax.axvspan(info["t_on"], info["t_hit"], color="C3", alpha=0.1, lw=0)
        ax.grid(True, alpha=0.3)
    axes[0].set_title("shaded: $\\delta_i = 1$ (repulsion acting)", fontsize=10, loc="left")
    fig.suptitle(title)
    fig.savefig(path)


def anatomy_text(info: dict[str, Any], seed: int, params: encircle.GuidanceParams) -> str:
    """One paragraph of the numbers of :func:`collision_anatomy`."""
    a, b = info["avoider"] + 1, info["other"] + 1
    inward = math.cos(info["sigma_hit"]) > math.cos(info["sigma_on"])
    turn = "towards the target" if inward else "away from the target"
    return (
        f"Seed {seed}: P{a} takes P{b} as its nearest colliding pursuer at t ="
        f" {info['t_on']:.2f} s with a radial gap e_{a} - e_{b} = {info['gap_on']:.1f} m and"
        f" bearing sigma = {info['sigma_on']:.2f} rad; S_{a} jumps to"
        f" {info['sliding_on']:.0f} m/s, and S = 0 would need a range rate of"
        f" {info['demand_on']:+.0f} m/s (|e_dot| <= v = {params.speed:g} m/s). The median applied"
        f" acceleration until contact is a = {info['accel_after']:.1f} m/s^2 (a_max ="
        f" {params.accel_max:g}), which turns P{a} {turn}: sigma goes to"
        f" {info['sigma_hit']:.2f} rad and the gap to"
        f" {info['gap_hit']:.1f} m at contact, t = {info['t_hit']:.2f} s; the closest approach"
        f" of the run is {info['closest']:.2g} m.\n"
    )


# ---------------------------------------------------------------------------------------------
# The study


def study(config: Config) -> str:
    """Runs everything, writes the figures, returns the markdown of all tables."""
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    params = encircle.GuidanceParams()
    paper = config.variants[0]
    sections: list[str] = []
    started = time.perf_counter()

    def progress(items: Sequence[Any], desc: str) -> Iterable[Any]:
        return tqdm(items, desc=desc, unit="run", file=sys.stderr, leave=False)

    # 1. The four paper scenarios with the paper's parameters, figures and GIFs.
    results: dict[str, dict[str, Any]] = {}
    found: dict[str, list[dict[str, Any]]] = {}
    for name in progress(PAPER_SCENARIOS, "paper scenarios"):
        traj = run(name, paper, config)
        results[name] = analyse(traj)
        if name != "swarm-10":  # swarm-10 never switches the repulsion on
            found[name] = episodes(traj, SWARM_EPISODES if name == "swarm-20" else None)
        if name not in config.drawn:
            continue
        scenario = encircle.Scenario(name)
        title = f"{name}: {scenario.description} (paper's parameters, dt = {traj.dt:g} s)"
        plotting.plot_overview(
            traj, collision_radius=COLLISION_RADIUS, path=out / f"overview-{name}.png", title=title
        )
        if name == "paper-join":
            plotting.plot_snapshots(
                traj,
                times=JOIN_SNAPSHOT_TIMES,
                path=out / "paper-join-snapshots.png",
                title=title,
            )
        if config.gif:
            plotting.animate(
                traj,
                out / f"{name}.gif",
                duration=config.gif_seconds,
                collision_radius=COLLISION_RADIUS,
            )
    six = results["paper-six"]
    sections.append(
        "## Paper scenarios, paper's parameters\n\n"
        f"K = {params.k:g}, lambda = {params.lam:g}, eta = {params.eta:g}, Delta ="
        f" {params.width:g} m, r_s = {params.sensing_range:g} m, v = {params.speed:g} m/s,"
        f" r_d = {params.radius:g} m, a_max = {params.accel_max:g} m/s^2, sign law, dt = 0.01 s,"
        f" collision radius {COLLISION_RADIUS:g} m. Sufficient gain"
        f" (eta v / Delta^2)(1 - r_s^2 / Delta^2) = {params.sufficient_gain():g} m/s^2; orbit"
        f" acceleration -v^2/r_d = {params.orbit_accel():g} m/s^2.\n\n"
        + scenario_table(results)
        + "\n"
        + ordering_table(results)
        + f"\nPaper, six pursuers: start {PAPER_SIX_START}, end {PAPER_SIX_END}. encircle:"
        f" start {six['initial_order']}"
        f" ({'same' if six['initial_order'] == PAPER_SIX_START else 'different'}), end"
        f" {six['final_order']}"
        f" ({'same' if six['final_order'] == PAPER_SIX_END else 'different'}).\n"
        + f"\nAvoidance episodes (swarm-20: the first {SWARM_EPISODES}):\n\n"
        + episode_table(found)
    )

    # 2. One-factor sweeps on paper-six and the swarms; keep paper-six's runs for the figures.
    kept: dict[str, encircle.Trajectory] = {}
    for name in SWEEP_SCENARIOS:
        rows = []
        for variant in progress(config.variants, f"sweep {name}"):
            traj = run(name, variant, config)
            rows.append((variant, analyse(traj)))
            if name == "paper-six":
                kept[variant.label] = traj
            drawn = name in config.drawn
            if drawn and name == "swarm-20" and not variant.changes.get("avoidance", True):
                # The contrast to overview-swarm-20.png: the same start without the repulsion.
                plotting.plot_overview(
                    traj,
                    collision_radius=COLLISION_RADIUS,
                    path=out / "overview-swarm-20-no-avoidance.png",
                    title=f"swarm-20 with the repulsive term switched off (dt = {traj.dt:g} s)",
                )
        sections.append(f"## Sweep: {name}\n\n" + sweep_table(rows))

    # 3. random-annulus over seeds: a collision rate per variant.
    random_rows = []
    for variant in progress(config.variants, f"{RANDOM_SCENARIO} x {config.seeds} seeds"):
        runs = [
            analyse(run(RANDOM_SCENARIO, variant, config, seed=s, n=RANDOM_N))
            for s in range(config.seeds)
        ]
        random_rows.append((variant, runs))
    sections.append(
        f"## Sweep: {RANDOM_SCENARIO}, n = {RANDOM_N}, seeds 0..{config.seeds - 1}\n\n"
        + random_table(random_rows)
    )
    plot_collision_rates(random_rows, out / "collision-rates.png")
    anatomy = pick_anatomy(random_rows[0][1], paper, config, params)
    if anatomy is not None:
        seed, traj, info = anatomy
        title = (
            f"{RANDOM_SCENARIO}, n = {RANDOM_N}, seed {seed}, paper's parameters: P"
            f"{info['avoider'] + 1} avoids P{info['other'] + 1} and collides with it"
        )
        plot_anatomy(traj, info, title, out / "collision-anatomy.png")
        text = anatomy_text(info, seed, params)
        sections.append("## Anatomy of an avoiding collision\n\n" + text)

    # 4. The boundary-layer grid on paper-six.
    phi_rows = [
        (phi, analyse(run("paper-six", Variant(f"phi={phi}", {"boundary_layer": phi}), config)))
        for phi in progress(config.phi_grid, "boundary layer grid")
    ]
    sections.append("## Boundary layer grid: paper-six, dt = 0.01 s\n\n" + phi_table(phi_rows))
    plot_phi_tradeoff(phi_rows, out / "boundary-layer.png")

    # 5. Figures from the kept paper-six runs.
    by_label = kept.__getitem__
    labels = [v.label for v in config.variants]
    sign_01, gain, phi_2, fine = labels[0], labels[1], labels[3], labels[5]
    close_ups = [
        ("sign law, dt = 0.01 s", by_label(sign_01)),
        ("sign law, dt = 0.001 s", by_label(fine)),
        ("boundary layer phi = 2 m/s, dt = 0.01 s", by_label(phi_2)),
    ]
    plot_chattering(close_ups, params, out / "chattering.png")
    sections.append(
        "## Chattering close-up: paper-six, P1, end of the run\n\n" + chattering_table(close_ups)
    )
    sections.append(
        "## Bearings: paper-six, K = 10 against K = 210\n\n"
        + bearing_table([("K = 10", by_label(sign_01)), ("K = 210", by_label(gain))])
    )
    plot_gain(
        by_label(sign_01),
        by_label(gain),
        ("K = 10", "K = 210"),
        params.orbit_accel(),
        out / "gain.png",
    )

    elapsed = time.perf_counter() - started
    header = (
        "# Reproduction study: tables\n\n"
        f"Generated by `{config.command}` with encircle"
        f" {encircle.__version__} in {elapsed:.0f} s. Steady state = the last"
        f" {STEADY_WINDOW:g} s; 'on S=0 at' = from when every |S_i| < {SLIDING_BAND:g} m/s;"
        " TV(a) = sum_k |a_{k+1} - a_k| / T, mean over pursuers; 'repulsion on' = switch-ons of"
        f" delta_i, 'knife-edge on' = those with |e_i - e_j| < {KNIFE_EDGE:g} m; '-' = never.\n"
    )
    return "\n".join([header, *sections])


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="tiny run for the tests: 4 s, 2 seeds, 1 s GIFs, two scenarios drawn",
    )
    parser.add_argument("--seeds", type=int, default=50, help="random-annulus seeds, default 50")
    parser.add_argument("--no-gif", dest="gif", action="store_false", help="skip the GIFs")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    flags = [f"--out {args.out}"] + ["--quick"] * args.quick + ["--no-gif"] * (not args.gif)
    if args.seeds != 50:
        flags.append(f"--seeds {args.seeds}")
    command = " ".join(["python examples/reproduction_study.py", *flags])
    config = Config(out=args.out, seeds=args.seeds, gif=args.gif, command=command)
    if args.quick:
        config.duration = 4.0
        config.seeds = min(args.seeds, 2)
        config.gif_seconds = 1.0
        config.phi_grid = (0.0, 2.0)
        config.drawn = ("paper-six", "paper-join")
    tables = study(config)
    path = config.out / "study_tables.md"
    path.write_text(tables)
    print(tables)
    print(f"wrote {path} and the figures in {config.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
