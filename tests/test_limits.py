"""No input aborts the interpreter or reaches it as a panic: oversized requests are refused
before allocating, every scenario field is checked, long calls answer Ctrl-C."""

from __future__ import annotations

import _thread
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import encircle
from encircle import exceptions as ex

START = encircle.Scenario("paper-six").initial_states()
PARAMS = encircle.GuidanceParams()


@pytest.fixture()
def limit():
    """Sets the memory limit for one test and restores the default afterwards."""
    yield encircle.set_memory_limit
    encircle.set_memory_limit(None)


@pytest.mark.parametrize("steps", [10**9, 2**63])
def test_oversized_runs_are_refused_with_the_size(steps: int) -> None:
    with pytest.raises(ex.ResourceError, match=rf"{steps} steps x 6 pursuers would need \d+ bytes"):
        encircle.simulate(START, PARAMS, steps=steps)
    with pytest.raises(ex.ResourceError, match="more than the limit of 8589934592 bytes"):
        encircle.Scenario("paper-six").run(duration=1e12)


def test_runs_need_a_step_and_a_finite_world() -> None:
    scenario = encircle.Scenario("paper-six")
    with pytest.raises(ex.ConfigError, match="`steps` = 0"):
        encircle.simulate(START, PARAMS, steps=0)
    with pytest.raises(ex.ConfigError, match="`dt` = 2: must be at most duration = 1"):
        scenario.run(duration=1.0, dt=2.0)
    with pytest.raises(ex.ConfigError, match="`dt` = 1e308"):
        scenario.run(duration=1e308, dt=1e308)
    with pytest.raises(ex.ConfigError, match="`duration` = 1e308"):
        scenario.run(duration=1e308)
    with pytest.raises(ex.ConfigError, match="`dt` = 1e308"):
        encircle.simulate(START, PARAMS, steps=1, dt=1e308)
    with pytest.raises(ex.ConfigError, match=r"`states\[0\]` = 1e16: coordinates must be"):
        encircle.guidance_accel([[1e16, 0.0, 0.0]], PARAMS)
    traj = scenario.run(duration=0.015, dt=0.01)
    assert traj.steps == 2 and np.isfinite(traj.states).all()


def test_memory_limit_is_configurable(limit) -> None:
    assert encircle.memory_limit() == 8 << 30
    limit(1 << 20)
    assert encircle.memory_limit() == 1 << 20
    with pytest.raises(ex.ResourceError, match=r"\(1\.0 MiB\)"):
        encircle.simulate(START, PARAMS, steps=10_000)
    with pytest.raises(ex.ConfigError, match="memory limit"):
        limit(0)
    limit(None)
    assert encircle.simulate(START, PARAMS, steps=10_000).steps == 10_000


def test_memory_limit_from_the_environment() -> None:
    code = (
        "import encircle\n"
        "print(encircle.memory_limit())\n"
        "try:\n"
        "    encircle.Scenario('paper-six').run()\n"
        "except encircle.ResourceError as e:\n"
        "    print('refused')\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code],
        env={"ENCIRCLE_MAX_BYTES": "100000", "PATH": ""},
        capture_output=True,
        text=True,
        check=True,
    )
    assert run.stdout.split() == ["100000", "refused"]
    run = subprocess.run(
        [sys.executable, "-c", code.replace("memory_limit()", "memory_limit")],
        env={"ENCIRCLE_MAX_BYTES": "8G"},
        capture_output=True,
        text=True,
        check=False,
    )
    assert "`ENCIRCLE_MAX_BYTES`" in run.stderr and "whole number" in run.stderr


def test_oversized_batches_are_refused(limit) -> None:
    pytest.importorskip("pettingzoo")
    from encircle import encircle_v1

    with pytest.raises(ex.ResourceError, match="2305843009213693952 pursuers"):
        encircle_v1.parallel_env(n_pursuers=2**61)
    with pytest.raises(ex.ResourceError, match="4611686018427387904 environments"):
        encircle._native.EnvBatch(2**62)
    limit(4 << 30)
    with pytest.raises(ex.ResourceError, match="1000000 environments x 6 pursuers"):
        encircle.BatchEnv(10**6)
    with pytest.raises(ex.ConfigError, match="`threads` = 100000: must be at most 1024"):
        encircle._native.EnvBatch(2, threads=100_000)


