"""Regression tests for the findings of issue 24 (Reliability II: 575 hostile inputs). Each test
names its finding (D1-D15) and reproduces the input that exposed it; every one must raise a typed
``encircle.EncircleError`` (or, for the CLI, exit 2 with one line) instead of escaping untyped,
loading corrupt state or running without bound."""

from __future__ import annotations

import json
import math
import re
import signal
import struct
import threading
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import encircle
from encircle import (
    BatchEnv,
    ConfigError,
    PolicyError,
    ResourceError,
    SnapshotError,
    UnknownKeywordError,
    UnknownOptionError,
)
from encircle.cli import main as cli


def snapshot_after(steps: int = 5) -> dict[str, Any]:
    env = BatchEnv(1)
    env.reset(seed=3)
    for _ in range(steps):
        env.step(None)
    return env.state_dict()


def with_bytes(state: dict[str, Any], offset: int, value: bytes) -> dict[str, Any]:
    engine = bytearray(state["engine"])
    engine[offset : offset + len(value)] = value
    return {**state, "engine": bytes(engine)}


# D1: NaN in a restored field that the loader did not check (the cached observations at byte
# 1042, the effort accumulator at byte 1191 of a 1-env snapshot after 5 steps).
@pytest.mark.parametrize("offset", [1042, 1191])
def test_d1_snapshot_with_nan_does_not_load(offset: int):
    state = with_bytes(snapshot_after(), offset, struct.pack("<d", math.nan))
    with pytest.raises(SnapshotError):
        BatchEnv(1).load_state_dict(state)


def varint(value: int) -> bytes:
    """postcard's (LEB128) encoding of an unsigned integer."""
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def resealed(engine: bytes, offset: int, value: bytes) -> bytes:
    """``engine`` with ``value`` written at ``offset`` of the whole snapshot and the header's
    CRC-32 recomputed: what the checksum alone cannot refuse."""
    magic, version = engine[:8], engine[8:9]
    start = 9
    while engine[start] & 0x80:
        start += 1
    body = bytearray(engine[start + 1 :])
    at = offset - (start + 1)
    body[at : at + len(value)] = value
    return magic + version + varint(zlib.crc32(body)) + bytes(body)


def offset_of(state: dict[str, Any], value: bytes) -> int:
    """Where ``value`` first occurs in the snapshot's bytes."""
    at = state["engine"].find(value)
    assert at > 0
    return at


@pytest.mark.parametrize("field", ["outputs.obs[1]", "worlds[0].law_accel[0]"])
def test_d1_resealed_snapshot_with_nan_does_not_load(field: str):
    env = BatchEnv(1)
    env.reset(seed=3)
    for _ in range(5):
        env.step(None)
    state = env.state_dict()
    if field.startswith("outputs"):
        # Two float32 entries: obs[0] unchanged, obs[1] NaN.
        obs = env._core.obs[0, 0, :2]
        offset, nan = offset_of(state, obs.tobytes()), obs[:1].tobytes() + b"\0\0\xc0\x7f"
    else:
        law = struct.pack("<d", env._core.law_accel[0, 0])
        offset, nan = offset_of(state, law), struct.pack("<d", math.nan)
    engine = resealed(state["engine"], offset, nan)
    with pytest.raises(SnapshotError, match=re.escape(f"`{field} = NaN`")):
        BatchEnv(1).load_state_dict({**state, "engine": engine})


def test_d1_no_resealed_nan_reaches_the_outputs():
    """A NaN written at every byte of the body and resealed: either refused, or (where its
    bytes fall across fields or on integers) loaded as finite state whose next step is
    finite."""
    state = snapshot_after()
    engine, nan = state["engine"], struct.pack("<d", math.nan)
    body = 10  # the header: magic, version, a CRC-32 of at least one byte
    loaded = 0
    for offset in range(body, len(engine) - 7):
        env = BatchEnv(1)
        try:
            env.load_state_dict({**state, "engine": resealed(engine, offset, nan)})
        except SnapshotError:
            continue
        loaded += 1
        obs, rewards, *_ = env.step(None)
        assert np.isfinite(obs).all() and np.isfinite(rewards).all(), offset
        summary = env.summary(0)
        assert not any(isinstance(v, float) and math.isnan(v) for v in summary.values()), offset
    assert 0 < loaded < len(engine) - body


