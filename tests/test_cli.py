"""Tests for the ``encircle`` command line, the example scenario file and the study script.

Each test runs the real engine and writes real files into a temporary folder; runs are kept
short (a few simulated seconds) so that the whole module takes seconds, not minutes.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import tomllib
from PIL import Image

import encircle
from encircle import cli
from encircle.paper import study

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_TOML = ROOT / "examples" / "scenario.toml"
STUDY_SCRIPT = ROOT / "examples" / "reproduction_study.py"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
GIF_SIGNATURES = (b"GIF87a", b"GIF89a")
METRIC_KEYS = {
    "duration",
    "pursuers",
    "collision_radius",
    "enclose_tolerance",
    "min_distance",
    "collision",
    "first_collision_time",
    "colliding_pursuers",
    "time_to_enclose",
    "saturation_fraction",
    "repulsion_activations",
    "rotation_reversals",
    "sliding_sign_changes_per_second",
    "scenario",
    "seed",
    "dt",
    "params",
    "initial_order",
    "final_order",
    "steady_accel",
}


def assert_png(path: Path) -> None:
    """`path` is a PNG that PIL decodes to a figure-sized image."""
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    with Image.open(path) as image:
        image.load()
        assert image.width >= 400 and image.height >= 300, (path, image.size)


def gif_frames(path: Path) -> int:
    """Number of frames of the GIF at `path` (checked to be a GIF)."""
    assert path.read_bytes()[:6] in GIF_SIGNATURES, f"{path} is not a GIF"
    with Image.open(path) as image:
        return int(getattr(image, "n_frames", 1))


def assert_order(order: str, n: int) -> None:
    """`order` is a clockwise order such as P2-P1-P3 holding each of P1..Pn once."""
    labels = order.split("-")
    assert sorted(labels) == sorted(f"P{i + 1}" for i in range(n)), order
    assert labels[0] == "P2", "orders are written starting at P2, as in the paper"


def load_metrics(path: Path) -> dict[str, Any]:
    """metrics.json, which must be strict JSON (no NaN or Infinity)."""

    def reject(token: str) -> None:
        raise AssertionError(f"{path} holds the non-JSON number {token}")

    return json.loads(path.read_text(), parse_constant=reject)


def test_run_writes_metrics_and_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["run", "paper-join", "--out", str(tmp_path), "--duration", "5"])
    assert code == 0
    out = tmp_path / "paper-join"
    metrics = load_metrics(out / "metrics.json")
    assert METRIC_KEYS <= metrics.keys(), METRIC_KEYS - metrics.keys()
    assert metrics["scenario"] == "paper-join"
    assert metrics["duration"] == pytest.approx(5.0)
    assert metrics["dt"] == pytest.approx(0.01)
    assert metrics["pursuers"] == 6
    assert metrics["params"] == encircle.GuidanceParams().to_dict()
    assert isinstance(metrics["collision"], bool)
    # The four on the circle are 141 m apart and the joiners far out: no pair comes within
    # the neighbour-search cell (r_s), which metrics.json writes as null (+inf in Python).
    assert metrics["min_distance"] is None
    assert 0.0 <= metrics["saturation_fraction"] <= 1.0
    assert abs(metrics["steady_accel"]) <= metrics["params"]["accel_max"]
    # Four of the six start on the circle: 5 s is too short for the two joiners.
    assert metrics["time_to_enclose"] is None
    for key in ("initial_order", "final_order"):
        assert_order(metrics[key], 6)
    for name in ("overview.png", "snapshots.png"):
        assert_png(out / name)
    assert not list(out.glob("*.gif")), "no GIF without --gif"
    printed = capsys.readouterr().out
    assert re.search(r"^min_distance\s+inf m$", printed, re.MULTILINE), printed
    assert re.search(r"^duration\s+5 s$", printed, re.MULTILINE), printed
    assert re.search(r"^steady_accel\s+\S+ m/s\^2$", printed, re.MULTILINE), printed
    assert re.search(r"^sliding_sign_changes_per_second\s+\S+ 1/s$", printed, re.MULTILINE)
    assert re.search(r"^time_to_enclose\s+-$", printed, re.MULTILINE), "no unit without value"
    assert re.search(r"^pursuers\s+6$", printed, re.MULTILINE), "counts have no unit"
    assert f"wrote {out / 'metrics.json'}" in printed


def test_every_metric_has_one_unit_from_the_engine_or_the_cli() -> None:
    engine = encircle.Trajectory.metric_units()
    traj = encircle.Scenario("paper-six").run(duration=0.5)
    assert list(engine) == list(traj.metrics()), "in the order of metrics()"
    assert engine["min_distance"] == "m" and engine["mean_effort_l2"] == "m^2/s^3"
    assert engine["saturation_fraction"] == "" and engine["collision"] == ""
    units = cli.metric_units()
    assert METRIC_KEYS - {"params"} <= units.keys()
    assert not engine.keys() & cli.RUN_METRIC_UNITS.keys(), "each unit stated once"


def test_one_gif_flag_each_run_and_reproduce(capsys: pytest.CaptureFixture[str]) -> None:
    parser = cli.build_parser()
    assert parser.parse_args(["run", "paper-six"]).gif is False
    assert parser.parse_args(["run", "paper-six", "--gif"]).gif is True
    assert parser.parse_args(["reproduce"]).gif is True
    assert parser.parse_args(["reproduce", "--no-gif"]).gif is False
    for argv in (["run", "paper-six", "--no-gif"], ["reproduce", "--gif"]):
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args(argv)
        assert exit_info.value.code == 2
        assert "unrecognized arguments" in capsys.readouterr().err


def test_run_overrides_reach_the_law(tmp_path: Path) -> None:
    argv = ["run", "paper-six", "--out", str(tmp_path), "--duration", "2", "--dt", "0.005"]
    argv += ["--k", "210", "--boundary-layer", "0.5", "--accel-max", "30", "--no-avoidance"]
    assert cli.main(argv) == 0
    metrics = load_metrics(tmp_path / "paper-six" / "metrics.json")
    assert metrics["dt"] == pytest.approx(0.005)
    params = metrics["params"]
    assert (params["k"], params["boundary_layer"], params["accel_max"]) == (210.0, 0.5, 30.0)
    assert params["avoidance"] is False
    assert metrics["repulsion_activations"] == 0
    assert abs(metrics["steady_accel"]) <= 30.0


def test_gif_has_several_frames(tmp_path: Path) -> None:
    argv = ["run", "paper-six", "--out", str(tmp_path), "--duration", "3", "--gif"]
    assert cli.main(argv) == 0
    # One second of animation per simulated second at 20 frames per second.
    assert gif_frames(tmp_path / "paper-six" / "paper-six.gif") >= 20


def test_example_toml_runs(tmp_path: Path) -> None:
    argv = ["run", str(EXAMPLE_TOML), "--out", str(tmp_path), "--duration", "5"]
    assert cli.main(argv) == 0
    metrics = load_metrics(tmp_path / "example-join" / "metrics.json")
    assert metrics["scenario"] == "example-join"
    assert metrics["pursuers"] == 6
    assert_png(tmp_path / "example-join" / "overview.png")


def test_exported_toml_runs_like_the_builtin(tmp_path: Path) -> None:
    """A built-in written out with Scenario.to_toml and run from the file gives the same run."""
    path = tmp_path / "join.toml"
    path.write_text(encircle.Scenario("paper-join").to_toml())
    for source, folder in ((str(path), "from-file"), ("paper-join", "builtin")):
        argv = ["run", source, "--out", str(tmp_path / folder), "--duration", "2"]
        assert cli.main(argv) == 0
    from_file = load_metrics(tmp_path / "from-file" / "paper-join" / "metrics.json")
    builtin = load_metrics(tmp_path / "builtin" / "paper-join" / "metrics.json")
    assert from_file == builtin


def test_example_toml_documents_the_real_defaults() -> None:
    """The example spells out every parameter at its default, so the file can be trusted."""
    scenario = encircle.Scenario(str(EXAMPLE_TOML))
    assert scenario.params.to_dict() == encircle.GuidanceParams().to_dict()
    assert (scenario.duration, scenario.dt, scenario.target) == (60.0, 0.01, (0.0, 0.0))
    data = tomllib.loads(EXAMPLE_TOML.read_text())
    assert set(data["params"]) == set(encircle.GuidanceParams().to_dict())
    assert scenario.n_pursuers == len(data["pursuers"]) == 6
    # Both pursuer forms appear, and the Cartesian one starts where the file says.
    assert {"range", "angle", "bearing"} in [set(p) for p in data["pursuers"]]
    cartesian = [p for p in data["pursuers"] if "x" in p]
    assert len(cartesian) == 1
    start = scenario.initial_states()[data["pursuers"].index(cartesian[0])]
    assert start[:2].tolist() == pytest.approx([cartesian[0]["x"], cartesian[0]["y"]])


def test_example_toml_random_block_is_valid() -> None:
    """The commented-out [random_annulus] alternative parses once uncommented."""
    text = EXAMPLE_TOML.read_text()
    head = text[: text.index("\n[[pursuers]]")]
    block = [
        line.removeprefix("# ")
        for line in text.splitlines()
        if re.match(r"# (\[random_annulus\]|n =|range =|bearing =)", line)
    ]
    assert len(block) == 4, block
    scenario = encircle.Scenario.from_toml(head + "\n".join(block) + "\n", "random.toml")
    assert scenario.is_random and scenario.n_pursuers == 6
    assert scenario.initial_states(seed=1).shape == (6, 3)


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["run", "no-such-scenario"], ["no-such-scenario", "paper-six"]),
        (["run", "paper-six", "--k", "-1"], ["`k`", "-1"]),
        (["run", "paper-six", "--k", "0"], ["`k`", "> 0"]),
        (["run", "paper-six", "--dt", "-0.1"], ["`dt`", "-0.1"]),
        (["run", "paper-six", "--n-pursuers", "3"], ["n_pursuers", "6 pursuers"]),
        (["run", "missing-file.toml"], ["missing-file.toml"]),
    ],
)
def test_errors_exit_2_and_name_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], named: list[str]
) -> None:
    assert cli.main([*argv, "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("encircle: error: "), captured.err
    for word in named:
        assert word in captured.err, (word, captured.err)
    assert not list(tmp_path.iterdir()), "a failed run writes nothing"


def test_malformed_toml_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[[pursuers]]\nrange = 300.0\nangle = 0.0\nbearing = "x"\n')
    assert cli.main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "bearing" in err, err


def test_unparsable_number_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    # argparse rejects the value before main runs: it exits (status 2) instead of returning.
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["run", "paper-six", "--k", "ten"])
    assert exit_info.value.code == 2
    assert "--k" in capsys.readouterr().err


def test_reproduce_writes_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Two of the four scenarios keep this under a few seconds; the loop is the same.
    monkeypatch.setattr(cli, "PAPER_SCENARIOS", ("paper-six", "paper-join"))
    tmp_path = tmp_path / "reproduce"
    assert cli.main(["reproduce", "--no-gif", "--out", str(tmp_path)]) == 0
    for name in ("paper-six", "paper-join"):
        metrics = load_metrics(tmp_path / name / "metrics.json")
        assert metrics["scenario"] == name
        assert metrics["duration"] == pytest.approx(encircle.Scenario(name).duration)
        assert_png(tmp_path / name / "overview.png")
        assert not list((tmp_path / name).glob("*.gif"))
    assert_png(tmp_path / "paper-join" / "snapshots.png")
    summary = (tmp_path / "summary.md").read_text()
    rows = [line for line in summary.splitlines() if line.startswith("| paper-")]
    assert [row.split("|")[1].strip() for row in rows] == ["paper-six", "paper-join"]
    assert "summary.md" in capsys.readouterr().out


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output folder of one ``--quick`` run of the study script, run as a command."""
    out = tmp_path_factory.mktemp("study")
    done = subprocess.run(
        [sys.executable, str(STUDY_SCRIPT), "--out", str(out), "--quick"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.startswith("# Reproduction study: tables"), done.stdout[:200]
    assert f"wrote {out / 'study_tables.md'}" in done.stdout
    return out


def test_study_quick_writes_tables(quick_study: Path) -> None:
    tables = (quick_study / "study_tables.md").read_text()
    for heading in (
        "## Paper scenarios, paper's parameters",
        "## Sweep: paper-six",
        "## Sweep: swarm-20",
        "## Sweep: random-annulus",
        "## Boundary layer grid",
    ):
        assert heading in tables, heading
    for name in ("paper-six", "paper-join", "swarm-10", "swarm-20"):
        assert re.search(rf"^\| {name} \| (yes|no) \|", tables, re.MULTILINE), name
    assert f"`python examples/reproduction_study.py --out {quick_study} --quick`" in tables
    # --quick: two seeds and two boundary layers.
    assert "## Sweep: random-annulus, n = 6, seeds 0..1" in tables
    grid = tables.split("## Boundary layer grid")[1].split("\n## ")[0]
    assert re.findall(r"^\| ([\d.]+) \|", grid, re.MULTILINE) == ["0", "2"]
    # Every variant of the sweeps appears once per sweep (three scenarios and the seeds).
    for variant in study.VARIANTS:
        assert tables.count(f"| {variant.label} |") == 4, variant.label
    # Markdown tables: every row of a table has as many cells as its header.
    for block in re.findall(r"(?:^\|.*\|\n)+", tables, re.MULTILINE):
        widths = {line.count("|") for line in block.splitlines()}
        assert len(widths) == 1, block


def test_study_quick_writes_figures(quick_study: Path) -> None:
    for name in (
        "overview-paper-six.png",
        "overview-paper-join.png",
        "paper-join-snapshots.png",
        "chattering.png",
        "boundary-layer.png",
        "gain.png",
        "collision-rates.png",
    ):
        assert_png(quick_study / name)
    for name in ("paper-six.gif", "paper-join.gif"):
        assert gif_frames(quick_study / name) >= 10
    # --quick draws two of the four scenarios.
    assert not list(quick_study.glob("*swarm*"))
