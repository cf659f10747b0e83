"""A SHA-256 digest of the engine's outputs over many configurations, to show that a change to
the hot loop leaves every trajectory bit-identical.

    python benchmarks/bit_digest.py          # prints one hex digest; about 5 s

Run it with the build before and after a change (for instance from a second worktree with its
own virtualenv): equal digests mean equal bits. It covers every built-in scenario under
``Scenario.run`` (up to 90 s each, seed 3, states and metrics) and 400 decisions of
random actions in 3 environments of each of nine ``BatchEnv`` configurations (observations,
rewards and final states): the default, the grid at n = 100, the safety filter, sensing noise
and dropout, actuator lag, the join-leave schedule, obstacles, light metrics and
``on_collision="penalize"``.
"""

from __future__ import annotations

import hashlib

import numpy as np

import encircle

CONFIGS: list[dict[str, object]] = [
    {},
    {"n_pursuers": 100},
    {"n_pursuers": 30, "safety_filter": "reciprocal"},
    {"sensing_range_std": 1.0, "sensing_dropout": 0.2, "n_pursuers": 12},
    {"actuator_tau": 0.3},
    {"scenario": "join-leave"},
    {"scenario": "obstacles"},
    {"metrics": "light", "n_pursuers": 20},
    {"on_collision": "penalize", "n_pursuers": 40},
]


def digest() -> str:
    h = hashlib.sha256()

    def add(array: object) -> None:
        h.update(np.ascontiguousarray(np.asarray(array, dtype=np.float64)).tobytes())

    for name in encircle.Scenario.builtin_names():
        scenario = encircle.Scenario(name)
        traj = scenario.run(duration=min(90.0, scenario.duration), seed=3)
        add(traj.states)
        h.update(repr(sorted(traj.metrics().items())).encode())
    for changes in CONFIGS:
        env = encircle.BatchEnv(3, max_time=100.0, **changes)
        obs, _ = env.reset(seed=11)
        add(obs)
        rng = np.random.default_rng(0)
        for _ in range(400):
            obs, rewards, *_ = env.step(rng.uniform(-0.3, 0.3, size=(3, env.n_pursuers)))
            add(obs)
            add(rewards)
        add(env.core.states())
    return h.hexdigest()


if __name__ == "__main__":
    print(digest())