def test_resealing_keeps_a_snapshot_loadable():
    state = snapshot_after()
    unchanged = resealed(state["engine"], 1042, state["engine"][1042:1050])
    assert unchanged == state["engine"]
    BatchEnv(1).load_state_dict({**state, "engine": unchanged})


# D2: a checksum over the body: no single-bit flip loads.
def test_d2_no_single_bit_flip_loads():
    state = snapshot_after()
    size = len(state["engine"])
    rng = np.random.default_rng(24)
    for bit in rng.choice(size * 8, size=300, replace=False):
        engine = bytearray(state["engine"])
        engine[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(SnapshotError):
            BatchEnv(1).load_state_dict({**state, "engine": bytes(engine)})


# D3: the work per call is bounded up front, with an error that states the bound.
def test_d3_physics_steps_per_decision_are_bounded():
    with pytest.raises(ResourceError, match="physics steps") as err:
        BatchEnv(1, dt=1e-9, decision_dt=1e9, max_time=1e9)
    assert "bound of 1000000 physics steps per decision" in str(err.value)
    # The largest decisions of the committed studies are far within it.
    assert BatchEnv(1, decision_dt=40.0)._core.substeps == 4000


def test_d3_pursuers_per_env_are_bounded():
    with pytest.raises(ResourceError, match="n_pursuers") as err:
        BatchEnv(1, n_pursuers=10**6)
    assert "bound of 32768 pursuers" in str(err.value)
    assert BatchEnv(1, n_pursuers=32768)._core.n_pursuers == 32768


def seconds_to_interrupt(call: Callable[[], object]) -> float:
    """Seconds that ``call()`` takes to raise KeyboardInterrupt when SIGINT comes 0.5 s in."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.5, lambda: signal.raise_signal(signal.SIGINT))
    start = time.monotonic()
    try:
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            call()
        return time.monotonic() - start
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)


DENSE = {"n_pursuers": 20_000, "decision_dt": 5.0}


def test_d3_step_answers_ctrl_c_within_a_second():
    # A dense swarm of 20,000: one decision of 500 physics steps takes about 90 s.
    env = BatchEnv(1, **DENSE)
    env.reset(seed=0)
    saved = env.state_dict()
    assert seconds_to_interrupt(lambda: env.step(None)) < 2.0
    # The interrupted decision is not stepped on from the middle, nor saved.
    with pytest.raises(ConfigError, match="interrupted step"):
        env.step(None)
    with pytest.raises(ConfigError, match="interrupted step"):
        env.state_dict()
    # A snapshot or a reset puts it back at a decision.
    env.load_state_dict(saved)
    assert env.state_dict() == saved
    env.reset(seed=0)


def test_d3_vec_env_step_answers_ctrl_c_within_a_second():
    from encircle.sb3 import EncircleVecEnv

    vec = EncircleVecEnv(1, **DENSE)
    vec.reset()
    assert seconds_to_interrupt(lambda: vec.step(np.zeros((20_000, 1)))) < 2.0


def test_d3_reset_answers_ctrl_c_between_environments():
    # 12 resets of about 0.3 s each.
    env = BatchEnv(12, n_pursuers=20_000)
    assert seconds_to_interrupt(lambda: env.reset(seed=0)) < 2.0


# D4: pyo3's argument conversions escape untyped.
D4_CALLS: list[tuple[str, Callable[[], object]]] = [
    ("BatchEnv(-1)", lambda: BatchEnv(-1)),
    ("BatchEnv(2**64)", lambda: BatchEnv(2**64)),
    ("BatchEnv(1.5)", lambda: BatchEnv(1.5)),  # type: ignore[arg-type]
    ("threads=-1", lambda: BatchEnv(1, threads=-1)),
    ("reset_env(-1)", lambda: BatchEnv(1).reset_env(-1)),
    ("summary(-1)", lambda: BatchEnv(1).summary(-1)),
    ("Scenario.run(seed=-1)", lambda: encircle.Scenario("random-annulus").run(seed=-1)),
    ("with_n_pursuers(-1)", lambda: encircle.Scenario("random-annulus").with_n_pursuers(-1)),
    (
        "initial_states(seed=2**64)",
        lambda: encircle.Scenario("random-annulus").initial_states(seed=2**64),
    ),
    (
        "simulate(steps=-1)",
        lambda: encircle.simulate(
            np.array([[300.0, 0.0, 1.0], [0.0, 300.0, 2.0]]),
            encircle.GuidanceParams(),
            dt=0.01,
            steps=-1,
        ),
    ),
    ("set_memory_limit(-1)", lambda: encircle.set_memory_limit(-1)),
    ("set_memory_limit(2**70)", lambda: encircle.set_memory_limit(2**70)),
    ("set_memory_limit(1.5)", lambda: encircle.set_memory_limit(1.5)),  # type: ignore[arg-type]
    ("from_snapshot(None)", lambda: encircle._native.EnvBatch.from_snapshot(None)),  # type: ignore[arg-type]
    ("from_toml(5)", lambda: encircle.EnvConfig.from_toml(5)),  # type: ignore[arg-type]
    ("from_dict({1: 2})", lambda: encircle.EnvConfig.from_dict({1: 2})),  # type: ignore[dict-item]
    ("from_dict(5)", lambda: encircle.EnvConfig.from_dict(5)),  # type: ignore[arg-type]
    ("EnvBatch(1, config=5)", lambda: encircle._native.EnvBatch(1, config=5)),  # type: ignore[arg-type]
    ("BatchEnv(1, config=5)", lambda: BatchEnv(1, config=5)),  # type: ignore[arg-type]
    ("with_params(5)", lambda: encircle.Scenario("paper-six").with_params(5)),  # type: ignore[arg-type]
    (
        "simulate(params=None)",
        lambda: encircle.simulate(np.zeros((2, 3)), None, steps=1),  # type: ignore[arg-type]
    ),
    ('GuidanceParams(k="10")', lambda: encircle.GuidanceParams(k="10")),  # type: ignore[arg-type]
    ("reset_env(0, seed=-1)", lambda: BatchEnv(1).reset_env(0, seed=-1)),
    ("target(1.5)", lambda: encircle._native.EnvBatch(1).target(1.5)),  # type: ignore[arg-type]
    (
        'simulate(target="x")',
        lambda: encircle.simulate(
            np.array([[300.0, 0.0, 1.0], [0.0, 300.0, 2.0]]),
            encircle.GuidanceParams(),
            steps=1,
            target="x",  # type: ignore[arg-type]
        ),
    ),
    (
        "Scenario.run(target_feedforward=5)",
        lambda: encircle.Scenario("random-annulus").run(target_feedforward=5),  # type: ignore[arg-type]
    ),
]


@pytest.mark.parametrize("call", [c for _, c in D4_CALLS], ids=[n for n, _ in D4_CALLS])
def test_d4_bad_arguments_are_typed(call: Callable[[], object]):
    with pytest.raises(ConfigError):
        call()


def test_d4_guidance_params_replace_unknown_keyword():
    with pytest.raises(UnknownKeywordError, match="bogus"):
        encircle.GuidanceParams().replace(bogus=1)
    with pytest.raises(UnknownKeywordError, match="'bogus'; the keywords are: speed"):
        encircle.GuidanceParams(bogus=1)  # type: ignore[call-arg]


def test_d4_vec_env_negative_size():
    from encircle.sb3 import EncircleVecEnv

    with pytest.raises(ConfigError):
        EncircleVecEnv(-1)


def test_d4_cli_seed_beyond_u64_is_a_usage_error(capsys: pytest.CaptureFixture[str]):
    assert cli(["run", "random-annulus", "--seed", str(2**64)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# Limits the issue asked to state or close: EnvConfig TOML text has the bound of a scenario
# file (it accepted 50 MB), and GuidanceParams pickle.
def test_env_config_toml_text_is_bounded():
    encircle.EnvConfig.from_toml("# " + "x" * 1000 + "\nmax_time = 60.0\n")
    with pytest.raises(ResourceError, match="EnvConfig TOML text"):
        encircle.EnvConfig.from_toml("# " + "x" * (1 << 20) + "\n")


def test_guidance_params_pickle():
    import pickle

    params = encircle.GuidanceParams(k=3.0, avoidance=False)
    assert pickle.loads(pickle.dumps(params)) == params


# D5 and D15: actions converted with bare numpy.
def test_d5_parallel_env_string_action():
    env = encircle.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ConfigError):
        env.step({a: "abc" for a in env.agents})


def test_d5_vec_env_wrong_action_count():
    from encircle.sb3 import EncircleVecEnv

    vec = EncircleVecEnv(2)
    vec.reset()
    with pytest.raises(ConfigError):
        vec.step(np.zeros(11))


def test_d5_ragged_actions():
    env = BatchEnv(1)
    env.reset(seed=0)
    with pytest.raises(ConfigError):
        env.step([[0.0] * 6, [0.0]])


def test_d15_complex_actions_are_refused():
    env = BatchEnv(1)
    env.reset(seed=0)
    with pytest.raises(ConfigError):
        env.step(np.zeros((1, 6), complex))


# D6: a caller that marks a returned buffer read-only.
def test_d6_read_only_buffer_is_a_typed_error():
    env = BatchEnv(1)
    obs, _ = env.reset(seed=1)
    obs.flags.writeable = False
    # The env writes into its buffers in place: a typed error naming the buffer, not a silent
    # write into an array the caller froze.
    with pytest.raises(ConfigError, match="`obs` was made read-only"):
        env.step(None)
    obs.flags.writeable = True
    env.step(None)


# D7: an unknown render mode.
def test_d7_unknown_render_mode():
    with pytest.raises(UnknownOptionError, match="render_mode"):
        encircle.parallel_env(render_mode="x")


# D8: policy sidecars beyond float range, nested too deep, of the wrong type, or with
# weights that are not finite float32 tensors.
POLICY = Path(__file__).parent.parent / "docs" / "results" / "policies" / "residual-s0"


def hostile_copy(tmp_path: Path, edit: Callable[[dict[str, Any]], object]) -> Path:
    """A copy of a committed policy whose sidecar's text is ``edit(meta)`` (a dict is dumped,
    a string written as is)."""
    meta = json.loads(POLICY.with_suffix(".json").read_text())
    text = edit(meta)
    (tmp_path / "p.json").write_text(text if isinstance(text, str) else json.dumps(meta))
    (tmp_path / "p.safetensors").write_bytes(POLICY.with_suffix(".safetensors").read_bytes())
    return tmp_path / "p.safetensors"


def big(meta: dict[str, Any], old: str, new: str) -> str:
    """The sidecar's JSON with ``old`` replaced by ``new``, where ``new`` holds ``BIG``: an
    integer of 401 digits, valid JSON beyond float range."""
    text = json.dumps(meta)
    assert old in text
    return text.replace(old, new.replace("BIG", "1" + "0" * 400))


D8_EDITS: dict[str, Callable[[dict[str, Any]], object]] = {
    "log_std_init": lambda m: big(m, '"log_std_init": -1.5', '"log_std_init": BIG'),
    "action_low": lambda m: big(m, '"action_low": [-1.0]', '"action_low": [-BIG]'),
    "clip": lambda m: big(m, '"clip": 10.0', '"clip": BIG'),
    "deep": lambda m: "[" * 100_000 + "]" * 100_000,
    "env_config-list": lambda m: m.update(env_config=[1, 2]),
    "env_config-string": lambda m: m.update(env_config="n_pursuers=6"),
}


@pytest.mark.parametrize("edit", list(D8_EDITS.values()), ids=list(D8_EDITS))
def test_d8_hostile_sidecar(tmp_path: Path, edit: Callable[[dict[str, Any]], object]):
    from encircle.learning.policy import load_policy

    with pytest.raises(PolicyError):
        load_policy(hostile_copy(tmp_path, edit))


def test_d8_the_unedited_copy_loads(tmp_path: Path):
    from encircle.learning.policy import load_policy

    assert load_policy(hostile_copy(tmp_path, lambda m: None)).obs_dim == 28


# D9: network sizes and rollout buffers count against the memory limit before anything is
# allocated.
def huge_network(meta: dict[str, Any]) -> None:
    meta["architecture"].update(net_arch=[65536] * 16, obs_dim=2**20)


def test_d9_sidecar_network_over_the_memory_limit(tmp_path: Path):
    from encircle.learning.policy import load_policy

    path = hostile_copy(tmp_path, huge_network)
    with pytest.raises(ResourceError, match=r"net_arch = \[65536, .*obs_dim = 1048576") as err:
        load_policy(path)
    assert "ENCIRCLE_MAX_BYTES" in str(err.value)


def test_d9_cli_eval_of_an_oversized_policy(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = hostile_copy(tmp_path, huge_network)
    argv = ["eval", "--controller", str(path), "--episodes", "1", "--out", str(tmp_path / "o")]
    assert "parameters) would need" in usage_error(argv, capsys)
    assert not (tmp_path / "o").exists()


def test_d9_sidecar_network_bound_follows_the_limit(tmp_path: Path):
    from encircle.learning.experiment import LOADING_BYTES_PER_PARAMETER, network_parameters
    from encircle.learning.policy import load_policy

    path = hostile_copy(tmp_path, lambda m: None)
    # The committed policy: 28 inputs, two layers of 64 for actor and critic, one action.
    parameters = network_parameters(28, 1, [64, 64])
    assert parameters == 2 * (29 * 64 + 65 * 64) + 65 + 65 + 1
    previous = encircle.memory_limit()
    try:
        encircle.set_memory_limit(parameters * LOADING_BYTES_PER_PARAMETER - 1)
        with pytest.raises(ResourceError, match="12163 parameters"):
            load_policy(path)
        encircle.set_memory_limit(parameters * LOADING_BYTES_PER_PARAMETER)
        assert load_policy(path).obs_dim == 28
    finally:
        encircle.set_memory_limit(previous)


@pytest.mark.parametrize(
    ("option", "named"),
    [("ppo.net_arch=[1000000000]", "ppo.net_arch"), (f"ppo.n_steps={2**36}", "rollout buffer")],
    ids=["net_arch", "n_steps"],
)
def test_d9_experiment_network_and_rollout_over_the_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, named: str
):
    path = tmp_path / "e.toml"
    path.write_text(TINY_EXPERIMENT)
    err = usage_error(["train", str(path), "--out", str(tmp_path / "o"), "--set", option], capsys)
    assert named in err and "ENCIRCLE_MAX_BYTES" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]


def test_d9_committed_policy_networks_match_the_count():
    """The count is the network SB3 builds (flatten and DeepSets encoders)."""
    from encircle.learning.experiment import network_parameters
    from encircle.learning.policy import load_policy

    for name in ("residual-s0", "direct-s0", "swarm-deepsets-s0", "swarm-s0"):
        policy = load_policy(POLICY.parent / f"{name}.safetensors")
        arch = policy.meta["architecture"]
        encoder = arch.get("encoder")
        count = network_parameters(
            arch["obs_dim"],
            arch["action_dim"],
            arch["net_arch"],
            encoder["width"] if encoder else None,
            shared=arch["share_features_extractor"],
        )
        built = sum(p.numel() for p in policy.network.parameters())
        # Exact without an encoder; with DeepSets the MLPs' inputs are counted at the whole
        # observation, an upper bound.
        assert count == built if encoder is None else built < count < 2 * built, name


# D10: seed lists are materialised before any check.
def test_d10_huge_episode_count_is_a_resource_error(capsys: pytest.CaptureFixture[str]):
    assert cli(["eval", "--controller", "sliding-mode", "--episodes", str(10**12)]) == 2
    assert "episodes" in capsys.readouterr().err


# D11: experiment and sweep inputs reported as internal errors.
def test_d11_empty_controller_name(capsys: pytest.CaptureFixture[str]):
    assert cli(["eval", "--controller", "", "--episodes", "1"]) == 2
    assert "internal error" not in capsys.readouterr().err


def test_d11_non_utf8_experiment(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = tmp_path / "e.toml"
    path.write_bytes(b"\xff\xfe[ppo]\n")
    assert cli(["train", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "internal error" not in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# D12: argparse errors are one line.
def test_d12_argparse_error_is_one_line(capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exit_:
        cli(["run", "paper-six", "--seed", "-1"])
    assert exit_.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# D13: an output path that is a regular file.
def test_d13_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    target = tmp_path / "file"
    target.write_text("x")
    assert cli(["run", "paper-six", "--out", str(target)]) == 2
    assert "exists" in capsys.readouterr().err


# D10-D13, further inputs: every bad input to the command line exits 2 with one line, before
# anything is written.
TINY_EXPERIMENT = """
timesteps = 300
seeds = [0]
checkpoints = 0

