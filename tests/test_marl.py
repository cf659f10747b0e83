"""The TorchRL env and the BenchMARL tasks of ``encircle.marl`` (the ``marl`` extra)."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pytest

import encircle
from encircle.extras import MissingExtraError

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from encircle.marl.torchrl_env import GROUP, EncircleTorchRLEnv  # noqa: E402

pytestmark = pytest.mark.filterwarnings(
    # TorchRL 0.11's collectors warn about their own weight updaters at import.
    "ignore:Creating .* which inherits from WeightUpdaterBase is deprecated:DeprecationWarning"
)

SHORT = {"max_time": 5.0}  # 20 decisions of 0.25 s


def zero_actions(env: EncircleTorchRLEnv) -> torch.Tensor:
    return torch.zeros(env.batch_size[0], env.n_agents, 1)


def step_zeros(env: EncircleTorchRLEnv, steps: int) -> list:
    """`steps` decisions of zero actions (the paper's law under residual control) from a
    reset; the tensordicts TorchRL's step_and_maybe_reset returns, each with its "next"."""
    td = env.reset()
    out = []
    for _ in range(steps):
        td.set((GROUP, "action"), zero_actions(env))
        data, td = env.step_and_maybe_reset(td)
        out.append(data)
    return out


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"n_pursuers": 12, "neighbours": 2, "control": "direct"},
        {"scenario": "moving-target", "observe_target_velocity": True},
        {"schedule": [{"time": 1.0, "join": 1}, {"time": 2.0, "leave": 1}], **SHORT},
    ],
)
def test_check_env_specs_passes(changes) -> None:
    env = EncircleTorchRLEnv(3, seed=0, **changes)
    check_env_specs(env, seed=1)
    n = encircle.BatchEnv(1, **changes).n_pursuers
    assert env.n_agents == n and env.group_map == {GROUP: [f"pursuer_{i}" for i in range(n)]}
    assert env.observation_spec["state"].shape == (3, 4 * n)


def test_zero_actions_step_the_engine_as_batch_env_does() -> None:
    env = EncircleTorchRLEnv(2, seed=7, n_pursuers=4, residual_scale=5.0)
    batch = encircle.BatchEnv(2, n_pursuers=4, residual_scale=5.0)
    obs, _ = batch.reset(seed=7)
    steps = step_zeros(env, 5)
    assert torch.equal(steps[0][GROUP, "observation"], torch.from_numpy(obs))
    for data in steps:
        obs, rewards, *_ = batch.step(np.zeros((2, 4)))
        assert torch.equal(data["next", GROUP, "observation"], torch.from_numpy(obs))
        assert torch.equal(data["next", GROUP, "reward"][..., 0], torch.from_numpy(rewards))


def test_outputs_are_not_overwritten_by_the_next_step() -> None:
    env = EncircleTorchRLEnv(2, seed=0)
    first, second = step_zeros(env, 2)
    assert not torch.equal(
        first["next", GROUP, "observation"], second["next", GROUP, "observation"]
    )
    assert torch.equal(first["next", GROUP, "observation"], second[GROUP, "observation"])


def test_the_state_is_that_of_the_parallel_env() -> None:
    parallel = encircle.parallel_env(scenario="moving-target")
    parallel.reset(seed=3)
    env = EncircleTorchRLEnv(1, seed=3, scenario="moving-target")
    td = env.reset()
    assert np.array_equal(td["state"][0].numpy(), parallel.state())
    parallel.step({agent: np.zeros(1, np.float32) for agent in parallel.agents})
    (data,) = step_zeros(env, 1)
    assert np.array_equal(data["next", "state"][0].numpy(), parallel.state())


