"""Compare the sliding-mode law, the no-avoidance law and learned policies on held-out seeds.

    python examples/compare.py --policy docs/results/policies/residual-s0.safetensors \\
        --policy docs/results/policies/direct-s0.safetensors --episodes 500 --seed 10000

Every controller runs the same seeded ``random-annulus`` episodes (120 s, collision radius 5 m).
Writes ``comparison.md`` (the table), ``comparison.json`` (the reports) and three plots: the
collision rate with Wilson 95% intervals, a histogram of the minimum separation and the
empirical CDF of the time to enclose over all episodes (so episodes that never enclose keep it
below 1). The files go into a fresh folder (default ``out/compare``) that appears only once all
of them are written (:func:`encircle.atomic.output_folder`); an existing folder is refused
unless ``--overwrite``, which replaces it whole. Policies are loaded in the safe format of
:mod:`encircle.learning.policy`, without executing anything from the files.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm import tqdm

from encircle import atomic
from encircle.config import env_config
from encircle.exceptions import OutputError
from encircle.learning import evaluation


def _axes() -> tuple[Figure, Axes]:
    fig = Figure(figsize=(6.4, 3.6), dpi=120)
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _save(fig: Figure, path: Path, paths: list[Path]) -> None:
    fig.tight_layout()
    with atomic.replacing(path) as temp:
        fig.savefig(temp)
    paths.append(path)


def plot_comparison(
    reports: list[dict], records: dict[str, list[evaluation.EpisodeRecord]], out: Path
) -> list[Path]:
    """The three comparison figures, written to `out`."""
    names = [r["controller"] for r in reports]
    paths = []

    fig, ax = _axes()
    rates = np.array([r["collision_rate"] for r in reports])
    ci = np.array([r["collision_rate_ci95"] for r in reports])
    ax.bar(names, rates, color="tab:red", alpha=0.7)
    ax.errorbar(names, rates, yerr=[rates - ci[:, 0], ci[:, 1] - rates], fmt="none", c="k")
    ax.set_ylabel("collision rate (episodes)")
    ax.set_ylim(0, 1)
    ax.set_title(f"Collision rate, Wilson 95% interval, {reports[0]['episodes']} episodes")
    _save(fig, out / "collision_rate.png", paths)

    fig, ax = _axes()
    bins = np.logspace(-3, 2.5, 40)
    for name in names:
        dist = np.array([r.min_distance for r in records[name]])
        ax.hist(np.clip(dist, bins[0], bins[-1]), bins=bins, histtype="step", label=name)
    ax.axvline(reports[0]["collision_radius"], c="k", ls="--", label="collision radius")
    ax.set_xscale("log")
    ax.set_xlabel("minimum separation over the episode [m]")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    _save(fig, out / "min_separation.png", paths)

    fig = time_to_enclose_figure(records, reports[0]["max_time"])
    _save(fig, out / "time_to_enclose.png", paths)
    return paths


def time_to_enclose_figure(
    records: dict[str, list[evaluation.EpisodeRecord]], max_time: float
) -> Figure:
    """The empirical CDF of the time to enclose [s] of each controller over all its episodes."""
    fig, ax = _axes()
    for name, recs in records.items():
        # An episode that never encloses counts at t = inf: past every time shown, it keeps
        # the curve below 1, as it keeps the fraction of episodes enclosed below 1.
        times = [math.inf if r.time_to_enclose is None else r.time_to_enclose for r in recs]
        ax.ecdf(times, label=name)
    ax.set_xlabel("time to enclose [s]")
    ax.set_ylabel("fraction of episodes enclosed")
    ax.set_xlim(0, max_time)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        help="a policy saved by encircle.learning.training, NAME.safetensors with NAME.json "
        "(repeat)",
    )
    parser.add_argument(
        "--trust-policy-file",
        action="store_true",
        help="load SB3 .zip policies with stable-baselines3's PPO.load, which unpickles them "
        "and so EXECUTES ANY CODE stored in them; only for files you made yourself",
    )
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=10000, help="first held-out seed")
    parser.add_argument("--max-time", type=float, help="[s], default EnvConfig's")
    parser.add_argument("--collision-radius", type=float, help="[m], default EnvConfig's")
    parser.add_argument("--out", type=Path, default=Path("out/compare"), help="a new output folder")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace the output folder if it exists"
    )
    args = parser.parse_args()
    try:
        # Refused before the episodes run, not after.
        atomic.check_output_folder(args.out, overwrite=args.overwrite)
    except OutputError as err:
        parser.error(str(err))

    seeds = list(range(args.seed, args.seed + args.episodes))
    controllers = [evaluation.load_controller(c) for c in ("sliding-mode", "no-avoidance")]
    controllers += [
        evaluation.load_controller(p, trust=args.trust_policy_file) for p in args.policy
    ]
    episodes = env_config(
        "compare.py", None, {"max_time": args.max_time, "collision_radius": args.collision_radius}
    )
    reports, records = [], {}
    with tqdm(total=len(seeds) * len(controllers), unit="episode") as bar:
        for controller in controllers:
            bar.set_description(controller.name)
            recs = evaluation.run_episodes(controller, seeds, config=episodes, progress=bar.update)
            records[controller.name] = recs
            reports.append(
                evaluation.report(
                    recs,
                    scenario=episodes.scenario.name,
                    first_seed=args.seed,
                    max_time=episodes.max_time,
                    collision_radius=episodes.collision_radius,
                )
            )
    table = evaluation.report_markdown(reports)
    print(table)
    with atomic.output_folder(args.out, overwrite=args.overwrite) as staging:
        atomic.write_text(staging / "comparison.md", table)
        atomic.write_text(staging / "comparison.json", json.dumps(reports, indent=2) + "\n")
        figures = plot_comparison(reports, records, staging)
    for name in ["comparison.md", "comparison.json", *(f.name for f in figures)]:
        print(f"wrote {args.out / name}")


if __name__ == "__main__":
    main()