[env]
max_time = 10.0

[controller]
num_envs = 2

[ppo]
n_steps = 32
batch_size = 128
n_epochs = 1

[evaluation]
episodes = 2
interval = 0
"""


def usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Runs the command line on `argv`, asserts exit status 2 with one line on stderr that is
    no internal error, and returns that line."""
    assert cli(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "internal error" not in err, err
    return err


def write_sweep(folder: Path, extra: str = "", name: str = "v") -> Path:
    """A sweep file over the tiny experiment (held-out episodes 10000.., one variant)."""
    (folder / "tiny.toml").write_text(TINY_EXPERIMENT)
    path = folder / "sweep.toml"
    path.write_text(
        f'experiment = "tiny.toml"\nseeds = [0]\n{extra}\n'
        f'[[variant]]\nname = "{name}"\nset = {{ "env.residual_scale" = 20.0 }}\n'
    )
    return path


def test_d10_experiment_evaluation_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = tmp_path / "e.toml"
    path.write_text(TINY_EXPERIMENT.replace("episodes = 2", f"episodes = {10**12}"))
    err = usage_error(["train", str(path), "--out", str(tmp_path / "out")], capsys)
    assert "evaluation.episodes" in err and "ENCIRCLE_MAX_BYTES" in err
    assert not (tmp_path / "out").exists()


def test_d10_sweep_heldout_episodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = write_sweep(tmp_path, f"[heldout]\nepisodes = {10**12}\n")
    err = usage_error(["sweep", str(path), "--out", str(tmp_path / "out")], capsys)
    assert "heldout.episodes" in err and "set_memory_limit" in err
    assert not (tmp_path / "out").exists()


def test_d10_episode_bound_follows_the_memory_limit():
    from encircle.learning import evaluation
    from encircle.learning.experiment import RECORD_BYTES, check_episodes

    previous = encircle.memory_limit()
    encircle.set_memory_limit(10 * RECORD_BYTES)
    try:
        check_episodes("episodes", 10)
        with pytest.raises(ResourceError, match="at most 10 episodes"):
            check_episodes("episodes", 11)
        # A range of seeds reaches the check unmaterialised.
        with pytest.raises(ResourceError):
            evaluation.run_episodes(evaluation.Controller("sliding-mode"), range(10**12))
    finally:
        encircle.set_memory_limit(previous)


DEEP = "x = " + "[" * 5000 + "]" * 5000 + "\n"


@pytest.mark.parametrize("command", ["train", "sweep"])
def test_d11_toml_nested_5000_deep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
):
    path = tmp_path / "deep.toml"
    path.write_text(DEEP)
    err = usage_error([command, str(path), "--out", str(tmp_path / "out")], capsys)
    assert "too deeply" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "options",
    [
        ["--timesteps", "1" + "0" * 400],
        ["--seeds", str(2**32)],
        ["--set", "seeds=[4294967296]"],
        ["--set", "ppo.n_epochs=" + "[" * 5000],
        ["--set", "evaluation.first_seed=18446744073709551615"],
    ],
    ids=["timesteps-401-digits", "seed-2**32", "set-seed-2**32", "set-deep", "eval-seeds-past-u64"],
)
def test_d11_train_options_refused_before_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], options: list[str]
):
    path = tmp_path / "e.toml"
    path.write_text(TINY_EXPERIMENT)
    usage_error(["train", str(path), "--out", str(tmp_path / "out"), *options], capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]