def test_a_seed_gives_the_same_bits_and_another_seed_other_episodes() -> None:
    def rollout(seed: int):
        env = EncircleTorchRLEnv(3, seed=seed, control="direct")
        torch.manual_seed(0)
        return env.rollout(30, break_when_any_done=False)

    a, b, c = rollout(1), rollout(1), rollout(2)
    assert (a == b).all()
    assert not torch.equal(a["next", GROUP, "observation"], c["next", GROUP, "observation"])
    # set_seed applies at the next full reset, as the constructor's seed does.
    env = EncircleTorchRLEnv(3, control="direct")
    env.set_seed(1)
    torch.manual_seed(0)
    assert (env.rollout(30, break_when_any_done=False) == a).all()


def test_an_episode_end_shows_its_last_observation_and_metrics_then_restarts() -> None:
    env = EncircleTorchRLEnv(2, seed=5, **SHORT)
    batch = encircle.BatchEnv(2, autoreset_mode="disabled", **SHORT)
    batch.reset(seed=5)
    steps = step_zeros(env, 21)
    for _ in range(20):
        obs, *_ = batch.step(np.zeros((2, 6)))
    last = steps[19]["next"]
    assert last["done"].all() and last["truncated"].all() and not last["terminated"].any()
    assert last[GROUP, "truncated"].all()
    assert not any(d["next", "done"].any() for d in steps[:19])
    assert torch.equal(last[GROUP, "observation"], torch.from_numpy(obs))
    summary = batch.summaries()
    enclosed = ~np.isnan(summary["time_to_enclose"])
    assert np.array_equal(last["episode", "enclosed"].numpy(), enclosed.astype(np.float32))
    assert np.array_equal(
        last["episode", "collision"].numpy(), summary["collision"].astype(np.float32)
    )
    times = np.where(enclosed, summary["time_to_enclose"], 0.0).astype(np.float32)
    assert np.array_equal(last["episode", "time_to_enclose"].numpy(), times)
    assert not steps[18]["next", "episode", "enclosed"].any()
    # The step after is the first of new episodes, from the reset TorchRL asked for.
    batch.reset()
    assert torch.equal(steps[20][GROUP, "observation"], torch.from_numpy(batch.core.obs))
    assert not steps[20]["next", "done"].any()


def test_a_finished_pursuer_stays_done_until_its_environment_restarts() -> None:
    # Pursuer 0 leaves at 2 s (decision 8), pursuer 6 joins at 1 s (decision 4).
    schedule = [{"time": 1.0, "join": 1}, {"time": 2.0, "leave": [0]}]
    env = EncircleTorchRLEnv(1, seed=0, schedule=schedule, **SHORT)
    steps = step_zeros(env, 21)
    done = torch.stack([d["next", GROUP, "done"][0, :, 0] for d in steps])
    terminated = torch.stack([d["next", GROUP, "terminated"][0, :, 0] for d in steps])
    assert not done[:7, 0].any() and done[7:20, 0].all() and terminated[7:20, 0].all()
    assert not done[:19, 1:].any() and done[19, 1:].all()
    assert not terminated[19, 1:].any() and not done[20].any()
    rewards = torch.stack([d["next", GROUP, "reward"][0, :, 0] for d in steps])
    assert (rewards[8:20, 0] == 0).all() and (rewards[:3, 6] == 0).all()
    assert (rewards[4:19, 6] != 0).all()


def test_the_env_runs_under_a_data_collector() -> None:
    # Collector is TorchRL 0.11's name for SyncDataCollector.
    from torchrl.collectors import Collector
    from torchrl.envs.utils import RandomPolicy

    env = EncircleTorchRLEnv(4, seed=0, **SHORT)
    collector = Collector(
        env, RandomPolicy(env.full_action_spec), frames_per_batch=4 * 30, total_frames=4 * 60
    )
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2 and batches[0].batch_size == (4, 30)
    # Each environment finished its 20-decision episode once per 20 frames.
    ends = torch.cat([b["next", "done"][..., 0] for b in batches], dim=1)
    assert ends.sum() == 4 * 3 and ends[:, 19::20].all()


def test_bad_keywords_name_the_env() -> None:
    with pytest.raises(encircle.UnknownKeywordError, match="EncircleTorchRLEnv"):
        EncircleTorchRLEnv(2, max_tme=5.0)


