"""Statistics over training seeds: the mean and the interquartile mean (IQM) of per-seed scores
with bootstrap 95 % intervals, the probability of improvement over a baseline, and performance
profiles with stratified bootstrap bands, as Agarwal et al. recommend ("Deep Reinforcement
Learning at the Edge of the Statistical Precipice", NeurIPS 2021, the rliable library).

The definitions are rliable's, computed here with numpy (rliable 1.2 needs ``arch < 8``, which
breaks under pandas 3 and warns under current numpy): percentile intervals of ``reps``
bootstrap replications from a fixed random stream, so every number is reproducible.

- Scores per training seed (one task: the held-out episodes): the bootstrap resamples seeds.
- IQM: the mean of the middle half, cutting ``floor(n / 4)`` scores from each end
  (``scipy.stats.trim_mean(x, 0.25)``; with 5 seeds the mean of the middle 3).
- P(X better than Y): the Mann-Whitney statistic U / (n_x n_y) over all pairs of runs, ties
  counting 1/2; the runs of X and of Y are resampled independently.
- Performance profile of a (runs, episodes) score matrix: the fraction of all its entries above
  each threshold; the bootstrap resamples runs within each episode (stratified by episode).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "bootstrap_interval",
    "improvement_probability",
    "iqm",
    "performance_profile",
    "plot_profile",
    "seed_statistics",
]


def iqm(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean along the last axis: the mean after cutting ``floor(n / 4)``
    scores from each end."""
    x = np.sort(np.asarray(scores, dtype=float), axis=-1)
    n = x.shape[-1]
    cut = n // 4
    return x[..., cut : n - cut].mean(axis=-1)


def bootstrap_interval(
    samples: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    *,
    reps: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """The percentile bootstrap interval of ``statistic(*samples)``: each 1-D sample is
    resampled with replacement (independently of the others) ``reps`` times; `statistic`
    takes arrays of shape (reps, n_i) and returns (reps,)."""
    rng = np.random.default_rng(seed)
    resampled = []
    for s in samples:
        s = np.asarray(s, dtype=float)
        resampled.append(s[rng.integers(0, s.size, size=(reps, s.size))])
    values = statistic(*resampled)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def seed_statistics(
    scores: Mapping[str, Sequence[float]], *, reps: int = 2000, seed: int = 0
) -> dict[str, dict[str, float]]:
    """For each name, the mean and the IQM of its per-seed `scores` with bootstrap 95 %
    intervals: ``{"seeds", "mean", "mean_lo", "mean_hi", "iqm", "iqm_lo", "iqm_hi"}``."""
    out = {}
    for key, values in scores.items():
        x = np.asarray(values, dtype=float)
        entry: dict[str, float] = {"seeds": int(x.size)}
        for name, stat in (("mean", lambda a: a.mean(axis=-1)), ("iqm", iqm)):
            lo, hi = bootstrap_interval([x], stat, reps=reps, seed=seed)
            entry.update({name: float(stat(x)), f"{name}_lo": lo, f"{name}_hi": hi})
        out[key] = entry
    return out


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) along the last axes of x (..., n_x) and y (..., n_y), ties counting 1/2."""
    a, b = x[..., :, None], y[..., None, :]
    return ((a > b) + 0.5 * (a == b)).mean(axis=(-2, -1))


def improvement_probability(
    better: Sequence[float],
    than: Sequence[float],
    *,
    lower_is_better: bool = True,
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, float]:
    """P(X > Y), the probability that a run of X (`better`) scores better than a run of Y
    (`than`), with its bootstrap 95 % interval: ``{"p", "lo", "hi"}``. With
    ``lower_is_better`` (a collision rate) the lower score is the better one."""
    sign = -1.0 if lower_is_better else 1.0
    x = sign * np.asarray(better, dtype=float)
    y = sign * np.asarray(than, dtype=float)
    lo, hi = bootstrap_interval([x, y], _improvement, reps=reps, seed=seed)
    return {"p": float(_improvement(x, y)), "lo": lo, "hi": hi}


def performance_profile(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, *, reps: int = 500, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per name, the fraction of the entries of ``scores[name]`` (runs, episodes) above each
    threshold of `taus`, and its stratified bootstrap 95 % band (rows: lower, upper)."""
    taus = np.asarray(taus, dtype=float)
    profiles, bands = {}, {}
    for key, matrix in scores.items():
        m = np.asarray(matrix, dtype=float)
        runs, episodes = m.shape
        rng = np.random.default_rng(seed)
        rows = rng.integers(0, runs, size=(reps, runs, episodes))
        resampled = m[rows, np.arange(episodes)]
        profiles[key] = np.array([(m > t).mean() for t in taus])
        boot = np.stack([(resampled > t).mean(axis=(1, 2)) for t in taus], axis=1)
        bands[key] = np.percentile(boot, [2.5, 97.5], axis=0)
    return profiles, bands


def plot_profile(
    profiles: dict[str, np.ndarray],
    bands: dict[str, np.ndarray],
    taus: np.ndarray,
    path: Any,
    *,
    radii: Sequence[float] = (),
    title: str = "",
) -> None:
    """Writes the performance profiles of :func:`performance_profile` over minimum separations
    [m] as a PNG to `path`, with their bands and a dotted line at each collision radius."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for key, profile in profiles.items():
        (line,) = ax.plot(taus, profile, label=key, linewidth=1.5)
        lo, hi = bands[key]
        ax.fill_between(taus, lo, hi, color=line.get_color(), alpha=0.15, linewidth=0)
    for r in radii:
        ax.axvline(r, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel(r"minimum separation $\tau$ [m]")
    ax.set_ylabel(r"fraction of episodes with separation $> \tau$")
    ax.set_xlim(taus[0], taus[-1])
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    if title:
        ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
