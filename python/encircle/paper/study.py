"""The reproduction study: the paper's simulations and the choices it leaves open.

:func:`run_study` runs, through the public API, the four paper scenarios with the paper's
parameters, then one-factor-at-a-time sweeps away from them (the paper's K = 10 against its
sufficient gain K = 210; the sign law against a boundary layer phi; dt = 0.01 s against 0.001 s;
the saturation a_max) on ``paper-six`` and the swarms, and on ``random-annulus`` (n = 6) over
many seeds for a collision rate with a Wilson 95 % interval. It writes every table as markdown
to ``OUT/study_tables.md`` and the figures of ``docs/reproduction.md`` (drawn by
:mod:`encircle.paper.figures`) into ``OUT``. ``examples/reproduction_study.py`` is its command.

Everything is deterministic: re-running regenerates every number and figure. Units are SI:
m, s, m/s^2; angles in rad.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import encircle
from encircle import analysis
from encircle.paper import figures
from encircle.paper.scenarios import JOIN_SNAPSHOT_TIMES, PAPER_SCENARIOS
from encircle.tables import cell, markdown_table
from encircle.visual import plotting

__all__ = ["VARIANTS", "Config", "Variant", "analyse", "run", "run_study"]

SWEEP_SCENARIOS = ("paper-six", "swarm-10", "swarm-20")
RANDOM_SCENARIO = "random-annulus"
RANDOM_N = 6
# The paper's clockwise orderings of its six-pursuer figure, before and after.
PAPER_SIX_START = "P2-P1-P3-P4-P5-P6"
PAPER_SIX_END = "P2-P3-P1-P4-P6-P5"
COLLISION_RADIUS = 5.0  # [m], the engine's default and the CLI's
STEADY_WINDOW = 5.0  # [s], "steady state" = the last 5 s of a run
# |S_i| below this for every pursuer counts as "on the sliding manifold" [m/s]. The sign law
# at dt = 0.01 s chatters with |S| of order K dt = 0.1 m/s, well below it.
SLIDING_BAND = 1.0
CLOSE_SPAN = 0.1  # [s], width of the step-by-step close-up of the chattering figure
AVOID_LOOKBACK = 3.0  # [s] before a collision in which the pair's repulsion counts as involved
KNIFE_EDGE = 1e-6  # [m], a radial gap this small at a switch-on of delta_i is round-off
EPISODE_AFTER = 5.0  # [s] after an avoidance episode in which its push-out is measured
RADIAL_BEARING = 0.05  # [rad], |sigma| below this = heading (almost) straight at the target
APPROACH_SPAN = 8.0  # [s], the approach phase of paper-six
SETTLE_FROM = 15.0  # [s], by when K = 210 has brought every pursuer near the circle
SWARM_EPISODES = 6  # first avoidance episodes of swarm-20 listed
GIF_SECONDS = 10.0  # [s] of animation per scenario, whatever the simulated duration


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
    """What a run of the study covers."""

    out: Path
    seeds: int = 50
    duration: float | None = None  # [s]; None = each scenario's own
    gif: bool = True
    gif_seconds: float = GIF_SECONDS  # [s]
    # Scenarios that get an overview figure and a GIF (drawing dominates the quick run's time).
    drawn: Sequence[str] = PAPER_SCENARIOS
    variants: Sequence[Variant] = VARIANTS
    phi_grid: Sequence[float] = PHI_GRID
    command: str = "python examples/reproduction_study.py"  # as run, for the tables' header

    def quick(self) -> Config:
        """The same study shrunk for the tests: 4 s runs, at most 2 seeds, 1 s GIFs, two phi
        values and two scenarios drawn."""
        return replace(
            self,
            duration=4.0,
            seeds=min(self.seeds, 2),
            gif_seconds=1.0,
            phi_grid=(0.0, 2.0),
            drawn=("paper-six", "paper-join"),
        )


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

    Added: ``steady_accel`` (mean a over the last 5 s, all pursuers [m/s^2]), ``band_lo`` /
    ``band_hi`` (5th / 95th percentile of a there: the chattering band), ``steady_error`` (mean
    |e_i| there [m]), ``tv_accel`` (:func:`encircle.analysis.accel_total_variation` [m/s^3]),
    ``reach_time`` (first time after which every |S_i| < ``SLIDING_BAND`` [s], None if never),
    the clockwise orders, per pursuer the list of its nearest colliding pursuers, the kind of
    the first collision and the knife-edge switch-ons.
    """
    m = traj.metrics()
    window = analysis.last_steps(traj, STEADY_WINDOW)
    steady = traj.accel[window]
    m["steady_accel"] = float(steady.mean())
    m["band_lo"], m["band_hi"] = (float(q) for q in np.percentile(steady, [5.0, 95.0]))
    # The samples at the ends of those steps.
    m["steady_error"] = float(np.abs(traj.range_error[window.start + 1 :]).mean())
    m["tv_accel"] = analysis.accel_total_variation(traj)
    m["reach_time"] = analysis.reach_time(traj, SLIDING_BAND)
    m["initial_order"] = analysis.format_order(analysis.clockwise_order(traj, 0))
    m["final_order"] = analysis.format_order(analysis.clockwise_order(traj, traj.steps))
    m["nearest_sets"] = analysis.nearest_sets(traj)
    m["collision_kind"] = analysis.classify_collision(traj, AVOID_LOOKBACK)
    m["knife_edge_switches"] = analysis.knife_edge_switches(traj, KNIFE_EDGE)
    return m


