"""Monte Carlo evaluation and training, end to end on tiny budgets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from encircle import EnvConfig, GuidanceParams, cli, law_names
from encircle.exceptions import UnknownOptionError
from encircle.learning import evaluation
from encircle.learning.sweep import Sweep


def test_wilson_interval_against_hand_values():
    lo, hi = evaluation.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = evaluation.wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))


def test_same_seeds_same_episodes_whatever_the_batch():
    law = evaluation.Controller("sliding-mode")
    a = evaluation.run_episodes(law, [3, 4, 5, 6], max_time=20.0, batch=4)
    b = evaluation.run_episodes(law, [3, 4, 5, 6], max_time=20.0, batch=3)
    c = evaluation.run_episodes(law, [5], max_time=20.0)
    assert a == b and a[2] == c[0]
    assert [r.seed for r in a] == [3, 4, 5, 6]


def test_threads_reach_the_engine_and_change_no_record(monkeypatch):
    made = []
    engine = evaluation._native.EnvBatch

    def recording(*args, **kwargs):
        env = engine(*args, **kwargs)
        made.append(env.threads)
        return env

    monkeypatch.setattr(evaluation._native, "EnvBatch", recording)
    law = evaluation.Controller("sliding-mode")
    one = evaluation.run_episodes(law, [3, 4], max_time=20.0, threads=1)
    two = evaluation.run_episodes(law, [3, 4], max_time=20.0, threads=2)
    assert made == [1, 2] and one == two


def test_report_fields():
    records = evaluation.run_episodes(
        evaluation.Controller("no-avoidance"), range(4), max_time=30.0
    )
    report = evaluation.report(records, max_time=30.0, collision_radius=5.0)
    assert report["episodes"] == 4 and report["collision_radius"] == 5.0
    assert report["collision_rate"] == sum(r.collision for r in records) / 4
    lo, hi = report["collision_rate_ci95"]
    assert 0.0 <= lo <= report["collision_rate"] <= hi <= 1.0
    assert report["rotation_reversals"] == 0.0  # the law without repulsion never reverses here
    table = evaluation.report_markdown([report])
    assert "no-avoidance" in table and table.count("\n") == 3


def test_unrecoverable_starts_are_flagged_and_left_out_of_the_recoverable_rate():
    import encircle

    # n = 40 on the annulus: some of these starts hold a pair that cannot be kept 5 m apart.
    law = evaluation.Controller("no-avoidance")
    records = evaluation.run_episodes(law, range(60), n_pursuers=40, max_time=10.0, batch=30)
    scenario = encircle.Scenario("random-annulus").with_n_pursuers(40)
    for r in records:
        start = scenario.initial_states(seed=r.seed)
        proven = encircle.unrecoverable_pair(start, GuidanceParams(), 5.0) is not None
        assert r.unrecoverable_start == proven
    flagged = [r for r in records if r.unrecoverable_start]
    assert flagged and all(r.collision for r in flagged)  # a proof: no controller avoids it
    report = evaluation.report(records)["recoverable"]
    assert report["unrecoverable_starts"] == len(flagged)
    assert report["collisions"] == sum(r.collision for r in records) - len(flagged)
    row = evaluation.report_markdown([evaluation.report(records)]).splitlines()[-1]
    assert row.split("|")[4].strip() == f"{report['collisions']}/{len(records) - len(flagged)}"


def test_unrecoverable_pair_on_constructed_encounters():
    import encircle

    params = GuidanceParams()  # 40 m/s, 50 m/s^2: turn radius 32 m
    head_on = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, math.pi]])
    assert encircle.unrecoverable_pair(head_on, params, 5.0) == (0, 1)
    apart = np.array([[0.0, 0.0, 0.0], [0.0, 200.0, 0.0]])
    assert encircle.unrecoverable_pair(apart, params, 5.0) is None
    with pytest.raises(encircle.ConfigError, match="margin"):
        encircle.unrecoverable_pair(head_on, params, -1.0)


def test_unknown_controller():
    with pytest.raises(UnknownOptionError, match="unknown controller `pid`"):
        evaluation.load_controller("pid")


def test_every_law_of_the_registry_is_a_controller():
    """The one vocabulary: `law_names()` are the analytic controllers of `load_controller`,
    `encircle eval --controller` and a sweep's baselines."""
    assert [evaluation.load_controller(name).name for name in law_names()] == law_names()
    plan = {"experiment": {}, "variant": [{"name": "v", "set": {}}]}
    assert Sweep.from_dict({**plan, "baselines": law_names()}).baselines == law_names()


def test_eval_runs_the_remedied_law(tmp_path, capsys):
    """`encircle eval --controller remedied` runs the paper's law with the remedies of
    `GuidanceParams.remedied()`, the same episodes bit for bit."""
    out = tmp_path / "eval"
    argv = ["eval", "--controller", "remedied", "--episodes", "2", "--max-time", "20"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert "remedied" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["controller"] == "remedied" and report["episodes"] == 2
    episodes = json.loads((out / "episodes.json").read_text())
    preset = evaluation.run_episodes(
        evaluation.Controller("sliding-mode"),
        [0, 1],
        max_time=20.0,
        params=GuidanceParams.remedied(),
    )
    rows = json.loads(json.dumps(evaluation.records_to_json(preset)))
    assert [{**e, "controller": None} for e in episodes] == [
        {**r, "controller": None} for r in rows
    ]
    runs = evaluation.controller_config(evaluation.Controller("remedied"), EnvConfig())
    assert runs.resolved_scenario.params == GuidanceParams.remedied() != GuidanceParams()


def test_tiny_training_and_policy_evaluation(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from encircle.learning import training

    path = training.train(
        control="residual",
        timesteps=2000,
        out=tmp_path / "run",
        num_envs=2,
        n_steps=64,
        batch_size=128,
        n_epochs=1,
        progress_bar=False,
        tensorboard=False,
        max_time=10.0,
    )
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["env_config"]["control"] == "residual" and meta["timesteps"] >= 2000
    controller = evaluation.load_controller(str(path))
    assert controller.policy is not None
    # An untrained residual policy starts at exactly zero: the law unchanged.
    fresh, _ = training.build(control="residual", num_envs=1, n_steps=8, batch_size=8)
    obs = fresh.get_env().reset()
    action, _ = fresh.predict(obs, deterministic=True)
    assert not action.any()

    out = tmp_path / "eval"
    code = cli.main(
        [
            "eval",
            "--controller",
            str(path),
            "--episodes",
            "4",
            "--max-time",
            "10",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert report["episodes"] == 4 and report["controller"] == controller.name
    assert math.isfinite(report["collision_rate"])
    episodes = json.loads((out / "episodes.json").read_text())
    assert [e["seed"] for e in episodes] == [0, 1, 2, 3]
    assert "collision rate" in capsys.readouterr().out
    assert np.isfinite(report["effort_l1"])


def test_policy_records_do_not_depend_on_the_batch():
    """One pursuer per episode: with batch 1 the policy sees one observation at a time, which
    torch evaluates with other last bits than a batch; the fixed inference chunks hide that."""
    pytest.importorskip("safetensors")
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    path = root / "docs" / "results" / "policies" / "direct-s0.safetensors"
    controller = evaluation.load_controller(str(path))
    kw = {"n_pursuers": 1, "max_time": 20.0}
    one = evaluation.run_episodes(controller, [0, 1, 2, 3, 4], batch=1, **kw)
    three = evaluation.run_episodes(controller, [0, 1, 2, 3, 4], batch=3, **kw)
    assert one == three
    assert len({r.mean_effort_l1 for r in one}) == 5