def test_d11_training_seed_beyond_32_bits_in_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    path = tmp_path / "e.toml"
    path.write_text(TINY_EXPERIMENT.replace("seeds = [0]", "seeds = [4294967296]"))
    assert "4294967295" in usage_error(["train", str(path), "--out", str(tmp_path / "o")], capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.toml"]


@pytest.mark.parametrize(
    "plan",
    ["not json", "{}", "[]", '{"seeds": [0]}', "\xff", "[" * 100_000],
    ids=["text", "empty-object", "list", "partial", "non-utf8", "deep"],
)
def test_d11_report_only_on_a_bad_sweep_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], plan: str
):
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_bytes(plan.encode("latin-1"))
    err = usage_error(["sweep", "s.toml", "--out", str(out), "--report-only"], capsys)
    assert "sweep.json" in err


def test_d11_report_only_on_a_plan_with_a_bad_variant_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    from encircle.learning.sweep import load_sweep

    out = tmp_path / "out"
    out.mkdir()
    plan = load_sweep(write_sweep(tmp_path)).plan(out)
    plan["variants"][0]["name"] = "../escape"
    (out / "sweep.json").write_text(json.dumps(plan))
    usage_error(["sweep", "s.toml", "--out", str(out), "--report-only"], capsys)


def test_d11_eval_seeds_past_the_engine_range(capsys: pytest.CaptureFixture[str]):
    err = usage_error(["eval", "--seed", str(2**64 - 1), "--episodes", "2"], capsys)
    assert "--seed" in err


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["bogus"],
        ["run"],
        ["run", "paper-six", "--bogus"],
        ["eval", "--episodes", "x"],
        ["eval", "--obstacles", "[" * 5000],
        ["train"],
        ["sweep", "s.toml", "--num-cpus", "0"],
    ],
    ids=[
        "none",
        "unknown-command",
        "no-scenario",
        "unknown-option",
        "bad-count",
        "deep-toml",
        "no-file",
        "zero-cpus",
    ],
)
def test_d12_every_argparse_error_is_one_line(capsys: pytest.CaptureFixture[str], argv: list[str]):
    with pytest.raises(SystemExit) as exit_:
        cli(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("encircle"), err


def test_d13_eval_out_is_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
):
    monkeypatch.chdir(tmp_path)
    for out in (".", str(tmp_path.parent)):
        err = usage_error(["eval", "--episodes", "1", "--out", out, "--overwrite"], capsys)
        assert "working directory" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["run", "eval", "reproduce"])
