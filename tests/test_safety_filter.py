"""The safety filter through the environment, the evaluation and the CLI, and the
circular-formation baseline as an evaluation controller."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import EnvConfig, _native, cli
from encircle.exceptions import ConfigError, UnknownOptionError
from encircle.learning import evaluation

# Two pursuers head-on 60 m apart, far from the target, and a third far from both.
HEAD_ON = encircle.Scenario.from_toml(
    "[[pursuers]]\nx = -30.0\ny = 1000.0\nheading = 0.0\n"
    "[[pursuers]]\nx = 30.0\ny = 1000.5\nheading = 3.141592653589793\n"
    "[[pursuers]]\nx = 0.0\ny = -1000.0\nheading = 0.0\n"
)
# Three pursuers hundreds of metres apart: nobody within any range.
APART = encircle.Scenario.from_toml(
    "[[pursuers]]\nrange = 400.0\nangle = 0.0\nbearing = 1.5\n"
    "[[pursuers]]\nrange = 400.0\nangle = 2.1\nbearing = 1.5\n"
    "[[pursuers]]\nrange = 400.0\nangle = 4.2\nbearing = 1.5\n"
)


def episode(config: EnvConfig, seconds: float = 3.0) -> tuple[np.ndarray, dict]:
    """The accelerations of every decision of one episode (all actions 0) and its summary."""
    env = encircle._native.EnvBatch(1, config.replace(max_time=seconds), autoreset_mode="disabled")
    env.reset(seed=0)
    accels = []
    for _ in range(env.max_steps):
        env.step(np.zeros((1, env.n_pursuers)))
        accels.append(env.accel.copy())
    return np.array(accels), env.summary(0)


@pytest.mark.parametrize("control", ["analytic", "residual", "direct"])
def test_every_mode_is_filtered_in_a_head_on_encounter(control):
    base = EnvConfig(scenario=HEAD_ON, control=control, decision_dt=0.1, on_collision="penalize")
    plain_accel, plain = episode(base)
    safe_accel, safe = episode(base.replace(safety_filter="reciprocal"))
    assert not np.array_equal(plain_accel, safe_accel)
    assert safe["min_distance"] > 5.0 and not safe["collision"]
    assert safe["filter_intervention_rate"] > 0.0 and safe["filter_mean_correction"] > 0.0
    assert safe["filter_infeasible_steps"] == 0
    # Off, the metrics are zero.
    assert (plain["filter_intervention_rate"], plain["filter_mean_correction"]) == (0.0, 0.0)
    assert plain["filter_infeasible_steps"] == 0
    if control == "direct":
        assert plain["collision"]  # straight lines collide


@pytest.mark.parametrize("kind", ["reciprocal", "worst-case"])
def test_nothing_near_means_no_intervention_and_the_same_bits(kind):
    base = EnvConfig(scenario=APART, control="residual", decision_dt=0.25)
    plain_accel, plain = episode(base, 5.0)
    safe_accel, safe = episode(base.replace(safety_filter=kind), 5.0)
    assert np.array_equal(plain_accel, safe_accel)
    assert safe["filter_intervention_rate"] == 0.0 and safe["filter_mean_correction"] == 0.0
    assert {k: v for k, v in plain.items()} == {k: v for k, v in safe.items()}


def test_filter_names_are_checked_once_and_off_is_none():
    assert EnvConfig().safety_filter is None
    assert EnvConfig(safety_filter="none") == EnvConfig()
    on = EnvConfig(safety_filter="worst-case")
    assert on.safety_filter == "worst-case" and on.replace(safety_filter=None) == EnvConfig()
    assert EnvConfig.from_toml(on.to_toml()) == on
    assert EnvConfig.from_dict(json.loads(json.dumps(on.to_dict()))) == on
    with pytest.raises(UnknownOptionError) as info:
        EnvConfig(safety_filter="qp")
    message = str(info.value)
    assert "safety_filter" in message and "`qp`" in message
    assert "none, reciprocal, worst-case" in message
    with pytest.raises(ConfigError, match="safety_filter"):
        EnvConfig(safety_filter=3)
    with pytest.raises(ConfigError, match="qp"):
        EnvConfig.from_toml('safety_filter = "qp"')
    for env in (
        lambda: encircle.BatchEnv(1, safety_filter="qp"),
        lambda: encircle.encircle_v1.parallel_env(safety_filter="qp"),
    ):
        with pytest.raises(UnknownOptionError, match="worst-case"):
            env()


def test_the_filter_range_defaults_to_the_law_and_the_margin_to_the_collision_radius():
    # Head-on 60 m apart, r_s = 50 m: with a range of 100 m the filter acts from the start.
    base = EnvConfig(
        scenario=HEAD_ON, control="direct", decision_dt=0.1, safety_filter="reciprocal"
    )
    default, _ = episode(base, 0.2)
    assert not default[0].any()
    wide, _ = episode(base.replace(filter_range=100.0), 0.2)
    assert wide[0][:2].any()
    wider_law = base.replace(params=encircle.GuidanceParams(sensing_range=100.0))
    assert np.array_equal(episode(wider_law, 0.2)[0][:, :2], wide[:, :2])
    # The margin follows collision_radius unless given.
    a, _ = episode(base.replace(collision_radius=15.0))
    b, _ = episode(base.replace(filter_margin=15.0))
    assert np.array_equal(a, b) and not np.array_equal(a, episode(base)[0])


def test_the_vector_env_and_the_parallel_env_take_the_filter():
    env = encircle.BatchEnv(2, scenario=HEAD_ON, control="direct", safety_filter="reciprocal")
    env.reset(seed=0)
    env.step(np.zeros((2, 3)))
    assert env.summary(0)["filter_intervention_rate"] > 0.0
    par = encircle.encircle_v1.parallel_env(scenario=HEAD_ON, safety_filter="worst-case")
    assert par.unwrapped.config.safety_filter == "worst-case"
    from encircle.sb3 import EncircleVecEnv

    assert EncircleVecEnv(1, safety_filter="reciprocal").config.safety_filter == "reciprocal"


def test_evaluation_reports_the_filter(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "eval"
    argv = ["eval", "--episodes", "3", "--max-time", "60", "--safety-filter", "reciprocal"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["safety_filter"] == "reciprocal" and report["episodes"] == 3
    assert 0.0 < report["filter"]["intervention_rate"] < 1.0
    assert report["filter"]["mean_correction"] > 0.0
    episodes = json.loads((out / "episodes.json").read_text())
    assert all("filter_intervention_rate" in e for e in episodes)
    assert "intervened" in capsys.readouterr().out
    plain = evaluation.run_episodes(evaluation.Controller("sliding-mode"), [0, 1, 2], max_time=60.0)
    assert all(r.filter_intervention_rate == 0.0 for r in plain)
    filtered = evaluation.run_episodes(
        evaluation.Controller("sliding-mode"), [0, 1, 2], max_time=60.0, safety_filter="reciprocal"
    )
    assert [r.seed for r in filtered] == [0, 1, 2] and filtered != plain
    assert evaluation.report(plain)["filter"]["intervention_rate"] == 0.0


def test_the_cli_rejects_an_unknown_filter(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as info:
        cli.main(["eval", "--episodes", "1", "--safety-filter", "qp"])
    assert info.value.code == 2
    assert "worst-case" in capsys.readouterr().err


def test_circular_formation_is_an_evaluation_controller(tmp_path: Path):
    law = evaluation.load_controller("circular-formation")
    records = evaluation.run_episodes(law, [0, 1], max_time=120.0)
    sliding = evaluation.run_episodes(evaluation.Controller("sliding-mode"), [0, 1], max_time=120.0)
    assert [r.time_to_enclose for r in records] != [r.time_to_enclose for r in sliding]
    # The formation law encloses these starts (its defaults enclose 50 of 50 held-out ones).
    assert all(r.time_to_enclose is not None for r in records)
    assert all(r.sliding_sign_changes_per_second == 0.0 for r in records)
    out = tmp_path / "eval"
    argv = ["eval", "--controller", "circular-formation", "--episodes", "2", "--max-time", "5"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert json.loads((out / "report.json").read_text())["controller"] == "circular-formation"
    assert EnvConfig(law="circular-formation").law == "circular-formation"
    with pytest.raises(UnknownOptionError, match=", ".join(_native.law_names())):
        EnvConfig(law="pid")
    assert math.isfinite(evaluation.report(records)["effort_l1"])
