"""``EncircleTorchRLEnv``: E encircle environments of n pursuers as one batched TorchRL ``EnvBase``.

``EncircleTorchRLEnv(num_envs, config=None, *, seed=None, device="cpu", threads=None, **changes)``
takes an :class:`encircle.EnvConfig` and its keywords, as :class:`encircle.BatchEnv` does, and
steps the E environments in one engine call (GIL released). Its ``batch_size`` is ``(E,)`` and
its pursuers form one agent group, ``"agents"`` (``group_map = {"agents": ["pursuer_0", ...]}``):

================================  ============  ==============================================
key                               shape         meaning
================================  ============  ==============================================
``("agents", "observation")``     (E, n, d)     each pursuer's observation (``docs/environment.md``)
``("agents", "action")``          (E, n, 1)     its action in [-1, 1] (control mode as configured)
``("agents", "reward")``          (E, n, 1)     its reward for the decision
``("agents", "done")``, ...       (E, n, 1)     pursuer finished (``terminated`` / ``truncated``);
                                                stays set until its environment restarts
``"done"``, ``"terminated"``,     (E, 1)        environment finished: no pursuer alive and no
``"truncated"``                                 join pending; truncated if any pursuer was
``"state"``                       (E, 4 n)      global state for centralised critics, the
                                                ``state()`` of ``parallel_env``: [x, y, cos chi,
                                                sin chi] per pursuer, positions relative to the
                                                target over r_d
``("episode", name)``             (E,)          at a step that finishes an environment, its
                                                episode's ``collision`` (0/1), ``enclosed``
                                                (0/1: every pursuer within ``enclose_tolerance``),
                                                ``time_to_enclose`` [s] (0 if not enclosed) and
                                                ``min_distance`` [m] (inf if none came near); 0
                                                at every other step
================================  ============  ==============================================

A pursuer that finishes before the rest of its environment (``on_collision="terminate"``, a
leaver of the ``schedule``) keeps ``done`` set, gets reward 0 and its actions are ignored until
the environment restarts; a joiner of the ``schedule`` is not done before it joins, with reward
0 and its actions ignored.

Resets follow TorchRL's convention for batched envs: a step returns the last observation of a
finished environment under ``"next"``, and the next ``reset`` with a ``"_reset"`` mask (which
``step_and_maybe_reset``, ``rollout`` and the collectors pass) restarts exactly those
environments; the engine runs with ``autoreset_mode="disabled"``, so nothing of the finished
episode (its observation, state and metrics) is overwritten before TorchRL has read it.

Seeds: ``seed=`` or ``set_seed(s)`` applies at the next full reset, which then starts
environment e from the random stream (s, e) as ``BatchEnv.reset(seed=s)`` does; partial resets
continue each environment's stream, so a seeded run is the same bits every time.

Copies: an action is read through ``Tensor.numpy()`` without a copy (the engine copies it into
its own buffer). The outputs are clones of the engine's persistent numpy buffers (one memcpy per
key and step, through ``torch.from_numpy`` views made once): the engine overwrites those buffers
at every step, while ``rollout`` and the replay buffers keep the tensors a step returns.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from encircle.extras import needed

with needed("encircle.marl.torchrl_env"):
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase

from encircle import BatchEnv, EnvConfig
from encircle.config import env_config

__all__ = ["EPISODE_METRICS", "GROUP", "EncircleTorchRLEnv"]

#: The one agent group: every pursuer.
GROUP = "agents"
#: The per-episode entries under ``"episode"`` (see the module docs).
EPISODE_METRICS = ("collision", "enclosed", "time_to_enclose", "min_distance")
_DONE_KEYS = ("done", "terminated", "truncated")


class EncircleTorchRLEnv(EnvBase):
    """See the module docstring."""

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        *,
        seed: int | None = None,
        device: Any = "cpu",
        threads: int | None = None,
        **changes: Any,
    ) -> None:
        config = env_config("EncircleTorchRLEnv", config, changes)
        self._batch = BatchEnv(num_envs, config, threads=threads, autoreset_mode="disabled")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        core = self._batch.core
        self.n_agents = core.n_pursuers
        self.agent_names = [f"pursuer_{i}" for i in range(self.n_agents)]
        self.group_map = {GROUP: list(self.agent_names)}
        shape = (num_envs, self.n_agents)
        self._agent_terminated = np.zeros(shape, dtype=bool)
        self._agent_truncated = np.zeros(shape, dtype=bool)
        # Views over the engine's persistent output buffers, made once (see the module docs).
        self._obs = torch.from_numpy(core.obs)
        self._rewards = torch.from_numpy(core.rewards)
        self._seed = seed
        self._make_specs()

    @property
    def batch(self) -> BatchEnv:
        """The :class:`encircle.BatchEnv` underneath (``autoreset_mode="disabled"``)."""
        return self._batch

    @property
    def config(self) -> EnvConfig:
        """The configuration."""
        return self._batch.config

    def _make_specs(self) -> None:
        box = self._batch.single_observation_space
        n, d = self.n_agents, box.shape[0]
        flag = Categorical(n=2, shape=(1,), dtype=torch.bool)
        self.full_observation_spec_unbatched = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Bounded(
                            low=torch.from_numpy(np.broadcast_to(box.low, (n, d)).copy()),
                            high=torch.from_numpy(np.broadcast_to(box.high, (n, d)).copy()),
                            shape=(n, d),
                            dtype=torch.float32,
                        )
                    },
                    shape=(n,),
                ),
                "state": Unbounded(shape=(4 * n,), dtype=torch.float32),
                "episode": Composite(
                    {name: Unbounded(shape=(), dtype=torch.float32) for name in EPISODE_METRICS}
                ),
            }
        )
        self.full_action_spec_unbatched = Composite(
            {
                GROUP: Composite(
                    {"action": Bounded(low=-1.0, high=1.0, shape=(n, 1), dtype=torch.float32)},
                    shape=(n,),
                )
            }
        )
        self.full_reward_spec_unbatched = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(n, 1))}, shape=(n,))}
        )
        self.full_done_spec_unbatched = Composite(
            {
                **{key: flag.clone() for key in _DONE_KEYS},
                GROUP: Composite(
                    {key: flag.clone().expand(n, 1) for key in _DONE_KEYS}, shape=(n,)
                ),
            }
        )

    def _set_seed(self, seed: int | None) -> None:
        self._seed = seed

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None or bool(mask.all()):
            self._batch.reset(seed=self._seed)
            self._seed = None
            self._agent_terminated[:] = False
            self._agent_truncated[:] = False
        else:
            for env in np.flatnonzero(mask.reshape(-1).cpu().numpy()):
                self._batch.reset_env(int(env))
                self._agent_terminated[env] = False
                self._agent_truncated[env] = False
        no_env = np.zeros(self.batch_size[0], dtype=bool)
        return self._outputs(no_env, no_env, with_reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action")).detach()
        self._batch.step(actions.cpu().numpy())
        core = self._batch.core
        self._agent_terminated |= core.terminated
        self._agent_truncated |= core.truncated
        over = ~core.alive.any(axis=1)
        if core.has_schedule:
            for env in np.flatnonzero(over):
                over[env] = not core.joins_pending(int(env))
        truncated = over & self._agent_truncated.any(axis=1)
        return self._outputs(over, truncated, with_reward=True)

    def _outputs(
        self, over: np.ndarray, truncated: np.ndarray, *, with_reward: bool
    ) -> TensorDictBase:
        """The step's (or reset's) tensordict; `over` and `truncated` are per environment."""
        num_envs, n = self.batch_size[0], self.n_agents
        terminated = over & ~truncated
        agent_terminated = torch.from_numpy(self._agent_terminated.copy()).unsqueeze(-1)
        agent_truncated = torch.from_numpy(self._agent_truncated.copy()).unsqueeze(-1)
        agents = {
            "observation": self._obs.clone(),
            "done": agent_terminated | agent_truncated,
            "terminated": agent_terminated,
            "truncated": agent_truncated,
        }
        if with_reward:
            agents["reward"] = self._rewards.clone().unsqueeze(-1)
        out = TensorDict(
            {
                GROUP: TensorDict(agents, batch_size=(num_envs, n)),
                "state": torch.from_numpy(self._batch.state()),
                "episode": self._episode_metrics(over),
                "done": torch.from_numpy(over.copy()).unsqueeze(-1),
                "terminated": torch.from_numpy(terminated).unsqueeze(-1),
                "truncated": torch.from_numpy(truncated.copy()).unsqueeze(-1),
            },
            batch_size=(num_envs,),
        )
        return out if self.device == torch.device("cpu") else out.to(self.device)

    def _episode_metrics(self, over: np.ndarray) -> TensorDict:
        """The ``"episode"`` entries: the summaries of the environments that `over` marks."""
        num_envs = self.batch_size[0]
        values = {name: np.zeros(num_envs, dtype=np.float32) for name in EPISODE_METRICS}
        if over.any():
            summary = self._batch.summaries()
            enclose = summary["time_to_enclose"].astype(np.float64)
            enclosed = ~np.isnan(enclose)
            values["collision"][over] = summary["collision"][over]
            values["enclosed"][over] = enclosed[over]
            values["time_to_enclose"][over] = np.where(enclosed, enclose, 0.0)[over]
            values["min_distance"][over] = summary["min_distance"][over]
        return TensorDict(
            {name: torch.from_numpy(v) for name, v in values.items()}, batch_size=(num_envs,)
        )
