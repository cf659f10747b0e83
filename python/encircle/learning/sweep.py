"""Sweeps: variants of an experiment x training seeds, trained as Ray Tune trials, evaluated on
held-out episodes and aggregated over the seeds.

``encircle sweep SWEEP.toml`` reads a sweep file (every key but ``experiment`` and ``variant``
is optional; unknown keys and wrong types are :class:`encircle.ConfigError` naming the key)::

    experiment = "experiments/residual.toml"  # the base experiment, relative to this file;
                                              # or an [experiment] table holding one
    seeds = [0, 1, 2, 3, 4]                   # training seeds of every variant
    baselines = ["sliding-mode", "no-avoidance", "remedied"]   # analytic rows; [] for none
    cpus_per_trial = 1.0                      # Ray resources of one trial
    max_concurrent = 0                        # trials at once (0: as many as the CPUs allow)
    bootstrap_reps = 2000                     # bootstrap replications of the intervals

    [heldout]                                 # the held-out test episodes (HeldOut)
    first_seed = 10000
    episodes = 1000
    radii = [5.0, 1.0]                        # collision radii [m] at which rates are given
    n_pursuers = [3, 6, 12, 20, 40]           # the generalisation matrix (learning.matrix):
    safety_filters = ["none", "priority"]     # every policy and baseline at each size, filter

    [[variant]]                               # one per variant: a name and dotted changes
    name = "sat-100"                          # of the base, as `encircle train --set` takes
    set = { "env.residual_scale" = 100.0, timesteps = 2_000_000 }
    note = "full authority"

Each (variant, seed) is one Ray Tune trial (:func:`run_trial`): it trains that seed with
:func:`encircle.learning.training.train` into ``OUT/<variant>/s<seed>/`` (the layout of ``encircle
train``: ``policy.safetensors``, ``best.safetensors``, ``evaluations.json``, TensorBoard) and
evaluates the final and the best policy on the held-out episodes, written to
``OUT/<variant>/s<seed>/heldout.json`` (every episode's record) and reported to Tune. The
analytic baselines run on the same episodes in the driver (``OUT/baselines/<name>.json``), each
a law of the engine's registry (:func:`encircle.law_names`): by default the paper's law, the law
without the repulsion and the law with the remedies of ``GuidanceParams.remedied()``. Finally
:func:`write_report` writes ``OUT/results.md``, ``OUT/results.json`` and ``OUT/profile.png``
(the statistics of :mod:`encircle.learning.aggregate`), and with ``[heldout] n_pursuers`` the
generalisation matrix of :mod:`encircle.learning.matrix` (``OUT/matrix.png`` beside it).

The held-out episodes are those of the base experiment's ``[env]`` (scenario, pursuers, episode
length, enclose tolerance); a learned policy keeps the rest of its own configuration (its
``env.params`` included). Collisions are only recorded in evaluation, never acted on, so an
episode's trajectory does not depend on the collision radius: the episodes run once at the
largest radius, and the rate at a radius r is the fraction of episodes whose minimum separation
is below r (the engine records every pair closer than the largest radius exactly).

Held-out seeds must be disjoint from the training seeds and from every variant's
``[evaluation]`` seeds (those select the ``best`` policy). Paths are absolute, so that the
workers of a cluster (``--address``) write to the same place: on a cluster OUT must be on a
file system that every node mounts, with encircle installed on every node.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from encircle import atomic
from encircle._native import law_names
from encircle.analysis import wilson_interval
from encircle.exceptions import ConfigError, EncircleError, UnknownKeywordError, UnknownOptionError
from encircle.learning import matrix
from encircle.learning.experiment import (
    Experiment,
    _check_fields,
    _refuse_unknown,
    _seed_range,
    check_episodes,
    load_experiment,
    read_toml,
)
from encircle.tables import markdown_table

__all__ = ["HeldOut", "Sweep", "Variant", "load_sweep", "run_sweep", "run_trial", "write_report"]

#: The baselines of a sweep file that names none (any of :func:`encircle.law_names` may be one).
BASELINES = ("sliding-mode", "no-avoidance", "remedied")
#: Folder names inside OUT that a variant may not take.
RESERVED = ("baselines", "tune")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: The longest variant name: a folder name, well under the file systems' 255 bytes.
NAME_MAX = 100


@dataclass(frozen=True)
class HeldOut:
    """``[heldout]``: the test episodes that no run trains or selects on."""

    #: First seed; the episodes use first_seed .. first_seed + episodes - 1.
    first_seed: int = 10000
    #: Episodes per evaluated policy.
    episodes: int = 1000
    #: Collision radii [m] at which collision rates are reported.
    radii: list[float] = field(default_factory=lambda: [5.0, 1.0])
    #: Episodes simulated at once.
    batch: int = 250
    #: Test sizes of the generalisation matrix (encircle.learning.matrix); [] for none.
    n_pursuers: list[int] = field(default_factory=list)
    #: Safety filters of the matrix (values of EnvConfig.safety_filter, "none" for off); []
    #: for the base experiment's own.
    safety_filters: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.first_seed < 0:
            raise ConfigError(f"heldout.first_seed = {self.first_seed!r} must be >= 0")
        if self.episodes < 1:
            raise ConfigError(f"heldout.episodes = {self.episodes!r} must be >= 1")
        if self.batch < 1:
            raise ConfigError(f"heldout.batch = {self.batch!r} must be >= 1")
        check_episodes("heldout.episodes", self.episodes)
        _seed_range("heldout", self.first_seed, self.episodes)
        if not self.radii or any(not (math.isfinite(r) and r > 0) for r in self.radii):
            raise ConfigError(f"heldout.radii = {self.radii!r} must be radii [m], finite and > 0")
        if len(set(self.radii)) < len(self.radii):
            raise ConfigError(f"heldout.radii = {self.radii!r} must be distinct")
        self._check_matrix()

    def _check_matrix(self) -> None:
        sizes, filters = self.n_pursuers, self.safety_filters
        if any(type(n) is not int or n < 1 for n in sizes) or len(set(sizes)) < len(sizes):
            raise ConfigError(f"heldout.n_pursuers = {sizes!r} must be distinct sizes >= 1")
        choices = _filter_choices()
        if any(f not in choices for f in filters) or len(set(filters)) < len(filters):
            raise ConfigError(
                f"heldout.safety_filters = {filters!r} must be distinct names among "
                + ", ".join(choices)
            )
        if filters and not sizes:
            raise ConfigError("heldout.safety_filters needs heldout.n_pursuers (the test sizes)")

    @property
    def cells(self) -> list[tuple[int, str | None]]:
        """The (size, filter) cells of the generalisation matrix (none without sizes)."""
        return matrix.cells(self.n_pursuers, self.safety_filters)

    @property
    def seeds(self) -> range:
        return range(self.first_seed, self.first_seed + self.episodes)


def _filter_choices() -> list[str]:
    from encircle.config import EnvConfig

    (doc,) = [f for f in EnvConfig.fields() if f.name == "safety_filter"]
    return list(doc.choices)


@dataclass(frozen=True)
class Variant:
    """``[[variant]]``: a name (a folder name) and the dotted changes of the base experiment
    (the sweep's, or the variant's own ``experiment`` file, relative to the sweep file)."""

    name: str
    set: dict[str, Any] = field(default_factory=dict)
    note: str = ""
    experiment: Experiment | None = None


@dataclass(frozen=True)
class Sweep:
    """A whole sweep file; see the module docs. ``experiments`` holds each variant's resolved
    experiment (the base with the variant's changes and the sweep's seeds)."""

    experiment: Experiment
    variants: list[Variant]
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    heldout: HeldOut = field(default_factory=HeldOut)
    baselines: list[str] = field(default_factory=lambda: list(BASELINES))
    cpus_per_trial: float = 1.0
    max_concurrent: int = 0
    bootstrap_reps: int = 2000
    experiments: dict[str, Experiment] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not self.variants:
            raise ConfigError("a sweep needs at least one [[variant]] (name and set)")
        names = [v.name for v in self.variants]
        for name in names:
            if not NAME.fullmatch(name) or name in RESERVED or len(name) > NAME_MAX:
                raise ConfigError(
                    f"variant.name = {name!r} must be a folder name (letters, digits, '.', '_', "
                    f"'-'; not starting with '.' or '-'; at most {NAME_MAX} characters) other "
                    f"than {', '.join(RESERVED)}"
                )
        if len(set(names)) < len(names):
            raise ConfigError(f"variant names {names!r} must be distinct")
        if (
            not self.seeds
            or any(s < 0 for s in self.seeds)
            or len(set(self.seeds)) < len(self.seeds)
        ):
            raise ConfigError(f"seeds = {self.seeds!r} must be distinct whole numbers >= 0")
        for name in self.baselines:
            if name not in law_names():
                raise UnknownOptionError(
                    f"baselines entry {name!r} is not a baseline; expected one of: "
                    + ", ".join(law_names())
                )
        if len(set(self.baselines)) < len(self.baselines):
            raise ConfigError(f"baselines = {self.baselines!r} must be distinct")
        if not (math.isfinite(self.cpus_per_trial) and self.cpus_per_trial > 0):
            raise ConfigError(f"cpus_per_trial = {self.cpus_per_trial!r} must be > 0")
        if self.max_concurrent < 0:
            raise ConfigError(f"max_concurrent = {self.max_concurrent!r} must be >= 0")
        if self.bootstrap_reps < 1:
            raise ConfigError(f"bootstrap_reps = {self.bootstrap_reps!r} must be >= 1")
        for n, f in self.heldout.cells:
            try:
                matrix.cell_config(self.experiment.env, n, f)
            except ConfigError as err:
                raise type(err)(f"[heldout] cell n = {n}, filter {f}: {err}") from None
        test = self.heldout.seeds
        clash = sorted(s for s in self.seeds if s in test)
        if clash:
            raise ConfigError(
                f"training seed(s) {clash} are among the held-out seeds {_range(self.heldout)}: "
                "held-out episodes must not be trained on"
            )
        experiments = {}
        for v in self.variants:
            if "seeds" in v.set:
                raise ConfigError(
                    f"variant {v.name!r}: `seeds` is the sweep's (top-level seeds), not a change"
                )
            try:
                base = v.experiment or self.experiment
                exp = base.with_changes({**v.set, "seeds": list(self.seeds)})
            except ConfigError as err:
                raise type(err)(f"variant {v.name!r}: {err}") from None
            if _overlap(test, exp.evaluation.seeds):
                raise ConfigError(
                    f"variant {v.name!r}: its [evaluation] seeds {exp.evaluation.first_seed}.."
                    f"{exp.evaluation.first_seed + exp.evaluation.episodes - 1} select the best "
                    f"policy and overlap the held-out seeds {_range(self.heldout)}"
                )
            experiments[v.name] = exp
        object.__setattr__(self, "experiments", experiments)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, base_dir: Path | None = None) -> Sweep:
        """Parses a sweep file's tables (see the module docs); ``experiment`` paths are
        relative to `base_dir` (default the working directory)."""
        if not isinstance(data, dict):
            raise ConfigError(f"a sweep must be a table, got {type(data).__name__}")
        top = {f.name for f in dataclasses.fields(cls)} - {"experiments", "variants"}
        _refuse_unknown_sweep(data, top | {"variant"}, "")
        if "experiment" not in data:
            raise ConfigError(
                "a sweep needs `experiment`: the path of an experiment file or an "
                "[experiment] table"
            )
        spec = data["experiment"]
        if isinstance(spec, str):
            base = load_experiment(_relative(spec, base_dir))
        elif isinstance(spec, dict):
            base = Experiment.from_dict(spec)
        else:
            raise ConfigError(
                f"experiment = {spec!r} must be a path (string) or an [experiment] table"
            )
        variants = data.get("variant", [])
        if not isinstance(variants, list) or not all(isinstance(v, dict) for v in variants):
            raise ConfigError("variant must be a list of [[variant]] tables (name, set, note)")
        parsed = []
        for i, v in enumerate(variants):
            parsed.append(_variant(v, i, base_dir))
        values: dict[str, Any] = {}
        if "heldout" in data:
            if not isinstance(data["heldout"], dict):
                raise ConfigError(
                    f"[heldout] must be a table, got {type(data['heldout']).__name__}"
                )
            values["heldout"] = HeldOut(**_fields(HeldOut, data["heldout"], "heldout."))
        scalars = {k: data[k] for k in top - {"experiment", "heldout"} if k in data}
        values.update(_fields(cls, scalars, ""))
        return cls(experiment=base, variants=parsed, **values)

    def plan(self, out: Path) -> dict[str, Any]:
        """The plain form that every trial receives (and ``OUT/sweep.json`` holds)."""
        return {
            "out": str(out),
            "seeds": list(self.seeds),
            "heldout": dataclasses.asdict(self.heldout),
            "baselines": list(self.baselines),
            "bootstrap_reps": self.bootstrap_reps,
            "base": self.experiment.to_dict(),
            "variants": [
                {
                    "name": v.name,
                    "set": v.set,
                    "note": v.note,
                    "experiment": self.experiments[v.name].to_dict(),
                }
                for v in self.variants
            ],
        }


def load_sweep(path: str | Path) -> Sweep:
    """Reads a sweep file (see the module docs)."""
    path = Path(path)
    data = read_toml(path, "sweep")
    try:
        return Sweep.from_dict(data, base_dir=path.resolve().parent)
    except ConfigError as err:
        raise type(err)(f"{path}: {err}") from None


def _refuse_unknown_sweep(data: dict[str, Any], allowed: set[str], where: str) -> None:
    try:
        _refuse_unknown(data, allowed, where)
    except UnknownKeywordError as err:
        raise UnknownKeywordError(str(err).replace("experiment key", "sweep key")) from None


def _fields(cls: type, data: dict[str, Any], where: str) -> dict[str, Any]:
    try:
        return _check_fields(cls, data, where)
    except UnknownKeywordError as err:
        raise UnknownKeywordError(str(err).replace("experiment key", "sweep key")) from None


def _variant(data: dict[str, Any], i: int, base_dir: Path | None) -> Variant:
    where = f"variant[{i}]"
    _refuse_unknown_sweep(data, {"name", "set", "note", "experiment"}, where + ".")
    name, changes, note = data.get("name"), data.get("set", {}), data.get("note", "")
    experiment = None
    if "experiment" in data:
        if not isinstance(data["experiment"], str):
            raise ConfigError(
                f"{where}.experiment = {data['experiment']!r} must be the path of an experiment "
                "file (relative to the sweep file)"
            )
        experiment = load_experiment(_relative(data["experiment"], base_dir))
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name = {name!r} must be a string (a folder name)")
    if not isinstance(changes, dict):
        raise ConfigError(
            f"{where}.set = {changes!r} must be a table of dotted keys, e.g. "
            '{ "env.residual_scale" = 50.0 }'
        )
    if not isinstance(note, str):
        raise ConfigError(f"{where}.note = {note!r} must be a string")
    return Variant(name=name, set=changes, note=note, experiment=experiment)


def _relative(spec: str, base_dir: Path | None) -> Path:
    path = Path(spec)
    return path if path.is_absolute() or base_dir is None else base_dir / path


def _overlap(a: range, b: range) -> bool:
    """Whether the seed ranges (step 1) `a` and `b` share a seed."""
    return max(a.start, b.start) < min(a.stop, b.stop)


def _range(heldout: HeldOut) -> str:
    return f"{heldout.first_seed}..{heldout.first_seed + heldout.episodes - 1}"


# --- evaluation on the held-out episodes ----------------------------------------------------


def heldout_config(base: Experiment, radius: float, params: Any = None) -> Any:
    """The held-out episodes: the base experiment's [env] at collision radius `radius` [m],
    with `params` (a policy's or a baseline's :class:`encircle.GuidanceParams`) if given."""
    episodes = base.env.replace(collision_radius=radius)
    return episodes if params is None else episodes.replace(params=params)


def evaluate(controller: Any, episodes: Any, heldout: HeldOut) -> dict[str, Any]:
    """Runs `controller` on the held-out episodes (configuration `episodes`, at the largest
    radius) and returns its report (:func:`encircle.learning.evaluation.report`), the collision
    rate at every radius with its Wilson interval, and every episode's record."""
    from encircle.learning import evaluation

    start = time.perf_counter()
    records = evaluation.run_episodes(
        controller, heldout.seeds, config=episodes, batch=heldout.batch
    )
    result = evaluation.report(records, collision_radius=episodes.collision_radius)
    largest = episodes.collision_radius
    if sum(r.min_distance < largest for r in records) != result["collisions"]:
        raise EncircleError(  # the derivation of the other radii's rates relies on this
            "the collisions at the largest radius disagree with the minimum separations"
        )
    n = len(records)
    rates = {}
    for radius in heldout.radii:
        hits = sum(r.min_distance < radius for r in records)
        rates[_radius_key(radius)] = {
            "radius": radius,
            "collisions": hits,
            "rate": hits / n,
            "ci95": list(wilson_interval(hits, n)),
        }
    return {
        "report": result,
        "rates": rates,
        "eval_seconds": round(time.perf_counter() - start, 1),
        "episodes": evaluation.records_to_json(records),
    }


