"""Sweeps (encircle.learning.sweep, encircle sweep): the file's schema, the statistics over seeds
(encircle.learning.aggregate, against hand-computed values) and a two-variant sweep on a local
Ray."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from encircle import cli
from encircle.exceptions import ConfigError, UnknownKeywordError, UnknownOptionError
from encircle.learning import aggregate, evaluation
from encircle.learning.sweep import HeldOut, Sweep, evaluate, heldout_config, load_sweep

TINY = """
timesteps = 300
seeds = [0]
checkpoints = 0

[env]
max_time = 10.0

[controller]
num_envs = 2

[ppo]
n_steps = 32
batch_size = 128
n_epochs = 1

[evaluation]
episodes = 2
interval = 0
"""


def sweep_text(extra: str = "", variants: str | None = None, heldout: str = "") -> str:
    if variants is None:
        variants = """
[[variant]]
name = "scale-20"
set = { "env.residual_scale" = 20.0 }
note = "small authority"

[[variant]]
name = "scale-50"
set = { "env.residual_scale" = 50.0 }
"""
    defaults = [
        'experiment = "tiny.toml"',
        "seeds = [0, 1]",
        'baselines = ["sliding-mode", "remedied"]',
    ]
    # `extra` replaces the default of a key it sets.
    top = [d for d in defaults if not extra.startswith(d.split(" =")[0] + " =")]
    lines = "\n".join([*top, "bootstrap_reps = 200", extra])
    return f"""
{lines}
[heldout]
episodes = 6
batch = 6
{heldout}
{variants}"""


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "tiny.toml").write_text(TINY)
    (tmp_path / "sweep.toml").write_text(sweep_text())
    return tmp_path


def test_a_sweep_file_resolves_each_variant(files: Path) -> None:
    sweep = load_sweep(files / "sweep.toml")
    assert [v.name for v in sweep.variants] == ["scale-20", "scale-50"]
    assert sweep.heldout.seeds == range(10000, 10006)
    assert sweep.heldout.radii == [5.0, 1.0]
    exp = sweep.experiments["scale-50"]
    assert (exp.env.residual_scale, exp.seeds, exp.timesteps) == (50.0, [0, 1], 300)
    # The experiment may be embedded instead of named.
    data = {
        "experiment": sweep.experiment.to_dict(),
        "variant": [{"name": "a", "set": {"ppo.n_epochs": 2}}],
    }
    embedded = Sweep.from_dict(data)
    assert embedded.experiments["a"].ppo.n_epochs == 2
    assert embedded.seeds == [0, 1, 2, 3, 4] and embedded.heldout.episodes == 1000


@pytest.mark.parametrize(
    ("extra", "variants", "error", "names"),
    [
        ("colour = 1", None, UnknownKeywordError, "`colour`"),
        ('seeds = "all"', None, ConfigError, "seeds"),
        ("max_concurrent = 1.5", None, ConfigError, "max_concurrent"),
        ('baselines = ["pid"]', None, UnknownOptionError, "remedied"),
        ("[heldout]first = 3", None, UnknownKeywordError, "heldout.first"),
        ("[heldout]radii = []", None, ConfigError, "heldout.radii"),
        ("[heldout]first_seed = -1", None, ConfigError, "heldout.first_seed"),
        ("", '[[variant]]\nname = "a"\nsets = {}', UnknownKeywordError, "variant[0].sets"),
        ("", '[[variant]]\nname = "a"\nset = 3', ConfigError, "variant[0].set"),
        ("", '[[variant]]\nname = "a"\nset = { "env.bogus" = 1 }', UnknownKeywordError, "bogus"),
        ("", '[[variant]]\nname = "a"\nset = { "ppo.n_epochs" = 0 }', ConfigError, "'a'"),
        ("", '[[variant]]\nname = "a"\nset = { seeds = [3] }', ConfigError, "seeds"),
        ("", '[[variant]]\nname = "../a"', ConfigError, "folder name"),
        ("", '[[variant]]\nname = "baselines"', ConfigError, "baselines"),
        ("", '[[variant]]\nname = "a"\n[[variant]]\nname = "a"', ConfigError, "distinct"),
        ("", "", ConfigError, "at least one [[variant]]"),
        ("seeds = [10002]", None, ConfigError, "10002"),
        (
            "",
            '[[variant]]\nname = "a"\nset = { "evaluation.first_seed" = 9999 }',
            ConfigError,
            "[evaluation] seeds",
        ),
    ],
)
def test_bad_sweep_files_raise_typed_errors_naming_the_key(
    files: Path, extra: str, variants: str | None, error: type, names: str
) -> None:
    if extra.startswith("[heldout]"):  # a key of the [heldout] table
        text = sweep_text("", variants, extra.removeprefix("[heldout]"))
    else:
        text = sweep_text(extra, variants)
    (files / "bad.toml").write_text(text)
    with pytest.raises(error, match=re.escape(names)):
        load_sweep(files / "bad.toml")


def test_the_experiment_key_is_required_and_typed(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="needs `experiment`"):
        Sweep.from_dict({"variant": [{"name": "a"}]})
    with pytest.raises(ConfigError, match="experiment = 3"):
        Sweep.from_dict({"experiment": 3, "variant": [{"name": "a"}]})
    with pytest.raises(ConfigError, match=r"heldout\.radii"):
        HeldOut(radii=[5.0, -1.0])


def test_rates_at_smaller_radii_equal_runs_at_those_radii(files: Path) -> None:
    # Evaluation only records collisions, so the episodes at 5 m and at 1 m are the same
    # trajectories: the 1 m rate derived from the minimum separations must equal a run at 1 m.
    base = load_sweep(files / "sweep.toml").experiment.with_changes({"env.max_time": 60.0})
    heldout = HeldOut(first_seed=10000, episodes=40, batch=40, radii=[5.0, 1.0, 20.0])
    law = evaluation.Controller("no-avoidance")
    result = evaluate(law, heldout_config(base, 20.0), heldout)
    assert result["report"]["episodes"] == 40 and len(result["episodes"]) == 40
    for radius in heldout.radii:
        records = evaluation.run_episodes(law, heldout.seeds, config=heldout_config(base, radius))
        rate = result["rates"][f"{radius:g}m"]
        assert rate["collisions"] == sum(r.collision for r in records)
    counts = [result["rates"][k]["collisions"] for k in ("1m", "5m", "20m")]
    assert counts[0] < counts[1] < counts[2]  # the radii are told apart on these episodes


def test_seed_statistics_match_hand_computed_values() -> None:
    assert aggregate.iqm(np.array([5.0, 1.0, 2.0, 3.0, 4.0, 100.0, 0.0])) == pytest.approx(3.0)
    stats = aggregate.seed_statistics(
        {"five": [0.4, 0.1, 1.0, 0.3, 0.2], "eight": [8, 1, 2, 3, 4, 5, 6, 7], "same": [0.25] * 3},
        reps=500,
    )
    five, eight, same = stats["five"], stats["eight"], stats["same"]
    assert five["mean"] == pytest.approx(0.4)
    assert five["iqm"] == pytest.approx(0.3)  # the middle three of five: 0.2, 0.3, 0.4
    assert eight["mean"] == pytest.approx(4.5)
    assert eight["iqm"] == pytest.approx(4.5)  # the middle four: 3, 4, 5, 6
    assert (five["seeds"], eight["seeds"], same["seeds"]) == (5, 8, 3)
    for s in (five, eight):
        assert s["mean_lo"] < s["mean"] < s["mean_hi"]
        assert s["iqm_lo"] <= s["iqm"] <= s["iqm_hi"]
    # A bootstrap mean of five numbers stays within their range, and is not degenerate.
    assert 0.1 <= five["mean_lo"] < 0.3 and 0.5 < five["mean_hi"] <= 1.0
    assert (same["mean_lo"], same["mean_hi"], same["iqm"]) == pytest.approx((0.25, 0.25, 0.25))
    again = aggregate.seed_statistics({"five": [0.4, 0.1, 1.0, 0.3, 0.2]}, reps=500)["five"]
    assert again == five  # reproducible: a fixed random stream


def test_probability_of_improvement_counts_pairs_of_seeds() -> None:
    poi = aggregate.improvement_probability
    assert poi([0.1, 0.2], [0.3], reps=200)["p"] == pytest.approx(1.0)
    assert poi([0.1, 0.5], [0.3], reps=200)["p"] == pytest.approx(0.5)
    assert poi([0.1, 0.3, 0.5, 0.6], [0.3], reps=200)["p"] == pytest.approx((1 + 0.5) / 4)
    assert poi([0.3], [0.3], reps=200)["p"] == pytest.approx(0.5)
    higher = poi([0.9, 0.8], [0.3], lower_is_better=False, reps=200)
    assert higher["p"] == pytest.approx(1.0) and higher["lo"] == higher["hi"] == 1.0


def test_performance_profile_is_the_fraction_above_each_threshold() -> None:
    taus = np.array([0.0, 2.5, 10.0])
    scores = {"a": np.array([[1.0, 2.0, 3.0, 4.0], [0.5, 3.0, np.inf, 6.0]]), "b": np.ones((1, 4))}
    profiles, bands = aggregate.performance_profile(scores, taus, reps=100)
    assert profiles["a"] == pytest.approx([1.0, 5 / 8, 1 / 8])
    assert profiles["b"] == pytest.approx([1.0, 0.0, 0.0])
    assert bands["a"].shape == (2, 3)
    assert np.all(bands["a"][0] <= profiles["a"]) and np.all(profiles["a"] <= bands["a"][1])


def test_a_sweep_on_a_local_ray_trains_evaluates_and_reports(files: Path) -> None:
    pytest.importorskip("ray")
    out = files / "out"
    argv = ["sweep", str(files / "sweep.toml"), "--out", str(out), "--num-cpus", "2"]
    (files / "sweep.toml").write_text(sweep_text(variants=None).replace("[0, 1]", "[0]"))
    assert cli.main(argv) == 0
    for name in ("scale-20", "scale-50"):
        trial = out / name / "s0"
        assert (trial / "policy.safetensors").exists() and (trial / "policy.json").exists()
        assert (trial / "best.safetensors").exists()
        held = json.loads((trial / "heldout.json").read_text())
        assert held["variant"] == name and held["seed"] == 0
        assert [e["seed"] for e in held["final"]["episodes"]] == list(range(10000, 10006))
        assert set(held["final"]["rates"]) == {"5m", "1m"}
        meta = json.loads((trial / "policy.json").read_text())
        assert meta["env_config"]["residual_scale"] == float(name.split("-")[1])
    for name in ("sliding-mode", "remedied"):
        assert (out / "baselines" / f"{name}.json").exists()
    results = json.loads((out / "results.json").read_text())
    assert set(results["variants"]) == {"scale-20", "scale-50"} and results["missing"] == []
    assert len(results["trials"]) == 2
    page = (out / "results.md").read_text()
    across = page.split("## Across seeds")[1].split("## Per seed")[0]
    for name in ("scale-20", "scale-50"):
        (row,) = [line for line in across.splitlines() if line.startswith(f"| {name} | final |")]
        assert re.search(r"\| 1 \| \d\.\d{3} \[\d\.\d{3}, \d\.\d{3}\] \|", row)
    per_seed = page.split("## Per seed")[1]
    assert len(re.findall(r"^\| scale-\d+ \| 0 \| (final|best) \|", per_seed, re.M)) == 4
    assert (out / "profile.png").read_bytes()[:4] == b"\x89PNG"
    # The report is rebuilt from the saved trials without training.
    (out / "results.md").unlink()
    assert cli.main(["sweep", str(files / "sweep.toml"), "--out", str(out), "--report-only"]) == 0
    assert (out / "results.md").read_text() == page
    # The output folder is not replaced without --overwrite.
    assert cli.main(argv) == 2
    # --resume skips what is done: with one trial's evaluation removed, its policy is kept
    # (not retrained) and evaluated again to the same numbers; the other trial is untouched.
    trial = out / "scale-20" / "s0"
    held = json.loads((trial / "heldout.json").read_text())
    (trial / "heldout.json").unlink()
    weights = (trial / "policy.safetensors").stat().st_mtime_ns
    other = (out / "scale-50" / "s0" / "heldout.json").stat().st_mtime_ns
    assert cli.main([*argv, "--resume"]) == 0
    assert (trial / "policy.safetensors").stat().st_mtime_ns == weights
    again = json.loads((trial / "heldout.json").read_text())["final"]
    for key in ("report", "rates", "episodes"):
        assert again[key] == held["final"][key]
    assert (out / "scale-50" / "s0" / "heldout.json").stat().st_mtime_ns == other


def test_a_variant_may_start_from_its_own_experiment(files: Path) -> None:
    (files / "direct.toml").write_text(
        TINY.replace("num_envs = 2", 'num_envs = 2\nmode = "direct"')
    )
    variants = """
