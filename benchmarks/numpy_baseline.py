"""A vectorised NumPy version of the encircle law and step: the alternative a user would write.

It implements, for E environments of n pursuers at once (arrays of shape (E, n)), exactly what
one physics step of the engine's law does (``crates/encircle-core/src``):

1. the geometry (``geometry.rs``): r_iT = hypot, theta_iT = atan2, sigma_i = wrap(chi_i - theta_iT);
2. the nearest colliding pursuer (``neighbours.rs``, the paper's Algorithm 1) by brute force,
   O(n^2) per environment: among the j with r_ij^2 <= r_s^2, d_ij > 0 and psi_ij < 0, the
   smallest d_ij, then the largest psi_ij, then the smallest index j;
3. the sliding-mode law (``guidance.rs``) with sign(0) = 0 (or sat(S / phi) in a boundary layer),
   sin(sigma) floored at 1e-9 in magnitude with its sign kept (+ at 0), the range floored at
   1e-9 m, and the saturation to [-a_max, a_max];
4. the exact zero-order-hold arc (``kinematics.rs``): chord v dt sinc(omega dt / 2) along the
   mean heading, with the same Taylor branch of sinc below 1e-4 and the same wrap to [-pi, pi).

Every expression keeps the engine's order of floating-point operations, so the two agree to the
last bit when they call the same elementary functions. They do not quite: the engine calls
glibc's ``atan2`` and ``exp``, while NumPy on a CPU with AVX-512 uses its own SIMD versions of
``arctan2`` and ``exp``, which differ from glibc by one unit in the last place for a few percent
of arguments (``sin``, ``cos`` and ``hypot`` are glibc's in both). ``Backend(libm=True)`` routes
those two through Python's ``math`` module (glibc) instead, element by element: slow, but
bit-identical to the engine, which is what ``tests/test_numpy_baseline.py`` checks. The fast
default is what the benchmark times.

The metrics of the engine's step (closest approach of every nearby pair within the step, effort,
enclosing time, ...) are left out here: the baseline does strictly less work than the engine.

    python benchmarks/numpy_baseline.py --envs 64 --n 6 --seconds 1
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, fields

import numpy as np

__all__ = [
    "RANGE_FLOOR",
    "SIN_BEARING_FLOOR",
    "Backend",
    "Params",
    "advance",
    "guidance",
    "nearest_colliding",
    "relative",
    "simulate",
    "step",
    "wrap_angle",
]

PI = math.pi
TWO_PI = 2.0 * math.pi
SIN_BEARING_FLOOR = 1e-9
RANGE_FLOOR = 1e-9
SINC_TAYLOR_BELOW = 1e-4


@dataclass(frozen=True)
class Params:
    """The guidance parameters (the fields of ``encircle.GuidanceParams``, same defaults)."""

    speed: float = 40.0
    radius: float = 100.0
    k: float = 10.0
    lam: float = 0.9
    eta: float = 70000.0
    width: float = 100.0
    sensing_range: float = 50.0
    accel_max: float = 50.0
    boundary_layer: float = 0.0
    avoidance: bool = True

    @classmethod
    def from_native(cls, params: object) -> Params:
        """The same parameters as an ``encircle.GuidanceParams``."""
        return cls(**{f.name: getattr(params, f.name) for f in fields(cls)})


_ATAN2_LIBM = np.frompyfunc(math.atan2, 2, 1)
_EXP_LIBM = np.frompyfunc(math.exp, 1, 1)


@dataclass(frozen=True)
class Backend:
    """Which ``atan2`` and ``exp`` to use: NumPy's (``libm=False``, fast, may differ from the
    engine by 1 ulp) or glibc's through ``math`` (``libm=True``, slow, bit-identical)."""

    libm: bool = False

    def atan2(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        if self.libm:
            return np.asarray(_ATAN2_LIBM(y, x), dtype=np.float64)
        return np.arctan2(y, x)

    def exp(self, x: np.ndarray) -> np.ndarray:
        if self.libm:
            return np.asarray(_EXP_LIBM(x), dtype=np.float64)
        return np.exp(x)


FAST = Backend(libm=False)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wraps angles [rad] into [-pi, pi), as ``kinematics::wrap_angle`` (same rounding fixes)."""
    inside = (angle >= -PI) & (angle < PI)
    wrapped = angle - TWO_PI * np.floor((angle + PI) / TWO_PI)
    wrapped = np.where(
        wrapped >= PI, wrapped - TWO_PI, np.where(wrapped < -PI, wrapped + TWO_PI, wrapped)
    )
    return np.where(inside, angle, wrapped)


def relative(
    states: np.ndarray, target: np.ndarray, backend: Backend = FAST
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r_iT [m], theta_iT [rad], sigma_i [rad]) of ``states`` (..., n, 3) about ``target``
    (..., 2)."""
    dx = target[..., 0:1] - states[..., 0]
    dy = target[..., 1:2] - states[..., 1]
    los = backend.atan2(dy, dx)
    return np.hypot(dx, dy), los, wrap_angle(states[..., 2] - los)


def nearest_colliding(
    x: np.ndarray, y: np.ndarray, range_: np.ndarray, los: np.ndarray, sensing_range: float
) -> np.ndarray:
    """Index of each pursuer's nearest colliding pursuer (-1 for none), brute force over all
    pairs; ``x``, ``y``, ``range_``, ``los`` have shape (..., n)."""
    dx = x[..., :, None] - x[..., None, :]
    dy = y[..., :, None] - y[..., None, :]
    dist_sq = dx * dx + dy * dy
    d = range_[..., :, None] - range_[..., None, :]
    psi = wrap_angle(los[..., :, None] - los[..., None, :])
    # d_ii = 0 keeps every pursuer out of its own set.
    colliding = (dist_sq <= sensing_range * sensing_range) & (d > 0.0) & (psi < 0.0)
    d_min = np.where(colliding, d, np.inf).min(axis=-1, keepdims=True)
    tied = colliding & (d == d_min)
    psi_max = np.where(tied, psi, -np.inf).max(axis=-1, keepdims=True)
    best = tied & (psi == psi_max)
    # argmax returns the first True: the smallest index among exact ties.
    return np.where(best.any(axis=-1), best.argmax(axis=-1), -1)


def _switching(s: np.ndarray, phi: float) -> np.ndarray:
    if phi > 0.0:
        return np.clip(s / phi, -1.0, 1.0)
    return np.where(s > 0.0, 1.0, np.where(s < 0.0, -1.0, 0.0))


def guidance(
    range_: np.ndarray,
    bearing: np.ndarray,
    nearest: np.ndarray,
    p: Params,
    backend: Backend = FAST,
) -> tuple[np.ndarray, np.ndarray]:
    """(saturated a_i [m/s^2], S_i [m/s]) of every pursuer (arrays of shape (..., n))."""
    v = p.speed
    sin_s = np.sin(bearing)
    cos_s = np.cos(bearing)
    e = range_ - p.radius
    e_rate = -v * cos_s
    sliding = e_rate + p.lam * e
    bracket = -v * v * sin_s * sin_s / np.maximum(range_, RANGE_FLOOR) + p.lam * v * cos_s
    if p.avoidance:
        has = nearest >= 0
        e_j = np.take_along_axis(range_, np.where(has, nearest, 0), axis=-1) - p.radius
        w2 = p.width * p.width
        diff = e - e_j
        gauss = backend.exp(-diff * diff / (2.0 * w2))
        sliding = np.where(has, sliding - p.eta / w2 * gauss * diff, sliding)
        bracket = np.where(
            has, bracket + p.eta * v / w2 * gauss * (diff * diff / w2 - 1.0) * cos_s, bracket
        )
    bracket = bracket - p.k * _switching(sliding, p.boundary_layer)
    divisor = np.where(
        np.abs(sin_s) >= SIN_BEARING_FLOOR,
        sin_s,
        np.where(sin_s < 0.0, -SIN_BEARING_FLOOR, SIN_BEARING_FLOOR),
    )
    return np.clip(bracket / divisor, -p.accel_max, p.accel_max), sliding


def _sinc(u: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.abs(u) < SINC_TAYLOR_BELOW, 1.0 - u * u / 6.0, np.sin(u) / u)


def advance(states: np.ndarray, speed: float, accel: np.ndarray, dt: float) -> np.ndarray:
    """States (..., n, 3) after ``dt`` [s] on the exact arc of the held ``accel`` (..., n)."""
    turn = accel / speed * dt
    half = 0.5 * turn
    chord = speed * dt * _sinc(half)
    mid = states[..., 2] + half
    out = np.empty_like(states)
    out[..., 0] = states[..., 0] + chord * np.cos(mid)
    out[..., 1] = states[..., 1] + chord * np.sin(mid)
    out[..., 2] = wrap_angle(states[..., 2] + turn)
    return out


def step(
    states: np.ndarray, target: np.ndarray, p: Params, dt: float, backend: Backend = FAST
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One physics step of every environment: (next states, a_i, C_i). The target is still."""
    range_, los, bearing = relative(states, target, backend)
    nearest = nearest_colliding(states[..., 0], states[..., 1], range_, los, p.sensing_range)
    accel, _ = guidance(range_, bearing, nearest, p, backend)
    return advance(states, p.speed, accel, dt), accel, nearest


def simulate(
    states: np.ndarray,
    p: Params,
    *,
    dt: float = 0.01,
    steps: int,
    target: tuple[float, float] = (0.0, 0.0),
    backend: Backend = FAST,
) -> dict[str, np.ndarray]:
    """``encircle.simulate`` in NumPy for (n, 3) or (E, n, 3) initial states: ``states``
    (steps + 1, ..., n, 3), ``accel`` and ``nearest`` (steps, ..., n)."""
    s = np.array(states, dtype=np.float64)
    s[..., 2] = wrap_angle(s[..., 2])  # the engine wraps headings on reset
    tgt = np.broadcast_to(np.asarray(target, dtype=np.float64), (*s.shape[:-2], 2))
    out_states, out_accel, out_nearest = [s], [], []
    for _ in range(steps):
        s, accel, nearest = step(s, tgt, p, dt, backend)
        out_states.append(s)
        out_accel.append(accel)
        out_nearest.append(nearest)
    return {
        "states": np.stack(out_states),
        "accel": np.stack(out_accel),
        "nearest": np.stack(out_nearest),
    }


def random_annulus(envs: int, n: int, seed: int = 0) -> np.ndarray:
    """(envs, n, 3) initial states like the ``random-annulus`` scenario (range 200-700 m, polar
    angle uniform, bearing in [0.05, pi/2] rad), from NumPy's generator (not the engine's
    stream)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(200.0, 700.0, (envs, n))
    phi = rng.uniform(0.0, TWO_PI, (envs, n))
    bearing = rng.uniform(0.05, PI / 2.0, (envs, n))
    x, y = r * np.cos(phi), r * np.sin(phi)
    heading = wrap_angle(np.arctan2(-y, -x) + bearing)
    return np.stack([x, y, heading], axis=-1)


def agent_steps_per_second(envs: int, n: int, seconds: float = 1.0, repeat: int = 3) -> float:
    """Best agent-steps/s of :func:`step` over ``repeat`` runs of about ``seconds`` each."""
    p = Params()
    states = random_annulus(envs, n)
    target = np.zeros((envs, 2))
    for _ in range(3):
        states, _, _ = step(states, target, p, 0.01)
    best = 0.0
    for _ in range(repeat):
        start, steps = time.perf_counter(), 0
        while time.perf_counter() - start < seconds:
            states, _, _ = step(states, target, p, 0.01)
            steps += 1
        best = max(best, steps * envs * n / (time.perf_counter() - start))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64, help="environments E")
    parser.add_argument("--n", type=int, default=6, help="pursuers per environment")
    parser.add_argument("--seconds", type=float, default=1.0, help="time per timed run")
    args = parser.parse_args()
    rate = agent_steps_per_second(args.envs, args.n, args.seconds)
    print(f"numpy baseline, E={args.envs} n={args.n}: {rate:,.0f} agent-steps/s")


if __name__ == "__main__":
    main()
