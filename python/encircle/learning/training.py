"""PPO training with parameter sharing over all pursuers, driven by an experiment.

:func:`train` runs one training seed of an :class:`encircle.learning.experiment.Experiment` (what an
experiment file says; ``encircle train FILE`` runs every seed of a file): it builds
``EncircleVecEnv(num_envs, env)`` (every pursuer of every environment one SB3 slot sharing one
policy), wrapped in ``VecMonitor``, the residual ramp and ``VecNormalize`` as the
``[controller]`` table asks, trains stable-baselines3's PPO and writes into its folder:

- ``policy.safetensors`` + ``policy.json``: the final policy in the safe format of
  :mod:`encircle.learning.policy` (with the environment configuration, the observation
  normalisation, the experiment, the budget and the wall-clock time split into environment, rollout
  and update), which :func:`encircle.learning.evaluation.load_controller` reads back without
  executing anything;
- ``best.safetensors`` + ``best.json``: the policy of the periodic evaluation with the highest
  success rate (no collision and enclosed), if there is an evaluation;
- ``evaluations.json``: every periodic evaluation (timesteps and the report of
  :func:`encircle.learning.evaluation.report`);
- ``checkpoints/policy-<timesteps>.safetensors`` (+ ``.json``), safe format too;
- ``tensorboard/``: SB3's scalars plus ``eval/*`` (collision rate and its Wilson interval,
  success rate, enclosed fraction, median time to enclose, median and 5th-percentile minimum
  separation) at each evaluation.

Every file is written atomically; the policy's sidecar is written last.

For a residual the policy starts at exactly zero: the last layer of the action mean is zeroed,
so the untrained deterministic policy leaves the law unchanged, and a small initial exploration
noise (``log_std_init``) keeps early rollouts near the law. Actions are clipped to [-1, 1] by
SB3, so the residual is bounded by ``residual_scale`` [m/s^2].
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

from encircle import atomic
from encircle.config import EnvConfig
from encircle.exceptions import UnknownKeywordError
from encircle.learning.encoders import extractor
from encircle.learning.experiment import ControllerTable, EvaluationTable, Experiment, PPOTable
from encircle.learning.policy import torch_threads

__all__ = ["ThreadedPPO", "build", "experiment_of", "ppo_arguments", "run_experiment", "train"]


def experiment_of(
    caller: str, experiment: Experiment | None, keywords: dict[str, Any]
) -> Experiment:
    """`experiment` (None: the defaults) with flat keywords applied, each routed to its table:
    ``control`` (the mode) and the fields of ``[controller]``, ``[ppo]`` and ``[evaluation]``,
    ``timesteps``,
    ``checkpoints``, ``torch_threads``, ``update_threads``, ``env_threads``, ``config`` (an
    :class:`encircle.EnvConfig` replacing ``[env]``) and the keywords of
    :class:`encircle.EnvConfig`."""
    experiment = experiment or Experiment()
    keywords = dict(keywords)
    config = keywords.pop("config", None)
    if config is not None:
        experiment = dataclasses.replace(experiment, env=config)
    if "control" in keywords:
        keywords["mode"] = keywords.pop("control")
    tables = {
        "controller": ControllerTable.__dataclass_fields__,
        "ppo": PPOTable.__dataclass_fields__,
        "evaluation": EvaluationTable.__dataclass_fields__,
    }
    top = {"timesteps", "checkpoints", "torch_threads", "update_threads", "env_threads"}
    env_fields = {name for name, *_ in EnvConfig.fields()}
    changes: dict[str, Any] = {}
    for key, value in keywords.items():
        table = next((t for t, names in tables.items() if key in names), None)
        if table is not None:
            changes[f"{table}.{key}"] = value
        elif key in top:
            changes[key] = value
        elif key in env_fields and key != "control":
            changes[f"env.{key}"] = value
        else:
            raise UnknownKeywordError(
                f"{caller}() got an unexpected keyword `{key}`; it takes control, "
                + ", ".join(sorted(top | set().union(*tables.values()) | env_fields))
            )
    return experiment.with_changes(changes) if changes else experiment


def build(
    experiment: Experiment | None = None,
    *,
    seed: int = 0,
    out: str | Path | None = None,
    **keywords: Any,
) -> tuple[Any, dict[str, Any]]:
    """The untrained PPO model over a fresh environment, and the metadata of its run.

    `keywords` change `experiment` as :func:`experiment_of` says. ``out`` receives the
    TensorBoard logs when given.
    """
    import torch

    exp = experiment_of("training.build", experiment, keywords)
    model = ThreadedPPO(
        "MlpPolicy",
        stage_env(exp, exp.stages[0], seed),
        update_threads=exp.update_threads,
        **ppo_arguments(exp),
        tensorboard_log=str(Path(out) / "tensorboard") if out is not None else None,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    if exp.controller.mode == "residual":
        with torch.no_grad():
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()
    meta = {
        "env_config": exp.env.to_dict(),
        "experiment": exp.to_dict(),
        "seed": seed,
        "slots": exp.slots,
        "rollout": exp.rollout,
    }
    return model, meta


def stage_env(exp: Experiment, sizes: list[int], seed: int, previous: Any = None) -> Any:
    """The wrapped VecEnv of one stage: `sizes` side by side (env.n_pursuers alone if empty)
    behind the timer, the monitor, the residual ramp and the observation normalisation. With
    the `previous` stage's env, the time spent in the env, the ramp's progress and the
    normalisation's statistics carry over."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from encircle.sb3 import EncircleVecEnv, MixedSizeVecEnv

    c = exp.controller
    if sizes:
        base = MixedSizeVecEnv(c.num_envs, sizes, exp.env, threads=exp.env_threads)
    else:
        base = EncircleVecEnv(c.num_envs, exp.env, threads=exp.env_threads)
    env: Any = EnvTimer(base)
    if previous is not None:
        env.seconds = _wrapper(previous, EnvTimer).seconds
    env = VecMonitor(env)
    if c.residual_ramp:
        env = ResidualRamp(env, c.residual_ramp)
        if previous is not None:
            env.decisions = _wrapper(previous, ResidualRamp).decisions
    if c.obs_normalization:
        env = VecNormalize(env, norm_obs=True, norm_reward=False, gamma=exp.ppo.gamma)
        if previous is not None:
            env.obs_rms = previous.obs_rms
    env.seed(seed)
    return env