def test_a_missing_torchrl_names_the_marl_extra(monkeypatch) -> None:
    for name in [m for m in sys.modules if m == "torchrl" or m.startswith("torchrl.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.delitem(sys.modules, "encircle.marl.torchrl_env")
    with pytest.raises(MissingExtraError, match=r'needs torchrl.*"encircle\[marl\]"'):
        importlib.import_module("encircle.marl.torchrl_env")


def tiny_experiment_config(folder):
    """BenchMARL's experiment defaults on a budget of 400 frames (two collections of 200)."""
    from benchmarl.experiment import ExperimentConfig

    config = ExperimentConfig.get_from_yaml()
    for key, value in {
        "max_n_frames": 400,
        "on_policy_collected_frames_per_batch": 200,
        "on_policy_n_envs_per_worker": 4,
        "on_policy_n_minibatch_iters": 1,
        "on_policy_minibatch_size": 100,
        "off_policy_collected_frames_per_batch": 200,
        "off_policy_n_envs_per_worker": 4,
        "off_policy_n_optimizer_steps": 2,
        "off_policy_train_batch_size": 64,
        "evaluation_interval": 200,
        "evaluation_episodes": 2,
        "render": False,
        "loggers": ["csv"],
        "save_folder": str(folder),
    }.items():
        setattr(config, key, value)
    return config


def logged(folder) -> dict[str, list[float]]:
    """The CSV scalars BenchMARL logged under `folder`: name -> values."""
    return {
        path.stem: [float(line.split(",")[1]) for line in path.read_text().split()]
        for path in folder.rglob("scalars/*.csv")
    }


@pytest.mark.parametrize(
    "name", ["RANDOM_ANNULUS_6", "RANDOM_ANNULUS_12", "MOVING_TARGET", "OBSTACLES"]
)
def test_each_benchmarl_task_makes_its_env(name) -> None:
    pytest.importorskip("benchmarl")
    from encircle.marl.benchmarl_task import EncircleTask

    task = getattr(EncircleTask, name).get_from_yaml()
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert env.config == encircle.EnvConfig(**task.config)
    assert task.max_steps(env) == 480
    assert task.group_map(env) == env.group_map
    assert set(task.state_spec(env).keys()) == {"state"}
    assert set(task.observation_spec(env).keys(True, True)) == {(GROUP, "observation")}
    with pytest.raises(encircle.UnknownOptionError, match="continuous actions only"):
        task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")


def test_a_task_keyword_sets_direct_control() -> None:
    """examples/marl/compare.py's direct mode: the task's ``control`` keyword reaches the env,
    whose actions are then the control itself (not a residual over the law)."""
    pytest.importorskip("benchmarl")
    from encircle.marl.benchmarl_task import EncircleTask

    envs = {}
    for mode in ("residual", "direct"):
        task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()
        task.config["control"] = mode
        envs[mode] = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()
        assert envs[mode].config.control == mode
    check_env_specs(envs["direct"])
    # The same zero actions: the law's control under residual, none under direct control.
    residual, direct = (step_zeros(envs[mode], 8)[-1] for mode in ("residual", "direct"))
    key = ("next", GROUP, "observation")
    assert not torch.equal(residual[key], direct[key])


@pytest.mark.filterwarnings("ignore:SyncDataCollector has been deprecated:DeprecationWarning")
@pytest.mark.parametrize("algorithm", ["MappoConfig", "IppoConfig", "MasacConfig"])
def test_a_tiny_benchmarl_run_logs_the_episode_metrics(tmp_path, algorithm) -> None:
    pytest.importorskip("benchmarl")
    from benchmarl import algorithms
    from benchmarl.experiment import Experiment
    from benchmarl.models import MlpConfig

    from encircle.marl.benchmarl_task import EncircleTask

    task = EncircleTask.RANDOM_ANNULUS_6.get_from_yaml()
    task.config["max_time"] = 5.0  # 20 decisions: every collection ends 10 episodes
    experiment = Experiment(
        task=task,
        algorithm_config=getattr(algorithms, algorithm).get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=tiny_experiment_config(tmp_path),
    )
    experiment.run()
    assert experiment.total_frames == 400
    scalars = logged(tmp_path)
    for name in ("collision_rate", "enclosed_fraction"):
        values = scalars[f"collection_encircle_{name}"]
        assert len(values) == 2 and all(0.0 <= v <= 1.0 for v in values), name
    # The closest approach of any pair [m], inf in a batch where no pair came within r_s.
    assert all(v > 0.0 for v in scalars["collection_encircle_min_distance"])
    if algorithm != "MasacConfig":
        check_the_policy_as_an_encircle_controller(experiment)


def check_the_policy_as_an_encircle_controller(experiment) -> None:
    """The trained actor acts through encircle's evaluator as BenchMARL's evaluation runs it."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from encircle.learning.evaluation import run_episodes
    from encircle.marl.benchmarl_task import controller

    ctrl = controller(experiment, "mappo-tiny")
    env = EncircleTorchRLEnv(3, seed=4, max_time=5.0)
    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        expected = experiment.policy(td)[GROUP, "action"]
    obs = td[GROUP, "observation"].reshape(-1, env.observation_spec[GROUP, "observation"].shape[-1])
    assert np.array_equal(ctrl.policy.act(obs.numpy()), expected.reshape(-1, 1).numpy())
    assert ctrl.env_config["max_time"] == 5.0
    records = run_episodes(ctrl, [20000, 20001], threads=1)
    assert [r.seed for r in records] == [20000, 20001]
    assert records == run_episodes(ctrl, [20000, 20001], threads=1)
    with pytest.raises(encircle.ShapeError, match="multiple of its 6 pursuers"):
        ctrl.policy.act(obs.numpy()[:5])


def test_the_benchmarl_command_line_runs_an_encircle_task(tmp_path) -> None:
    import subprocess

    pytest.importorskip("benchmarl")
    budget = tiny_experiment_config(tmp_path)
    overrides = [
        f"experiment.{key}={value}"
        for key, value in vars(budget).items()
        if key.startswith("on_policy") or key == "max_n_frames"
    ]
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "encircle.marl.run",
            "algorithm=mappo",
            "task=encircle/random_annulus_6",
            "+task.max_time=5.0",
            *overrides,
            "experiment.evaluation=false",
            "experiment.render=false",
            "experiment.loggers=[csv]",
            f"experiment.save_folder={tmp_path}",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert len(logged(tmp_path)["collection_encircle_enclosed_fraction"]) == 2


def test_the_throughput_benchmark_times_the_benchmarl_rows(tmp_path, monkeypatch) -> None:
    import json
    import runpy
    from pathlib import Path

    pytest.importorskip("benchmarl")
    pytest.importorskip("stable_baselines3")
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "training_throughput.py"
    out = tmp_path / "figures.json"
    argv = [str(script), "--quick", "--no-mpe", "--benchmarl-iters", "1", "--json", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    runpy.run_path(str(script), run_name="__main__")
    best = json.loads(out.read_text())["best"]
    # One collection each: BenchMARL's 600 frames of 6 pursuers; encircle's rollout of 4
    # environments x 16 steps as frames.
    assert best["BenchMARL MAPPO (BenchMARL defaults)"]["decisions"] == 600 * 6
    assert best["BenchMARL MAPPO (encircle train's PPO settings)"]["decisions"] == 4 * 16 * 6
    for name in (
        "BenchMARL MAPPO (BenchMARL defaults)",
        "BenchMARL MAPPO (encircle train's PPO settings)",
    ):
        parts = best[name]["seconds"]
        assert all(parts[p] > 0 for p in ("env", "inference", "update")), parts
        assert sum(parts.values()) == pytest.approx(best[name]["wall_seconds"])
