"""Swarm study: classical controllers and safety filters from 3 to 40 pursuers.

Runs controllers through encircle's public API (``encircle.learning.evaluation.run_episodes``)
on the built-in ``random-annulus`` episodes (annulus 200-700 m, r_d = 100 m, 120 s, collision
radius 5 m) at several swarm sizes n, on one engine thread. Two parts:

- ``baselines``: a small documented search for the best classical configuration at each n
  (candidates in :data:`CANDIDATES`), picked by the success rate (no collision and every
  pursuer enclosed) on the search seeds 0, 1, ..., then evaluated on held-out seeds 10000,
  10001, ... (disjoint from the search seeds);
- ``filters``: the paper's law and the no-avoidance law with each safety filter kind in
  :data:`FILTERS`, on the held-out seeds: collisions, enclosed fraction, interventions and
  infeasible steps per episode.

Every count has its Wilson 95 % interval. Each held-out record says whether its start is proven
unrecoverable (``EpisodeRecord.unrecoverable_start``, from ``encircle.unrecoverable_pair``;
docs/swarm.md gives the test), and the collisions from the other starts are reported beside
the raw ones.

It writes ``docs/results/swarm-baselines.json`` (and ``swarm-filters.json``) and the tables
between the markers ``<!-- swarm-study:PART:begin -->`` / ``end`` of ``docs/swarm.md``.

Usage::

    python examples/swarm_study.py                       # both parts (docs/swarm.md gives times)
    python examples/swarm_study.py --part baselines      # the classical row only
    python examples/swarm_study.py --sizes 3 6 --episodes 4 --search-episodes 2 --out /tmp/s

Everything is deterministic: re-running regenerates every number.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from encircle import EnvConfig, GuidanceParams
from encircle.learning.evaluation import (
    EpisodeRecord,
    load_controller,
    run_episodes,
    wilson_interval,
)

ROOT = Path(__file__).resolve().parents[1]
# n = 40 is left out of the default: the circular formation's all-to-all phase term costs
# O(n^2 floor(n/2)) per step, and 20 of its episodes at n = 40 took over 7 min here.
SIZES = (3, 6, 12, 20)
FILTER_SIZES = (6, 20, 40)
SEARCH_SEED = 0  # search seeds 0.. (the training seeds' range; never used held out)
HELD_OUT_SEED = 10000  # held-out seeds 10000.. (docs/results.md's evaluation range)
RADIUS = 100.0  # r_d of random-annulus [m]
COLLISION_RADIUS = 5.0  # [m], the evaluation's default
BATCH = 50  # episodes per EnvBatch
BEGIN, END = "<!-- swarm-study:{}:begin -->", "<!-- swarm-study:{}:end -->"


@dataclass(frozen=True)
class Candidate:
    """One classical configuration: a controller name, law parameters and a safety filter.

    ``params(n)`` gives the :class:`GuidanceParams` at swarm size n (None: the scenario's);
    ``keywords`` go to ``run_episodes`` as they are.
    """

    name: str
    controller: str
    params: Any = None
    keywords: dict[str, Any] = field(default_factory=dict)

    def changes(self, n: int) -> dict[str, Any]:
        """The keywords of ``run_episodes`` at n pursuers."""
        out: dict[str, Any] = {"scenario": "random-annulus", "n_pursuers": n, **self.keywords}
        if self.params is not None:
            params = out["params"] = self.params(n)
            # The reward's proximity radius must lie within r_s (it is not used here).
            out["proximity_radius"] = min(EnvConfig().proximity_radius, params.sensing_range)
        return out


def spacing(n: int) -> float:
    """The arc between neighbours evenly spaced on the circle, 2 pi r_d / n [m]."""
    return 2.0 * math.pi * RADIUS / n


def remedied(n: int) -> GuidanceParams:
    """`GuidanceParams.remedied()` at every n (g = 0.1 rad, B = 50 m/s, r_s = 50 m)."""
    return GuidanceParams.remedied()


def remedied_spaced(fraction: float) -> Any:
    """The remedied law with r_s = ``fraction`` x the spacing on the circle."""

    def params(n: int) -> GuidanceParams:
        return GuidanceParams.remedied().replace(sensing_range=fraction * spacing(n))

    return params


def guarded(n: int) -> GuidanceParams:
    """The paper's parameters with the rotation guard g = 0.1 rad (no reversals)."""
    return GuidanceParams(rotation_guard=0.1)


# The filter keeps the paper's r_s = 50 m as its range whatever the law's r_s.
FILTERED = {"filter_range": 50.0}
CANDIDATES = [
    Candidate("paper's law", "sliding-mode"),
    Candidate("no-avoidance law", "no-avoidance"),
    Candidate("remedied law", "sliding-mode", remedied),
    Candidate("remedied law, r_s = spacing", "sliding-mode", remedied_spaced(1.0)),
    Candidate("remedied law, r_s = spacing / 2", "sliding-mode", remedied_spaced(0.5)),
    Candidate("circular formation", "circular-formation"),
    Candidate(
        "remedied law + reciprocal filter",
        "sliding-mode",
        remedied,
        {"safety_filter": "reciprocal", **FILTERED},
    ),
    Candidate(
        "no-avoidance law + guard + reciprocal filter",
        "no-avoidance",
        guarded,
        {"safety_filter": "reciprocal", **FILTERED},
    ),
]
FILTERS = ("none", "reciprocal", "priority")
LAWS = {"paper's law": "sliding-mode", "no-avoidance law": "no-avoidance"}


def interval(k: int, n: int) -> list[float]:
    return [round(x, 4) for x in wilson_interval(k, n)]


def summary(records: list[EpisodeRecord], held_out: bool) -> dict:
    """Counts and rates of one cell, with Wilson 95 % intervals."""
    n = len(records)
    coll = sum(r.collision for r in records)
    enclosed = sum(r.time_to_enclose is not None for r in records)
    success = sum(r.success for r in records)
    times = sorted(r.time_to_enclose for r in records if r.time_to_enclose is not None)
    out: dict[str, Any] = {
        "episodes": n,
        "collisions": coll,
        "collision_rate": coll / n,
        "collision_rate_ci95": interval(coll, n),
        "enclosed": enclosed,
        "enclosed_fraction": enclosed / n,
        "enclosed_ci95": interval(enclosed, n),
        "successes": success,
        "success_rate": success / n,
        "success_rate_ci95": interval(success, n),
        "median_time_to_enclose": times[len(times) // 2] if times else None,
        "intervention_rate": sum(r.filter_intervention_rate for r in records) / n,
        "infeasible_steps_per_episode": sum(r.filter_infeasible_steps for r in records) / n,
    }
    if held_out:
        kept = [r for r in records if not r.unrecoverable_start]
        kept_coll = sum(r.collision for r in kept)
        out["unrecoverable_starts"] = n - len(kept)
        out["recoverable_collisions"] = kept_coll
        out["recoverable_collision_rate_ci95"] = interval(kept_coll, len(kept))
    return out


def evaluate(candidate: Candidate, n: int, seeds: list[int], bar: tqdm) -> list[EpisodeRecord]:
    bar.set_postfix_str(f"n = {n}: {candidate.name}")
    return run_episodes(
        load_controller(candidate.controller),
        seeds,
        batch=BATCH,
        threads=1,
        progress=bar.update,
        **candidate.changes(n),
    )


def baselines(sizes: list[int], search: int, held_out: int) -> dict[str, Any]:
    """The search at each n and the held-out evaluation of its pick."""
    total = len(sizes) * (len(CANDIDATES) * search + held_out)
    out: dict[str, Any] = {"search_episodes": search, "held_out_episodes": held_out, "sizes": {}}
    with tqdm(total=total, desc="baselines", unit="episode") as bar:
        for n in sizes:
            search_seeds = list(range(SEARCH_SEED, SEARCH_SEED + search))
            tried = {c.name: summary(evaluate(c, n, search_seeds, bar), False) for c in CANDIDATES}
            best = max(CANDIDATES, key=lambda c: rank(tried[c.name]))
            held = list(range(HELD_OUT_SEED, HELD_OUT_SEED + held_out))
            out["sizes"][str(n)] = {
                "search": tried,
                "pick": best.name,
                "held_out": summary(evaluate(best, n, held, bar), True),
            }
            tqdm.write(json.dumps({n: out["sizes"][str(n)]["held_out"]}))
    return out


def rank(cell: dict[str, Any]) -> tuple[float, float, float]:
    """Success rate first, then fewer collisions, then a shorter median time to enclose."""
    median = cell["median_time_to_enclose"]
    return (cell["success_rate"], -cell["collision_rate"], -(median or math.inf))


def filters(sizes: list[int], episodes: int) -> dict[str, Any]:
    """Each law under each filter kind on the held-out seeds."""
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    cells = [(n, law, kind) for n in sizes for law in LAWS for kind in FILTERS]
    out: dict[str, Any] = {"episodes": episodes, "cells": []}
    with tqdm(total=len(cells) * episodes, desc="filters", unit="episode") as bar:
        for n, law, kind in cells:
            keywords = {} if kind == "none" else {"safety_filter": kind}
            candidate = Candidate(f"{law} + {kind}", LAWS[law], None, keywords)
            cell = summary(evaluate(candidate, n, seeds, bar), True)
            out["cells"].append({"n": n, "law": law, "filter": kind, **cell})
    return out


def ci(cell: dict[str, Any], key: str, ci_key: str) -> str:
    lo, hi = cell[ci_key]
    return f"{cell[key]}/{cell['episodes']} [{lo:.3f}, {hi:.3f}]"


def recoverable_cell(cell: dict[str, Any]) -> str:
    if "recoverable_collisions" not in cell:
        return "n/a"
    kept = cell["episodes"] - cell["unrecoverable_starts"]
    lo, hi = cell["recoverable_collision_rate_ci95"]
    return f"{cell['recoverable_collisions']}/{kept} [{lo:.3f}, {hi:.3f}]"


def median(cell: dict[str, Any]) -> str:
    m = cell["median_time_to_enclose"]
    return "-" if m is None else f"{m:.1f}"


def baselines_markdown(result: dict[str, Any]) -> str:
    head = (
        "| n | pick | collisions (5 m) [95 % CI] | from recoverable starts | enclosed [95 % CI] "
        "| success [95 % CI] | median time to enclose [s] |\n|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for n, entry in result["sizes"].items():
        c = entry["held_out"]
        rows.append(
            f"| {n} | {entry['pick']} | {ci(c, 'collisions', 'collision_rate_ci95')} | "
            f"{recoverable_cell(c)} | {ci(c, 'enclosed', 'enclosed_ci95')} | "
            f"{ci(c, 'successes', 'success_rate_ci95')} | {median(c)} |"
        )
    search = ["", "**The search** (success rate / collision rate / enclosed fraction):", ""]
    sizes = list(result["sizes"])
    search.append("| candidate | " + " | ".join(f"n = {n}" for n in sizes) + " |")
    search.append("|---|" + "---|" * len(sizes))
    for c in CANDIDATES:
        cells = []
        for n in sizes:
            s = result["sizes"][n]["search"][c.name]
            rates = (s["success_rate"], s["collision_rate"], s["enclosed_fraction"])
            cells.append(" / ".join(f"{r:.2f}" for r in rates))
        search.append(f"| {c.name} | " + " | ".join(cells) + " |")
    return head + "\n".join(rows) + "\n" + "\n".join(search)


def filters_markdown(result: dict[str, Any]) -> str:
    head = (
        "| n | law | filter | collisions (5 m) [95 % CI] | from recoverable starts "
        "| enclosed [95 % CI] | median time to enclose [s] | intervention rate "
        "| infeasible steps / episode |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = [
        f"| {c['n']} | {c['law']} | {c['filter']} | "
        f"{ci(c, 'collisions', 'collision_rate_ci95')} | {recoverable_cell(c)} | "
        f"{ci(c, 'enclosed', 'enclosed_ci95')} | {median(c)} | "
        f"{c['intervention_rate']:.4f} | {c['infeasible_steps_per_episode']:.0f} |"
        for c in result["cells"]
    ]
    return head + "\n".join(rows)


def write_section(doc: Path, part: str, text: str) -> None:
    """Replaces the text between the part's markers in ``doc``."""
    begin, end = BEGIN.format(part), END.format(part)
    body = doc.read_text()
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if not pattern.search(body):
        sys.exit(f"{doc} has no {begin} ... {end} markers")
    doc.write_text(pattern.sub(lambda _: f"{begin}\n{text}\n{end}", body))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", choices=("all", "baselines", "filters"), default="all")
    parser.add_argument("--sizes", type=int, nargs="+", help="swarm sizes of both parts")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per cell")
    parser.add_argument("--search-episodes", type=int, default=20, help="per candidate and n")
    parser.add_argument("--out", type=Path, default=ROOT, help="root of docs/ to write into")
    args = parser.parse_args(argv)
    results = args.out / "docs" / "results"
    results.mkdir(parents=True, exist_ok=True)
    doc = args.out / "docs" / "swarm.md"
    if not doc.exists():
        doc.write_text((ROOT / "docs" / "swarm.md").read_text())
    if args.part in ("all", "baselines"):
        result = baselines(args.sizes or list(SIZES), args.search_episodes, args.episodes)
        (results / "swarm-baselines.json").write_text(json.dumps(result, indent=1) + "\n")
        write_section(doc, "baselines", baselines_markdown(result))
        print(baselines_markdown(result))
    if args.part in ("all", "filters"):
        result = filters(args.sizes or list(FILTER_SIZES), args.episodes)
        (results / "swarm-filters.json").write_text(json.dumps(result, indent=1) + "\n")
        write_section(doc, "filters", filters_markdown(result))
        print(filters_markdown(result))


if __name__ == "__main__":
    main()