def _radius_key(radius: float) -> str:
    return f"{radius:g}m"


def run_trial(plan: dict[str, Any], variant: str, seed: int) -> dict[str, Any]:
    """One trial: trains `seed` of `variant` into ``OUT/<variant>/s<seed>`` (removed first: a
    retried trial starts over), evaluates its final and best policies on the held-out
    episodes, writes ``heldout.json`` there and returns the scalars reported to Tune."""
    from encircle.learning import evaluation, training

    (spec,) = [v for v in plan["variants"] if v["name"] == variant]
    exp = Experiment.from_dict(spec["experiment"]).with_changes({"seeds": [seed]})
    base = Experiment.from_dict(plan["base"])
    heldout = HeldOut(**plan["heldout"])
    folder = Path(plan["out"]) / variant / f"s{seed}"
    atomic.refuse_symlink(folder)
    if plan.get("resume") and (folder / "heldout.json").exists():
        return trial_scalars(json.loads((folder / "heldout.json").read_text()))
    policy = _finished_training(folder, exp, seed) if plan.get("resume") else None
    if policy is None:
        if folder.exists():
            shutil.rmtree(folder)
        start = time.perf_counter()
        policy = training.train(exp, seed=seed, out=folder, progress_bar=False)
        train_seconds = time.perf_counter() - start
        meta = json.loads(policy.with_suffix(".json").read_text())
    else:
        meta = json.loads(policy.with_suffix(".json").read_text())
        train_seconds = meta["wall_clock_seconds"]
    entry: dict[str, Any] = {
        "variant": variant,
        "seed": seed,
        "set": spec["set"],
        "timesteps": meta["timesteps"],
        "train_seconds": round(train_seconds, 1),
    }
    episodes = heldout_config(base, max(heldout.radii), exp.env.params)
    for which in ("final", "best"):
        path = folder / ("policy.safetensors" if which == "final" else "best.safetensors")
        if path.exists():
            controller = evaluation.load_controller(str(path))
            entry[which] = evaluate(controller, episodes, heldout)
            sidecar = json.loads(path.with_suffix(".json").read_text())
            entry[which]["timesteps"] = sidecar["timesteps"]
            # The matrix shows final policies: `best` is selected at the training size.
            for n, f in heldout.cells if which == "final" else []:
                result = evaluate(controller, matrix.cell_config(episodes, n, f), heldout)
                cell = entry.setdefault("matrix", {}).setdefault(matrix.cell_key(n, f), {})
                cell[which] = matrix.cell_result(n, f, result)
    atomic.write_text(folder / "heldout.json", json.dumps(entry, indent=1) + "\n")
    return trial_scalars(entry)


