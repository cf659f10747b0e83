"""The environment's configuration: :class:`EnvConfig` and how keywords reach it.

Every environment class (``encircle_v1.parallel_env``, :class:`encircle.BatchEnv`,
:class:`encircle.sb3.EncircleVecEnv`), training and evaluation take ``config=EnvConfig(...)``,
the same keywords, or both (the keywords then change the given configuration). The schema,
its defaults, units, groups, choices and rules live once, in the engine;
``EnvConfig.fields()`` lists them, and the keyword groups and command-line options here follow
from it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from typing import Any

from encircle._native import EnvConfig

__all__ = [
    "FILTER_FIELDS",
    "PERTURBATION_FIELDS",
    "SEED_MAX",
    "EnvConfig",
    "add_arguments",
    "env_config",
    "fields_table",
    "from_arguments",
    "group",
]

#: The largest seed of the engine's random streams (an unsigned 64-bit integer).
SEED_MAX = 2**64 - 1


def group(name: str) -> tuple[str, ...]:
    """The keywords of the schema's group ``name`` (``EnvConfig.fields()``' ``group``), in the
    schema's order."""
    return tuple(f.name for f in EnvConfig.fields() if f.group == name)


# The keywords of the safety filter, which an evaluation applies to any controller.
FILTER_FIELDS = group("filter")
# The keywords of sensing and actuator perturbations (`Scenario.run` takes them too).
PERTURBATION_FIELDS = group("perturbation")
# How a command-line option reads each value type of the schema ("object": no option).
_PARSERS: dict[str, type] = {"int": int, "float": float, "str": str, "bool": bool}


def env_config(caller: str, config: EnvConfig | None, changes: dict[str, Any]) -> EnvConfig:
    """``config`` (None: the defaults) with the keywords ``changes`` applied; an unknown or
    invalid keyword raises an error that names ``caller``, the public function it was given to."""
    return EnvConfig._apply(config, caller, changes)


def fields_table() -> str:
    """The schema as a markdown table (keyword, default, unit, meaning), for the docs."""
    rows = ["| keyword | default | unit | meaning |", "|---|---|---|---|"]
    for f in EnvConfig.fields():
        shown = getattr(f.default, "name", f.default) if f.name == "scenario" else f.default
        rows.append(f"| `{f.name}` | `{shown!r}` | {f.unit or '-'} | {f.doc} |")
    return "\n".join(rows)


def _scalars() -> list[str]:
    """The keywords that one command-line value sets (every one but the tables and lists)."""
    return [f.name for f in EnvConfig.fields() if f.type in _PARSERS]


def add_arguments(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    names: Iterable[str] | None = None,
    *,
    exclude: tuple[str, ...] = (),
    types: dict[str, Callable[[str], Any]] | None = None,
) -> None:
    """Adds one ``--keyword`` option per scalar :class:`EnvConfig` keyword in ``names``
    (default: all of them but ``exclude``): ``--n-pursuers``, ``--collision-penalty``, ...,
    each defaulting to None (the schema's default, shown in its help), its choices those of the
    schema; a switch is ``--keyword`` / ``--no-keyword``. ``types`` replaces the parsing of
    some keywords (such as a whole number >= 1)."""
    fields = {f.name: f for f in EnvConfig.fields()}
    for name in [n for n in _scalars() if n not in exclude] if names is None else names:
        f = fields[name]
        shown = f.default.name if name == "scenario" else f.default
        option = "--" + name.replace("_", "-")
        help_text = f"{f.doc}{f' [{f.unit}]' if f.unit else ''}; default {shown}"
        if f.type == "bool":
            parser.add_argument(option, action=argparse.BooleanOptionalAction, help=help_text)
            continue
        parser.add_argument(
            option,
            type=(types or {}).get(name, _PARSERS[f.type]),
            choices=f.choices,
            help=help_text,
        )


def from_arguments(args: argparse.Namespace, names: Iterable[str] | None = None) -> dict[str, Any]:
    """The keywords that :func:`add_arguments` options (of ``names``, default all) set on the
    command line."""
    chosen = _scalars() if names is None else names
    return {n: getattr(args, n) for n in chosen if getattr(args, n, None) is not None}
