"""The encircle PettingZoo ParallelEnv (``encircle_v1``): the page is
:func:`encircle.envs.page.page`, shown by ``help(encircle.parallel_env)``."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from encircle.extras import needed

with needed("encircle.envs.pettingzoo_env"):
    from gymnasium import spaces
    from gymnasium.utils import EzPickle
    from pettingzoo import ParallelEnv

from encircle import _native
from encircle.config import EnvConfig
from encircle.envs.actions import real_actions
from encircle.envs.engine import EngineFront, check_render_mode, engine_snapshot
from encircle.envs.spaces import state_space
from encircle.exceptions import ActionError, RenderWarning, SnapshotError

__all__ = ["EncircleParallelEnv"]

RENDER_FPS = 20

#: The keys of every agent's infos (besides "left" with a schedule): the engine's per-pursuer
#: diagnostics, in the core's table order (``EnvBatch.output_names("info")``).
INFO_OUTPUTS = tuple(_native.EnvBatch.output_names("info"))


class EncircleParallelEnv(ParallelEnv, EzPickle, EngineFront):
    """See ``help(encircle.parallel_env)`` for spaces, reward, termination and arguments."""

    metadata = {  # noqa: RUF012 - PettingZoo reads this class attribute
        "name": "encircle_v1",
        "render_modes": ["human", "rgb_array"],
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self, *, render_mode: str | None = None, config: EnvConfig | None = None, **changes: Any
    ) -> None:
        EzPickle.__init__(self, render_mode=render_mode, config=config, **changes)
        check_render_mode(render_mode, self.metadata["render_modes"], "parallel_env")
        self.render_mode = render_mode
        # Episodes end under the caller's control, so the core never resets by itself.
        space, action = self._open("parallel_env", 1, config, changes, autoreset_mode="disabled")
        n = self._core.n_pursuers
        self.possible_agents = [f"pursuer_{i}" for i in range(n)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._needs_action = [mode != "analytic" for mode in self._core.control]
        # Pursuers join and leave: `agents` changes beyond episode ends, infos carry "left".
        self._scheduled = self._core.has_schedule
        self._actions = np.zeros((1, n))
        c = self._core
        # Row views of the engine's output buffers, which every step and restore writes in
        # place: fetching them once saves attribute look-ups per step.
        self._outputs = (c.obs[0], c.rewards[0], c.terminated[0], c.truncated[0])
        self._info_rows = {name: getattr(c, name)[0] for name in INFO_OUTPUTS}
        self.observation_spaces = dict.fromkeys(self.possible_agents, space)
        self.action_spaces = dict.fromkeys(self.possible_agents, action)
        self.state_space = state_space(n)
        self._renderer: Any = None
        self._extent = 3.0 * self._core.params.radius
        self._window: Any = None
        self._warned_backend = False

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        self._core.reset(seed)
        alive = self._core.alive[0]
        self.agents = [a for a, i in self._index.items() if alive[i]]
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
        observations = {a: obs[self._index[a]] for a in self.agents}
        # The step infos, at the episode's start: the reset cleared what the last decision
        # wrote (nothing applied, nobody near yet) and wrote the law's command.
        values = self._info_values()
        infos = {a: {name: v[self._index[a]] for name, v in values.items()} for a in self.agents}
        if self._scheduled:
            for info in infos.values():
                info["left"] = False
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            # As PettingZoo's converted environments do (SuperSuit's black_death_v3 relies on
            # it); an action means the caller missed the episode's end.
            if any(a is not None for a in actions.values()):
                raise ActionError(
                    f"actions for {sorted(actions)} on a finished episode: call reset() first"
                )
            return {}, {}, {}, {}, {}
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
            if type(action) is np.ndarray and action.shape == (1,):
                # The usual form (a sample of the action space): no conversion needed.
                self._actions[0, i] = action[0]
                continue
            value = real_actions(action, f"the action of {agent!r}")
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
        self._ignored.check(self._actions)
        self._core.step(self._actions)
        outputs: tuple[dict, dict, dict, dict, dict] = ({}, {}, {}, {}, {})
        self._collect(live, outputs)
        # Nobody left but a schedule's joiners to come: the episode goes on without actions
        # until they join (or it ends), and they come in with this step's outputs.
        while not self.agents and self._core.joins_pending(0):
            self._actions.fill(0.0)
            self._core.step(self._actions)
            self._collect(set(), outputs)
        if self.render_mode == "human":
            self.render()
        return outputs

    def _collect(self, live: set[str], outputs: tuple[dict, dict, dict, dict, dict]) -> None:
        """Adds the last core step's outputs of the agents `live` before it, and of the
        schedule's joiners that came in with it, to `outputs`; updates `agents`."""
        # The engine wrote into its buffers without a copy; the observations are copied once
        # here, because the next step overwrites the buffer and a caller may keep them.
        obs_out, *rest = self._outputs
        obs = obs_out.copy()
        rew, term, trunc = (x.tolist() for x in rest)
        values = self._info_values()
        left, agents = None, [a for a in self.agents if a in live]
        if self._scheduled:
            left, alive = self._core.left(0), self._core.alive[0]
            # A joiner comes in alive, or truncated at once when the episode ends with its step.
            agents = [a for a, i in self._index.items() if a in live or alive[i] or trunc[i]]
        observations, rewards, terminations, truncations, infos = outputs
        for agent in agents:
            i = self._index[agent]
            observations[agent] = obs[i]
            rewards[agent] = rew[i]
            terminations[agent] = term[i]
            truncations[agent] = trunc[i]
            infos[agent] = {name: v[i] for name, v in values.items()}
            if left is not None:
                infos[agent]["left"] = left[i]
        self.agents = [a for a in agents if not (terminations[a] or truncations[a])]

    def _info_values(self) -> dict[str, list[Any]]:
        """The per-pursuer infos of the last core call, one list of plain values per output."""
        return {name: row.tolist() for name, row in self._info_rows.items()}

    def state_dict(self) -> dict[str, Any]:
        """The environment mid-episode (see "Snapshots" in the module docstring)."""
        return {"engine": self._core.snapshot(), "extent": self._extent}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Puts the environment into ``state``, from ``state_dict()`` of an environment of the
        same configuration; ``encircle.SnapshotError`` says what does not fit."""
        engine = engine_snapshot(state, "encircle_v1")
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
        config = _native.EnvBatch.from_snapshot(engine_snapshot(state, "encircle_v1")).config
        self.__init__(render_mode=state.get("render_mode"), config=config)  # type: ignore[misc]
        self.load_state_dict(state)

    def state(self) -> np.ndarray:
        """Global state for centralised critics: [x, y, cos chi, sin chi] of every pursuer,
        positions relative to the target over r_d (float32, shape (4 n,), in ``state_space``)."""
        return self._global_state()[0]

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _frame(self) -> np.ndarray:
        from encircle.visual.render import Renderer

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
        present = None
        if self._scheduled:
            n = len(alive)
            present = (np.arange(n) < self._core.entered(0)) & ~np.array(self._core.left(0))
        return self._renderer.draw(
            states[:, :2],
            states[:, 2],
            np.array(self._core.target(0)),
            alive=alive,
            highlight=self._core.collided[0].copy(),
            obstacles=self._core.obstacles(0),
            present=present,
        )

    def _show(self, frame: np.ndarray) -> None:
        """Shows the frame in a matplotlib window; on a non-interactive backend warns once
        (:class:`encircle.RenderWarning`) and shows nothing."""
        import matplotlib
        import matplotlib.pyplot as plt

        backend = matplotlib.get_backend()
        if not backend.lower().startswith(("qt", "tk", "gtk", "wx", "macosx")):
            if not self._warned_backend:
                self._warned_backend = True
                warnings.warn(
                    f'render_mode="human" shows nothing on the non-interactive matplotlib '
                    f"backend {backend!r}: select an interactive one (e.g. MPLBACKEND=TkAgg) "
                    f'or use render_mode="rgb_array"',
                    RenderWarning,
                    stacklevel=3,
                )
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