def collision_count(runs: Sequence[dict[str, Any]]) -> tuple[int, int, float, float]:
    """(collisions, runs, Wilson 95 % low, high) of analysed runs."""
    hits = sum(bool(m["collision"]) for m in runs)
    return (hits, len(runs), *analysis.wilson_interval(hits, len(runs)))


# ---------------------------------------------------------------------------------------------
# Tables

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
            cells.append(cell(m[key], spec))
    return cells


def scenario_table(results: dict[str, dict[str, Any]]) -> str:
    """The four paper scenarios with the paper's parameters."""
    headers = ["scenario", *(h for _, h, _ in RUN_COLUMNS)]
    return markdown_table(headers, ([name, *run_cells(m)] for name, m in results.items()))


def ordering_table(results: dict[str, dict[str, Any]]) -> str:
    """Orders and who avoided whom, for the scenarios small enough to read them."""
    rows = []
    for name, m in results.items():
        if m["pursuers"] > 6:
            continue
        avoiders = [
            f"P{i + 1} <- {', '.join(f'P{j + 1}' for j in js)}"
            for i, js in enumerate(m["nearest_sets"])
            if js
        ]
        rows.append([name, m["initial_order"], m["final_order"], "; ".join(avoiders) or "nobody"])
    headers = ["scenario", "initial order", "final order", "nearest colliding pursuers"]
    return markdown_table(headers, rows)


def sweep_table(rows: list[tuple[Variant, dict[str, Any]]]) -> str:
    """One scenario under every variant; with at most six pursuers also the final order."""
    orders = all(m["pursuers"] <= 6 for _, m in rows)
    headers = ["variant", *(h for _, h, _ in RUN_COLUMNS)] + (["final order"] if orders else [])
    body = ([v.label, *run_cells(m)] + ([m["final_order"]] if orders else []) for v, m in rows)
    return markdown_table(headers, body)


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
        hits, n, lo, hi = collision_count(runs)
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
                " / ".join(str(kinds.count(kind)) for kind in analysis.COLLISION_KINDS),
                f"{dmin.min():.2f} / {np.median(dmin):.2f}",
                f"{int((dmin < 1.0).sum())}/{n}",
                f"{len(enclosed)}/{n}",
                cell(float(np.median(enclosed)) if enclosed else None),
                f"{np.median(paired):+.2f} ({len(paired)})" if paired else "-",
                f"{np.mean([m['sliding_sign_changes_per_second'] for m in runs]):.1f}",
                f"{np.mean([m['tv_accel'] for m in runs]):.0f}",
                f"{sum(m['rotation_reversals'] > 0 for m in runs)}/{n}",
                f"{np.mean([m['repulsion_activations'] for m in runs]):.1f}",
                f"{sum(m['knife_edge_switches'] > 0 for m in runs)}/{n}",
            ]
        )
    return markdown_table(headers, body)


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
            cell(m["time_to_enclose"]),
            cell(m["reach_time"]),
            f"{m['steady_error']:.4f}",
            f"{m['band_lo']:.2f} .. {m['band_hi']:.2f}",
            f"{m['sliding_sign_changes_per_second']:.1f}",
            f"{m['tv_accel']:.0f}",
            f"{m['min_distance']:.2f}",
        ]
        for phi, m in rows
    ]
    return markdown_table(headers, body)


