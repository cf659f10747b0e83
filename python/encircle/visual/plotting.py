"""Figures and animations of target-enclosing runs, laid out like the paper's.

Everything here reads a finished trajectory produced by the engine and only derives plotting
quantities from it (wrapped angular spacings, pairwise distances for colouring); no dynamics are
recomputed. Figures are built on ``matplotlib.figure.Figure`` with an Agg canvas attached
directly, so importing or calling this module never touches pyplot's global backend state and
works on machines without a display.

Conventions: pursuer index ``i`` is labelled ``P{i+1}``, and keeps one colour in every panel.
Angles are in rad, distances in m, times in s, accelerations in m/s^2.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from encircle.extras import needed

with needed("encircle.visual.plotting"):
    from matplotlib import colormaps
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PathCollection
    from matplotlib.figure import Figure
    from matplotlib.gridspec import SubplotSpec
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle
    from matplotlib.quiver import Quiver

from encircle.analysis import clockwise_order, format_order, wrap_angle
from encircle.visual.video import save_video

__all__ = [
    "TrajectoryLike",
    "animate",
    "new_figure",
    "plot_overview",
    "plot_snapshots",
]

PathLike = str | os.PathLike[str]
Colour = str | tuple[float, float, float, float]

DPI = 120
# Beyond a few thousand points per line a 1-2k pixel wide axis cannot show more detail, and
# drawing 20 pursuers x 10^5 samples would take tens of seconds.
MAX_PLOT_POINTS = 4000
MAX_FRAMES = 600
MAX_PAIR_LEGEND = 16
# Beyond this many pursuers one line each makes panels (c) and (d) a tangle: they show bands of
# quantiles over the pursuers instead, with the closest pair drawn on top.
MAX_PURSUER_LINES = 10
# Time bins of those bands; each pools every pursuer's samples in it.
BAND_BINS = 300
BAND_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
ANIMATION_DPI = 80
_LINESTYLES = ("-", "--", ":", "-.")
OBSTACLE_COLOUR = "0.45"


class TrajectoryLike(Protocol):
    """What the plotting functions read from a trajectory such as ``encircle.Trajectory``.

    T steps, n pursuers. Only these attributes are used; any object that has them will do.
    """

    states: np.ndarray  # (T+1, n, 3): x [m], y [m], heading chi [rad]
    times: np.ndarray  # (T+1,) [s]
    accel: np.ndarray  # (T, n) lateral acceleration held during step k [m/s^2]
    sliding: np.ndarray  # (T, n) sliding variable S_i [m/s]
    nearest: np.ndarray  # (T, n) index of the nearest colliding pursuer, -1 if none
    range_error: np.ndarray  # (T+1, n) e_i = r_iT - r_d [m]
    los_angle: np.ndarray  # (T+1, n) theta_iT [rad]
    min_distance: np.ndarray  # (T+1,) minimum pairwise distance [m]
    target: np.ndarray  # (2,) [m] at the start
    radius: float  # r_d [m]
    # Optional: (T+1, 2) the target's x, y [m] at each sample (a moving target); without it the
    # target stays at ``target``.
    # Optional: obstacles (T+1, m, 2) centres [m] and obstacle_radius (m,) [m]; none if absent.


def plot_overview(
    traj: TrajectoryLike,
    *,
    collision_radius: float,
    path: PathLike | None = None,
    title: str | None = None,
) -> Figure:
    """Four-panel summary of a run, like the paper's six-pursuer figure.

    (a) trajectories, (b) range errors e_i and sliding variables S_i, (c) lateral accelerations,
    (d) minimum inter-pursuer distance with ``collision_radius`` [m] dashed, and the angular
    spacing psi_ij of every pair in which P_j was ever the nearest colliding pursuer of P_i.
    The figure has six axes: (b) and (d) are each split into two stacked axes.

    With more than ``MAX_PURSUER_LINES`` pursuers, (c) and the lower half of (d) show the
    median, 25-75% and 5-95% bands over all pursuers' samples in each of ``BAND_BINS`` time
    bins (in (d), of |psi| between each pursuer and its nearest colliding pursuer, while it has
    one), and over them the two pursuers of the closest approach in their colours: in (c) their
    median in each bin, in (d) their psi_ij.
    """
    run = _load(traj)
    n = run.states.shape[1]
    colours = _colours(n)
    fig = new_figure((13.0, 9.0))
    outer = fig.add_gridspec(2, 2)
    ax_traj = fig.add_subplot(outer[0, 0])
    ax_err, ax_slide = _stacked_pair(fig, outer[0, 1])
    ax_acc = fig.add_subplot(outer[1, 0])
    ax_dist, ax_psi = _stacked_pair(fig, outer[1, 1])

    _draw_trajectories(ax_traj, run, colours)
    heading = "(a) Trajectories"
    if n <= 12:
        # One line per order; longer orders do not fit above the panel.
        heading += (
            f"\nclockwise start {format_order(clockwise_order(run, 0))}"
            f"\nclockwise end {format_order(clockwise_order(run, -1))}"
        )
    ax_traj.set_title(heading)
    _draw_errors(ax_err, ax_slide, run, colours)
    pair = _closest_pair(run) if n > MAX_PURSUER_LINES else None
    _draw_accelerations(ax_acc, run, colours, pair)
    _draw_distance(ax_dist, run, collision_radius)
    if pair is not None:
        _draw_spacing_band(ax_psi, run, colours, pair)
    else:
        _draw_spacings(ax_psi, run, colours)
    ax_psi.set_xlabel("time [s]")

    for ax in (ax_err, ax_slide, ax_acc, ax_dist, ax_psi):
        ax.set_xlim(run.times[0], run.times[-1])
        ax.grid(True, alpha=0.3)
    for ax in (ax_err, ax_dist):
        ax.tick_params(labelbottom=False)

    handles = [
        *_pursuer_handles(colours),
        Line2D([], [], ls="none", marker="s", mfc="none", mec="k", label="start"),
        Line2D([], [], ls="none", marker="o", color="k", label="end"),
        Line2D([], [], ls="none", marker="x", color="k", mew=2, label="target"),
        Line2D([], [], ls="--", color="k", lw=1, label="$r_d$ circle"),
    ]
    fig.legend(handles=handles, loc="outside right upper", fontsize=9)
    if title:
        fig.suptitle(title)
    _save(fig, path)
    return fig


def _draw_errors(ax_err: Axes, ax_slide: Axes, run: _Run, colours: Sequence[Colour]) -> None:
    """Panel (b) of the overview: the range errors e_i over the sliding variables S_i."""
    _plot_series(ax_err, run.times, run.range_error, colours)
    ax_err.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax_err.set_ylabel("$e_i$ [m]")
    ax_err.set_title("(b) Error variables and sliding manifold")
    _plot_series(ax_slide, run.times[:-1], run.sliding, colours)
    ax_slide.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    ax_slide.set_ylabel("$S_i$ [m/s]")
    ax_slide.set_xlabel("time [s]")


def _draw_accelerations(
    ax: Axes, run: _Run, colours: Sequence[Colour], pair: tuple[int, int] | None
) -> None:
    """Panel (c) of the overview: one line per pursuer, or (with the closest ``pair`` of a
    swarm) bands over all pursuers with the pair's medians over them."""
    t_step = run.times[:-1]
    if pair is not None:
        n = run.states.shape[1]
        _draw_band(ax, t_step, run.accel)
        for i in pair:
            # Its median in each bin: a chattering pursuer's own samples would cover the band.
            centres, q = _band_quantiles(t_step, run.accel[:, i : i + 1])
            ax.plot(centres, q[2], color=colours[i], lw=1.2, label=f"{_label(i)}, median")
        ax.legend(loc="lower left", fontsize=8, ncols=2, title=_pair_title(run))
        ax.set_title(f"(c) Lateral accelerations: bands over the {n} pursuers")
    else:
        _plot_series(ax, t_step, run.accel, colours)
        ax.set_title("(c) Lateral accelerations")
    ax.set_ylabel("$a_i$ [m/s$^2$]")
    ax.set_xlabel("time [s]")


