"""Headless numpy frame renderer for target-enclosing scenes.

Units: world positions, the desired radius ``r_d``, the sensing range and the collision radius are
in metres [m]; headings are in radians [rad], counter-clockwise from the world +x axis. The image
has +y pointing up, like the world.

The view is a square of half-width ``extent`` [m] centred on the target, so the target always sits
at the image centre and the static parts of the scene (grid, dashed ``r_d`` circle, target marker)
are drawn once into a cached background. A frame is that background plus, for each pursuer, a
filled disk in its palette colour and a dark heading tick. Everything per frame is painted through
precomputed pixel-offset stencils with vectorised numpy indexing, so a 700x700 frame with 20
pursuers costs a fraction of a millisecond (``benchmarks/bench_render.py`` measures it).

The background carries a scale bar in metres; :func:`stamp_time` writes the simulated time into
a frame. Pillow draws their text (without anti-aliasing, so frames stay flat-coloured and GIFs
keep exact colours); :func:`encircle.visual.video.save_video` writes the frames to a file.
"""

from __future__ import annotations

import functools
import math
from numbers import Real

import numpy as np
from numpy.typing import ArrayLike, NDArray

from encircle.extras import needed

with needed("encircle.visual.render"):
    from PIL import Image, ImageDraw, ImageFont

__all__ = ["Renderer", "stamp_time"]

BACKGROUND_RGB = (255, 255, 255)
GRID_RGB = (232, 232, 232)
CIRCLE_RGB = (150, 150, 150)
TARGET_RGB = (0, 0, 0)
DEAD_RGB = (175, 175, 175)
OBSTACLE_RGB = (90, 90, 90)
HIGHLIGHT_RGB = (230, 0, 0)
# Tableau-10 without its red and grey, which are reserved for highlighted and dead pursuers.
PALETTE_RGB = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
)

_GRID_SPACING_M = 100.0
# Denser grid lines than this would turn the whole view grey instead of giving a sense of scale.
_MIN_GRID_SPACING_PX = 10.0
_MIN_DISK_RADIUS_PX = 5.0
_TICK_BEYOND_DISK_PX = 9.0
_TARGET_ARM_PX = 8
_DASH_PERIOD_PX = 16.0
_DASH_ON_FRACTION = 0.6
TEXT_RGB = (0, 0, 0)
_TEXT_PX = 16
_MARGIN_PX = 8
# The scale bar is the longest of 1, 2 or 5 x 10^k m that fits in this share of the width.
_SCALE_BAR_FRACTION = 0.25
_SCALE_BAR_THICKNESS_PX = 3


@functools.cache
def _font() -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=_TEXT_PX)


def _scale_bar_length(metres: float) -> float:
    """The longest 1, 2 or 5 x 10^k [m] not above `metres` (> 0)."""
    power = 10.0 ** math.floor(math.log10(metres))
    return max(m * power for m in (1.0, 2.0, 5.0) if m * power <= metres)


def _draw_text(frame: NDArray[np.uint8], xy: tuple[int, int], text: str, *, box: bool) -> None:
    """Writes `text` in black with its top-left corner at pixel `xy` (column, row) into the
    frame, on a white box when `box` (so it stays legible over pursuers and grid)."""
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    # Aliased glyphs: two colours only, so GIFs keep each frame's exact palette.
    draw.fontmode = "1"
    if box:
        left, top, right, bottom = draw.textbbox(xy, text, font=_font())
        draw.rectangle((left - 3, top - 2, right + 3, bottom + 2), fill=BACKGROUND_RGB)
    draw.text(xy, text, fill=TEXT_RGB, font=_font())
    frame[...] = np.asarray(image)


def stamp_time(frame: NDArray[np.uint8], time: float) -> NDArray[np.uint8]:
    """Writes the simulated time [s] as ``t = 12.34 s`` into the top-left corner of an RGB
    ``(H, W, 3)`` uint8 frame, in place, and returns the frame."""
    t = _check_real("time", time, positive=False)
    if not (isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.ndim == 3):
        raise ValueError(f"frame must be a (H, W, 3) uint8 array, got {type(frame).__name__}")
    # Only the corner goes through Pillow: copying whole frames would cost more than drawing them.
    rows, cols = (
        min(frame.shape[0], 2 * (_MARGIN_PX + _TEXT_PX)),
        min(frame.shape[1], 14 * _TEXT_PX),
    )
    corner = np.ascontiguousarray(frame[:rows, :cols])
    _draw_text(corner, (_MARGIN_PX, _MARGIN_PX), f"t = {t:.2f} s", box=True)
    frame[:rows, :cols] = corner
    return frame


