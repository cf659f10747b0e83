"""Frames per second of ``encircle.visual.render.Renderer.draw`` against matplotlib's Agg backend.

Both draw the same 700x700 scene for each n: n pursuers in palette colours, the dashed desired
circle r_d = 100 m and the target, in a view of half-width 300 m centred on the target. The
pursuers spiral in (radius 160 m -> 100 m) while revolving clockwise, so every frame differs.
Matplotlib redraws a scatter plus a Circle patch per frame (``fig.canvas.draw()``) and copies
``buffer_rgba()`` to an HxWx3 array, the way an ``rgb_array`` render would hand it out.
encircle also draws heading ticks and a grid, which the matplotlib scene leaves out.

Each rate is the best of ``--repeat`` timed runs (least disturbed by other load on the machine).

    python benchmarks/bench_render.py --frames 3000 --n 6 20
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys
import time
from collections.abc import Callable

import numpy as np

from encircle.visual.render import PALETTE_RGB, Renderer

WIDTH = HEIGHT = 700
RADIUS_M = 100.0
EXTENT_M = 300.0
STATES = 256


def scene(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (STATES, n, 2) [m], headings (STATES, n) [rad] and the target (2,) [m]."""
    t = np.linspace(0.0, 1.0, STATES)[:, None]
    phase = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)[None, :] - 2.0 * np.pi * t
    r = RADIUS_M + 60.0 * np.exp(-4.0 * t)
    positions = np.stack([r * np.cos(phase), r * np.sin(phase)], axis=-1)
    headings = phase - np.pi / 2.0
    return positions, headings, np.zeros(2)


def rate(draw: Callable[[int], object], frames: int, repeat: int) -> float:
    """Best frames/s over ``repeat`` runs of ``frames`` calls of ``draw(k)``."""
    for k in range(min(frames, 20)):
        draw(k)
    best = 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        for k in range(frames):
            draw(k)
        best = max(best, frames / (time.perf_counter() - start))
    return best


def encircle_draw(n: int, *, reuse: bool) -> Callable[[int], object]:
    positions, headings, target = scene(n)
    renderer = Renderer(width=WIDTH, height=HEIGHT, extent=EXTENT_M, radius=RADIUS_M)
    buffer = np.empty((HEIGHT, WIDTH, 3), np.uint8) if reuse else None

    def draw(k: int) -> object:
        i = k % STATES
        return renderer.draw(positions[i], headings[i], target, out=buffer)

    return draw


def matplotlib_draw(n: int) -> Callable[[int], object]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    positions, _, target = scene(n)
    # A bare Figure on an Agg canvas: no pyplot state and no display needed.
    fig = Figure(figsize=(WIDTH / 100, HEIGHT / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(-EXTENT_M, EXTENT_M)
    ax.set_ylim(-EXTENT_M, EXTENT_M)
    ax.set_axis_off()
    ax.add_patch(Circle((0.0, 0.0), RADIUS_M, fill=False, linestyle="--", edgecolor="0.6"))
    ax.plot([0.0], [0.0], "k+", markersize=12, markeredgewidth=2)
    colours = np.array(PALETTE_RGB)[np.arange(n) % len(PALETTE_RGB)] / 255.0
    dots = ax.scatter(positions[0, :, 0], positions[0, :, 1], s=80, c=colours)

    def draw(k: int) -> object:
        dots.set_offsets(positions[k % STATES] - target)
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    frame = draw(0)
    assert frame.shape == (HEIGHT, WIDTH, 3), frame.shape
    return draw


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000, help="timed frames per encircle run")
    parser.add_argument(
        "--mpl-frames", type=int, default=200, help="timed frames per matplotlib run"
    )
    parser.add_argument("--n", type=int, nargs="+", default=[6, 20], help="pursuer counts")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs; the best is reported")
    args = parser.parse_args()

    import matplotlib

    print("command:", shlex.join([sys.executable, *sys.argv]))
    print(
        f"machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}, "
        f"matplotlib {matplotlib.__version__}"
    )
    print(f"frame: {WIDTH}x{HEIGHT} RGB uint8, best of {args.repeat} runs")
    print()
    header = (
        f"{'n':>4} {'encircle fresh':>16} {'encircle out=':>16} {'matplotlib Agg':>16} "
        f"{'fresh/mpl':>10}"
    )
    print(header)
    print("-" * len(header))
    for n in args.n:
        fresh = rate(encircle_draw(n, reuse=False), args.frames, args.repeat)
        reused = rate(encircle_draw(n, reuse=True), args.frames, args.repeat)
        mpl = rate(matplotlib_draw(n), args.mpl_frames, args.repeat)
        print(
            f"{n:>4} {fresh:>12.0f} f/s {reused:>12.0f} f/s {mpl:>12.1f} f/s {fresh / mpl:>9.1f}x"
        )


if __name__ == "__main__":
    main()
