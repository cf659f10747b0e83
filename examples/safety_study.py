"""Safety study: the remedies of the paper's law, alone and combined, on held-out random starts.

Runs the sliding-mode law through encircle's public API
(``encircle.learning.evaluation.run_episodes``, which steps :class:`encircle._native.EnvBatch` with
``on_collision="penalize"``) on ``random-annulus`` episodes of 120 s (n = 6) with seeds 20000,
20001, ... (held out from every training seed), once per variant of
:class:`encircle.GuidanceParams`:

- ``rotation_guard`` g [rad]: keeps sigma in (0, pi), no reversals of the sense of rotation;
- ``repulsion_ramp`` w_r [m]: delta_i rises smoothly over the last w_r of the sensing range;
- ``repulsion_bound`` B [m/s]: the repulsive term of S becomes B tanh(term / B).

For each it reports the collision rate at 5 m and at 1 m with Wilson 95 % intervals, the
fraction of episodes that enclose, the median time to enclose, the fraction with rotation
reversals and the effort. It prints the tables and writes them between the markers
``<!-- safety-study:begin -->`` and ``<!-- safety-study:end -->`` of ``docs/safety.md``.

Usage::

    python examples/safety_study.py                   # 1000 episodes per variant, a few minutes
    python examples/safety_study.py --seeds 8 --doc /tmp/safety.md   # a quick run (tests)

Everything is deterministic: re-running regenerates every number.
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

import encircle
from encircle.learning.evaluation import (
    EpisodeRecord,
    load_controller,
    run_episodes,
    wilson_interval,
)

FIRST_SEED = 20000  # held out: training seeds from 0, docs/results.md evaluates 10000-10499
BATCH = 250  # episodes per EnvBatch
DOC = Path(__file__).resolve().parents[1] / "docs" / "safety.md"
BEGIN, END = "<!-- safety-study:begin -->", "<!-- safety-study:end -->"
NEAR_MISS = 1.0  # [m], the second collision radius


@dataclass(frozen=True)
class Variant:
    """One row: a name, the law (``sliding-mode`` or ``no-avoidance``) and its remedies."""

    name: str
    remedies: dict[str, float]
    controller: str = "sliding-mode"


REMEDIES = [
    Variant("paper's law", {}),
    Variant("no repulsion (reference)", {}, "no-avoidance"),
    Variant("guard", {"rotation_guard": 0.1}),
    Variant("ramp 25 m", {"repulsion_ramp": 25.0}),
    Variant("ramp 50 m", {"repulsion_ramp": 50.0}),
    Variant("bound 30 m/s", {"repulsion_bound": 30.0}),
    Variant("bound 50 m/s", {"repulsion_bound": 50.0}),
    Variant("guard + ramp", {"rotation_guard": 0.1, "repulsion_ramp": 25.0}),
    Variant("guard + bound (remedied)", {"rotation_guard": 0.1, "repulsion_bound": 50.0}),
    Variant("ramp + bound", {"repulsion_ramp": 25.0, "repulsion_bound": 50.0}),
    Variant(
        "guard + ramp + bound",
        {"rotation_guard": 0.1, "repulsion_ramp": 25.0, "repulsion_bound": 50.0},
    ),
]
# Around the pick: B with the guard on, then the guard angle at B = 50 m/s.
SWEEP = [
    Variant(f"B = {b:g} m/s, g = 0.1 rad", {"rotation_guard": 0.1, "repulsion_bound": b})
    for b in (20.0, 30.0, 40.0, 60.0, 80.0)
] + [
    Variant(f"B = 50 m/s, g = {g:g} rad", {"rotation_guard": g, "repulsion_bound": 50.0})
    for g in (0.05, 0.2, 0.4)
]


@dataclass(frozen=True)
class Row:
    """The measured outcome of one variant."""

    variant: Variant
    records: list[EpisodeRecord]

    def cells(self) -> list[str]:
        n = len(self.records)
        hits = sum(r.collision for r in self.records)
        near = sum(r.min_distance < NEAR_MISS for r in self.records)
        times = [r.time_to_enclose for r in self.records if r.time_to_enclose is not None]
        reversals = sum(r.rotation_reversals > 0 for r in self.records)
        effort = statistics.fmean(r.mean_effort_l1 for r in self.records)
        median = f"{statistics.median(times):.1f}" if times else "-"
        params = ", ".join(f"{k} = {v:g}" for k, v in self.variant.remedies.items()) or "-"
        return [
            self.variant.name,
            params,
            f"{hits}/{n}",
            _rate(hits, n),
            _rate(near, n),
            f"{len(times) / n:.3f}",
            median,
            f"{reversals / n:.3f}",
            f"{effort:.0f}",
        ]


HEADER = [
    "variant",
    "remedies",
    "collisions (5 m)",
    "rate at 5 m [95 % CI]",
    "rate at 1 m [95 % CI]",
    "enclosed",
    "median time to enclose [s]",
    "runs with reversals",
    "effort ∫|a| [m/s]",
]


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k / n:.3f} [{lo:.3f}, {hi:.3f}]"


def table(rows: Sequence[Row]) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r.cells()) + " |" for r in rows]
    return "\n".join(lines)


def run(variants: Sequence[Variant], seeds: list[int], bar: Any) -> list[Row]:
    rows = []
    for v in variants:
        bar.set_postfix_str(v.name)
        params = encircle.GuidanceParams(**v.remedies)
        records = run_episodes(
            load_controller(v.controller),
            seeds,
            params=params,
            batch=BATCH,
            progress=bar.update,
        )
        rows.append(Row(v, records))
    return rows


def render(remedies: list[Row], sweep: list[Row], n: int) -> str:
    return "\n".join(
        [
            BEGIN,
            f"Generated by `python examples/safety_study.py`: {n} `random-annulus` episodes of "
            f"120 s per row (n = 6, seeds {FIRST_SEED}-{FIRST_SEED + n - 1}), collision radius "
            "5 m, enclosed = every |e_i| < 2 m from some time to the end. Effort is the mean over "
            "pursuers of the integral of |a| over the episode.",
            "",
            "**Each remedy alone and combined:**",
            "",
            table(remedies),
            "",
            "**Around the chosen combination:**",
            "",
            table(sweep),
            END,
        ]
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=1000, help="episodes per variant")
    parser.add_argument("--doc", type=Path, default=DOC, help="markdown file to update")
    args = parser.parse_args(argv)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    total = len(seeds) * (len(REMEDIES) + len(SWEEP))
    with tqdm(total=total, unit="episode", file=sys.stderr) as bar:
        remedies = run(REMEDIES, seeds, bar)
        sweep = run(SWEEP, seeds, bar)
    block = render(remedies, sweep, len(seeds))
    print(block)
    text = args.doc.read_text() if args.doc.exists() else f"{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{args.doc} has no {BEGIN} ... {END} block to replace")
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.DOTALL)
    args.doc.write_text(pattern.sub(lambda _: block, text, count=1))
    print(f"wrote {args.doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
