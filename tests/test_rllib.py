"""examples/rllib_ppo.py: RLlib's PPO trains one shared policy on the ParallelEnv through
RLlib's PettingZoo wrapper (runs when the rllib extra is installed)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray.rllib")
torch = pytest.importorskip("torch")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "rllib_ppo.py"


def load_example():
    spec = importlib.util.spec_from_file_location("rllib_ppo_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ppo_trains_one_shared_module_on_the_residual_parallel_env() -> None:
    import ray

    example = load_example()
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = example.build_algorithm(
            seed=0,
            env_config={"n_pursuers": 3, "max_time": 4.0},
            train_batch=300,
            minibatch=150,
            epochs=1,
        )
        # The runner's vector of one RLlib wrapper around the ParallelEnv.
        (wrapper,) = (env.unwrapped for env in algo.env_runner.env.envs)
        assert set(wrapper.par_env.core.control) == {"residual"}
        (module_id,) = algo.learner_group.get_weights().keys()
        assert module_id == example.POLICY
        before = algo.learner_group.get_weights()[module_id]
        row = example.summary(algo.train())
        after = algo.learner_group.get_weights()[module_id]
        algo.stop()
    finally:
        ray.shutdown()
    assert row["env_steps"] >= 300
    assert math.isfinite(row["policy_loss"])
    assert math.isfinite(row["episode_return_mean"]), "4 s episodes end within the batch"
    changed = [
        not np.array_equal(np.asarray(before[name]), np.asarray(after[name])) for name in before
    ]
    assert any(changed), "one PPO iteration moves the shared weights"