def test_d13_out_under_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str):
    target = tmp_path / "file"
    target.write_text("x")
    argv = {"run": ["run", "paper-six"], "eval": ["eval", "--episodes", "1"]}.get(
        command, ["reproduce"]
    )
    assert "is not a folder" in usage_error([*argv, "--out", str(target / "sub")], capsys)
    assert target.read_text() == "x"


def test_d13_long_variant_name_is_refused_before_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    path = write_sweep(tmp_path, name="v" * 300)
    assert "variant.name" in usage_error(["sweep", str(path), "--out", str(tmp_path / "o")], capsys)
    assert not (tmp_path / "o").exists()


def test_d13_a_failed_swap_restores_the_old_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from encircle import atomic

    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    real = atomic.os.replace

    def replace(src: Any, dst: Any) -> None:
        if ".partial-" in str(src):
            raise OSError(16, "Device or resource busy")
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with pytest.raises(OSError), atomic.output_folder(out, overwrite=True) as staging:
        (staging / "new.txt").write_text("new")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert (out / "old.txt").read_text() == "old"


# Found by the fuzzer of experiment and sweep files (fuzz/python/fuzz_api.py): integers past
# float range, or past the digits Python reads, escaped as OverflowError / ValueError.
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[ppo]\nlearning_rate = 1" + "0" * 400, "ppo.learning_rate is an integer of 401 digits"),
        ("[evaluation]\nepisodes = 1" + "0" * 400, "about 2^"),
        ("timesteps = " + "9" * 5000, "more than 4300 digits"),
    ],
    ids=["float-field", "episodes-gib", "digits"],
)
def test_experiment_integers_past_float_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
):
    path = tmp_path / "e.toml"
    path.write_text(text + "\n")
    assert message in usage_error(["train", str(path), "--out", str(tmp_path / "o")], capsys)


