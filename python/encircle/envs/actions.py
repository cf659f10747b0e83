"""The one check that every environment class applies to actions before the engine sees them:
a non-zero action for a pursuer under ``control="analytic"`` is ignored by the engine, which
usually means a learner was plugged into the wrong mode, so it warns (once per environment)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from encircle.exceptions import IgnoredActionWarning

__all__ = ["IgnoredActions"]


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