def episode_table(runs: dict[str, list[analysis.AvoidanceEpisode]]) -> str:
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
            f"P{e.i + 1} <- P{e.j + 1}",
            f"{e.start:.2f}",
            f"{e.end:.2f}",
            f"{e.gap:.1f}",
            f"{e.sliding:.1f}",
            f"{e.pushed:.1f}",
        ]
        for name, found in runs.items()
        for e in found
    ]
    return markdown_table(headers, rows)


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
        sigma = traj.bearing
        head = sigma[: max(1, round(APPROACH_SPAN / traj.dt))]
        late = traj.range_error[traj.times >= SETTLE_FROM]  # empty in runs shorter than that
        body.append(
            [
                label,
                f"{np.mean(np.abs(head) < RADIAL_BEARING):.3f}",
                f"{np.mean(sigma < 0):.3f}",
                cell(float(late.max()) if late.size else None, ".1f"),
                str(traj.metrics()["rotation_reversals"]),
            ]
        )
    return markdown_table(headers, body)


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
        window = analysis.last_steps(traj, CLOSE_SPAN)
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
    return markdown_table(headers, body)


# ---------------------------------------------------------------------------------------------
# The anatomy of an avoiding collision


def pick_anatomy(
    runs: Sequence[dict[str, Any]],
    variant: Variant,
    config: Config,
    params: encircle.GuidanceParams,
) -> tuple[int, encircle.Trajectory, analysis.CollisionAnatomy] | None:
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
        info = analysis.collision_anatomy(traj, params.speed, AVOID_LOOKBACK)
        assert info is not None, "a selected collision has an avoider"
        if 0.0 < info.sigma_on < math.pi and 0.0 < info.sigma_hit < math.pi:
            return seed, traj, info
        fallback = fallback or (seed, traj, info)
    return fallback


def anatomy_text(
    info: analysis.CollisionAnatomy, seed: int, params: encircle.GuidanceParams
) -> str:
    """One paragraph of the numbers of :func:`encircle.analysis.collision_anatomy`."""
    a, b = info.avoider + 1, info.other + 1
    inward = math.cos(info.sigma_hit) > math.cos(info.sigma_on)
    turn = "towards the target" if inward else "away from the target"
    return (
        f"Seed {seed}: P{a} takes P{b} as its nearest colliding pursuer at t ="
        f" {info.t_on:.2f} s with a radial gap e_{a} - e_{b} = {info.gap_on:.1f} m and"
        f" bearing sigma = {info.sigma_on:.2f} rad; S_{a} jumps to"
        f" {info.sliding_on:.0f} m/s, and S = 0 would need a range rate of"
        f" {info.demand_on:+.0f} m/s (|e_dot| <= v = {params.speed:g} m/s). The median applied"
        f" acceleration until contact is a = {info.accel_after:.1f} m/s^2 (a_max ="
        f" {params.accel_max:g}), which turns P{a} {turn}: sigma goes to"
        f" {info.sigma_hit:.2f} rad and the gap to"
        f" {info.gap_hit:.1f} m at contact, t = {info.t_hit:.2f} s; the closest approach"
        f" of the run is {info.closest:.2g} m.\n"
    )


# ---------------------------------------------------------------------------------------------
# The study


Progress = Callable[[Sequence[Any], str], Iterable[Any]]


def run_study(config: Config) -> str:
    """Runs everything, writes the figures and ``study_tables.md``, returns the tables."""
    from tqdm import tqdm

    config.out.mkdir(parents=True, exist_ok=True)
    params = encircle.GuidanceParams()
    started = time.perf_counter()

    def progress(items: Sequence[Any], desc: str) -> Iterable[Any]:
        return tqdm(items, desc=desc, unit="run", file=sys.stderr, leave=False)

    sections = [paper_section(config, params, progress)]
    sweeps, kept = sweep_sections(config, progress)
    sections += sweeps
    sections += random_sections(config, params, progress)
    sections.append(boundary_layer_section(config, progress))
    sections += close_up_sections(config, params, kept)

    elapsed = time.perf_counter() - started
    header = (
        "# Reproduction study: tables\n\n"
        f"Generated by `{config.command}` with encircle"
        f" {encircle.__version__} in {elapsed:.0f} s. Steady state = the last"
        f" {STEADY_WINDOW:g} s; 'on S=0 at' = from when every |S_i| < {SLIDING_BAND:g} m/s;"
        " TV(a) = sum_k |a_{k+1} - a_k| / T, mean over pursuers; 'repulsion on' = switch-ons of"
        f" delta_i, 'knife-edge on' = those with |e_i - e_j| < {KNIFE_EDGE:g} m; '-' = never.\n"
    )
    tables = "\n".join([header, *sections])
    (config.out / "study_tables.md").write_text(tables)
    return tables


