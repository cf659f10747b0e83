"""The safe policy format: weights as safetensors, architecture as JSON, nothing executed."""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("safetensors")

import torch

from encircle import cli
from encircle.exceptions import PolicyError
from encircle.learning import evaluation, policy, training

ROOT = Path(__file__).resolve().parents[1]
ENV = {"max_time": 10.0, "n_pursuers": 6}


class Payload:
    """Unpickling this runs ``touch MARKER``: what a malicious policy file would carry."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def model():
    """A small direct-control PPO model with random, non-zero weights (the deterministic
    actions of an untrained residual model are all zero and would compare trivially)."""
    model, _ = training.build(control="direct", num_envs=1, n_steps=8, batch_size=8, **ENV)
    generator = torch.Generator().manual_seed(7)
    with torch.no_grad():
        for param in model.policy.parameters():
            param.copy_(torch.randn(param.shape, generator=generator) * 0.5)
    return model


@pytest.fixture()
def saved(model, tmp_path: Path) -> Path:
    return policy.save_policy(model, tmp_path / "pol", env_config={"control": "direct", **ENV})


def observations(rows: int, dim: int = 28, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(rows, dim)).astype(np.float32)


def sb3_actions(model, obs: np.ndarray) -> np.ndarray:
    """SB3's deterministic actions, asked for in the chunks the safe policy uses."""
    rows = policy.CHUNK_ROWS
    return np.concatenate(
        [model.predict(obs[k : k + rows], deterministic=True)[0] for k in range(0, len(obs), rows)]
    )


def test_safe_policy_acts_exactly_like_sb3(model, saved: Path) -> None:
    assert saved.suffix == ".safetensors" and saved.with_suffix(".json").exists()
    loaded = policy.load_policy(saved)
    obs = observations(3 * policy.CHUNK_ROWS)
    expected = sb3_actions(model, obs)
    assert np.abs(expected).max() > 0.1, "the test needs non-trivial actions"
    assert np.array_equal(loaded.act(obs), expected)
    assert np.array_equal(policy.load_policy(saved.with_suffix(".json")).act(obs), expected)
    meta = json.loads(saved.with_suffix(".json").read_text())
    assert meta["format"] == policy.FORMAT and meta["format_version"] == policy.FORMAT_VERSION
    arch = meta["architecture"]
    assert (arch["net_arch"], arch["activation"], arch["obs_dim"], arch["action_dim"]) == (
        [64, 64],
        "Tanh",
        28,
        1,
    )
    assert arch["log_std_init"] == -0.5 and meta["obs_normalization"] is None
    assert meta["env_config"] == {"control": "direct", **ENV}
    versions = {"encircle", "torch", "stable_baselines3", "safetensors", "numpy"}
    assert set(meta["versions"]) == versions


def test_actions_do_not_depend_on_the_rows_around_them(saved: Path) -> None:
    """torch gives a single row (a matrix-vector product) other last bits than the same row in
    a batch; the fixed chunks make every row's action the same however it is asked for."""
    loaded = policy.load_policy(saved)
    obs = observations(300)
    together = loaded.act(obs)
    alone = np.concatenate([loaded.act(obs[k : k + 1]) for k in range(len(obs))])
    in_sevens = np.concatenate([loaded.act(obs[k : k + 7]) for k in range(0, len(obs), 7)])
    assert np.array_equal(together, alone) and np.array_equal(together, in_sevens)


def test_act_runs_torch_on_one_thread_and_restores_the_count(saved: Path) -> None:
    """Policy.act sets torch to one thread for its chunks (a pool of spinning threads beside
    the engine's stalled evaluation 40x on a busy host) and gives the caller's count back; the
    actions do not depend on the caller's count."""
    loaded = policy.load_policy(saved)
    obs = observations(600)
    before = torch.get_num_threads()
    seen = []
    forward = loaded.network.action_net.forward
    try:
        loaded.network.action_net.forward = lambda x: (
            seen.append(torch.get_num_threads()),
            forward(x),
        )[1]
        with policy.torch_threads(2):
            two = loaded.act(obs)
            assert torch.get_num_threads() == 2
    finally:
        loaded.network.action_net.forward = forward
    assert seen == [1, 1, 1] and torch.get_num_threads() == before
    assert np.array_equal(two, loaded.act(obs))


