"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

import encircle


@pytest.fixture
def params() -> encircle.GuidanceParams:
    return encircle.GuidanceParams()


def polar_states(rows: list[tuple[float, float, float]]) -> np.ndarray:
    """(range [m], polar angle [rad], bearing [rad]) rows to [x, y, heading] about the origin."""
    out = []
    for r, phi, sigma in rows:
        heading = np.angle(np.exp(1j * (phi + np.pi + sigma)))
        out.append([r * np.cos(phi), r * np.sin(phi), heading])
    return np.array(out)
