"""The native stable-baselines3 VecEnv: SB3's wrappers, terminal observations, time-limit
bootstrapping flags, black-death slots, and a short PPO run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

from encircle.sb3 import EncircleVecEnv


def test_slots_and_time_limit_flags():
    env = EncircleVecEnv(2, n_pursuers=3, control="residual", decision_dt=0.5, max_time=1.0)
    assert env.num_envs == 6
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (6, 28) and obs.dtype == np.float32
    env.step_async(np.zeros((6, 1)))
    _, _, dones, infos = env.step_wait()
    assert not dones.any()
    env.step_async(np.zeros((6, 1)))
    obs, _rewards, dones, infos = env.step_wait()
    assert dones.all()
    # The same two decisions without autoreset: their last observations are the terminal ones.
    import encircle

    twin = encircle.BatchEnv(
        2,
        n_pursuers=3,
        control="residual",
        decision_dt=0.5,
        max_time=1.0,
        autoreset_mode="disabled",
    )
    twin.reset(seed=3)
    twin.step(np.zeros((2, 3)))
    last = twin.step(np.zeros((2, 3)))[0].reshape(6, 28).copy()
    for k, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        np.testing.assert_array_equal(info["terminal_observation"], last[k])
        assert info["episode"]["l"] == 2
    # obs already belongs to the next episode: the next draw of each environment's stream.
    twin.reset_env(0)
    twin.reset_env(1)
    np.testing.assert_array_equal(obs, twin.core.obs.reshape(6, 28))
    assert not np.array_equal(obs, last)
    assert env.get_attr("n_pursuers") == [3] * 6
    assert env.env_is_wrapped(VecMonitor) == [False] * 6


def test_terminated_pursuer_becomes_a_black_death_slot():
    import encircle

    scenario = encircle.Scenario.from_toml(
        "[[pursuers]]\nx = -30.0\ny = 300.0\nheading = 0.0\n"
        "[[pursuers]]\nx = 30.0\ny = 300.0\nheading = 3.141592653589793\n"
        "[[pursuers]]\nrange = 600.0\nangle = -1.5\nbearing = 0.3\n"
    )
    env = EncircleVecEnv(1, scenario=scenario, control="direct", decision_dt=0.1)
    env.reset()
    for _ in range(20):
        env.step_async(np.zeros((3, 1)))
        obs, rewards, dones, infos = env.step_wait()
        if dones[:2].any():
            break
    assert dones.tolist() == [True, True, False]
    assert infos[0]["TimeLimit.truncated"] is False and rewards[0] < -40.0
    assert not obs[:2].any()  # the slots of the finished pursuers are dead
    env.step_async(np.ones((3, 1)))
    obs, rewards, dones, _ = env.step_wait()
    assert not obs[:2].any() and rewards[0] == 0.0 and not dones.any()


def test_short_ppo_run(tmp_path):
    import torch

    env = VecCheckNan(VecMonitor(EncircleVecEnv(4, control="residual", max_time=10.0)))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=256, n_epochs=1, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=3000)
    # Training updated the policy, and the monitor saw finished episodes (40 decisions each).
    after = list(model.policy.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    assert len(model.ep_info_buffer) > 0
    assert all(info["l"] == 40 for info in model.ep_info_buffer)
    model.save(tmp_path / "ppo")
    loaded = PPO.load(tmp_path / "ppo", device="cpu")
    obs = env.reset()
    action, _ = loaded.predict(obs, deterministic=True)
    expected, _ = model.predict(obs, deterministic=True)
    assert action.shape == (24, 1) and np.isfinite(action).all()
    np.testing.assert_array_equal(action, expected)


def test_bad_render_mode_and_bad_seed():
    from encircle.exceptions import ConfigError, UnknownOptionError

    with pytest.raises(UnknownOptionError, match="unknown render_mode 'bogus'"):
        EncircleVecEnv(1, render_mode="bogus")
    env = EncircleVecEnv(1, n_pursuers=2, render_mode="rgb_array")
    assert env.render().ndim == 3
    env.seed(-1)
    with pytest.raises(ConfigError, match="seed"):
        env.reset()
    # The refused seed is not kept: later resets work and continue the stream.
    first = env.reset()
    env.seed(5)
    assert not np.array_equal(env.reset(), first)
    env.seed(5)
    again = env.reset()
    env.seed(5)
    assert np.array_equal(env.reset(), again)
