"""Training throughput: pursuer-decisions/s of ``encircle train`` against the pipeline a user
would otherwise build, MPE2 ``simple_spread_v3`` -> SuperSuit -> stable-baselines3 PPO.

    python benchmarks/training_throughput.py            # the BENCHMARKS.md run, about 2.5 minutes
    python benchmarks/training_throughput.py --quick    # smoke run, about 20 s
    python benchmarks/training_throughput.py --variant epochs3:ppo.n_epochs=3 \\
        --variant big-batch:ppo.batch_size=24576        # shipped defaults against changes

In one process, alternating (so that a burst of load on this shared machine hits all alike):

- ``encircle``: ``encircle train`` at the shipped defaults
  (``encircle.learning.experiment.Experiment()``, one seed, through
  :func:`encircle.learning.training.run_experiment` as the CLI calls it, periodic evaluation,
  checkpoints and TensorBoard included; no progress bar);
- each ``--variant NAME:KEY=VALUE[,KEY=VALUE...]``: the same with experiment keys changed;
- ``mpe2``: ``mpe2.simple_spread_v3.parallel_env(N=n, continuous_actions=True)`` with n the
  pursuers of the default scenario (6), ``supersuit.pettingzoo_env_to_vec_env_v1``,
  ``supersuit.concat_vec_envs_v1(num_vec_envs = the experiment's num_envs, num_cpus=0,
  base_class="stable_baselines3")`` (``--mpe-cpus`` changes num_cpus), SB3's ``VecMonitor`` (as
  encircle's pipeline has) and SB3 PPO with the arguments of
  :func:`encircle.learning.training.ppo_arguments` (same net_arch, n_steps, batch, epochs, learning
  settings) and the same torch threads (``torch_threads``, and ``update_threads`` in the
  update, through :class:`encircle.learning.training.ThreadedPPO`); no evaluation.

- ``BenchMARL MAPPO ...``: BenchMARL's MAPPO on the ``encircle/random_annulus_6`` task
  (:mod:`encircle.marl.benchmarl_task`, the batched TorchRL env) with no evaluation and no
  loggers, torch threads as encircle's: once at BenchMARL's shipped experiment, algorithm and
  model defaults (10 envs, 6000 frames per collection, 45 epochs of minibatches of 400 frames,
  256x256 MLPs; one collection, about 36k decisions) and once with encircle's shipped PPO
  settings (its num_envs, n_steps, minibatch, epochs, learning rate, 64x64 Tanh, engine
  threads; four collections, about 98k decisions); ``--benchmarl-iters`` sets the collections
  of both, ``--no-benchmarl`` skips them. A BenchMARL frame is one environment's step: n
  decisions.

The wall clock of each run is split by wrapping SB3's methods for the duration of the run:
``env`` is the time inside ``env.step`` as ``collect_rollouts`` calls it (the engine or MPE2,
the VecEnv adapters and VecMonitor), ``inference`` is the rest of ``collect_rollouts`` (policy
forward passes, rollout buffer, callbacks per step, advantages) less ``callbacks``, the
rollout-end callbacks (encircle's periodic evaluation and checkpoints), ``update`` is
``PPO.train()`` and ``other`` the remainder (set-up, the final evaluation, saving, logging).
For BenchMARL, ``env`` is the time inside the env's ``_step`` and ``_reset``, ``inference`` the
rest of BenchMARL's collection timer (policy, TorchRL's step bookkeeping), ``update`` its
training timer (advantages and the PPO minibatches) and ``other`` the remainder.

A run's rate is decisions trained / its wall clock; a decision is one pursuer's (agent's)
action. Each alternative's figure is its best of ``--repeat`` runs. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from run import fmt_rate, machine, table, version  # noqa: E402 - benchmarks/run.py's helpers

#: Experiment keys of ``--quick``: the shipped defaults on a smoke test's budget.
QUICK = {
    "controller.num_envs": 4,
    "ppo.n_steps": 16,
    "ppo.batch_size": 192,
    "evaluation.episodes": 2,
    "evaluation.batch": 2,
    "env.max_time": 10.0,
}
#: BenchMARL experiment keys of ``--quick`` for its defaults row: 60 steps of its 10 envs, two
#: minibatches.
QUICK_BENCHMARL = {"on_policy_collected_frames_per_batch": 600, "on_policy_n_minibatch_iters": 2}
PARTS = ("env", "inference", "update", "callbacks", "other")


class Split:
    """Seconds of one training run spent in each part (see the module docs)."""

    def __init__(self) -> None:
        self.env = self.collect = self.update = self.callbacks = 0.0

    @contextlib.contextmanager
    def timing(self) -> Iterator[Split]:
        """Wraps SB3's ``PPO.collect_rollouts`` and ``PPO.train`` (class attributes, restored
        afterwards); inside ``collect_rollouts`` also the ``step`` of the VecEnv it is given
        and the ``on_rollout_end`` of its callback (instance attributes, removed after)."""
        from stable_baselines3 import PPO

        collect, train = PPO.collect_rollouts, PPO.train
        split = self

        def timed_collect(model: Any, env: Any, callback: Any, *args: Any, **kw: Any) -> Any:
            step, rollout_end = env.step, callback.on_rollout_end

            def timed_step(actions: Any) -> Any:
                start = time.perf_counter()
                try:
                    return step(actions)
                finally:
                    split.env += time.perf_counter() - start

            def timed_rollout_end() -> None:
                start = time.perf_counter()
                try:
                    rollout_end()
                finally:
                    split.callbacks += time.perf_counter() - start

            env.step, callback.on_rollout_end = timed_step, timed_rollout_end
            start = time.perf_counter()
            try:
                return collect(model, env, callback, *args, **kw)
            finally:
                split.collect += time.perf_counter() - start
                del env.step, callback.on_rollout_end

        def timed_train(model: Any) -> None:
            start = time.perf_counter()
            try:
                train(model)
            finally:
                split.update += time.perf_counter() - start

        PPO.collect_rollouts, PPO.train = timed_collect, timed_train  # type: ignore[method-assign]
        try:
            yield self
        finally:
            PPO.collect_rollouts, PPO.train = collect, train  # type: ignore[method-assign]

    def parts(self, wall: float) -> dict[str, float]:
        inference = self.collect - self.env - self.callbacks
        other = wall - self.collect - self.update
        return {
            "env": self.env,
            "inference": inference,
            "update": self.update,
            "callbacks": self.callbacks,
            "other": other,
        }


def run_encircle(exp: Any) -> dict[str, Any]:
    """One ``encircle train`` run of `exp` (its first seed) into a temporary folder."""
    import dataclasses

    from encircle.learning import training

    exp = dataclasses.replace(exp, seeds=exp.seeds[:1])
    split = Split()
    with tempfile.TemporaryDirectory() as tmp, split.timing():
        start = time.perf_counter()
        training.run_experiment(exp, Path(tmp) / "run", progress_bar=False)
        wall = time.perf_counter() - start
        summary = json.loads((Path(tmp) / "run" / "summary.json").read_text())
    return result(summary[0]["timesteps"], wall, split)


def run_mpe(exp: Any, rollouts: int, cpus: int) -> dict[str, Any]:
    """SB3 PPO on MPE2 simple_spread_v3 through SuperSuit with the settings of `exp`."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor

    from encircle.extras import needed
    from encircle.learning import training

    with needed("the MPE2 pipeline of benchmarks/training_throughput.py (or --no-mpe)"):
        import supersuit
        from mpe2 import simple_spread_v3

    threads = torch.get_num_threads()
    torch.set_num_threads(exp.torch_threads)
    split = Split()
    try:
        with split.timing():
            start = time.perf_counter()
            env = simple_spread_v3.parallel_env(N=mpe_agents(exp), continuous_actions=True)
            env = supersuit.pettingzoo_env_to_vec_env_v1(env)
            env = supersuit.concat_vec_envs_v1(
                env, exp.controller.num_envs, num_cpus=cpus, base_class="stable_baselines3"
            )
            with warnings.catch_warnings():
                # SuperSuit's SB3 wrapper has no render_mode; SB3 warns and sets None.
                warnings.filterwarnings("ignore", "The `render_mode` attribute is not defined")
                env = VecMonitor(env)
            # No seed: SB3 would call ConcatVecEnv.seed, which SuperSuit does not have.
            model = training.ThreadedPPO(
                "MlpPolicy",
                env,
                update_threads=exp.update_threads,
                **training.ppo_arguments(exp),
                device="cpu",
                verbose=0,
            )
            total = rollouts * exp.rollout
            model.learn(total)
            wall = time.perf_counter() - start
            env.close()
    finally:
        torch.set_num_threads(threads)
    return result(int(model.num_timesteps), wall, split)


