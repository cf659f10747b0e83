"""The one configuration schema: EnvConfig's behaviour, its round trips, that every field acts,
and that no default is stated anywhere but in the engine's schema."""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import EnvConfig
from encircle.exceptions import ConfigError, UnknownKeywordError

ROOT = Path(__file__).resolve().parents[1]

# Two pursuers head-on 60 m apart (they pass within the collision radius in under 1 s) and a
# third far away.
ENCOUNTER = encircle.Scenario.from_toml(
    "[[pursuers]]\nx = -30.0\ny = 150.0\nheading = 0.0\n"
    "[[pursuers]]\nx = 30.0\ny = 151.0\nheading = 3.141592653589793\n"
    "[[pursuers]]\nrange = 600.0\nangle = -1.5\nbearing = 0.3\n"
)


def test_defaults_keywords_and_replace():
    c = EnvConfig()
    assert c == EnvConfig() and c.control == "residual" and c.n_pursuers is None
    d = c.replace(control="residual", proximity_weight=2.0)
    assert (d.control, d.proximity_weight, c.proximity_weight) == ("residual", 2.0, 0.0)
    assert d != c
    # None means the default.
    assert d.replace(proximity_weight=None) == c.replace(control="residual")
    with pytest.raises(TypeError):
        EnvConfig("random-annulus")  # keyword-only


def test_round_trips_toml_dict_json_pickle():
    c = EnvConfig(
        scenario="paper-six",
        control=["residual", "direct", "analytic", "residual", "residual", "direct"],
        params=encircle.GuidanceParams(k=12.0),
        dt=0.005,
        decision_dt=0.1,
        on_collision="penalize",
        proximity_weight=1.5,
    )
    assert EnvConfig.from_toml(c.to_toml()) == c
    assert EnvConfig.from_dict(c.to_dict()) == c
    assert EnvConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    assert pickle.loads(pickle.dumps(c)) == c
    # A changed scenario travels whole, so a sidecar never points at a file.
    custom = EnvConfig(scenario=ENCOUNTER)
    assert isinstance(custom.to_dict()["scenario"], dict)
    assert EnvConfig.from_dict(json.loads(json.dumps(custom.to_dict()))) == custom


def test_unknown_keywords_name_the_function_and_list_the_valid_ones():
    for call, owner in [
        (lambda: EnvConfig(colision_radius=3.0), "EnvConfig()"),
        (lambda: EnvConfig().replace(colision_radius=3.0), "EnvConfig.replace()"),
        (lambda: encircle.BatchEnv(2, colision_radius=3.0), "BatchEnv()"),
        (lambda: encircle.encircle_v1.parallel_env(colision_radius=3.0), "parallel_env()"),
    ]:
        with pytest.raises(UnknownKeywordError) as info:
            call()
        message = str(info.value)
        assert owner in message and "`colision_radius`" in message
        assert "collision_radius" in message and "proximity_weight" in message
        assert isinstance(info.value, TypeError) and isinstance(info.value, ConfigError)
    with pytest.raises(ConfigError, match="colision_radius"):
        EnvConfig.from_toml("colision_radius = 3.0")


def test_wrong_types_name_the_field():
    with pytest.raises(ConfigError, match="`residual_scale`"):
        EnvConfig(residual_scale="big")
    with pytest.raises(ConfigError, match="`neighbours`"):
        EnvConfig(neighbours=2.5)
    with pytest.raises(ConfigError, match="`params`"):
        EnvConfig(params=3)


def test_batch_reports_the_configuration_that_runs():
    env = encircle._native.EnvBatch(
        2, params=encircle.GuidanceParams(k=5.0), dt=0.02, decision_dt=0.2
    )
    assert env.scenario.params.k == 5.0 and env.scenario.dt == 0.02 and env.dt == 0.02
    assert env.params.k == 5.0 and env.substeps == 10
    assert env.config.params == encircle.GuidanceParams(k=5.0)
    assert EnvConfig(n_pursuers=9).resolved_scenario.n_pursuers == 9