def test_sweep_float_field_past_float_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = write_sweep(tmp_path, "cpus_per_trial = 1" + "0" * 400)
    err = usage_error(["sweep", str(path), "--out", str(tmp_path / "o")], capsys)
    assert "cpus_per_trial is an integer of 401 digits" in err


# D14: Scenario.run's memory estimate covers the arrays it returns (it was 17% low).
@pytest.mark.parametrize(
    "keywords",
    [{}, {"sensing_range_std": 1.0, "sensing_delay": 2}],
    ids=["exact", "perturbed-sensing"],
)
def test_d14_run_estimate_covers_the_result(keywords: dict[str, Any]):
    scenario = encircle.Scenario("random-annulus").with_n_pursuers(50)
    traj = scenario.run(duration=2.0, **keywords)
    held = sum(v.nbytes for v in vars_of(traj).values() if isinstance(v, np.ndarray))
    previous = encircle.memory_limit()
    try:
        # The estimate is at least what the result holds: a limit one byte below is refused.
        encircle.set_memory_limit(held - 1)
        with pytest.raises(ResourceError, match="trajectory"):
            scenario.run(duration=2.0, **keywords)
    finally:
        encircle.set_memory_limit(previous)


def vars_of(traj: encircle.Trajectory) -> dict[str, Any]:
    """Every public attribute of a trajectory."""
    return {name: getattr(traj, name) for name in dir(traj) if not name.startswith("_")}


# Limits stated in the issue: GuidanceParams pickles (a fix already in; kept as a test).
def test_guidance_params_pickle_round_trips():
    import pickle

    params = encircle.GuidanceParams().replace(k=12.0)
    assert pickle.loads(pickle.dumps(params)) == params