def next_stage(model: Any, exp: Experiment, sizes: list[int], seed: int) -> Any:
    """`model` moved onto the env of the curriculum stage `sizes`, and the previous env
    closed. SB3 binds a model to its number of environments, so the model is saved in memory
    and loaded onto the new env as SB3's ``load(path, env)`` does for a different one: the
    policy, the optimiser's state and the step count carry over, the rollout buffer is made
    for the new size."""
    import io

    previous = model.get_env()
    env = stage_env(exp, sizes, seed, previous)
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    moved = type(model).load(buffer, env=env, device=model.device)
    previous.close()
    return moved


def ppo_arguments(experiment: Experiment) -> dict[str, Any]:
    """The keyword arguments of stable-baselines3's ``PPO`` that `experiment` sets (``[ppo]``
    and the policy's initial noise), for :func:`build` and for any other pipeline that must
    train with the same settings (``benchmarks/training_throughput.py``)."""
    import torch

    p = experiment.ppo
    return {
        "n_steps": p.n_steps,
        "batch_size": p.batch_size,
        "n_epochs": p.n_epochs,
        "learning_rate": p.learning_rate,
        "gamma": p.gamma,
        "gae_lambda": p.gae_lambda,
        "clip_range": p.clip_range,
        "ent_coef": p.ent_coef,
        "vf_coef": p.vf_coef,
        "max_grad_norm": p.max_grad_norm,
        "target_kl": p.target_kl,
        "policy_kwargs": {
            "log_std_init": experiment.controller.initial_log_std,
            "net_arch": list(p.net_arch),
            "activation_fn": getattr(torch.nn, p.activation),
            **extractor(p.encoder, experiment.env.neighbours, p.width),
            # A DeepSets encoder has weights: the actor and the critic get one each, as they
            # get separate layers (and the critic's warm-up must not move the actor's).
            "share_features_extractor": p.encoder == "flatten",
        },
    }


