"""Experiment files: one TOML file says what ``encircle train`` trains and evaluates.

An experiment file has these parts (every key is optional; unknown keys are errors that name
the key; the defaults are the fields' defaults below, stated nowhere else)::

    timesteps = 2_000_000        # the budget in pursuer-decisions, per training seed
    seeds = [0, 1, 2]            # training seeds, one policy each (0 .. 2**32 - 1)
    checkpoints = 4              # safe-format checkpoints during a run (0: none)
    torch_threads = 1            # torch's intra-op threads
    update_threads = 2           # torch's threads during the PPO update (absent: torch_threads)
    env_threads = 1              # the engine's worker threads (0: all cores)

    [env]                        # an encircle.EnvConfig table (EnvConfig.fields() lists it);
    residual_scale = 100.0       # the control mode comes from [controller] mode; metrics is
                                 # "light" unless set (evaluation always keeps "full")
    residual_base = "saturated"
    params = { avoidance = false }

    [controller]                 # what is learned and the trainer's options (ControllerTable)
    mode = "residual"
    obs_normalization = true

    [ppo]                        # stable-baselines3 PPO settings (PPOTable)
    n_steps = 64
    batch_size = 6144

    [evaluation]                 # periodic evaluation on fixed seeds (EvaluationTable)
    first_seed = 20000
    episodes = 64
    interval = 500_000

The evaluation seeds are held out from training: a training seed ``s`` starts environment
``e`` from the random stream ``(s, e)``, an evaluation episode with seed ``k`` from
``(k, 0)``, so a training seed inside the evaluation range is refused. Episode counts (here,
a sweep's ``[heldout]``, ``encircle eval --episodes``) are counted against the memory limit
before anything runs (:func:`check_episodes`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from encircle._native import EnvBatch, memory_limit
from encircle.config import SEED_MAX, EnvConfig
from encircle.exceptions import ConfigError, ResourceError, UnknownKeywordError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "LOADING_BYTES_PER_PARAMETER",
    "RECORD_BYTES",
    "ROLLOUT_EXTRA_NUMBERS",
    "TRAINING_BYTES_PER_PARAMETER",
    "ControllerTable",
    "EvaluationTable",
    "Experiment",
    "PPOTable",
    "check_episodes",
    "check_memory",
    "load_experiment",
    "network_parameters",
]

MODES = ("residual", "direct")
ACTIVATIONS = ("Tanh", "ReLU")
#: Features per neighbour of a "deepsets" encoder that gives no ``encoder_width``.
DEEPSETS_WIDTH = 64
#: How the policy reads the neighbour slots (:mod:`encircle.learning.encoders`).
ENCODERS = ("flatten", "deepsets")
#: The largest training seed: SB3 seeds numpy's global generator with it, whose seeds are
#: unsigned 32-bit integers.
TRAINING_SEED_MAX = 2**32 - 1
#: The largest budget: TensorBoard's step counter (and numpy's) is a signed 64-bit integer.
BUDGET_MAX = 2**63 - 1


#: Bytes that one episode may hold until its report is written: its record (about 0.5 KB),
#: its JSON row (about 1 KB) and that row's text (about 0.6 KB), measured with tracemalloc and
#: rounded up to leave room for a schedule's re-enclosing times.
RECORD_BYTES = 4096


def gib(size: int) -> str:
    """A byte count in GiB, for messages (counts past float range included)."""
    if size.bit_length() > 1000:
        return f"about 2^{size.bit_length()} bytes"
    return f"{size / 2**30:.1f} GiB"


def check_episodes(key: str, episodes: int) -> None:
    """Raises :class:`encircle.ResourceError` if `episodes` episodes (the value of the setting
    `key`) would hold more memory in their records than the limit
    (:func:`encircle.memory_limit`), before any episode runs."""
    limit = memory_limit()
    need = episodes * RECORD_BYTES
    if need > limit:
        raise ResourceError(
            f"{key} = {episodes} episodes would hold {need} bytes ({gib(need)}) of "
            f"records at {RECORD_BYTES} bytes each, more than the limit of {limit} bytes "
            f"({gib(limit)}), so at most {limit // RECORD_BYTES} episodes; the limit "
            "is set by encircle.set_memory_limit or ENCIRCLE_MAX_BYTES"
        )


#: Bytes per network parameter while a policy trains: the float32 weight, its gradient and
#: Adam's two moments.
TRAINING_BYTES_PER_PARAMETER = 16
#: Bytes per network parameter while a policy loads: the float32 weight and the copy read
#: from the file.
LOADING_BYTES_PER_PARAMETER = 8
#: float32 numbers that SB3's rollout buffer holds per sample besides the observation and the
#: action: reward, return, value, log-probability, advantage and episode start.
ROLLOUT_EXTRA_NUMBERS = 6


def network_parameters(
    obs_dim: int,
    action_dim: int,
    net_arch: list[int] | dict[str, list[int]],
    encoder_width: int | None = None,
    shared: bool = True,
) -> int:
    """Parameters of SB3's ActorCriticPolicy on observations of `obs_dim` numbers: the actor
    and critic MLPs of `net_arch` (one list for both, or ``{"pi": [...], "vf": [...]}``), the
    action and value heads and the log standard deviations, and with a DeepSets encoder of
    `encoder_width` features per neighbour (an upper bound of) its networks, one or (not
    `shared`) one each for actor and critic."""

    def mlp(inputs: int, widths: list[int]) -> tuple[int, int]:
        total = 0
        for width in widths:
            total, inputs = total + (inputs + 1) * width, width
        return total, inputs

    pi, vf = (net_arch["pi"], net_arch["vf"]) if isinstance(net_arch, dict) else (net_arch,) * 2
    width = encoder_width or 0
    features = obs_dim + width
    (actor, actor_out), (critic, critic_out) = mlp(features, pi), mlp(features, vf)
    heads = (actor_out + 1) * action_dim + critic_out + 1 + action_dim
    encoder = width * (width + 6) * (1 if shared else 2)
    return actor + critic + heads + encoder


def check_memory(what: str, need: int) -> None:
    """Raises :class:`encircle.ResourceError` if `what` would need more than `need` bytes of
    the memory limit (:func:`encircle.memory_limit`), before anything is allocated."""
    limit = memory_limit()
    if need > limit:
        raise ResourceError(
            f"{what} would need {need} bytes ({gib(need)}), more than the limit of "
            f"{limit} bytes ({gib(limit)}); the limit is set by "
            "encircle.set_memory_limit or ENCIRCLE_MAX_BYTES"
        )


@dataclass(frozen=True)
class ControllerTable:
    """``[controller]``: what is learned, and how the trainer treats it."""

    #: "residual" (a = sat(base + action * residual_scale), see [env] residual_base) or
    #: "direct" (a = action * a_max).
    mode: str = "residual"
    #: Environments simulated together; each of their n pursuers is one PPO slot.
    num_envs: int = 64
    #: Swarm sizes trained side by side (encircle.sb3.MixedSizeVecEnv: num_envs environments
    #: of each size in every rollout); empty: env.n_pursuers alone. The periodic evaluation
    #: stays at env.n_pursuers.
    sizes: list[int] = field(default_factory=list)
    #: A curriculum over swarm sizes: stages trained one after another, each a list of sizes
    #: as ``sizes`` takes (e.g. [[6], [6, 12], [6, 12, 20]]) and each for an equal share of
    #: the budget; the policy, its observation statistics and the residual ramp carry over
    #: from stage to stage. Empty: one stage (``sizes``). Not together with ``sizes``.
    curriculum: list[list[int]] = field(default_factory=list)
    #: Normalise observations with running mean and variance (SB3 VecNormalize); the
    #: statistics are saved with the policy and applied when it is evaluated.
    obs_normalization: bool = False
    #: PPO updates at the start with the actor frozen, so the critic first learns the values
    #: of the base law (residual RL's critic warm-up); 0: none.
    critic_warmup: int = 0
    #: Pursuer-decisions over which the residual's authority rises linearly from 0 to 1 (the
    #: actions are scaled by that factor before the engine sees them; the physics and the
    #: deployed policy are at factor 1); 0: none. Residual mode only.
    residual_ramp: int = 0
    #: Initial log standard deviation of the action noise; absent: -1.5 for a residual (close
    #: to the law at first) and -0.5 for direct control.
    log_std_init: float | None = None

    def __post_init__(self) -> None:
        _choice("controller.mode", self.mode, MODES)
        _at_least("controller.num_envs", self.num_envs, 1)
        if any(type(n) is not int or n < 1 for n in self.sizes) or len(set(self.sizes)) < len(
            self.sizes
        ):
            raise ConfigError(
                f"controller.sizes = {self.sizes!r} must be distinct swarm sizes >= 1"
            )
        for stage in self.curriculum:
            if (
                not stage
                or any(type(n) is not int or n < 1 for n in stage)
                or len(set(stage)) < len(stage)
            ):
                raise ConfigError(
                    f"controller.curriculum = {self.curriculum!r} must be stages of distinct "
                    "swarm sizes >= 1, e.g. [[6], [6, 12]]"
                )
        if self.curriculum and self.sizes:
            raise ConfigError(
                "give controller.sizes or controller.curriculum, not both (a curriculum's "
                "stages are the sizes trained side by side, one stage after another)"
            )
        _at_least("controller.critic_warmup", self.critic_warmup, 0)
        _at_least("controller.residual_ramp", self.residual_ramp, 0)
        if self.residual_ramp and self.mode != "residual":
            raise ConfigError(
                f'controller.residual_ramp = {self.residual_ramp} needs mode = "residual" '
                f"(got {self.mode!r}): a direct action scaled to 0 would stop the pursuers turning"
            )
        if self.log_std_init is not None:
            _finite("controller.log_std_init", self.log_std_init)

    @property
    def initial_log_std(self) -> float:
        """:attr:`log_std_init`, or the mode's default."""
        if self.log_std_init is not None:
            return self.log_std_init
        return -1.5 if self.mode == "residual" else -0.5


