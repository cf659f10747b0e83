"""The ``encircle`` command line: run a scenario, or reproduce the paper's figures.

``encircle run SCENARIO`` runs one scenario (a built-in name or a TOML file) under the
paper's law, prints its metrics and writes ``metrics.json`` and a figure (and a GIF with
``--gif``). ``encircle reproduce`` does that for the four paper scenarios, with a progress bar
and GIFs (``--no-gif`` skips them).
``encircle eval --controller C --scenario S --episodes N --seed K`` runs a Monte Carlo
collision-rate evaluation (see :mod:`encircle.learning.evaluation`). ``encircle train
EXPERIMENT.toml`` trains PPO policies as an experiment file says (see
:mod:`encircle.learning.experiment` and :mod:`encircle.learning.training`).

Every file is written atomically into a staging folder that becomes the output folder only once
the run is complete (:mod:`encircle.atomic`); an existing output folder is refused unless
``--overwrite``, and symlinks are never written through. Every failure is one line on stderr:
exit status 2 for bad input (arguments, scenario or policy files, output folders, requests over
the memory limit), 1 for a failure while running (such as a disk error), 130 for Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import encircle
from encircle import analysis, atomic, extras
from encircle import config as schema
from encircle.config import PERTURBATION_FIELDS, SEED_MAX, env_config
from encircle.paper.scenarios import JOIN_SNAPSHOT_TIMES, PAPER_SCENARIOS
from encircle.tables import markdown_table

DEFAULTS = encircle.EnvConfig()
# Units of the metrics that `run_scenario` adds to the engine's.
RUN_METRIC_UNITS = {
    "scenario": "",
    "seed": "",
    "dt": "s",
    "initial_order": "",
    "final_order": "",
    "steady_accel": "m/s^2",
}


OBSTACLES_HELP = (
    "a TOML inline table: '{count = 3, radius = 10.0, speed = 0.5, motion = \"line\"}' "
    "(drawn per episode; speed in units of v, motion line or circle) or '{list = [{radius = "
    "5.0, x = 0.0, y = 300.0, vx = 0.0, vy = -20.0}]}' (docs/environment.md); default the "
    "scenario's"
)


def _law_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The guidance parameters the user changed on the command line."""
    changes: dict[str, Any] = {}
    for name in ("k", "boundary_layer", "accel_max"):
        value = getattr(args, name)
        if value is not None:
            changes[name] = value
    if args.no_avoidance:
        changes["avoidance"] = False
    return changes


def metric_units() -> dict[str, str]:
    """The unit of every metric `run_scenario` returns ("" for names, counts, flags and
    fractions): the engine's (:meth:`encircle.Trajectory.metric_units`) and those added here."""
    return {**encircle.Trajectory.metric_units(), **RUN_METRIC_UNITS}


def format_metrics(metrics: dict[str, Any]) -> str:
    """The metrics as an aligned table for the terminal: name, value, unit."""
    units = metric_units()
    width = max(len(k) for k in metrics)
    lines = []
    for key, value in metrics.items():
        if isinstance(value, float):
            text = f"{value:.4g} {units[key]}"
        elif value is None:
            text = "-"
        else:
            text = f"{value} {units[key]}"
        lines.append(f"{key:<{width}}  {text}".rstrip())
    return "\n".join(lines)


