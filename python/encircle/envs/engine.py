"""What every environment front over the engine opens and shares (:class:`EngineFront`): the
configuration from ``config=`` and keywords, the engine's batch, the check of actions that the
control mode ignores, one pursuer's spaces, and the engine's bytes in a ``state_dict()``."""

from __future__ import annotations

from typing import Any

import numpy as np

from encircle import _native
from encircle.config import EnvConfig, env_config
from encircle.envs.actions import IgnoredActions
from encircle.envs.spaces import action_space, observation_space
from encircle.exceptions import SnapshotError, UnknownOptionError

__all__ = ["EngineFront", "check_render_mode", "engine_snapshot"]


class EngineFront:
    """The base of :class:`encircle.BatchEnv`, the PettingZoo ParallelEnv and the SB3 VecEnv:
    each holds one engine batch, opened by :meth:`_open`."""

    _core: _native.EnvBatch
    _ignored: IgnoredActions

    def _open(
        self, caller: str, num_envs: int, config: EnvConfig | None, changes: dict[str, Any], **run
    ) -> tuple[Any, Any]:
        """Opens the engine on ``config`` with the keywords ``changes`` (errors name
        ``caller``); ``run`` are the batch's ``threads`` and ``autoreset_mode``. Returns one
        pursuer's observation and action spaces."""
        config = env_config(caller, config, changes)
        self._core = _native.EnvBatch(num_envs, config, **run)
        self._ignored = IgnoredActions(self._core.control)
        space = observation_space(
            self._core.obs_dim, target_velocity=config.observe_target_velocity
        )
        return space, action_space()

    @property
    def core(self) -> _native.EnvBatch:
        """The engine's batch underneath."""
        return self._core

    @property
    def config(self) -> EnvConfig:
        """The configuration."""
        return self._core.config

    def _global_state(self) -> np.ndarray:
        """(num_envs, 4 n) float32, the global state of every environment for centralised
        critics: [x, y, cos chi, sin chi] of every pursuer, positions relative to the target
        over r_d (``spaces.state_space``)."""
        core = self._core
        states = core.states()
        targets = np.array([core.target(env) for env in range(core.num_envs)])
        relative = (states[..., :2] - targets[:, None, :]) / core.params.radius
        heading = states[..., 2]
        block = np.concatenate(
            [relative, np.cos(heading)[..., None], np.sin(heading)[..., None]], axis=-1
        )
        return block.reshape(core.num_envs, -1).astype(np.float32)


def engine_snapshot(state: Any, owner: str) -> bytes:
    """The engine's bytes in ``state``, a ``state_dict()`` of ``owner``."""
    engine = state.get("engine") if isinstance(state, dict) else None
    if not isinstance(engine, bytes):
        raise SnapshotError(
            f"{owner}.load_state_dict() needs a dict from {owner}.state_dict() with the engine's "
            f"bytes under 'engine'; got {type(state).__name__}"
        )
    return engine


def check_render_mode(mode: object, modes: list[str], owner: str) -> None:
    """:class:`encircle.UnknownOptionError` unless ``mode`` is None or one of ``modes``."""
    if mode is not None and mode not in modes:
        raise UnknownOptionError(
            f"{owner}: unknown render_mode {mode!r}; expected None or one of: {', '.join(modes)}"
        )
