"""BenchMARL's MAPPO, IPPO and MASAC on ``encircle/random_annulus_6`` under residual and direct
control, evaluated by encircle's evaluator on held-out episodes beside the paper's law, the law
without avoidance and committed ``encircle train`` policies:

    python examples/marl/compare.py --algorithms mappo ippo masac --modes residual direct \\
        --seeds 0 1 2 --frames 163840 --episodes 500 \\
        --sb3 docs/results/policies/residual-s4.safetensors \\
        --out docs/results/marl-n6.json --figure docs/figures/marl-curves.png

Trains one BenchMARL run at a time on one torch thread and one engine thread (a training seed s
starts environment e from the random stream (s, e)). Every run collects ``--frames`` frames of
n decisions in collections of 64 envs x 64 decisions. MAPPO and IPPO use encircle train's
shipped PPO settings (minibatches of 1024 frames, 5 epochs: the "encircle train's PPO settings"
row of ``benchmarks/training_throughput.py``); MASAC, off-policy, takes after each collection
20 optimizer steps on 1024 frames sampled from its replay buffer (the same 20 gradient steps
on 1024 frames per collection as the PPO runs). 64x64 Tanh networks and lr 3e-4 for all. A
mode is the task's ``control`` keyword (``residual``: a residual over the paper's law;
``direct``: the action is the control itself).

Every policy is evaluated with :func:`encircle.learning.evaluation.run_episodes` on the seeds
``--first-seed`` ... (held out: the streams (k, 0)), collisions only recorded; an ``--sb3``
policy runs in the environment it was trained in (its own config). The learning curve of a run
is BenchMARL's CSV log of ``collection/encircle/collision_rate`` (the episodes that finished
in each collection, under the stochastic training policy). Prints the markdown table of
``docs/marl.md``; writes the reports, the curves and the wall clocks to ``--out`` after every
run, so an interrupted comparison keeps what finished; ``--report-only`` reprints the tables
and redraws the figure from ``--out``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from encircle.learning.aggregate import seed_statistics
from encircle.learning.evaluation import (
    Controller,
    load_controller,
    report,
    report_markdown,
    run_episodes,
)
from encircle.marl.benchmarl_task import EncircleTask, controller

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}
MODES = ("residual", "direct")
#: One collection: 64 envs x 64 decisions (frames of n pursuer-decisions).
ENVS, FRAMES_PER_BATCH = 64, 4096
SETTINGS = {
    "on_policy_n_envs_per_worker": ENVS,
    "on_policy_collected_frames_per_batch": FRAMES_PER_BATCH,
    "on_policy_minibatch_size": 1024,
    "on_policy_n_minibatch_iters": 5,  # epochs
    "off_policy_n_envs_per_worker": ENVS,
    "off_policy_collected_frames_per_batch": FRAMES_PER_BATCH,
    "off_policy_n_optimizer_steps": 20,
    "off_policy_train_batch_size": 1024,
    "lr": 3e-4,
    "evaluation": False,
    "render": False,
    "loggers": ["csv"],
}
CURVE = "collection_encircle_collision_rate"


def train(algorithm: str, mode: str, seed: int, frames: int, folder: Path) -> tuple[Any, float]:
    """One BenchMARL run of `algorithm` under `mode` control on `frames` frames; returns it and
    its wall clock [s]."""
    config = ExperimentConfig.get_from_yaml()
    for key, value in {**SETTINGS, "max_n_frames": frames, "save_folder": str(folder)}.items():
        setattr(config, key, value)
    model = MlpConfig.get_from_yaml()
    model.num_cells = [64, 64]
    task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()
    task.config.update(threads=1, control=mode)
    start = time.perf_counter()
    experiment = Experiment(
        task=task,
        algorithm_config=ALGORITHMS[algorithm].get_from_yaml(),
        model_config=model,
        critic_model_config=model,
        seed=seed,
        config=config,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # TorchRL's renamed collector
        warnings.filterwarnings("ignore", "No episode terminated this iteration")
        experiment.run()
    return experiment, time.perf_counter() - start


def curve(folder: Path, decisions_per_batch: int) -> dict[str, list[float]]:
    """The run's logged collision rate per collection against the decisions collected so far
    (only the collections in which episodes finished log one)."""
    rows = [
        line.split(",")
        for path in folder.rglob(f"scalars/{CURVE}.csv")
        for line in path.read_text().split()
    ]
    return {
        "decisions": [(int(float(step)) + 1) * decisions_per_batch for step, _ in rows],
        "collision_rate": [float(value) for _, value in rows],
    }


def evaluate(ctrl: Controller, seeds: list[int], **settings: Any) -> dict[str, Any]:
    return report(run_episodes(ctrl, seeds, threads=1), **settings)


def summary(runs: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Across seeds, per algorithm and mode: the mean (and IQM) of the per-seed collision and
    success rates, with bootstrap 95 % intervals over the seeds."""
    scores: dict[str, list[float]] = {}
    for run in runs:
        for metric in ("collision_rate", "success_rate"):
            key = f"{run['algorithm']} {run['mode']} {metric}"
            scores.setdefault(key, []).append(run["report"][metric])
    return seed_statistics(scores)


