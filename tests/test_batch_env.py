"""The batched array API: shapes, persistent buffers, autoreset, seeds and determinism."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

import encircle
from encircle import _native
from encircle.exceptions import ConfigError, ShapeError


def test_shapes_dtypes_and_persistent_buffers():
    env = encircle.BatchEnv(5, n_pursuers=4, control="residual")
    obs, infos = env.reset(seed=0)
    assert obs.shape == (5, 4, 28) and obs.dtype == np.float32
    assert env.single_observation_space.shape == (28,)
    first = obs
    obs, rew, term, trunc, infos = env.step(np.zeros((5, 4)))
    assert obs is first  # written in place
    assert rew.shape == term.shape == trunc.shape == (5, 4)
    assert rew.dtype == np.float32 and term.dtype == bool
    assert infos["final_obs"].shape == (5, 4, 28)
    assert env.metadata["autoreset_mode"] == "same-step"
    env.step(np.zeros((5, 4, 1)))  # a trailing action axis is accepted


def test_same_step_autoreset_keeps_the_last_observation():
    env = encircle.BatchEnv(3, n_pursuers=2, control="analytic", decision_dt=0.5, max_time=2.0)
    env.reset(seed=4)
    for _ in range(3):
        env.step(None)
    before = env.core.obs.copy()
    obs, _rew, term, trunc, infos = env.step(None)
    assert trunc.all() and not term.any()
    assert infos["reset_done"].all() and infos["alive"].all()
    assert env.core.elapsed == [0, 0, 0]
    # The final observation is not the first of the new episode.
    assert not np.array_equal(infos["final_obs"], obs)
    assert not np.array_equal(infos["final_obs"], before)


def test_disabled_autoreset_waits_for_reset_env():
    env = encircle.BatchEnv(
        2,
        n_pursuers=2,
        control="analytic",
        decision_dt=0.5,
        max_time=1.0,
        autoreset_mode="disabled",
    )
    env.reset(seed=0)
    env.step(None)
    _, _, _, trunc, infos = env.step(None)
    assert trunc.all() and not infos["alive"].any() and not infos["reset_done"].any()
    env.reset_env(1, seed=3)
    assert env.core.alive.tolist() == [[False, False], [True, True]]


def test_environment_e_is_the_same_whatever_the_batch():
    small = encircle.BatchEnv(2, threads=1, control="analytic")
    big = encircle.BatchEnv(7, threads=2, control="analytic")
    a, _ = small.reset(seed=9)
    b, _ = big.reset(seed=9)
    np.testing.assert_array_equal(a, b[:2])
    for _ in range(40):
        small.step(None)
        big.step(None)
    np.testing.assert_array_equal(small.core.obs, big.core.obs[:2])
    np.testing.assert_array_equal(small.core.rewards, big.core.rewards[:2])
    # A list of seeds gives each environment the stream of a single environment.
    single = encircle.BatchEnv(1)
    listed = encircle.BatchEnv(3)
    one, _ = single.reset(seed=5)
    many, _ = listed.reset(seed=[1, 5, 2])
    np.testing.assert_array_equal(one[0], many[1])


def test_threads_do_not_change_the_results():
    """400 x 6 pursuers at 25 physics steps per call are spread over threads; with episodes of
    1 s the same-step autoreset runs inside the parallel pass too."""
    kw = {"n_pursuers": 6, "control": "residual", "max_time": 1.0, "on_collision": "terminate"}
    one, two = encircle.BatchEnv(400, threads=1, **kw), encircle.BatchEnv(400, threads=2, **kw)
    one.reset(seed=4)
    two.reset(seed=4)
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(10):
        actions = rng.uniform(-1, 1, (400, 6))
        a, b = one.step(actions), two.step(actions)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a[4]["final_obs"], b[4]["final_obs"])
        np.testing.assert_array_equal(one.core.states(), two.core.states())
        resets += int(a[4]["reset_done"].sum())
    assert resets >= 400


def test_bad_input():
    env = encircle.BatchEnv(2, n_pursuers=3, control="direct")
    env.reset(seed=0)
    with pytest.raises(ShapeError, match=r"`actions` has shape"):
        env.step(np.zeros((3, 2)))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.inf
    with pytest.raises(encircle.NonFiniteError, match="index 5"):
        env.step(bad)
    with pytest.raises(ConfigError, match="`seed`"):
        env.reset(seed=[1, 2, 3])
    with pytest.raises(ConfigError, match="`num_envs` = 0"):
        encircle.BatchEnv(0)
    with pytest.raises(ConfigError, match="`env` = 5"):
        env.reset_env(5)


def test_analytic_batch_matches_single_runs():
    """Each environment of an analytic batch is the engine's recorded run of its start."""
    env = encircle.BatchEnv(
        3, scenario="random-annulus", control="analytic", decision_dt=0.01, max_time=1.0
    )
    env.reset(seed=2)
    starts = env.core.states().copy()
    for _ in range(50):
        env.step(None)
    params = encircle.GuidanceParams()
    for e in range(3):
        traj = encircle.simulate(starts[e], params, steps=50)
        np.testing.assert_array_equal(env.core.states()[e], traj.states[-1])


def test_the_outputs_table_drives_the_getters_and_the_infos():
    """`output_names()` (the core's table) lists exactly the array attributes; each has the
    shape its docstring (from the same table) begins with; the roles split the list; the
    BatchEnv infos hold every output a step does not return itself."""
    core = _native.EnvBatch(2, n_pursuers=3, neighbours=1)
    core.reset(seed=0)
    names = _native.EnvBatch.output_names()
    getters = {
        name
        for name, attr in vars(_native.EnvBatch).items()
        if inspect.isdatadescriptor(attr) and isinstance(getattr(core, name), np.ndarray)
    }
    assert sorted(getters) == sorted(names)
    sizes = {"E": 2, "n": 3, "obs_dim": core.obs_dim}
    for name in names:
        doc = getattr(_native.EnvBatch, name).__doc__
        shape = re.match(r"\(([^)]*)\) \S", doc)
        assert shape, (name, doc)
        dims = tuple(sizes[s.strip()] for s in shape.group(1).split(",") if s.strip())
        array = getattr(core, name)
        assert array.shape == dims, name
        assert array.dtype in (np.float32, np.float64, np.bool_), name
        assert getattr(core, name) is array, "a persistent buffer"
        with pytest.raises(AttributeError):
            setattr(core, name, array)
    roles = [_native.EnvBatch.output_names(role) for role in ("step", "info", "episode")]
    assert sorted(name for role in roles for name in role) == sorted(names)
    assert roles[0] == ["obs", "rewards", "terminated", "truncated"]
    with pytest.raises(ConfigError, match="role"):
        _native.EnvBatch.output_names("infos")
    env = encircle.BatchEnv(2, n_pursuers=3)
    _, infos = env.reset(seed=0)
    assert list(infos) == [name for name in names if name not in roles[0]]
    assert all(infos[name] is getattr(env.core, name) for name in infos)
