"""Tests for encircle.visual.plotting on hand-built trajectories (no engine needed)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import imread
from matplotlib.lines import Line2D
from PIL import Image

from encircle.visual import plotting

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RADIUS = 100.0
SPEED = 40.0


def make_traj(
    n: int = 6,
    steps: int = 200,
    dt: float = 0.05,
    nearest: dict[int, int] | None = None,
) -> SimpleNamespace:
    """Pursuers spiralling clockwise onto the r_d circle about a target at (10, -20) m.

    ``nearest`` maps i -> j: P_j is the nearest colliding pursuer of P_i during the middle
    third of the run.
    """
    target = np.array([10.0, -20.0])
    times = np.arange(steps + 1) * dt
    theta0 = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    e0 = 50.0 + 30.0 * np.arange(n)
    r = RADIUS + e0 * np.exp(-times[:, None] / 2.0)
    theta = theta0 - (SPEED / RADIUS) * times[:, None]
    states = np.empty((steps + 1, n, 3))
    states[..., 0] = target[0] + r * np.cos(theta)
    states[..., 1] = target[1] + r * np.sin(theta)
    states[..., 2] = np.mod(theta - np.pi / 2 + np.pi, 2 * np.pi) - np.pi
    nearest_idx = -np.ones((steps, n), dtype=np.int64)
    for i, j in (nearest or {}).items():
        nearest_idx[steps // 3 : 2 * steps // 3, i] = j
    xy = states[..., :2]
    gaps = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1)
    gaps[:, np.arange(n), np.arange(n)] = np.inf
    return SimpleNamespace(
        states=states,
        times=times,
        accel=-(SPEED**2) / r[:-1],
        sliding=np.diff(r, axis=0) / dt + 0.9 * (r[:-1] - RADIUS),
        nearest=nearest_idx,
        range_error=r - RADIUS,
        los_angle=np.mod(theta + np.pi, 2 * np.pi) - np.pi,
        min_distance=gaps.min(axis=(1, 2)),
        target=target,
        radius=RADIUS,
    )


def assert_png(path: os.PathLike[str], size_inches: tuple[float, float]) -> None:
    assert Path(path).read_bytes().startswith(PNG_SIGNATURE)
    image = imread(path)
    width, height = (round(s * plotting.DPI) for s in size_inches)
    assert image.shape[:2] == (height, width)
    # A blank canvas would have a single colour.
    assert image[..., :3].std() > 0.01


def axis_with_ylabel(fig: Figure, fragment: str) -> Axes:
    (ax,) = [ax for ax in fig.axes if fragment in ax.get_ylabel()]
    return ax


def line_labelled(ax: Axes, label: str) -> Line2D:
    (line,) = [line for line in ax.lines if line.get_label() == label]
    return line


def test_overview_has_six_axes_and_writes_png(tmp_path):
    path = tmp_path / "sub" / "overview.png"
    fig = plotting.plot_overview(
        make_traj(nearest={2: 0}), collision_radius=5.0, path=path, title="t"
    )
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 6
    assert_png(path, tuple(fig.get_size_inches()))
    units = [ax.get_ylabel() for ax in fig.axes]
    assert units == [
        "y [m]",
        "$e_i$ [m]",
        "$S_i$ [m/s]",
        "$a_i$ [m/s$^2$]",
        "$r_{ij}^{\\min}$ [m]",
        "$\\psi_{ij}$ [rad]",
    ]


def test_overview_titles_the_clockwise_orders():
    fig = plotting.plot_overview(make_traj(), collision_radius=5.0)
    # Evenly spaced, all turning together: the order never changes.
    assert "start P2-P1-P6-P5-P4-P3\nclockwise end P2-P1-P6-P5-P4-P3" in fig.axes[0].get_title()


def test_overview_colours_each_pursuer_alike_in_every_panel():
    fig = plotting.plot_overview(make_traj(n=4), collision_radius=5.0)
    legend_colours = [h.get_color() for h in fig.legends[0].legend_handles[:4]]
    accel_colours = [line.get_color() for line in axis_with_ylabel(fig, "a_i").lines]
    traj_colours = [line.get_color() for line in fig.axes[0].lines[1::3]]
    assert len(set(map(tuple, legend_colours))) == 4
    assert [tuple(c) for c in accel_colours] == [tuple(c) for c in legend_colours]
    assert [tuple(c) for c in traj_colours] == [tuple(c) for c in legend_colours]


def test_overview_spacing_panel_shows_each_nearest_pair():
    traj = make_traj(nearest={2: 0, 5: 4})
    fig = plotting.plot_overview(traj, collision_radius=7.5)
    ax = axis_with_ylabel(fig, "psi")
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["P3-P1", "P6-P5"]
    # Drawn over the whole run, not just while the pair was active.
    finite = np.asarray(line_labelled(ax, "P3-P1").get_xdata(), dtype=float)
    finite = finite[np.isfinite(finite)]
    assert finite.min() == traj.times[0] and finite.max() == traj.times[-1]
    dist = axis_with_ylabel(fig, "min")
    assert any(np.all(np.asarray(line.get_ydata()) == 7.5) for line in dist.lines)


def test_overview_spacing_is_wrapped_and_unbroken_by_jumps():
    traj = make_traj(nearest={1: 0})
    # Make P2 overtake P1 once, so psi_21 crosses zero and passes through +-pi.
    traj.los_angle[:, 1] = traj.los_angle[:, 0] + np.linspace(-3.0, 3.5, len(traj.times))
    fig = plotting.plot_overview(traj, collision_radius=5.0)
    ax = axis_with_ylabel(fig, "psi")
    y = np.asarray(line_labelled(ax, "P2-P1").get_ydata(), dtype=float)
    assert np.nanmin(y) >= -np.pi and np.nanmax(y) < np.pi
    assert np.isnan(y).sum() == 1
    assert np.nanmax(np.abs(np.diff(y))) < np.pi


def test_overview_says_when_no_pair_was_nearest():
    fig = plotting.plot_overview(make_traj(), collision_radius=5.0)
    texts = [t.get_text() for t in axis_with_ylabel(fig, "psi").texts]
    assert any("no pursuer" in t for t in texts)


def test_overview_thins_long_runs_but_keeps_the_closest_approach():
    traj = make_traj(n=12, steps=20_000, dt=0.005, nearest={3: 2})
    dip = 12_345
    traj.min_distance[dip] = 0.5
    fig = plotting.plot_overview(traj, collision_radius=5.0)
    for ax in fig.axes[1:]:
        for line in ax.lines:
            assert len(line.get_xdata()) <= plotting.MAX_PLOT_POINTS + 2
    (curve,) = [line for line in axis_with_ylabel(fig, "min").lines if len(line.get_xdata()) > 2]
    assert np.min(curve.get_ydata()) == 0.5


def test_overview_of_many_pursuers_shows_bands_and_the_closest_pair():
    traj = make_traj(n=12, nearest={3: 2, 7: 6})
    # P6 and P9 (indices 5 and 8) meet once, the run's closest approach.
    dip = 120
    traj.states[dip, 8, :2] = traj.states[dip, 5, :2] + [0.5, 0.0]
    traj.min_distance[dip] = 0.5
    fig = plotting.plot_overview(traj, collision_radius=5.0)
    acc = axis_with_ylabel(fig, "a_i")
    assert [line.get_label() for line in acc.lines] == ["median", "P6, median", "P9, median"]
    np.testing.assert_allclose(
        line_labelled(acc, "P6, median").get_ydata(),
        plotting._band_quantiles(traj.times[:-1], traj.accel[:, 5:6])[1][2],
    )
    assert len(acc.collections) == 2  # the 25-75% and 5-95% bands
    assert "t = 6.0 s" in acc.get_legend().get_title().get_text()
    centres, median = (np.asarray(v) for v in line_labelled(acc, "median").get_data())
    k = np.searchsorted(traj.times[:-1], centres[10])
    # Each bin's median pools every pursuer's samples in it.
    lo, hi = k - 1, k + 1
    assert np.min(traj.accel[lo:hi]) <= median[10] <= np.max(traj.accel[lo:hi])
    psi = axis_with_ylabel(fig, "psi")
    assert [line.get_label() for line in psi.lines][-1] == "$\\psi$ P6-P9"
    # The band of |psi| exists only while some pursuer has a nearest colliding pursuer.
    centres, median = (np.asarray(v) for v in line_labelled(psi, "median").get_data())
    active = (centres > traj.times[len(traj.times) // 3] + 0.2) & (
        centres < traj.times[2 * len(traj.times) // 3] - 0.2
    )
    assert np.isfinite(median[active]).all() and (median[active] >= 0).all()
    assert np.isnan(median[centres < traj.times[len(traj.times) // 3] - 0.2]).all()


def test_band_quantiles_pool_the_samples_of_each_bin():
    t = np.arange(600.0)
    y = np.stack([t, -t, np.full_like(t, np.nan)], axis=1)
    centres, q = plotting._band_quantiles(t, y)
    assert len(centres) == plotting.BAND_BINS == q.shape[1]
    # Bin 0 holds samples 0 and 1 of both finite columns: 0, 1, 0, -1.
    assert centres[0] == 0.5
    np.testing.assert_allclose(q[:, 0], np.quantile([0, 1, 0, -1], plotting.BAND_QUANTILES))
    _, empty = plotting._band_quantiles(t, np.full((600, 2), np.nan))
    assert np.isnan(empty).all()


def test_snapshots_one_panel_per_time_and_clip_past_the_end(tmp_path):
    path = tmp_path / "snap.png"
    traj = make_traj(steps=200, dt=0.05)
    fig = plotting.plot_snapshots(traj, times=(0.0, 4.0, 99.0, -3.0), path=path)
    assert len(fig.axes) == 4
    assert [ax.get_title() for ax in fig.axes] == [
        "t = 0.0 s",
        "t = 4.0 s",
        "t = 10.0 s",
        "t = 0.0 s",
    ]
    # The trail of the clipped panel runs over the whole trajectory.
    assert max(len(line.get_xdata()) for line in fig.axes[2].lines) == len(traj.times)
    assert_png(path, tuple(fig.get_size_inches()))


def test_snapshots_default_times_make_three_panels():
    assert len(plotting.plot_snapshots(make_traj()).axes) == 3


@pytest.mark.parametrize(
    ("duration", "fps", "frames", "frame_ms"),
    [(None, 10, 20, 100), (1.0, 4, 4, 250)],
)
def test_animate_writes_gif_at_requested_speed(tmp_path, duration, fps, frames, frame_ms):
    # 2 s of simulated time.
    traj = make_traj(n=3, steps=40, dt=0.05)
    path = tmp_path / "run.gif"
    out = plotting.animate(traj, path, fps=fps, duration=duration, collision_radius=8.0)
    assert out == path
    with Image.open(path) as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == frames
        assert gif.info["duration"] == frame_ms
        first = np.asarray(gif.convert("RGB"))
        gif.seek(frames - 1)
        last = np.asarray(gif.convert("RGB"))
    assert first.shape == (480, 560, 3)
    assert (first != last).any()


def test_frame_samples_cap_long_runs_and_keep_real_speed():
    times = np.arange(60_001) * 0.01
    ks, rate = plotting._frame_samples(times, fps=20, duration=None)
    assert len(ks) == plotting.MAX_FRAMES
    assert ks[0] == 0 and ks[-1] == len(times) - 1
    assert len(ks) / rate == pytest.approx(600.0)
    # Fewer samples than frames: each sample once, still over the whole span.
    ks, rate = plotting._frame_samples(np.arange(5) * 1.0, fps=20, duration=None)
    assert list(ks) == [0, 1, 2, 3, 4]
    assert len(ks) / rate == pytest.approx(4.0)


def test_mp4_without_ffmpeg_raises(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    path = tmp_path / "run.mp4"
    with pytest.raises(RuntimeError, match="ffmpeg"):
        plotting.animate(make_traj(n=2, steps=10), path)
    assert not path.exists()


def test_animate_rejects_other_formats(tmp_path):
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        plotting.animate(make_traj(n=2, steps=10), tmp_path / "run.avi")


def test_mismatched_arrays_are_named():
    traj = make_traj()
    traj.accel = traj.accel[:-1]
    with pytest.raises(ValueError, match=r"traj\.accel"):
        plotting.plot_overview(traj, collision_radius=5.0)


def test_module_leaves_pyplot_alone(tmp_path):
    # In a fresh interpreter, since other tests may import pyplot themselves.
    code = (
        "import sys, types, numpy as np\n"
        "from encircle.visual import plotting\n"
        "t = types.SimpleNamespace(states=np.random.rand(3, 2, 3), times=np.arange(3.0),\n"
        "    accel=np.zeros((2, 2)), sliding=np.zeros((2, 2)), nearest=-np.ones((2, 2), int),\n"
        "    range_error=np.zeros((3, 2)), los_angle=np.zeros((3, 2)),\n"
        "    min_distance=np.ones(3), target=np.zeros(2), radius=1.0)\n"
        "plotting.plot_snapshots(t, times=(1.0,), path=sys.argv[1])\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "DISPLAY": ""}
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "o.png")], check=True, env=env)
