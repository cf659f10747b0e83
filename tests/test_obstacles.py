"""Dynamic obstacles (docs/environment.md): the `obstacles` keyword reaches every front, the
recorded run carries them, the renderer and the animation draw them, and an evaluation of a
learned controller meets them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import ConfigError, EnvConfig, _native, cli
from encircle.learning import evaluation

ROOT = Path(__file__).resolve().parents[1]
RANDOM = {"count": 4, "radius": 10.0, "speed": 0.5, "motion": "line"}
# On the desired circle (r_d = 100 m), against the pursuers' clockwise sense, at v / 2.
CROSSING = {
    "list": [{"radius": 10.0, "cx": 0.0, "cy": 0.0, "orbit_radius": 100.0, "angular_speed": 0.2}]
}


def test_the_keyword_is_off_by_default_and_checked():
    assert EnvConfig().obstacles is None
    config = EnvConfig(obstacles=RANDOM)
    assert config.obstacles == RANDOM
    assert EnvConfig.from_toml(config.to_toml()) == config
    assert EnvConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match=r"obstacles\.count"):
        EnvConfig(obstacles={**RANDOM, "count": 0})
    with pytest.raises(ConfigError, match="motion"):
        EnvConfig(obstacles={**RANDOM, "motion": "zigzag"})
    with pytest.raises(ConfigError, match="obstacles"):
        EnvConfig(obstacles={"count": 3})


def test_the_obstacles_reach_batch_vec_and_parallel_envs():
    plain = encircle.BatchEnv(2)
    with_obstacles = encircle.BatchEnv(2, obstacles=RANDOM)
    obs, _ = plain.reset(seed=0)
    obs_o, _ = with_obstacles.reset(seed=0)
    # Same pursuers (drawn first), other observations: the discs that come within r_s.
    np.testing.assert_array_equal(plain._core.states(), with_obstacles._core.states())
    assert with_obstacles._core.obstacles(0).shape == (4, 3)
    for _ in range(200):
        obs, *_ = plain.step(np.zeros((2, 6)))
        obs_o, *_ = with_obstacles.step(np.zeros((2, 6)))
    assert not np.array_equal(obs, obs_o)

    from encircle.sb3 import EncircleVecEnv

    vec = EncircleVecEnv(1, obstacles=RANDOM)
    vec.seed(0)
    vec.reset()
    assert vec._core.obstacles(0).shape == (4, 3)

    from encircle import encircle_v1

    env = encircle_v1.parallel_env(obstacles=RANDOM, render_mode="rgb_array")
    env.reset(seed=0)
    assert env._core.config.obstacles == RANDOM
    frame = env.render()
    assert frame is not None and frame.shape[2] == 3


def test_obstacles_are_sensed_in_the_neighbour_slots():
    # One pursuer at 30 m east of a resting disc of radius 5: its edge is 25 m away.
    scenario = {"name": "one", "pursuers": [{"x": 0.0, "y": 500.0, "heading": math.pi}]}
    disc = {"list": [{"radius": 5.0, "x": -30.0, "y": 500.0}]}
    env = _native.EnvBatch(1, scenario=scenario, obstacles=disc)
    env.reset(seed=0)
    obs = env.obs[0, 0]
    np.testing.assert_allclose(obs[8:13], [1.0, 0.5, 0.0, -1.0, 0.0], atol=1e-6)


def test_a_crossing_obstacle_is_a_collision_in_the_records():
    law = evaluation.load_controller("sliding-mode")
    kw = {"scenario": "paper-six", "max_time": 60.0}
    clean = evaluation.run_episodes(law, [0], **kw)[0]
    hit = evaluation.run_episodes(law, [0], obstacles=CROSSING, **kw)[0]
    assert (clean.collision, clean.obstacle_collisions) == (False, 0)
    assert hit.obstacle_collisions > 0 and hit.collision
    assert hit.colliding_pursuers >= hit.obstacle_collisions


def test_world_fields_reach_a_learned_controller():
    pytest.importorskip("safetensors")
    path = ROOT / "docs" / "results" / "policies" / "residual-s0.safetensors"
    policy = evaluation.load_controller(str(path))
    episodes = EnvConfig(obstacles=RANDOM)
    assert evaluation.controller_config(policy, episodes).obstacles == RANDOM
    assert "obstacles" in evaluation.WORLD_FIELDS
    kw = {"max_time": 60.0}
    clean = evaluation.run_episodes(policy, [0, 1], **kw)
    perturbed = evaluation.run_episodes(policy, [0, 1], obstacles=CROSSING, **kw)
    assert clean != perturbed
    assert sum(r.obstacle_collisions for r in perturbed) > 0


def test_the_preset_runs_and_carries_its_obstacles(tmp_path):
    scenario = encircle.Scenario("obstacles")
    assert scenario.obstacles == {"count": 3, "radius": 10.0, "speed": 0.5, "motion": "line"}
    traj = scenario.run(seed=1, duration=5.0)
    assert traj.obstacles.shape == (traj.steps + 1, 3, 2)
    np.testing.assert_array_equal(traj.obstacle_radius, [10.0] * 3)
    # Straight lines at v / 2 = 20 m/s.
    step = np.diff(traj.obstacles, axis=0)
    np.testing.assert_allclose(np.linalg.norm(step, axis=-1), 20.0 * traj.dt, rtol=1e-9)
    assert encircle.Scenario("paper-six").run(duration=1.0).obstacles.shape[1] == 0

    cli.main(["run", "obstacles", "--out", str(tmp_path), "--duration", "2", "--gif"])
    assert (tmp_path / "obstacles" / "obstacles.gif").stat().st_size > 0
    moved = scenario.with_obstacles(CROSSING)
    assert moved.obstacles["list"][0]["orbit_radius"] == 100.0
    assert scenario.with_obstacles(None).obstacles is None


def test_the_cli_passes_obstacles_to_eval(tmp_path, capsys):
    table = (
        "{list = [{radius = 10.0, cx = 0.0, cy = 0.0, orbit_radius = 100.0, angular_speed = 0.2}]}"
    )
    args = ["eval", "--episodes", "1", "--scenario", "paper-six", "--max-time", "60"]
    cli.main([*args, "--obstacles", table, "--out", str(tmp_path / "o")])
    import json

    (record,) = json.loads((tmp_path / "o" / "episodes.json").read_text())
    assert record["obstacle_collisions"] > 0 and record["collision"]
    capsys.readouterr()


def test_the_renderer_and_the_animation_draw_obstacles(tmp_path):
    from encircle.visual.render import OBSTACLE_RGB, Renderer

    r = Renderer(width=200, height=200, extent=100.0)
    frame = r.draw(np.zeros((0, 2)), np.zeros(0), np.zeros(2), obstacles=[[50.0, 0.0, 10.0]])
    # 1 px per metre: the disc of radius 10 m around (150, 100) in pixels.
    assert (frame[100, 150] == OBSTACLE_RGB).all() and (frame[100, 158] == OBSTACLE_RGB).all()
    assert not (frame[100, 163] == OBSTACLE_RGB).all()

    from encircle.visual import plotting

    traj = encircle.Scenario("obstacles").run(seed=1, duration=1.0)
    plotting.animate(traj, tmp_path / "a.gif", fps=5)
    plotting.plot_overview(traj, collision_radius=5.0, path=tmp_path / "o.png")
    assert (tmp_path / "a.gif").stat().st_size > 0
