"""Pursuers joining and leaving mid-episode (the `schedule` keyword and `[[schedule]]` tables)
through every front: the ParallelEnv (PettingZoo's API test), BatchEnv, the SB3 VecEnv,
evaluation of a learned controller, `Scenario.run` and the renderer."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import encircle
from encircle import encircle_v1
from encircle.exceptions import ConfigError
from encircle.learning import evaluation

ROOT = Path(__file__).resolve().parents[1]

# Four on the circle; at 1 s (the end of decision 4) two join, at 2 s one drawn pursuer
# leaves, at 2.5 s pursuer 2 leaves.
SCHEDULE = [
    {"time": 1.0, "join": 2},
    {"time": 2.0, "leave": 1},
    {"time": 2.5, "leave": [2]},
]
KW = {"scenario": "join-leave", "max_time": 5.0, "schedule": SCHEDULE}


def test_parallel_api_test_on_a_join_leave_env():
    for control in ("residual", "direct"):
        parallel_api_test(encircle_v1.parallel_env(control=control, **KW), num_cycles=30)


def test_agents_appear_and_leave_as_scheduled():
    env = encircle_v1.parallel_env(control="analytic", **KW)
    assert env.possible_agents == [f"pursuer_{i}" for i in range(6)]
    obs, infos = env.reset(seed=0)
    first = [f"pursuer_{i}" for i in range(4)]
    assert env.agents == first and sorted(obs) == first
    assert all(info["left"] is False for info in infos.values())
    for _ in range(3):
        obs, *_ = env.step({})
        assert env.agents == first
    # Decision 4 ends at 1 s: the joiners come in with its outputs.
    obs, rew, term, _, infos = env.step({})
    assert env.agents == [f"pursuer_{i}" for i in range(6)]
    assert rew["pursuer_4"] == 0.0 and not term["pursuer_4"]
    assert np.abs(obs["pursuer_5"]).sum() > 0
    for _ in range(4):
        obs, rew, term, _, infos = env.step({})
    # Decision 8 ends at 2 s: one drawn pursuer left, terminated with infos "left".
    gone = [a for a in term if term[a]]
    assert len(gone) == 1 and infos[gone[0]]["left"] and not infos[gone[0]]["collided"]
    assert gone[0] not in env.agents and len(env.agents) == 5
    for _ in range(2):
        _, _, term, _, infos = env.step({})
    assert term.get("pursuer_2", False) == ("pursuer_2" != gone[0])
    assert "pursuer_2" not in env.agents


def test_a_parallel_env_waits_for_a_pending_join():
    env = encircle_v1.parallel_env(
        control="analytic",
        scenario="join-leave",
        max_time=5.0,
        schedule=[{"time": 0.5, "leave": 4}, {"time": 1.5, "join": 1}],
    )
    env.reset(seed=0)
    env.step({})
    _, _, term, _, _ = env.step({})
    # Everybody left; the step goes on to the join, which comes in with its outputs.
    assert all(term[f"pursuer_{i}"] for i in range(4))
    assert env.agents == ["pursuer_4"] and not term["pursuer_4"]
    assert env.core.entered(0) == 5


def test_batch_env_alive_flags_and_autoreset():
    env = encircle.BatchEnv(2, control="analytic", **KW)
    env.reset(seed=0)
    assert env.core.alive.tolist() == [[True] * 4 + [False] * 2] * 2
    for _ in range(4):
        env.step(None)
    assert env.core.alive.all()
    for _ in range(16):
        env.step(None)
    # 5 s: truncation, same-step autoreset, the joiners out again.
    assert env.core.reset_done.all()
    assert env.core.alive.tolist() == [[True] * 4 + [False] * 2] * 2


def test_sb3_joiner_slots_are_dead_until_they_join():
    pytest.importorskip("stable_baselines3")
    from encircle.sb3 import EncircleVecEnv

    vec = EncircleVecEnv(1, control="residual", **KW)
    obs = vec.reset()
    assert (obs[4:] == 0).all() and (obs[:4] != 0).any(axis=1).all()
    zero = np.zeros((6, 1))
    for _ in range(3):
        obs, rewards, dones, _ = vec.step(zero)
        assert (obs[4:] == 0).all() and (rewards[4:] == 0).all() and not dones.any()
    obs, rewards, dones, _ = vec.step(zero)
    assert (obs[4:] != 0).any(axis=1).all() and not dones.any()
    for _ in range(4):
        obs, rewards, dones, infos = vec.step(zero)
    # The drawn leaver's slot is done, with its episode's info.
    assert dones.sum() == 1
    k = int(np.flatnonzero(dones)[0])
    assert not infos[k]["TimeLimit.truncated"] and "episode" in infos[k]


def test_each_key_acts():
    base = {"scenario": "join-leave", "max_time": 5.0, "control": "analytic"}

    def after(schedule, decisions, seed=0):
        env = encircle.BatchEnv(1, schedule=schedule, **base)
        env.reset(seed=seed)
        for _ in range(decisions):
            env.step(None)
        return env

    # join = k: k more pursuers; given entries are exact, drawn ones depend on the seed.
    env = after([{"time": 0.25, "join": 1, "range": 450.0, "angle": 1.0, "bearing": 0.3}], 1)
    x, y, heading = env.core.states()[0, 4]
    assert (x, y) == pytest.approx((450 * np.cos(1.0), 450 * np.sin(1.0)), abs=1e-9)
    assert heading == pytest.approx(1.0 + np.pi + 0.3 - 2 * np.pi)
    drawn = [after([{"time": 0.25, "join": 1}], 1, seed=s).core.states()[0, 4] for s in (0, 1)]
    assert not np.array_equal(drawn[0], drawn[1])
    assert all(300 <= np.hypot(*d[:2]) <= 500 for d in drawn)
    # leave = k draws, leave = [...] names.
    assert sum(after([{"time": 0.25, "leave": 3}], 1).core.left(0)) == 3
    assert after([{"time": 0.25, "leave": [1, 3]}], 1).core.left(0) == [False, True, False, True]
    # Times round up to the next physics step: 0.2501 s acts at 0.26 s, after decision 1.
    late = after([{"time": 0.2501, "leave": [0]}], 1)
    assert late.core.active(0)[0]
    late.step(None)
    assert not late.core.active(0)[0]
    # [] is no schedule: the join-leave scenario's own is replaced.
    assert encircle.BatchEnv(1, scenario="join-leave", schedule=[]).n_pursuers == 4
    assert encircle.BatchEnv(1, scenario="join-leave").n_pursuers == 6


@pytest.mark.parametrize(
    ("schedule", "name"),
    [
        ([{"time": 5.0, "join": 1}], "schedule[0].time"),
        ([{"time": 1.0}], "schedule[0]"),
        ([{"time": 1.0, "leave": 5}], "schedule[0].leave"),
        ([{"time": 1.0, "leave": [4]}], "schedule[0].leave"),
        ([{"time": 1.0, "leave": 1, "range": 3.0}], "schedule[0].range"),
        ([{"time": 1.0, "join": 1, "speed": 3.0}], "schedule"),
    ],
)
def test_bad_schedules_are_config_errors_naming_the_key(schedule, name):
    with pytest.raises(ConfigError, match=name.replace("[", r"\[").replace("]", r"\]")):
        encircle.EnvConfig(scenario="join-leave", max_time=5.0, schedule=schedule)


def test_config_round_trips_and_snapshots_mid_schedule():
    config = encircle.EnvConfig(**KW)
    assert encircle.EnvConfig.from_toml(config.to_toml()) == config
    assert pickle.loads(pickle.dumps(config)) == config
    assert config.schedule == SCHEDULE
    env = encircle.BatchEnv(2, config=config, control="residual")
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(3):
        env.step(rng.uniform(-1, 1, (2, 6)))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(12):
        a = rng.uniform(-1, 1, (2, 6))
        env.step(a)
        copy.step(a)
        assert env.core.obs.tobytes() == copy.core.obs.tobytes()
    assert env.core.summary(0) == copy.core.summary(0)


def test_reenclose_times_reach_the_evaluation_records_of_a_learned_controller():
    pytest.importorskip("safetensors")
    path = ROOT / "docs" / "results" / "policies" / "residual-s0.safetensors"
    controller = evaluation.load_controller(str(path))
    schedule = [{"time": 5.0, "leave": [0]}, {"time": 10.0, "join": 1}]
    config = evaluation.controller_config(
        controller, encircle.EnvConfig(scenario="join-leave", schedule=schedule)
    )
    assert config.schedule == schedule
    assert "schedule" in evaluation.WORLD_FIELDS
    records = evaluation.run_episodes(
        controller, [0, 1], scenario="join-leave", max_time=40.0, schedule=schedule
    )
    plain = evaluation.run_episodes(
        controller, [0, 1], scenario="join-leave", max_time=40.0, schedule=[]
    )
    assert all(len(r.reenclose_times) == 2 for r in records)
    # The four start enclosed; after the leave the three are enclosed again.
    assert all(r.reenclose_times[0] is not None for r in records)
    assert plain[0].reenclose_times == () and records != plain
    row = json.loads(json.dumps(evaluation.records_to_json(records)[0]))
    assert row["reenclose_times"] == list(records[0].reenclose_times)


def test_scenario_run_and_the_renderer_show_joiners_and_leavers():
    traj = encircle.Scenario("join-leave").run(duration=90.0)
    t = traj.times
    active = traj.active
    assert active.shape == (len(t), 6)
    assert active[t < 40.0 - 1e-9, 4:].sum() == 0 and active[t >= 40.0, 4:].all()
    assert active[t < 80.0 - 1e-9, 0].all() and not active[t >= 80.0, 0].any()
    # Same seed, same joiners as the RL env's environment 0.
    env = encircle.BatchEnv(1, scenario="join-leave", control="analytic", decision_dt=40.0)
    env.reset(seed=0)
    env.step(None)
    k = round(40.0 / traj.dt)
    np.testing.assert_array_equal(env.core.states()[0, 4:], traj.states[k, 4:])
    from encircle.visual.render import Renderer

    r = Renderer(extent=600.0, radius=100.0, trail=0)
    pos = np.array([[0.0, 100.0], [300.0, 0.0]])
    both = r.draw(pos, np.zeros(2), np.zeros(2))
    one = r.draw(pos, np.zeros(2), np.zeros(2), present=np.array([True, False]))
    none = r.draw(pos[:1], np.zeros(1), np.zeros(2))
    assert not np.array_equal(both, one)
    np.testing.assert_array_equal(one, none)
