"""Env snapshots (issue 13, finding 7): ``state_dict``/``load_state_dict``, ``pickle`` and
``copy.deepcopy`` keep an episode mid-way, and a copy steps to the same bits as the original;
a snapshot that does not fit is a ``SnapshotError``. One env used from two threads at once is a
``ConcurrentUseError``."""

from __future__ import annotations

import copy
import pickle
import struct
import threading
from typing import Any

import numpy as np
import pytest

import encircle
from encircle import BatchEnv, ConcurrentUseError, SnapshotError, encircle_v1

# Residual control, a wide collision radius and short episodes: 500 steps see collisions,
# terminations, truncations and (for the batches) same-step autoresets.
CONFIG = {
    "control": "residual",
    "collision_radius": 40.0,
    "max_time": 10.0,
    "decision_dt": 0.25,
    "on_collision": "terminate",
}


def bits(value: Any) -> Any:
    """A form of ``value`` whose equality is bit-for-bit equality of every float in it."""
    if isinstance(value, dict):
        return {k: bits(v) for k, v in sorted(value.items())}
    if isinstance(value, list | tuple):
        return [bits(v) for v in value]
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, np.ascontiguousarray(value).tobytes())
    if isinstance(value, float | np.floating):
        return struct.pack("<d", float(value))
    return value


def test_parallel_env_copies_step_to_the_same_bits():
    env = encircle_v1.parallel_env(**CONFIG)
    env.reset(seed=3)
    rng = np.random.default_rng(0)

    def act(agents: list[str]) -> dict[str, np.ndarray]:
        return {a: rng.uniform(-1.0, 1.0, size=1) for a in agents}

    for _ in range(17):
        env.step(act(env.agents))
    loaded = encircle_v1.parallel_env(**CONFIG)
    loaded.load_state_dict(env.state_dict())
    copies = [loaded, pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for c in copies:
        assert c.agents == env.agents
        assert bits(c.state()) == bits(env.state())
    ended = collided = 0
    for _ in range(500):
        if not env.agents:
            # reset() without a seed continues the random stream: it must be restored too.
            first = env.reset()
            for c in copies:
                assert bits(c.reset()) == bits(first)
            ended += 1
        actions = act(env.agents)
        expected = env.step(actions)
        for c in copies:
            assert bits(c.step(actions)) == bits(expected)
            assert c.agents == env.agents
        collided += sum(info["collided"] for info in expected[4].values())
    assert ended > 0 and collided > 0, (ended, collided)
    for c in copies:
        assert bits(c.core.summary(0)) == bits(env.core.summary(0))


def test_batch_env_copies_step_to_the_same_bits():
    env = BatchEnv(4, **CONFIG)
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    for _ in range(9):
        env.step(rng.uniform(-1.0, 1.0, size=(4, env.n_pursuers)))
    loaded = BatchEnv(4, **CONFIG)
    loaded.load_state_dict(env.state_dict())
    copies = [loaded, pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    resets = collided = 0
    for _ in range(500):
        actions = rng.uniform(-1.0, 1.0, size=(4, env.n_pursuers))
        expected = bits(env.step(actions))
        for c in copies:
            assert bits(c.step(actions)) == expected
        resets += int(env.core.reset_done.sum())
        collided += int(env.core.collided.sum())
    assert resets > 0 and collided > 0, (resets, collided)
    for c in copies:
        assert bits(c.summaries()) == bits(env.summaries())
        assert c.core.elapsed == env.core.elapsed


def test_vec_env_copies_step_to_the_same_bits():
    from encircle.sb3 import EncircleVecEnv

    env = EncircleVecEnv(2, **CONFIG)
    env.reset()
    rng = np.random.default_rng(2)
    for _ in range(13):
        env.step(rng.uniform(-1.0, 1.0, size=(env.num_envs, 1)))
    loaded = EncircleVecEnv(2, **CONFIG)
    loaded.load_state_dict(env.state_dict())
    copies = [loaded, pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    finished = 0
    for _ in range(300):
        actions = rng.uniform(-1.0, 1.0, size=(env.num_envs, 1))
        expected = env.step(actions)
        for c in copies:
            assert bits(c.step(actions)) == bits(expected)
        finished += int(expected[2].sum())
    assert finished > 0


def test_a_snapshot_that_does_not_fit_says_why_and_changes_nothing():
    env = BatchEnv(2, **CONFIG)
    env.reset(seed=0)
    env.step(np.zeros((2, env.n_pursuers)))
    state = env.state_dict()
    data = state["engine"]
    before = bits(env.step(None)[0])
    env.load_state_dict(state)
    cases = [
        (BatchEnv(2, **{**CONFIG, "max_time": 20.0}), state, r"`max_time`: 10\.0 .*, 20\.0 here"),
        (BatchEnv(3, **CONFIG), state, "holds 2 environments, this env 3"),
        (BatchEnv(2, autoreset_mode="disabled", **CONFIG), state, "autoreset_mode"),
        (encircle_v1.parallel_env(**CONFIG), state, "holds 2 environments, this env 1"),
        (env, {"engine": b"not a snapshot"}, "not an encircle env snapshot"),
        (env, {"engine": data[:-7]}, "corrupt bytes"),
        (env, {"engine": data + b"\0"}, "CRC-32"),
        (env, {"engine": data[:8] + b"\x07" + data[9:]}, "format version 7"),
        (env, {"engine": "text"}, "needs a dict from BatchEnv.state_dict()"),
        (env, data, "needs a dict"),
    ]
    for target, bad, message in cases:
        with pytest.raises(SnapshotError, match=message):
            target.load_state_dict(bad)
    # The failed loads left the env as it was.
    assert bits(env.step(None)[0]) == before
    assert issubclass(SnapshotError, encircle.ConfigError)
    with pytest.raises(SnapshotError, match="corrupt"):
        encircle._native.EnvBatch.from_snapshot(data[: len(data) // 2])


def test_a_fresh_env_round_trips_and_resets_like_the_original():
    env = encircle_v1.parallel_env(n_pursuers=3, control="residual")
    twin = pickle.loads(pickle.dumps(env))
    assert twin.agents == []
    assert bits(twin.reset(seed=4)) == bits(env.reset(seed=4))


def test_one_env_from_two_threads_is_a_typed_error():
    # A long step (512 environments x 500 physics steps per decision, one thread, GIL
    # released) that the second thread's call lands in; the barrier starts both together.
    env = BatchEnv(512, decision_dt=5.0, max_time=50.0, threads=1)
    env.reset(seed=0)
    barrier = threading.Barrier(2)
    errors: list[BaseException] = []
    done: list[int] = []

    def work() -> None:
        barrier.wait()
        try:
            env.step(None)
            done.append(1)
        except BaseException as err:
            errors.append(err)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(done) == 1 and len(errors) == 1, (done, errors)
    err = errors[0]
    assert isinstance(err, ConcurrentUseError) and isinstance(err, RuntimeError)
    assert "EnvBatch is in use by another thread" in str(err)
    assert "one env may be used by one thread at a time" in str(err)
    # The env is fine afterwards: one step was taken.
    assert env.core.elapsed == [1] * 512


def test_from_snapshot_keeps_the_run_options_unless_told():
    core = BatchEnv(2, threads=2, **CONFIG).core
    core.reset(0)
    data = core.snapshot()
    assert encircle._native.EnvBatch.from_snapshot(data).threads == 2
    again = encircle._native.EnvBatch.from_snapshot(data, threads=1)
    assert again.threads == 1 and again.autoreset_mode == "same-step"
    assert bits(again.obs) == bits(core.obs)
