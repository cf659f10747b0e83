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
    memory_limit,
    nearest_colliding,
    set_memory_limit,
    simulate,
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
    "memory_limit",
    "nearest_colliding",
    "parallel_env",
    "set_memory_limit",
    "simulate",
]


def __getattr__(name: str) -> object:
    # The environments need gymnasium and pettingzoo (the `env` extra); import them on first use
    # so that the engine works without them.
    if name == "encircle_v1":
        return importlib.import_module("encircle.encircle_v1")
    if name == "parallel_env":
        return importlib.import_module("encircle.encircle_v1").parallel_env
    if name == "BatchEnv":
        return importlib.import_module("encircle.batch_env").BatchEnv
    raise AttributeError(f"module 'encircle' has no attribute {name!r}")


_GYMNASIUM_ID = "encircle/Encircle-v0"


def _register(registration: Any) -> None:
    # By the entry-point string, so that gymnasium.make, not this import, loads the environment
    # and pettingzoo.
    if _GYMNASIUM_ID not in registration.registry:
        registration.register(id=_GYMNASIUM_ID, entry_point="encircle.gym_env:EncircleGymEnv")


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """Registers the environment when gymnasium is first imported: importing it here would add
    its import time (0.4 s against encircle's 15 ms, measured on a loaded 2-core machine) to
    every ``import encircle``."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)  # by the finders after this one
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        exec_module = loader.exec_module

        def exec_and_register(module: types.ModuleType) -> None:
            exec_module(module)
            _register(importlib.import_module("gymnasium.envs.registration"))

        loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


# Without the `env` extra (or with gymnasium blocked) there is nothing to register.
if sys.modules.get("gymnasium") is not None:
    _register(importlib.import_module("gymnasium.envs.registration"))
elif "gymnasium" not in sys.modules and importlib.util.find_spec("gymnasium") is not None:
    sys.meta_path.insert(0, _RegisterOnImport())