def _finished_training(folder: Path, exp: Experiment, seed: int) -> Path | None:
    """The final policy in `folder` if a finished training of seed `seed` of `exp` left it
    there (its sidecar records the same experiment, whatever seed list it was run with)."""
    policy = folder / "policy.safetensors"
    sidecar = policy.with_suffix(".json")
    if not (policy.exists() and sidecar.exists()):
        return None
    meta = json.loads(sidecar.read_text())
    recorded = Experiment.from_dict(meta["experiment"]).with_changes({"seeds": [seed]})
    if meta.get("seed") != seed or recorded.to_dict() != exp.to_dict():
        return None
    return policy


def trial_scalars(entry: dict[str, Any]) -> dict[str, float]:
    """The numbers of a trial that are reported to Tune (None-free)."""
    scalars: dict[str, float] = {"timesteps": entry["timesteps"]}
    for which in ("final", "best"):
        if which not in entry:
            continue
        result = entry[which]
        for key, rate in result["rates"].items():
            scalars[f"{which}_collision_rate_{key}"] = rate["rate"]
        rep = result["report"]
        scalars[f"{which}_success_rate"] = rep["success_rate"]
        scalars[f"{which}_enclosed_fraction"] = rep["time_to_enclose"]["enclosed_fraction"]
    return scalars


