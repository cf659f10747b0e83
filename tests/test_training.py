"""`encircle train` and experiment files, end to end on tiny budgets (seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("safetensors")

import torch

import encircle
from encircle import cli
from encircle.exceptions import ConfigError, UnknownKeywordError
from encircle.learning import evaluation, experiment, policy, training

ROOT = Path(__file__).resolve().parents[1]

TINY = """
timesteps = 1000
seeds = [0]
checkpoints = 2

[env]
max_time = 10.0
residual_scale = 50.0
residual_base = "demand"

[controller]
mode = "residual"
num_envs = 2
obs_normalization = true

[ppo]
n_steps = 32
batch_size = 128
n_epochs = 1

[evaluation]
episodes = 3
interval = 384
"""

#: Keywords of a tiny run for `training.build` / `training.train`.
SMALL = {"num_envs": 2, "n_steps": 32, "batch_size": 128, "n_epochs": 1, "max_time": 10.0}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """One tiny `encircle train` run (two seeds), shared by the tests that read its files."""
    folder = tmp_path_factory.mktemp("train")
    (folder / "tiny.toml").write_text(TINY)
    out = folder / "run"
    code = cli.main(
        [
            "train",
            str(folder / "tiny.toml"),
            "--out",
            str(out),
            "--seeds",
            "0",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0
    return out


def test_train_writes_policies_logs_checkpoints_and_summary(trained: Path) -> None:
    assert (trained / "experiment.toml").read_text() == TINY
    exp = experiment.Experiment.from_dict(json.loads((trained / "experiment.json").read_text()))
    assert exp.seeds == [0, 1] and exp.env.residual_base == "demand"
    summary = json.loads((trained / "summary.json").read_text())
    assert [row["seed"] for row in summary] == [0, 1]
    for seed in (0, 1):
        run = trained / f"s{seed}"
        meta = json.loads((run / "policy.json").read_text())
        # 1000 rounded up to whole rollouts of 32 x 2 x 6 = 384.
        assert meta["timesteps"] == exp.budget == 1152
        assert meta["seed"] == seed
        split = meta["time_split_seconds"]
        assert split["env"] > 0 and split["update"] > 0
        assert split["env"] + split["rollout_other"] + split["update"] == pytest.approx(
            split["total"], abs=0.05
        )
        checkpoints = sorted((run / "checkpoints").glob("*.safetensors"))
        assert [p.name for p in checkpoints] == [
            "policy-1152.safetensors",
            "policy-768.safetensors",
        ]
        for path in [*checkpoints, run / "best.safetensors", run / "policy.safetensors"]:
            assert policy.load_policy(path).obs_dim == 28
        assert list((run / "tensorboard").rglob("events.out.tfevents.*"))
    # The two seeds train differently.
    a, b = (policy.load_policy(trained / f"s{s}" / "policy.safetensors") for s in (0, 1))
    obs = np.random.default_rng(0).normal(size=(64, 28)).astype(np.float32)
    assert not np.array_equal(a.act(obs), b.act(obs))


def test_sidecar_env_config_round_trips(trained: Path) -> None:
    meta = json.loads((trained / "s0" / "policy.json").read_text())
    exp = experiment.load_experiment(trained / "experiment.toml")
    config = encircle.EnvConfig.from_dict(meta["env_config"])
    assert config == exp.env
    assert config.control == "residual" and config.residual_scale == 50.0
    assert experiment.Experiment.from_dict(meta["experiment"]) == exp.with_changes(
        {"seeds": [0, 1]}
    )
    controller = evaluation.load_controller(str(trained / "s0" / "policy.safetensors"))
    assert evaluation.controller_config(controller, exp.env).residual_base == "demand"


def test_periodic_evaluation_is_logged_and_matches_the_saved_policy(trained: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    history = json.loads((trained / "s0" / "evaluations.json").read_text())
    # Every 384 decisions (after rollouts 1 and 2), then the final policy after the last update.
    assert [h["timesteps"] for h in history] == [384, 768, 1152]
    (events,) = (trained / "s0" / "tensorboard").rglob("events.out.tfevents.*")
    tb = EventAccumulator(str(events))
    tb.Reload()
    tags = set(tb.Tags()["scalars"])
    for key in ("collision_rate", "success_rate", "enclosed_fraction", "min_separation_median"):
        # A number an evaluation does not have (no pair came within a grid cell: +inf) is not
        # logged; every other one is, at its step.
        logged = (
            [(e.step, e.value) for e in tb.Scalars(f"eval/{key}")] if f"eval/{key}" in tags else []
        )
        expected = [(h["timesteps"], pytest.approx(h[key])) for h in history if h[key] is not None]
        assert logged == expected
    assert {"eval/collision_rate", "eval/success_rate"} <= tags
    # The final evaluation is that of the saved policy on the same held-out episodes.
    exp = experiment.load_experiment(trained / "experiment.toml")
    controller = evaluation.load_controller(str(trained / "s0" / "policy.safetensors"))
    records = evaluation.run_episodes(controller, exp.evaluation.seeds, config=exp.env)
    assert training.eval_scalars(evaluation.report(records)) == {
        k: v for k, v in history[-1].items() if k != "timesteps"
    }


def test_existing_output_is_refused_unless_overwrite(trained: Path, tmp_path, capsys) -> None:
    source = tmp_path / "tiny.toml"
    source.write_text(TINY.replace("timesteps = 1000", "timesteps = 300"))
    out = tmp_path / "run"
    out.mkdir()
    (out / "old").write_text("x")
    args = [
        "train",
        str(source),
        "--out",
        str(out),
        "--no-progress",
        "--set",
        "evaluation.episodes=0",
    ]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out) in err
    assert cli.main([*args, "--overwrite", "--no-tensorboard"]) == 0
    assert not (out / "old").exists() and (out / "s0" / "policy.json").exists()
    assert not (out / "s0" / "tensorboard").exists()
    assert not (out / "s0" / "evaluations.json").exists()


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("timestep = 10", "`timestep`"),
        ("[ppo]\nn_step = 8", "`ppo.n_step`"),
        ("[controller]\nmod = 'direct'", "`controller.mod`"),
        ("[evaluation]\nepisode = 3", "`evaluation.episode`"),
        ("[env]\ncolision_radius = 3.0", "colision_radius"),
        ("[env]\ncontrol = 'direct'", "env.control"),
        ("[ppo]\nn_steps = 'many'", "ppo.n_steps"),
        ("[ppo]\nbatch_size = 1000", "ppo.batch_size"),
        ("[controller]\nmode = 'analytic'", "controller.mode"),
        ("seeds = [20000]", "20000"),
        ("[sweep]\nx = 1", "`sweep`"),
        ("timesteps = [", "not valid TOML"),
    ],
)
def test_bad_experiment_is_one_line_exit_2(tmp_path, capsys, text: str, named: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    assert cli.main(["train", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and str(path) in err, err
    assert not (tmp_path / "out").exists()


def test_set_changes_keys_as_toml_values(tmp_path, capsys) -> None:
    path = tmp_path / "e.toml"
    path.write_text(TINY)
    bad = ["train", str(path), "--out", str(tmp_path / "o"), "--set", "ppo.n_epoch=2"]
    assert cli.main(bad) == 2
    assert "`ppo.n_epoch`" in capsys.readouterr().err
    exp = experiment.load_experiment(path).with_changes(
        {
            "env.residual_base": "saturated",
            "env.params": {"avoidance": False},
            "ppo.net_arch": [32],
            "timesteps": 10,
        }
    )
    assert exp.env.params.avoidance is False and exp.ppo.net_arch == [32]
    assert cli._toml_value("saturated") == "saturated"
    assert cli._toml_value("[32, 32]") == [32, 32]
    assert cli._toml_value("{avoidance = false}") == {"avoidance": False}


def test_shipped_experiments_parse() -> None:
    files = sorted((ROOT / "examples" / "experiments").glob("*.toml"))
    modes = {experiment.load_experiment(p).controller.mode for p in files}
    assert modes == {"residual", "direct"}
    for path in files:
        exp = experiment.load_experiment(path)
        assert exp.budget % exp.rollout == 0 and exp.budget >= exp.timesteps
        assert not set(exp.seeds) & set(exp.evaluation.seeds)


def test_keywords_are_routed_to_their_tables() -> None:
    exp = training.experiment_of(
        "t", None, {"control": "direct", "n_epochs": 2, "collision_penalty": 7.0, "timesteps": 5}
    )
    assert exp.controller.mode == "direct" and exp.env.control == "direct"
    assert (exp.ppo.n_epochs, exp.env.collision_penalty, exp.timesteps) == (2, 7.0, 5)
    config = encircle.EnvConfig(residual_scale=30.0, control="direct")
    exp = training.experiment_of("t", None, {"config": config})
    # The mode is the controller's, whatever the configuration says.
    assert exp.env.residual_scale == 30.0 and exp.env.control == "residual"
    with pytest.raises(UnknownKeywordError, match="`learning_rat`"):
        training.experiment_of("t", None, {"learning_rat": 1e-3})
    with pytest.raises(ConfigError, match="residual_ramp"):
        training.experiment_of("t", None, {"control": "direct", "residual_ramp": 10})


def test_observation_normalisation_is_saved_and_applied_at_evaluation(trained: Path) -> None:
    path = trained / "s0" / "policy.safetensors"
    loaded = policy.load_policy(path)
    norm = loaded.meta["obs_normalization"]
    mean, var = np.array(norm["mean"]), np.array(norm["var"])
    # Running statistics of real observations: e/r_d is positive on average (starts outside).
    assert mean[0] > 0.5 and var[0] > 0 and norm["clip"] == 10.0
    obs = np.random.default_rng(1).normal(size=(32, 28)).astype(np.float32) + 2.0
    scaled = np.clip((obs - mean) / np.sqrt(var + norm["epsilon"]), -10, 10).astype(np.float32)
    assert np.array_equal(loaded.act(obs), loaded.network.predict(scaled, deterministic=True)[0])
    # Evaluation acts through the normalisation: without it the same weights act otherwise.
    raw = policy.Policy("raw", loaded.network, {**loaded.meta, "obs_normalization": None})
    seeds = [5, 6]
    with_norm = evaluation.run_episodes(evaluation.load_controller(str(path)), seeds, max_time=10.0)
    without = evaluation.run_episodes(
        evaluation.Controller("policy", raw, loaded.env_config), seeds, max_time=10.0
    )
    assert [r.mean_effort_l1 for r in with_norm] != [r.mean_effort_l1 for r in without]


def test_critic_warmup_freezes_the_actor_only(tmp_path) -> None:
    """Two rollouts with the actor frozen for two updates: the saved actor is the initial one,
    the critic has learned; frozen for one update only, the actor learns too."""
    kw = {"control": "direct", "timesteps": 768, **SMALL}
    # The orthogonal initialisation depends in the last bits on torch's threads; train() uses
    # the experiment's torch_threads (1).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        initial, _ = training.build(**kw)
    finally:
        torch.set_num_threads(threads)
    state = {k: v.clone() for k, v in initial.policy.state_dict().items()}
    actor_keys = [k for k in state if k.startswith(("mlp_extractor.policy_net", "action_net"))]
    actor_keys.append("log_std")
    critic_keys = [k for k in state if k.startswith(("mlp_extractor.value_net", "value_net"))]

    def trained_state(warmup: int) -> dict[str, torch.Tensor]:
        path = training.train(
            out=tmp_path / f"w{warmup}",
            progress_bar=False,
            tensorboard=False,
            critic_warmup=warmup,
            episodes=0,
            **kw,
        )
        return dict(policy.load_policy(path).network.state_dict())

    frozen = trained_state(2)
    assert all(torch.equal(frozen[k], state[k]) for k in actor_keys)
    assert not all(torch.equal(frozen[k], state[k]) for k in critic_keys)
    once = trained_state(1)
    assert not all(torch.equal(once[k], state[k]) for k in actor_keys)


def test_residual_ramp_scales_actions_from_zero_to_one() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper

    class Record(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.seen = []

        def step_async(self, actions):
            self.seen.append(np.array(actions))
            self.venv.step_async(actions)

        def step_wait(self):
            return self.venv.step_wait()

        def reset(self):
            return self.venv.reset()

    import gymnasium as gym

    inner = Record(DummyVecEnv([lambda: gym.make("Pendulum-v1")] * 2))
    ramp = training.ResidualRamp(inner, steps=8)
    ramp.reset()
    for _ in range(6):
        ramp.step(np.ones((2, 1), dtype=np.float32))
    # Two slots: 0, 2, 4, 6, 8, 10 decisions before each step, over a ramp of 8.
    assert [float(a[0, 0]) for a in inner.seen] == [0.0, 0.25, 0.5, 0.75, 1.0, 1.0]
    assert ramp.factor == 1.0
    # The deployed policy has no ramp: the saved env configuration is the physics as is.
    model, meta = training.build(control="residual", residual_ramp=10_000, **SMALL)
    assert isinstance(model.get_env(), training.ResidualRamp)
    assert meta["env_config"] == training.experiment_of("t", None, {**SMALL}).env.to_dict()


def test_residual_observation_carries_the_base_action() -> None:
    """Index 7 of a pursuer's observation is the law's command for the coming step over a_max,
    which a residual corrects (residual RL's 'base action in the observation')."""
    from encircle.sb3 import EncircleVecEnv

    env = EncircleVecEnv(3, control="residual", max_time=20.0)
    env.seed(4)
    obs = env.reset()
    a_max = env.core.params.accel_max
    for _ in range(20):
        law = env.core.law_accel.reshape(-1)
        assert np.array_equal(obs[:, 7], (law / a_max).astype(np.float32))
        obs, *_ = env.step(np.zeros((env.num_envs, 1), dtype=np.float32))
    assert np.abs(obs[:, 7]).max() > 0.1


def test_untrained_residual_is_the_law_whatever_the_options() -> None:
    """Zero-initialised residual: with normalisation, warm-up and a full-authority scale the
    untrained policy's actions are exactly zero."""
    model, _ = training.build(
        control="residual", obs_normalization=True, residual_scale=100.0, **SMALL
    )
    obs = model.get_env().reset()
    assert not model.predict(obs, deterministic=True)[0].any()


def test_training_keeps_light_metrics_and_evaluation_all_of_them(trained: Path) -> None:
    assert experiment.Experiment().env.metrics == "light"
    assert experiment.Experiment.from_dict({}).env.metrics == "light"
    assert experiment.Experiment.from_dict({"env": {"metrics": "full"}}).env.metrics == "full"
    # The tiny run trained with light metrics; its periodic evaluations (which need episode
    # summaries) ran on full ones.
    meta = json.loads((trained / "s0" / "policy.json").read_text())
    assert meta["env_config"]["metrics"] == "light"
    assert json.loads((trained / "s0" / "evaluations.json").read_text())


def test_update_threads_act_in_the_update_only(tmp_path, monkeypatch) -> None:
    """torch runs on update_threads inside each PPO update and on torch_threads in the
    rollouts (and after training); without update_threads the update keeps torch_threads."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    seen: dict[str, set[int]] = {"update": set(), "rollout": set()}
    update = PPO.train

    def recording_train(self) -> None:
        seen["update"].add(torch.get_num_threads())
        update(self)

    class RolloutThreads(BaseCallback):
        def _on_step(self) -> bool:
            seen["rollout"].add(torch.get_num_threads())
            return True

    monkeypatch.setattr(PPO, "train", recording_train)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for update_threads, expected in ((2, {2}), (None, {1})):
            seen["update"].clear()
            seen["rollout"].clear()
            model, _ = training.build(update_threads=update_threads, **SMALL)
            model.learn(384, callback=RolloutThreads())
            assert seen == {"update": expected, "rollout": {1}}
            assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(threads)
    with pytest.raises(ConfigError, match="update_threads = 0 must be >= 1"):
        training.experiment_of("t", None, {"update_threads": 0})


def test_progress_bar_counts_the_decisions_trained(tmp_path, capsys) -> None:
    """`encircle train` says that it rounds the budget up to whole rollouts, and its bar's
    total is the rounded budget, reached at the end: 1000 decisions asked, 3 rollouts of
    2 x 6 x 32 = 384 trained."""
    from tqdm import tqdm

    source = tmp_path / "tiny.toml"
    source.write_text(TINY)
    out = tmp_path / "run"
    args = ["train", str(source), "--out", str(out), "--no-tensorboard", "--seeds", "0"]
    assert cli.main([*args, "--set", "evaluation.episodes=0", "--set", "checkpoints=0"]) == 0
    trained = json.loads((out / "s0" / "policy.json").read_text())["timesteps"]
    assert trained == 1152
    captured = capsys.readouterr()
    assert "x 1152 pursuer-decisions (timesteps 1000 rounded up to 3 whole rollouts of 384)" in (
        captured.out
    )
    final = captured.err.replace("\r", "\n").strip().splitlines()[-1]
    count = tqdm.format_sizeof(trained)
    assert "100%" in final and f" {count}/{count} " in final, final
