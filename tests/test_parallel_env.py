"""The PettingZoo ParallelEnv: the API tests, physics identity with the engine, episode ends,
bad input and pickling."""

from __future__ import annotations

import contextlib
import pickle

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test

import encircle
from encircle import encircle_v1
from encircle.exceptions import (
    ActionError,
    ConfigError,
    IgnoredActionWarning,
    NonFiniteError,
    RenderWarning,
    UnknownOptionError,
)

CONTROLS = ["analytic", "residual", "direct", ["analytic", "residual", "direct", "residual"]]


@pytest.mark.parametrize("control", CONTROLS)
def test_pettingzoo_api_and_seed_tests(control):
    def make():
        return encircle_v1.parallel_env(n_pursuers=4, control=control, max_time=10.0)

    # The tests act for every agent, so analytic pursuers are given (ignored) random actions.
    ignored = "analytic" in control
    with pytest.warns(IgnoredActionWarning) if ignored else contextlib.nullcontext():
        parallel_api_test(make(), num_cycles=200)
        parallel_seed_test(make, num_cycles=100)


def test_render_test_headless():
    # render_test renders in every declared mode: "human" on this headless backend warns.
    with pytest.warns(RenderWarning, match="non-interactive"):
        render_test(lambda render_mode=None: encircle_v1.env(n_pursuers=3, render_mode=render_mode))
    env = encircle_v1.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert encircle_v1.parallel_env().render() is None


def test_spaces_are_cached_and_contain_observations():
    env = encircle_v1.parallel_env(neighbours=3)
    obs, infos = env.reset(seed=3)
    assert env.observation_space("pursuer_0") is env.observation_space("pursuer_0")
    assert env.observation_space("pursuer_0").shape == (8 + 5 * 3,)
    assert env.action_space("pursuer_2") is env.action_space("pursuer_2")
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())
    assert set(infos) == set(env.possible_agents) == {f"pursuer_{i}" for i in range(6)}


def test_analytic_env_is_the_engine():
    """With decision_dt = dt the env's pursuers follow `Scenario.run` to the bit."""
    env = encircle_v1.parallel_env(
        scenario="paper-join", control="analytic", decision_dt=0.01, max_time=3.0
    )
    env.reset(seed=0)
    traj = encircle.Scenario("paper-join").run(duration=3.0)
    for k in range(1, 301):
        env.step({})
        if k % 100 == 0:
            np.testing.assert_array_equal(env.core.states()[0], traj.states[k])
    assert not env.agents  # truncated at max_time


def test_residual_zero_is_analytic_and_direct_applies_the_action():
    analytic = encircle_v1.parallel_env(scenario="paper-six", control="analytic", decision_dt=0.1)
    residual = encircle_v1.parallel_env(scenario="paper-six", decision_dt=0.1)  # the default
    analytic.reset(seed=0)
    residual.reset(seed=0)
    for _ in range(50):
        analytic.step({})
        residual.step({a: np.zeros(1) for a in residual.agents})
    np.testing.assert_array_equal(analytic.core.states(), residual.core.states())

    direct = encircle_v1.parallel_env(n_pursuers=2, control="direct")
    direct.reset(seed=1)
    _, _, _, _, infos = direct.step({"pursuer_0": np.array([0.5]), "pursuer_1": -1.0})
    assert infos["pursuer_0"]["accel"] == pytest.approx(0.5 * 50.0)
    assert infos["pursuer_1"]["accel"] == pytest.approx(-50.0)
    assert infos["pursuer_0"]["law_accel"] != infos["pursuer_0"]["accel"]


def head_on(on_collision: str):
    scenario = encircle.Scenario.from_toml(
        "[[pursuers]]\nx = -30.0\ny = 300.0\nheading = 0.0\n"
        "[[pursuers]]\nx = 30.0\ny = 300.0\nheading = 3.141592653589793\n"
        "[[pursuers]]\nrange = 600.0\nangle = -1.5\nbearing = 0.3\n"
    )
    env = encircle_v1.parallel_env(
        scenario=scenario, control="direct", on_collision=on_collision, decision_dt=0.1
    )
    env.reset(seed=0)
    for _ in range(20):
        result = env.step({a: np.zeros(1) for a in env.agents})
        if any(info["collided"] for info in result[4].values()):
            return env, result
    raise AssertionError("the head-on pair never collided")


def test_collision_policies():
    env, (_, rewards, term, _trunc, infos) = head_on("terminate")
    assert term == {"pursuer_0": True, "pursuer_1": True, "pursuer_2": False}
    assert env.agents == ["pursuer_2"]
    assert rewards["pursuer_0"] < -40.0 and infos["pursuer_0"]["min_distance"] < 5.0
    env, (_, _, term, _, _) = head_on("end")
    assert all(term.values()) and env.agents == []
    env, (_, rewards, term, _, _) = head_on("penalize")
    assert not any(term.values()) and len(env.agents) == 3 and rewards["pursuer_1"] < -40.0