def _trainable(config: dict[str, Any], plan: dict[str, Any]) -> None:
    from ray import tune

    tune.report(run_trial(plan, config["variant"], config["seed"]))


def run_baselines(plan: dict[str, Any]) -> list[Path]:
    """Evaluates the analytic baselines on the held-out episodes into ``OUT/baselines``."""
    from encircle.learning import evaluation

    base = Experiment.from_dict(plan["base"])
    heldout = HeldOut(**plan["heldout"])
    folder = Path(plan["out"]) / "baselines"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in plan["baselines"]:
        if plan.get("resume") and (folder / f"{name}.json").exists():
            continue
        episodes = heldout_config(base, max(heldout.radii))
        controller = evaluation.Controller(name)
        entry: dict[str, Any] = {"name": name, "final": evaluate(controller, episodes, heldout)}
        for n, f in heldout.cells:
            result = evaluate(controller, matrix.cell_config(episodes, n, f), heldout)
            entry.setdefault("matrix", {})[matrix.cell_key(n, f)] = matrix.cell_result(n, f, result)
        written.append(
            atomic.write_text(folder / f"{name}.json", json.dumps(entry, indent=1) + "\n")
        )
    return written


# --- the sweep -------------------------------------------------------------------------------


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    overwrite: bool = False,
    resume: bool = False,
    source: str | None = None,
    verbose: int = 1,
) -> list[Path]:
    """Runs every (variant, seed) trial of `sweep` on Ray Tune, the baselines, and writes the
    report (see the module docs). Without `address` Ray starts on this machine (`num_cpus`
    CPUs, default all); with one it joins that cluster. A Ray instance that is already running
    in this process is used as it is. Returns the files written at the top of `out`.

    Raises :class:`encircle.EncircleError` naming the failed trials, after writing the report
    of the others, if any trial failed."""
    import ray
    from ray import tune

    out = Path(out).resolve()
    if not (resume and out.is_dir()):
        atomic.check_output_folder(out, overwrite=overwrite)
        if out.exists():
            shutil.rmtree(out)
    atomic.refuse_symlink(out)
    out.mkdir(parents=True, exist_ok=True)
    plan = {**sweep.plan(out), "resume": resume}
    written = [atomic.write_text(out / "sweep.json", json.dumps(plan, indent=1) + "\n")]
    if source is not None:
        written.append(atomic.write_text(out / "sweep.toml", source))
    for v in plan["variants"]:
        (out / v["name"]).mkdir(exist_ok=True)
        text = json.dumps(v["experiment"], indent=2) + "\n"
        atomic.write_text(out / v["name"] / "experiment.json", text)
    started = False
    if not ray.is_initialized():
        options: dict[str, Any] = {"address": address, "log_to_driver": verbose > 1}
        if address is None:
            options.update(num_cpus=num_cpus, include_dashboard=False)
        ray.init(**options)
        started = True
    try:
        run_baselines(plan)
        trainable = tune.with_resources(
            tune.with_parameters(_trainable, plan=plan), {"cpu": sweep.cpus_per_trial}
        )
        tuner = tune.Tuner(
            trainable,
            param_space={
                "variant": tune.grid_search([v.name for v in sweep.variants]),
                "seed": tune.grid_search(list(sweep.seeds)),
            },
            tune_config=tune.TuneConfig(max_concurrent_trials=sweep.max_concurrent or None),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=verbose),
        )
        results = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    written += write_report(out)
    failed = [
        f"{r.config['variant']}/s{r.config['seed']}: "
        + (str(r.error).strip().splitlines() or [type(r.error).__name__])[-1]
        for r in results
        if r.error is not None
    ]
    if failed:
        raise EncircleError(
            f"{len(failed)} trial(s) failed ({'; '.join(failed)}); their logs are under "
            f"{out / 'tune'}; the report covers the others"
        )
    return written