def rollout(config: EnvConfig, steps: int = 10, action: float = 0.3) -> list[np.ndarray]:
    """Everything a short rollout outputs, to tell two configurations apart."""
    env = encircle._native.EnvBatch(1, config, autoreset_mode="disabled")
    env.reset(seed=3)
    out = [env.obs.copy()]
    for _ in range(steps):
        if not env.alive.any():
            break
        env.step(np.full((1, env.n_pursuers), action))
        out += [env.obs.copy(), env.rewards.copy(), env.terminated.copy(), env.truncated.copy()]
        out += [env.collided.copy(), env.accel.copy()]
    summary = env.summary(0)
    scalars = [v for v in summary.values() if not isinstance(v, list)]
    out.append(np.array([float(v) if v is not None else -1.0 for v in scalars]))
    return out


def differs(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) != len(b) or any(
        x.shape != y.shape or not np.array_equal(x, y) for x, y in zip(a, b, strict=True)
    )


ENCOUNTER_BASE = EnvConfig(
    scenario=ENCOUNTER, control="residual", decision_dt=0.1, on_collision="penalize"
)
ENCLOSE_BASE = EnvConfig(scenario="paper-six", decision_dt=1.0, max_time=60.0)
FILTERED_BASE = ENCOUNTER_BASE.replace(safety_filter="reciprocal")

# field: (base configuration, another valid value, an invalid value)
FIELD_CASES = {
    "n_pursuers": (EnvConfig(), 4, 0),
    "residual_scale": (ENCOUNTER_BASE, 20.0, -1.0),
    "decision_dt": (ENCOUNTER_BASE, 0.2, 0.015),
    "dt": (ENCOUNTER_BASE, 0.02, 0.0),
    "max_time": (ENCOUNTER_BASE.replace(max_time=0.5), 0.8, 0.05),
    "collision_radius": (ENCOUNTER_BASE, 0.5, float("nan")),
    "enclose_tolerance": (ENCLOSE_BASE, 20.0, 0.0),
    "neighbours": (ENCOUNTER_BASE, 2, 17),
    "range_weight": (ENCOUNTER_BASE, 2.0, -1.0),
    "collision_penalty": (ENCOUNTER_BASE, 100.0, float("nan")),
    "effort_weight": (ENCOUNTER_BASE, 1.0, float("inf")),
    "proximity_weight": (ENCOUNTER_BASE, 5.0, -0.5),
    "proximity_radius": (ENCOUNTER_BASE.replace(proximity_weight=5.0), 50.0, 0.0),
    "filter_range": (FILTERED_BASE, 30.0, 0.0),
    "filter_margin": (FILTERED_BASE, 10.0, -1.0),
    "filter_gain": (FILTERED_BASE, 0.5, float("nan")),
    "sensing_range_std": (ENCOUNTER_BASE, 1.0, -1.0),
    "sensing_bearing_std": (ENCOUNTER_BASE, 0.02, float("nan")),
    "sensing_dropout": (ENCOUNTER_BASE, 0.3, 1.5),
    "sensing_delay": (ENCOUNTER_BASE, 5, -1),
    "actuator_tau": (ENCOUNTER_BASE, 0.2, float("inf")),
}


# Fields that take objects or names, each shown to act in test_the_fields_table_covers_every_field.
OPTION_FIELDS = (
    "scenario",
    "params",
    "law",
    "control",
    "on_collision",
    "residual_base",
    "safety_filter",
    "metrics",
    "target_motion",
    "target_feedforward",
    "observe_target_velocity",
    "schedule",
    "obstacles",
)


@pytest.mark.parametrize("field", sorted(FIELD_CASES))
def test_every_numeric_field_acts_and_is_validated(field):
    base, other, invalid = FIELD_CASES[field]
    assert differs(rollout(base), rollout(base.replace(**{field: other}))), field
    with pytest.raises(ConfigError, match=f"`{field}`"):
        base.replace(**{field: invalid})