def _check_int(name: str, value: object, *, minimum: int) -> int:
    if isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= minimum:
        return int(value)
    allowed = "a positive int" if minimum == 1 else f"an int >= {minimum}"
    raise ValueError(f"{name} must be {allowed}, got {value!r}")


def _check_real(name: str, value: object, *, positive: bool) -> float:
    if isinstance(value, Real) and not isinstance(value, bool):
        x = float(value)
        if math.isfinite(x) and (x > 0.0 if positive else x >= 0.0):
            return x
    allowed = "> 0" if positive else ">= 0"
    raise ValueError(f"{name} must be a finite real number {allowed}, got {value!r}")


def _check_bool(name: str, value: object) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ValueError(f"{name} must be a bool, got {value!r}")


def _as_float_array(name: str, value: ArrayLike, shape: tuple[int | None, ...]) -> NDArray:
    """Converts ``value`` to float64 and checks its shape (None = any length) and finiteness."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a float array of shape {_fmt(shape)}: {exc}") from None
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    ):
        raise ValueError(f"{name} must have shape {_fmt(shape)}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} must be finite, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def _as_mask(name: str, value: ArrayLike | None, n: int) -> NDArray | None:
    if value is None:
        return None
    arr = np.asarray(value)
    # Integer arrays are refused rather than cast, because [0, 2] reads like indices, not flags.
    if arr.dtype != np.bool_ or arr.shape != (n,):
        raise ValueError(
            f"{name} must be a bool array of shape ({n},), got dtype {arr.dtype} shape {arr.shape}"
        )
    return arr


def _fmt(shape: tuple[int | None, ...]) -> str:
    inner = ", ".join("n" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def _as_void(rgb: NDArray) -> NDArray:
    """Views a C-contiguous (..., 3) uint8 array as (...) elements of 3 bytes each."""
    return np.ascontiguousarray(rgb).view(np.dtype("V3"))[..., 0]


def _disk_offsets(radius: float) -> tuple[NDArray, NDArray]:
    r = math.ceil(radius)
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    # The half-pixel margin rounds the disk's outline instead of leaving single-pixel nubs.
    keep = dr**2 + dc**2 <= (radius + 0.5) ** 2
    return dr[keep].astype(np.intp), dc[keep].astype(np.intp)


def _ring_offsets(radius: float) -> tuple[NDArray, NDArray]:
    r = math.ceil(radius) + 1
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    keep = np.abs(np.hypot(dr, dc) - radius) <= 0.5
    return dr[keep].astype(np.intp), dc[keep].astype(np.intp)


class Renderer:
    """Draws target-enclosing scenes into ``(height, width, 3)`` uint8 RGB frames with numpy.

    Args:
        width, height: image size [px], positive ints.
        extent: half-width [m] of the square world view centred on the target. The shorter image
            side spans ``2 * extent``. Default ``3 * radius``: pursuers up to ``3 r_d`` from the
            target along the axes are in view.
        radius: desired enclosing radius ``r_d`` [m], drawn as a dashed grey circle.
        sensing_range: sensing range ``r_s`` [m], drawn as a ring around each live pursuer when
            ``show_sensing`` is true.
        collision_radius: collision distance ``d_c`` [m]. Each pursuer disk has radius ``d_c / 2``
            so that two disks overlap exactly when the pair is in collision; disks never shrink
            below 5 px, so at coarse zoom they overlap earlier than that.
        show_sensing: draw the sensing-range ring of each live pursuer.
        trail: number of past positions kept per pursuer and drawn as small light dots (0: none).
            Trails are world-frame paths shown relative to the current target; they are cleared
            by :meth:`reset` and whenever the number of pursuers changes.

    A light grid every 100 m (in the target frame) gives a sense of scale; it is left out when its
    lines would be closer than 10 px. A scale bar in the bottom-left corner, labelled in metres,
    spans the longest 1, 2 or 5 x 10^k m that fits in a quarter of the width.
    """

    def __init__(
        self,
        *,
        width: int = 700,
        height: int = 700,
        extent: float | None = None,
        radius: float = 100.0,
        sensing_range: float = 50.0,
        collision_radius: float | None = None,
        show_sensing: bool = False,
        trail: int = 0,
    ) -> None:
        self._width = _check_int("width", width, minimum=1)
        self._height = _check_int("height", height, minimum=1)
        self._radius = _check_real("radius", radius, positive=True)
        self._extent = (
            3.0 * self._radius if extent is None else _check_real("extent", extent, positive=True)
        )
        self._sensing_range = _check_real("sensing_range", sensing_range, positive=True)
        if collision_radius is None:
            from encircle.config import EnvConfig

            collision_radius = EnvConfig().collision_radius
        self._collision_radius = _check_real("collision_radius", collision_radius, positive=False)
        self._show_sensing = _check_bool("show_sensing", show_sensing)
        self._trail = _check_int("trail", trail, minimum=0)

        self._scale = min(self._width, self._height) / (2.0 * self._extent)
        disk_px = max(_MIN_DISK_RADIUS_PX, 0.5 * self._collision_radius * self._scale)
        self._disk = _disk_offsets(disk_px)
        tick_len = disk_px + _TICK_BEYOND_DISK_PX
        # The tick starts halfway out, reading as a dial hand while leaving the centre pixel in
        # the pursuer's colour; half-pixel steps leave no gaps along diagonal headings.
        self._tick_steps = np.arange(0.5 * disk_px, tick_len + 0.25, 0.5)
        self._sensing = _ring_offsets(self._sensing_range * self._scale)
        self._dot = (np.array([0, 0, 1, 1], np.intp), np.array([0, 1, 0, 1], np.intp))
        reach = max(tick_len, self._sensing_range * self._scale) + 2.0
        # Pixel coordinates are clipped to this band before the int cast: a far-away point then
        # stays outside the image with its whole stencil, and huge values cannot overflow.
        self._clip_lo = -reach
        self._clip_hi = max(self._width, self._height) + reach

        palette = np.array(PALETTE_RGB, np.uint8)
        self._palette = palette
        self._trail_palette = palette // 2 + 128
        self._dead = np.array(DEAD_RGB, np.uint8)
        self._obstacle = np.array(OBSTACLE_RGB, np.uint8)
        self._highlight = np.array(HIGHLIGHT_RGB, np.uint8)

        self._background = self._make_background()
        self._background.flags.writeable = False
        self._history: NDArray | None = None
        self._history_len = 0
        self._history_head = 0

    @property
    def width(self) -> int:
        """Image width [px]."""
        return self._width

    @property
    def height(self) -> int:
        """Image height [px]."""
        return self._height

    @property
    def extent(self) -> float:
        """Half-width [m] of the world view."""
        return self._extent

    @property
    def scale(self) -> float:
        """Pixels per metre."""
        return self._scale

    @property
    def background(self) -> NDArray[np.uint8]:
        """The cached static background, read-only, ``(height, width, 3)`` uint8."""
        return self._background

    def reset(self) -> None:
        """Forgets the trails; call it when an episode restarts."""
        self._history = None
        self._history_len = 0
        self._history_head = 0

    def draw(
        self,
        positions: ArrayLike,
        headings: ArrayLike,
        target: ArrayLike,
        *,
        alive: ArrayLike | None = None,
        highlight: ArrayLike | None = None,
        obstacles: ArrayLike | None = None,
        present: ArrayLike | None = None,
        out: NDArray[np.uint8] | None = None,
    ) -> NDArray[np.uint8]:
        """Draws one frame.

        Args:
            positions: pursuer positions [m], shape ``(n, 2)``; n may be 0.
            headings: pursuer headings [rad], counter-clockwise from +x, shape ``(n,)``.
            target: target position [m], shape ``(2,)``; the view is centred on it.
            alive: optional bool mask ``(n,)``; dead pursuers are drawn grey, without heading tick
                or sensing ring.
            highlight: optional bool mask ``(n,)``; highlighted pursuers (e.g. collided ones) are
                drawn red, which takes precedence over grey.
            obstacles: optional ``(m, 3)`` array of obstacle discs, centre x, y [m] and radius
                [m] (:meth:`encircle._native.EnvBatch.obstacles`), drawn in dark grey under the
                pursuers at their true size (at least one pixel).
            present: optional bool mask ``(n,)``; pursuers not present (a schedule's joiners
                before they join, its leavers after they leave) are not drawn, nor their trail.
            out: optional C-contiguous ``(height, width, 3)`` uint8 array to draw into. This is
                the fast path: reusing one buffer across frames avoids allocating a frame.

        Returns:
            ``out`` if given, else a freshly allocated frame that the caller may keep (video
            recorders and PettingZoo's render test hold on to returned frames).

        Points outside the view are clipped; any finite input is safe.
        """
        pos = _as_float_array("positions", positions, (None, 2))
        n = pos.shape[0]
        head = _as_float_array("headings", headings, (n,))
        tgt = _as_float_array("target", target, (2,))
        alive_mask = _as_mask("alive", alive, n)
        highlight_mask = _as_mask("highlight", highlight, n)
        present_mask = _as_mask("present", present, n)
        frame = self._frame_buffer(out)
        pixels = _as_void(frame).reshape(-1)
        if present_mask is not None:
            # Absent pursuers are NaN: no disc, tick or ring, and a gap in their trail.
            pos = np.where(present_mask[:, None], pos, np.nan)

        if self._trail:
            self._draw_trail(pixels, pos, tgt)
        if obstacles is not None:
            discs = _as_float_array("obstacles", obstacles, (None, 3))
            o_rows, o_cols = self._to_pixel(discs[:, :2], tgt)
            for row, col, radius in zip(o_rows, o_cols, discs[:, 2], strict=True):
                stencil = _disk_offsets(max(radius * self._scale, 0.5))
                self._paint(pixels, row[None], col[None], stencil, self._obstacle[None])
        if n == 0:
            return frame
        if present_mask is not None:
            shown = present_mask
            pos, head = pos[shown], head[shown]
            alive_mask = None if alive_mask is None else alive_mask[shown]
            highlight_mask = None if highlight_mask is None else highlight_mask[shown]
        else:
            shown = np.ones(n, dtype=bool)

        rows, cols = self._to_pixel(pos, tgt)
        colours = self._palette[np.flatnonzero(shown) % len(self._palette)]
        if alive_mask is not None:
            colours[~alive_mask] = self._dead
        if highlight_mask is not None:
            colours[highlight_mask] = self._highlight
        live = slice(None) if alive_mask is None else alive_mask

        if self._show_sensing:
            self._paint(pixels, rows[live], cols[live], self._sensing, colours[live])
        self._paint(pixels, rows, cols, self._disk, colours)

        u, v = self._to_continuous(pos[live], tgt)
        h = head[live]
        tu = u[:, None] + np.cos(h)[:, None] * self._tick_steps
        tv = v[:, None] - np.sin(h)[:, None] * self._tick_steps
        tick_colours = colours[live] // 2
        self._paint(pixels, self._floor(tv - 0.5), self._floor(tu - 0.5), self._dot, tick_colours)
        return frame

    def _frame_buffer(self, out: NDArray[np.uint8] | None) -> NDArray[np.uint8]:
        if out is None:
            return self._background.copy()
        shape = (self._height, self._width, 3)
        if (
            not isinstance(out, np.ndarray)
            or out.shape != shape
            or out.dtype != np.uint8
            or not out.flags.c_contiguous
            or not out.flags.writeable
        ):
            got = (
                f"{type(out).__name__} dtype {out.dtype} shape {out.shape}"
                if isinstance(out, np.ndarray)
                else type(out).__name__
            )
            raise ValueError(
                f"out must be a writeable C-contiguous uint8 array of shape {shape}, got {got}"
            )
        np.copyto(out, self._background)
        return out

    def _to_continuous(self, pos: NDArray, target: NDArray) -> tuple[NDArray, NDArray]:
        """Continuous pixel coordinates (u right, v down), clipped to the safe band."""
        s = self._scale
        u = 0.5 * self._width + (pos[..., 0] - target[0]) * s
        v = 0.5 * self._height - (pos[..., 1] - target[1]) * s
        return (
            np.clip(u, self._clip_lo, self._clip_hi),
            np.clip(v, self._clip_lo, self._clip_hi),
        )

    def _to_pixel(self, pos: NDArray, target: NDArray) -> tuple[NDArray, NDArray]:
        u, v = self._to_continuous(pos, target)
        return self._floor(v), self._floor(u)

    @staticmethod
    def _floor(x: NDArray) -> NDArray:
        return np.floor(x).astype(np.intp)

    def _paint(
        self,
        pixels: NDArray,
        rows: NDArray,
        cols: NDArray,
        stencil: tuple[NDArray, NDArray],
        colours: NDArray,
    ) -> None:
        """Paints ``stencil`` at every anchor ``(rows[i, ...], cols[i, ...])`` in ``colours[i]``.

        ``pixels`` is the frame viewed as one 3-byte void per pixel, so that each pixel is set by
        a single element copy rather than a row of three (about twice as fast). Pixels falling
        outside the image are skipped.
        """
        # Explicit sizes, because reshape cannot infer -1 when there are no anchors (n == 0).
        shape = (colours.shape[0], math.prod(rows.shape[1:]) * stencil[0].size)
        rr = (rows[..., None] + stencil[0]).reshape(shape)
        cc = (cols[..., None] + stencil[1]).reshape(shape)
        # Negative indices wrap to huge unsigned values, so one comparison per axis suffices.
        inside = (rr.astype(np.uintp) < self._height) & (cc.astype(np.uintp) < self._width)
        values = np.broadcast_to(_as_void(colours)[:, None], rr.shape)
        pixels[(rr * self._width + cc)[inside]] = values[inside]

    def _draw_trail(self, pixels: NDArray, pos: NDArray, target: NDArray) -> None:
        n = pos.shape[0]
        if self._history is None or self._history.shape[1] != n:
            self._history = np.empty((self._trail, n, 2))
            self._history_len = 0
            self._history_head = 0
        self._history[self._history_head] = pos
        self._history_head = (self._history_head + 1) % self._trail
        self._history_len = min(self._history_len + 1, self._trail)
        if n == 0:
            return
        past = self._history[: self._history_len].reshape(-1, 2)
        colours = self._trail_palette[np.tile(np.arange(n), self._history_len) % len(PALETTE_RGB)]
        kept = np.isfinite(past[:, 0])
        past, colours = past[kept], colours[kept]
        u, v = self._to_continuous(past, target)
        # The 2x2 dot is anchored half a pixel up-left so that it is centred on the point.
        self._paint(pixels, self._floor(v - 0.5), self._floor(u - 0.5), self._dot, colours)

    def _make_background(self) -> NDArray[np.uint8]:
        w, h, s = self._width, self._height, self._scale
        img = np.empty((h, w, 3), np.uint8)
        img[:] = BACKGROUND_RGB

        # Pixel centres relative to the target, in pixels, v pointing up.
        du = np.arange(w) + 0.5 - 0.5 * w
        dv = 0.5 * h - (np.arange(h) + 0.5)

        spacing_px = _GRID_SPACING_M * s
        if spacing_px >= _MIN_GRID_SPACING_PX:
            k = np.arange(math.ceil(0.5 * max(w, h) / spacing_px) + 1)
            k = np.concatenate([-k[:0:-1], k])
            cols = np.floor(0.5 * w + k * spacing_px).astype(np.intp)
            rows = np.floor(0.5 * h - k * spacing_px).astype(np.intp)
            img[:, cols[(cols >= 0) & (cols < w)]] = GRID_RGB
            img[rows[(rows >= 0) & (rows < h)], :] = GRID_RGB

        radius_px = self._radius * s
        dist = np.hypot(du[None, :], dv[:, None])
        ring = np.abs(dist - radius_px) <= 0.75
        periods = max(1, round(2.0 * math.pi * radius_px / _DASH_PERIOD_PX))
        phase = (np.arctan2(dv[:, None], du[None, :]) / (2.0 * math.pi) * periods) % 1.0
        img[ring & (phase < _DASH_ON_FRACTION)] = CIRCLE_RGB

        # The view follows the target, so its marker is static and belongs to the background.
        # The cross's 2 px arms straddle the exact centre, which lies between pixels for even
        # sizes; a small disk marks the target pixel itself.
        arm = np.arange(-_TARGET_ARM_PX, _TARGET_ARM_PX + 1, dtype=np.intp)
        bar = np.concatenate([arm, arm])
        side = np.repeat(np.array([-1, 0], np.intp), arm.size)
        disk_r, disk_c = _disk_offsets(2.5)
        marker = (np.concatenate([bar, side, disk_r]), np.concatenate([side, bar, disk_c]))
        centre = (np.array([math.floor(0.5 * h)]), np.array([math.floor(0.5 * w)]))
        self._paint(_as_void(img).reshape(-1), *centre, marker, np.array([TARGET_RGB], np.uint8))
        self._draw_scale_bar(img)
        return img

    def _draw_scale_bar(self, img: NDArray[np.uint8]) -> None:
        """A bar of a round length [m] with its label above it, in the bottom-left corner."""
        length_m = _scale_bar_length(_SCALE_BAR_FRACTION * self._width / self._scale)
        length_px = round(length_m * self._scale)
        left = _MARGIN_PX
        bottom = self._height - _MARGIN_PX
        top = bottom - _SCALE_BAR_THICKNESS_PX
        img[max(top, 0) : max(bottom, 0), left : left + length_px] = TEXT_RGB
        label = f"{length_m:g} m"
        _draw_text(img, (left, top - _TEXT_PX - 4), label, box=False)