def test_n_pursuers_is_named_as_given() -> None:
    with pytest.raises(ex.ConfigError, match="`n_pursuers` = 0"):
        encircle.Scenario("random-annulus").with_n_pursuers(0)
    with pytest.raises(ex.ResourceError, match="`n_pursuers` = 8589934592 pursuers"):
        encircle.Scenario("random-annulus").with_n_pursuers(2**33)
    with pytest.raises(ex.ConfigError, match=r"`random_annulus\.n` = 0"):
        encircle.Scenario.from_toml("[random_annulus]\nn = 0\n")


@pytest.mark.parametrize(
    ("table", "error", "fragment"),
    [
        ("bearing = [-1e308, 1e308]", ex.ConfigError, "finite max - min"),
        ("bearing = [1.0, 0.5]", ex.ConfigError, "min <= max"),
        ("range = [200.0, 700.0, 900.0]", ex.ShapeError, "3 numbers"),
        ("range = [200.0]", ex.ShapeError, "1 numbers"),
        ("range = [-10.0, 700.0]", ex.ConfigError, "0 <= min"),
    ],
)
def test_random_annulus_fields(table: str, error: type, fragment: str) -> None:
    with pytest.raises(error, match=fragment):
        encircle.Scenario.from_toml(f"[random_annulus]\n{table}\n")


def test_polar_range_and_name_are_checked() -> None:
    polar = "[[pursuers]]\nrange = -300.0\nangle = 0.0\nbearing = 0.3\n"
    with pytest.raises(ex.ConfigError, match=r"`pursuers\[0\]\.range` = -300"):
        encircle.Scenario.from_toml(polar)
    with pytest.raises(ex.ConfigError, match="never a path"):
        encircle.Scenario.from_toml('name = "../x"\n[random_annulus]\n')


def test_oversized_scenario_files_are_refused(tmp_path) -> None:
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 200_000 + "[random_annulus]\n")
    with pytest.raises(ex.ResourceError, match="scenario file"):
        encircle.Scenario(str(big))


def test_parameters_and_arrays_are_checked_before_the_law() -> None:
    with pytest.raises(ex.ConfigError, match="`width` = 8e-116: must be in"):
        encircle.GuidanceParams(width=8e-116)
    with pytest.raises(ex.ConfigError, match="`speed` = 1e200"):
        encircle.GuidanceParams(speed=1e200)
    with pytest.raises(ex.ShapeError, match="not a rectangular array of numbers"):
        encircle.simulate([[0.0, 0.0], [0.0, 0.0, 0.0]], PARAMS, steps=1)
    with pytest.raises(ex.ShapeError, match="`states`"):
        encircle.guidance_accel("abc", PARAMS)


def test_a_panic_is_a_typed_error() -> None:
    with pytest.raises(ex.InternalError, match=r"please report.*boom") as info:
        encircle._native._panic("boom")
    assert isinstance(info.value, Exception) and isinstance(info.value, encircle.EncircleError)


def _interrupt_soon(delay: float) -> threading.Timer:
    timer = threading.Timer(delay, _thread.interrupt_main)
    timer.start()
    return timer


@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler for the test: a process started in the background by a
    non-interactive shell inherits SIGINT ignored, and `interrupt_main` then does nothing."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


@pytest.mark.parametrize("call", ["simulate", "run"])
@pytest.mark.usefixtures("python_sigint")
def test_long_calls_answer_ctrl_c(call: str) -> None:
    # 200 pursuers for 100000 steps take far longer than the test waits.
    scenario = encircle.Scenario("random-annulus").with_n_pursuers(200)
    states = scenario.initial_states()
    timer = _interrupt_soon(0.3)
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        if call == "simulate":
            encircle.simulate(states, PARAMS, steps=100_000)
        else:
            scenario.run(duration=1000.0)
    timer.join()
    assert time.perf_counter() - start < 5.0
