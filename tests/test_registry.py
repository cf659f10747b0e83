"""The core's registries as the binding shows them: the fields' groups, types and choices, the
law names, and the laws each running as its documented equivalent."""

from __future__ import annotations

import numpy as np
import pytest

import encircle
from encircle import _native
from encircle._native import EnvConfig, GuidanceParams


def test_every_field_has_a_group_a_type_and_its_choices():
    fields = EnvConfig.fields()
    groups = {f.group for f in fields}
    assert groups == {
        "scenario",
        "law",
        "control",
        "episode",
        "observation",
        "reward",
        "filter",
        "world",
        "perturbation",
    }
    assert all(f.type in ("int", "float", "bool", "str", "object") for f in fields)
    by_name = {f.name: f for f in fields}
    assert [f.name for f in fields if f.group == "perturbation"] == [
        "sensing_range_std",
        "sensing_bearing_std",
        "sensing_dropout",
        "sensing_delay",
        "actuator_tau",
    ]
    assert [f.name for f in fields if f.group == "filter"] == [
        "safety_filter",
        "filter_range",
        "filter_margin",
        "filter_gain",
    ]
    assert by_name["law"].choices == _native.law_names()
    assert by_name["safety_filter"].choices[0] == "none"
    # Every name a field lists is accepted, and the getter reads it back.
    for f in fields:
        for name in f.choices or ():
            if f.type == "str":
                got = getattr(EnvConfig(**{f.name: name}), f.name)
                assert got == (None if name == "none" else name)
    # The named tuple still unpacks as its first four entries did.
    name, default, unit, doc, *_ = fields[1]
    assert (name, default, unit, doc) == ("n_pursuers", None, "", by_name["n_pursuers"].doc)
    assert by_name["n_pursuers"].default is None and by_name["n_pursuers"].type == "int"


def test_the_law_names_are_the_analytic_controllers():
    names = _native.law_names()
    assert names[0] == "sliding-mode"
    assert {"no-avoidance", "remedied", "circular-formation"} <= set(names)
    with pytest.raises(encircle.UnknownOptionError, match="remedied"):
        EnvConfig(law="pid")


def _rollout(config: EnvConfig) -> np.ndarray:
    config = config.replace(control="analytic", max_time=20.0)
    env = _native.EnvBatch(4, config, autoreset_mode="disabled")
    env.reset(seed=[0, 1, 2, 3])
    for _ in range(env.max_steps):
        env.step(None)
    return env.states().copy()


def test_each_law_name_is_its_documented_equivalent():
    base = EnvConfig(n_pursuers=6)
    remedied = _rollout(base.replace(law="remedied"))
    assert np.array_equal(
        remedied, _rollout(base.replace(law="sliding-mode", params=GuidanceParams.remedied()))
    )
    assert not np.array_equal(remedied, _rollout(base))
    off = _rollout(base.replace(law="no-avoidance"))
    assert np.array_equal(off, _rollout(base.replace(params=GuidanceParams(avoidance=False))))
    assert EnvConfig(law="remedied").resolved_scenario.params == GuidanceParams.remedied()
    # The remedies compose with other parameters; another value of a remedy is refused.
    assert EnvConfig(law="remedied", params=GuidanceParams(k=5.0)).resolved_scenario.params.k == 5
    with pytest.raises(encircle.ConfigError, match="rotation_guard"):
        EnvConfig(law="remedied", params=GuidanceParams(rotation_guard=0.2))


def test_the_env_config_class_has_its_docstring():
    assert "Configuration of the encircle RL environment" in (EnvConfig.__doc__ or "")
    assert "Configuration of the encircle RL environment" in (encircle.EnvConfig.__doc__ or "")