def test_the_fields_table_covers_every_field():
    numeric = {name for name, default, *_ in EnvConfig.fields() if name not in OPTION_FIELDS}
    assert numeric == set(FIELD_CASES)
    # The option fields act too.
    assert differs(rollout(ENCOUNTER_BASE), rollout(ENCOUNTER_BASE.replace(on_collision="end")))
    assert differs(rollout(ENCOUNTER_BASE), rollout(ENCOUNTER_BASE.replace(control="direct")))
    leave = ENCOUNTER_BASE.replace(schedule=[{"time": 0.5, "leave": [0]}])
    assert differs(rollout(ENCOUNTER_BASE), rollout(leave))
    # The residual on the law's demand: the encounter saturates the law, so the two differ.
    on_demand = ENCOUNTER_BASE.replace(residual_base="demand")
    assert differs(rollout(ENCOUNTER_BASE, action=-0.6), rollout(on_demand, action=-0.6))
    with pytest.raises(encircle.UnknownOptionError, match="residual_base"):
        ENCOUNTER_BASE.replace(residual_base="raw")
    # The safety filter, each kind: the encounter is head-on, so both act, differently.
    worst = ENCOUNTER_BASE.replace(safety_filter="worst-case")
    assert differs(rollout(ENCOUNTER_BASE), rollout(FILTERED_BASE))
    assert differs(rollout(FILTERED_BASE), rollout(worst))
    with pytest.raises(encircle.UnknownOptionError, match="safety_filter"):
        ENCOUNTER_BASE.replace(safety_filter="qp")
    formation = ENCLOSE_BASE.replace(law="circular-formation")
    assert differs(rollout(ENCLOSE_BASE), rollout(formation))
    with pytest.raises(encircle.UnknownOptionError, match="law"):
        ENCLOSE_BASE.replace(law="pid")
    k5 = ENCOUNTER_BASE.replace(params=encircle.GuidanceParams(k=5.0))
    assert differs(rollout(ENCOUNTER_BASE), rollout(k5))
    assert differs(rollout(EnvConfig()), rollout(EnvConfig(scenario="paper-six")))
    # The target's motion, the law's feed-forward on it, and its velocity in the observation.
    moving = ENCLOSE_BASE.replace(target_motion={"kind": "constant-velocity", "speed": 0.2})
    assert differs(rollout(ENCLOSE_BASE), rollout(moving))
    assert differs(rollout(moving), rollout(moving.replace(target_feedforward=True)))
    seen = rollout(moving.replace(observe_target_velocity=True))
    assert seen[0].shape[-1] == rollout(moving)[0].shape[-1] + 2
    # A resting disc between the head-on pair (tests/test_obstacles.py has the rest).
    disc = {"list": [{"radius": 3.0, "x": 0.0, "y": 130.0}]}
    assert differs(rollout(ENCOUNTER_BASE), rollout(ENCOUNTER_BASE.replace(obstacles=disc)))


def test_light_metrics_keep_every_step_output_and_refuse_a_summary():
    """`metrics="light"` skips the per-step bookkeeping of the summary, nothing the step
    outputs: observations, rewards (the effort term included), ends, collisions, separations
    and accelerations are bit-identical to full metrics, and the summary is refused."""
    full = ENCOUNTER_BASE.replace(effort_weight=1.0)
    light = full.replace(metrics="light")
    runs, collided = [], False
    for config in (full, light):
        env = encircle._native.EnvBatch(2, config)
        env.reset(seed=5)
        out = [env.obs.copy()]
        for k in range(40):
            env.step(np.full((2, env.n_pursuers), -0.6 if k % 2 else 0.3))
            out += [env.obs.copy(), env.rewards.copy(), env.terminated.copy()]
            out += [env.collided.copy(), env.min_distance.copy(), env.accel.copy()]
            collided |= bool(env.collided.any())
        runs.append((env, out))
    (_, full_out), (light_env, light_out) = runs
    assert collided and not differs(full_out, light_out)
    with pytest.raises(ConfigError, match="`metrics`"):
        light_env.summary(0)
    with pytest.raises(encircle.UnknownOptionError, match="metrics"):
        EnvConfig(metrics="lite")


def test_the_near_miss_term_acts():
    """The issue's reproduction: 20 pursuers, penalize, w = 0 and w = 1000 gave the same
    rewards before the reward module (now the radius is at most r_s = 50 m)."""
    totals = []
    for w in (0.0, 1000.0):
        env = encircle.BatchEnv(
            4,
            n_pursuers=20,
            control="residual",
            on_collision="penalize",
            proximity_weight=w,
            proximity_radius=50.0,
        )
        env.reset(seed=0)
        total = 0.0
        for _ in range(5):
            total += float(env.step(np.zeros((4, 20)))[1].sum())
        totals.append(total)
    assert totals[1] < totals[0] - 100.0


