"""The one video writer: RGB frames to an animated GIF (Pillow) or an MP4 (ffmpeg).

Used by :func:`encircle.visual.plotting.animate` (matplotlib frames) and
:func:`encircle.visual.recording.record_episode` (frames of
:class:`encircle.visual.render.Renderer`). Frames are consumed one at a time, so a caller may hand
over a view of a buffer that it overwrites for the next frame.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Iterator
from numbers import Real
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from encircle.exceptions import ConfigError, ShapeError, UnknownOptionError

__all__ = ["save_video"]

# A GIF palette holds 256 colours.
GIF_COLOURS = 256


def save_video(
    frames: Iterable[NDArray[np.uint8]], path: str | os.PathLike[str], *, fps: float = 30
) -> Path:
    """Writes ``(H, W, 3)`` uint8 RGB frames to ``path`` at ``fps`` frames per second [1/s].

    ``.gif`` is written with Pillow, looping forever, each frame shown for 1/fps s rounded to
    the millisecond. Pillow merges consecutive identical frames into one longer frame, so the
    GIF may hold fewer frames than given while keeping the timing. Frames of at most 256
    colours (flat drawings such as the Renderer's) keep their exact colours, each frame with
    its own palette. When the first frame has more colours (anti-aliased figures), every frame
    is mapped onto one palette made from the first frame, which should therefore show every
    colour of the film (others are drawn in the nearest one): that keeps unchanged pixels
    identical from frame to frame, so the file stores little more than the moving parts, and
    maps each frame by a nearest-colour lookup instead of building a palette for it.

    ``.mp4`` is encoded by an ``ffmpeg`` executable found on ``PATH`` (H.264 where available,
    yuv420p, odd sizes padded by one pixel to even). All frames must have the same size.
    Returns ``path`` as a :class:`Path`.

    Raises:
        UnknownOptionError: the suffix is neither ``.gif`` nor ``.mp4``.
        ConfigError: ``fps`` is not a finite number > 0, or there are no frames.
        ShapeError: a frame is not ``(H, W, 3)`` uint8 or differs in size from the first.
        RuntimeError: ``.mp4`` requested but ``ffmpeg`` is not on ``PATH``, or ffmpeg failed.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise UnknownOptionError(
            f"path must end in .gif or .mp4, got suffix {path.suffix!r} ({path})"
        )
    if isinstance(fps, bool) or not isinstance(fps, Real) or not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps must be a finite real number > 0, got {fps!r}")
    if suffix == ".gif":
        _save_gif(_checked_frames(frames), path, float(fps))
    else:
        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg is None:
            raise RuntimeError(
                "writing .mp4 needs the ffmpeg executable, which is not on PATH; install ffmpeg "
                "(e.g. apt-get install ffmpeg) or save as .gif"
            )
        _save_mp4(_checked_frames(frames), path, float(fps), ffmpeg)
    return path


def _checked_frames(frames: Iterable[NDArray[np.uint8]]) -> Iterator[NDArray[np.uint8]]:
    """Yields frames as C-contiguous arrays, checking each against the first one's shape."""
    shape: tuple[int, ...] | None = None
    for index, frame in enumerate(frames):
        arr = np.asarray(frame)
        if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3 or 0 in arr.shape:
            raise ShapeError(
                f"frames[{index}] must be a (H, W, 3) uint8 array, "
                f"got dtype {arr.dtype} shape {arr.shape}"
            )
        if shape is None:
            shape = arr.shape
        elif arr.shape != shape:
            raise ShapeError(
                f"frames[{index}] has shape {arr.shape}, but the first frame has shape {shape}"
            )
        yield np.ascontiguousarray(arr)
    if shape is None:
        raise ConfigError("frames is empty; a video needs at least one frame")


def _save_gif(frames: Iterator[NDArray[np.uint8]], path: Path, fps: float) -> None:
    from PIL import Image

    head = next(frames)
    first = Image.fromarray(head)
    if first.getcolors(GIF_COLOURS) is not None:
        # Few colours: Pillow gives each frame an exact palette of its own.
        images = [first] + [Image.fromarray(frame) for frame in frames]
    else:
        palette = first.quantize(colors=GIF_COLOURS, method=Image.Quantize.FASTOCTREE)
        # The first frame is mapped like the others (nearest palette colour, no dithering):
        # the octree's own assignment differs in places, which would make still pixels flicker.
        images = [
            Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE)
            for frame in itertools.chain([head], frames)
        ]
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=round(1000.0 / fps), loop=0
    )


def _save_mp4(frames: Iterator[NDArray[np.uint8]], path: Path, fps: float, ffmpeg: str) -> None:
    first = next(frames)
    height, width = first.shape[:2]
    cmd = [
        ffmpeg,
        "-y",
        "-loglevel",
        "error",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{width}x{height}",
        "-r",
        f"{fps:.6g}",
        "-i",
        "-",
        "-an",
        # yuv420p halves the chroma resolution, so both sides must be even; players other than
        # ffmpeg's own refuse h264 in the default 4:4:4 chroma layout.
        "-vf",
        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-pix_fmt",
        "yuv420p",
        str(path),
    ]
    # stderr goes to a file, not a pipe, so a chatty ffmpeg cannot block while we fill stdin.
    with tempfile.TemporaryFile() as errors:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=errors)
        assert proc.stdin is not None
        try:
            for frame in itertools.chain([first], frames):
                proc.stdin.write(frame.data)
        except BrokenPipeError:
            pass  # ffmpeg quit early; its exit status and message are reported below.
        except BaseException:
            proc.kill()
            proc.wait()
            path.unlink(missing_ok=True)
            raise
        finally:
            with contextlib.suppress(BrokenPipeError):
                proc.stdin.close()
        code = proc.wait()
        if code != 0:
            path.unlink(missing_ok=True)
            errors.seek(0)
            detail = errors.read().decode(errors="replace").strip()[-2000:]
            raise RuntimeError(f"ffmpeg exited with status {code} writing {path}: {detail}")
