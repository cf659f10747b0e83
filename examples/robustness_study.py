"""Robustness study: the law, the remedied law and the committed learned policies under each
perturbation beyond the paper, at three strengths.

Every controller runs the same held-out ``random-annulus`` episodes (n = 6, 120 s, seeds 40000,
40001, ...; training used seeds from 0, the other studies 10000-10499 and 20000-20999) through
:func:`encircle.learning.evaluation.run_episodes`, once unperturbed and once per perturbation
strength:

========================  ==============================================================
perturbation              the keyword and its three strengths
========================  ==============================================================
moving target             ``target_motion`` constant velocity 0.1, 0.2, 0.3 v
evasive target            ``target_motion`` evasive at 0.1, 0.2, 0.3 v, turn rate 0.5 rad/s
obstacles                 ``obstacles``: 1, 2, 4 discs of 10 m crossing at 0.5 v
join and leave            ``schedule``: k pursuers fail at 40 s and k join at 60 s, k = 1, 2, 3
sensing noise             ``sensing_range_std`` 1, 2, 5 m with ``sensing_bearing_std``
                          0.01, 0.02, 0.05 rad
sensing dropout           ``sensing_dropout`` 0.1, 0.3, 0.5
sensing delay             ``sensing_delay`` 5, 10, 25 physics steps (0.05, 0.1, 0.25 s)
actuator lag              ``actuator_tau`` 0.1, 0.3, 1 s
========================  ==============================================================

Per cell it reports the collision rate (pursuer-pursuer, or with an obstacle) with its Wilson
95 % interval over episodes; for the learned controllers, which have several training seeds,
the episodes of all seeds are pooled for that interval and the mean of the per-seed rates gets
a bootstrap 95 % interval over seeds (:func:`encircle.learning.aggregate.seed_statistics`). It also
reports the fraction of episodes that enclose, the median time to enclose, the median tracking
error on a moving target and the median time to re-enclose after a join or leave event.

It writes the tables between the markers ``<!-- robustness-study:begin -->`` and
``<!-- robustness-study:end -->`` of ``docs/robustness.md``, two figures
(``docs/figures/robustness-collisions.png``, ``docs/figures/robustness-enclosed.png``) and the
per-seed counts to ``docs/results/robustness.json``, every file atomically.

Usage::

    python examples/robustness_study.py          # 500 episodes per cell and seed, about an hour
    python examples/robustness_study.py --episodes 4 --max-time 10 --policy-seeds 1 \\
        --out /tmp/robustness                    # a quick run (tests): files under /tmp/robustness

Everything is deterministic: re-running regenerates every number.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

import encircle
from encircle.atomic import write_text
from encircle.learning.aggregate import seed_statistics
from encircle.learning.evaluation import (
    EpisodeRecord,
    load_controller,
    run_episodes,
    wilson_interval,
)

ROOT = Path(__file__).resolve().parents[1]
FIRST_SEED = 40000
BATCH = 250  # episodes per EnvBatch
POLICY_SEEDS = 5  # the committed policies of each kind: docs/results/policies/KIND-s0 .. s4
POLICIES = ROOT / "docs" / "results" / "policies"
BEGIN, END = "<!-- robustness-study:begin -->", "<!-- robustness-study:end -->"


@dataclass(frozen=True)
class Perturbation:
    """One perturbation: a name, what its strength is, and the keywords of each strength."""

    name: str
    unit: str
    strengths: tuple[tuple[str, dict[str, Any]], ...]
    # The per-episode metric this perturbation is about, beyond collisions and enclosing.
    metric: str | None = None


def _moving(kind: str, speeds: Sequence[float], **extra: float) -> tuple:
    return tuple(
        (f"{s:g} v", {"target_motion": {"kind": kind, "speed": s, **extra}}) for s in speeds
    )


def _join_leave(k: int) -> dict[str, Any]:
    return {"schedule": [{"time": 40.0, "leave": k}, {"time": 60.0, "join": k}]}


PERTURBATIONS = (
    Perturbation(
        "moving target",
        "target speed",
        _moving("constant-velocity", (0.1, 0.2, 0.3), heading=0.0),
        "tracking_error",
    ),
    Perturbation(
        "evasive target",
        "target speed",
        _moving("evasive", (0.1, 0.2, 0.3), turn_rate=0.5),
        "tracking_error",
    ),
    Perturbation(
        "obstacles",
        "obstacles",
        tuple(
            (str(c), {"obstacles": {"count": c, "radius": 10.0, "speed": 0.5, "motion": "line"}})
            for c in (1, 2, 4)
        ),
        "obstacle_collisions",
    ),
    Perturbation(
        "join and leave",
        "pursuers leaving, then joining",
        tuple((str(k), _join_leave(k)) for k in (1, 2, 3)),
        "reenclose_times",
    ),
    Perturbation(
        "sensing noise",
        "range std, bearing std",
        tuple(
            (f"{r:g} m, {b:g} rad", {"sensing_range_std": r, "sensing_bearing_std": b})
            for r, b in ((1.0, 0.01), (2.0, 0.02), (5.0, 0.05))
        ),
    ),
    Perturbation(
        "sensing dropout",
        "dropout probability",
        tuple((f"{p:g}", {"sensing_dropout": p}) for p in (0.1, 0.3, 0.5)),
    ),
    Perturbation(
        "sensing delay",
        "delay [physics steps]",
        tuple((str(d), {"sensing_delay": d}) for d in (5, 10, 25)),
    ),
    Perturbation(
        "actuator lag",
        "tau [s]",
        tuple((f"{t:g} s", {"actuator_tau": t}) for t in (0.1, 0.3, 1.0)),
    ),
)


@dataclass(frozen=True)
class Contender:
    """A row family: the law, the remedied law, or a learned controller with one policy file
    per training seed."""

    name: str
    specs: tuple[str, ...]
    changes: dict[str, Any] = field(default_factory=dict)

    @property
    def learned(self) -> bool:
        return len(self.specs) > 1 or self.specs[0].endswith(".safetensors")


def contenders(policy_seeds: int) -> list[Contender]:
    def learned(kind: str) -> Contender:
        paths = [POLICIES / f"{kind}-s{s}.safetensors" for s in range(policy_seeds)]
        return Contender(f"{kind} (PPO, {policy_seeds} seeds)", tuple(str(p) for p in paths))

    return [
        Contender("paper's law", ("sliding-mode",)),
        Contender(
            "remedied law", ("sliding-mode",), {"params": encircle.GuidanceParams.remedied()}
        ),
        learned("residual"),
        learned("direct"),
    ]


@dataclass
class Cell:
    """The outcome of one contender at one strength: per training seed, its episode records."""

    records: list[list[EpisodeRecord]]

    @property
    def pooled(self) -> list[EpisodeRecord]:
        return [r for seed in self.records for r in seed]

    def collisions(self) -> tuple[int, int]:
        pooled = self.pooled
        return sum(_collided(r) for r in pooled), len(pooled)

    def seed_rates(self) -> list[float]:
        return [sum(_collided(r) for r in s) / len(s) for s in self.records]

    def enclosed(self) -> float:
        pooled = self.pooled
        return sum(r.time_to_enclose is not None for r in pooled) / len(pooled)

    def median_time_to_enclose(self) -> float | None:
        times = [r.time_to_enclose for r in self.pooled if r.time_to_enclose is not None]
        return statistics.median(times) if times else None

    def metric(self, name: str | None) -> str:
        """The perturbation's own metric, summarised over the pooled episodes."""
        pooled = self.pooled
        if name == "tracking_error":
            values = [r.tracking_error for r in pooled if r.tracking_error is not None]
            return f"{statistics.median(values):.1f}" if values else "-"
        if name == "obstacle_collisions":
            hit = sum(r.obstacle_collisions > 0 for r in pooled)
            return _rate(hit, len(pooled))
        if name == "reenclose_times":
            times = [t for r in pooled for t in r.reenclose_times]
            never = sum(t is None for t in times)
            found = [t for t in times if t is not None]
            median = f"{statistics.median(found):.1f}" if found else "-"
            return f"{median} ({never}/{len(times)} never)"
        return ""

    def summary(self) -> dict[str, Any]:
        k, n = self.collisions()
        return {
            "episodes_per_seed": [len(s) for s in self.records],
            "collisions_per_seed": [sum(_collided(r) for r in s) for s in self.records],
            "collision_rate": k / n,
            "collision_rate_ci95": list(wilson_interval(k, n)),
            "enclosed_fraction": self.enclosed(),
            "median_time_to_enclose": self.median_time_to_enclose(),
        }