def run_scenario(
    scenario: encircle.Scenario,
    out: Path,
    *,
    seed: int = 0,
    duration: float | None = None,
    dt: float | None = None,
    collision_radius: float | None = None,
    enclose_tolerance: float | None = None,
    gif: bool = False,
    mp4: bool = False,
    target_feedforward: bool | None = None,
    perturbations: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """Runs `scenario`, writes its metrics, figures and animations into the folder `out`
    (created if needed), each file atomically. `perturbations` are sensing and actuator
    keywords of :class:`encircle.EnvConfig` (see :meth:`encircle.Scenario.run`).

    Returns the metrics (with the initial and final clockwise orderings added) and the files.
    """
    from encircle.visual import plotting

    if collision_radius is None:
        collision_radius = DEFAULTS.collision_radius
    traj = scenario.run(
        seed=seed,
        duration=duration,
        dt=dt,
        collision_radius=collision_radius,
        enclose_tolerance=enclose_tolerance,
        target_feedforward=target_feedforward,
        **(perturbations or {}),
    )
    metrics = traj.metrics()
    metrics["scenario"] = scenario.name
    metrics["seed"] = seed
    metrics["dt"] = traj.dt
    metrics["params"] = scenario.params.to_dict()
    metrics["initial_order"] = analysis.format_order(analysis.clockwise_order(traj, 0))
    metrics["final_order"] = analysis.format_order(analysis.clockwise_order(traj, traj.steps))
    metrics["steady_accel"] = analysis.steady_accel(traj, 5.0)

    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_json_safe(metrics), indent=2) + "\n"
    written = [atomic.write_text(out / "metrics.json", text)]
    title = f"{scenario.name}: {scenario.description}"
    written.append(out / "overview.png")
    with atomic.replacing(written[-1]) as temp:
        plotting.plot_overview(traj, collision_radius=collision_radius, path=temp, title=title)
    if scenario.name == "paper-join":
        written.append(out / "snapshots.png")
        with atomic.replacing(written[-1]) as temp:
            plotting.plot_snapshots(traj, times=JOIN_SNAPSHOT_TIMES, path=temp, title=title)
    # The name is an identifier (the engine checks it), so this stays inside `out`.
    for enabled, suffix in ((gif, "gif"), (mp4, "mp4")):
        if enabled:
            written.append(out / f"{scenario.name}.{suffix}")
            with atomic.replacing(written[-1]) as temp:
                plotting.animate(traj, temp, collision_radius=collision_radius)
    return metrics, written


