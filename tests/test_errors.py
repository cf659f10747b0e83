"""Bad input gets a clear, typed error naming the parameter, the value and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

import encircle
from encircle import exceptions as ex

GOOD = np.array([[300.0, 0.0, 3.0], [0.0, 400.0, -1.0]])


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"speed": -1.0}, "`speed` = -1"),
        ({"radius": 0.0}, "`radius` = 0"),
        ({"width": float("nan")}, "`width` = NaN"),
        ({"sensing_range": float("inf")}, "`sensing_range` = inf"),
        ({"accel_max": 0.0}, "`accel_max` = 0"),
        ({"boundary_layer": -0.5}, "`boundary_layer` = -0.5"),
        ({"k": -10.0}, "`k` = -10"),
    ],
)
def test_invalid_parameters(kwargs, fragment):
    with pytest.raises(ex.ConfigError, match=fragment) as info:
        encircle.GuidanceParams(**kwargs)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, encircle.EncircleError)
    assert "must be" in str(info.value)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="unexpected keyword argument 'gain'"):
        encircle.GuidanceParams(gain=1.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'kk'"):
        encircle.GuidanceParams().replace(kk=1.0)
    with pytest.raises(TypeError):
        encircle.simulate(GOOD, encircle.GuidanceParams(), steps=1, dtt=0.1)


def test_configuration_is_keyword_only():
    with pytest.raises(TypeError):
        encircle.GuidanceParams(40.0)  # type: ignore[misc]


@pytest.mark.parametrize("shape", [(3,), (2, 2), (0, 3), (2, 4)])
def test_wrong_state_shapes(shape):
    with pytest.raises(ex.ShapeError, match=r"`states` has shape"):
        encircle.guidance_accel(np.zeros(shape), encircle.GuidanceParams())


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_states_and_target(bad):
    states = GOOD.copy()
    states[1, 2] = bad
    with pytest.raises(ex.NonFiniteError, match="index 5"):
        encircle.simulate(states, encircle.GuidanceParams(), steps=3)
    with pytest.raises(ex.NonFiniteError, match="`target`"):
        encircle.nearest_colliding(GOOD, 50.0, target=(0.0, bad))


def test_bad_numbers_in_calls():
    with pytest.raises(ex.ConfigError, match="`dt` = 0"):
        encircle.simulate(GOOD, encircle.GuidanceParams(), dt=0.0, steps=3)
    with pytest.raises(ex.ConfigError, match="`sensing_range` = -5"):
        encircle.nearest_colliding(GOOD, -5.0)
    with pytest.raises(ex.ConfigError, match="`collision_radius`"):
        encircle.simulate(GOOD, encircle.GuidanceParams(), steps=3, collision_radius=0.0)
    with pytest.raises(ex.ConfigError, match="`duration`"):
        encircle.Scenario("paper-six").run(duration=-1.0)


def test_scenario_errors(tmp_path):
    with pytest.raises(ex.UnknownOptionError, match=r"unknown scenario `paper-7`.*paper-six"):
        encircle.Scenario("paper-7")
    with pytest.raises(ex.ScenarioError, match=r"missing\.toml"):
        encircle.Scenario(str(tmp_path / "missing.toml"))
    with pytest.raises(ex.ScenarioError, match="unknown field `kk`"):
        encircle.Scenario.from_toml("[params]\nkk = 1.0\n[random_annulus]\n")
    with pytest.raises(ex.ScenarioError, match="exactly one"):
        encircle.Scenario.from_toml('name = "x"\n')
    with pytest.raises(ex.ConfigError, match=r"`random_annulus\.n`"):
        encircle.Scenario.from_toml("[random_annulus]\nn = 0\n")
    with pytest.raises(ex.ConfigError, match="exactly 6 pursuers"):
        encircle.Scenario("paper-six").with_n_pursuers(7)


def test_lists_are_accepted_as_arrays():
    a = encircle.guidance_accel(GOOD.tolist(), encircle.GuidanceParams())
    b = encircle.guidance_accel(GOOD.astype(np.float32), encircle.GuidanceParams())
    assert a.shape == b.shape == (2,)


def test_index_taking_methods_raise_typed_errors_not_panics():
    """Out-of-range indices are ConfigErrors naming `env`, never a PanicException (a
    BaseException that `except Exception` would miss)."""
    env = encircle._native.EnvBatch(2)
    env.reset(seed=0)
    for call in (
        lambda: env.summary(5),
        lambda: env.active(5),
        lambda: env.target(5),
        lambda: env.reset_env(5),
    ):
        with pytest.raises(ex.ConfigError, match="`env` = 5: must be < num_envs = 2"):
            call()
    for bad in (-1, 2**70, 1.5):
        with pytest.raises(ex.ConfigError, match=r"`env` = .*: must be an int from 0"):
            env.summary(bad)