@dataclass(frozen=True)
class PPOTable:
    """``[ppo]``: stable-baselines3 PPO settings (their meaning is SB3's)."""

    #: Decisions per slot per rollout; one rollout is n_steps x num_envs x n pursuers samples.
    n_steps: int = 64
    #: Minibatch size; must divide the rollout.
    batch_size: int = 6144
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    #: Stops an update's epochs early when the approximate KL exceeds this; absent: never.
    target_kl: float | None = None
    #: Hidden layer widths of the actor and of the critic (separate networks).
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "Tanh"
    #: How the policy reads the neighbour slots: "flatten" (one MLP input each) or "deepsets"
    #: (one network per slot, summed: permutation-invariant; needs obs_normalization = false).
    encoder: str = "flatten"
    #: Features per neighbour of the "deepsets" encoder; absent: 64 (DEEPSETS_WIDTH). Refused
    #: with "flatten", which has no such width.
    encoder_width: int | None = None

    def __post_init__(self) -> None:
        for name in ("n_steps", "batch_size", "n_epochs"):
            _at_least(f"ppo.{name}", getattr(self, name), 1)
        for name in ("learning_rate", "clip_range", "max_grad_norm"):
            _positive(f"ppo.{name}", getattr(self, name))
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ConfigError(f"ppo.{name} = {value!r} must be in (0, 1]")
        for name in ("ent_coef", "vf_coef"):
            value = getattr(self, name)
            _finite(f"ppo.{name}", value)
            if value < 0:
                raise ConfigError(f"ppo.{name} = {value!r} must be >= 0")
        if self.target_kl is not None:
            _positive("ppo.target_kl", self.target_kl)
        if not self.net_arch or any(w < 1 for w in self.net_arch):
            raise ConfigError(f"ppo.net_arch = {self.net_arch!r} must be layer widths >= 1")
        _choice("ppo.activation", self.activation, ACTIVATIONS)
        _choice("ppo.encoder", self.encoder, ENCODERS)
        if self.encoder_width is not None:
            if self.encoder != "deepsets":
                raise ConfigError(
                    f"ppo.encoder_width = {self.encoder_width!r} sets the width of the "
                    f'"deepsets" encoder; ppo.encoder = {self.encoder!r} has none'
                )
            _at_least("ppo.encoder_width", self.encoder_width, 1)

    @property
    def width(self) -> int:
        """The DeepSets encoder's features per neighbour."""
        return DEEPSETS_WIDTH if self.encoder_width is None else self.encoder_width


