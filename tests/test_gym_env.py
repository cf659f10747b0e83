"""The single-agent Gymnasium environment: registration on ``import encircle``, gymnasium's
checker (warnings are errors here), the learner acting among pursuers under the law, bad
input, and vectorisation by gymnasium."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from encircle.envs.gym_env import EncircleGymEnv
from encircle.exceptions import ConfigError, RenderWarning

ID = "encircle/Encircle-v0"


def test_make_and_check_env_without_a_warning():
    env = gymnasium.make(ID, n_pursuers=4, max_time=5.0, render_mode="rgb_array")
    assert isinstance(env.unwrapped, EncircleGymEnv)
    # The passive checker that make() wraps around the env runs on the first reset and step.
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "law_accel" in info
    env.step(env.action_space.sample())
    check_env(env.unwrapped, skip_render_check=True)
    direct = gymnasium.make(ID, n_pursuers=3, control="direct", learner=2, max_time=3.0)
    check_env(direct.unwrapped, skip_render_check=True)
    # The render check also makes the env in each declared mode: "human" on this headless
    # backend gives the RenderWarning it is designed to give (test_first_use), and nothing else.
    with pytest.warns(RenderWarning) as caught:
        check_env(env.unwrapped)
    assert {type(w.message) for w in caught} == {RenderWarning}
    assert env.render().shape == (700, 700, 3)
    env.close()


def test_the_learner_acts_and_the_others_follow_the_law():
    # One physics step per decision: the others apply the law's command at the start.
    env = gymnasium.make(ID, n_pursuers=3, control="direct", learner=1, decision_dt=0.01)
    env = env.unwrapped
    assert env.config.control == ["analytic", "direct", "analytic"]
    env.reset(seed=4)
    core = env.parallel_env.core
    law = core.law_accel[0].copy()
    _obs, reward, terminated, truncated, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["accel"] == pytest.approx(0.5 * 50.0) and isinstance(reward, float)
    assert not terminated and not truncated
    np.testing.assert_array_equal(core.accel[0][[0, 2]], law[[0, 2]])
    assert core.accel[0][1] != law[1]


def test_episode_ends_are_the_learners():
    env = EncircleGymEnv(n_pursuers=2, decision_dt=0.5, max_time=2.0)
    env.reset(seed=1)
    ends = [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(4)]
    assert ends == [(False, False)] * 3 + [(False, True)]
    # Same seed, same episode.
    first, _ = env.reset(seed=9)
    again, _ = env.reset(seed=9)
    np.testing.assert_array_equal(first, again)


def test_bad_arguments():
    with pytest.raises(ConfigError, match=r"`learner` = 6 .*\[0, 6\)"):
        EncircleGymEnv(learner=6)
    with pytest.raises(ConfigError, match="`learner`"):
        EncircleGymEnv(learner=True)
    with pytest.raises(ConfigError, match=r"`control`.*list"):
        EncircleGymEnv(n_pursuers=2, control=["residual", "direct"])
    with pytest.raises(ConfigError, match="'analytic' leaves the learner"):
        EncircleGymEnv(control="analytic")
    with pytest.raises(TypeError, match=r"gymnasium\.make\(\) got an unknown keyword"):
        gymnasium.make(ID, n_agents=3)


def test_make_vec():
    envs = gymnasium.make_vec(ID, num_envs=2, vectorization_mode="sync", n_pursuers=3)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 28)
    obs, rewards, *_ = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, 28) and rewards.shape == (2,)
    envs.close()


def _python(code: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout


def test_registration_is_cheap_and_optional():
    # import encircle imports neither gymnasium nor the environment nor pettingzoo; the id is
    # registered once gymnasium is imported, after encircle or before it ...
    heavy = "('gymnasium', 'pettingzoo', 'encircle.envs.gym_env')"
    loaded = _python(
        "import sys, encircle\n"
        f"print([m for m in {heavy} if m in sys.modules])\n"
        "import gymnasium\n"
        f"assert {ID!r} in gymnasium.registry\n"
        f"print([m for m in {heavy} if m in sys.modules])"
    )
    assert loaded.split("\n")[:2] == ["[]", "['gymnasium']"]
    _python(f"import gymnasium, encircle\nassert {ID!r} in gymnasium.registry")
    # A package that probes for gymnasium first (torchrl calls importlib.util.find_spec at
    # import) gets a spec nobody runs: the registration must wait for the real import.
    _python(
        "import importlib.util, encircle\n"
        "assert importlib.util.find_spec('gymnasium') is not None\n"
        f"import gymnasium\nassert {ID!r} in gymnasium.registry"
    )
    # ... and encircle works without gymnasium (the env extra) installed.
    _python(
        "import sys\nsys.modules['gymnasium'] = None\n"
        "import encircle\nencircle.Scenario('paper-six').run(duration=0.1)"
    )


def test_a_schedule_in_the_single_agent_env():
    """Under a schedule the joiners follow the law, the learner's episode ends when it is
    removed, and a learner that would only join later is refused."""
    schedule = [{"time": 1.0, "join": 2}, {"time": 2.5, "leave": [2]}]
    kw = {"scenario": "join-leave", "max_time": 5.0, "schedule": schedule}
    check_env(EncircleGymEnv(**kw), skip_render_check=True)
    env = EncircleGymEnv(learner=2, **kw)
    assert env.config.control == ["residual" if i == 2 else "analytic" for i in range(6)]
    env.reset(seed=0)
    parallel = env.parallel_env
    ends = []
    for _ in range(10):  # decisions of 0.25 s
        _obs, _reward, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        ends.append((terminated, truncated, info["left"]))
        if terminated or truncated:
            break
    # Leaves at 2.5 s, the end of decision 10, with the joiners in the scene since 1 s.
    assert ends == [(False, False, False)] * 9 + [(True, False, True)]
    assert len(parallel.agents) == 5
    with pytest.raises(ConfigError, match=r"`learner` = 4 .*\[0, 4\) \(the other 2 join later\)"):
        EncircleGymEnv(learner=4, **kw)
