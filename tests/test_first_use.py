"""First use (issue 14): the default control acts, analytic control warns about ignored actions,
the environment page, PettingZoo's spaces and state, reset infos, and "human" rendering."""

from __future__ import annotations

import pydoc
import warnings
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import encircle_v1
from encircle.envs.page import page
from encircle.exceptions import ActionError, IgnoredActionWarning, RenderWarning
from encircle.sb3 import EncircleVecEnv

ROOT = Path(__file__).parents[1]


def test_the_default_control_is_residual_everywhere():
    assert encircle.EnvConfig().control == "residual"
    assert encircle.parallel_env().config.control == "residual"
    assert encircle.BatchEnv(1).config.control == "residual"
    assert EncircleVecEnv(1).config.control == "residual"
    env = encircle.parallel_env(n_pursuers=2)
    env.reset(seed=0)
    # Every pursuer now learns, so every pursuer needs an action.
    with pytest.raises(ActionError, match="no action for"):
        env.step({})
    # The batch's None is zero actions for everyone: under the default, the paper's law.
    batch, law = encircle.BatchEnv(2), encircle.BatchEnv(2, control="analytic")
    batch.reset(seed=1)
    law.reset(seed=1)
    batch.step(None)
    law.step(None)
    np.testing.assert_array_equal(batch.core.states(), law.core.states())


def test_actions_act_in_the_default_env():
    """The issue's trap: under the old default an action changed nothing."""
    runs = []
    for action in (0.0, 1.0):
        env = encircle.parallel_env(n_pursuers=3)
        env.reset(seed=0)
        infos = env.step({a: np.full(1, action) for a in env.agents})[4]
        runs.append([infos[a]["accel"] for a in env.possible_agents])
    assert all(b > a for a, b in zip(*runs, strict=True))


def _no_warning_after(step) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        step()


def test_analytic_control_warns_once_about_ignored_actions():
    env = encircle.parallel_env(n_pursuers=2, control=["analytic", "residual"])
    env.reset(seed=0)
    env.step({a: np.zeros(1) for a in env.agents})  # zeros are the law: no warning
    with pytest.warns(IgnoredActionWarning, match=r"pursuers \[0\].*control='residual'"):
        env.step({"pursuer_0": np.ones(1), "pursuer_1": np.zeros(1)})
    _no_warning_after(lambda: env.step({"pursuer_0": np.ones(1), "pursuer_1": np.zeros(1)}))
    # A non-zero action for a learning pursuer is not ignored.
    _no_warning_after(lambda: env.step({"pursuer_0": np.zeros(1), "pursuer_1": np.ones(1)}))

    batch = encircle.BatchEnv(2, n_pursuers=2, control="analytic")
    batch.reset(seed=0)
    batch.step(np.zeros((2, 2)))
    with pytest.warns(IgnoredActionWarning):
        batch.step(np.full((2, 2, 1), 0.5))
    _no_warning_after(lambda: batch.step(np.full((2, 2), 0.5)))

    vec = EncircleVecEnv(1, n_pursuers=2, control="analytic")
    vec.reset()
    with pytest.warns(IgnoredActionWarning):
        vec.step(np.full((2, 1), -0.5))
    _no_warning_after(lambda: vec.step(np.full((2, 1), -0.5)))


def test_the_environment_page_is_help_and_the_committed_doc():
    shown = pydoc.render_doc(encircle.parallel_env, renderer=pydoc.plaintext)
    for part in ("Version history", "`residual_scale`", "black_death_v3", "Encircle-v0"):
        assert part in shown
    assert encircle.parallel_env is encircle_v1.parallel_env
    assert encircle_v1.parallel_env.__doc__ == page()
    # Every schema field and its default appear in the generated table.
    for name, default, *_ in encircle.EnvConfig.fields():
        assert f"| `{name}` |" in page()
        if name != "scenario":
            assert f"`{default!r}`" in page()
    committed = (ROOT / "docs" / "environment.md").read_text(encoding="utf-8")
    assert committed == page(), (
        "docs/environment.md is out of date: python -m encircle.envs.page docs/environment.md"
    )


def test_the_old_version_names_the_new_one():
    with pytest.raises(ImportError, match="encircle_v1"):
        from encircle import encircle_v0  # noqa: F401


def test_spaces_dicts_state_space_and_reset_infos():
    env = encircle.parallel_env(n_pursuers=3, on_collision="penalize")
    observations, reset_infos = env.reset(seed=2)
    assert set(env.observation_spaces) == set(env.action_spaces) == set(env.possible_agents)
    for agent in env.possible_agents:
        assert env.observation_spaces[agent] is env.observation_space(agent)
        assert env.action_spaces[agent] is env.action_space(agent)
        assert env.observation_space(agent).contains(observations[agent])
    assert env.state_space.shape == (12,) and env.state_space.contains(env.state())
    _, _, _, _, step_infos = env.step({a: np.zeros(1) for a in env.agents})
    assert env.state_space.contains(env.state())
    for agent in env.possible_agents:
        assert reset_infos[agent].keys() == step_infos[agent].keys()
        start = reset_infos[agent]
        assert start["accel"] == 0.0 and not start["collided"] and not start["saturated"]
        assert start["min_distance"] == float("inf") and np.isfinite(start["law_accel"])
    assert {type(v) for v in reset_infos["pursuer_0"].values()} == {
        type(v) for v in step_infos["pursuer_0"].values()
    }


# Positions are unbounded (a pursuer can fly away from the target), so the state space is too,
# which pettingzoo's state test flags as "probably" too wide; every other check must pass.
@pytest.mark.filterwarnings("ignore:Environment's m.* state space value is .*infinity")
def test_pettingzoo_state_test():
    from pettingzoo.test import state_test

    state_test(encircle_v1.env(n_pursuers=3, max_time=5.0), encircle.parallel_env(n_pursuers=3), 30)


def test_human_rendering_on_a_headless_backend_warns_once():
    import matplotlib

    assert not matplotlib.get_backend().lower().startswith(("qt", "tk", "gtk", "wx", "macosx"))
    env = encircle.parallel_env(n_pursuers=2, render_mode="human")
    env.reset(seed=0)
    with pytest.warns(RenderWarning, match="non-interactive matplotlib backend"):
        assert env.render() is None
    _no_warning_after(lambda: env.step({a: np.zeros(1) for a in env.agents}))
    env.close()