def train(
    experiment: Experiment | None = None,
    *,
    seed: int = 0,
    out: str | Path = "runs/residual",
    progress_bar: bool = True,
    tensorboard: bool = True,
    **keywords: Any,
) -> Path:
    """Trains one seed of `experiment` (changed by `keywords` as :func:`experiment_of` says)
    into the folder `out` (created if needed; see the module docs for what it holds) and
    returns the path of the saved ``policy.safetensors``.

    The budget is ``timesteps`` pursuer-decisions (SB3 slots: one step of E environments of n
    pursuers is E n timesteps), rounded up to whole rollouts (``Experiment.budget``).
    """
    from stable_baselines3.common.callbacks import CallbackList

    exp = experiment_of("training.train", experiment, keywords)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with torch_threads(exp.torch_threads):
        model, meta = build(exp, seed=seed, out=out if tensorboard else None)
        callbacks: list[Any] = [_Timing(), _CriticWarmup(exp.controller.critic_warmup)]
        if exp.checkpoints:
            callbacks.append(_Checkpoints(exp, out / "checkpoints", meta))
        evaluator = None
        if exp.evaluation.episodes:
            evaluator = PeriodicEvaluation(exp, out, meta)
            callbacks.append(evaluator)
        if progress_bar:
            callbacks.append(_Progress(exp.budget, f"seed {seed}"))
        for stage, (sizes, steps) in enumerate(zip(exp.stages, exp.stage_budgets, strict=True)):
            if stage:
                model = next_stage(model, exp, sizes, seed + stage)
            model.learn(
                steps,
                callback=CallbackList(callbacks),
                tb_log_name="ppo",
                reset_num_timesteps=stage == 0,
            )
        timing = callbacks[0].seconds()
        path = _save(
            model,
            out / "policy",
            meta,
            timesteps=int(model.num_timesteps),
            wall_clock_seconds=round(timing["total"], 1),
            time_split_seconds={k: round(v, 2) for k, v in timing.items()},
            evaluation=evaluator.history[-1] if evaluator else None,
        )
        model.get_env().close()
    return path


def run_experiment(
    experiment: Experiment,
    out: str | Path,
    *,
    source: str | None = None,
    overwrite: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
) -> list[Path]:
    """Trains every seed of `experiment` into ``out/s<seed>`` (see :func:`train`) and writes
    ``out/experiment.toml`` (the file's text `source`, if given), ``out/experiment.json`` (the
    experiment with every default filled in) and ``out/summary.json`` (per seed: budget,
    wall-clock time, throughput and the final evaluation). Returns the files written at the
    top and the policies.

    `out` must not exist unless `overwrite`, which removes it first. The run writes into `out`
    directly (so that TensorBoard can watch it); each file is written atomically, and a seed's
    folder is complete once its ``policy.json`` exists.
    """
    out = Path(out)
    atomic.check_output_folder(out, overwrite=overwrite)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    written = []
    if source is not None:
        written.append(atomic.write_text(out / "experiment.toml", source))
    text = json.dumps(experiment.to_dict(), indent=2) + "\n"
    written.append(atomic.write_text(out / "experiment.json", text))
    summary = []
    for seed in experiment.seeds:
        path = train(
            experiment,
            seed=seed,
            out=out / f"s{seed}",
            progress_bar=progress_bar,
            tensorboard=tensorboard,
        )
        written.append(path)
        meta = json.loads(path.with_suffix(".json").read_text())
        wall = meta["wall_clock_seconds"]
        summary.append(
            {
                "seed": seed,
                "policy": str(path.relative_to(out)),
                "timesteps": meta["timesteps"],
                "wall_clock_seconds": wall,
                "decisions_per_second": round(meta["timesteps"] / wall) if wall else None,
                "time_split_seconds": meta["time_split_seconds"],
                "evaluation": meta["evaluation"],
            }
        )
        text = json.dumps(summary, indent=2) + "\n"
        written_summary = atomic.write_text(out / "summary.json", text)
    return [*written, written_summary]


