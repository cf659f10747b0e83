"""The figures of the reproduction study (:mod:`encircle.paper.study`) beyond the run overviews.

Each function draws numbers the engine recorded or the study computed, on a pyplot-free figure
(:func:`encircle.visual.plotting.new_figure`), and saves it to ``path``. Units: m, s, m/s, m/s^2;
rad.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

import encircle
from encircle.analysis import CollisionAnatomy, last_steps
from encircle.visual.plotting import new_figure

__all__ = [
    "plot_anatomy",
    "plot_chattering",
    "plot_collision_rates",
    "plot_gain",
    "plot_phi_tradeoff",
]

ZOOM_SPAN = 2.0  # [s], width of the steady-state close-ups of a_1
ANATOMY_SPAN = 4.0  # [s] before the collision shown in the collision anatomy figure


def plot_chattering(
    panels: Sequence[tuple[str, encircle.Trajectory]],
    params: encircle.GuidanceParams,
    close_span: float,
    path: Path,
) -> None:
    """a_1 over the last 2 s, and a_1 and S_1 over the last ``close_span`` [s], of each run.

    One row per run. All runs use ``params`` but for the boundary layer or the step. Drawn as
    steps because the engine holds a constant over each step (zero-order hold).
    """
    fig = new_figure((13.0, 2.4 * len(panels) + 0.9))
    grid = fig.add_gridspec(len(panels), 3, width_ratios=(3, 2, 2))
    orbit = params.orbit_accel()
    levels = (orbit - params.k, orbit + params.k)
    first: list[Any] = [None, None, None]
    for row, (label, traj) in enumerate(panels):
        accel, sliding, times = traj.accel[:, 0], traj.sliding[:, 0], traj.times
        wide = last_steps(traj, ZOOM_SPAN)
        close = last_steps(traj, close_span)
        axes = [fig.add_subplot(grid[row, c], sharex=first[c]) for c in range(3)]
        if row == 0:
            first = axes
        for ax, window in ((axes[0], wide), (axes[1], close)):
            # Above the orbit line: the boundary layer's a sits exactly on it.
            ax.step(times[window], accel[window], where="post", lw=1.2, color="C0", zorder=3)
            ax.axhline(orbit, color="k", ls="--", lw=1.0, zorder=2)
            for level in levels:
                ax.axhline(level, color="0.5", ls=":", lw=1.0)
            ax.set_ylim(levels[0] - 3.0, levels[1] + 3.0)
            ax.set_ylabel("$a_1$ [m/s$^2$]")
        axes[2].step(times[close], sliding[close], where="post", lw=0.8, color="C1", marker=".",
                     ms=2)  # fmt: skip
        axes[2].axhline(0.0, color="0.5", lw=0.8)
        axes[2].set_ylabel("$S_1$ [m/s]")
        axes[0].set_title(f"{label}: $a_1$, last {ZOOM_SPAN:g} s", fontsize=10, loc="left")
        axes[1].set_title(f"$a_1$, last {close_span:g} s", fontsize=10, loc="left")
        axes[2].set_title(f"$S_1$, last {close_span:g} s", fontsize=10, loc="left")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            if row == len(panels) - 1:
                ax.set_xlabel("time [s]")
    handles = [
        Line2D([], [], color="C0", lw=1.2, label="$a_1$ (held over each step)"),
        Line2D([], [], color="k", ls="--", lw=1.0, label=f"orbit $-v^2/r_d$ = {orbit:g} m/s$^2$"),
        Line2D([], [], color="0.5", ls=":", lw=1.0, label=f"orbit $\\pm$ K (K = {params.k:g})"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=9)
    fig.suptitle("paper-six at steady state, pursuer P1 (the others look the same)")
    fig.savefig(path)


def plot_phi_tradeoff(rows: Sequence[tuple[float, dict[str, Any]]], path: Path) -> None:
    """What a boundary layer buys (less chattering) and costs (slower convergence).

    ``rows``: (phi [m/s], the study's analysis of paper-six with that boundary layer).
    """
    phis = [phi for phi, _ in rows]
    # The sign law (phi = 0) cannot sit on a log axis; it is drawn at the left edge instead.
    x_sign = min(p for p in phis if p > 0) / 3.0 if any(p > 0 for p in phis) else 0.01
    xs = [phi if phi > 0 else x_sign for phi in phis]
    fig = new_figure((11.0, 6.5))
    grid = fig.add_gridspec(2, 2)
    panels = (
        ("sliding_sign_changes_per_second", "sign changes of $S$ [1/s]", "(a) chattering of S"),
        ("tv_accel", "TV($a$) per second [m/s$^3$]", "(b) total variation of $a$"),
        ("time_to_enclose", "time to enclose [s]", "(c) time to enclose (all $|e_i| < 2$ m)"),
        ("steady_error", "mean $|e_i|$, last 5 s [m]", "(d) steady-state range error"),
    )
    for idx, (key, ylabel, title) in enumerate(panels):
        ax = fig.add_subplot(grid[idx // 2, idx % 2])
        ys = [m[key] if m[key] is not None else np.nan for _, m in rows]
        ax.plot(xs, ys, marker="o", color="C0")
        ax.plot(xs[0], ys[0], marker="s", ms=9, mfc="none", mec="C3", ls="none", label="sign law")
        ax.set_xscale("log")
        ax.set_xticks(xs, ["sign" if p == 0 else f"{p:g}" for p in phis])
        ax.minorticks_off()
        ax.set_xlabel("boundary layer $\\phi$ [m/s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title, loc="left", fontsize=10)
        if key == "steady_error":
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("paper-six: boundary layer sat($S/\\phi$) against the sign law (dt = 0.01 s)")
    fig.savefig(path)


def plot_gain(
    low: encircle.Trajectory,
    high: encircle.Trajectory,
    labels: Sequence[str],
    orbit: float,
    path: Path,
) -> None:
    """e_i(t) and a_i(t) of two runs side by side (paper-six, K = 10 against K = 210).

    ``orbit`` is the orbit's lateral acceleration -v^2 / r_d [m/s^2], drawn dashed.
    """
    fig = new_figure((12.0, 7.0))
    grid = fig.add_gridspec(3, 2, height_ratios=(1.0, 1.0, 0.8))
    colours = [f"C{i}" for i in range(low.n)]
    for col, (traj, label) in enumerate(zip((low, high), labels, strict=True)):
        ax_e = fig.add_subplot(grid[0, col])
        ax_a = fig.add_subplot(grid[1, col], sharex=ax_e)
        ax_z = fig.add_subplot(grid[2, col])
        t_step = traj.times[:-1]
        accel = traj.accel
        for i, c in enumerate(colours):
            ax_e.plot(traj.times, traj.range_error[:, i], color=c, lw=1.0, label=f"P{i + 1}")
            ax_a.plot(t_step, accel[:, i], color=c, lw=0.6)
        window = last_steps(traj, ZOOM_SPAN)
        ax_z.step(traj.times[window], accel[window, 0], where="post", lw=0.8, color="C0")
        for ax in (ax_a, ax_z):
            ax.axhline(orbit, color="k", ls="--", lw=1.0)
        ax_e.set_title(f"{label}: range errors", loc="left", fontsize=10)
        ax_e.set_ylabel("$e_i$ [m]")
        ax_a.set_title(f"lateral accelerations (dashed: orbit, {orbit:g})", loc="left", fontsize=10)
        ax_a.set_ylabel("$a_i$ [m/s$^2$]")
        ax_z.set_title(f"$a_1$, last {ZOOM_SPAN:g} s", loc="left", fontsize=10)
        ax_z.set_ylabel("$a_1$ [m/s$^2$]")
        ax_z.set_xlabel("time [s]")
        ax_a.set_xlabel("time [s]")
        for ax in (ax_e, ax_a, ax_z):
            ax.grid(True, alpha=0.3)
        if col == 1:
            ax_e.legend(fontsize=8, ncols=3, loc="upper right")
    fig.suptitle("paper-six: the simulations' K = 10 against the sufficient condition's K = 210")
    fig.savefig(path)


def plot_collision_rates(
    rows: Sequence[tuple[str, int, int, float, float]],
    title: str,
    collision_radius: float,
    path: Path,
) -> None:
    """Collision rate with its Wilson 95 % interval, one bar per variant.

    ``rows``: (label, collisions, runs, interval low, interval high); ``collision_radius`` [m].
    """
    fig = new_figure((9.0, 0.45 * len(rows) + 1.6))
    ax = fig.add_subplot()
    ys = np.arange(len(rows))[::-1]
    for y, (_label, hits, n, lo, hi) in zip(ys, rows, strict=True):
        p = hits / n
        ax.errorbar(
            p, y, xerr=[[p - lo], [hi - p]], fmt="o", color="C3", ecolor="k", capsize=4, ms=6
        )
        ax.annotate(f"{hits}/{n}", (hi, y), xytext=(6, 0), textcoords="offset points",
                    va="center", fontsize=8)  # fmt: skip
    ax.set_yticks(ys, [row[0] for row in rows])
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel(f"collision rate (any pair closer than {collision_radius:g} m), 95% Wilson")
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3)
    fig.savefig(path)


def plot_anatomy(
    traj: encircle.Trajectory,
    info: CollisionAnatomy,
    collision_radius: float,
    title: str,
    path: Path,
) -> None:
    """The last seconds before a ``selected`` collision: plan view and the pair's signals.

    ``info`` from :func:`encircle.analysis.collision_anatomy`; ``collision_radius`` [m].
    """
    a, b, k = info.avoider, info.other, info.k
    k0 = max(0, k - round(ANATOMY_SPAN / traj.dt))
    k1 = min(traj.steps, k + round(0.5 / traj.dt))
    span = slice(k0, k1 + 1)
    t = traj.times[span]
    pair = ((a, f"P{a + 1} (avoider)", "C3"), (b, f"P{b + 1} (its C_i)", "C0"))
    fig = new_figure((13.0, 7.5))
    grid = fig.add_gridspec(4, 2, width_ratios=(1.0, 1.3))
    plan = fig.add_subplot(grid[:, 0])
    states = traj.states
    plan.add_patch(Circle((0.0, 0.0), traj.radius, fill=False, ls="--", lw=1.0, ec="k"))
    for idx, label, colour in pair:
        plan.plot(states[span, idx, 0], states[span, idx, 1], color=colour, lw=1.2, label=label)
        plan.plot(*states[k0, idx, :2], marker="s", mfc="none", mec=colour, ms=7)
        plan.plot(*states[k, idx, :2], marker="o", color=colour, ms=7, mec="k")
    plan.plot(*states[info.k_on, a, :2], marker="^", color="C3", ms=9, mec="k", ls="none",
              label="$\\delta_i$ switches on")  # fmt: skip
    xy = states[span][:, [a, b], :2].reshape(-1, 2)
    centre, half = (xy.min(0) + xy.max(0)) / 2.0, 0.6 * float(np.ptp(xy, axis=0).max())
    plan.set_xlim(centre[0] - half, centre[0] + half)
    plan.set_ylim(centre[1] - half, centre[1] + half)
    plan.set_aspect("equal")
    plan.set_xlabel("x [m]")
    plan.set_ylabel("y [m]")
    plan.set_title(f"last {ANATOMY_SPAN:g} s (square: start, circle: contact)", fontsize=10)
    plan.legend(fontsize=8, loc="best")
    plan.grid(True, alpha=0.3)

    gaps = np.linalg.norm(states[span, a, :2] - states[span, b, :2], axis=-1)
    t_step = traj.times[k0:k1]
    rows = (
        ("$r_{iT}$ [m]", lambda idx: (t, traj.range_error[span, idx] + traj.radius)),
        ("$\\sigma_i$ [rad]", lambda idx: (t, traj.bearing[span, idx])),
        ("$a_i$ [m/s$^2$]", lambda idx: (t_step, traj.accel[k0:k1, idx])),
    )
    axes = []
    for r, (ylabel, series) in enumerate(rows):
        ax = fig.add_subplot(grid[r, 1], sharex=axes[0] if axes else None)
        for idx, label, colour in pair:
            ax.plot(*series(idx), color=colour, lw=1.2, label=label)
        ax.set_ylabel(ylabel)
        axes.append(ax)
    axes[0].axhline(traj.radius, color="k", ls="--", lw=0.8)
    axes[1].axhline(math.pi / 2, color="k", ls="--", lw=0.8)
    axes[1].axhline(0.0, color="0.5", lw=0.8)
    axes[0].legend(fontsize=8, loc="best")
    ax = fig.add_subplot(grid[3, 1], sharex=axes[0])
    ax.plot(t, gaps, color="k", lw=1.2)
    ax.axhline(collision_radius, color="k", ls="--", lw=0.8, label="collision radius")
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("$r_{ij}$ [m]")
    ax.set_xlabel("time [s]")
    ax.legend(fontsize=8)
    axes.append(ax)
    for ax in axes:
        ax.axvspan(info.t_on, info.t_hit, color="C3", alpha=0.1, lw=0)
        ax.grid(True, alpha=0.3)
    axes[0].set_title("shaded: $\\delta_i = 1$ (repulsion acting)", fontsize=10, loc="left")
    fig.suptitle(title)
    fig.savefig(path)
