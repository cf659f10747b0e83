"""A native stable-baselines3 ``VecEnv`` over the batched engine, with parameter sharing.

``EncircleVecEnv(num_envs, **config)`` simulates ``num_envs`` environments of n pursuers and
presents each (environment, pursuer) pair as one SB3 slot, so SB3 sees ``num_envs * n``
environments sharing one policy, the layout SuperSuit's ``pettingzoo_env_to_vec_env`` gives.
Slot k is pursuer ``k % n`` of environment ``k // n``.

Unlike SuperSuit (PettingZoo issue #1126), the infos of a finished slot carry
``terminal_observation`` and ``TimeLimit.truncated`` (truncated and not terminated), so PPO
bootstraps at time limits, plus ``episode`` = {"r": return, "l": length} for SB3's logger.

A pursuer that terminates before the rest of its environment (``on_collision="terminate"``) is
done for SB3 at once; until its environment restarts, its slot shows zero observations and zero
rewards and its actions are ignored (SuperSuit's "black death").

With a ``schedule`` of pursuers joining and leaving, a leaver is done like a collided pursuer
(terminated), and a joiner's slot is such a dead slot until it joins: zero observations and
rewards, actions ignored, not done; from the decision it joins in, its observations and rewards
are real and the slot's SB3 episode (its ``episode`` length counts the decisions it was in)
ends with the pursuer's. An environment restarts only when none of its pursuers is alive and no
join is pending.

:class:`MixedSizeVecEnv` puts one ``EncircleVecEnv`` per swarm size side by side, so that one
policy learns at several sizes in every rollout.

``state_dict()`` / ``load_state_dict(d)`` snapshot the batch mid-episode with the running
returns and lengths of the ``episode`` infos, as :class:`encircle.BatchEnv` does; ``pickle``
and ``copy.deepcopy`` keep the episodes (the render windows are not kept).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from encircle.extras import needed

with needed("encircle.sb3"):
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from encircle.config import EnvConfig
from encircle.envs.actions import real_actions
from encircle.envs.engine import EngineFront, check_render_mode, engine_snapshot
from encircle.exceptions import ConfigError, ShapeError, SnapshotError

__all__ = ["EncircleVecEnv", "MixedSizeVecEnv"]

#: Seed offset between the sizes of a :class:`MixedSizeVecEnv` (2^40: far above any evaluation
#: seed, so a training stream is never an evaluation episode's).
SIZE_SEED_STRIDE = 1 << 40


class _OneObject(VecEnv):
    """SB3's per-slot attribute and method access for a VecEnv whose slots are one object:
    every slot answers with the object's attribute or method."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        result = getattr(self, method_name)(*args, **kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class EncircleVecEnv(_OneObject, EngineFront):
    """``EncircleVecEnv(num_envs, config=None, *, render_mode=None, threads=None, **changes)``:
    an :class:`encircle.EnvConfig` and its keywords, as for ``encircle_v1.parallel_env``;
    ``threads`` as for :class:`encircle.BatchEnv`. Autoreset is always same-step (as SB3
    expects). ``render_mode`` is None or "rgb_array" (SB3 shows "rgb_array" frames itself for
    ``render("human")``)."""

    metadata: ClassVar[dict[str, list[str]]] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        *,
        render_mode: str | None = None,
        threads: int | None = None,
        **changes: Any,
    ) -> None:
        check_render_mode(render_mode, self.metadata["render_modes"], "EncircleVecEnv")
        spaces = self._open(
            "EncircleVecEnv", num_envs, config, changes, threads=threads, autoreset_mode="same-step"
        )
        self.n_pursuers = self._core.n_pursuers
        self.render_mode = render_mode  # read by VecEnv.__init__
        super().__init__(num_envs * self.n_pursuers, *spaces)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._renderers: dict[int, Any] = {}

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        # Forget the seed first: one that the engine refuses must not fail every later reset.
        self._reset_seeds()
        self._core.reset(seed)
        self._reset_options()
        self._returns.fill(0.0)
        self._lengths.fill(0)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._core.obs.reshape(self.num_envs, -1).copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = real_actions(actions, "EncircleVecEnv.step() actions")
        if actions.size != self.num_envs:
            raise ShapeError(
                f"EncircleVecEnv.step() needs {self.num_envs} actions (one per pursuer slot: "
                f"{self.num_envs // self.n_pursuers} envs x {self.n_pursuers}); got shape "
                f"{actions.shape}"
            )
        self._actions = actions.reshape(-1, self.n_pursuers)
        self._ignored.check(self._actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        core = self._core
        alive_before = core.alive.reshape(-1).copy()
        core.step(self._actions)
        obs = core.obs.reshape(self.num_envs, -1).copy()
        rewards = core.rewards.reshape(-1).copy()
        terminated = core.terminated.reshape(-1)
        truncated = core.truncated.reshape(-1)
        dones = (terminated | truncated) & alive_before
        self._returns += rewards
        self._lengths += alive_before
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        reset_envs = core.reset_done
        final = core.final_obs.reshape(self.num_envs, -1)
        for k in np.flatnonzero(dones):
            env_reset = bool(reset_envs[k // self.n_pursuers])
            infos[k] = {
                "terminal_observation": (final[k] if env_reset else obs[k]).copy(),
                "TimeLimit.truncated": bool(truncated[k] and not terminated[k]),
                "episode": {"r": float(self._returns[k]), "l": int(self._lengths[k])},
            }
            if not env_reset:
                obs[k] = 0.0
            self._returns[k] = 0.0
            self._lengths[k] = 0
        # Slots whose pursuer left earlier and whose environment goes on: black death.
        dead = ~core.alive.reshape(-1) & ~dones
        obs[dead] = 0.0
        rewards[dead] = 0.0
        return obs, rewards.astype(np.float32), dones, infos

    def state_dict(self) -> dict[str, Any]:
        """The batch mid-episode: the engine's bytes and the running returns and lengths."""
        return {
            "engine": self._core.snapshot(),
            "returns": self._returns.copy(),
            "lengths": self._lengths.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Puts the batch into ``state`` (from ``state_dict()`` of a batch of the same
        configuration and size); :class:`encircle.SnapshotError` says what does not fit."""
        engine = engine_snapshot(state, "EncircleVecEnv")
        returns = np.asarray(state.get("returns"), dtype=object)
        lengths = np.asarray(state.get("lengths"), dtype=object)
        if returns.shape != self._returns.shape or lengths.shape != self._lengths.shape:
            raise SnapshotError(
                f"EncircleVecEnv.load_state_dict(): returns and lengths must have shape "
                f"{self._returns.shape}, got {returns.shape} and {lengths.shape}"
            )
        if not all(_is_count(x) for x in lengths.flat) or not all(
            _is_finite(x) for x in returns.flat
        ):
            raise SnapshotError(
                "EncircleVecEnv.load_state_dict(): lengths must be integers in [0, 2**63) and "
                "returns finite numbers"
            )
        self._core.restore(engine)
        self._returns[:] = returns
        self._lengths[:] = lengths

    def __getstate__(self) -> dict[str, Any]:
        # The engine pickles its own snapshot; renderers are rebuilt on the next frame.
        return {**self.__dict__, "_renderers": {}}

    def close(self) -> None:
        self._renderers.clear()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per slot: the frame of the slot's environment."""
        states = self._core.states()
        frames = [self._frame(e, states[e]) for e in range(self._core.num_envs)]
        return [frames[k // self.n_pursuers] for k in range(self.num_envs)]

    def _frame(self, env: int, states: np.ndarray) -> np.ndarray:
        from encircle.visual.render import Renderer

        renderer = self._renderers.get(env)
        if renderer is None:
            p = self._core.params
            renderer = Renderer(radius=p.radius, sensing_range=p.sensing_range)
            self._renderers[env] = renderer
        return renderer.draw(
            states[:, :2],
            states[:, 2],
            np.array(self._core.target(env)),
            alive=np.array(self._core.active(env)),
        )


class MixedSizeVecEnv(_OneObject):
    """``MixedSizeVecEnv(num_envs, sizes, config=None, *, threads=None, **changes)``: for each
    swarm size n in ``sizes`` an :class:`EncircleVecEnv` of ``num_envs`` environments of n
    pursuers (the other keywords shared), their slots side by side in that order, so one
    policy learns at every size in each rollout. The observation does not depend on n (k
    neighbour slots), so every slot has the same spaces. Part i is seeded with
    ``seed + i * SIZE_SEED_STRIDE``.

    Why side by side rather than n drawn per episode in ``max_num_agents`` slots with the absent
    ones masked: no slot is ever absent, so no rollout sample, observation or gradient has to be
    masked out, and no simulation or inference is spent on padding; the mix of sizes in a
    rollout is fixed (by ``sizes`` and ``num_envs``) instead of random."""

    def __init__(
        self,
        num_envs: int,
        sizes: Sequence[int],
        config: EnvConfig | None = None,
        *,
        threads: int | None = None,
        **changes: Any,
    ) -> None:
        sizes = list(sizes)
        if not sizes or len(set(sizes)) < len(sizes) or "n_pursuers" in changes:
            raise ConfigError(
                f"MixedSizeVecEnv: sizes = {sizes!r} must be distinct swarm sizes, at least "
                "one, given instead of n_pursuers"
            )
        self.parts = [
            EncircleVecEnv(num_envs, config, threads=threads, n_pursuers=n, **changes)
            for n in sizes
        ]
        self._bounds = np.cumsum([0, *(part.num_envs for part in self.parts)])
        self.render_mode = None  # read by VecEnv.__init__
        first = self.parts[0]
        super().__init__(int(self._bounds[-1]), first.observation_space, first.action_space)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        self._reset_seeds()
        for i, part in enumerate(self.parts):
            part.seed(None if seed is None else seed + i * SIZE_SEED_STRIDE)
        return np.concatenate([part.reset() for part in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        actions = real_actions(actions, "MixedSizeVecEnv.step() actions").reshape(-1)
        if actions.size != self.num_envs:
            raise ShapeError(
                f"MixedSizeVecEnv.step() needs {self.num_envs} actions (one per slot); got "
                f"{actions.size}"
            )
        for part, start, end in zip(self.parts, self._bounds, self._bounds[1:], strict=False):
            part.step_async(actions[start:end])

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        results = [part.step_wait() for part in self.parts]
        obs, rewards, dones = (np.concatenate([r[i] for r in results]) for i in range(3))
        return obs, rewards, dones, [info for r in results for info in r[3]]

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [frame for part in self.parts for frame in part.get_images()]


def _is_count(value: object) -> bool:
    return isinstance(value, int | np.integer) and 0 <= value < 2**63


def _is_finite(value: object) -> bool:
    return isinstance(value, float | int | np.floating | np.integer) and bool(np.isfinite(value))
