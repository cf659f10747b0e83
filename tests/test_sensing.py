"""Sensing noise, dropout and delay, and actuator lag (issue 15) through the Python fronts:
off by default, typed errors, each keyword acts in the BatchEnv, the ParallelEnv, the SB3
VecEnv, ``Scenario.run`` and the CLI, reaches learned controllers in evaluation, and survives
pickling. The physics itself is tested in Rust (crates/encircle-core/src/perturbations/sensing.rs,
actuator.rs, tests/sensing.rs)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import BatchEnv, cli, encircle_v1
from encircle.config import PERTURBATION_FIELDS
from encircle.learning import evaluation

# One value of each keyword that acts.
ON = {
    "sensing_range_std": 1.0,
    "sensing_bearing_std": 0.02,
    "sensing_dropout": 0.2,
    "sensing_delay": 5,
    "actuator_tau": 0.2,
}
# 12 pursuers from seed 2 come within each other's sensing range, which dropout needs to act.
EPISODE = {"n_pursuers": 12}
SEED = 2
POLICY = Path(__file__).resolve().parents[1] / "docs/results/policies/direct-s0.safetensors"


def batch_run(decisions: int = 120, **kw: object) -> tuple[np.ndarray, np.ndarray]:
    """States at the start and observations after `decisions` zero-action decisions."""
    env = BatchEnv(1, **EPISODE, **kw)
    env.reset(seed=SEED)
    start = env.core.states().copy()
    for _ in range(decisions):
        obs, *_ = env.step(np.zeros((1, env.n_pursuers)))
    return start, obs.copy()


def test_off_by_default_and_bad_values_are_typed_errors():
    config = encircle.EnvConfig()
    assert set(PERTURBATION_FIELDS) == set(ON)
    assert all(getattr(config, name) == 0 for name in PERTURBATION_FIELDS)
    assert encircle.EnvConfig(**dict.fromkeys(PERTURBATION_FIELDS, 0)) == config
    for name, bad in [
        ("sensing_range_std", -1.0),
        ("sensing_bearing_std", float("nan")),
        ("sensing_dropout", 1.5),
        ("sensing_delay", -1),
        ("actuator_tau", float("inf")),
    ]:
        with pytest.raises(encircle.ConfigError, match=name):
            encircle.EnvConfig(**{name: bad})
    on = encircle.EnvConfig(**ON)
    assert encircle.EnvConfig.from_toml(on.to_toml()) == on
    assert {name: getattr(on, name) for name in PERTURBATION_FIELDS} == ON


def test_each_keyword_acts_in_the_batch_env_and_leaves_the_start_alone():
    start, plain = batch_run()
    for name, value in ON.items():
        s, obs = batch_run(**{name: value})
        assert np.array_equal(s, start), name
        assert not np.array_equal(obs, plain), name


def test_parallel_env_and_vec_env_take_the_keywords():
    pytest.importorskip("stable_baselines3")
    from encircle.sb3 import EncircleVecEnv

    def parallel(**kw: object) -> np.ndarray:
        env = encircle_v1.parallel_env(**EPISODE, **kw)
        env.reset(seed=SEED)
        for _ in range(40):
            obs, *_ = env.step({a: np.zeros(1) for a in env.agents})
        return np.stack([obs[a] for a in sorted(obs)])

    def vec(**kw: object) -> np.ndarray:
        env = EncircleVecEnv(1, **EPISODE, **kw)
        env.seed(SEED)
        env.reset()
        for _ in range(40):
            obs, *_ = env.step(np.zeros((env.num_envs, 1)))
        return obs

    assert not np.array_equal(parallel(sensing_range_std=1.0), parallel())
    assert not np.array_equal(vec(actuator_tau=0.5), vec())


def test_pickled_env_keeps_the_perturbed_episode():
    env = BatchEnv(2, **EPISODE, **ON)
    env.reset(seed=SEED)
    for _ in range(8):
        env.step(np.zeros((2, env.n_pursuers)))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(8):
        zeros = np.zeros((2, env.n_pursuers))
        assert np.array_equal(env.step(zeros)[0], copy.step(zeros)[0])
    assert np.array_equal(env.core.states(), copy.core.states())


def test_scenario_run_takes_the_keywords_and_refuses_others():
    scenario = encircle.Scenario("random-annulus").with_n_pursuers(EPISODE["n_pursuers"])
    plain = scenario.run(duration=30.0, seed=SEED)
    for name, value in ON.items():
        traj = scenario.run(duration=30.0, seed=SEED, **{name: value})
        assert np.array_equal(traj.states[0], plain.states[0]), name
        assert not np.array_equal(traj.states[-1], plain.states[-1]), name
    # The seed seeds the sensing stream.
    a = scenario.run(duration=5.0, seed=1, sensing_range_std=1.0)
    b = scenario.run(duration=5.0, seed=2, sensing_range_std=1.0)
    assert not np.array_equal(a.states[-1], b.states[-1])
    with pytest.raises(encircle.ConfigError, match=r"Scenario\.run"):
        scenario.run(duration=5.0, neighbours=2)


def test_cli_run_and_eval_pass_the_options(tmp_path, monkeypatch, capsys):
    args = ["run", "paper-join", "--duration", "10", "--out"]
    assert cli.main([*args, str(tmp_path / "plain")]) == 0
    assert cli.main([*args, str(tmp_path / "lag"), "--actuator-tau", "0.5"]) == 0
    plain = json.loads((tmp_path / "plain/paper-join/metrics.json").read_text())
    lag = json.loads((tmp_path / "lag/paper-join/metrics.json").read_text())
    assert plain["mean_effort_l1"] != lag["mean_effort_l1"]

    seen = {}

    def recording(controller, seeds, *, config, **kw):
        seen["config"] = config
        return []

    monkeypatch.setattr(evaluation, "run_episodes", recording)
    monkeypatch.setattr(evaluation, "report", lambda records, **kw: {})
    monkeypatch.setattr(evaluation, "report_markdown", lambda results: "")
    code = cli.main(["eval", "--episodes", "1", "--sensing-delay", "3", "--sensing-dropout", "0.1"])
    assert code == 0, capsys.readouterr().err
    assert seen["config"].sensing_delay == 3 and seen["config"].sensing_dropout == 0.1


def test_world_fields_reach_a_learned_controller():
    pytest.importorskip("safetensors")
    controller = evaluation.load_controller(str(POLICY))
    kw = {"n_pursuers": 6, "max_time": 20.0}
    episodes = encircle.EnvConfig(**kw, **ON)
    config = evaluation.controller_config(controller, episodes)
    assert {name: getattr(config, name) for name in PERTURBATION_FIELDS} == ON
    plain = evaluation.run_episodes(controller, [0, 1], **kw)
    for name, value in ON.items():
        perturbed = evaluation.run_episodes(controller, [0, 1], **kw, **{name: value})
        assert perturbed != plain, name


# The scenario-file table and key of each keyword.
TABLES = {
    "sensing_range_std": ("sensing", "range_std"),
    "sensing_bearing_std": ("sensing", "bearing_std"),
    "sensing_dropout": ("sensing", "dropout"),
    "sensing_delay": ("sensing", "delay"),
    "actuator_tau": ("actuator", "tau"),
}


def scenario_with(table: str, key: str, value: object) -> encircle.Scenario:
    n = EPISODE["n_pursuers"]
    return encircle.Scenario.from_toml(
        f"name = 'perturbed'\n[random_annulus]\nn = {n}\n[{table}]\n{key} = {value}\n"
    )


def test_scenario_tables_act_as_the_keywords():
    """A `[sensing]` or `[actuator]` table in a scenario file does what the keyword does, in
    the RL env and in `Scenario.run`; a keyword given too replaces the table (the one rule of
    the world's features)."""
    assert set(TABLES) == set(ON)
    annulus = encircle.Scenario("random-annulus").with_n_pursuers(EPISODE["n_pursuers"])
    assert annulus.sensing == {"range_std": 0.0, "bearing_std": 0.0, "dropout": 0.0, "delay": 0}
    assert annulus.actuator_tau == 0.0
    for name, value in ON.items():
        table, key = TABLES[name]
        scenario = scenario_with(table, key, value)
        assert (scenario.sensing[key] if table == "sensing" else scenario.actuator_tau) == value
        assert encircle.Scenario.from_toml(scenario.to_toml()) == scenario
        env = BatchEnv(1, scenario=scenario)
        env.reset(seed=SEED)
        keyword = BatchEnv(1, scenario=annulus, **{name: value})
        keyword.reset(seed=SEED)
        for _ in range(40):
            zeros = np.zeros((1, env.n_pursuers))
            assert np.array_equal(env.step(zeros)[0], keyword.step(zeros)[0]), name
        traj = scenario.run(duration=30.0, seed=SEED)
        np.testing.assert_array_equal(
            traj.states, annulus.run(duration=30.0, seed=SEED, **{name: value}).states
        )
        assert not np.array_equal(traj.states, annulus.run(duration=30.0, seed=SEED).states)
        # The one rule of the world's features: what the keyword sets replaces the table.
        other = {name: 2 * value}
        replaced = BatchEnv(1, scenario=scenario, **other)
        alone = BatchEnv(1, scenario=annulus, **other)
        for e in (replaced, alone):
            e.reset(seed=SEED)
        for _ in range(10):
            zeros = np.zeros((1, env.n_pursuers))
            assert np.array_equal(replaced.step(zeros)[0], alone.step(zeros)[0]), name
        np.testing.assert_array_equal(
            scenario.run(duration=5.0, seed=SEED, **other).states,
            annulus.run(duration=5.0, seed=SEED, **other).states,
        )
    # The other kind of perturbation combines.
    lagged = scenario_with("actuator", "tau", 0.2)
    BatchEnv(1, scenario=lagged, sensing_delay=5).reset(seed=0)
    with pytest.raises(encircle.ConfigError, match="sensing_dropout"):
        scenario_with("sensing", "dropout", 1.5)
    with pytest.raises(encircle.ScenarioError, match="noise"):
        scenario_with("sensing", "noise", 1.0)
