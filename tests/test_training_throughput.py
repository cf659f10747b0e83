"""benchmarks/training_throughput.py runs (a smoke run on a tiny budget; it asserts no figure)."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("mpe2")
pytest.importorskip("supersuit")

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "training_throughput.py"


def test_quick_run_times_both_pipelines(tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "figures.json"
    argv = [str(SCRIPT), "--quick", "--no-benchmarl", "--variant", "epochs1:ppo.n_epochs=1"]
    argv += ["--json", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(SCRIPT), run_name="__main__")
    figures = json.loads(out.read_text())
    names = list(figures["best"])
    assert names == [
        "encircle (shipped defaults)",
        "encircle epochs1",
        "MPE2 simple_spread_v3 N=6 / SuperSuit / SB3",
    ]
    assert figures["alternatives"]["encircle epochs1"]["ppo"]["n_epochs"] == 1
    for res in figures["best"].values():
        # Two rollouts of 4 environments x 6 pursuers x 16 steps for encircle, one for MPE2.
        assert res["decisions"] in (768, 384)
        parts = res["seconds"]
        assert all(parts[p] > 0 for p in ("env", "inference", "update"))
        assert sum(parts.values()) == pytest.approx(res["wall_seconds"])
    table = capsys.readouterr().out
    assert "| MPE2 simple_spread_v3 N=6 / SuperSuit / SB3 |" in table
