"""The environment's configuration: :class:`EnvConfig` and how keywords reach it.

Every environment class (``encircle_v1.parallel_env``, :class:`encircle.BatchEnv`,
:class:`encircle.sb3.EncircleVecEnv`), training and evaluation take ``config=EnvConfig(...)``,
the same keywords, or both (the keywords then change the given configuration). The schema,
its defaults, units and rules live once, in the engine; ``EnvConfig.fields()`` lists them.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from typing import Any

from encircle._native import EnvConfig

__all__ = [
    "FILTER_FIELDS",
    "PERTURBATION_FIELDS",
    "EnvConfig",
    "add_arguments",
    "env_config",
    "fields_table",
    "from_arguments",
]

# The keywords of the safety filter, which an evaluation applies to any controller.
FILTER_FIELDS = ("safety_filter", "filter_range", "filter_margin", "filter_gain")
# The keywords of sensing and actuator perturbations (`Scenario.run` takes them too).
PERTURBATION_FIELDS = (
    "sensing_range_std",
    "sensing_bearing_std",
    "sensing_dropout",
    "sensing_delay",
    "actuator_tau",
)

# Keywords whose default is None ("the scenario's"), with the type of their values.
_OPTIONAL_TYPES: dict[str, type] = {
    "n_pursuers": int,
    "dt": float,
    "safety_filter": str,
    "filter_range": float,
    "filter_margin": float,
}
# Keywords that take objects rather than one number or string.
_OBJECTS = ("params", "control", "target_motion", "obstacles", "schedule")
# Keywords that take one of a few names.
_CHOICES = {
    "on_collision": ("terminate", "end", "penalize"),
    "residual_base": ("saturated", "demand"),
    "safety_filter": ("none", "reciprocal", "worst-case"),
    "law": ("sliding-mode", "circular-formation"),
    "metrics": ("full", "light"),
}


def env_config(caller: str, config: EnvConfig | None, changes: dict[str, Any]) -> EnvConfig:
    """``config`` (None: the defaults) with the keywords ``changes`` applied; an unknown or
    invalid keyword raises an error that names ``caller``, the public function it was given to."""
    return EnvConfig._apply(config, caller, changes)


def fields_table() -> str:
    """The schema as a markdown table (keyword, default, unit, meaning), for the docs."""
    rows = ["| keyword | default | unit | meaning |", "|---|---|---|---|"]
    for name, default, unit, doc in EnvConfig.fields():
        shown = getattr(default, "name", default) if name == "scenario" else default
        rows.append(f"| `{name}` | `{shown!r}` | {unit or '-'} | {doc} |")
    return "\n".join(rows)


def add_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    names: Iterable[str] | None = None,
    *,
    exclude: tuple[str, ...] = (),
    types: dict[str, Callable[[str], Any]] | None = None,
) -> None:
    """Adds one ``--keyword`` option per scalar :class:`EnvConfig` keyword in ``names``
    (default: all of them but ``exclude``): ``--n-pursuers``, ``--collision-penalty``, ...,
    each defaulting to None (the schema's default, shown in its help); a switch is
    ``--keyword`` / ``--no-keyword``. ``types`` replaces the parsing of some keywords (such as
    a whole number >= 1)."""
    fields = {name: (default, unit, doc) for name, default, unit, doc in EnvConfig.fields()}
    for name in fields if names is None else names:
        if names is None and (name in _OBJECTS or name in exclude):
            continue
        default, unit, doc = fields[name]
        shown = default.name if name == "scenario" else default
        option = "--" + name.replace("_", "-")
        help_text = f"{doc}{f' [{unit}]' if unit else ''}; default {shown}"
        if isinstance(default, bool):
            parser.add_argument(option, action=argparse.BooleanOptionalAction, help=help_text)
            continue
        kind = _OPTIONAL_TYPES.get(name) or (str if name == "scenario" else type(default))
        parser.add_argument(
            option,
            type=(types or {}).get(name, kind),
            choices=_CHOICES.get(name),
            help=help_text,
        )


def from_arguments(args: argparse.Namespace, names: Iterable[str] | None = None) -> dict[str, Any]:
    """The keywords that :func:`add_arguments` options (of ``names``, default all) set on the
    command line."""
    if names is None:
        names = (name for name, *_ in EnvConfig.fields() if name not in _OBJECTS)
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
