"""The exceptions raised by encircle.

Every error of the engine is an :class:`EncircleError`. Bad configuration or input is a
:class:`ConfigError`, which is also a :class:`ValueError`, so generic ``except ValueError``
handlers keep working; its subclasses say what kind of input was wrong. A Rust panic (always a
bug) arrives as :class:`InternalError`, never as pyo3's ``PanicException``. Warnings are
:class:`EncircleWarning`, a ``UserWarning``.
"""

from __future__ import annotations

__all__ = [
    "ActionError",
    "ConcurrentUseError",
    "ConfigError",
    "EncircleError",
    "EncircleWarning",
    "IgnoredActionWarning",
    "InternalError",
    "NonFiniteError",
    "OutputError",
    "PolicyError",
    "RenderWarning",
    "ResourceError",
    "ScenarioError",
    "ShapeError",
    "SnapshotError",
    "UnknownKeywordError",
    "UnknownOptionError",
]


class EncircleError(Exception):
    """Base class of every error raised by encircle."""


class ConfigError(EncircleError, ValueError):
    """A parameter is outside its allowed range; the message names it, its value and the rule."""


class ShapeError(ConfigError):
    """An array has the wrong shape."""


class NonFiniteError(ConfigError):
    """An array holds a NaN or an infinity."""


class UnknownOptionError(ConfigError):
    """A string option (scenario name, control mode, ...) is not one of the known choices."""


class UnknownKeywordError(UnknownOptionError, TypeError):
    """A keyword argument that the configuration schema does not have (also a ``TypeError``,
    as Python raises for unexpected keywords). The message lists the valid keywords."""


class ScenarioError(ConfigError):
    """A scenario file could not be read or parsed."""


class ActionError(ConfigError):
    """Actions that do not fit the environment: unknown or finished agents, missing actions."""


class ResourceError(ConfigError):
    """A request would need more memory than the limit (``encircle.set_memory_limit``, the
    ``ENCIRCLE_MAX_BYTES`` variable, 8 GiB by default) or a file is over its size limit; the
    message states the size it would need. Nothing was allocated."""


class PolicyError(ConfigError):
    """A policy file is missing, corrupt, not in the safe format, or does not fit the
    environment (see :mod:`encircle.learning.policy`)."""


class SnapshotError(ConfigError):
    """An env snapshot (``state_dict()``, a pickle) cannot be loaded: it is not a snapshot, is
    of another format version, is corrupt, or was taken from an env of another configuration,
    batch size or autoreset mode; the message names what does not fit. Nothing was changed."""


class ConcurrentUseError(EncircleError, RuntimeError):
    """An env was called from a second thread while a call from another was still running:
    one env may be used by one thread at a time (give each thread its own)."""


class InternalError(EncircleError, RuntimeError):
    """A bug in the engine (a Rust panic, caught at the binding); please report it."""


class OutputError(ConfigError):
    """An output path cannot be used: it is a symlink, or it exists and overwriting was not
    asked for (see :mod:`encircle.atomic`)."""


class EncircleWarning(UserWarning):
    """Base class of every warning issued by encircle."""


class IgnoredActionWarning(EncircleWarning):
    """Non-zero actions reached pursuers under ``control="analytic"``, which ignore them (issued
    once per environment)."""


class RenderWarning(EncircleWarning):
    """``render_mode="human"`` cannot show anything (a non-interactive matplotlib backend)."""
