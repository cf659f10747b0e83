"""The observation and action spaces of one pursuer, built in one place for every env class."""

from __future__ import annotations

import numpy as np

from encircle.extras import needed

with needed("encircle.envs.spaces"):
    from gymnasium import spaces

__all__ = ["action_space", "observation_space", "state_space"]


# The bounds of each observation entry (the table of ``help(encircle.parallel_env)``): the
# first eight, then one block of five per listed neighbour. Only e_i / r_d has no bound above
# (a pursuer may fly away), so it gets the largest float32, which keeps the Box finite.
_HEAD_LOW = (-1.0, -1.0, -1.0, 0.0, -1.0, -1.0, 0.0, -1.0)
_HEAD_HIGH = (float(np.finfo(np.float32).max), 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
_NEIGHBOUR_LOW = (0.0, -1.0, -1.0, -1.0, -1.0)
_NEIGHBOUR_HIGH = (1.0, 1.0, 1.0, 1.0, 1.0)
# With ``observe_target_velocity``: the target's velocity in the pursuer's frame / v, clamped.
_TARGET_VELOCITY_LOW = (-1.0, -1.0)
_TARGET_VELOCITY_HIGH = (1.0, 1.0)


def observation_space(obs_dim: int, *, target_velocity: bool = False) -> spaces.Box:
    """Box of shape (obs_dim,), float32, with the bounds of the observation table of
    ``parallel_env``: e_i / r_d in [-1, float32 max], mask entries in [0, 1], the rest in
    [-1, 1]; `target_velocity` says that the last two entries are the target's velocity
    (``observe_target_velocity``)."""
    tail_low, tail_high = (
        (_TARGET_VELOCITY_LOW, _TARGET_VELOCITY_HIGH) if target_velocity else ((), ())
    )
    k = (obs_dim - len(_HEAD_LOW) - len(tail_low)) // len(_NEIGHBOUR_LOW)
    low = np.array(_HEAD_LOW + _NEIGHBOUR_LOW * k + tail_low, dtype=np.float32)
    high = np.array(_HEAD_HIGH + _NEIGHBOUR_HIGH * k + tail_high, dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def action_space() -> spaces.Box:
    """Box(-1, 1, (1,), float32): the normalised lateral acceleration of one pursuer."""
    return spaces.Box(-1.0, 1.0, (1,), np.float32)


def state_space(n_pursuers: int) -> spaces.Box:
    """Box(-inf, inf, (4 n,), float32): the global state of ``parallel_env().state()``."""
    return spaces.Box(-np.inf, np.inf, (4 * n_pursuers,), np.float32)