def benchmarl_settings(exp: Any) -> dict[str, dict[str, Any]]:
    """Experiment, model and task changes and collections of each BenchMARL row: BenchMARL's
    defaults, and the PPO settings of `exp` (frames = decisions / n)."""
    n = exp.env.resolved_scenario.n_pursuers
    p, envs = exp.ppo, exp.controller.num_envs
    return {
        "BenchMARL MAPPO (BenchMARL defaults)": {
            "experiment": {},
            "model": {},
            "task": {},
            "collections": 1,
        },
        "BenchMARL MAPPO (encircle train's PPO settings)": {
            "experiment": {
                "on_policy_n_envs_per_worker": envs,
                "on_policy_collected_frames_per_batch": exp.rollout // n,
                "on_policy_minibatch_size": p.batch_size // n,
                "on_policy_n_minibatch_iters": p.n_epochs,
                "lr": p.learning_rate,
                "gamma": p.gamma,
            },
            "model": {"num_cells": list(p.net_arch)},
            "task": {"threads": exp.env_threads},
            "collections": 4,
        },
    }


def benchmarl_rows(args: argparse.Namespace, shipped: Any) -> dict[str, dict[str, Any]]:
    """The BenchMARL rows the command line asks for (none with ``--no-benchmarl``), printed."""
    marl = {} if args.no_benchmarl else benchmarl_settings(shipped)
    if args.quick and marl:
        marl["BenchMARL MAPPO (BenchMARL defaults)"]["experiment"].update(QUICK_BENCHMARL)
    for name, changes in marl.items():
        quick = 1 if args.quick else changes["collections"]
        changes["collections"] = args.benchmarl_iters or quick
        print(f"{name}: changes {changes}")
    return marl