def paper_section(config: Config, params: encircle.GuidanceParams, progress: Progress) -> str:
    """1. The four paper scenarios with the paper's parameters, their figures and GIFs."""
    out, paper = config.out, config.variants[0]
    results: dict[str, dict[str, Any]] = {}
    found: dict[str, list[analysis.AvoidanceEpisode]] = {}
    for name in progress(PAPER_SCENARIOS, "paper scenarios"):
        traj = run(name, paper, config)
        results[name] = analyse(traj)
        if name != "swarm-10":  # swarm-10 never switches the repulsion on
            limit = SWARM_EPISODES if name == "swarm-20" else None
            found[name] = analysis.avoidance_episodes(traj, EPISODE_AFTER, limit)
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
    return (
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


def sweep_sections(
    config: Config, progress: Progress
) -> tuple[list[str], dict[str, encircle.Trajectory]]:
    """2. One-factor sweeps on paper-six and the swarms; returns the sections and paper-six's
    runs by variant label, kept for the close-up figures."""
    kept: dict[str, encircle.Trajectory] = {}
    sections = []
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
                    path=config.out / "overview-swarm-20-no-avoidance.png",
                    title=f"swarm-20 with the repulsive term switched off (dt = {traj.dt:g} s)",
                )
        sections.append(f"## Sweep: {name}\n\n" + sweep_table(rows))
    return sections, kept


def random_sections(
    config: Config, params: encircle.GuidanceParams, progress: Progress
) -> list[str]:
    """3. random-annulus over seeds: a collision rate per variant, and the anatomy of one
    avoiding collision under the paper's parameters."""
    random_rows = []
    for variant in progress(config.variants, f"{RANDOM_SCENARIO} x {config.seeds} seeds"):
        runs = [
            analyse(run(RANDOM_SCENARIO, variant, config, seed=s, n=RANDOM_N))
            for s in range(config.seeds)
        ]
        random_rows.append((variant, runs))
    sections = [
        f"## Sweep: {RANDOM_SCENARIO}, n = {RANDOM_N}, seeds 0..{config.seeds - 1}\n\n"
        + random_table(random_rows)
    ]
    figures.plot_collision_rates(
        [(v.label, *collision_count(runs)) for v, runs in random_rows],
        f"{RANDOM_SCENARIO}, n = {RANDOM_N}, {config.seeds} seeds each",
        COLLISION_RADIUS,
        config.out / "collision-rates.png",
    )
    anatomy = pick_anatomy(random_rows[0][1], config.variants[0], config, params)
    if anatomy is not None:
        seed, traj, info = anatomy
        title = (
            f"{RANDOM_SCENARIO}, n = {RANDOM_N}, seed {seed}, paper's parameters: P"
            f"{info.avoider + 1} avoids P{info.other + 1} and collides with it"
        )
        figures.plot_anatomy(
            traj, info, COLLISION_RADIUS, title, config.out / "collision-anatomy.png"
        )
        text = anatomy_text(info, seed, params)
        sections.append("## Anatomy of an avoiding collision\n\n" + text)
    return sections


def boundary_layer_section(config: Config, progress: Progress) -> str:
    """4. The boundary-layer grid on paper-six."""
    phi_rows = [
        (phi, analyse(run("paper-six", Variant(f"phi={phi}", {"boundary_layer": phi}), config)))
        for phi in progress(config.phi_grid, "boundary layer grid")
    ]
    figures.plot_phi_tradeoff(phi_rows, config.out / "boundary-layer.png")
    return "## Boundary layer grid: paper-six, dt = 0.01 s\n\n" + phi_table(phi_rows)


def close_up_sections(
    config: Config, params: encircle.GuidanceParams, kept: dict[str, encircle.Trajectory]
) -> list[str]:
    """5. The chattering close-ups and the bearings, from the kept paper-six runs."""
    by_label = kept.__getitem__
    labels = [v.label for v in config.variants]
    sign_01, gain, phi_2, fine = labels[0], labels[1], labels[3], labels[5]
    close_ups = [
        ("sign law, dt = 0.01 s", by_label(sign_01)),
        ("sign law, dt = 0.001 s", by_label(fine)),
        ("boundary layer phi = 2 m/s, dt = 0.01 s", by_label(phi_2)),
    ]
    figures.plot_chattering(close_ups, params, CLOSE_SPAN, config.out / "chattering.png")
    figures.plot_gain(
        by_label(sign_01),
        by_label(gain),
        ("K = 10", "K = 210"),
        params.orbit_accel(),
        config.out / "gain.png",
    )
    return [
        "## Chattering close-up: paper-six, P1, end of the run\n\n" + chattering_table(close_ups),
        "## Bearings: paper-six, K = 10 against K = 210\n\n"
        + bearing_table([("K = 10", by_label(sign_01)), ("K = 210", by_label(gain))]),
    ]
