"""The moving target from Python: keywords, spaces, evaluation of learned controllers, CLI,
plots."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import cli
from encircle.learning import evaluation

ROOT = Path(__file__).resolve().parents[1]
CV = {"kind": "constant-velocity", "speed": 0.2, "heading": 0.5}


def test_keywords_round_trip_and_are_checked():
    config = encircle.EnvConfig(
        target_motion=CV, target_feedforward=True, observe_target_velocity=True
    )
    assert config.target_motion == CV
    assert (config.target_feedforward, config.observe_target_velocity) == (True, True)
    assert encircle.EnvConfig.from_toml(config.to_toml()) == config
    assert encircle.EnvConfig.from_dict(config.to_dict()) == config
    default = encircle.EnvConfig()
    assert default.target_motion is None and not default.target_feedforward
    with pytest.raises(encircle.ConfigError, match=r"target_motion\.speed"):
        encircle.EnvConfig(target_motion={"kind": "evasive", "speed": 1.2, "turn_rate": 0.5})
    with pytest.raises(encircle.ConfigError, match="turnrate"):
        encircle.EnvConfig(target_motion={"kind": "evasive", "speed": 0.2, "turnrate": 0.5})
    with pytest.raises(encircle.ConfigError, match="target_feedforward"):
        encircle.EnvConfig(target_feedforward=True, law="circular-formation")


def test_observe_target_velocity_adds_two_bounded_entries():
    plain = encircle.parallel_env(target_motion=CV, neighbours=2)
    seen = encircle.parallel_env(target_motion=CV, neighbours=2, observe_target_velocity=True)
    obs_plain, _ = plain.reset(seed=3)
    obs_seen, _ = seen.reset(seed=3)
    space = seen.observation_space("pursuer_0")
    assert space.shape == (8 + 5 * 2 + 2,) and plain.observation_space("pursuer_0").shape == (18,)
    assert (space.low[-2:] == -1).all() and (space.high[-2:] == 1).all()
    for agent, o in obs_seen.items():
        assert space.contains(o)
        np.testing.assert_array_equal(o[:-2], obs_plain[agent])
        # |u| / v = 0.2 whatever the pursuer's heading.
        assert np.hypot(*o[-2:]) == pytest.approx(0.2, rel=1e-6)
    batch = encircle.BatchEnv(2, target_motion=CV, observe_target_velocity=True)
    assert batch.single_observation_space.shape == (30,)


def test_the_target_moves_in_the_env_and_in_recorded_runs():
    env = encircle.BatchEnv(1, target_motion=CV)
    env.reset(seed=0)
    for _ in range(4):  # 1 s
        env.step(np.zeros((1, 6)))
    x, y = env._core.target(0)
    assert (x, y) == pytest.approx((8.0 * np.cos(0.5), 8.0 * np.sin(0.5)), abs=1e-9)
    traj = encircle.Scenario("moving-target").run(duration=10.0)
    assert traj.target_states.shape == (traj.steps + 1, 2)
    np.testing.assert_array_equal(traj.target_states[:, 0], 8.0 * traj.times)
    assert traj.metrics()["tracking_error"] is not None
    ff = encircle.Scenario("moving-target").run(duration=10.0, target_feedforward=True)
    assert not np.array_equal(ff.states, traj.states)


def test_world_fields_reach_a_learned_controller():
    pytest.importorskip("safetensors")
    path = ROOT / "docs" / "results" / "policies" / "residual-s0.safetensors"
    controller = evaluation.load_controller(str(path))
    base = encircle.EnvConfig(max_time=5.0)
    for name, value in (("target_motion", CV), ("target_feedforward", True)):
        episodes = base.replace(**{"target_motion": CV, name: value})
        run = evaluation.controller_config(controller, episodes)
        assert getattr(run, name) == value
    still = evaluation.run_episodes(controller, [0, 1], max_time=5.0)
    moving = evaluation.run_episodes(controller, [0, 1], max_time=5.0, target_motion=CV)
    assert still != moving
    assert all(r.tracking_error is None or r.tracking_error >= 0 for r in moving)
    # The report's mean is over the episodes where some pursuer reached the circle.
    made = [dataclasses.replace(moving[0], tracking_error=e) for e in (2.0, None, 4.0)]
    assert evaluation.report(made)["tracking_error"] == 3.0


def test_eval_and_run_take_the_keywords(tmp_path, capsys):
    out = tmp_path / "eval"
    code = cli.main(
        [
            "eval",
            "--episodes",
            "2",
            "--max-time",
            "5",
            "--target-motion",
            '{kind = "evasive", speed = 0.3, turn_rate = 0.5}',
            "--target-feedforward",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    records = json.loads((out / "episodes.json").read_text())
    assert all("tracking_error" in r for r in records)
    code = cli.main(
        [
            "run",
            "moving-target",
            "--duration",
            "5",
            "--target-feedforward",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert code == 0
    metrics = json.loads((tmp_path / "run" / "moving-target" / "metrics.json").read_text())
    assert metrics["tracking_error"] is not None


def test_run_takes_a_target_motion(tmp_path, capsys):
    """`encircle run --target-motion` moves the target of any scenario, as
    `Scenario.with_target_motion` does; a target with its own velocity refuses a second one."""
    paper = encircle.Scenario("paper-six")
    moved = paper.with_target_motion(CV)
    assert moved.target_motion == {**CV, "kind": "constant-velocity"}
    assert moved.with_target_motion(None) == paper
    with pytest.raises(encircle.ConfigError, match="target_motion"):
        paper.with_target_motion({"kind": "constant-velocity", "speed": 2.0, "heading": 0.0})
    drifting = encircle.Scenario.from_toml(
        "[target]\nx = 0.0\ny = 0.0\nvx = 1.0\n[random_annulus]\nn = 3\n", "drift.toml"
    )
    with pytest.raises(encircle.ConfigError, match=r"target_motion.*own velocity"):
        drifting.with_target_motion(CV)
    args = ["run", "paper-six", "--duration", "2", "--out", str(tmp_path)]
    assert cli.main([*args, "--target-motion", json.dumps(CV).replace(":", " =")]) == 0
    metrics = json.loads((tmp_path / "paper-six" / "metrics.json").read_text())
    effort = metrics["mean_effort_l1"]
    assert effort == moved.run(duration=2.0).metrics()["mean_effort_l1"]
    assert effort != paper.run(duration=2.0).metrics()["mean_effort_l1"]
    assert cli.main([*args, "--overwrite", "--target-motion", "{kind = 'nope'}"]) == 2
    assert "invalid parameter `target_motion`" in capsys.readouterr().err


def test_plots_draw_the_target_path(tmp_path):
    pytest.importorskip("matplotlib")
    from encircle.visual import plotting

    traj = encircle.Scenario("moving-target").run(duration=4.0)
    fig = plotting.plot_overview(traj, collision_radius=5.0)
    paths = [line for line in fig.axes[0].lines if line.get_linestyle() == ":"]
    assert len(paths) == 1
    np.testing.assert_array_equal(paths[0].get_xydata(), traj.target_states)
    gif = plotting.animate(traj, tmp_path / "m.gif", fps=2)
    assert Path(gif).stat().st_size > 0