def test_truncation_at_max_time():
    env = encircle_v1.parallel_env(n_pursuers=2, control="analytic", decision_dt=0.5, max_time=5.0)
    env.reset(seed=0)
    for k in range(10):
        _, _, term, trunc, _ = env.step({})
        assert all(trunc.values()) == (k == 9) and not any(term.values())
    assert env.agents == []
    # A finished episode steps to nothing, as PettingZoo's converted environments do; an action
    # there is the caller's mistake.
    assert env.step({}) == ({}, {}, {}, {}, {})
    with pytest.raises(ActionError, match="finished episode"):
        env.step({"pursuer_0": np.zeros(1)})


def test_bad_actions():
    env = encircle_v1.parallel_env(n_pursuers=3, control="residual", on_collision="penalize")
    env.reset(seed=0)
    good = {a: np.zeros(1) for a in env.agents}
    with pytest.raises(ActionError, match="unknown agent 'pursuer_9'"):
        env.step({**good, "pursuer_9": np.zeros(1)})
    with pytest.raises(ActionError, match=r"shape \(2,\)"):
        env.step({**good, "pursuer_1": np.zeros(2)})
    with pytest.raises(NonFiniteError, match="actions"):
        env.step({**good, "pursuer_1": np.array([np.nan])})
    with pytest.raises(ConfigError, match=r"\[-1, 1\]"):
        env.step({**good, "pursuer_1": np.array([1.5])})
    with pytest.raises(ActionError, match="no action for"):
        env.step({"pursuer_0": np.zeros(1)})
    mixed = encircle_v1.parallel_env(
        n_pursuers=3, control="analytic", max_time=0.5, decision_dt=0.25
    )
    mixed.reset(seed=0)
    mixed.step({})
    mixed.step({})
    with pytest.raises(ActionError):
        mixed.step({"pursuer_0": np.zeros(1)})


def test_bad_configuration():
    # An unknown keyword is a TypeError (as Python's own) naming the function and the keywords.
    with pytest.raises(TypeError, match=r"parallel_env\(\) got an unknown keyword `n_agents`.*"):
        encircle_v1.parallel_env(n_agents=3)
    with pytest.raises(UnknownOptionError, match="control mode `learned`"):
        encircle_v1.parallel_env(control="learned")
    with pytest.raises(ConfigError, match="`control`"):
        encircle_v1.parallel_env(n_pursuers=3, control=["analytic", "direct"])
    with pytest.raises(ConfigError, match=r"`decision_dt` = 0\.015"):
        encircle_v1.parallel_env(decision_dt=0.015)
    with pytest.raises(UnknownOptionError, match="on_collision"):
        encircle_v1.parallel_env(on_collision="explode")
    with pytest.raises(ConfigError, match="`residual_scale`"):
        encircle_v1.parallel_env(residual_scale=-1.0)
    with pytest.raises(ConfigError, match="exactly 6 pursuers"):
        encircle_v1.parallel_env(scenario="paper-six", n_pursuers=4)
    with pytest.raises(ValueError, match="render_mode"):
        encircle_v1.parallel_env(render_mode="ansi")
    with pytest.raises(ConfigError, match="`collision_penalty`"):
        encircle_v1.parallel_env(collision_penalty=-1.0)


def test_pickle_round_trip():
    scenario = encircle.Scenario("random-annulus").with_n_pursuers(3)
    env = encircle_v1.parallel_env(scenario=scenario, control="residual", decision_dt=0.5)
    copy = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=11)
    b, _ = copy.reset(seed=11)
    for agent in a:
        np.testing.assert_array_equal(a[agent], b[agent])
    assert pickle.loads(pickle.dumps(scenario)) == scenario


def test_state_and_record(tmp_path):
    from encircle.visual.recording import record_episode

    env = encircle_v1.parallel_env(n_pursuers=2, render_mode="rgb_array", max_time=2.0)
    env.reset(seed=0)
    assert env.state().shape == (8,) and env.state().dtype == np.float32
    path = record_episode(env, tmp_path / "episode.gif", seed=0)
    from PIL import Image

    with Image.open(path) as gif:
        assert gif.size == (700, 700) and gif.n_frames > 1
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"))
    # The time stamp in the top-left corner changes from frame to frame; the scale bar at the
    # bottom left does not.
    assert (first[:40, :150] != last[:40, :150]).any()
    np.testing.assert_array_equal(first[-40:, :150], last[-40:, :150])
    assert (first[-10, 8:50] == 0).all()


def test_infos_hold_the_engine_info_outputs_at_reset_and_step():
    env = encircle_v1.parallel_env(n_pursuers=3)
    keys = encircle._native.EnvBatch.output_names("info")
    _, infos = env.reset(seed=1)
    assert all(list(info) == keys for info in infos.values()) and len(infos) == 3
    assert infos["pursuer_2"]["law_accel"] == env.core.law_accel[0, 2]
    _, _, _, _, infos = env.step(dict.fromkeys(env.agents, np.zeros(1)))
    assert all(list(info) == keys for info in infos.values()) and len(infos) == 3
    assert infos["pursuer_1"]["min_distance"] == env.core.min_distance[0, 1]
