"""``BatchEnv``: many environments of many pursuers stepped in one call, on numpy arrays.

Every array has a leading (num_envs, n_pursuers) shape. The returned arrays are persistent
buffers that the next ``reset`` or ``step`` overwrites in place (as in EnvPool and PufferLib):
copy what you want to keep. The GIL is released while Rust steps.

Autoreset is declared in ``metadata["autoreset_mode"]``: ``"same-step"`` (default) starts a
finished environment's next episode inside the step that ended it, so ``obs`` already belongs
to the new episode and the last observation of the old one is in ``infos["final_obs"]`` (rows
of environments with ``infos["reset_done"]``); ``"disabled"`` leaves finished environments to
``reset_env``. An environment is finished when none of its pursuers is still alive and no
join of its ``schedule`` is pending (a joiner is not alive until it joins).

Seeds: ``reset(seed=s)`` gives environment e the random stream (s, e), so environment e sees
the same episodes whatever the batch size; ``reset(seed=[s_0, ..., s_{E-1}])`` gives it
(s_e, 0), the stream of a single environment reset with ``seed=s_e``.

Snapshots: ``state_dict()`` returns ``{"engine": bytes}``, everything that determines the
batch's future (every world mid-episode, clocks, random-stream positions, metrics, episode
flags, the last outputs, the configuration; a versioned format), and ``load_state_dict(d)``
puts a batch of the same configuration, size and autoreset mode back into that state, after
which both step to the same bits. ``pickle`` and ``copy.deepcopy`` keep the episodes the same
way. A snapshot that does not fit raises :class:`encircle.SnapshotError` naming what differs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from encircle import _native
from encircle.config import EnvConfig
from encircle.envs.actions import real_actions
from encircle.envs.engine import EngineFront, engine_snapshot

__all__ = ["BatchEnv"]

#: The keys of the infos of ``reset`` and ``step``: every output of the engine that ``step``
#: does not return itself, in the core's table order (``EnvBatch.output_names()``).
INFO_OUTPUTS = tuple(
    name
    for name in _native.EnvBatch.output_names()
    if name not in _native.EnvBatch.output_names("step")
)


class BatchEnv(EngineFront):
    """``BatchEnv(num_envs, config=None, *, threads=None, autoreset_mode=None, **changes)``.

    ``config`` is an :class:`encircle.EnvConfig` (default: the defaults) and ``changes`` its
    keywords; ``threads`` (0 = all cores, the default) and ``autoreset_mode`` (``"same-step"``,
    the default, or ``"disabled"``) say how the batch runs."""

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        *,
        threads: int | None = None,
        autoreset_mode: str | None = None,
        **changes: Any,
    ) -> None:
        self.single_observation_space, self.single_action_space = self._open(
            "BatchEnv", num_envs, config, changes, threads=threads, autoreset_mode=autoreset_mode
        )
        self.metadata = {"autoreset_mode": self._core.autoreset_mode}
        self.num_envs = num_envs
        self.n_pursuers = self._core.n_pursuers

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
            actions = real_actions(actions, "BatchEnv.step() actions")
            if actions.ndim == 3 and actions.shape[2] == 1:
                actions = actions[..., 0]
            self._ignored.check(actions)
        self._core.step(actions)
        c = self._core
        return c.obs, c.rewards, c.terminated, c.truncated, self._infos()

    def state(self) -> np.ndarray:
        """(num_envs, 4 n) float32: the global state of every environment for centralised
        critics, the ParallelEnv's ``state()`` of each."""
        return self._global_state()

    def _infos(self) -> dict[str, Any]:
        c = self._core
        return {name: getattr(c, name) for name in INFO_OUTPUTS}

    def state_dict(self) -> dict[str, Any]:
        """The state of every environment, ``{"engine": bytes}`` (see the module docstring)."""
        return {"engine": self._core.snapshot()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Puts the batch back into ``state`` (from ``state_dict()`` of a batch of the same
        configuration, size and autoreset mode); :class:`encircle.SnapshotError` otherwise."""
        self._core.restore(engine_snapshot(state, "BatchEnv"))

    def summary(self, env: int) -> dict[str, Any]:
        """Episode metrics of environment ``env`` so far (SI units; an unreached minimum
        distance is inf, absent times None)."""
        return self._core.summary(env)

    def summaries(self) -> dict[str, np.ndarray]:
        """Episode metrics of every environment so far: one (num_envs,) array per metric
        (absent times NaN)."""
        return self._core.summaries()