[[variant]]
name = "direct"
experiment = "direct.toml"

[[variant]]
name = "residual"
"""
    (files / "sweep.toml").write_text(sweep_text(variants=variants))
    sweep = load_sweep(files / "sweep.toml")
    assert sweep.experiments["direct"].controller.mode == "direct"
    assert sweep.experiments["residual"].controller.mode == "residual"
    (files / "sweep.toml").write_text(sweep_text(variants=variants.replace('"direct.toml"', "3")))
    with pytest.raises(ConfigError, match=r"variant\[0\]\.experiment = 3 must be the path"):
        load_sweep(files / "sweep.toml")


MATRIX = 'n_pursuers = [3, 40]\nsafety_filters = ["none", "priority"]'


def test_the_generalisation_matrix_evaluates_every_size_and_filter(files: Path) -> None:
    from encircle.learning.sweep import run_baselines, run_trial, write_report

    text = sweep_text(variants=None, heldout=MATRIX).replace("[0, 1]", "[0]")
    (files / "sweep.toml").write_text(text)
    sweep = load_sweep(files / "sweep.toml")
    assert sweep.heldout.cells == [(3, "none"), (3, "priority"), (40, "none"), (40, "priority")]
    out = files / "out"
    out.mkdir()
    plan = sweep.plan(out)
    (out / "sweep.json").write_text(json.dumps(plan))
    run_baselines(plan)
    run_trial(plan, "scale-20", 0)
    held = json.loads((out / "scale-20" / "s0" / "heldout.json").read_text())
    assert set(held["matrix"]) == {"n3-none", "n3-priority", "n40-none", "n40-priority"}
    # Each cell is the evaluation at its size with its filter, nothing else changed.
    policy = evaluation.load_controller(str(out / "scale-20" / "s0" / "policy.safetensors"))
    episodes = heldout_config(sweep.experiment, 5.0, sweep.experiments["scale-20"].env.params)
    for n, f in sweep.heldout.cells:
        direct = evaluate(policy, episodes.replace(n_pursuers=n, safety_filter=f), sweep.heldout)
        stored = held["matrix"][f"n{n}-{f}"]["final"]["report"]
        assert json.dumps(stored, sort_keys=True) == json.dumps(direct["report"], sort_keys=True)
    filtered = held["matrix"]["n40-priority"]["final"]["report"]["filter"]
    assert filtered["intervention_rate"] > 0.0
    assert held["matrix"]["n40-none"]["final"]["report"]["filter"]["intervention_rate"] == 0.0
    law = json.loads((out / "baselines" / "sliding-mode.json").read_text())
    assert law["matrix"]["n3-none"]["report"]["episodes"] == 6
    write_report(out)
    results = json.loads((out / "results.json").read_text())["matrix"]
    assert results["sizes"] == [3, 40]
    rows = {(r["controller"], r["safety_filter"]): r for r in results["rows"]}
    assert set(rows) >= {("scale-20 (final)", "priority"), ("remedied", "none")}
    cell = rows[("scale-20 (final)", "priority")]["cells"]["40"]
    expected = held["matrix"]["n40-priority"]["final"]["rates"]["5m"]["rate"]
    assert cell["seeds"] == 1 and cell["collision_rate"]["mean"] == pytest.approx(expected)
    page = (out / "results.md").read_text()
    assert "## Generalisation matrix" in page and "| n = 3 | n = 40 |" in page
    assert (out / "matrix.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("heldout", "names"),
    [
        ("n_pursuers = [0]", "heldout.n_pursuers"),
        ("n_pursuers = [3, 3]", "heldout.n_pursuers"),
        ('n_pursuers = [3]\nsafety_filters = ["bogus"]', "worst-case"),
        ('safety_filters = ["none"]', "needs heldout.n_pursuers"),
        ("n_pursuers = [100000000]", "n = 100000000"),
    ],
)
def test_bad_matrix_cells_are_refused_before_anything_runs(
    files: Path, heldout: str, names: str
) -> None:
    (files / "bad.toml").write_text(sweep_text(heldout=heldout))
    with pytest.raises(ConfigError, match=re.escape(names)):
        load_sweep(files / "bad.toml")
