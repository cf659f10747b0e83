"""The priority kind of the safety filter (docs/swarm.md) through the environment."""

from __future__ import annotations

import numpy as np

import encircle
from encircle import EnvConfig

# An orbiter on the circle r_d = 100 m and a pursuer 8 m outside, 0.05 rad behind it, diving
# onto the circle at 0.1 rad (the merge of crates/encircle-core/src/safety/mod.rs's tests).
MERGE = encircle.Scenario.from_toml(
    "[[pursuers]]\nx = 100.0\ny = 0.0\nheading = -1.5707963267948966\n"
    "[[pursuers]]\nx = 107.86505\ny = 5.39775\nheading = -1.6207963267948966\n"
)


def accels(kind: str) -> np.ndarray:
    config = EnvConfig(
        scenario=MERGE,
        control="analytic",
        safety_filter=kind,
        on_collision="penalize",
        max_time=2.0,
    )
    env = encircle._native.EnvBatch(1, config, autoreset_mode="disabled")
    env.reset(seed=0)
    out = []
    for _ in range(env.max_steps):
        env.step(None)
        out.append(env.accel.copy())
    assert not env.summary(0)["collision"]
    return np.array(out)


def test_priority_is_accepted_and_acts():
    assert EnvConfig(safety_filter="priority").safety_filter == "priority"
    reciprocal, priority = accels("reciprocal"), accels("priority")
    assert not np.array_equal(reciprocal, priority)
