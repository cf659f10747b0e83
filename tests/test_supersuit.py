"""SuperSuit with every collision mode, and PettingZoo's SB3 tutorial pipeline (black_death_v3
-> pettingzoo_env_to_vec_env_v1 -> concat_vec_envs_v1 -> PPO), as docs/environment.md
documents them."""

from __future__ import annotations

import numpy as np
import pytest
import supersuit as ss

import encircle

# Two pursuers head-on, 60 m apart at 40 m/s each, collide within a second when flown straight;
# a third, far away, goes on.
HEAD_ON = encircle.Scenario.from_toml(
    "[[pursuers]]\nx = -30.0\ny = 300.0\nheading = 0.0\n"
    "[[pursuers]]\nx = 30.0\ny = 300.0\nheading = 3.141592653589793\n"
    "[[pursuers]]\nrange = 600.0\nangle = -1.5\nbearing = 0.3\n"
)
DECISIONS = 8  # per episode: max_time 2 s at decision_dt 0.25 s


def head_on(on_collision: str) -> encircle.encircle_v1.EncircleParallelEnv:
    return encircle.parallel_env(
        scenario=HEAD_ON, control="direct", on_collision=on_collision, max_time=2.0
    )


def run(vec, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps ``vec`` with zero actions; returns the observations, rewards and done flags of
    every step."""
    vec.reset(seed=0)
    observations, rewards, dones = [], [], []
    for _ in range(steps):
        obs, rew, term, trunc, _ = vec.step(np.zeros((vec.num_envs, 1), dtype=np.float32))
        observations.append(obs)
        rewards.append(rew)
        dones.append(np.logical_or(term, trunc))
    return np.array(observations), np.array(rewards), np.array(dones)


def test_without_black_death_agents_must_not_leave():
    with pytest.raises(AssertionError, match="varying numbers of active agents"):
        run(ss.pettingzoo_env_to_vec_env_v1(head_on("terminate")), DECISIONS)
    for mode in ("end", "penalize"):
        _, rewards, dones = run(ss.pettingzoo_env_to_vec_env_v1(head_on(mode)), 3 * DECISIONS)
        assert (rewards < -40.0).any()  # the collision
        assert dones.all(axis=1).sum() >= 2  # episodes ended and the vector env reset


def test_black_death_with_every_collision_mode():
    for mode in ("terminate", "end", "penalize"):
        vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(head_on(mode)))
        _, rewards, dones = run(vec, 3 * DECISIONS)
        assert (rewards < -40.0).any(), mode
        # Episodes end together for every slot, and the vector env resets and goes on.
        assert (dones.all(axis=1) == dones.any(axis=1)).all(), mode
        assert dones.all(axis=1).sum() >= 2, mode
    # Under "terminate" the colliding pair's slots are black (zero reward) until the episode
    # ends, while the third pursuer goes on.
    vec = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(head_on("terminate")))
    obs, rewards, _ = run(vec, DECISIONS)
    hit = int(np.flatnonzero(rewards[:, 0] < -40.0)[0])
    assert (rewards[hit + 1 :, :2] == 0.0).all() and (obs[hit + 1 :, :2] == 0.0).all()
    assert (obs[hit + 1 :, 2] != 0.0).any(axis=1).all()


def test_the_sb3_tutorial_pipeline_trains():
    from stable_baselines3 import PPO

    env = ss.black_death_v3(encircle.parallel_env(n_pursuers=3, max_time=2.0))
    env = ss.pettingzoo_env_to_vec_env_v1(env)
    env = ss.concat_vec_envs_v1(env, 2, num_cpus=1, base_class="stable_baselines3")
    assert env.num_envs == 6
    # No seed=: SuperSuit's SB3 wrapper has no seed() (PPO(seed=...) raises AttributeError).
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=48, n_epochs=1, device="cpu")
    # Two rollouts of 16 decisions span four episodes of 8 (and their resets).
    model.learn(total_timesteps=2 * 16 * 6)
    assert model.num_timesteps == 2 * 16 * 6
    action, _ = model.predict(env.reset()[:1], deterministic=True)
    assert action.shape == (1, 1)
    env.close()
