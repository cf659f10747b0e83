"""The encircle PettingZoo ParallelEnv (``encircle_v0``).

n constant-speed unicycle pursuers (40 m/s by default) must settle on a circle of radius r_d
(100 m) about a stationary target without colliding. Each pursuer is driven by the analytic
sliding-mode law of Ranjan, Sinha & Cao (2024), by that law plus a learned residual
acceleration, or by a learned acceleration alone. The physics, the law, the observations and
the rewards are computed in Rust (``encircle._native.EnvBatch``); this class arranges calls.

| Import | ``from encircle import encircle_v0`` |
|---|---|
| Actions | Continuous |
| Parallel API | Yes |
| Manual control | No |
| Agents | ``agents = ["pursuer_0", ..., "pursuer_{n-1}"]`` |
| Agents count | n (default 6, or the scenario's) |
| Action shape | (1,) |
| Action values | Box(-1, 1, (1,), float32) |
| Observation shape | (8 + 5 k,), k = ``neighbours`` (default 4: 28) |
| Observation values | Box(-inf, inf, float32), normalised |

**Control modes** (``control``, one for all pursuers or a list, one per pursuer):

- ``"analytic"``: the law drives the pursuer; its action is ignored and may be omitted;
- ``"residual"``: a = sat(a_law + action * residual_scale), ``residual_scale`` in m/s^2;
- ``"direct"``: a = action * accel_max.

The law is evaluated at every physics step ``dt``; a learned action is held for ``decision_dt``.

**Observation** of pursuer i, relative information only, as the paper's law uses. The
neighbour block m = 0..k-1 lists the m-th nearest pursuer within r_s in pursuer i's own frame
(x ahead, y to the left; dchi its heading minus i's), nearest first, mask 0 beyond the count:
local traffic beyond the one pursuer the law watches.

| index | meaning | why |
|---|---|---|
| 0 | e_i / r_d, range error | how far from the circle |
| 1-2 | cos sigma_i, sin sigma_i, bearing to the target | direction without the wrap at +-pi |
| 3 | 1 if a nearest colliding pursuer exists, else 0 | the law's delta_i |
| 4 | d_ij / r_s to it | its radial separation |
| 5 | psi_ij / pi to it | its angular spacing |
| 6 | r_ij / r_s to it | its distance |
| 7 | a_law / a_max | the law's command, which a residual corrects |
| 8+5m .. 12+5m | m-th neighbour: mask, x/r_s, y/r_s, cos dchi, sin dchi | local traffic |

**Reward** per pursuer and decision (the engine's ``reward`` module, one term each):
``range_weight * (1 - min(|e_i| / r_d, 1)) - collision_penalty * collided
- effort_weight * mean((a_i / a_max)^2) - proximity_weight * max(0, 1 - d_i / proximity_radius)^2``
with d_i the pursuer's closest approach to any other during the decision. The range term is
positive, so an early exit by collision never pays; the near-miss term is off by default.

**Episode end.** Truncation after ``max_time`` seconds. A collision is any pair closer than
``collision_radius`` (closest approach inside each physics step included); ``on_collision``
decides: ``"terminate"`` the colliding pursuers (they leave ``agents`` and the simulation),
``"end"`` the episode for everyone, or ``"penalize"`` only.

**Arguments** (keyword-only): ``render_mode`` (None, "rgb_array" or "human"), ``config`` (an
``encircle.EnvConfig``), and the keywords of ``EnvConfig``, which change ``config``; unknown
keywords are errors that list these. ``None`` for a keyword means its default.

{ARGUMENTS}

**Infos** per pursuer: ``law_accel`` and ``accel`` [m/s^2] (last physics step), ``saturated``
(the bound a_max limited the controller in the last physics step), ``collided``,
``min_distance`` [m] (closest approach during the decision; inf when no pair came near).

**Snapshots.** ``env.state_dict()`` returns the environment mid-episode as a dict (the
engine's bytes under ``"engine"``: pursuer states, clock, step counters, the agents still in
the episode, the position of the random stream, the metrics accumulators, the last outputs,
the configuration; a versioned format) and ``env.load_state_dict(d)`` puts an environment of
the same configuration back into it: from there both give the same observations, rewards,
terminations, truncations and infos, bit for bit. ``pickle`` and ``copy.deepcopy`` keep the
episode the same way (not, as ``EzPickle`` alone does, a fresh environment). A dict that does
not fit (another configuration, another format version, corrupt bytes) raises
``encircle.SnapshotError`` naming what differs. One environment may be used by one thread at a
time; a call from a second thread during a step raises ``encircle.ConcurrentUseError``.

**Version history**

- v0: initial release. Since encircle 0.2 configured through ``EnvConfig`` (the same keywords),
  with the near-miss term computed (earlier releases accepted ``proximity_weight`` and ignored
  it), a ``saturated`` info, and ``min_distance`` inf when no pair came near.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from encircle.extras import needed

with needed("encircle.parallel_env"):
    from gymnasium import spaces
    from gymnasium.utils import EzPickle
    from pettingzoo import ParallelEnv

from encircle import _native
from encircle.batch_env import engine_snapshot
from encircle.config import EnvConfig, env_config, fields_table
from encircle.exceptions import ActionError, SnapshotError
from encircle.spaces import action_space, observation_space

__doc__ = __doc__.replace("{ARGUMENTS}", fields_table())

__all__ = ["EncircleParallelEnv"]

RENDER_FPS = 20


class EncircleParallelEnv(ParallelEnv, EzPickle):
    """See the module docstring for spaces, reward, termination and arguments."""

    metadata = {  # noqa: RUF012 - PettingZoo reads this class attribute
        "name": "encircle_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self, *, render_mode: str | None = None, config: EnvConfig | None = None, **changes: Any
    ) -> None:
        EzPickle.__init__(self, render_mode=render_mode, config=config, **changes)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; expected None or one of "
                f"{self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        config = env_config("parallel_env", config, changes)
        # Episodes end under the caller's control, so the core never resets by itself.
        self._core = _native.EnvBatch(1, config, autoreset_mode="disabled")
        n = self._core.n_pursuers
        self.possible_agents = [f"pursuer_{i}" for i in range(n)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._needs_action = [mode != "analytic" for mode in self._core.control]
        self._actions = np.zeros((1, n))
        self._renderer: Any = None
        self._extent = 3.0 * self._core.params.radius
        self._window: Any = None

    @functools.cache  # noqa: B019 - the same object for every call, as the API requires
    def observation_space(self, agent: str) -> spaces.Box:
        return observation_space(self._core.obs_dim)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return action_space()

    @property
    def core(self) -> _native.EnvBatch:
        """The native batch of one environment underneath."""
        return self._core

    @property
    def config(self) -> EnvConfig:
        """The configuration."""
        return self._core.config

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self._core.reset(seed)
        self.agents = list(self.possible_agents)
        # Frame the whole episode: the view reaches a little beyond the farthest start.
        states, (tx, ty) = self._core.states()[0], self._core.target(0)
        reach = float(np.hypot(states[:, 0] - tx, states[:, 1] - ty).max())
        extent = max(3.0 * self._core.params.radius, 1.1 * reach)
        if self._renderer is None or self._renderer.extent != extent:
            self._renderer = None
            self._extent = extent
        else:
            self._renderer.reset()
        obs = self._core.obs[0].copy()
        observations = {a: obs[i] for a, i in self._index.items()}
        return observations, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ActionError("step() called on a finished episode: call reset() first")
        self._actions.fill(0.0)
        live = set(self.agents)
        for agent, action in actions.items():
            i = self._index.get(agent)
            if i is None:
                raise ActionError(
                    f"unknown agent {agent!r}; agents are {self.possible_agents[0]!r} ... "
                    f"{self.possible_agents[-1]!r}"
                )
            if agent not in live:
                raise ActionError(f"action for {agent!r}, which is done: act only for env.agents")
            if action is None:
                continue
            value = np.asarray(action, dtype=np.float64)
            if value.size != 1:
                raise ActionError(
                    f"action of {agent!r} has shape {value.shape}; expected (1,) or a scalar"
                )
            self._actions[0, i] = value.reshape(())
        missing = [
            a for a in self.agents if self._needs_action[self._index[a]] and a not in actions
        ]
        if missing:
            raise ActionError(f"no action for {missing}: pursuers under learned control need one")
        self._core.step(self._actions)

        core = self._core
        # The engine wrote into its buffers without a copy; the observations are copied once
        # here, because the next step overwrites the buffer and a caller may keep them.
        obs = core.obs[0].copy()
        rew, term, trunc = (
            core.rewards[0].tolist(),
            core.terminated[0].tolist(),
            core.truncated[0].tolist(),
        )
        coll, dist = core.collided[0].tolist(), core.min_distance[0].tolist()
        accel, law = core.accel[0].tolist(), core.law_accel[0].tolist()
        sat = core.saturated[0].tolist()
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in self.agents:
            i = self._index[agent]
            observations[agent] = obs[i]
            rewards[agent] = rew[i]
            terminations[agent] = term[i]
            truncations[agent] = trunc[i]
            infos[agent] = {
                "law_accel": law[i],
                "accel": accel[i],
                "saturated": sat[i],
                "collided": coll[i],
                "min_distance": dist[i],
            }
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state_dict(self) -> dict[str, Any]:
        """The environment mid-episode (see "Snapshots" in the module docstring)."""
        return {"engine": self._core.snapshot(), "extent": self._extent}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Puts the environment into ``state``, from ``state_dict()`` of an environment of the
        same configuration; ``encircle.SnapshotError`` says what does not fit."""
        engine = engine_snapshot(state, "encircle_v0")
        extent = state.get("extent", self._extent)
        if not isinstance(extent, float) or not extent > 0.0:
            raise SnapshotError(f"state_dict()['extent'] must be a positive float, got {extent!r}")
        self._core.restore(engine)
        # The agents still in the episode are the engine's live pursuers (none before a reset).
        alive = self._core.alive[0]
        self.agents = [a for a in self.possible_agents if alive[self._index[a]]]
        self._extent = extent
        self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        # EzPickle alone would rebuild a fresh, un-reset environment from the arguments.
        return {"render_mode": self.render_mode, **self.state_dict()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # The configuration comes from the snapshot, not from the arguments: a scenario file
        # that changed since would otherwise make a different environment.
        config = _native.EnvBatch.from_snapshot(engine_snapshot(state, "encircle_v0")).config
        self.__init__(render_mode=state.get("render_mode"), config=config)  # type: ignore[misc]
        self.load_state_dict(state)

    def state(self) -> np.ndarray:
        """Global state for centralised critics: [x, y, cos chi, sin chi] of every pursuer,
        positions relative to the target over r_d (float32, shape (4 n,))."""
        states = self._core.states()[0]
        tx, ty = self._core.target(0)
        radius = self._core.params.radius
        out = np.column_stack(
            [
                (states[:, 0] - tx) / radius,
                (states[:, 1] - ty) / radius,
                np.cos(states[:, 2]),
                np.sin(states[:, 2]),
            ]
        )
        return out.astype(np.float32).ravel()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _frame(self) -> np.ndarray:
        from encircle.render import Renderer

        if self._renderer is None:
            p = self._core.params
            self._renderer = Renderer(
                extent=self._extent,
                radius=p.radius,
                sensing_range=p.sensing_range,
                collision_radius=self._core.collision_radius,
            )
        states = self._core.states()[0]
        alive = np.array(self._core.active(0))
        return self._renderer.draw(
            states[:, :2],
            states[:, 2],
            np.array(self._core.target(0)),
            alive=alive,
            highlight=self._core.collided[0].copy(),
        )

    def _show(self, frame: np.ndarray) -> None:
        """Shows the frame in a matplotlib window; a no-op on non-interactive backends."""
        import matplotlib
        import matplotlib.pyplot as plt

        if not matplotlib.get_backend().lower().startswith(("qt", "tk", "gtk", "wx", "macosx")):
            return
        if self._window is None:
            _fig, ax = plt.subplots()
            ax.set_axis_off()
            self._window = ax.imshow(frame)
        else:
            self._window.set_data(frame)
        plt.pause(1.0 / RENDER_FPS)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window.figure)
            self._window = None
