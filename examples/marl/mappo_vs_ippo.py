"""MAPPO against IPPO on ``encircle/random_annulus_6`` (residual control), evaluated by encircle's
evaluator on held-out episodes beside the paper's law and the law without avoidance:

    python examples/marl/mappo_vs_ippo.py --frames 163840 --seeds 0 1 --episodes 500 \\
        --out docs/results/marl-n6.json

Trains one BenchMARL run at a time on one torch thread and one engine thread (seeds
``--seeds``; a training seed s starts environment e from the random stream (s, e)), with
encircle train's shipped PPO settings (64 envs x 64 decisions per collection, minibatches of
1024 frames, 5 epochs, 64x64 Tanh, lr 3e-4: the "encircle train's PPO settings" row of
``benchmarks/training_throughput.py``), then evaluates every policy with
:func:`encircle.learning.evaluation.run_episodes` on the seeds ``--first-seed`` ... (held out: the
streams (k, 0)), collisions only recorded. Prints the markdown table of ``docs/marl.md`` and
writes the reports (with the training wall clock) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from encircle.learning.evaluation import Controller, report, report_markdown, run_episodes
from encircle.marl.benchmarl_task import EncircleTask, controller

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig}
#: encircle train's shipped PPO settings in BenchMARL's terms (frames of 6 decisions).
SETTINGS = {
    "on_policy_n_envs_per_worker": 64,
    "on_policy_collected_frames_per_batch": 4096,
    "on_policy_minibatch_size": 1024,
    "on_policy_n_minibatch_iters": 5,  # epochs
    "lr": 3e-4,
    "evaluation": False,
    "render": False,
    "loggers": ["csv"],
}


def train(algorithm: str, seed: int, frames: int, folder: Path) -> tuple[Experiment, float]:
    """One BenchMARL run of `algorithm` on `frames` frames; returns it and its wall clock [s]."""
    config = ExperimentConfig.get_from_yaml()
    for key, value in {**SETTINGS, "max_n_frames": frames, "save_folder": str(folder)}.items():
        setattr(config, key, value)
    model = MlpConfig.get_from_yaml()
    model.num_cells = [64, 64]
    task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()
    task.config["threads"] = 1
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


def evaluate(ctrl: Controller, seeds: list[int], **settings: Any) -> dict[str, Any]:
    return report(run_episodes(ctrl, seeds, threads=1), **settings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--frames", type=int, default=163_840, help="frames per run (x n decisions)"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--first-seed", type=int, default=20_000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    reports = [evaluate(Controller(law), seeds) for law in ("sliding-mode", "no-avoidance")]
    with tempfile.TemporaryDirectory() as tmp:
        for algorithm in ALGORITHMS:
            for seed in args.seeds:
                experiment, wall = train(algorithm, seed, args.frames, Path(tmp))
                name = f"{algorithm} seed {seed}"
                ctrl = controller(experiment, name)
                decisions = experiment.total_frames * ctrl.policy.n_agents
                reports.append(evaluate(ctrl, seeds, decisions=decisions, wall=wall))
                print(f"{name}: {decisions:,} decisions in {wall:.0f} s", flush=True)
    print(report_markdown(reports))
    if args.out is not None:
        args.out.write_text(
            json.dumps({"command": vars(args), "reports": reports}, indent=1, default=str) + "\n"
        )


if __name__ == "__main__":
    main()
