"""``gymnasium.make("encircle/Encircle-v0")``: one learning pursuer among pursuers under the law.

A single-agent ``gymnasium.Env`` over the PettingZoo environment (see
``help(encircle.parallel_env)`` for the observation, reward and episode end): pursuer
``learner`` takes the action in the configured ``control`` mode (default ``"residual"``), every
other pursuer is driven by the analytic law. Its episode ends when the learner's does: it is
terminated by a collision (``on_collision`` "terminate" or "end") or when a ``schedule``
removes it (``info["left"]``), and truncated at ``max_time``. Under a schedule the learner is
one of the pursuers present at the reset; the joiners follow the law.

``import encircle`` registers the id (when gymnasium is installed);
``gymnasium.make_vec("encircle/Encircle-v0", num_envs=E)`` vectorises it. The physics runs in
Rust; this class arranges calls to the ParallelEnv.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from encircle.extras import needed

with needed("encircle.envs.gym_env"):
    import gymnasium

from encircle.config import EnvConfig, env_config
from encircle.envs.pettingzoo_env import RENDER_FPS, EncircleParallelEnv
from encircle.exceptions import ConfigError

__all__ = ["EncircleGymEnv"]


class EncircleGymEnv(gymnasium.Env):
    """``EncircleGymEnv(*, learner=0, render_mode=None, config=None, **changes)``: the keywords
    of ``encircle.parallel_env`` (``control`` one mode, the learner's) and ``learner``, the
    index of the learning pursuer."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}  # noqa: RUF012

    def __init__(
        self,
        *,
        learner: int = 0,
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        **changes: Any,
    ) -> None:
        config = env_config("gymnasium.make", config, changes)
        mode = config.control
        if not isinstance(mode, str):
            raise ConfigError(
                f"`control` = {mode!r} is a list; the single-agent environment takes one mode, "
                "the learner's (the others follow the law): 'residual' or 'direct'"
            )
        if mode == "analytic":
            raise ConfigError(
                "`control` = 'analytic' leaves the learner nothing to do; expected 'residual' "
                "or 'direct'"
            )
        # The learner must be there from the reset: a pursuer that joins later has no first
        # observation to return. Joiners and the rest follow the law.
        n, total = config.resolved_scenario.n_pursuers, config.max_num_agents
        if isinstance(learner, bool) or not isinstance(learner, int) or not 0 <= learner < n:
            joiners = total - n
            also = f" (the other {joiners} join later)" if joiners else ""
            raise ConfigError(
                f"`learner` = {learner!r} is not a pursuer present from the start; expected an "
                f"integer in [0, {n}){also}"
            )
        control = ["analytic"] * total
        control[learner] = mode
        self._env = EncircleParallelEnv(
            render_mode=render_mode, config=config.replace(control=control)
        )
        self._agent = self._env.possible_agents[learner]
        self.learner = learner
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(self._agent)
        self.action_space = self._env.action_space(self._agent)

    @property
    def parallel_env(self) -> EncircleParallelEnv:
        """The PettingZoo environment underneath, all pursuers."""
        return self._env

    @property
    def config(self) -> EnvConfig:
        """The configuration (``control``: the learner's mode, ``"analytic"`` for the rest)."""
        return self._env.config

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self._env.reset(seed=seed, options=options)
        return observations[self._agent], infos[self._agent]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observations, rewards, terminations, truncations, infos = self._env.step(
            {self._agent: action}
        )
        a = self._agent
        return observations[a], rewards[a], terminations[a], truncations[a], infos[a]

    def render(self) -> np.ndarray | None:
        return self._env.render()

    def close(self) -> None:
        self._env.close()