@dataclass(frozen=True)
class EvaluationTable:
    """``[evaluation]``: the fixed episodes that a run is evaluated on while it trains."""

    #: First seed of the evaluation episodes; they use first_seed .. first_seed + episodes - 1.
    first_seed: int = 20000
    #: Episodes per evaluation (0: no evaluation).
    episodes: int = 64
    #: Pursuer-decisions between evaluations; evaluations happen at the end of the first
    #: rollout past each multiple, and at the end of training. 0: only at the end.
    interval: int = 500_000
    #: Episodes simulated at once.
    batch: int = 64

    def __post_init__(self) -> None:
        _at_least("evaluation.first_seed", self.first_seed, 0)
        _at_least("evaluation.episodes", self.episodes, 0)
        _at_least("evaluation.interval", self.interval, 0)
        _at_least("evaluation.batch", self.batch, 1)
        check_episodes("evaluation.episodes", self.episodes)
        _seed_range("evaluation", self.first_seed, self.episodes)

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.episodes)


#: What the training environment keeps of the per-pursuer metrics: training reads only the
#: step outputs (rewards, collisions), and periodic evaluation runs its own full-metrics env.
TRAINING_METRICS = "light"


@dataclass(frozen=True)
class Experiment:
    """A whole experiment file; see the module docs."""

    #: The environment, with ``control`` set from ``controller.mode``; training keeps only the
    #: light metrics (collisions and separation) unless the file says ``metrics = "full"``.
    env: EnvConfig = field(
        default_factory=lambda: EnvConfig(control="residual", metrics=TRAINING_METRICS)
    )
    controller: ControllerTable = field(default_factory=ControllerTable)
    ppo: PPOTable = field(default_factory=PPOTable)
    evaluation: EvaluationTable = field(default_factory=EvaluationTable)
    #: Budget per training seed in pursuer-decisions, rounded up to whole rollouts.
    timesteps: int = 1_000_000
    seeds: list[int] = field(default_factory=lambda: [0])
    #: Safe-format checkpoints written evenly over a run (0: none).
    checkpoints: int = 4
    #: torch's intra-op threads (1: on a small machine torch and the engine do not compete).
    torch_threads: int = 1
    #: torch's intra-op threads during each PPO update, when the engine is idle; absent:
    #: torch_threads. More than one pays only on an otherwise idle machine: with another
    #: process on a core the update runs several times slower (BENCHMARKS.md).
    update_threads: int | None = None
    #: The engine's worker threads (0: all cores).
    env_threads: int = 1

    def __post_init__(self) -> None:
        # The mode is the controller's; the environment follows it.
        object.__setattr__(self, "env", self.env.replace(control=self.controller.mode))
        _at_least("env_threads", self.env_threads, 0)
        _at_least("timesteps", self.timesteps, 1)
        _at_least("checkpoints", self.checkpoints, 0)
        _at_least("torch_threads", self.torch_threads, 1)
        if self.update_threads is not None:
            _at_least("update_threads", self.update_threads, 1)
        if (
            not self.seeds
            or any(not 0 <= s <= TRAINING_SEED_MAX for s in self.seeds)
            or len(set(self.seeds)) < len(self.seeds)
        ):
            raise ConfigError(
                f"seeds = {self.seeds!r} must be distinct whole numbers in 0..{TRAINING_SEED_MAX}"
                " (SB3 seeds numpy with them, whose seeds are 32-bit)"
            )
        held_out = [s for s in self.seeds if s in self.evaluation.seeds]
        if held_out:
            first = self.evaluation.first_seed
            raise ConfigError(
                f"training seed(s) {sorted(held_out)} are among the evaluation seeds "
                f"{first}..{first + self.evaluation.episodes - 1}: evaluation episodes must be "
                "held out from training"
            )
        if self.ppo.encoder == "deepsets" and self.controller.obs_normalization:
            raise ConfigError(
                'ppo.encoder = "deepsets" reads each neighbour slot\'s mask as 0 or 1, which '
                "controller.obs_normalization would rescale: set obs_normalization = false"
            )
        for sizes in self.stages:
            rollout = self.ppo.n_steps * self.slots_of(sizes)
            if rollout % self.ppo.batch_size:
                raise ConfigError(
                    f"ppo.batch_size = {self.ppo.batch_size} must divide the rollout of "
                    f"ppo.n_steps x slots = {self.ppo.n_steps} x {self.slots_of(sizes)} = "
                    f"{rollout}"
                    + (f" (curriculum stage {sizes})" if self.controller.curriculum else "")
                )
        if self.budget > BUDGET_MAX:
            raise ConfigError(
                f"timesteps = {self.timesteps} rounded up to whole rollouts of {self.rollout} "
                f"must be at most {BUDGET_MAX} (TensorBoard counts steps in a signed 64-bit "
                "integer)"
            )
        self._check_training_memory()

    def _check_training_memory(self) -> None:
        """The network, its optimiser, the rollout buffer and a minibatch's activations
        against the memory limit, before anything is built."""
        p = self.ppo
        obs_dim = EnvBatch(1, self.env).obs_dim
        deepsets = p.encoder == "deepsets"
        width = p.width if deepsets else None
        parameters = network_parameters(obs_dim, 1, p.net_arch, width, shared=not deepsets)
        network = parameters * TRAINING_BYTES_PER_PARAMETER
        # The largest stage's rollout buffer (a curriculum holds one stage's at a time).
        samples = max(p.n_steps * self.slots_of(s) for s in self.stages)
        rollout = samples * (obs_dim + 1 + ROLLOUT_EXTRA_NUMBERS) * 4
        # Actor and critic activations and their gradients, float32.
        minibatch = p.batch_size * (obs_dim + (width or 0) + 2 * sum(p.net_arch)) * 4 * 2
        check_memory(
            f"ppo.net_arch = {p.net_arch}, ppo.n_steps = {p.n_steps} and ppo.batch_size = "
            f"{p.batch_size}: the network ({parameters} parameters, {network} bytes to train), "
            f"the rollout buffer of ppo.n_steps x slots = {samples} samples ({rollout} "
            f"bytes) and a minibatch ({minibatch} bytes)",
            network + rollout + minibatch,
        )

    @property
    def stages(self) -> list[list[int]]:
        """The sizes trained side by side in each stage (``[[]]``, env.n_pursuers alone,
        without sizes or curriculum)."""
        return [list(s) for s in self.controller.curriculum] or [list(self.controller.sizes)]

    def slots_of(self, sizes: list[int]) -> int:
        """PPO slots of a stage: environments times pursuers (summed over `sizes`)."""
        return self.controller.num_envs * (sum(sizes) or self.env.resolved_scenario.n_pursuers)

    @property
    def slots(self) -> int:
        """PPO slots of the first stage (of ``controller.sizes`` without a curriculum)."""
        return self.slots_of(self.stages[0])

    @property
    def rollout(self) -> int:
        """Samples per rollout of the first stage (pursuer-decisions)."""
        return self.ppo.n_steps * self.slots

    @property
    def stage_budgets(self) -> list[int]:
        """Pursuer-decisions of each stage: an equal share of ``timesteps``, rounded up to
        whole rollouts of that stage."""
        # Whole numbers throughout: a float quotient overflows past 1e308.
        share = -(-self.timesteps // len(self.stages))
        rollouts = [self.ppo.n_steps * self.slots_of(s) for s in self.stages]
        return [-(-share // r) * r for r in rollouts]

    @property
    def budget(self) -> int:
        """``timesteps`` rounded up to whole rollouts of each stage: what a run trains."""
        return sum(self.stage_budgets)

    def to_dict(self) -> dict[str, Any]:
        """The plain form that :meth:`from_dict` reads back (for sidecars and sweeps)."""
        env = self.env.to_dict()
        del env["control"]
        return {
            "timesteps": self.timesteps,
            "seeds": list(self.seeds),
            "checkpoints": self.checkpoints,
            "torch_threads": self.torch_threads,
            "update_threads": self.update_threads,
            "env_threads": self.env_threads,
            "env": env,
            "controller": dataclasses.asdict(self.controller),
            "ppo": dataclasses.asdict(self.ppo),
            "evaluation": dataclasses.asdict(self.evaluation),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Experiment:
        """Parses the tables of an experiment file (see the module docs); unknown keys and
        wrong types are :class:`encircle.ConfigError` naming the key."""
        if not isinstance(data, dict):
            raise ConfigError(f"an experiment must be a table, got {type(data).__name__}")
        tables = {"controller": ControllerTable, "ppo": PPOTable, "evaluation": EvaluationTable}
        top = {f.name for f in dataclasses.fields(cls)}
        _refuse_unknown(data, top, "")
        values: dict[str, Any] = {}
        for name, table_cls in tables.items():
            if name in data:
                values[name] = _table(table_cls, data[name], name)
        controller = values.get("controller", ControllerTable())
        env = data.get("env", {})
        if not isinstance(env, dict):
            raise ConfigError(f"[env] must be a table, got {type(env).__name__}")
        if "control" in env:
            raise ConfigError(
                'env.control is set by controller.mode ("residual" or "direct"); '
                "remove it from [env]"
            )
        try:
            values["env"] = EnvConfig.from_dict(
                {"metrics": TRAINING_METRICS, **env, "control": controller.mode}
            )
        except UnknownKeywordError as err:
            raise UnknownKeywordError(f"[env]: {err}") from None
        scalars = {k: v for k, v in data.items() if k not in tables and k != "env"}
        values.update(_check_fields(cls, scalars, ""))
        return cls(**values)

    def with_changes(self, changes: dict[str, Any]) -> Experiment:
        """A copy with dotted keys changed, e.g. ``{"env.residual_scale": 50.0,
        "ppo.n_epochs": 3, "timesteps": 10_000}``; validated as a file would be."""
        data = self.to_dict()
        for key, value in changes.items():
            *tables, name = key.split(".")
            target = data
            for table in tables:
                if table not in ("env", "controller", "ppo", "evaluation") or len(tables) > 1:
                    raise UnknownKeywordError(
                        f"unknown experiment key `{key}`; expected NAME or TABLE.NAME with "
                        "TABLE one of env, controller, ppo, evaluation"
                    )
                target = target[table]
            target[name] = value
        # An unchanged evaluation table must not hide a new mode's default noise, etc.: every
        # table is parsed again from its plain form.
        return Experiment.from_dict(data)


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The tables of the TOML file `path` (an experiment or a sweep file: `what`), or a
    ConfigError naming the file and why it cannot be read (unreadable, not UTF-8, not TOML,
    an integer past Python's 4300 digits, nested too deeply for the parser)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read the {what} file `{path}`: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"the {what} file `{path}` is not UTF-8 text (byte {err.start}): TOML is UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"`{path}` is not valid TOML: {err}") from None
    except ValueError:
        # Python's limit on the digits of an integer read from text.
        raise ConfigError(
            f"`{path}` holds an integer of more than {sys.get_int_max_str_digits()} digits, "
            "more than Python reads"
        ) from None
    except RecursionError:
        raise ConfigError(
            f"`{path}` nests arrays or tables too deeply for the TOML parser"
        ) from None


def load_experiment(path: str | Path) -> Experiment:
    """Reads an experiment file (see the module docs)."""
    path = Path(path)
    data = read_toml(path, "experiment")
    try:
        return Experiment.from_dict(data)
    except ConfigError as err:
        raise type(err)(f"{path}: {err}") from None


def _refuse_unknown(data: dict[str, Any], allowed: set[str], where: str) -> None:
    for key in data:
        if key not in allowed:
            raise UnknownKeywordError(
                f"unknown experiment key `{where}{key}`; "
                f"{('[' + where.rstrip('.') + ']') if where else 'the top level'} takes: "
                + ", ".join(sorted(allowed))
            )


def _table(cls: type, data: Any, name: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"[{name}] must be a table, got {type(data).__name__}")
    return cls(**_check_fields(cls, data, name + "."))


def _check_fields(cls: type, data: dict[str, Any], where: str) -> dict[str, Any]:
    """`data` checked against the fields of the dataclass `cls`: names and types."""
    hints = typing.get_type_hints(cls)
    _refuse_unknown(data, {f.name for f in dataclasses.fields(cls)}, where)
    return {key: _typed(value, hints[key], where + key) for key, value in data.items()}


def _typed(value: Any, hint: Any, key: str) -> Any:
    """`value` if it has the type `hint` (int for float accepted), else a ConfigError."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        if value is None:  # absent from a file; None in a plain dict
            return None
        (hint,) = [a for a in args if a is not type(None)]
    if typing.get_origin(hint) is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{key} = {value!r} must be a list of {item.__name__}")
        return [_typed(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
    ok = (
        isinstance(value, bool)
        if hint is bool
        else isinstance(value, int | float) and not isinstance(value, bool)
        if hint is float
        else isinstance(value, hint) and not isinstance(value, bool)
    )
    if not ok:
        raise ConfigError(f"{key} = {value!r} must be a {hint.__name__}")
    if hint is not float:
        return value
    try:
        return float(value)
    except OverflowError:
        raise ConfigError(
            f"{key} is an integer of {len(str(value))} digits, beyond the range of a float"
        ) from None


def _seed_range(table: str, first: int, episodes: int) -> None:
    """Refuses episode seeds ``first .. first + episodes - 1`` past the engine's largest."""
    if first + episodes - 1 > SEED_MAX:
        raise ConfigError(
            f"{table}.first_seed + {table}.episodes - 1 = {first + episodes - 1} must be at most "
            f"{SEED_MAX} (the engine's seeds are 64-bit)"
        )


def _at_least(key: str, value: int, minimum: int) -> None:
    if value < minimum:
        raise ConfigError(f"{key} = {value!r} must be >= {minimum}")


def _positive(key: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{key} = {value!r} must be finite and > 0")


def _finite(key: str, value: float) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{key} = {value!r} must be finite")


def _choice(key: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"{key} = {value!r} must be one of: {', '.join(allowed)}")