def _json_safe(value: Any) -> Any:
    """JSON has no infinity: an unreached minimum distance is written as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def _count(minimum: int) -> Any:
    """An argparse type: a whole number >= `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is not >= {minimum}")
        return value

    parse.__name__ = f"whole number >= {minimum}"
    return parse


def _add_output_options(parser: argparse.ArgumentParser, default: Path | None) -> None:
    help_text = "output folder" if default is None else f"output folder (default {default})"
    parser.add_argument("--out", type=Path, default=default, help=help_text)
    parser.add_argument(
        "--overwrite", action="store_true", help="replace the output folder if it exists"
    )


def _add_run_options(parser: argparse.ArgumentParser, out: Path, *, gif: bool) -> None:
    """The options of `run` and `reproduce`; GIFs are written by default when `gif`, and the
    one flag given switches them the other way."""
    _add_output_options(parser, out)
    parser.add_argument("--seed", type=_count(0), default=0, help="seed of random scenarios")
    if gif:
        parser.add_argument("--no-gif", dest="gif", action="store_false", help="skip the GIFs")
    else:
        parser.add_argument("--gif", action="store_true", help="also write an animated GIF")
    parser.add_argument("--mp4", action="store_true", help="also write an MP4 (needs ffmpeg)")
    schema.add_arguments(parser, ("collision_radius", "enclose_tolerance"))


def _add_target_motion(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--target-motion",
        type=_toml_value,
        help='how the target moves, a TOML table such as \'{kind = "constant-velocity", '
        "speed = 0.2, heading = 0.0}' (speeds in units of v; default the scenario's)",
    )


# The schema's keywords that `encircle run` and `encircle eval` take as options (besides the
# tables, target motion and obstacles); the command line counts pursuers before the engine.
RUN_KEYWORDS = ("dt", "n_pursuers", "target_feedforward", *PERTURBATION_FIELDS)
EVAL_KEYWORDS = (
    "scenario",
    "n_pursuers",
    "max_time",
    "collision_radius",
    "enclose_tolerance",
    "safety_filter",
    "target_feedforward",
    *PERTURBATION_FIELDS,
)
COUNTED = {"n_pursuers": _count(1)}


class Parser(argparse.ArgumentParser):
    """argparse's parser whose usage errors are one line, ``encircle COMMAND: error: ...``
    (exit status 2), as every other failure of the command line: ``--help`` shows the usage.
    Sub-commands' parsers are of this class too (argparse makes them of the parent's)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="encircle", description="Self-organizing multi-agent target enclosing.")
    parser.add_argument("--version", action="version", version=encircle.__version__)
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run one scenario, print metrics, write a figure")
    run.add_argument(
        "scenario", help=f"built-in ({', '.join(encircle.Scenario.builtin_names())}) or a TOML file"
    )
    _add_run_options(run, Path("out"), gif=False)
    run.add_argument("--duration", type=float, help="simulated time [s] (scenario's default)")
    schema.add_arguments(run, RUN_KEYWORDS, types=COUNTED)
    run.add_argument("--k", type=float, help="reaching gain K [m/s^2]")
    run.add_argument("--boundary-layer", type=float, help="boundary layer phi [m/s]; 0 = sign")
    run.add_argument("--accel-max", type=float, help="saturation a_max [m/s^2]")
    run.add_argument("--no-avoidance", action="store_true", help="switch the repulsion off")
    run.add_argument("--obstacles", type=_toml_value, help=f"dynamic obstacles, {OBSTACLES_HELP}")
    _add_target_motion(run)

    evaluate = commands.add_parser(
        "eval", help="Monte Carlo collision-rate evaluation of a controller on seeded episodes"
    )
    evaluate.add_argument(
        "--controller",
        default=DEFAULTS.law,
        help=f"a law ({', '.join(encircle.law_names())}; default {DEFAULTS.law}) or a policy "
        "saved by encircle.learning.training (NAME.safetensors with NAME.json beside it)",
    )
    evaluate.add_argument(
        "--trust-policy-file",
        action="store_true",
        help="load an SB3 .zip controller with stable-baselines3's PPO.load, which unpickles "
        "the file and so EXECUTES ANY CODE stored in it; only for files you made yourself",
    )
    evaluate.add_argument("--episodes", type=_count(1), default=100)
    evaluate.add_argument(
        "--seed", type=_count(0), default=0, help="first seed; episodes use seed.."
    )
    schema.add_arguments(evaluate, EVAL_KEYWORDS, types=COUNTED)
    evaluate.add_argument(
        "--obstacles", type=_toml_value, help=f"dynamic obstacles, {OBSTACLES_HELP}"
    )
    _add_target_motion(evaluate)
    evaluate.add_argument("--batch", type=_count(1), default=64, help="episodes simulated at once")
    _add_output_options(evaluate, None)

    _add_train_parser(commands)
    _add_sweep_parser(commands)

    reproduce = commands.add_parser("reproduce", help="the four paper scenarios, all outputs")
    _add_run_options(reproduce, Path("out/reproduce"), gif=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "mp4", False) and shutil.which("ffmpeg") is None:
            raise encircle.ConfigError(
                "--mp4 needs the ffmpeg executable, which is not on PATH; install ffmpeg or "
                "use --gif"
            )
        if args.command == "run":
            written = run_command(args)
        elif args.command == "eval":
            written = evaluate_command(args)
        elif args.command == "train":
            written = train_command(args)
        elif args.command == "sweep":
            written = sweep_command(args)
        else:
            written = reproduce(args)
    except encircle.ConfigError as err:
        return _fail(f"error: {err}", 2)
    except encircle.EncircleError as err:
        return _fail(f"error: {err}", 1)
    except OSError as err:
        return _fail(f"error: {err}", 1)
    except ModuleNotFoundError as err:
        return _fail(f"error: encircle {args.command} {extras.explain(err)}", 1)
    except KeyboardInterrupt:
        return _fail("interrupted; nothing was written", 130)
    except Exception as err:
        return _fail(f"internal error (please report): {type(err).__name__}: {err}", 1)
    for path in written:
        print(f"wrote {path}")
    return 0


def _fail(message: str, status: int) -> int:
    """Prints `message` as one line on stderr and returns `status`."""
    print("encircle: " + " ".join(message.split()), file=sys.stderr)
    return status


def _final_paths(files: list[Path], staging: Path, final: Path) -> list[Path]:
    """Where files written into `staging` are once it has become `final`."""
    return [final / f.relative_to(staging) for f in files]


def _check_seeds(first: int, count: int = 1) -> None:
    """Refuses seeds ``first .. first + count - 1`` past the engine's largest (argparse has
    checked that they are >= 0)."""
    if first + count - 1 > SEED_MAX:
        raise encircle.ConfigError(
            f"--seed = {first} must be at most {SEED_MAX - count + 1} (the engine's seeds are "
            f"64-bit{f', and {count} episodes follow it' if count > 1 else ''})"
        )


def run_command(args: argparse.Namespace) -> list[Path]:
    """`encircle run`: one scenario into OUT/NAME."""
    _check_seeds(args.seed)
    scenario = encircle.Scenario(args.scenario)
    if args.n_pursuers is not None:
        scenario = scenario.with_n_pursuers(args.n_pursuers)
    changes = _law_overrides(args)
    if changes:
        scenario = scenario.with_params(scenario.params.replace(**changes))
    if args.obstacles is not None:
        scenario = scenario.with_obstacles(args.obstacles)
    if args.target_motion is not None:
        scenario = scenario.with_target_motion(args.target_motion)
    final = args.out / scenario.name
    with atomic.output_folder(final, overwrite=args.overwrite) as staging:
        metrics, written = run_scenario(
            scenario,
            staging,
            seed=args.seed,
            duration=args.duration,
            dt=args.dt,
            collision_radius=args.collision_radius,
            enclose_tolerance=args.enclose_tolerance,
            gif=args.gif,
            mp4=args.mp4,
            target_feedforward=args.target_feedforward,
            perturbations=schema.from_arguments(args, PERTURBATION_FIELDS),
        )
    print(format_metrics({k: v for k, v in metrics.items() if k != "params"}))
    return _final_paths(written, staging, final)


def evaluate_command(args: argparse.Namespace) -> list[Path]:
    """`encircle eval`: runs the episodes with a progress bar, prints and writes the report."""
    from tqdm import tqdm

    from encircle.learning import evaluation
    from encircle.learning.experiment import check_episodes

    if args.out is not None:
        atomic.check_output_folder(args.out, overwrite=args.overwrite)
    check_episodes("--episodes", args.episodes)
    _check_seeds(args.seed, args.episodes)
    controller = evaluation.load_controller(args.controller, trust=args.trust_policy_file)
    seeds = range(args.seed, args.seed + args.episodes)
    episodes = env_config(
        "encircle eval",
        None,
        {
            **schema.from_arguments(args, EVAL_KEYWORDS),
            "obstacles": args.obstacles,
            "target_motion": args.target_motion,
        },
    )
    with tqdm(total=len(seeds), desc=controller.name, unit="episode") as bar:
        records = evaluation.run_episodes(
            controller, seeds, config=episodes, batch=args.batch, progress=bar.update
        )
    result = evaluation.report(
        records,
        scenario=episodes.scenario.name,
        first_seed=args.seed,
        max_time=episodes.max_time,
        collision_radius=episodes.collision_radius,
        enclose_tolerance=episodes.enclose_tolerance,
        safety_filter=episodes.safety_filter,
    )
    table = evaluation.report_markdown([result])
    print(table)
    if args.out is None:
        return []
    with atomic.output_folder(args.out, overwrite=args.overwrite) as staging:
        written = [
            atomic.write_text(
                staging / "report.json", json.dumps(_json_safe(result), indent=2) + "\n"
            ),
            atomic.write_text(
                staging / "episodes.json",
                json.dumps(evaluation.records_to_json(records), indent=1) + "\n",
            ),
            atomic.write_text(staging / "report.md", table),
        ]
    return _final_paths(written, staging, args.out)


def _add_train_parser(commands: Any) -> None:
    train = commands.add_parser(
        "train",
        help="train PPO policies as an experiment file says (needs the train extra)",
        description="Train every seed of an experiment file (see encircle.learning.experiment) "
        "into OUT/s<seed>: the policy in the safe format, TensorBoard logs, checkpoints and "
        "periodic evaluations on held-out episodes.",
    )
    train.add_argument("experiment", type=Path, help="the experiment file (TOML)")
    train.add_argument("--timesteps", type=_count(1), help="budget per seed (pursuer-decisions)")
    train.add_argument(
        "--seeds", type=_count(0), nargs="+", help="training seeds (default: the file's)"
    )
    train.add_argument(
        "--set",
        dest="changes",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a key of the file, e.g. env.residual_scale=50 or ppo.n_epochs=3 "
        "(VALUE is read as a TOML value, else as a string); repeatable",
    )
    train.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    train.add_argument("--no-tensorboard", action="store_true", help="write no TensorBoard logs")
    _add_output_options(train, None)


def _toml_value(text: str) -> Any:
    """A `--set` value: TOML (numbers, booleans, quoted strings, lists, inline tables), or
    else the text itself as a string."""
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise encircle.ConfigError(
            f"the value {text[:20]!r}... nests arrays or tables too deeply for the TOML parser"
        ) from None


def train_command(args: argparse.Namespace) -> list[Path]:
    """`encircle train`: runs the experiment file's seeds, prints a summary per seed."""
    from encircle.learning import experiment, training

    exp = experiment.load_experiment(args.experiment)
    changes: dict[str, Any] = {}
    for item in args.changes:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise encircle.ConfigError(f"--set {item!r} must be KEY=VALUE")
        changes[key.strip()] = _toml_value(value.strip())
    if args.timesteps is not None:
        changes["timesteps"] = args.timesteps
    if args.seeds is not None:
        changes["seeds"] = args.seeds
    if changes:
        exp = exp.with_changes(changes)
    out = args.out if args.out is not None else Path("runs") / args.experiment.stem
    atomic.check_output_folder(out, overwrite=args.overwrite)
    rounded = f"timesteps {exp.timesteps} rounded up to " if exp.budget != exp.timesteps else ""
    stages = [
        f"{b // (exp.ppo.n_steps * exp.slots_of(s))} whole rollouts of "
        f"{exp.ppo.n_steps * exp.slots_of(s)}" + (f" at n = {s}" if len(exp.stages) > 1 else "")
        for s, b in zip(exp.stages, exp.stage_budgets, strict=True)
    ]
    print(
        f"training {len(exp.seeds)} seed(s) x {exp.budget} pursuer-decisions "
        f"({rounded}{', then '.join(stages)}) into {out}"
    )
    written = training.run_experiment(
        exp,
        out,
        source=args.experiment.read_text(encoding="utf-8"),
        overwrite=args.overwrite,
        progress_bar=not args.no_progress,
        tensorboard=not args.no_tensorboard,
    )
    print(training_summary_table(json.loads((out / "summary.json").read_text())))
    return written


def _add_sweep_parser(commands: Any) -> None:
    sweep = commands.add_parser(
        "sweep",
        help="train variants x seeds of an experiment on Ray Tune, evaluate them on held-out "
        "episodes and aggregate over seeds (needs the sweep extra)",
        description="Run every (variant, seed) trial of a sweep file (see encircle.learning.sweep) "
        "as a Ray Tune trial into OUT/<variant>/s<seed>, evaluate the analytic baselines on the "
        "same held-out episodes, and write OUT/results.md, OUT/results.json and OUT/profile.png.",
    )
    sweep.add_argument("sweep", type=Path, help="the sweep file (TOML)")
    sweep.add_argument(
        "--address",
        help="join this Ray cluster (e.g. HOST:6379 or auto); default: start Ray on this machine",
    )
    sweep.add_argument(
        "--num-cpus", type=_count(1), help="CPUs of the local Ray instance (default: all)"
    )
    sweep.add_argument(
        "--report-only",
        action="store_true",
        help="only rebuild results.md, results.json and profile.png from the trials saved in OUT",
    )
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="keep OUT: skip trials and baselines already evaluated there, and the training of "
        "trials whose folder holds a finished policy of the same experiment and seed",
    )
    _add_output_options(sweep, None)


def sweep_command(args: argparse.Namespace) -> list[Path]:
    """`encircle sweep`: runs the sweep file's trials on Ray Tune (or only rebuilds the report
    with --report-only) and prints the results page."""
    from encircle.learning import sweep

    out = args.out if args.out is not None else Path("runs") / args.sweep.stem
    if args.report_only:
        written = sweep.write_report(out)
    else:
        plan = sweep.load_sweep(args.sweep)
        if not (args.resume and out.is_dir()):
            atomic.check_output_folder(out, overwrite=args.overwrite)
        import ray  # noqa: F401  (a missing extra is named by main)

        print(
            f"sweep: {len(plan.variants)} variant(s) x {len(plan.seeds)} seed(s) = "
            f"{len(plan.variants) * len(plan.seeds)} trials into {out}"
        )
        written = sweep.run_sweep(
            plan,
            out,
            address=args.address,
            num_cpus=args.num_cpus,
            overwrite=args.overwrite,
            resume=args.resume,
            source=args.sweep.read_text(encoding="utf-8"),
        )
    print((out / "results.md").read_text(encoding="utf-8"))
    return written


def training_summary_table(summary: list[dict[str, Any]]) -> str:
    """The per-seed lines of a training run's ``summary.json`` as a markdown table."""

    def num(value: float | None, fmt: str) -> str:
        return "-" if value is None or not math.isfinite(value) else fmt.format(value)

    rows = []
    for row in summary:
        ev = row["evaluation"]
        rate = "-"
        if ev is not None:
            rate = (
                f"{ev['collision_rate']:.3f} "
                f"[{ev['collision_rate_lo']:.3f}, {ev['collision_rate_hi']:.3f}]"
            )
        rows.append(
            [
                str(row["seed"]),
                str(row["timesteps"]),
                f"{row['wall_clock_seconds']:.0f}",
                str(row["decisions_per_second"]),
                rate,
                "-" if ev is None else num(ev["enclosed_fraction"], "{:.2f}"),
                "-" if ev is None else num(ev["time_to_enclose_median"], "{:.1f}"),
            ]
        )
    headers = [
        "seed",
        "decisions",
        "wall [s]",
        "decisions/s",
        "collision rate [95% CI]",
        "enclosed",
        "time to enclose median [s]",
    ]
    return markdown_table(headers, rows)


def reproduce(args: argparse.Namespace) -> list[Path]:
    """Runs the four paper scenarios and writes a summary table next to their outputs."""
    from tqdm import tqdm

    _check_seeds(args.seed)
    written: list[Path] = []
    rows = []
    with atomic.output_folder(args.out, overwrite=args.overwrite) as staging:
        for name in tqdm(PAPER_SCENARIOS, desc="paper scenarios", unit="scenario"):
            metrics, files = run_scenario(
                encircle.Scenario(name),
                staging / name,
                seed=args.seed,
                collision_radius=args.collision_radius,
                enclose_tolerance=args.enclose_tolerance,
                gif=args.gif,
                mp4=args.mp4,
            )
            rows.append(metrics)
            written += files
        table = summary_table(rows)
        written.append(atomic.write_text(staging / "summary.md", table))
    print(table)
    return _final_paths(written, staging, args.out)


def summary_table(rows: list[dict[str, Any]]) -> str:
    """A markdown table of the headline metrics of several runs."""
    columns = [
        ("scenario", "scenario", "{}"),
        ("collision", "collision", "{}"),
        ("min_distance", "min distance", "{:.2f}"),
        ("time_to_enclose", "time to enclose", "{:.2f}"),
        ("steady_accel", "steady a", "{:.2f}"),
        ("saturation_fraction", "saturated", "{:.3f}"),
        ("repulsion_activations", "repulsion on", "{}"),
        ("rotation_reversals", "reversals", "{}"),
        ("sliding_sign_changes_per_second", "S sign changes", "{:.1f}"),
        ("initial_order", "initial order", "{}"),
        ("final_order", "final order", "{}"),
    ]
    units = metric_units()
    titles = [f"{title} [{units[key]}]" if units[key] else title for key, title, _ in columns]
    body = (
        ["-" if row.get(key) is None else fmt.format(row[key]) for key, _, fmt in columns]
        for row in rows
    )
    return markdown_table(titles, body)


if __name__ == "__main__":
    raise SystemExit(main())