def run_benchmarl(exp: Any, changes: dict[str, Any], iters: int) -> dict[str, Any]:
    """`iters` collections and updates of BenchMARL's MAPPO on encircle/random_annulus_6."""
    import torch

    from encircle.extras import needed

    with needed("the BenchMARL rows of benchmarks/training_throughput.py (or --no-benchmarl)"):
        from benchmarl.algorithms import MappoConfig
        from benchmarl.experiment import Experiment, ExperimentConfig
        from benchmarl.experiment.logger import Logger
        from benchmarl.models import MlpConfig

        from encircle.marl.benchmarl_task import EncircleTask
        from encircle.marl.torchrl_env import EncircleTorchRLEnv

    config = ExperimentConfig.get_from_yaml()
    for key, value in {
        "evaluation": False,
        "render": False,
        "loggers": [],
        **changes["experiment"],
    }.items():
        setattr(config, key, value)
    config.create_json = False
    config.max_n_frames = iters * config.on_policy_collected_frames_per_batch
    model = MlpConfig.get_from_yaml()
    for key, value in changes["model"].items():
        setattr(model, key, value)
    task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()
    task.config.update(changes["task"])
    timers = {"collection": 0.0, "training": 0.0}
    env_seconds = [0.0]

    def timed(method: Any) -> Any:
        def run(self: Any, *args: Any, **kw: Any) -> Any:
            start = time.perf_counter()
            try:
                return method(self, *args, **kw)
            finally:
                env_seconds[0] += time.perf_counter() - start

        return run

    def log(self: Any, values: dict[str, Any], step: int | None = None) -> None:
        for name in timers:
            timers[name] += values.get(f"timers/{name}_time", 0.0)

    saved = EncircleTorchRLEnv._step, EncircleTorchRLEnv._reset, Logger.log
    threads = torch.get_num_threads()
    torch.set_num_threads(exp.torch_threads)
    EncircleTorchRLEnv._step = timed(saved[0])  # type: ignore[method-assign]
    EncircleTorchRLEnv._reset = timed(saved[1])  # type: ignore[method-assign]
    Logger.log = log  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # TorchRL's renamed collector
            # A collection shorter than an episode (480 decisions) has no episode return.
            warnings.filterwarnings("ignore", "No episode terminated this iteration")
            config.save_folder = tmp
            start = time.perf_counter()
            experiment = Experiment(
                task=task,
                algorithm_config=MappoConfig.get_from_yaml(),
                model_config=model,
                critic_model_config=model,
                seed=0,
                config=config,
            )
            experiment.run()
            wall = time.perf_counter() - start
    finally:
        EncircleTorchRLEnv._step, EncircleTorchRLEnv._reset, Logger.log = saved  # type: ignore[method-assign]
        torch.set_num_threads(threads)
    split = Split()
    split.env, split.collect, split.update = (
        env_seconds[0],
        timers["collection"],
        timers["training"],
    )
    return result(experiment.total_frames * mpe_agents(exp), wall, split)