def test_sb3_zip_is_read_without_unpickling(model, saved: Path) -> None:
    zipped = saved.with_suffix(".zip")
    model.save(zipped)
    obs = observations(policy.CHUNK_ROWS)
    assert np.array_equal(policy.load_policy(zipped).act(obs), sb3_actions(model, obs))


def malicious_copy(good: Path, marker: Path) -> Path:
    """`good` (an SB3 zip) with one extra pickled entry in its `data` that runs a command."""
    evil = good.with_name("evil.zip")
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            content = src.read(item)
            if item.filename == "data":
                data = json.loads(content)
                data["exploit"] = {
                    ":type:": "<class 'object'>",
                    ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode(),
                }
                content = json.dumps(data).encode()
            dst.writestr(item, content)
    return evil


def test_malicious_zip_runs_nothing(model, saved: Path, tmp_path: Path) -> None:
    from stable_baselines3 import PPO

    good = saved.with_suffix(".zip")
    model.save(good)
    marker = tmp_path / "marker"
    evil = malicious_copy(good, marker)
    shutil.copy(saved.with_suffix(".json"), evil.with_suffix(".json"))
    # The file is really malicious: stable-baselines3 runs its payload while loading it.
    PPO.load(evil, device="cpu")
    assert marker.exists()
    marker.unlink()

    obs = observations(policy.CHUNK_ROWS)
    assert np.array_equal(policy.load_policy(evil).act(obs), sb3_actions(model, obs))
    controller = evaluation.load_controller(str(evil))
    assert controller.name == "evil" and controller.env_config["control"] == "direct"
    argv = ["eval", "--controller", str(evil), "--episodes", "2", "--max-time", "2"]
    assert cli.main(argv) == 0
    assert not marker.exists()
    # Only the explicit trust flag hands the file to stable-baselines3.
    assert cli.main([*argv, "--trust-policy-file"]) == 0
    assert marker.exists()


def test_pickled_objects_in_the_weights_are_refused(model, saved: Path, tmp_path: Path) -> None:
    good = saved.with_suffix(".zip")
    model.save(good)
    marker = tmp_path / "marker"
    evil = tmp_path / "weights.zip"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            content = src.read(item)
            if item.filename == "policy.pth":
                buffer = tmp_path / "evil.pth"
                torch.save({"w": Payload(marker)}, buffer)
                content = buffer.read_bytes()
            dst.writestr(item, content)
    shutil.copy(saved.with_suffix(".json"), evil.with_suffix(".json"))
    with pytest.raises(PolicyError, match="not plain tensors"):
        policy.load_policy(evil)
    assert not marker.exists()


def test_corrupt_and_mismatched_files_are_policy_errors(saved: Path, tmp_path: Path) -> None:
    sidecar = saved.with_suffix(".json")
    meta = json.loads(sidecar.read_text())

    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "pol.safetensors").write_bytes(saved.read_bytes()[:1000])
    shutil.copy(sidecar, broken / "pol.json")
    with pytest.raises(PolicyError, match="corrupt or mismatched"):
        policy.load_policy(broken / "pol.safetensors")

    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(saved, other / "pol.safetensors")
    meta_other = {**meta, "architecture": {**meta["architecture"], "net_arch": [32]}}
    (other / "pol.json").write_text(json.dumps(meta_other))
    with pytest.raises(PolicyError, match="do not fit the architecture"):
        policy.load_policy(other / "pol.safetensors")
    (other / "pol.json").write_text("{not json")
    with pytest.raises(PolicyError, match="not valid JSON"):
        policy.load_policy(other / "pol.safetensors")
    (other / "pol.json").write_text(json.dumps({"env_config": {}}))
    with pytest.raises(PolicyError, match="trust=True"):
        policy.load_policy(other / "pol.safetensors")
    bad_arch = {**meta, "architecture": {**meta["architecture"], "activation": "os.system"}}
    (other / "pol.json").write_text(json.dumps(bad_arch))
    with pytest.raises(PolicyError, match='no valid "architecture"'):
        policy.load_policy(other / "pol.safetensors")

    loaded = policy.load_policy(saved)
    with pytest.raises(PolicyError, match="observations of 28 numbers"):
        loaded.act(np.zeros((4, 23), dtype=np.float32))


