"""Tests of examples/compare.py: the time-to-enclose CDF and where the outputs go."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from encircle.learning.evaluation import EpisodeRecord

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "compare.py"


@pytest.fixture(scope="module")
def compare():
    spec = importlib.util.spec_from_file_location("compare_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def record(time_to_enclose: float | None) -> EpisodeRecord:
    return EpisodeRecord(
        controller="law",
        seed=0,
        collision=False,
        success=time_to_enclose is not None,
        min_distance=10.0,
        time_to_enclose=time_to_enclose,
        colliding_pursuers=0,
        mean_effort_l1=0.0,
        mean_effort_excess=0.0,
        saturation_fraction=0.0,
        rotation_reversals=0,
        sliding_sign_changes_per_second=0.0,
    )


def test_time_to_enclose_cdf_is_zero_before_the_first_time_and_below_one_without_all(compare):
    times = [30.0, 10.0, None, 20.0]
    fig = compare.time_to_enclose_figure({"law": [record(t) for t in times]}, 120.0)
    (line,) = fig.axes[0].lines
    x, y = (np.asarray(v, dtype=float) for v in line.get_data())

    def cdf(t: float) -> float:
        # Drawn steps-post: the value at t is that of the last vertex at or before t.
        return float(y[np.searchsorted(x, t, side="right") - 1])

    assert line.get_drawstyle() == "steps-post"
    # It starts from 0 at the first time (and shows nothing else before it).
    assert x[0] == 10.0 and y[0] == 0.0
    assert cdf(10.0) == 0.25 and cdf(25.0) == 0.5
    # One episode in four never encloses: the curve ends at 3/4 inside the axes.
    assert cdf(120.0) == 0.75


def test_outputs_go_to_a_new_folder_and_are_never_overwritten_silently(
    compare, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "compare"
    argv = ["compare.py", "--episodes", "2", "--max-time", "2", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    compare.main()
    written = {p.name for p in out.iterdir()}
    assert written == {
        "comparison.md",
        "comparison.json",
        "collision_rate.png",
        "min_separation.png",
        "time_to_enclose.png",
    }
    before = (out / "comparison.json").read_bytes()
    (out / "mine.txt").write_text("keep")
    with pytest.raises(SystemExit) as exit_info:
        compare.main()
    assert exit_info.value.code == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "mine.txt").read_text() == "keep"
    monkeypatch.setattr(sys, "argv", [*argv, "--overwrite"])
    compare.main()
    assert (out / "comparison.json").read_bytes() == before
    assert not (out / "mine.txt").exists(), "--overwrite replaces the folder whole"
