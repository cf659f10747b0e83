"""The swarm scripts of docs/swarm.md on tiny budgets: examples/swarm_generalisation.py,
examples/large_swarm.py and examples/swarm_gif.py each run, write what they say and print
their tables."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

import encircle

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
POLICY = Path(__file__).resolve().parents[1] / "docs" / "results" / "policies" / "swarm-s0"


def script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_generalisation_reports_each_controller_and_size(tmp_path: Path, capsys):
    pytest.importorskip("torch")
    out = tmp_path / "g.json"
    argv = ["--controllers", "no-avoidance", f"{POLICY}.safetensors", "--sizes", "3", "5"]
    assert script("swarm_generalisation").main([*argv, "--episodes", "2", "--out", str(out)]) == 0
    reports = json.loads(out.read_text())
    assert [(r["spec"].split("/")[-1], r["n_pursuers"]) for r in reports] == [
        ("no-avoidance", 3),
        ("no-avoidance", 5),
        ("swarm-s0.safetensors", 3),
        ("swarm-s0.safetensors", 5),
    ]
    printed = capsys.readouterr().out
    assert script("swarm_generalisation").main(["--from", str(out)]) == 0
    assert capsys.readouterr().out == printed and "| policies/swarm-s0 | 5 |" in printed


def test_large_swarm_scales_the_circle_and_times_the_step(tmp_path: Path):
    module = script("large_swarm")
    scenario = module.scaled_scenario(40, 30.0)
    assert (scenario.params.radius, scenario.n_pursuers) == (200.0, 40)
    start = scenario.initial_states(3)
    ranges = (start[:, 0] ** 2 + start[:, 1] ** 2) ** 0.5
    assert 300.0 <= ranges.min() and ranges.max() <= 800.0
    out = tmp_path / "l.json"
    argv = ["--controller", "no-avoidance", "--sizes", "40", "--episodes", "1"]
    assert module.main([*argv, "--max-time", "5", "--out", str(out)]) == 0
    (off, on) = json.loads(out.read_text())
    assert (off["safety_filter"], on["safety_filter"]) == ("none", "priority")
    assert off["desired_radius"] == 200.0 and off["seconds_per_physics_step"] > 0
    assert on["peak_rss_mib"] > 0 and on["recoverable"]["unrecoverable_starts"] == 0


def test_swarm_gif_records_a_rollout(tmp_path: Path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "s.gif"
    argv = ["no-avoidance", "--n-pursuers", "4", "--max-time", "2", "--out", str(out)]
    assert script("swarm_gif").main(argv) == 0
    assert out.read_bytes()[:3] == b"GIF"


def test_min_separation_reaches_python():
    text = "[random_annulus]\nn = 30\nmin_separation = 40.0\n"
    states = encircle.Scenario.from_toml(text).initial_states(5)
    gaps = ((states[:, None, :2] - states[None, :, :2]) ** 2).sum(-1) ** 0.5
    assert gaps[~(gaps == 0)].min() >= 40.0
