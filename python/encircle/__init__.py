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
    GuidanceParams,
    Scenario,
    Trajectory,
    __version__,
    guidance_accel,
    nearest_colliding,
    simulate,
)
from encircle.exceptions import (
    ConfigError,
    EncircleError,
    NonFiniteError,
    ScenarioError,
    ShapeError,
    UnknownOptionError,
)

__all__ = [
    "ConfigError",
    "EncircleError",
    "GuidanceParams",
    "NonFiniteError",
    "Scenario",
    "ScenarioError",
    "ShapeError",
    "Trajectory",
    "UnknownOptionError",
    "__version__",
    "guidance_accel",
    "nearest_colliding",
    "simulate",
]