@pytest.mark.parametrize("damage", ["truncate", "sidecar"])
def test_cli_reports_a_bad_policy_in_one_line(
    saved: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    if damage == "truncate":
        saved.write_bytes(saved.read_bytes()[:100])
    else:
        saved.with_suffix(".json").write_text("[1, 2")
    assert cli.main(["eval", "--controller", str(saved), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("encircle: error: ") and err.count("\n") == 1, err


def test_loading_leaves_torch_random_state_alone(saved: Path) -> None:
    before = torch.random.get_rng_state()
    policy.load_policy(saved)
    assert torch.equal(before, torch.random.get_rng_state())


def test_trusted_zip_converts_to_the_safe_format(model, saved: Path, tmp_path: Path) -> None:
    zipped = tmp_path / "sb3.zip"
    model.save(zipped)
    (tmp_path / "sb3.json").write_text(json.dumps({"env_config": {"control": "direct"}}))
    with pytest.raises(PolicyError, match="not an encircle policy sidecar"):
        policy.load_policy(zipped)
    converted = policy.load_policy(zipped, trust=True).save(tmp_path / "converted")
    obs = observations(policy.CHUNK_ROWS)
    assert np.array_equal(policy.load_policy(converted).act(obs), sb3_actions(model, obs))
    assert policy.load_policy(converted).env_config == {"control": "direct"}


def test_observation_normalisation_is_applied_as_vecnormalize_does(tmp_path: Path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from encircle.sb3 import EncircleVecEnv

    env = VecNormalize(EncircleVecEnv(1, control="direct", **ENV), norm_reward=False)
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
    env.reset()
    for _ in range(20):  # gather running statistics
        env.step(np.zeros((env.num_envs, 1), dtype=np.float32))
    path = policy.save_policy(model, tmp_path / "norm", env_config={"control": "direct"})
    loaded = policy.load_policy(path)
    assert loaded.meta["obs_normalization"]["clip"] == env.clip_obs
    raw = observations(policy.CHUNK_ROWS) * 3.0 + 1.0
    assert np.array_equal(loaded.act(raw), sb3_actions(model, env.normalize_obs(raw)))


def test_committed_policies_are_in_the_safe_format() -> None:
    policies = ROOT / "docs" / "results" / "policies"
    for name in ("residual", "direct"):
        controller = evaluation.load_controller(str(policies / f"{name}-s0.safetensors"))
        assert controller.env_config["control"] == name
        actions = controller.policy.act(observations(10))
        assert actions.shape == (10, 1) and np.all(np.abs(actions) <= 1.0)
    assert not list((ROOT / "docs").rglob("*.zip"))


@pytest.mark.parametrize("kind", ["residual", "direct"])
def test_the_results_policies_of_every_seed_load_and_act(kind: str) -> None:
    """docs/results/policies holds the best policy of each training seed of docs/results.md;
    `encircle eval --controller PATH` runs each one."""
    paths = sorted((ROOT / "docs" / "results" / "policies").glob(f"{kind}-s*.safetensors"))
    assert [p.stem for p in paths] == [f"{kind}-s{s}" for s in range(5)]
    for path in paths:
        controller = evaluation.load_controller(str(path))
        assert controller.env_config["control"] == kind
        records = evaluation.run_episodes(controller, [10000], max_time=2.0)
        assert len(records) == 1 and records[0].controller == path.stem