def _collided(r: EpisodeRecord) -> bool:
    return r.collision or r.obstacle_collisions > 0


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k / n:.3f} [{lo:.3f}, {hi:.3f}]"


def run_cell(contender: Contender, seeds: list[int], changes: dict[str, Any], bar: Any) -> Cell:
    """The contender on `seeds`; a learned one splits them over its training seeds, each
    running the same first ``len(seeds) // seeds`` episodes (paired across training seeds)."""
    records = []
    share = seeds[: max(1, len(seeds) // len(contender.specs))]
    for spec in contender.specs:
        records.append(
            run_episodes(
                load_controller(spec),
                share,
                batch=BATCH,
                progress=bar.update,
                **contender.changes,
                **changes,
            )
        )
    return Cell(records)


def cell_row(label: str, contender: Contender, cell: Cell, metric: str | None) -> list[str]:
    k, n = cell.collisions()
    across = "-"
    if contender.learned:
        s = seed_statistics({"rate": cell.seed_rates()})["rate"]
        across = f"{s['mean']:.3f} [{s['mean_lo']:.3f}, {s['mean_hi']:.3f}]"
    median = cell.median_time_to_enclose()
    row = [
        label,
        contender.name,
        _rate(k, n),
        across,
        f"{cell.enclosed():.3f}",
        "-" if median is None else f"{median:.1f}",
    ]
    return row + ([cell.metric(metric)] if metric else [])


METRIC_HEADERS = {
    "tracking_error": "tracking error, median [m]",
    "obstacle_collisions": "obstacle collision rate [95 % CI]",
    "reenclose_times": "time to re-enclose, median [s] (events never re-enclosed)",
}


def table(p: Perturbation, rows: list[list[str]]) -> str:
    header = [
        p.unit,
        "controller",
        "collision rate [95 % CI, episodes]",
        "mean over seeds [95 % CI, seeds]",
        "enclosed",
        "time to enclose, median [s]",
    ]
    if p.metric:
        header.append(METRIC_HEADERS[p.metric])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def plot(
    results: dict[str, dict[str, list[Cell]]],
    names: list[str],
    value: str,
    path: Path,
) -> None:
    """One panel per perturbation: `value` ("collisions" or "enclosed") of each contender
    against the strength (0 = unperturbed), with 95 % intervals for the collision rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from encircle.atomic import replacing

    cols = 4
    rows = math.ceil(len(results) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False)
    for ax, (pname, cells) in zip(axes.flat, results.items(), strict=False):
        p = next(q for q in PERTURBATIONS if q.name == pname)
        xs = list(range(len(p.strengths) + 1))
        for name in names:
            series = cells[name]
            if value == "collisions":
                ks = [c.collisions() for c in series]
                ys = [k / n for k, n in ks]
                cis = [wilson_interval(k, n) for k, n in ks]
                err = [
                    [y - lo for y, (lo, _) in zip(ys, cis, strict=True)],
                    [hi - y for y, (_, hi) in zip(ys, cis, strict=True)],
                ]
                ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=name)
            else:
                ax.plot(xs, [c.enclosed() for c in series], marker="o", label=name)
        ax.set_xticks(xs, ["none"] + [label for label, _ in p.strengths], fontsize="small")
        ax.set_title(pname, fontsize="medium")
        ax.set_xlabel(p.unit, fontsize="small")
        ax.set_ylim(bottom=0.0, top=1.02 if value == "enclosed" else None)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(results) :]:
        ax.set_visible(False)
    axes.flat[0].set_ylabel("collision rate" if value == "collisions" else "enclosed fraction")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(names), fontsize="small")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def render(
    results: dict[str, dict[str, list[Cell]]],
    contenders_: list[Contender],
    args: argparse.Namespace,
    seeds: list[int],
) -> str:
    parts = [
        BEGIN,
        f"Generated by `{command(args)}`: {len(seeds)} `random-annulus` episodes of "
        f"{args.max_time:g} s per cell (n = 6, seeds {seeds[0]}-{seeds[-1]}); a learned "
        f"controller's {args.policy_seeds} training seeds each run the first "
        f"{max(1, len(seeds) // args.policy_seeds)} of them. Collision radius 5 m (a pursuer "
        "pair, or a pursuer and an obstacle's disc); enclosed = every active |e_i| < 2 m "
        "from some time to the end. The learned rows pool the episodes of every training "
        "seed in the per-episode interval; the next column is the mean of the per-seed "
        "rates with a bootstrap interval over seeds. 'none' is the unperturbed run, the "
        "same in every table.",
        "",
        "![collision rates](figures/robustness-collisions.png)",
        "",
        "![enclosed fractions](figures/robustness-enclosed.png)",
    ]
    for p in PERTURBATIONS:
        if p.name not in results:
            continue
        rows = []
        labels = ["none"] + [label for label, _ in p.strengths]
        for i, label in enumerate(labels):
            for c in contenders_:
                rows.append(cell_row(label, c, results[p.name][c.name][i], p.metric))
        parts += ["", f"### {p.name[0].upper()}{p.name[1:]}", "", table(p, rows)]
    parts.append(END)
    return "\n".join(parts)


def command(args: argparse.Namespace) -> str:
    """The command line that regenerates this run."""
    words = ["python examples/robustness_study.py", f"--episodes {args.episodes}"]
    if args.max_time != encircle.EnvConfig().max_time:
        words.append(f"--max-time {args.max_time:g}")
    if args.policy_seeds != POLICY_SEEDS:
        words.append(f"--policy-seeds {args.policy_seeds}")
    if args.perturbations:
        words.append("--perturbations " + " ".join(f'"{p}"' for p in args.perturbations))
    return " ".join(words)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--episodes",
        type=int,
        default=500,
        help="episodes per cell; a learned controller splits them over its training seeds",
    )
    parser.add_argument(
        "--max-time",
        type=float,
        default=encircle.EnvConfig().max_time,
        help="episode length [s], default the schema's",
    )
    parser.add_argument(
        "--policy-seeds",
        type=int,
        default=POLICY_SEEDS,
        help="training seeds of each learned controller",
    )
    parser.add_argument(
        "--perturbations",
        nargs="+",
        choices=[p.name for p in PERTURBATIONS],
        metavar="NAME",
        help="only these (default all): " + ", ".join(p.name for p in PERTURBATIONS),
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write robustness.md, the figures and the JSON into this folder instead of docs/",
    )
    args = parser.parse_args(argv)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.episodes))
    chosen = [
        p for p in PERTURBATIONS if args.perturbations is None or p.name in args.perturbations
    ]
    cs = contenders(args.policy_seeds)
    per_cell = sum(len(c.specs) * max(1, len(seeds) // len(c.specs)) for c in cs)
    total = per_cell * (1 + sum(len(p.strengths) for p in chosen))
    base_changes = {"max_time": args.max_time}
    with tqdm(total=total, unit="episode", file=sys.stderr) as bar:
        bar.set_postfix_str("unperturbed")
        none = {c.name: run_cell(c, seeds, base_changes, bar) for c in cs}
        results: dict[str, dict[str, list[Cell]]] = {}
        for p in chosen:
            results[p.name] = {c.name: [none[c.name]] for c in cs}
            for label, changes in p.strengths:
                bar.set_postfix_str(f"{p.name}: {label}")
                for c in cs:
                    cell = run_cell(c, seeds, {**base_changes, **changes}, bar)
                    results[p.name][c.name].append(cell)
    doc, figures, data = _destinations(args.out)
    names = [c.name for c in cs]
    plot(results, names, "collisions", figures / "robustness-collisions.png")
    plot(results, names, "enclosed", figures / "robustness-enclosed.png")
    block = render(results, cs, args, seeds)
    text = doc.read_text() if doc.exists() else f"# Robustness\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc} has no {BEGIN} ... {END} block to replace")
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.DOTALL)
    write_text(doc, pattern.sub(lambda _: block, text, count=1))
    summary = {
        "episodes": len(seeds),
        "first_seed": seeds[0],
        "max_time": args.max_time,
        "cells": {
            p: {c: [cell.summary() for cell in series] for c, series in per.items()}
            for p, per in results.items()
        },
    }
    write_text(data / "robustness.json", json.dumps(summary, indent=1) + "\n")
    print(block)
    print(f"wrote {doc}, {figures}/robustness-*.png, {data}/robustness.json", file=sys.stderr)
    return 0


def _destinations(out: Path | None) -> tuple[Path, Path, Path]:
    """The markdown file, the figures folder and the data folder."""
    if out is None:
        return ROOT / "docs" / "robustness.md", ROOT / "docs" / "figures", ROOT / "docs" / "results"
    out.mkdir(parents=True, exist_ok=True)
    return out / "robustness.md", out, out


if __name__ == "__main__":
    raise SystemExit(main())