def _save(model: Any, path: Path, meta: dict[str, Any], **extra: Any) -> Path:
    from encircle.learning.policy import save_policy

    info = {k: v for k, v in meta.items() if k != "env_config"}
    return save_policy(model, path, env_config=meta["env_config"], extra={**info, **extra})


class ThreadedPPO(PPO):
    """stable-baselines3's PPO whose update (``train()``) runs on `update_threads` torch
    threads (None: torch's setting), and everything else on torch's setting: during an update
    the engine is idle, so its core is free for torch."""

    def __init__(self, *args: Any, update_threads: int | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.update_threads = update_threads

    def train(self) -> None:
        with torch_threads(self.update_threads):
            super().train()


class ResidualRamp(VecEnvWrapper):
    """Scales the actions by a factor rising linearly from 0 to 1 over the first `steps`
    pursuer-decisions, so the residual's authority grows while the critic learns; the engine's
    physics is unchanged, and the deployed policy runs at factor 1."""

    def __init__(self, venv: Any, steps: int) -> None:
        super().__init__(venv)
        self.steps = steps
        self.decisions = 0

    @property
    def factor(self) -> float:
        """The factor applied to the next actions."""
        return min(1.0, self.decisions / self.steps)

    def step_async(self, actions: np.ndarray) -> None:
        factor = self.factor
        self.decisions += self.num_envs
        self.venv.step_async(actions * np.float32(factor))

    def step_wait(self) -> Any:
        return self.venv.step_wait()

    def reset(self) -> Any:
        return self.venv.reset()


class EnvTimer(VecEnvWrapper):
    """Measures the wall-clock time spent in the environment (engine and VecEnv adapter)."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def step_wait(self) -> Any:
        start = time.perf_counter()
        result = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        return result

    def reset(self) -> Any:
        start = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - start
        return obs


def _wrapper(env: Any, kind: type) -> Any:
    """The wrapper of type `kind` in the chain of VecEnv wrappers `env`."""
    while not isinstance(env, kind):
        env = env.venv
    return env


class _Timing(BaseCallback):
    """Splits the wall-clock time of ``learn()`` into environment, the rest of the rollouts
    (policy inference and SB3's bookkeeping) and the PPO updates."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout = self.update = self.total = 0.0
        self.start = self.mark = 0.0

    def _on_training_start(self) -> None:
        # Once per stage of a curriculum: the totals add up over the stages.
        self.start = self.mark = time.perf_counter()

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        self.update += now - self.mark
        self.mark = now

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self.rollout += now - self.mark
        self.mark = now

    def _on_training_end(self) -> None:
        now = time.perf_counter()
        self.update += now - self.mark
        self.total += now - self.start

    def _on_step(self) -> bool:
        return True

    def seconds(self) -> dict[str, float]:
        env = _wrapper(self.model.get_env(), EnvTimer).seconds
        return {
            "total": self.total,
            "env": env,
            "rollout_other": self.rollout - env,
            "update": self.update,
        }


class _CriticWarmup(BaseCallback):
    """Freezes the actor (its layers, the action mean and the log standard deviation) for the
    first `updates` PPO updates, so that only the critic learns at first."""

    def __init__(self, updates: int) -> None:
        super().__init__()
        self.updates = updates
        self.rollouts = 0

    def _on_rollout_end(self) -> None:
        # Called just before the update of the rollout.
        self.rollouts += 1
        frozen = self.rollouts <= self.updates
        for param in actor_parameters(self.model.policy):
            param.requires_grad_(not frozen)

    def _on_step(self) -> bool:
        return True


def actor_parameters(policy: Any) -> list[Any]:
    """The parameters of an SB3 actor-critic that only the actor uses."""
    # A shared features extractor is the critic's too; the actor's own one is the actor's.
    shared = policy.share_features_extractor
    features = [] if shared else list(policy.pi_features_extractor.parameters())
    return [
        *features,
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
        policy.log_std,
    ]


class _Checkpoints(BaseCallback):
    """Saves the policy in the safe format about `experiment.checkpoints` times over a run."""

    def __init__(self, exp: Experiment, folder: Path, meta: dict[str, Any]) -> None:
        super().__init__()
        self.every = max(exp.rollout, exp.budget // exp.checkpoints)
        self.next = self.every
        self.folder, self.meta = folder, meta

    def _on_rollout_end(self) -> None:
        if self.num_timesteps >= self.next:
            self.folder.mkdir(parents=True, exist_ok=True)
            _save(
                self.model,
                self.folder / f"policy-{self.num_timesteps}",
                self.meta,
                timesteps=self.num_timesteps,
            )
            self.next += self.every

    def _on_step(self) -> bool:
        return True


class PeriodicEvaluation(BaseCallback):
    """Evaluates the current policy on the experiment's fixed evaluation episodes every
    ``evaluation.interval`` pursuer-decisions and at the end (of each curriculum stage), logs
    the domain metrics to SB3's logger (TensorBoard ``eval/*``), keeps them in
    :attr:`history` and ``evaluations.json``, and saves the best policy (highest success
    rate) as ``best``."""

    def __init__(self, exp: Experiment, out: Path, meta: dict[str, Any]) -> None:
        super().__init__()
        self.exp, self.out, self.meta = exp, out, meta
        self.history: list[dict[str, Any]] = []
        self.next = exp.evaluation.interval or exp.budget
        self.best = -1.0

    def _on_rollout_end(self) -> None:
        # The last rollout is evaluated after its update, at the end of training.
        if self.num_timesteps >= self.exp.budget:
            return
        if self.exp.evaluation.interval and self.num_timesteps >= self.next:
            self.evaluate()
            while self.next <= self.num_timesteps:
                self.next += self.exp.evaluation.interval

    def _on_training_end(self) -> None:
        self.evaluate()
        self.logger.dump(self.num_timesteps)

    def _on_step(self) -> bool:
        return True

    def evaluate(self) -> dict[str, Any]:
        from encircle.learning import evaluation
        from encircle.learning.policy import policy_of

        policy = policy_of(self.model, env_config=self.meta["env_config"])
        controller = evaluation.Controller("policy", policy, self.meta["env_config"])
        records = evaluation.run_episodes(
            controller,
            self.exp.evaluation.seeds,
            config=self.exp.env,
            batch=self.exp.evaluation.batch,
            threads=self.exp.env_threads,
        )
        report = evaluation.report(records)
        scalars = eval_scalars(report)
        for key, value in scalars.items():
            if value is not None:
                self.logger.record(f"eval/{key}", value)
        entry = {"timesteps": int(self.num_timesteps), **scalars}
        self.history.append(entry)
        atomic.write_text(self.out / "evaluations.json", json.dumps(self.history, indent=1) + "\n")
        if report["success_rate"] > self.best:
            self.best = report["success_rate"]
            _save(
                self.model,
                self.out / "best",
                self.meta,
                timesteps=self.num_timesteps,
                evaluation=entry,
            )
        return entry


def eval_scalars(report: dict[str, Any]) -> dict[str, float | None]:
    """The numbers of an evaluation report that are logged during training (None where an
    evaluation has none, e.g. no time to enclose when no episode enclosed)."""

    def number(value: float | None) -> float | None:
        return None if value is None or not math.isfinite(value) else float(value)

    lo, hi = report["collision_rate_ci95"]
    return {
        "collision_rate": report["collision_rate"],
        "collision_rate_lo": lo,
        "collision_rate_hi": hi,
        "success_rate": report["success_rate"],
        "enclosed_fraction": report["time_to_enclose"]["enclosed_fraction"],
        "time_to_enclose_median": number(report["time_to_enclose"]["median"]),
        "min_separation_median": number(report["min_separation"]["median"]),
        "min_separation_p5": number(report["min_separation"]["p5"]),
    }


class _Progress(BaseCallback):
    """A tqdm bar over the real budget (whole rollouts), in pursuer-decisions."""

    def __init__(self, total: int, desc: str) -> None:
        super().__init__()
        self.total, self.desc = total, desc
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        if self.bar is None:  # one bar over every stage of a curriculum
            self.bar = tqdm(total=self.total, desc=self.desc, unit="dec", unit_scale=True)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        if self.bar.n >= self.total:
            self.bar.close()