def mpe_agents(exp: Any) -> int:
    return exp.env.resolved_scenario.n_pursuers


def result(decisions: int, wall: float, split: Split) -> dict[str, Any]:
    return {
        "decisions": decisions,
        "wall_seconds": wall,
        "decisions_per_second": decisions / wall,
        "seconds": split.parts(wall),
    }


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    """``NAME:KEY=VALUE[,KEY=VALUE...]``, each VALUE read as in ``encircle train --set``."""
    from encircle.cli import _toml_value

    name, sep, items = text.partition(":")
    if not sep or not name or not items:
        raise SystemExit(f"--variant {text!r} must be NAME:KEY=VALUE[,KEY=VALUE...]")
    changes = {}
    for item in re.split(r",(?![^\[{]*[\]}])", items):  # not the commas of a list or table
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--variant {text!r}: {item!r} must be KEY=VALUE")
        changes[key.strip()] = _toml_value(value.strip())
    return name, changes


def row(name: str, res: dict[str, Any], reference: float | None) -> list[str]:
    wall = res["wall_seconds"]
    parts = res["seconds"]
    share = [f"{parts[p]:.1f} ({100 * parts[p] / wall:.0f}%)" for p in PARTS]
    loop = parts["env"] + parts["inference"] + parts["update"]
    return [
        name,
        f"{res['decisions']:,}",
        f"{wall:.1f}",
        fmt_rate(res["decisions_per_second"]),
        fmt_rate(res["decisions"] / loop),
        *share,
        f"{res['decisions_per_second'] / reference:.2f}x" if reference else "",
    ]


