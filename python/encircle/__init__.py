"""encircle: self-organizing multi-agent target enclosing.

A Rust engine (``encircle._native``) with a Python front. The guidance law of Ranjan, Sinha and
Cao (IEEE TAES 2024), the nearest-colliding-pursuer rule, scenarios and metrics all live in
Rust; this package converts types and arranges calls. Units are SI, angles in radians.

>>> import encircle
>>> traj = encircle.Scenario("paper-join").run(duration=1.0)
>>> traj.states.shape
(101, 6, 3)

The environments (``pip install "encircle[env]"``): ``encircle.parallel_env()`` (PettingZoo;
``help(encircle.parallel_env)`` is the environment page), ``gymnasium.make("encircle/Encircle-v0")``
(one learning pursuer), ``encircle.BatchEnv`` and ``encircle.sb3.EncircleVecEnv``.

The package in wings: ``encircle.envs`` (the environment fronts), ``encircle.learning``
(experiments, training, policies, evaluation, sweeps; ``help(encircle.experiment)`` and
``help(encircle.sweep)`` show their file schemas), ``encircle.paper`` (the paper study) and
``encircle.visual`` (figures, frames, videos); ``encircle.config`` is the configuration's
front and ``encircle.cli`` the command line.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import types
from typing import Any

from encircle._native import (
    EnvConfig,
    GuidanceParams,
    Scenario,
    Trajectory,
    __version__,
    guidance_accel,
    law_names,
    memory_limit,
    nearest_colliding,
    set_memory_limit,
    simulate,
    unrecoverable_pair,
)
from encircle.exceptions import (
    ActionError,
    ConcurrentUseError,
    ConfigError,
    EncircleError,
    EncircleWarning,
    IgnoredActionWarning,
    InternalError,
    NonFiniteError,
    OutputError,
    PolicyError,
    RenderWarning,
    ResourceError,
    ScenarioError,
    ShapeError,
    SnapshotError,
    UnknownKeywordError,
    UnknownOptionError,
)

__all__ = [
    "ActionError",
    "BatchEnv",
    "ConcurrentUseError",
    "ConfigError",
    "EncircleError",
    "EncircleWarning",
    "EnvConfig",
    "GuidanceParams",
    "IgnoredActionWarning",
    "InternalError",
    "NonFiniteError",
    "OutputError",
    "PolicyError",
    "RenderWarning",
    "ResourceError",
    "Scenario",
    "ScenarioError",
    "ShapeError",
    "SnapshotError",
    "Trajectory",
    "UnknownKeywordError",
    "UnknownOptionError",
    "__version__",
    "encircle_v1",
    "guidance_accel",
    "law_names",
    "memory_limit",
    "nearest_colliding",
    "parallel_env",
    "set_memory_limit",
    "simulate",
    "unrecoverable_pair",
]


# Attributes imported on first use: the environments need gymnasium and pettingzoo (the `env`
# extra), learning needs the `train` extra, and the engine works without either. Each is the
# module or object where the code lives: `help(encircle.experiment)` shows the experiment schema.
_ON_FIRST_USE = {
    "encircle_v1": ("encircle.encircle_v1", None),
    "parallel_env": ("encircle.encircle_v1", "parallel_env"),
    "BatchEnv": ("encircle.envs.batch_env", "BatchEnv"),
    "experiment": ("encircle.learning.experiment", None),
    "sweep": ("encircle.learning.sweep", None),
}


def __getattr__(name: str) -> object:
    if name not in _ON_FIRST_USE:
        raise AttributeError(f"module 'encircle' has no attribute {name!r}")
    module, attribute = _ON_FIRST_USE[name]
    found = importlib.import_module(module)
    return found if attribute is None else getattr(found, attribute)


_GYMNASIUM_ID = "encircle/Encircle-v0"


def _register(registration: Any) -> None:
    # By the entry-point string, so that gymnasium.make, not this import, loads the environment
    # and pettingzoo.
    if _GYMNASIUM_ID not in registration.registry:
        registration.register(id=_GYMNASIUM_ID, entry_point="encircle.envs.gym_env:EncircleGymEnv")


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """Registers the environment when gymnasium is first imported: importing it here would add
    its import time (0.4 s against encircle's 15 ms, measured on a loaded 2-core machine) to
    every ``import encircle``. It stays in ``sys.meta_path`` until gymnasium is executed: a
    package that only probes for gymnasium (``importlib.util.find_spec``, as torchrl does) gets
    a spec that is never run, so the hook must still see the import that follows."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "gymnasium" or self not in sys.meta_path:
            return None
        later = sys.meta_path[sys.meta_path.index(self) + 1 :]
        spec = next((s for f in later if (s := f.find_spec(name, path, target)) is not None), None)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        exec_module = loader.exec_module

        def exec_and_register(module: types.ModuleType) -> None:
            exec_module(module)
            if self in sys.meta_path:
                sys.meta_path.remove(self)
            _register(importlib.import_module("gymnasium.envs.registration"))

        loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


# Without the `env` extra (or with gymnasium blocked) there is nothing to register.
if sys.modules.get("gymnasium") is not None:
    _register(importlib.import_module("gymnasium.envs.registration"))
elif "gymnasium" not in sys.modules and importlib.util.find_spec("gymnasium") is not None:
    sys.meta_path.insert(0, _RegisterOnImport())
