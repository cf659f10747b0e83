"""What every environment class does to actions before the engine sees them: converts them to
an array of real numbers (:func:`real_actions`: strings, ragged lists, complex numbers and
objects are an :class:`encircle.ActionError`, not numpy's bare ``ValueError`` or a dropped
imaginary part), and warns once when a pursuer under ``control="analytic"`` is given a non-zero
action, which the engine ignores (usually a learner plugged into the wrong mode)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from encircle.exceptions import ActionError, IgnoredActionWarning

__all__ = ["IgnoredActions", "real_actions"]

# numpy's kinds of real numbers: signed and unsigned integers and floats.
_REAL_KINDS = "iuf"


def real_actions(value: object, what: str) -> np.ndarray:
    """``value`` as a float64 array; :class:`encircle.ActionError` naming ``what`` (e.g.
    ``"BatchEnv.step() actions"``) when it is not an array of real numbers."""
    try:
        array = np.asarray(value)
    except (ValueError, TypeError) as err:
        raise ActionError(f"{what} must be an array of real numbers; got {err}") from None
    if array.dtype.kind not in _REAL_KINDS:
        raise ActionError(
            f"{what} must hold real numbers (integers or floats); got dtype {array.dtype}"
        )
    return array.astype(np.float64, copy=False)


class IgnoredActions:
    """``IgnoredActions(control)``, ``control`` the mode of each pursuer; ``check(actions)``
    warns :class:`encircle.IgnoredActionWarning` the first time ``actions`` (..., n) hold a
    non-zero entry for an analytic pursuer."""

    def __init__(self, control: Sequence[str]) -> None:
        self._analytic = np.array([mode == "analytic" for mode in control])
        # Nothing to watch when no pursuer is analytic.
        self._warned = not self._analytic.any()

    def check(self, actions: np.ndarray) -> None:
        if self._warned:
            return
        ignored = np.asarray(actions)[..., self._analytic]
        if np.any(ignored != 0):
            self._warned = True
            pursuers = np.flatnonzero(self._analytic).tolist()
            warnings.warn(
                f"non-zero actions for pursuers {pursuers} under control='analytic' are ignored "
                "(the law drives them); use control='residual' or 'direct' for actions to act",
                IgnoredActionWarning,
                stacklevel=3,
            )