def _draw_distance(ax: Axes, run: _Run, collision_radius: float) -> None:
    """The upper half of panel (d): the minimum inter-pursuer distance and the collision
    radius [m]."""
    _plot_series(ax, run.times, run.min_distance[:, None], ["k"])
    ax.axhline(
        collision_radius,
        color="k",
        ls="--",
        lw=1.0,
        label=f"collision radius {collision_radius:g} m",
    )
    ax.legend(loc="best", fontsize=8)
    ax.set_ylim(bottom=0.0)
    ax.set_ylabel("$r_{ij}^{\\min}$ [m]")
    ax.set_title("(d) Inter-pursuer distances and angular spacings")


def plot_snapshots(
    traj: TrajectoryLike,
    *,
    times: Sequence[float] = (0.0, 15.0, 35.0),
    path: PathLike | None = None,
    title: str | None = None,
) -> Figure:
    """One panel per requested time [s]: paths so far, positions, headings, target, r_d circle.

    Like the paper's "two pursuers joining the enclosing formation" figure. Each time is shown
    at the nearest sample; times past the end of the run show the last sample. All panels share
    the same limits so that they can be compared.
    """
    run = _load(traj)
    if len(times) == 0:
        raise ValueError("plot_snapshots needs at least one time")
    n = run.states.shape[1]
    colours = _colours(n)
    ncols = min(len(times), 3)
    nrows = -(-len(times) // ncols)
    fig = new_figure((4.3 * ncols + 1.2, 4.3 * nrows))
    grid = fig.add_gridspec(nrows, ncols)
    xlim, ylim = _square_limits(run)
    arrow = 0.07 * (xlim[1] - xlim[0])
    for panel, t in enumerate(times):
        ax = fig.add_subplot(grid[panel // ncols, panel % ncols])
        k = int(np.abs(run.times - t).argmin())
        _draw_scene(ax, run, k)
        pos = run.states[k]
        for i in range(n):
            ax.plot(run.states[: k + 1, i, 0], run.states[: k + 1, i, 1], color=colours[i], lw=1)
            ax.plot(*run.states[0, i, :2], marker="s", mfc="none", mec=colours[i], ms=6)
            # To the left of the heading: clear of the arrow ahead and the trail behind, and
            # outside the circle for a pursuer orbiting clockwise.
            side = -np.sin(pos[i, 2]), np.cos(pos[i, 2])
            ax.annotate(
                _label(i),
                tuple(pos[i, :2]),
                xytext=(7 * side[0], 7 * side[1]),
                textcoords="offset points",
                ha="left" if side[0] > 0 else "right",
                va="bottom" if side[1] > 0 else "top",
                fontsize=8,
                color=colours[i],
            )
        ax.scatter(pos[:, 0], pos[:, 1], c=colours, s=40, edgecolors="k", linewidths=0.5, zorder=3)
        ax.quiver(
            pos[:, 0],
            pos[:, 1],
            arrow * np.cos(pos[:, 2]),
            arrow * np.sin(pos[:, 2]),
            color=colours,
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.006,
            zorder=4,
        )
        ax.set_xlim(xlim)
        ax.set_ylim(ylim)
        ax.set_aspect("equal")
        ax.set_title(f"t = {run.times[k]:.1f} s")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
    fig.legend(handles=_pursuer_handles(colours), loc="outside right upper", fontsize=9)
    if title:
        fig.suptitle(title)
    _save(fig, path)
    return fig


def animate(
    traj: TrajectoryLike,
    path: PathLike,
    *,
    fps: float = 20,
    duration: float | None = None,
    collision_radius: float | None = None,
    trail_seconds: float = 5.0,
) -> PathLike:
    """Write an animation of the run to ``path`` (``.gif``, or ``.mp4`` if ffmpeg is installed).

    By default one second of animation shows one second of simulated time; with ``duration``
    [s] the whole run is squeezed into that long. At most ``MAX_FRAMES`` frames are drawn, so
    long runs play at a lower frame rate rather than faster. Each pursuer leaves a trail of the
    last ``trail_seconds`` [s]. With ``collision_radius`` [m] each pursuer carries a disc of half
    that radius, so two discs touch exactly at a collision, and a disc gets a black rim while
    its pursuer is in one. Obstacles (if the run has any) are grey discs of their radius.
    Returns ``path``.
    """
    run = _load(traj)
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if duration is not None and duration <= 0:
        raise ValueError(f"duration must be positive, got {duration}")

    times = run.times
    ks, frame_rate = _frame_samples(times, fps, duration)
    dt = float(times[1] - times[0]) if len(times) > 1 else 1.0
    trail = max(round(trail_seconds / dt), 0)
    # A few hundred vertices per trail look the same as thousands and draw faster.
    trail_stride = max(1, trail // 200)

    n = run.states.shape[1]
    colours = _colours(n)
    fig = new_figure((7.0, 6.0), dpi=ANIMATION_DPI)
    ax = fig.add_subplot()
    xlim, ylim = _square_limits(run)
    arrow = 0.06 * (xlim[1] - xlim[0])
    moving = run.target_moves
    # The target, its circle and its path so far move with it, drawn every frame.
    target_path, target_circle, target_mark = _moving_target(ax, run) if moving else (None,) * 3
    if not moving:
        _draw_scene(ax, run)
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    trails, dots, heads = _pursuer_artists(ax, run, colours)
    # A legend in the static background, not labels riding along: each moving text costs about
    # as much to draw as everything else in the frame.
    fig.legend(handles=_pursuer_handles(colours), loc="outside right upper", fontsize=8)
    discs = [] if collision_radius is None else _collision_discs(ax, colours, collision_radius)
    obstacles = [
        Circle(tuple(run.obstacles[0, k]), r, color=OBSTACLE_COLOUR, alpha=0.6, lw=0, zorder=2)
        for k, r in enumerate(run.obstacle_radius)
    ]
    for disc in obstacles:
        ax.add_patch(disc)
    clock = ax.set_title(" ", loc="left", fontsize=10)
    # Laying out a new string costs more than drawing the rest of a frame; whole seconds repeat
    # for many frames and hit matplotlib's text cache, and are precise enough for a long run.
    decimals = 0 if times[-1] - times[0] >= 10.0 else 1

    def update(k: int) -> None:
        pos = run.states[k]
        # Counted back from the current sample so that the trail always reaches the pursuer.
        tail = run.states[np.arange(k, max(k - trail, 0) - 1, -trail_stride)]
        for i, line in enumerate(trails):
            line.set_data(tail[:, i, 0], tail[:, i, 1])
        dots.set_offsets(pos[:, :2])
        heads.set_offsets(pos[:, :2])
        heads.set_UVC(arrow * np.cos(pos[:, 2]), arrow * np.sin(pos[:, 2]))
        if discs:
            gaps = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=-1)
            np.fill_diagonal(gaps, np.inf)
            hit = gaps.min(axis=1) <= collision_radius
            for i, disc in enumerate(discs):
                disc.set_center(tuple(pos[i, :2]))
                disc.set_linewidth(2.0 if hit[i] else 0.0)
        for j, disc in enumerate(obstacles):
            disc.set_center(tuple(run.obstacles[k, j]))
        clock.set_text(f"t = {times[k]:.{decimals}f} s")
        if moving:
            stride = max(1, k // MAX_PLOT_POINTS)
            path = run.target_states[k::-stride]
            target_path.set_data(path[:, 0], path[:, 1])
            target_circle.set_center(tuple(run.target_states[k]))
            target_mark.set_data([run.target_states[k, 0]], [run.target_states[k, 1]])

    targets = [target_path, target_circle, target_mark] if moving else []
    dynamic = [*targets, *obstacles, *trails, *discs, dots, heads, clock]
    frames = _blit_frames(fig, dynamic, update, ks)
    save_video(frames, path, fps=frame_rate)
    return path


def _moving_target(ax: Axes, run: _Run) -> tuple[Line2D, Circle, Line2D]:
    """The artists of a moving target in an animation: its path so far, its circle of radius
    r_d and its mark, placed by each frame."""
    target_path = ax.plot([], [], color="k", ls=":", lw=1.2, zorder=1)[0]
    target_circle = Circle((0.0, 0.0), run.radius, fill=False, ls="--", lw=1.0, ec="k")
    ax.add_patch(target_circle)
    target_mark = ax.plot([], [], marker="x", color="k", ms=9, mew=2, ls="none", zorder=5)[0]
    return target_path, target_circle, target_mark


def _pursuer_artists(
    ax: Axes, run: _Run, colours: Sequence[Colour]
) -> tuple[list[Line2D], PathCollection, Quiver]:
    """The pursuers' artists in an animation: trails, dots and heading arrows, placed by each
    frame."""
    n = run.states.shape[1]
    trails = [ax.plot([], [], color=c, lw=1.2)[0] for c in colours]
    dots = ax.scatter(
        run.states[0, :, 0],
        run.states[0, :, 1],
        c=colours,
        s=30,
        edgecolors="k",
        linewidths=0.5,
        zorder=3,
    )
    # Finite start points: a quiver keeps an arrow whose first position is NaN (a schedule's
    # joiner) hidden for good. Each frame sets the positions.
    heads = ax.quiver(
        np.nan_to_num(run.states[0, :, 0]),
        np.nan_to_num(run.states[0, :, 1]),
        np.zeros(n),
        np.zeros(n),
        color=colours,
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.005,
        zorder=4,
    )
    return trails, dots, heads


def _collision_discs(ax: Axes, colours: Sequence[Colour], collision_radius: float) -> list[Circle]:
    """One disc of half ``collision_radius`` [m] per pursuer (two touch exactly at a
    collision), placed by each frame."""
    discs = []
    for colour in colours:
        disc = Circle((0.0, 0.0), collision_radius / 2.0, ec="k", lw=0, zorder=3.5)
        disc.set_facecolor((*colour[:3], 0.3))
        ax.add_patch(disc)
        discs.append(disc)
    return discs


def _frame_samples(
    times: np.ndarray, fps: float, duration: float | None
) -> tuple[np.ndarray, float]:
    """Sample indices to show, and the frame rate [1/s] that plays them over the right span."""
    span = float(duration) if duration is not None else float(times[-1] - times[0])
    n_frames = int(np.clip(round(span * fps), 1, MAX_FRAMES))
    frame_times = np.linspace(times[0], times[-1], n_frames)
    # Coarse runs have fewer samples than requested frames; repeating a sample would only slow
    # the encoder, so drop repeats and stretch the frame time instead.
    ks = np.unique(np.searchsorted(times, frame_times).clip(0, len(times) - 1))
    return ks, (len(ks) / span if span > 0 else fps)


def _blit_frames(
    fig: Figure, dynamic: Sequence[Artist], update: Callable[[int], None], ks: Iterable[int]
) -> Iterator[np.ndarray]:
    """RGB frames (a view of the canvas, valid until the next one) for samples ``ks``.

    Matplotlib's movie writers redraw the whole figure for every frame; with ticks, labels and
    the layout engine that is ~0.1 s a frame, over a minute for a 600-frame run. Drawing the
    static part once and only the moving artists over it is some ten times faster.
    """
    for artist in dynamic:
        artist.set_animated(True)
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg), "figures here are made by new_figure"
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for k in ks:
        update(int(k))
        canvas.restore_region(background)
        for artist in dynamic:
            fig.draw_artist(artist)
        yield np.asarray(canvas.buffer_rgba())[:, :, :3]


@dataclass
class _Run:
    """The arrays of a trajectory, converted to numpy and checked against each other once.

    ``encircle.Trajectory`` hands out the same arrays on every access (no copy); other
    :class:`TrajectoryLike` objects may hold lists, which are converted here, not per frame.
    """

    states: np.ndarray
    times: np.ndarray
    accel: np.ndarray
    sliding: np.ndarray
    nearest: np.ndarray
    range_error: np.ndarray
    los_angle: np.ndarray
    min_distance: np.ndarray
    target: np.ndarray
    radius: float
    obstacles: np.ndarray  # (T+1, m, 2) centres [m]; m = 0 without obstacles
    obstacle_radius: np.ndarray  # (m,) [m]
    target_states: np.ndarray  # (T+1, 2) [m]

    @property
    def target_moves(self) -> bool:
        return bool(np.any(self.target_states != self.target_states[0]))

    # (T+1, n): in the scene at each sample (a schedule's joiners and leavers), or None.
    active: np.ndarray | None = None


def _load(traj: TrajectoryLike) -> _Run:
    """Read and check the arrays, failing early and naming any that does not fit the others."""
    states = np.asarray(traj.states, dtype=float)
    if states.ndim != 3 or states.shape[2] != 3:
        raise ValueError(f"traj.states must have shape (T+1, n, 3), got {states.shape}")
    samples, n = states.shape[:2]
    expected = {
        "times": (samples,),
        "accel": (samples - 1, n),
        "sliding": (samples - 1, n),
        "nearest": (samples - 1, n),
        "range_error": (samples, n),
        "los_angle": (samples, n),
        "min_distance": (samples,),
        "target": (2,),
    }
    arrays = {}
    for name, shape in expected.items():
        arrays[name] = np.asarray(getattr(traj, name))
        if arrays[name].shape != shape:
            raise ValueError(f"traj.{name} must have shape {shape}, got {arrays[name].shape}")
    active = getattr(traj, "active", None)
    if active is not None and not np.all(active):
        # A schedule's joiners before they join and leavers after they leave are not in the
        # scene: their samples are NaN, which is not drawn (and breaks their lines).
        absent = ~np.asarray(active, dtype=bool)
        states = states.copy()
        states[absent] = np.nan
        for name in ("range_error", "los_angle"):
            arrays[name] = np.where(absent, np.nan, arrays[name].astype(float))
        for name in ("accel", "sliding"):
            arrays[name] = np.where(absent[:-1], np.nan, arrays[name].astype(float))
        active = ~absent
    radii = np.asarray(getattr(traj, "obstacle_radius", np.zeros(0)), dtype=float)
    obstacles = np.asarray(getattr(traj, "obstacles", np.zeros((samples, 0, 2))), dtype=float)
    if radii.ndim != 1 or obstacles.shape != (samples, len(radii), 2):
        raise ValueError(
            f"traj.obstacles must have shape {(samples, len(radii), 2)} for "
            f"{len(radii)} obstacle radii, got {obstacles.shape}"
        )
    target_states = getattr(traj, "target_states", None)
    if target_states is None:
        target_states = np.tile(arrays["target"], (samples, 1))
    target_states = np.asarray(target_states, dtype=float)
    if target_states.shape != (samples, 2):
        raise ValueError(
            f"traj.target_states must have shape {(samples, 2)}, got {target_states.shape}"
        )
    return _Run(
        states=states,
        radius=float(traj.radius),
        obstacles=obstacles,
        obstacle_radius=radii,
        target_states=target_states,
        active=None if active is None or np.all(active) else active,
        **arrays,
    )


def new_figure(figsize: tuple[float, float], dpi: float = DPI) -> Figure:
    """A constrained-layout figure of ``figsize`` [in] with its own Agg canvas, leaving pyplot's
    global state alone."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: PathLike | None) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=DPI)


def _label(i: int) -> str:
    return f"P{i + 1}"


def _colours(n: int) -> list[Colour]:
    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [colormaps["tab20"](i) for i in range(n)]
    # Qualitative maps run out; evenly spaced hues at least keep neighbours distinct.
    return [colormaps["turbo"](x) for x in np.linspace(0.05, 0.95, n)]


def _pursuer_handles(colours: Sequence[Colour]) -> list[Line2D]:
    return [Line2D([], [], color=c, lw=2, label=_label(i)) for i, c in enumerate(colours)]


def _stacked_pair(fig: Figure, cell: SubplotSpec) -> tuple[Axes, Axes]:
    grid = cell.subgridspec(2, 1)
    top = fig.add_subplot(grid[0])
    return top, fig.add_subplot(grid[1], sharex=top)


def _envelope(
    t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """Shrink (len(t), m) series to about ``max_points`` by keeping each bin's min and max.

    Plain striding would hide exactly what matters here: the closest approach in r_ij^min and
    the peaks of a chattering sign law.
    """
    if len(t) <= max_points:
        return t, y
    starts = np.linspace(0, len(t), max_points // 2, endpoint=False).astype(int)
    lo = np.minimum.reduceat(y, starts, axis=0)
    hi = np.maximum.reduceat(y, starts, axis=0)
    tt = np.repeat(t[starts], 2)
    yy = np.empty((2 * len(starts), *y.shape[1:]))
    yy[0::2], yy[1::2] = lo, hi
    return tt, yy


def _plot_series(ax: Axes, t: np.ndarray, y: np.ndarray, colours: Sequence[Colour]) -> None:
    tt, yy = _envelope(np.asarray(t), np.asarray(y, dtype=float))
    for i, c in enumerate(colours):
        ax.plot(tt, yy[:, i], color=c, lw=1.0)


def _draw_scene(ax: Axes, run: _Run, k: int = -1) -> None:
    """Target and desired circle at sample ``k`` (default the last), the background of every
    plan-view panel, with the target's path up to ``k`` when it moves."""
    tx, ty = run.target_states[k]
    if run.target_moves:
        path = run.target_states[: (k % len(run.target_states)) + 1]
        ax.plot(path[:, 0], path[:, 1], color="k", ls=":", lw=1.2, zorder=1)
    ax.add_patch(Circle((tx, ty), run.radius, fill=False, ls="--", lw=1.0, ec="k", zorder=1))
    ax.plot(tx, ty, marker="x", color="k", ms=9, mew=2, ls="none", zorder=5)


def _draw_trajectories(ax: Axes, run: _Run, colours: Sequence[Colour]) -> None:
    states = run.states
    stride = max(1, -(-len(states) // MAX_PLOT_POINTS))
    _draw_scene(ax, run)
    # Obstacles: their paths dotted, their discs where the run ends.
    for k, r in enumerate(run.obstacle_radius):
        path = run.obstacles[::stride, k]
        ax.plot(path[:, 0], path[:, 1], color=OBSTACLE_COLOUR, lw=0.8, ls=":")
        end = tuple(run.obstacles[-1, k])
        ax.add_patch(Circle(end, r, color=OBSTACLE_COLOUR, alpha=0.6, lw=0, zorder=2))
    for i, c in enumerate(colours):
        xy = states[::stride, i, :2]
        ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.0)
        # A schedule's joiner starts when it joins, a leaver ends when it leaves (NaN outside).
        present = np.flatnonzero(np.isfinite(states[:, i, 0]))
        if present.size == 0:
            continue
        first, last = states[present[0], i, :2], states[present[-1], i, :2]
        ax.plot(*first, marker="s", mfc="none", mec=c, mew=1.5, ms=7)
        ax.plot(*last, marker="o", color=c, mec="k", mew=0.5, ms=7, zorder=4)
        ax.annotate(
            _label(i),
            tuple(first),
            xytext=(5, 5),
            textcoords="offset points",
            fontsize=8,
            color=c,
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def _draw_spacings(ax: Axes, run: _Run, colours: Sequence[Colour]) -> None:
    """psi_ij = wrap(theta_i - theta_j) over the whole run for each nearest-colliding pair."""
    nearest = np.asarray(run.nearest)
    ks, owners = np.nonzero(nearest >= 0)
    pairs = np.unique(np.stack([owners, nearest[ks, owners]], axis=1), axis=0)
    ax.set_ylabel("$\\psi_{ij}$ [rad]")
    ax.set_ylim(-np.pi, np.pi)
    ax.set_yticks([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi])
    ax.set_yticklabels(["$-\\pi$", "$-\\pi/2$", "0", "$\\pi/2$", "$\\pi$"])
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    if len(pairs) == 0:
        ax.text(
            0.5,
            0.5,
            "no pursuer ever had a nearest colliding pursuer",
            transform=ax.transAxes,
            ha="center",
            va="center",
        )
        return
    theta = np.asarray(run.los_angle, dtype=float)
    many = len(pairs) > MAX_PAIR_LEGEND
    seen: dict[int, int] = {}
    for i, j in pairs:
        psi = wrap_angle(theta[:, i] - theta[:, j])
        tt, yy = _envelope(run.times, psi[:, None])
        tt, yy = _break_wraps(tt, yy[:, 0])
        style = _LINESTYLES[seen.get(i, 0) % len(_LINESTYLES)]
        seen[i] = seen.get(i, 0) + 1
        # Hundreds of pairs (large swarms) only show as a texture; thin lines keep it light.
        ax.plot(
            tt,
            yy,
            color=colours[i],
            ls=style,
            lw=0.5 if many else 1.2,
            alpha=0.5 if many else 1.0,
            label=f"{_label(i)}-{_label(j)}",
        )
    if not many:
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize=8,
            ncols=1 + (len(pairs) - 1) // 8,
            title="$P_i$-$P_j$",
            title_fontsize=8,
        )
    else:
        # A legend that long would be wider than the plot and still unreadable.
        ax.set_title(f"{len(pairs)} pairs, coloured by $P_i$", fontsize=8, loc="right")


def _closest_pair(run: _Run) -> tuple[int, int]:
    """The two pursuers closest together at the sample of the smallest separation."""
    k = int(np.argmin(run.min_distance))
    xy = run.states[k, :, :2]
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(gaps, np.inf)
    i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    return int(min(i, j)), int(max(i, j))


def _pair_title(run: _Run) -> str:
    k = int(np.argmin(run.min_distance))
    return f"closest pair, at t = {run.times[k]:.1f} s"


def _band_quantiles(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bin centres [s] and the ``BAND_QUANTILES`` (rows) of the finite samples of all columns
    of ``y`` in each of about ``BAND_BINS`` time bins (NaN for a bin without any)."""
    starts = np.unique(np.linspace(0, len(t), BAND_BINS, endpoint=False).astype(int))
    ends = np.append(starts[1:], len(t))
    centres = 0.5 * (t[starts] + t[ends - 1])
    out = np.full((len(BAND_QUANTILES), len(starts)), np.nan)
    for b, (lo, hi) in enumerate(zip(starts, ends, strict=True)):
        samples = y[lo:hi].ravel()
        samples = samples[np.isfinite(samples)]
        if samples.size:
            out[:, b] = np.quantile(samples, BAND_QUANTILES)
    return centres, out


def _draw_band(ax: Axes, t: np.ndarray, y: np.ndarray) -> None:
    """The median and the 25-75% and 5-95% bands of ``y``'s columns over time."""
    centres, q = _band_quantiles(np.asarray(t, dtype=float), np.asarray(y, dtype=float))
    ax.fill_between(centres, q[0], q[4], color="0.75", lw=0, label="5-95%")
    ax.fill_between(centres, q[1], q[3], color="0.5", lw=0, label="25-75%")
    ax.plot(centres, q[2], color="k", lw=1.2, label="median")


def _draw_spacing_band(
    ax: Axes, run: _Run, colours: Sequence[Colour], pair: tuple[int, int]
) -> None:
    """Bands of |psi| between each pursuer and its nearest colliding pursuer, and psi_ij of
    the closest pair over the whole run."""
    nearest = np.asarray(run.nearest)
    theta = np.asarray(run.los_angle, dtype=float)[:-1]
    partner = np.take_along_axis(theta, np.maximum(nearest, 0), axis=1)
    spacing = np.where(nearest >= 0, np.abs(wrap_angle(theta - partner)), np.nan)
    ax.set_ylabel("$|\\psi_{iC_i}|$, $\\psi_{ij}$ [rad]")
    ax.set_ylim(-np.pi, np.pi)
    ax.set_yticks([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi])
    ax.set_yticklabels(["$-\\pi$", "$-\\pi/2$", "0", "$\\pi/2$", "$\\pi$"])
    ax.axhline(0.0, color="0.6", lw=0.8, zorder=0)
    if np.isfinite(spacing).any():
        _draw_band(ax, run.times[:-1], spacing)
    i, j = pair
    psi = wrap_angle(theta[:, i] - theta[:, j])
    tt, yy = _envelope(run.times[:-1], psi[:, None])
    tt, yy = _break_wraps(tt, yy[:, 0])
    ax.plot(tt, yy, color=colours[i], lw=1.0, label=f"$\\psi$ {_label(i)}-{_label(j)}")
    ax.legend(loc="lower left", fontsize=7, ncols=4)
    ax.set_title(
        "bands: |spacing| to the nearest colliding pursuer, while there is one",
        fontsize=8,
        loc="right",
    )


def _break_wraps(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Insert NaN where a wrapped angle jumps by more than pi, so no line crosses the panel."""
    jumps = np.nonzero(np.abs(np.diff(y)) > np.pi)[0] + 1
    return np.insert(t.astype(float), jumps, np.nan), np.insert(y, jumps, np.nan)


def _square_limits(run: _Run) -> tuple[tuple[float, float], tuple[float, float]]:
    """Equal-span limits holding the whole run and the r_d circle, with a margin."""
    xy = run.states[:, :, :2].reshape(-1, 2)
    r = run.radius
    lo = np.minimum(np.nanmin(xy, axis=0), run.target_states.min(axis=0) - r)
    hi = np.maximum(np.nanmax(xy, axis=0), run.target_states.max(axis=0) + r)
    centre = (lo + hi) / 2.0
    half = 0.55 * float(np.max(hi - lo))
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)
