"""The DeepSets neighbour encoder (issue 22): permutation-invariant, blind to empty slots,
trained by `encircle train` with ``ppo.encoder = "deepsets"``, saved and loaded in the safe
policy format with the same actions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("safetensors")

import gymnasium
import torch

from encircle.exceptions import ConfigError, PolicyError
from encircle.learning import experiment, policy, training
from encircle.learning.encoders import HEAD, SLOT, DeepSetsExtractor

SMALL = {"num_envs": 2, "n_steps": 32, "batch_size": 128, "n_epochs": 1, "max_time": 10.0}


def encoder(k: int = 4, tail: int = 0) -> DeepSetsExtractor:
    space = gymnasium.spaces.Box(-1.0, 1.0, (HEAD + SLOT * k + tail,), np.float32)
    torch.manual_seed(0)
    return DeepSetsExtractor(space, neighbours=k, width=16)


def observations(k: int, rows: int = 5, tail: int = 0) -> torch.Tensor:
    obs = torch.rand((rows, HEAD + SLOT * k + tail), generator=torch.Generator().manual_seed(1))
    slots = obs[:, HEAD : HEAD + SLOT * k].view(rows, k, SLOT)
    slots[..., 0] = (slots[..., 0] > 0.3).float()
    return obs


def test_slots_in_any_order_give_the_same_features():
    enc, obs = encoder(), observations(4)
    slots = obs[:, HEAD : HEAD + SLOT * 4].reshape(-1, 4, SLOT)
    shuffled = obs.clone()
    shuffled[:, HEAD : HEAD + SLOT * 4] = slots[:, [2, 0, 3, 1]].reshape(-1, SLOT * 4)
    assert not torch.equal(shuffled, obs)
    torch.testing.assert_close(enc(shuffled), enc(obs), rtol=1e-6, atol=1e-6)


def test_empty_slots_do_not_count_and_the_head_passes_through():
    enc, obs = encoder(tail=2), observations(4, tail=2)
    obs[:, HEAD] = 0.0  # the first slot of every row is empty
    moved = obs.clone()
    moved[:, HEAD + 1 : HEAD + SLOT] += 0.5
    out = enc(obs)
    assert torch.equal(enc(moved), out)
    assert out.shape == (5, HEAD + 2 + 16)
    assert torch.equal(out[:, :HEAD], obs[:, :HEAD])
    assert torch.equal(out[:, HEAD : HEAD + 2], obs[:, -2:])


def test_a_slot_count_that_does_not_fit_is_refused():
    space = gymnasium.spaces.Box(-1.0, 1.0, (HEAD + SLOT * 4,), np.float32)
    with pytest.raises(ConfigError, match="does not fit"):
        DeepSetsExtractor(space, neighbours=3, width=8)


def test_deepsets_needs_raw_observations_and_a_known_name():
    with pytest.raises(ConfigError, match="obs_normalization"):
        training.experiment_of(
            "test", None, {"encoder": "deepsets", "obs_normalization": True, **SMALL}
        )
    with pytest.raises(ConfigError, match=r"ppo\.encoder"):
        experiment.PPOTable(encoder="attention")


def test_encoder_width_acts_with_deepsets_and_is_refused_without():
    with pytest.raises(ConfigError, match=r"ppo\.encoder_width = 32"):
        experiment.PPOTable(encoder_width=32)
    assert experiment.PPOTable(encoder="deepsets").width == experiment.DEEPSETS_WIDTH
    built = training.build(encoder="deepsets", encoder_width=8, neighbours=3, **SMALL)[0]
    assert built.policy.pi_features_extractor.features_dim == HEAD + 8


def test_trained_deepsets_policy_round_trips_the_safe_format(tmp_path: Path):
    path = training.train(
        out=tmp_path / "run",
        progress_bar=False,
        tensorboard=False,
        timesteps=768,
        episodes=0,
        encoder="deepsets",
        encoder_width=8,
        neighbours=3,
        **SMALL,
    )
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["architecture"]["encoder"] == {"name": "deepsets", "neighbours": 3, "width": 8}
    assert meta["architecture"]["obs_dim"] == HEAD + SLOT * 3
    loaded = policy.load_policy(path)
    assert isinstance(loaded.network.pi_features_extractor, DeepSetsExtractor)
    assert loaded.network.pi_features_extractor is not loaded.network.vf_features_extractor
    obs = observations(3, rows=7).numpy()
    model = training.build(encoder="deepsets", encoder_width=8, neighbours=3, **SMALL)[0]
    model.policy.load_state_dict(loaded.network.state_dict())
    # The same rows through the same chunking (Policy.act): the same bits.
    expected = policy.policy_of(model, env_config={}).act(obs)
    np.testing.assert_array_equal(loaded.act(obs), expected)
    assert not np.array_equal(expected, np.zeros_like(expected))
    # The encoder's settings are checked against the observation before anything is built.
    meta["architecture"]["encoder"]["neighbours"] = 4
    (tmp_path / "run" / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="architecture"):
        policy.load_policy(path)


def test_critic_warmup_keeps_the_actors_own_encoder(tmp_path: Path):
    kw = {"timesteps": 768, "encoder": "deepsets", "encoder_width": 8, **SMALL}
    initial = training.build(**kw)[0].policy
    actor = [id(p) for p in training.actor_parameters(initial)]
    encoder_params = list(initial.pi_features_extractor.parameters())
    assert encoder_params and all(id(p) in actor for p in encoder_params)
    assert not any(id(p) in actor for p in initial.vf_features_extractor.parameters())


def test_mixed_sizes_side_by_side_are_the_single_size_envs():
    from encircle.sb3 import SIZE_SEED_STRIDE, EncircleVecEnv, MixedSizeVecEnv

    mixed = MixedSizeVecEnv(2, [3, 5], max_time=5.0)
    assert mixed.num_envs == 2 * 3 + 2 * 5
    alone = [EncircleVecEnv(2, n_pursuers=n, max_time=5.0) for n in (3, 5)]
    mixed.seed(7)
    for i, env in enumerate(alone):
        env.seed(7 + i * SIZE_SEED_STRIDE)
    np.testing.assert_array_equal(mixed.reset(), np.concatenate([e.reset() for e in alone]))
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(30):
        actions = rng.uniform(-1, 1, (16, 1))
        got = mixed.step(actions)
        parts = [alone[0].step(actions[:6]), alone[1].step(actions[6:])]
        for k in range(3):
            np.testing.assert_array_equal(got[k], np.concatenate([p[k] for p in parts]))
        assert len(got[3]) == 16
        dones += int(got[2].sum())
    assert dones > 0
    with pytest.raises(ConfigError, match="sizes"):
        MixedSizeVecEnv(2, [3, 3])
    with pytest.raises(ConfigError, match="sizes"):
        MixedSizeVecEnv(2, [3], n_pursuers=4)


def test_training_over_sizes_counts_every_slot(tmp_path: Path):
    exp = training.experiment_of("test", None, {"sizes": [2, 4], **SMALL})
    assert exp.slots == 2 * (2 + 4) and exp.rollout == 32 * 12
    model, _ = training.build(exp)
    assert model.get_env().num_envs == 12
    with pytest.raises(ConfigError, match=r"controller\.sizes"):
        training.experiment_of("test", None, {"sizes": [0, 4], **SMALL})
