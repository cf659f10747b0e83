"""encircle: self-organizing multi-agent target enclosing.

A Rust engine (``encircle._native``) with a Python front. The guidance law of Ranjan, Sinha and
Cao (IEEE TAES 2024), the nearest-colliding-pursuer rule, scenarios and metrics all live in
Rust; this package converts types and arranges calls. Units are SI, angles in radians.

>>> import encircle
>>> traj = encircle.Scenario("paper-join").run(duration=1.0)
>>> traj.states.shape
(101, 6, 3)
"""

from __future__ import annotations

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
    InternalError,
    NonFiniteError,
    OutputError,
    PolicyError,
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
    "EnvConfig",
    "GuidanceParams",
    "InternalError",
    "NonFiniteError",
    "OutputError",
    "PolicyError",
    "ResourceError",
    "Scenario",
    "ScenarioError",
    "ShapeError",
    "SnapshotError",
    "Trajectory",
    "UnknownKeywordError",
    "UnknownOptionError",
    "__version__",
    "encircle_v0",
    "guidance_accel",
    "memory_limit",
    "nearest_colliding",
    "set_memory_limit",
    "simulate",
]


def __getattr__(name: str) -> object:
    # The environments need gymnasium and pettingzoo (the `env` extra); import them on first use
    # so that the engine works without them.
    import importlib

    if name == "encircle_v0":
        return importlib.import_module("encircle.encircle_v0")
    if name == "BatchEnv":
        return importlib.import_module("encircle.batch_env").BatchEnv
    raise AttributeError(f"module 'encircle' has no attribute {name!r}")
