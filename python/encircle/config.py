"""The environment's configuration: :class:`EnvConfig` and how keywords reach it.

Every environment class (``encircle_v1.parallel_env``, :class:`encircle.BatchEnv`,
:class:`encircle.sb3.EncircleVecEnv`), training and evaluation take ``config=EnvConfig(...)``,
the same keywords, or both (the keywords then change the given configuration). The schema,
its defaults, units and rules live once, in the engine; ``EnvConfig.fields()`` lists them.
"""

from __future__ import annotations

import argparse
from typing import Any

from encircle._native import EnvConfig

__all__ = ["EnvConfig", "add_arguments", "env_config", "fields_table", "from_arguments"]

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
    "safety_filter": ("none", "reciprocal", "worst-case", "priority"),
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


def add_arguments(parser: argparse.ArgumentParser, *, exclude: tuple[str, ...] = ()) -> None:
    """Adds one ``--keyword`` option per scalar :class:`EnvConfig` keyword (``--n-pursuers``,
    ``--collision-penalty``, ...), each defaulting to None (the schema's default, shown in
    its help)."""
    for name, default, unit, doc in EnvConfig.fields():
        if name in _OBJECTS or name in exclude:
            continue
        kind = _OPTIONAL_TYPES.get(name) or (str if name == "scenario" else type(default))
        if kind is bool:
            kind = _boolean
        shown = default.name if name == "scenario" else default
        parser.add_argument(
            "--" + name.replace("_", "-"),
            type=kind,
            choices=_CHOICES.get(name),
            help=f"{doc}{f' [{unit}]' if unit else ''}; default {shown}",
        )


def _boolean(text: str) -> bool:
    """An argparse type: ``true`` or ``false`` (``bool("false")`` would be True)."""
    if text.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"{text!r} is not true or false")
    return text.lower() == "true"


def from_arguments(args: argparse.Namespace) -> dict[str, Any]:
    """The keywords that :func:`add_arguments` options set on the command line."""
    names = (name for name, *_ in EnvConfig.fields() if name not in _OBJECTS)
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
