"""examples/robustness_study.py: every perturbation it names acts, and one quick run writes its
tables, figures and JSON."""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

from encircle.learning.evaluation import load_controller, run_episodes

pytest.importorskip("matplotlib")
pytest.importorskip("torch")

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "robustness_study.py"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("robustness_study", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


def test_every_strength_of_every_perturbation_changes_the_episodes(study) -> None:
    """The study's keywords are accepted and act: the same seeded episodes under the paper's
    law end differently at each strength, and differently from one strength to the next
    (several episodes: an obstacle the law does not know changes an episode only if it is hit)."""
    law = load_controller("sliding-mode")
    seeds = list(range(study.FIRST_SEED, study.FIRST_SEED + 8))

    def records(**changes):
        return [asdict(r) for r in run_episodes(law, seeds, **changes)]

    baseline = records()
    for p in study.PERTURBATIONS:
        seen = [baseline]
        for label, changes in p.strengths:
            outcome = records(**changes)
            assert outcome not in seen, f"{p.name} at {label} changes nothing"
            seen.append(outcome)


def test_a_quick_run_writes_the_tables_figures_and_counts(study, tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["--episodes", "2", "--max-time", "5", "--policy-seeds", "1", "--out", str(out)]
    assert study.main([*argv, "--perturbations", "actuator lag", "obstacles"]) == 0
    text = (out / "robustness.md").read_text()
    assert text.startswith("# Robustness") and study.BEGIN in text and study.END in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "---" not in line]
    contenders = study.contenders(1)
    # Per table: a header, then (none + 3 strengths) x contenders.
    assert len(rows) == 2 * (1 + 4 * len(contenders))
    assert "### Actuator lag" in text and "### Obstacles" in text and "### Sensing" not in text
    for figure in ("robustness-collisions.png", "robustness-enclosed.png"):
        assert (out / figure).read_bytes().startswith(b"\x89PNG")
    data = json.loads((out / "robustness.json").read_text())
    assert set(data["cells"]) == {"actuator lag", "obstacles"}
    cell = data["cells"]["obstacles"][contenders[0].name]
    assert len(cell) == 4 and all(c["episodes_per_seed"] == [2] for c in cell)
    # The block is replaced in place on a second run; the text around it stays.
    stale = f"# Robustness\n\nprose\n\n{study.BEGIN}\nold\n{study.END}\n"
    (out / "robustness.md").write_text(stale)
    assert study.main([*argv, "--perturbations", "actuator lag"]) == 0
    again = (out / "robustness.md").read_text()
    assert "prose" in again and "old" not in again and "### Obstacles" not in again
