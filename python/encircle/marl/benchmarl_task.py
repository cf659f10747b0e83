"""The BenchMARL task family ``encircle/...``: encircle's batched TorchRL env for BenchMARL's
algorithms (MAPPO, IPPO, MASAC, ISAC, MADDPG, IDDPG: the continuous-action ones).

Each task is a YAML file of :class:`encircle.EnvConfig` keywords in ``conf/task/encircle/``
next to this module (``random_annulus_6``, ``random_annulus_12``, ``moving_target``,
``obstacles``); its environment is :class:`encircle.marl.torchrl_env.EncircleTorchRLEnv` with
those keywords, so every keyword is checked by the one schema (a typed error names a bad one).
From Python::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from encircle.marl.benchmarl_task import EncircleTask

    task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()   # task.config: the keywords, editable
    mlp = MlpConfig.get_from_yaml()
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), seed=0,
               model_config=mlp, critic_model_config=mlp,
               config=ExperimentConfig.get_from_yaml()).run()

and from the command line ``python -m encircle.marl.run algorithm=mappo
task=encircle/random_annulus_6`` (BenchMARL's ``benchmarl/run.py`` with these tasks registered,
:mod:`encircle.marl.run`). BenchMARL's documented route for a new environment puts its files
inside BenchMARL's own package; :func:`register` does the same at run time (the entries of
``benchmarl.environments.task_config_registry``), so nothing is copied into site-packages.

The MAPPO critic reads the env's ``"state"`` (:meth:`EncircleTaskClass.state_spec`). BenchMARL's
collection logs gain ``collection/encircle/collision_rate``, ``.../enclosed_fraction``,
``.../time_to_enclose`` [s] and ``.../min_distance`` [m] over the episodes that finished in the
batch (:meth:`EncircleTaskClass.log_info`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from encircle.extras import needed

with needed("encircle.marl.benchmarl_task"):
    import torch
    import yaml  # a dependency of BenchMARL's Hydra
    from benchmarl.environments import Task, TaskClass, task_config_registry
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
    from torchrl.envs.utils import ExplorationType, set_exploration_type

from encircle.exceptions import ShapeError, UnknownOptionError
from encircle.learning.evaluation import Controller
from encircle.marl.torchrl_env import GROUP, EncircleTorchRLEnv

__all__ = ["CONF", "BenchmarlPolicy", "EncircleTask", "EncircleTaskClass", "controller", "register"]

#: The Hydra configuration folder of the tasks (``task/encircle/NAME.yaml``).
CONF = Path(__file__).parent / "conf"
ENV_NAME = "encircle"


def _encircle_env(env: EnvBase) -> EncircleTorchRLEnv:
    """The encircle env under BenchMARL's transforms."""
    while not isinstance(env, EncircleTorchRLEnv):
        env = env.base_env
    return env


class EncircleTaskClass(TaskClass):
    """An ``encircle/...`` task: its ``config`` holds :class:`encircle.EnvConfig` keywords."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise UnknownOptionError(
                f"task encircle/{self.name.lower()} has continuous actions only; "
                "use an algorithm for continuous actions (MAPPO, IPPO, MASAC, ISAC, MADDPG, IDDPG)"
            )
        config = dict(self.config)
        return lambda: EncircleTorchRLEnv(num_envs, seed=seed, device=device, **config)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return _encircle_env(env).batch.core.max_steps

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return _encircle_env(env).group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched
        return Composite({GROUP: spec[GROUP].clone()})

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Episode metrics of the environments that finished in `batch` (none: nothing)."""
        done = batch.get(("next", "done"))[..., 0]
        if not bool(done.any()):
            return {}
        episode = batch.get(("next", "episode"))[done]
        enclosed = episode["enclosed"]
        out = {
            "collision_rate": episode["collision"].mean().item(),
            "enclosed_fraction": enclosed.mean().item(),
            "min_distance": episode["min_distance"].min().item(),
        }
        if bool(enclosed.any()):
            out["time_to_enclose"] = episode["time_to_enclose"][enclosed > 0].mean().item()
        return {f"collection/{ENV_NAME}/{key}": value for key, value in out.items()}


class EncircleTask(Task):
    """The ``encircle/...`` tasks; each member's configuration is ``conf/task/encircle/NAME.yaml``
    (:meth:`get_from_yaml`)."""

    RANDOM_ANNULUS_6 = None
    RANDOM_ANNULUS_12 = None
    MOVING_TARGET = None
    OBSTACLES = None

    @staticmethod
    def associated_class() -> type[EncircleTaskClass]:
        return EncircleTaskClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with the keywords of `path` (default its file in ``conf/task/encircle``)."""
        file = (
            Path(path)
            if path is not None
            else CONF / "task" / ENV_NAME / f"{self.name.lower()}.yaml"
        )
        config = yaml.safe_load(file.read_text()) or {}
        config.pop("defaults", None)
        return self.get_task(config=config)


def register() -> None:
    """Adds the ``encircle/...`` tasks to BenchMARL's registry of task names (what its Hydra
    entry point, :mod:`encircle.marl.run`, looks ``task=`` up in)."""
    for task in EncircleTask:
        task_config_registry[f"{ENV_NAME}/{task.name.lower()}"] = task


class BenchmarlPolicy:
    """The policy of a BenchMARL experiment on an ``encircle/...`` task as the policy of an
    :class:`encircle.learning.evaluation.Controller`: ``act(obs)`` maps an (m, obs_dim) array of
    observations, m a multiple of n (rows environment by environment, as the evaluator gives
    them), to (m, 1) deterministic actions (BenchMARL's evaluation mode: the mean of the
    TanhNormal, within [-1, 1]). The actor of MAPPO and IPPO reads only each pursuer's own
    observation (their critics differ), so it runs decentralised, as the evaluator needs."""

    action_dim = 1

    def __init__(self, experiment: Any, name: str) -> None:
        env = _encircle_env(experiment.test_env)
        self.name = name
        self.n_agents = env.n_agents
        self.obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
        #: The keywords the policy was trained with (an ``EnvConfig.to_dict()``).
        self.env_config = env.config.to_dict()
        self._actor = experiment.policy

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = len(obs)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim or m % self.n_agents:
            raise ShapeError(
                f"policy `{self.name}` takes (m, {self.obs_dim}) observations with m a multiple "
                f"of its {self.n_agents} pursuers; got shape {obs.shape}"
            )
        envs = m // self.n_agents
        observation = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
        agents = TensorDict(
            {"observation": observation.reshape(envs, self.n_agents, self.obs_dim)},
            batch_size=(envs, self.n_agents),
        )
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self._actor(TensorDict({GROUP: agents}, batch_size=(envs,)))
        return out.get((GROUP, "action")).reshape(m, 1).numpy()


def controller(experiment: Any, name: str) -> Controller:
    """A trained BenchMARL experiment as a controller of
    :func:`encircle.learning.evaluation.run_episodes` (``name`` names it in the records)."""
    policy = BenchmarlPolicy(experiment, name)
    return Controller(name, policy, policy.env_config)