def test_direct_saturation_is_reported_truthfully():
    env = encircle.BatchEnv(1, n_pursuers=3, control="direct", decision_dt=0.1)
    env.reset(seed=0)
    infos = env.step(np.array([[1.0, -1.0, 0.5]]))[4]
    assert infos["saturated"][0].tolist() == [True, True, False]
    rec = env.summary(0)
    assert rec["saturation_fraction"] == pytest.approx(2 / 3)


def test_summaries_are_typed_and_keep_infinity():
    env = encircle.BatchEnv(3, scenario="paper-six", control="analytic", decision_dt=1.0)
    env.reset(seed=0)
    env.step(None)
    columns = env.summaries()
    assert columns["collision"].dtype == bool and columns["min_distance"].shape == (3,)
    one = env.summary(1)
    assert one["min_distance"] == columns["min_distance"][1]
    # Nobody within the grid's reach of anybody (17 pursuers use the grid): +inf in Python.
    far = encircle.Scenario.from_toml(
        "".join(f"[[pursuers]]\nx = {200.0 * i}\ny = 1000.0\nheading = 0.0\n" for i in range(17))
    )
    env = encircle.BatchEnv(1, scenario=far, control="analytic", decision_dt=0.5)
    env.reset(seed=0)
    env.step(None)
    assert env.summary(0)["min_distance"] == float("inf")
    assert np.isnan(env.summaries()["time_to_enclose"][0])


def _restated_defaults() -> list[str]:
    """Lines outside the engine's schema that state a default of EnvConfig as a default:
    a keyword default in a def or a pyo3 signature, or an argparse default."""
    hits = []
    files = [
        p
        for root in ("python", "examples", "benchmarks", "crates")
        for p in (ROOT / root).rglob("*")
        if p.suffix in (".py", ".pyi", ".rs") and p.name != "config.rs"
    ]
    texts = {p: p.read_text(encoding="utf-8").splitlines() for p in files}
    for name, default, *_ in EnvConfig.fields():
        if name in ("scenario", "params", "control") or default is None:
            continue
        literals = {repr(default)}
        if isinstance(default, float) and default.is_integer():
            literals.add(str(int(default)))
        if isinstance(default, str):
            literals = {f'"{default}"', f"'{default}'"}
        lit = "|".join(re.escape(x) for x in literals)
        patterns = [
            # `name: type = value,` alone on a line (a parameter of a multi-line def).
            re.compile(rf"^\s*{name}\s*:[^=]*=\s*(?:{lit})\s*,?\s*$"),
            # A one-line def or a pyo3 signature.
            re.compile(rf"(?:def |signature).*\b{name}\s*(?::[^=,]*)?=\s*(?:{lit})(?![\d.])"),
            # argparse.
            re.compile(rf"--{name.replace('_', '-')}\".*default=(?:{lit})(?![\d.])"),
        ]
        for path, lines in texts.items():
            for number, line in enumerate(lines, 1):
                if any(p.search(line) for p in patterns):
                    hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    return hits


def test_no_default_is_restated_outside_the_schema():
    assert _restated_defaults() == []


def test_every_command_line_option_parses_its_value():
    """`config.add_arguments` makes one option per scalar keyword; the table-valued ones
    (target motion, obstacles, schedule) are left to scenario files, never an option whose type
    cannot read a string."""
    import argparse

    from encircle import config as config_module

    parser = argparse.ArgumentParser()
    config_module.add_arguments(parser)
    dests = {a.dest: a for a in parser._actions}
    assert not {"target_motion", "obstacles", "schedule"} & set(dests)
    assert all(a.type is not type(None) for a in dests.values())
    args = parser.parse_args(["--sensing-delay", "5", "--actuator-tau", "0.2"])
    assert config_module.from_arguments(args) == {"sensing_delay": 5, "actuator_tau": 0.2}
    # Types, choices and groups are the schema's.
    assert dests["law"].choices == encircle.law_names()
    assert dests["safety_filter"].choices[0] == "none"
    switch = parser.parse_args(["--no-target-feedforward", "--n-pursuers", "4"])
    assert config_module.from_arguments(switch) == {"target_feedforward": False, "n_pursuers": 4}
    fields = {f.name: f for f in EnvConfig.fields()}
    assert {fields[n].group for n in config_module.PERTURBATION_FIELDS} == {"perturbation"}
    assert "actuator_tau" in config_module.PERTURBATION_FIELDS
