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

import importlib.util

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
    UnknownKeywordError,
    UnknownOptionError,
)

__all__ = [
    "ActionError",
    "BatchEnv",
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


def _register_gymnasium() -> None:
    # By the entry-point string, so that gymnasium.make, not this import, loads the environment
    # and pettingzoo; without the `env` extra there is nothing to register.
    if importlib.util.find_spec("gymnasium") is None:
        return
    from gymnasium.envs.registration import register, registry

    if "encircle/Encircle-v0" not in registry:
        register(id="encircle/Encircle-v0", entry_point="encircle.gym_env:EncircleGymEnv")


_register_gymnasium()
