"""Tests of the video writer (encircle.visual.video) on frames of the numpy renderer."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from encircle.visual.render import HIGHLIGHT_RGB, Renderer
from encircle.visual.video import save_video


def distinct_frames(count: int, width: int = 64, height: int = 48) -> list[np.ndarray]:
    r = Renderer(width=width, height=height, extent=150.0)
    angles = np.linspace(0.0, np.pi, count)
    return [
        r.draw(np.array([[100 * np.cos(a), 100 * np.sin(a)]]), np.array([a]), np.zeros(2))
        for a in angles
    ]


def test_gif_round_trip(tmp_path: Path) -> None:
    path = save_video(distinct_frames(5), tmp_path / "clip.gif", fps=20)
    assert path == tmp_path / "clip.gif"
    with Image.open(path) as im:
        assert im.n_frames == 5
        assert im.size == (64, 48)
        assert im.info["duration"] == 50
        assert im.info["loop"] == 0


def read_gif(path: Path) -> list[np.ndarray]:
    """Every frame of the GIF at `path`, as RGB."""
    frames = []
    with Image.open(path) as im:
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
    return frames


def test_gif_keeps_exact_colours_of_flat_frames_even_new_ones(tmp_path: Path) -> None:
    """A pursuer that turns red (highlighted) only in the last frame stays exactly red."""
    r = Renderer(width=64, height=48, extent=150.0)
    pos, heading, target = np.array([[40.0, 0.0]]), np.array([1.0]), np.zeros(2)
    frames = [r.draw(pos * (1 + k / 10), heading, target) for k in range(3)]
    frames.append(r.draw(pos, heading, target, highlight=np.array([True])))
    back = read_gif(save_video(frames, tmp_path / "clip.gif", fps=10))
    assert len(back) == 4
    for original, decoded in zip(frames, back, strict=True):
        assert np.array_equal(original, decoded)
    assert (back[-1] == HIGHLIGHT_RGB).all(axis=-1).any()


def test_gif_of_many_colours_maps_every_frame_onto_one_palette(tmp_path: Path) -> None:
    """Anti-aliased frames (> 256 colours): unchanged pixels stay identical between frames."""
    yy, xx = np.mgrid[0:48, 0:64]
    first = np.stack([xx * 4, yy * 5, (xx + yy) * 2], axis=-1).astype(np.uint8)  # 3072 colours
    second = first.copy()
    second[10:20, 10:20] = (255, 0, 0)
    back = read_gif(save_video([first, second], tmp_path / "clip.gif", fps=10))
    assert len(back) == 2
    outside = np.ones(first.shape[:2], bool)
    outside[10:20, 10:20] = False
    assert np.array_equal(back[0][outside], back[1][outside])
    assert np.abs(back[0].astype(int) - first).max() <= 48
    # The first frame made the palette: its colours come back closely.
    assert np.abs(back[0].astype(int) - first).mean() < 4


def test_mp4_without_ffmpeg_raises_runtime_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match="ffmpeg"):
        save_video(distinct_frames(2), tmp_path / "clip.mp4")
    assert not (tmp_path / "clip.mp4").exists()


@pytest.mark.skipif(shutil.which("ffprobe") is None, reason="ffmpeg/ffprobe not installed")
def test_mp4_with_ffmpeg_pads_odd_size(tmp_path: Path) -> None:
    path = save_video(distinct_frames(6, width=63, height=47), tmp_path / "clip.mp4", fps=10)
    probe = subprocess.run(
        [
            "ffprobe",
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,pix_fmt,nb_read_frames",
            "-of",
            "json",
            str(path),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    stream = json.loads(probe.stdout)["streams"][0]
    assert (stream["width"], stream["height"]) == (64, 48)
    assert stream["pix_fmt"] == "yuv420p"
    assert int(stream["nb_read_frames"]) == 6


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg not installed")
def test_mp4_ffmpeg_failure_raises_runtime_error(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="ffmpeg exited"):
        save_video(distinct_frames(2), tmp_path / "no-such-dir" / "clip.mp4")


@pytest.mark.parametrize(
    ("kwargs", "frames", "match"),
    [
        ({"path": "clip.avi"}, None, "suffix"),
        ({"path": "clip.gif", "fps": 0}, None, "fps"),
        ({"path": "clip.gif"}, [], "empty"),
        ({"path": "clip.gif"}, [np.zeros((4, 4), np.uint8)], r"frames\[0\]"),
        ({"path": "clip.gif"}, [np.zeros((4, 4, 3), np.float64)], r"frames\[0\]"),
        (
            {"path": "clip.gif"},
            [np.zeros((4, 4, 3), np.uint8), np.zeros((4, 6, 3), np.uint8)],
            r"frames\[1\]",
        ),
    ],
)
def test_bad_video_arguments_raise_value_error(
    tmp_path: Path, kwargs: dict, frames, match: str
) -> None:
    kwargs = {**kwargs, "path": tmp_path / kwargs["path"]}
    with pytest.raises(ValueError, match=match):
        save_video(distinct_frames(2) if frames is None else frames, **kwargs)
