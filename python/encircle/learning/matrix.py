"""The generalisation matrix of a sweep: every policy and baseline at every held-out swarm size,
with each safety filter (issue 22: does a controller hold at sizes it was not trained at?).

A sweep file asks for it in ``[heldout]``::

    [heldout]
    n_pursuers = [3, 6, 12, 20, 40]      # test sizes; [] (default): no matrix
    safety_filters = ["none", "priority"]  # filters of EnvConfig.safety_filter; [] : the base's

A *cell* is one (test size, filter) pair. Each cell runs every trial's final policy (the
``best`` one is selected on validation episodes at the training size) and every baseline on
the same held-out seeds as the rest of the sweep, on the base experiment's episodes with
``n_pursuers`` and ``safety_filter`` replaced (a policy keeps its own observation and control
settings, as everywhere in evaluation). Trials
and baselines store each cell's result under ``matrix`` in their JSON (:func:`cell_result`
keeps the report and the rates, not the episode records). :func:`summarize` gives, per
(variant, policy, filter) and test size, the mean over training seeds of the collision rate at
the largest radius and of the enclosed fraction with bootstrap 95 % intervals over the seeds
(:mod:`encircle.learning.aggregate`); :func:`tables` and :func:`plot` draw them, the baselines
with Wilson 95 % intervals over the episodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from encircle.tables import markdown_table

__all__ = ["cell_config", "cell_key", "cell_result", "cells", "plot", "summarize", "tables"]


def cells(n_pursuers: Sequence[int], safety_filters: Sequence[str]) -> list[tuple[int, str | None]]:
    """The (test size, filter) pairs of the matrix, sizes outermost (filter None: the base
    experiment's own); none without sizes."""
    filters: list[str | None] = list(safety_filters) or [None]
    return [(n, f) for n in n_pursuers for f in filters]


def cell_key(n: int, safety_filter: str | None) -> str:
    """The name of a cell in the JSON files, e.g. ``n20-priority`` (``n20`` for the base's
    filter)."""
    return f"n{n}" if safety_filter is None else f"n{n}-{safety_filter}"


def cell_config(episodes: Any, n: int, safety_filter: str | None) -> Any:
    """The held-out episodes of a cell: `episodes` (an :class:`encircle.EnvConfig`) with `n`
    pursuers and, unless None, the safety filter `safety_filter`."""
    changes: dict[str, Any] = {"n_pursuers": n}
    if safety_filter is not None:
        changes["safety_filter"] = safety_filter
    return episodes.replace(**changes)


def cell_result(n: int, safety_filter: str | None, result: dict[str, Any]) -> dict[str, Any]:
    """What a trial or baseline stores of one cell: its coordinates, report and rates."""
    return {
        "n_pursuers": n,
        "safety_filter": safety_filter,
        "report": result["report"],
        "rates": result["rates"],
    }


def _scores(cell: dict[str, Any], largest: str) -> tuple[float, float]:
    """(collision rate at the largest radius, enclosed fraction) of a stored cell."""
    return cell["rates"][largest]["rate"], cell["report"]["time_to_enclose"]["enclosed_fraction"]


def summarize(
    plan: dict[str, Any], baselines: dict[str, Any], trials: list[dict[str, Any]], largest: str
) -> dict[str, Any]:
    """The matrix's numbers: ``{"sizes", "rows"}``, one row per (variant, policy, filter) and
    per (baseline, filter), each with per test size the statistics across seeds of the
    collision rate at the radius key `largest` (e.g. ``5m``) and the enclosed fraction (see
    the module docs). Empty without a matrix."""
    from encircle.learning import aggregate

    heldout = plan["heldout"]
    sizes = list(heldout.get("n_pursuers", []))
    if not sizes:
        return {}
    reps = plan["bootstrap_reps"]
    rows = []
    for n_cell, f in cells(sizes, heldout.get("safety_filters", [])):
        key = cell_key(n_cell, f)
        for v in plan["variants"]:
            for which in ("final", "best"):
                runs = [
                    t["matrix"][key][which]
                    for t in trials
                    if t["variant"] == v["name"]
                    and key in t.get("matrix", {})
                    and which in t["matrix"][key]
                ]
                if runs:
                    scores = [_scores(r, largest) for r in runs]
                    stats = aggregate.seed_statistics(
                        {"collision": [s[0] for s in scores], "enclosed": [s[1] for s in scores]},
                        reps=reps,
                    )
                    rows.append(_row(f"{v['name']} ({which})", f, n_cell, stats, runs))
        for name, b in baselines.items():
            cell = b.get("matrix", {}).get(key)
            if cell is not None:
                rows.append(_baseline_row(name, f, n_cell, cell, largest))
    return {"sizes": sizes, "rows": _grouped(rows)}


def _row(
    controller: str, f: str | None, n: int, stats: dict[str, Any], runs: list[dict[str, Any]]
) -> dict[str, Any]:
    medians = [r["report"]["time_to_enclose"]["median"] for r in runs]
    known = [m for m in medians if m is not None]
    return {
        "controller": controller,
        "safety_filter": f,
        "n": n,
        "seeds": len(runs),
        "collision_rate": stats["collision"],
        "enclosed_fraction": stats["enclosed"],
        "time_to_enclose_median": float(np.median(known)) if known else None,
    }


def _baseline_row(
    name: str, f: str | None, n: int, cell: dict[str, Any], largest: str
) -> dict[str, Any]:
    rate = cell["rates"][largest]
    tte = cell["report"]["time_to_enclose"]
    return {
        "controller": name,
        "safety_filter": f,
        "n": n,
        "seeds": 1,
        "collision_rate": {
            "mean": rate["rate"],
            "mean_lo": rate["ci95"][0],
            "mean_hi": rate["ci95"][1],
        },
        "enclosed_fraction": {"mean": tte["enclosed_fraction"]},
        "time_to_enclose_median": tte["median"],
    }


def _grouped(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows merged per (controller, filter), each with its cells by test size."""
    out: dict[tuple[str, str | None], dict[str, Any]] = {}
    for r in rows:
        entry = out.setdefault(
            (r["controller"], r["safety_filter"]),
            {"controller": r["controller"], "safety_filter": r["safety_filter"], "cells": {}},
        )
        entry["cells"][str(r["n"])] = {
            k: r[k]
            for k in ("seeds", "collision_rate", "enclosed_fraction", "time_to_enclose_median")
        }
    return list(out.values())


def _estimate(s: dict[str, float]) -> str:
    if "mean_lo" not in s:
        return f"{s['mean']:.2f}"
    return f"{s['mean']:.3f} [{s['mean_lo']:.3f}, {s['mean_hi']:.3f}]"


def tables(matrix: dict[str, Any], largest: float) -> list[str]:
    """The report's section of the matrix: collision rates, then enclosed fractions, rows per
    controller and filter, columns per test size."""
    if not matrix:
        return []
    sizes = matrix["sizes"]
    heads = ["controller", "filter", *(f"n = {n}" for n in sizes)]

    def rows(what: str) -> list[list[str]]:
        return [
            [
                r["controller"],
                r["safety_filter"] or "(base)",
                *(
                    _estimate(r["cells"][str(n)][what]) if str(n) in r["cells"] else "-"
                    for n in sizes
                ),
            ]
            for r in matrix["rows"]
        ]

    return [
        "## Generalisation matrix",
        "",
        "Every policy and baseline at every held-out size. Policies: the mean over training "
        "seeds with its bootstrap 95 % interval over the seeds; baselines: the rate on the "
        "episodes with its Wilson 95 % interval.",
        "",
        f"### Collision rate at {largest:g} m",
        "",
        markdown_table(heads, rows("collision_rate")),
        "### Enclosed fraction",
        "",
        markdown_table(heads, rows("enclosed_fraction")),
        "![collision rate and enclosed fraction against n](matrix.png)",
        "",
    ]


def plot(matrix: dict[str, Any], path: Any, *, largest: float) -> None:
    """Writes collision rate and enclosed fraction against the test size (one line per
    controller and filter, intervals as bands) as a PNG to `path`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for r in matrix["rows"]:
        ns = [n for n in matrix["sizes"] if str(n) in r["cells"]]
        label = r["controller"] + ("" if r["safety_filter"] is None else f", {r['safety_filter']}")
        for ax, what in zip(axes, ("collision_rate", "enclosed_fraction"), strict=True):
            stats = [r["cells"][str(n)][what] for n in ns]
            (line,) = ax.plot(ns, [s["mean"] for s in stats], marker="o", label=label)
            if all("mean_lo" in s for s in stats):
                ax.fill_between(
                    ns,
                    [s["mean_lo"] for s in stats],
                    [s["mean_hi"] for s in stats],
                    color=line.get_color(),
                    alpha=0.15,
                    linewidth=0,
                )
    axes[0].set_ylabel(f"collision rate at {largest:g} m")
    axes[1].set_ylabel("enclosed fraction")
    for ax in axes:
        ax.set_xscale("log")
        ax.minorticks_off()  # the log axis' own labels (4 x 10^0, ...) would crowd the sizes
        ax.set_xticks(matrix["sizes"], [str(n) for n in matrix["sizes"]])
        ax.set_xlabel("pursuers n")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize="small", loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