def seeds_markdown(stats: dict[str, dict[str, float]]) -> str:
    """The across-seed table of :func:`summary`: one row per algorithm and mode."""
    rows = [
        "| algorithm | control | seeds | collision rate, mean [95% CI] "
        "| success rate, mean [95% CI] |",
        "|---|---|---:|---|---|",
    ]
    for key, c in stats.items():
        if key.endswith(" collision_rate"):
            algorithm, mode, _ = key.split()
            s = stats[f"{algorithm} {mode} success_rate"]
            rows.append(
                f"| {algorithm} | {mode} | {c['seeds']} "
                f"| {c['mean']:.3f} [{c['mean_lo']:.3f}, {c['mean_hi']:.3f}] "
                f"| {s['mean']:.3f} [{s['mean_lo']:.3f}, {s['mean_hi']:.3f}] |"
            )
    return "\n".join(rows)


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    """The learning curves: one colour per algorithm, solid residual, dashed direct; each seed
    a thin line, the mean over seeds (each interpolated between its logged collections) a thick
    one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault((run["algorithm"], run["mode"]), []).append(run["curve"])
    for (algorithm, mode), curves in sorted(groups.items()):
        colour, style = f"C{list(ALGORITHMS).index(algorithm)}", "-" if mode == MODES[0] else "--"
        for c in curves:
            ax.plot(c["decisions"], c["collision_rate"], color=colour, ls=style, lw=0.6, alpha=0.4)
        # Seeds log at different collections: the mean of their interpolations on a grid.
        logged = [c for c in curves if c["decisions"]]
        if not logged:
            continue
        grid = np.unique(np.concatenate([c["decisions"] for c in logged]))
        mean = np.mean([np.interp(grid, c["decisions"], c["collision_rate"]) for c in logged], 0)
        label = f"{algorithm} {mode} ({len(curves)} seeds)"
        ax.plot(grid, mean, color=colour, ls=style, lw=2, label=label)
    ax.set_xlabel("pursuer-decisions collected")
    ax.set_ylabel("collision rate of the episodes finished in a collection")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--frames", type=int, default=163_840, help="frames per run (x n decisions)"
    )
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--first-seed", type=int, default=20_000)
    parser.add_argument("--sb3", nargs="*", default=[], help="encircle train policies")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--figure", type=Path)
    parser.add_argument(
        "--report-only", action="store_true", help="print the tables and draw the figure of --out"
    )
    return parser.parse_args()


def main() -> None:
    args = parse()
    if args.report_only:
        saved = json.loads(args.out.read_text())
        show(args, saved["baselines"], saved["runs"])
        return
    torch.set_num_threads(1)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    baselines = [evaluate(Controller(law), seeds) for law in ("sliding-mode", "no-avoidance")]
    baselines += [evaluate(load_controller(path), seeds) for path in args.sb3]
    runs: list[dict[str, Any]] = []
    for algorithm in args.algorithms:
        for mode in args.modes:
            for seed in args.seeds:
                with tempfile.TemporaryDirectory() as tmp:
                    experiment, wall = train(algorithm, mode, seed, args.frames, Path(tmp))
                    name = f"{algorithm} {mode} seed {seed}"
                    ctrl = controller(experiment, name)
                    n = ctrl.policy.n_agents
                    decisions = experiment.total_frames * n
                    runs.append(
                        {
                            "algorithm": algorithm,
                            "mode": mode,
                            "seed": seed,
                            "wall": wall,
                            "curve": curve(Path(tmp), FRAMES_PER_BATCH * n),
                            "report": evaluate(ctrl, seeds, decisions=decisions, wall=wall),
                        }
                    )
                print(f"{name}: {decisions:,} decisions in {wall:.0f} s", flush=True)
                write(args, baselines, runs)
    show(args, baselines, runs)


def show(args: argparse.Namespace, baselines: list[Any], runs: list[dict[str, Any]]) -> None:
    """Prints the per-policy and the across-seed tables; draws the figure."""
    print(report_markdown(baselines + [run["report"] for run in runs]))
    print()
    print(seeds_markdown(summary(runs)))
    if args.figure is not None:
        plot(runs, args.figure)


def write(args: argparse.Namespace, baselines: list[Any], runs: list[dict[str, Any]]) -> None:
    if args.out is not None:
        out = {"command": vars(args), "baselines": baselines, "runs": runs}
        out["across_seeds"] = summary(runs)
        args.out.write_text(json.dumps(out, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
