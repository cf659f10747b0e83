"""Tests of the numpy frame renderer (encircle.visual.render)."""

from __future__ import annotations

import numpy as np
import pytest

from encircle.visual.render import DEAD_RGB, HIGHLIGHT_RGB, PALETTE_RGB, Renderer

# extent 350 m on 700 px gives exactly 1 px per metre, so expected pixels can be worked by hand:
# world (x, y) maps to row floor(350 - (y - ty)), column floor(350 + (x - tx)).
TARGET = np.array([20.0, -30.0])


@pytest.fixture
def renderer() -> Renderer:
    return Renderer(width=700, height=700, extent=350.0)


def draw_one(r: Renderer, offset: tuple[float, float], heading: float = np.pi / 2, **kw):
    return r.draw(np.array([TARGET + offset]), np.array([heading]), TARGET, **kw)


def test_frame_shape_and_dtype(renderer: Renderer) -> None:
    frame = draw_one(renderer, (130.0, 60.0))
    assert frame.shape == (700, 700, 3)
    assert frame.dtype == np.uint8
    assert frame.flags.c_contiguous


def test_pursuer_lands_on_hand_computed_pixel(renderer: Renderer) -> None:
    # Offset (130, 60) m from the target: column 350 + 130 = 480, row 350 - 60 = 290 (y up).
    frame = draw_one(renderer, (130.0, 60.0), heading=np.pi / 2)
    colour = PALETTE_RGB[0]
    assert tuple(frame[290, 480]) == colour
    assert tuple(frame[290, 475]) == colour  # 5 px left: still on the 5 px disk
    assert tuple(frame[295, 480]) == colour  # 5 px below
    assert tuple(frame[290, 487]) == tuple(renderer.background[290, 487])  # beyond the disk
    # Heading pi/2 points up, so the dark tick runs up the image from the centre.
    dark = tuple(c // 2 for c in colour)
    assert tuple(frame[281, 480]) == dark
    assert tuple(frame[293, 480]) == colour  # no tick below the centre
    changed = np.argwhere((frame != renderer.background).any(axis=2))
    assert changed[:, 0].min() >= 290 - 15 and changed[:, 0].max() <= 290 + 5
    assert changed[:, 1].min() >= 480 - 5 and changed[:, 1].max() <= 480 + 5


def test_heading_tick_follows_heading(renderer: Renderer) -> None:
    # Heading 0 points along +x, i.e. to the right of the disk.
    frame = draw_one(renderer, (130.0, 60.0), heading=0.0)
    dark = tuple(c // 2 for c in PALETTE_RGB[0])
    assert tuple(frame[290, 491]) == dark
    assert tuple(frame[290, 469]) == tuple(renderer.background[290, 469])


def test_non_square_view_spans_extent_on_shorter_side() -> None:
    r = Renderer(width=400, height=200, extent=100.0)
    assert r.scale == pytest.approx(1.0)
    frame = r.draw(np.array([[150.0, -40.0]]), np.array([0.0]), np.zeros(2))
    # Column 200 + 150 = 350, row 100 + 40 = 140.
    assert tuple(frame[140, 350]) == PALETTE_RGB[0]


def test_target_pixel_is_dark(renderer: Renderer) -> None:
    frame = draw_one(renderer, (130.0, 60.0))
    assert frame[350, 350].max() < 60
    odd = Renderer(width=641, height=481).draw(np.zeros((0, 2)), np.zeros(0), [5.0, 5.0])
    assert odd[240, 320].max() < 60


@pytest.mark.parametrize(("width", "height"), [(1, 1), (3, 2), (2, 9)])
def test_tiny_images_do_not_crash(width: int, height: int) -> None:
    r = Renderer(width=width, height=height, extent=1.0, show_sensing=True, trail=2)
    for _ in range(2):
        frame = r.draw(np.array([[0.0, 0.0], [0.5, -0.5]]), np.array([0.0, 2.0]), np.zeros(2))
    assert frame.shape == (height, width, 3)
    assert frame.dtype == np.uint8


def test_palette_cycles_by_index(renderer: Renderer) -> None:
    n = len(PALETTE_RGB) + 1
    offsets = np.stack([np.linspace(-300, 300, n), np.full(n, 200.0)], axis=1)
    frame = renderer.draw(TARGET + offsets, np.zeros(n), TARGET)
    row = 350 - 200
    cols = np.floor(350 + offsets[:, 0]).astype(int)
    got = [tuple(frame[row, c]) for c in cols]
    assert got[: len(PALETTE_RGB)] == list(PALETTE_RGB)
    assert got[-1] == PALETTE_RGB[0]


# Warnings are errors here: casting a huge coordinate to int without clipping only warns.
@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize(
    "point",
    [(1e6, 0.0), (0.0, -1e6), (-1e300, 1e300), (1e308, -1e308), (380.0, 0.0), (-400.0, 400.0)],
)
def test_points_far_outside_leave_background(renderer: Renderer, point) -> None:
    frame = renderer.draw(np.array([TARGET + point]), np.array([1e12]), TARGET)
    np.testing.assert_array_equal(frame, renderer.background)


def test_partly_visible_pursuer_is_clipped(renderer: Renderer) -> None:
    # Centre on column -2: the disk's right part (columns 0..3) is in view.
    frame = draw_one(renderer, (-352.0, 0.0))
    assert tuple(frame[350, 0]) == PALETTE_RGB[0]
    assert tuple(frame[350, 3]) == PALETTE_RGB[0]
    assert tuple(frame[350, 4]) == tuple(renderer.background[350, 4])
    corner = renderer.draw(
        np.array([(TARGET[0] + 350.0, TARGET[1] - 350.0)]), np.array([0.0]), TARGET
    )
    assert tuple(corner[699, 699]) == PALETTE_RGB[0]


def test_dead_pursuer_is_not_in_colour(renderer: Renderer) -> None:
    frame = draw_one(renderer, (130.0, 60.0), alive=np.array([False]))
    assert tuple(frame[290, 480]) == DEAD_RGB
    assert not (frame == np.array(PALETTE_RGB[0], np.uint8)).all(axis=2).any()
    # No heading tick either.
    assert tuple(frame[281, 480]) == tuple(renderer.background[281, 480])


def test_highlight_draws_red(renderer: Renderer) -> None:
    offsets = np.array([[130.0, 60.0], [-130.0, 60.0]])
    frame = renderer.draw(TARGET + offsets, np.zeros(2), TARGET, highlight=np.array([False, True]))
    assert tuple(frame[290, 480]) == PALETTE_RGB[0]
    red = frame[290, 220]
    assert tuple(red) == HIGHLIGHT_RGB
    assert red[0] > 200 and red[1] < 50 and red[2] < 50
    dead_and_hit = draw_one(
        renderer, (130.0, 60.0), alive=np.array([False]), highlight=np.array([True])
    )
    assert tuple(dead_and_hit[290, 480]) == HIGHLIGHT_RGB


def test_sensing_ring(renderer: Renderer) -> None:
    r = Renderer(width=700, height=700, extent=350.0, sensing_range=50.0, show_sensing=True)
    frame = draw_one(r, (130.0, 60.0))
    assert tuple(frame[290, 530]) == PALETTE_RGB[0]
    assert tuple(frame[340, 480]) == PALETTE_RGB[0]
    assert tuple(frame[290, 505]) == tuple(r.background[290, 505])
    dead = draw_one(r, (130.0, 60.0), alive=np.array([False]))
    assert tuple(dead[290, 530]) == tuple(r.background[290, 530])


def test_trail_shows_past_positions_until_reset() -> None:
    r = Renderer(width=700, height=700, extent=350.0, trail=3)
    light = tuple(c // 2 + 128 for c in PALETTE_RGB[0])
    draw_one(r, (130.0, 60.0))
    frame = draw_one(r, (-130.0, -60.0))
    assert tuple(frame[290, 480]) == light
    r.reset()
    frame = draw_one(r, (-130.0, -60.0))
    assert tuple(frame[290, 480]) == tuple(r.background[290, 480])
    for _ in range(3):
        frame = draw_one(r, (-130.0, -60.0))
    draw_one(r, (130.0, 60.0))
    for _ in range(3):
        frame = draw_one(r, (-130.0, -60.0))
    assert tuple(frame[290, 480]) == tuple(r.background[290, 480])  # aged out of the trail


def test_returned_frames_are_independent_and_out_is_reused(renderer: Renderer) -> None:
    first = draw_one(renderer, (130.0, 60.0))
    kept = first.copy()
    second = draw_one(renderer, (-130.0, -60.0))
    assert second is not first
    np.testing.assert_array_equal(first, kept)
    buf = np.zeros((700, 700, 3), np.uint8)
    result = draw_one(renderer, (-130.0, -60.0), out=buf)
    assert result is buf
    np.testing.assert_array_equal(buf, second)


def test_no_pursuers_gives_background(renderer: Renderer) -> None:
    frame = renderer.draw(np.zeros((0, 2)), np.zeros(0), TARGET)
    np.testing.assert_array_equal(frame, renderer.background)
    assert not renderer.background.flags.writeable


def test_background_has_dashed_circle_and_grid(renderer: Renderer) -> None:
    bg = renderer.background
    white = np.array([255, 255, 255], np.uint8)
    # r_d = 100 m = 100 px: the circle passes through pixels ~100 px from the centre.
    dist = np.hypot(*np.meshgrid(np.arange(700) + 0.5 - 350, np.arange(700) + 0.5 - 350))
    on_ring = np.abs(dist - 100.0) <= 0.75
    grey = (bg[on_ring] != white).any(axis=1)
    assert 0.4 < grey.mean() < 0.9  # dashed: partly drawn, not solid and not missing
    assert (bg[10, 450] != white).any()  # vertical grid line at +100 m
    assert (bg[10, 460] == white).all()


BAD_DRAW_CALLS = [
    ("positions", {"positions": np.zeros((2, 3))}),
    ("positions", {"positions": np.zeros(2)}),
    ("positions", {"positions": [[0.0, np.nan], [1.0, 1.0]]}),
    ("positions", {"positions": [["a", "b"], [1.0, 1.0]]}),
    ("headings", {"headings": np.zeros(3)}),
    ("headings", {"headings": [0.0, np.inf]}),
    ("target", {"target": np.zeros(3)}),
    ("target", {"target": [np.nan, 0.0]}),
    ("alive", {"alive": np.array([1, 0])}),
    ("alive", {"alive": np.array([True])}),
    ("highlight", {"highlight": np.array([True, False, True])}),
    ("out", {"out": np.zeros((700, 700, 4), np.uint8)}),
    ("out", {"out": np.zeros((700, 700, 3), np.float32)}),
]


@pytest.mark.parametrize(("name", "override"), BAD_DRAW_CALLS)
def test_bad_draw_inputs_raise_value_error_naming_parameter(
    renderer: Renderer, name: str, override: dict
) -> None:
    args = {"positions": np.zeros((2, 2)), "headings": np.zeros(2), "target": np.zeros(2)}
    args.update(override)
    positional = [args.pop(k) for k in ("positions", "headings", "target")]
    with pytest.raises(ValueError, match=name):
        renderer.draw(*positional, **args)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("width", 0),
        ("width", 700.0),
        ("width", True),
        ("height", -5),
        ("extent", 0.0),
        ("extent", float("inf")),
        ("radius", float("nan")),
        ("radius", -1.0),
        ("sensing_range", 0.0),
        ("collision_radius", -1.0),
        ("trail", -1),
        ("show_sensing", "yes"),
    ],
)
def test_bad_constructor_arguments_raise_value_error(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name) as info:
        Renderer(**{name: value})
    assert repr(value) in str(info.value)


def test_scale_bar_is_a_round_length_in_metres(renderer: Renderer) -> None:
    from encircle.visual.render import TEXT_RGB, _scale_bar_length

    assert [_scale_bar_length(m) for m in (175.0, 1.2, 0.3, 4999.0, 5.0)] == [
        100.0,
        1.0,
        0.2,
        2000.0,
        5.0,
    ]
    # 1 px per metre and a quarter of 700 px is 175 m, so the bar spans 100 px from column 8,
    # just above the bottom margin of 8 px.
    bg = renderer.background
    black = np.array(TEXT_RGB, np.uint8)
    assert (bg[689, 8:108] == black).all()
    assert not (bg[689, 108:120] == black).all(axis=1).any()
    # Its label "100 m" is written above it.
    label = (bg[660:686, 8:80] == black).all(axis=2)
    assert 20 < label.sum() < 0.5 * label.size
    wider = Renderer(width=700, height=700, extent=3500.0)
    assert (wider.background[689, 8:108] == black).all()  # 1000 m at 0.1 px/m
    assert not (wider.background[689, 108:120] == black).all(axis=1).any()


def test_stamp_time_writes_the_time_in_the_corner_with_two_colours() -> None:
    from encircle.visual.render import stamp_time

    r = Renderer(width=300, height=200, extent=100.0)
    a = stamp_time(r.background.copy(), 1.25)
    b = stamp_time(r.background.copy(), 12.5)
    corner = (slice(0, 40), slice(0, 150))
    assert (a[corner] != r.background[corner]).any()
    assert (a[corner] != b[corner]).any(), "the stamp shows the time"
    np.testing.assert_array_equal(a[60:], r.background[60:])  # nowhere else
    colours = {tuple(c) for c in a[corner].reshape(-1, 3)}
    assert colours <= {(0, 0, 0), (255, 255, 255)} | {
        tuple(c) for c in r.background[corner].reshape(-1, 3)
    }
    with pytest.raises(ValueError, match="time"):
        stamp_time(r.background.copy(), -1.0)
    with pytest.raises(ValueError, match="frame"):
        stamp_time(np.zeros((10, 10)), 1.0)
