"""Train one policy shared by every pursuer with RLlib's PPO on the PettingZoo ParallelEnv.

    pip install -e ".[rllib]"
    python examples/rllib_ppo.py --iterations 20 --out out/rllib

RLlib takes :func:`encircle.encircle_v1.parallel_env` through its own PettingZoo wrapper,
``ParallelPettingZooEnv``, with ``control="residual"`` (each pursuer adds a learned correction
to the sliding-mode law). Every pursuer maps to the one RLModule ``shared`` (parameter sharing),
trained by PPO on RLlib's new API stack, sampling in this process. Each iteration prints the
environment steps sampled so far, the mean episode return over the pursuers and the policy loss;
``--out`` saves a checkpoint (a new folder; ``--overwrite`` replaces it). The example of the
project's own training, with evaluation and safe policy files, is ``encircle train``
(``docs/learning.md``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from encircle import atomic, encircle_v1

ENV_NAME = "encircle_v1"
POLICY = "shared"


def make_env(env_config: dict[str, Any]) -> ParallelPettingZooEnv:
    """The residual-control ParallelEnv in RLlib's wrapper; `env_config` holds keywords of
    :func:`encircle.encircle_v1.parallel_env` (``EnvConfig`` fields)."""
    return ParallelPettingZooEnv(encircle_v1.parallel_env(control="residual", **env_config))


def build_algorithm(
    *,
    seed: int = 0,
    env_config: dict[str, Any] | None = None,
    train_batch: int = 4000,
    minibatch: int = 500,
    epochs: int = 5,
) -> Algorithm:
    """PPO with one shared RLModule. `train_batch` and `minibatch` count environment steps
    (one decision of every pursuer, RLlib's default for multi-agent batches) per iteration and
    per gradient step."""
    register_env(ENV_NAME, make_env)
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config=dict(env_config or {}), clip_actions=True)
        .multi_agent(
            policies={POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kwargs: POLICY,
        )
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY: RLModuleSpec()}))
        # Sampling and learning in this process: no Ray workers to start for a small run.
        .env_runners(num_env_runners=0)
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=train_batch, minibatch_size=minibatch, num_epochs=epochs
        )
        .debugging(seed=seed)
    )
    return config.build_algo()


def summary(result: dict[str, Any]) -> dict[str, float]:
    """The headline numbers of one `Algorithm.train()` result."""
    runners, learner = result["env_runners"], result["learners"][POLICY]
    return {
        "env_steps": float(result["num_env_steps_sampled_lifetime"]),
        "episode_return_mean": float(runners.get("episode_return_mean", math.nan)),
        "policy_loss": float(learner["policy_loss"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-time", type=float, help="episode length [s], default EnvConfig's")
    parser.add_argument("--train-batch", type=int, default=4000, help="env steps per iteration")
    parser.add_argument("--minibatch", type=int, default=500, help="env steps per SGD step")
    parser.add_argument("--out", type=Path, help="save a checkpoint into this new folder")
    parser.add_argument(
        "--overwrite", action="store_true", help="replace the output folder if it exists"
    )
    args = parser.parse_args()
    if args.out is not None:
        atomic.check_output_folder(args.out, overwrite=args.overwrite)
    env_config = {} if args.max_time is None else {"max_time": args.max_time}
    algo = build_algorithm(
        seed=args.seed,
        env_config=env_config,
        train_batch=args.train_batch,
        minibatch=args.minibatch,
    )
    for iteration in range(args.iterations):
        row = summary(algo.train())
        print(
            f"iteration {iteration + 1}: {row['env_steps']:.0f} env steps, mean episode return "
            f"{row['episode_return_mean']:.2f}, policy loss {row['policy_loss']:.4f}"
        )
    if args.out is not None:
        with atomic.output_folder(args.out, overwrite=args.overwrite) as staging:
            algo.save_to_path(str(staging.resolve()))
        print(f"wrote {args.out}")
    algo.stop()


if __name__ == "__main__":
    main()