def parse_args() -> argparse.Namespace:
    """The command line (see the module docs)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="tiny budgets, one repeat")
    parser.add_argument("--repeat", type=int, help="runs of each alternative (default 2, quick 1)")
    parser.add_argument(
        "--timesteps", type=int, help="encircle's budget (default: the shipped 1M; quick 1 rollout)"
    )
    parser.add_argument(
        "--mpe-rollouts", type=int, help="rollouts of the MPE2 pipeline (default 1)"
    )
    parser.add_argument("--mpe-cpus", type=int, default=0, help="SuperSuit num_cpus (default 0)")
    parser.add_argument("--no-mpe", action="store_true", help="skip the MPE2 pipeline")
    parser.add_argument(
        "--benchmarl-iters", type=int, help="collections of each BenchMARL row (default 1, 4)"
    )
    parser.add_argument("--no-benchmarl", action="store_true", help="skip the BenchMARL rows")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME:KEY=VALUE,...",
        help="also run encircle with these experiment keys changed; repeatable",
    )
    parser.add_argument("--json", type=Path, help="write the figures here")
    return parser.parse_args()


def main() -> None:
    args = parse_args()

    from encircle.learning.experiment import Experiment

    repeat = args.repeat or (1 if args.quick else 2)
    shipped = Experiment()
    if args.quick:
        # A smoke run: small rollouts; a few evaluation episodes keep the evaluation in it.
        shipped = shipped.with_changes(QUICK)
    timesteps = args.timesteps or (2 * shipped.rollout if args.quick else shipped.timesteps)
    alternatives = {"encircle (shipped defaults)": shipped.with_changes({"timesteps": timesteps})}
    for text in args.variant:
        name, changes = parse_variant(text)
        alternatives[f"encircle {name}"] = alternatives["encircle (shipped defaults)"].with_changes(
            changes
        )
    mpe_rollouts = args.mpe_rollouts or 1
    mpe_name = f"MPE2 simple_spread_v3 N={mpe_agents(shipped)} / SuperSuit / SB3"

    info = machine()
    info["versions"]["supersuit"] = version("supersuit")
    print(f"$ python benchmarks/training_throughput.py {' '.join(sys.argv[1:])}")
    print(f"uptime: {uptime()}")
    print(
        f"machine: {info['nproc']} x {info['cpu']}, Python {info['python']}, torch "
        f"{info['versions']['torch']}, SB3 {info['versions']['stable_baselines3']}\n"
    )
    for name, exp in alternatives.items():
        p = exp.ppo
        print(
            f"{name}: {exp.controller.num_envs} envs x {exp.slots // exp.controller.num_envs} "
            f"pursuers, n_steps {p.n_steps}, batch {p.batch_size}, {p.n_epochs} epochs, "
            f"net {p.net_arch} {p.activation}, torch threads {exp.torch_threads} "
            f"(update {exp.update_threads or exp.torch_threads}), env threads {exp.env_threads}, "
            f"{exp.budget:,} decisions"
        )
    if not args.no_mpe:
        print(
            f"{mpe_name}: num_cpus={args.mpe_cpus}, {shipped.controller.num_envs} envs, "
            f"the shipped PPO settings, {mpe_rollouts} rollouts"
        )

    marl = benchmarl_rows(args, shipped)

    warm_up()
    runs: dict[str, list[dict[str, Any]]] = {}
    for i in range(repeat):
        for name, exp in alternatives.items():
            runs.setdefault(name, []).append(run_encircle(exp))
            report_run(name, i, runs[name][-1])
        if not args.no_mpe:
            runs.setdefault(mpe_name, []).append(run_mpe(shipped, mpe_rollouts, args.mpe_cpus))
            report_run(mpe_name, i, runs[mpe_name][-1])
        for name, changes in marl.items():
            runs.setdefault(name, []).append(
                run_benchmarl(shipped, changes, changes["collections"])
            )
            report_run(name, i, runs[name][-1])

    best = {name: max(rs, key=lambda r: r["decisions_per_second"]) for name, rs in runs.items()}
    reference = best[mpe_name]["decisions_per_second"] if mpe_name in best else None
    header = [
        "pipeline",
        "decisions",
        "wall [s]",
        "decisions/s",
        "loop decisions/s",
        *[f"{p} [s]" for p in PARTS],
        "vs MPE2",
    ]
    print(
        f"\nBest of {repeat} run(s) each; decision = one pursuer's (agent's) action; "
        "loop = env + inference + update only\n"
    )
    print(table(header, [row(name, res, reference) for name, res in best.items()]))
    end = uptime()
    print(f"\nuptime at end: {end}")
    if args.json or not args.quick:
        path = args.json or ROOT / "benchmarks" / "training_throughput.json"
        path.write_text(
            json.dumps(
                {
                    "command": sys.argv,
                    "machine": info,
                    "uptime_start": info["load_average"],
                    "uptime_end": os.getloadavg(),
                    "mpe": {"agents": mpe_agents(shipped), "num_cpus": args.mpe_cpus},
                    "benchmarl": marl,
                    "alternatives": {n: e.to_dict() for n, e in alternatives.items()},
                    "runs": runs,
                    "best": best,
                },
                indent=1,
            )
            + "\n"
        )
        print(f"wrote {path}")


def report_run(name: str, i: int, res: dict[str, Any]) -> None:
    parts = ", ".join(f"{p} {s:.1f}" for p, s in res["seconds"].items())
    print(
        f"  run {i + 1} {name}: {fmt_rate(res['decisions_per_second'])} decisions/s "
        f"({res['decisions']:,} in {res['wall_seconds']:.1f} s: {parts})",
        flush=True,
    )


def warm_up() -> None:
    """A tiny training run, so that no measured run pays the (seconds of) first imports of
    torch, SB3, TensorBoard and the evaluation."""
    from encircle.learning.experiment import Experiment

    run_encircle(Experiment().with_changes({**QUICK, "timesteps": 1}))


def uptime() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


if __name__ == "__main__":
    main()