# --- the report ------------------------------------------------------------------------------


def load_results(out: Path) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, Any]]]:
    """The plan, the baselines and the trials saved under `out` by :func:`run_sweep`."""
    plan_path = out / "sweep.json"
    if not plan_path.exists():
        raise ConfigError(f"`{out}` holds no sweep.json: it is not the output of a sweep")
    plan = _read_json(plan_path)
    _check_plan(plan, plan_path)
    baselines = {}
    for name in plan["baselines"]:
        path = out / "baselines" / f"{name}.json"
        if path.exists():
            baselines[name] = _read_json(path)
    trials = []
    for v in plan["variants"]:
        for seed in plan["seeds"]:
            path = out / v["name"] / f"s{seed}" / "heldout.json"
            if path.exists():
                trials.append(_read_json(path))
    return plan, baselines, trials


def _read_json(path: Path) -> dict[str, Any]:
    """The JSON object in `path`, or a ConfigError saying why the file is not one."""
    try:
        data = json.loads(path.read_bytes())
    except (ValueError, RecursionError) as err:  # JSON, UTF-8 or nesting
        raise ConfigError(f"`{path}` is not a JSON file written by a sweep: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"`{path}` holds a {type(data).__name__}, not a sweep's JSON object")
    return data


def _check_plan(plan: dict[str, Any], path: Path) -> None:
    """Refuses a ``sweep.json`` that :meth:`Sweep.plan` cannot have written: the report reads
    its held-out table, base experiment, seeds, baselines and variants (whose names are
    folders under OUT)."""
    missing = {"seeds", "heldout", "baselines", "bootstrap_reps", "base", "variants"} - set(plan)
    try:
        if missing:
            raise ConfigError(f"it lacks {', '.join(sorted(missing))}")
        _fields(Sweep, {k: plan[k] for k in ("seeds", "baselines", "bootstrap_reps")}, "")
        if not isinstance(plan["heldout"], dict):
            raise ConfigError("heldout must be a table")
        HeldOut(**_fields(HeldOut, plan["heldout"], "heldout."))
        Experiment.from_dict(plan["base"])
        variants = plan["variants"]
        if not isinstance(variants, list) or not all(
            isinstance(v, dict)
            and isinstance(v.get("name"), str)
            and NAME.fullmatch(v["name"])
            and isinstance(v.get("set"), dict)
            and isinstance(v.get("note"), str)
            for v in variants
        ):
            raise ConfigError("variants must be a list of tables with a name, set and note")
        if any(s < 0 for s in plan["seeds"]) or not set(plan["baselines"]) <= set(law_names()):
            raise ConfigError("seeds must be >= 0 and baselines the engine's laws")
    except ConfigError as err:
        raise ConfigError(f"`{path}` is not a plan written by a sweep: {err}") from None


def _min_distances(result: dict[str, Any]) -> np.ndarray:
    return np.array(
        [math.inf if e["min_distance"] is None else e["min_distance"] for e in result["episodes"]]
    )


def summarize(
    plan: dict[str, Any], baselines: dict[str, Any], trials: list[dict[str, Any]]
) -> dict[str, Any]:
    """The numbers of the results page: per variant and policy (final, best), the mean and IQM
    over seeds of the collision rate at each radius with bootstrap intervals and the
    probability of improvement over each baseline at the largest radius."""
    from encircle.learning import aggregate

    reps = plan["bootstrap_reps"]
    largest = _radius_key(max(plan["heldout"]["radii"]))
    variants: dict[str, Any] = {}
    for v in plan["variants"]:
        mine = [t for t in trials if t["variant"] == v["name"]]
        entry: dict[str, Any] = {
            "set": v["set"],
            "note": v["note"],
            "seeds": [t["seed"] for t in mine],
        }
        for which in ("final", "best"):
            runs = [t[which] for t in mine if which in t]
            if not runs:
                continue
            stats = {}
            for key in runs[0]["rates"]:
                scores = {"x": [r["rates"][key]["rate"] for r in runs]}
                stats[key] = aggregate.seed_statistics(scores, reps=reps)["x"]
            mine_rates = [r["rates"][largest]["rate"] for r in runs]
            improvement = {
                name: aggregate.improvement_probability(
                    mine_rates, [b["final"]["rates"][largest]["rate"]], reps=reps
                )
                for name, b in baselines.items()
            }
            entry[which] = {
                "collision_rate": stats,
                "improvement_over": improvement,
                "enclosed_fraction_mean": float(
                    np.mean([r["report"]["time_to_enclose"]["enclosed_fraction"] for r in runs])
                ),
                "success_rate_mean": float(np.mean([r["report"]["success_rate"] for r in runs])),
            }
        variants[v["name"]] = entry
    return variants


def write_report(out: str | Path) -> list[Path]:
    """Writes ``results.md``, ``results.json`` and ``profile.png`` into `out` from the trials
    and baselines saved there (what ``encircle sweep --report-only`` does)."""
    out = Path(out).resolve()
    plan, baselines, trials = load_results(out)
    variants = summarize(plan, baselines, trials)
    done = {(t["variant"], t["seed"]) for t in trials}
    missing = [
        f"{v['name']}/s{s}"
        for v in plan["variants"]
        for s in plan["seeds"]
        if (v["name"], s) not in done
    ]
    lines = _report_lines(out, plan, baselines, trials, variants)
    if missing:
        lines += [f"**Missing trials** (failed or not run): {', '.join(missing)}.", ""]
    lines += ["![performance profile of the minimum separation](profile.png)", ""]
    written = _write_profile(out, plan, baselines, trials)
    largest = max(plan["heldout"]["radii"])
    generalisation = matrix.summarize(plan, baselines, trials, _radius_key(largest))
    lines += matrix.tables(generalisation, largest)
    if generalisation:
        with atomic.replacing(out / "matrix.png") as temp:
            matrix.plot(generalisation, temp, largest=largest)
        written.append(out / "matrix.png")
    summary = {
        "heldout": plan["heldout"],
        "seeds": plan["seeds"],
        "baselines": {
            name: {k: v for k, v in b["final"].items() if k != "episodes"}
            for name, b in baselines.items()
        },
        "variants": variants,
        "matrix": generalisation,
        "trials": [
            {
                "variant": t["variant"],
                "seed": t["seed"],
                "timesteps": t["timesteps"],
                "train_seconds": t["train_seconds"],
                **{
                    w: {k: v for k, v in t[w].items() if k != "episodes"}
                    for w in ("final", "best")
                    if w in t
                },
            }
            for t in trials
        ],
        "missing": missing,
    }
    written.append(atomic.write_text(out / "results.json", json.dumps(summary, indent=1) + "\n"))
    written.append(atomic.write_text(out / "results.md", "\n".join(lines)))
    return written


def _report_lines(
    out: Path,
    plan: dict[str, Any],
    baselines: dict[str, Any],
    trials: list[dict[str, Any]],
    variants: dict[str, Any],
) -> list[str]:
    """The results page up to its list of variants: the episodes, the baselines, the
    statistics across seeds and every seed's outcome."""
    radii = plan["heldout"]["radii"]
    keys = [_radius_key(r) for r in radii]
    first, n = plan["heldout"]["first_seed"], plan["heldout"]["episodes"]
    episodes = Experiment.from_dict(plan["base"]).env
    outcome_heads = [
        *(f"collision rate at {r:g} m [95% CI]" for r in radii),
        "success",
        "enclosed",
        "time to enclose median [s]",
        "effort L1 [m/s]",
        "saturated",
    ]
    lines = [
        "# Sweep results",
        "",
        f"Generated by `encircle sweep` into `{out}`; rebuild with `encircle sweep --report-only`."
        f" Every policy is evaluated on the same **{n} held-out episodes** (seeds {first}-"
        f"{first + n - 1}, scenario `{episodes.scenario.name}`, {episodes.max_time:g} s),"
        f" which no trial trains or selects on; training seeds {plan['seeds']}. *final* is the"
        " policy at the end of training, *best* the one of the periodic evaluations on the"
        " validation episodes (`[evaluation]`) with the highest success rate. Per-seed rates"
        " carry Wilson 95 % intervals over the episodes; across seeds, the mean and the IQM"
        " (interquartile mean) of the per-seed rates carry bootstrap 95 % intervals over the seeds"
        f" ({plan['bootstrap_reps']} replications), and P(better) is the probability"
        " that a seed's policy collides less often than the baseline at"
        f" {max(radii):g} m, with its bootstrap interval.",
        "",
    ]
    if baselines:
        lines += [
            "## Baselines (analytic laws) on the held-out episodes",
            "",
            markdown_table(
                ["baseline", *outcome_heads],
                [[name, *_outcome(b["final"], keys)] for name, b in baselines.items()],
            ),
        ]
    heads = [
        "variant",
        "policy",
        "seeds",
        *(h for r in radii for h in (f"mean rate at {r:g} m", f"IQM rate at {r:g} m")),
        *(f"P(better than {name})" for name in baselines),
        "enclosed (mean)",
    ]
    lines += ["## Across seeds", "", markdown_table(heads, _across_seeds_rows(variants, keys))]
    order = [v["name"] for v in plan["variants"]]
    seed_rows = [
        [t["variant"], str(t["seed"]), which, str(t[which]["timesteps"]), *_outcome(t[which], keys)]
        for t in sorted(trials, key=lambda t: (order.index(t["variant"]), t["seed"]))
        for which in ("final", "best")
        if which in t
    ]
    lines += ["## Per seed", ""]
    lines.append(
        markdown_table(["variant", "seed", "policy", "decisions", *outcome_heads], seed_rows)
    )
    notes = [
        f"- **{v['name']}** (`{json.dumps(v['set'])}`): {v['note'] or '-'}"
        for v in plan["variants"]
    ]
    return [*lines, "## Variants", "", *notes, ""]


def _outcome(result: dict[str, Any], keys: list[str]) -> list[str]:
    """The cells of one evaluated policy: its collision rate at each radius (key), success,
    enclosed fraction, median time to enclose, effort and saturation."""
    rep = result["report"]
    tte = rep["time_to_enclose"]
    return [
        *(_rate(result["rates"][k]) for k in keys),
        f"{rep['success_rate']:.3f}",
        f"{tte['enclosed_fraction']:.3f}",
        "-" if tte["median"] is None else f"{tte['median']:.1f}",
        f"{rep['effort_l1']:.0f}",
        f"{rep['saturation_fraction']:.3f}",
    ]


def _rate(r: dict[str, Any]) -> str:
    lo, hi = r["ci95"]
    return f"{r['rate']:.3f} [{lo:.3f}, {hi:.3f}]"


def _estimate(s: dict[str, float], what: str) -> str:
    return f"{s[what]:.3f} [{s[what + '_lo']:.3f}, {s[what + '_hi']:.3f}]"


def _across_seeds_rows(variants: dict[str, Any], keys: list[str]) -> list[list[str]]:
    """Per variant and policy: the mean and IQM rates at each radius, P(better) than each
    baseline and the mean enclosed fraction."""
    rows = []
    for name, entry in variants.items():
        for which in ("final", "best"):
            if which not in entry:
                continue
            agg = entry[which]
            rows.append(
                [
                    name,
                    which,
                    str(len(entry["seeds"])),
                    *(
                        cell
                        for k in keys
                        for cell in (
                            _estimate(agg["collision_rate"][k], "mean"),
                            _estimate(agg["collision_rate"][k], "iqm"),
                        )
                    ),
                    *(
                        f"{p['p']:.2f} [{p['lo']:.2f}, {p['hi']:.2f}]"
                        for p in agg["improvement_over"].values()
                    ),
                    f"{agg['enclosed_fraction_mean']:.3f}",
                ]
            )
    return rows


def _write_profile(
    out: Path, plan: dict[str, Any], baselines: dict[str, Any], trials: list[dict[str, Any]]
) -> list[Path]:
    """``profile.png``: the performance profile of the per-episode minimum separations of the
    final policies (seeds x episodes) and the baselines; no file when there is nothing."""
    from encircle.learning import aggregate

    scores: dict[str, np.ndarray] = {}
    for v in plan["variants"]:
        runs = [_min_distances(t["final"]) for t in trials if t["variant"] == v["name"]]
        if runs:
            scores[v["name"]] = np.stack(runs)
    for name, b in baselines.items():
        scores[name] = _min_distances(b["final"])[None, :]
    if not scores:
        return []
    radii = plan["heldout"]["radii"]
    taus = np.linspace(0.0, 4.0 * max(radii), 81)
    profiles, bands = aggregate.performance_profile(
        scores, taus, reps=min(plan["bootstrap_reps"], 500)
    )
    target = out / "profile.png"
    with atomic.replacing(target) as temp:
        aggregate.plot_profile(
            profiles,
            bands,
            taus,
            temp,
            radii=radii,
            title=f"{plan['heldout']['episodes']} held-out episodes; final policies, all seeds",
        )
    return [target]
