"""``BatchEnv``: many environments of many pursuers stepped in one call, on numpy arrays.

Every array has a leading (num_envs, n_pursuers) shape. The returned arrays are persistent
buffers that the next ``reset`` or ``step`` overwrites in place (as in EnvPool and PufferLib):
copy what you want to keep. The GIL is released while Rust steps.

Autoreset is declared in ``metadata["autoreset_mode"]``: ``"same-step"`` (default) starts a
finished environment's next episode inside the step that ended it, so ``obs`` already belongs
to the new episode and the last observation of the old one is in ``infos["final_obs"]`` (rows
of environments with ``infos["reset_done"]``); ``"disabled"`` leaves finished environments to
``reset_env``. An environment is finished when none of its pursuers is still alive.

Seeds: ``reset(seed=s)`` gives environment e the random stream (s, e), so environment e sees
the same episodes whatever the batch size; ``reset(seed=[s_0, ..., s_{E-1}])`` gives it
(s_e, 0), the stream of a single environment reset with ``seed=s_e``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from encircle import _native

__all__ = ["BatchEnv"]


class BatchEnv:
    """``BatchEnv(num_envs, **config)``; ``config`` takes the keywords of
    ``encircle_v0.parallel_env`` (except ``render_mode``) plus ``autoreset_mode`` and
    ``threads`` (0 = all cores)."""

    def __init__(self, num_envs: int, **config: Any) -> None:
        self._core = _native.EnvBatch(num_envs, **config)
        self.metadata = {"autoreset_mode": config.get("autoreset_mode", "same-step")}
        self.num_envs = num_envs
        self.n_pursuers = self._core.n_pursuers
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, (self._core.obs_dim,), np.float32
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    @property
    def core(self) -> _native.EnvBatch:
        return self._core

    def reset(self, seed: int | list[int] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets every environment; returns obs (num_envs, n, obs_dim) and infos."""
        self._core.reset(seed)
        return self._core.obs, self._infos()

    def reset_env(self, env: int, seed: int | None = None) -> None:
        """Resets one environment (``autoreset_mode="disabled"``)."""
        self._core.reset_env(env, seed)

    def step(
        self, actions: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One decision. ``actions``: (num_envs, n) or (num_envs, n, 1) in [-1, 1], or None."""
        if actions is not None:
            actions = np.asarray(actions)
            if actions.ndim == 3 and actions.shape[2] == 1:
                actions = actions[..., 0]
        self._core.step(actions)
        c = self._core
        return c.obs, c.rewards, c.terminated, c.truncated, self._infos()

    def _infos(self) -> dict[str, Any]:
        c = self._core
        return {
            "alive": c.alive,
            "collided": c.collided,
            "min_distance": c.min_distance,
            "accel": c.accel,
            "law_accel": c.law_accel,
            "reset_done": c.reset_done,
            "final_obs": c.final_obs,
        }

    def summary(self, env: int) -> dict[str, Any]:
        """Episode metrics of environment ``env`` so far."""
        return self._core.summary(env)
