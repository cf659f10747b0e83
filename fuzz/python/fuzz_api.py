"""Fuzzes the public Python API with hypothesis: any arguments to ``simulate``, ``Scenario``
(text, runs), ``GuidanceParams``, ``guidance_accel`` and ``nearest_colliding`` must either work,
with finite outputs, or raise a typed error (``encircle.EncircleError``, or the ``TypeError`` /
``OverflowError`` of an argument of the wrong Python type). Files from elsewhere are held to
``encircle.EncircleError`` alone: env snapshots with flipped bits, bytes overwritten (NaN among
them) or cut short must be refused (a ``SnapshotError``) or load into a state that steps to
finite outputs; policy sidecars with values replaced (other types, integers beyond float range,
deep nesting) must be refused (a ``PolicyError``) or load; experiment and sweep files (keys
set to values of any kind, the text edited or cut) must be refused or load; command lines
(``encircle.cli.main``) must exit 0, 1 or 2 with one line on stderr that is no internal error,
or with argparse's one-line exit 2. A panic, an ``InternalError``, any other exception, a
non-finite output or a crash of the interpreter is a bug.

    python fuzz/python/fuzz_api.py --seconds 600      # fuzz for 10 minutes, print the counts
    python fuzz/python/fuzz_api.py --replay           # run every input of the corpus once
    python fuzz/python/fuzz_api.py --seconds 600 --save-corpus   # and add new kinds of input
    python fuzz/python/fuzz_api.py --replay --examples 100 --seed 1   # CI: the same inputs always

The corpus (``fuzz/corpus/python/*.json``) holds one input per kind of outcome seen (function,
exception class, start of the message), so that a replay reaches every validation path.
``--seconds`` draws new inputs on every run (to find new bugs); ``--examples N --seed S`` runs
each call's property once on N inputs drawn from seed S, so that a commit always runs the same
inputs (CI must not fail on an input nobody has seen); the printed digest of the inputs shows it.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import math
import shutil
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import encircle

CORPUS = Path(__file__).resolve().parents[1] / "corpus" / "python"
ALLOWED = (encircle.EncircleError, TypeError, OverflowError)
#: Calls whose input is a file from elsewhere: only encircle's own errors are allowed.
FILE_CALLS = ("snapshot", "sidecar", "experiment", "sweep", "cli")
#: A committed policy whose sidecar the "sidecar" call mutates.
POLICY = Path(__file__).resolve().parents[2] / "docs" / "results" / "policies" / "residual-s0"
PARAM_NAMES = (
    "speed",
    "radius",
    "k",
    "lam",
    "eta",
    "width",
    "sensing_range",
    "accel_max",
    "boundary_layer",
)
#: Pursuer-steps per call, so that thousands of inputs run per minute.
WORK = 3_000


def numbers() -> st.SearchStrategy[float]:
    """Everyday values, the edges of float64, zero, negatives, NaN and infinities."""
    return st.one_of(
        st.floats(-1e3, 1e3),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, -0.0, 1e-308, 5e-324, 1e308, -1e308, 1e12, 1e13, 2.0**53]),
    )


def often(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """Mostly `valid`, sometimes any number: most inputs get past validation into the run."""
    return st.one_of(*[valid] * 9, numbers())


def anything() -> st.SearchStrategy[Any]:
    """Values of the wrong type as well."""
    return st.one_of(numbers(), st.integers(), st.booleans(), st.none(), st.text(max_size=5))


def states() -> st.SearchStrategy[list[list[float]]]:
    """(n, k) nested lists: mostly (n, 3) with n small, sometimes other shapes."""
    row = st.lists(st.one_of(st.floats(-800, 800), numbers()), min_size=2, max_size=4)
    good_row = st.lists(st.floats(-800, 800), min_size=3, max_size=3)
    good = st.lists(good_row, min_size=1, max_size=30)
    return st.one_of(good, good, good, st.lists(row, min_size=0, max_size=8))


def params_kwargs() -> st.SearchStrategy[dict[str, Any]]:
    value = often(st.floats(0.01, 1e3))
    return st.dictionaries(
        st.sampled_from([*PARAM_NAMES, "avoidance"]),
        value,
        max_size=4,
    ).map(lambda d: {k: (bool(v) if k == "avoidance" else v) for k, v in d.items()})


def toml_number(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(float(v))


@st.composite
def scenario_texts(draw: st.DrawFn) -> str:
    """TOML text: structured scenario files with odd values, or arbitrary text. Hypothesis
    favours the smallest draws, so the smallest draw is always the valid choice."""
    if draw(st.integers(0, 4)) == 4:
        return draw(st.text(max_size=200))
    lines = []
    if draw(st.booleans()):
        identifier = st.text("abcXYZ019_-", min_size=1, max_size=12)
        name = draw(st.one_of(identifier, identifier, st.text(max_size=12)))
        lines.append(f"name = {json.dumps(name, ensure_ascii=False)}")
    for key, lo, hi in (("duration", 0.05, 5.0), ("dt", 0.001, 0.05)):
        if draw(st.booleans()):
            lines.append(f"{key} = {toml_number(draw(often(st.floats(lo, hi))))}")
    if draw(st.booleans()):
        lines.append("[target]")
        keys = ["x", "y", *draw(st.lists(st.sampled_from(["vx", "vy"]), unique=True))]
        for key in keys if draw(st.integers(0, 9)) < 9 else draw(st.lists(st.sampled_from(keys))):
            lines.append(f"{key} = {toml_number(draw(often(st.floats(-100, 100))))}")
    if draw(st.booleans()):
        lines.append("[params]")
        for key, v in draw(params_kwargs()).items():
            lines.append(f"{key} = {str(v).lower() if key == 'avoidance' else toml_number(v)}")
    if draw(st.booleans()):
        lines.append("[random_annulus]")
        if draw(st.booleans()):
            lines.append(f"n = {draw(st.integers(-2, 40))}")
        for key in ("range", "bearing"):
            if draw(st.booleans()):
                good = st.lists(st.floats(0, 1000), min_size=2, max_size=2).map(sorted)
                pair = draw(
                    st.one_of(good, good, good, st.lists(numbers(), min_size=0, max_size=3))
                )
                lines.append(f"{key} = [{', '.join(toml_number(v) for v in pair)}]")
    else:
        complete = draw(st.integers(0, 9)) < 9
        for _ in range(draw(st.integers(1, 6)) if draw(st.integers(0, 19)) < 19 else 0):
            lines.append("[[pursuers]]")
            keys = draw(st.sampled_from([("range", "angle", "bearing"), ("x", "y", "heading")]))
            if not complete:
                keys = draw(st.lists(st.sampled_from(keys), unique=True))
            for key in keys:
                lines.append(f"{key} = {toml_number(draw(often(st.floats(-600, 600))))}")
    return "\n".join(lines) + "\n"


def _params(kwargs: dict[str, Any]) -> encircle.GuidanceParams:
    return encircle.GuidanceParams(**kwargs)


def _finite(*arrays: Any) -> None:
    for a in arrays:
        assert np.isfinite(np.asarray(a, dtype=float)).all(), "non-finite output"


def call_simulate(args: dict[str, Any]) -> None:
    n = len(args["states"])
    steps = args["steps"]
    if isinstance(steps, int) and 0 < steps and n and steps * n > WORK and steps < 1 << 40:
        steps = max(1, WORK // n)
    traj = encircle.simulate(
        args["states"],
        _params(args["params"]),
        dt=args["dt"],
        steps=steps,
        target=args["target"],
        collision_radius=args["collision_radius"],
        enclose_tolerance=args["enclose_tolerance"],
    )
    _finite(traj.states, traj.accel, traj.sliding, traj.range_error, traj.los_angle)
    metrics = traj.metrics()
    assert metrics["pursuers"] == n


def call_scenario(args: dict[str, Any]) -> None:
    scenario = encircle.Scenario.from_toml(args["text"])
    assert encircle.Scenario.from_toml(scenario.to_toml()) == scenario
    _finite(scenario.initial_states(args["seed"]))
    n = scenario.n_pursuers
    dt = args["dt"] if args["dt"] is not None else scenario.dt
    duration = args["duration"]
    if isinstance(dt, float) and dt > 0 and n:
        # Keep the run short; the refusal of long ones is covered by `duration` as drawn.
        cap = dt * max(1, WORK // n)
        if duration is None or (math.isfinite(duration) and 0 < duration < 1e6):
            duration = min(duration or scenario.duration, cap)
    traj = scenario.run(seed=args["seed"], duration=duration, dt=args["dt"])
    _finite(traj.states, traj.accel)


def call_params(args: dict[str, Any]) -> None:
    p = _params(args["params"])
    assert encircle.GuidanceParams(**p.to_dict()) == p
    _finite(p.sufficient_gain(), p.orbit_accel())


def call_guidance(args: dict[str, Any]) -> None:
    accel = encircle.guidance_accel(args["states"], _params(args["params"]), target=args["target"])
    _finite(accel)
    assert np.all(np.abs(accel) <= _params(args["params"]).accel_max)


def call_nearest(args: dict[str, Any]) -> None:
    nearest = encircle.nearest_colliding(
        args["states"], args["sensing_range"], target=args["target"]
    )
    assert ((nearest >= -1) & (nearest < len(args["states"]))).all()


@functools.cache
def _snapshot() -> bytes:
    """The engine bytes of one environment 5 decisions into an episode."""
    env = encircle.BatchEnv(1)
    env.reset(seed=3)
    for _ in range(5):
        env.step(None)
    return bytes(env.state_dict()["engine"])


def call_snapshot(args: dict[str, Any]) -> None:
    data = bytearray(_snapshot())
    for offset, value in args["writes"]:
        start = offset % len(data)
        data[start : start + len(value) // 2] = bytes.fromhex(value)
    for bit in args["flips"]:
        data[bit % (8 * len(data)) // 8] ^= 1 << (bit % 8)
    env = encircle.BatchEnv(1)
    env.load_state_dict({"engine": bytes(data[: args["keep"]])})
    obs, rewards, *_ = env.step(None)
    _finite(obs, rewards)


def call_sidecar(args: dict[str, Any]) -> None:
    from encircle.learning.policy import load_policy

    meta = json.loads(POLICY.with_suffix(".json").read_text())
    deep = []
    for path, value in args["edits"]:
        node = meta
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            # json.dumps cannot write nesting past Python's limit: a marker, replaced below.
            if isinstance(value, dict):
                deep.append(value["deep"])
                value = f"@@deep{len(deep) - 1}@@"
            node[path[-1]] = value
    text = json.dumps(meta)
    for k, depth in enumerate(deep):
        text = text.replace(f'"@@deep{k}@@"', "[" * depth + "]" * depth)
    # One fixed folder, so that error messages (which name the file) repeat across runs.
    folder = Path(tempfile.gettempdir()) / "encircle-fuzz-sidecar"
    folder.mkdir(exist_ok=True)
    try:
        (folder / "p.json").write_text(text)
        (folder / "p.safetensors").write_bytes(POLICY.with_suffix(".safetensors").read_bytes())
        policy = load_policy(folder / "p.safetensors")
        _finite(policy.act(np.zeros((1, policy.obs_dim))))
    finally:
        shutil.rmtree(folder)


#: The base of the "experiment" call's files (and the experiment a "sweep" file names): a
#: tiny experiment that loads.
EXPERIMENT: dict[str, Any] = {
    "timesteps": 300,
    "seeds": [0],
    "checkpoints": 0,
    "env": {"max_time": 10.0},
    "controller": {"num_envs": 2},
    "ppo": {"n_steps": 32, "batch_size": 128, "n_epochs": 1},
    "evaluation": {"episodes": 2, "interval": 0},
}
EXPERIMENT_KEYS = (
    ("timesteps",),
    ("seeds",),
    ("checkpoints",),
    ("torch_threads",),
    ("update_threads",),
    ("env",),
    ("env", "max_time"),
    ("env", "n_pursuers"),
    ("env", "decision_dt"),
    ("env", "dt"),
    ("env", "scenario"),
    ("env", "bogus"),
    ("controller", "mode"),
    ("controller", "num_envs"),
    ("controller", "sizes"),
    ("ppo", "n_steps"),
    ("ppo", "batch_size"),
    ("ppo", "net_arch"),
    ("ppo", "learning_rate"),
    ("ppo", "encoder"),
    ("evaluation", "episodes"),
    ("evaluation", "first_seed"),
    ("bogus",),
)
#: The base of the "sweep" call's files: one variant of the tiny experiment.
SWEEP: dict[str, Any] = {
    "experiment": "tiny.toml",
    "seeds": [0],
    "heldout": {"first_seed": 10000, "episodes": 4},
    "variant": [{"name": "v", "set": {"env.residual_scale": 20.0}}],
}
SWEEP_KEYS = (
    ("experiment",),
    ("seeds",),
    ("baselines",),
    ("cpus_per_trial",),
    ("max_concurrent",),
    ("bootstrap_reps",),
    ("heldout",),
    ("heldout", "episodes"),
    ("heldout", "first_seed"),
    ("heldout", "radii"),
    ("variant",),
    ("bogus",),
)


def toml_text(value: Any) -> str:
    """`value` as TOML (tables inline, so that every key sits at one place); a dict
    ``{"deep": d}`` is an array nested d deep, None a key left out."""
    if isinstance(value, dict) and set(value) == {"deep"}:
        return "[" * value["deep"] + "]" * value["deep"]
    if isinstance(value, dict):
        items = (f"{json.dumps(k)} = {toml_text(v)}" for k, v in value.items() if v is not None)
        return "{" + ", ".join(items) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(toml_text(v) for v in value if v is not None) + "]"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return toml_number(value)
    if isinstance(value, str):
        return json.dumps(value)
    return str(value)


def toml_file(base: dict[str, Any], args: dict[str, Any]) -> str:
    """`base` with the edits of `args` (paths and values), as TOML text with the text edits of
    `args` (offset, replacement) applied and cut to `keep` characters."""
    data = json.loads(json.dumps(base))
    _edit(data, args["edits"])
    text = "".join(f"{json.dumps(k)} = {toml_text(v)}\n" for k, v in data.items() if v is not None)
    for offset, replacement in args["text_edits"]:
        at = offset % (len(text) + 1)
        text = text[:at] + replacement + text[at + len(replacement) :]
    return text[: args["keep"]]


def _edit(data: dict[str, Any], edits: list[tuple[list[str], Any]]) -> None:
    for path, value in edits:
        node = data
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node[path[-1]] = value


def _folder(name: str) -> Path:
    """A fixed, empty folder (error messages name files in it, so they repeat across runs)."""
    folder = Path(tempfile.gettempdir()) / f"encircle-fuzz-{name}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    return folder


def call_experiment(args: dict[str, Any]) -> None:
    from encircle.learning.experiment import load_experiment

    folder = _folder("experiment")
    try:
        (folder / "e.toml").write_text(toml_file(EXPERIMENT, args), errors="surrogatepass")
        load_experiment(folder / "e.toml")
    finally:
        shutil.rmtree(folder)


def call_sweep(args: dict[str, Any]) -> None:
    from encircle.learning.sweep import load_sweep

    folder = _folder("sweep")
    try:
        (folder / "tiny.toml").write_text(toml_file(EXPERIMENT, EDITLESS))
        (folder / "s.toml").write_text(toml_file(SWEEP, args), errors="surrogatepass")
        load_sweep(folder / "s.toml").plan(folder / "out")
    finally:
        shutil.rmtree(folder)


EDITLESS: dict[str, Any] = {"edits": [], "text_edits": [], "keep": 1 << 20}


def toml_args(keys: tuple[tuple[str, ...], ...]) -> st.SearchStrategy[dict[str, Any]]:
    """Edits of the keys `keys` to values of any kind, then of the text."""
    return st.fixed_dictionaries(
        {
            "edits": st.lists(
                st.tuples(st.sampled_from(keys).map(list), sidecar_values()), max_size=3
            ),
            "text_edits": st.one_of(
                st.just([]),
                st.just([]),
                st.lists(st.tuples(st.integers(0, 4096), st.text(max_size=4)), max_size=2),
            ),
            "keep": st.one_of(st.just(1 << 20), st.just(1 << 20), st.integers(0, 400)),
        }
    )


def cli_values() -> st.SearchStrategy[str]:
    """Option values as a shell passes them: numbers of any size, names, TOML, text."""
    return st.one_of(
        st.integers(-3, 5).map(str),
        st.integers(-(2**70), 2**70).map(str),
        numbers().map(repr),
        st.sampled_from(["sliding-mode", "paper-six", "reciprocal", "x=1", "[[[", "", "nan"]),
        st.text(max_size=6),
    )


def cheap(*values: str) -> st.SearchStrategy[str]:
    """Values of an option that scales the work: small, refused, or not a number (a valid
    large one would run for minutes)."""
    return st.sampled_from([*values, "0", "-1", "nan", "inf", "x", "1e400", str(2**70)])


#: The options of the "cli" call (of any command: the others' are usage errors) and their
#: values; None for a flag.
CLI_OPTIONS: dict[str, st.SearchStrategy[str] | None] = {
    "--seed": cli_values(),
    "--episodes": cheap("1", "2", str(10**12)),
    "--duration": cheap("0.1", "0.2", "1e9"),
    "--n-pursuers": cheap("1", "3", "40000"),
    "--dt": cheap("0.01", "0.02", "1e-9"),
    "--max-time": cheap("1", "2", "1e12"),
    "--batch": cheap("1", "2"),
    "--timesteps": cheap("1", "300"),
    "--k": cli_values(),
    "--controller": cli_values(),
    "--obstacles": cli_values(),
    "--sensing-dropout": cli_values(),
    "--safety-filter": cli_values(),
    "--set": cli_values(),
    "--seeds": cli_values(),
    "--num-cpus": cli_values(),
    "--bogus": cli_values(),
    "--report-only": None,
    "--overwrite": None,
}


@st.composite
def cli_argvs(draw: st.DrawFn) -> list[str]:
    """A command (mostly the cheap ones: `run` writes figures, `train` and `sweep` get a
    missing or a broken file, `reproduce` an output folder under a file), then options."""
    command = draw(
        st.sampled_from(["eval"] * 6 + ["run", "train", "sweep", "reproduce", "bogus", ""])
    )
    argv = [command] if command else []
    if command == "run":
        argv += [draw(st.sampled_from(["paper-six", "random-annulus", "bogus", ""]))]
        argv += ["--duration", draw(cheap("0.1", "0.2"))]
    if command in ("train", "sweep"):
        argv += [draw(st.sampled_from(["missing.toml", "deep.toml", "text.toml"]))]
    if command == "eval":
        argv += ["--episodes", draw(cheap("1", "2"))]
    for _ in range(draw(st.integers(0, 3))):
        option = draw(st.sampled_from(sorted(CLI_OPTIONS)))
        value = CLI_OPTIONS[option]
        argv += [option] if value is None else [option, draw(value)]
    return argv


def call_cli(args: dict[str, Any]) -> str:
    """The command line on `args["argv"]` (with `--out` in a fresh folder): exit status 0, 1 or
    2 with one line on stderr that is no internal error, or argparse's exit 2 with one line."""
    import contextlib
    import io

    from encircle.cli import main as cli

    folder = _folder("cli")
    (folder / "deep.toml").write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    (folder / "text.toml").write_text("not toml\n")
    argv = [str(folder / a) if a.endswith(".toml") else a for a in args["argv"]]
    # `reproduce` runs for long: it gets a folder it must refuse, under a file.
    out = folder / ("text.toml/sub" if argv[:1] == ["reproduce"] else "out")
    err = io.StringIO()
    status: object
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                status = cli([*argv, "--out", str(out)])
            except SystemExit as exit_:
                status = -1 if exit_.code == 2 else exit_.code
    finally:
        shutil.rmtree(folder)
    lines = err.getvalue().strip().splitlines()
    assert status in (-1, 0, 1, 2), (status, lines)
    if status == 0:
        return "ok"
    # A failure is one line (a progress bar may come before it), never an internal error.
    assert lines and lines[-1].startswith("encircle"), lines
    assert "internal error" not in lines[-1], lines[-1]
    assert status != -1 or len(lines) == 1, lines
    kind = "argparse" if status == -1 else f"exit {status}"
    return f"{kind}: {' '.join(lines[-1].split()[1:4])}"


SIDECAR_KEYS = (
    ("format",),
    ("format_version",),
    ("weights_sha256",),
    ("env_config",),
    ("env_config", "n_pursuers"),
    ("architecture",),
    ("architecture", "net_arch"),
    ("architecture", "obs_dim"),
    ("architecture", "action_low"),
    ("architecture", "log_std_init"),
    ("architecture", "activation"),
    ("obs_normalization",),
    ("obs_normalization", "clip"),
    ("obs_normalization", "mean"),
)


def sidecar_values() -> st.SearchStrategy[Any]:
    """Values of other types, integers beyond float range and nesting past Python's limit."""
    return st.one_of(
        anything(),
        st.integers(-(10**400), 10**400),
        st.lists(st.one_of(numbers(), st.integers(-(10**400), 10**400)), max_size=4),
        st.fixed_dictionaries({"deep": st.integers(1, 100_000)}),
    )


CALLS: dict[
    str, tuple[Callable[[dict[str, Any]], str | None], st.SearchStrategy[dict[str, Any]]]
] = {
    "simulate": (
        call_simulate,
        st.fixed_dictionaries(
            {
                "states": states(),
                "params": params_kwargs(),
                "dt": often(st.floats(0.001, 0.5)),
                "steps": st.one_of(
                    st.integers(1, 300),
                    st.integers(1, 300),
                    st.integers(1 << 30, (1 << 64) - 1),
                    st.integers(-3, 0),
                ),
                "target": st.tuples(often(st.floats(-100, 100)), often(st.floats(-100, 100))),
                "collision_radius": often(st.floats(0.1, 50)),
                "enclose_tolerance": often(st.floats(0.1, 50)),
            }
        ),
    ),
    "scenario": (
        call_scenario,
        st.fixed_dictionaries(
            {
                "text": scenario_texts(),
                "seed": st.integers(0, (1 << 64) - 1),
                "duration": st.one_of(st.none(), st.none(), st.floats(0.01, 10), numbers()),
                "dt": st.one_of(st.none(), st.none(), st.floats(0.001, 0.5), numbers()),
            }
        ),
    ),
    "params": (call_params, st.fixed_dictionaries({"params": params_kwargs()})),
    "guidance_accel": (
        call_guidance,
        st.fixed_dictionaries(
            {
                "states": states(),
                "params": params_kwargs(),
                "target": st.tuples(often(st.floats(-100, 100)), often(st.floats(-100, 100))),
            }
        ),
    ),
    "nearest_colliding": (
        call_nearest,
        st.fixed_dictionaries(
            {
                "states": states(),
                "sensing_range": st.one_of(st.floats(0.1, 500), st.floats(0.1, 500), anything()),
                "target": st.tuples(often(st.floats(-100, 100)), often(st.floats(-100, 100))),
            }
        ),
    ),
    "snapshot": (
        call_snapshot,
        st.fixed_dictionaries(
            {
                "writes": st.lists(
                    st.tuples(
                        st.integers(0, 1 << 16),
                        st.one_of(
                            st.binary(min_size=1, max_size=8).map(bytes.hex),
                            st.just(struct.pack("<d", math.nan).hex()),
                            st.just(struct.pack("<d", math.inf).hex()),
                        ),
                    ),
                    max_size=3,
                ),
                "flips": st.lists(st.integers(0, 1 << 20), max_size=3),
                "keep": st.one_of(st.just(1 << 20), st.integers(0, 4096)),
            }
        ),
    ),
    "experiment": (call_experiment, toml_args(EXPERIMENT_KEYS)),
    "sweep": (call_sweep, toml_args(SWEEP_KEYS)),
    "cli": (call_cli, st.fixed_dictionaries({"argv": cli_argvs()})),
    "sidecar": (
        call_sidecar,
        st.fixed_dictionaries(
            {
                "edits": st.lists(
                    st.tuples(st.sampled_from(SIDECAR_KEYS).map(list), sidecar_values()),
                    max_size=3,
                )
            }
        ),
    ),
}


def outcome(name: str, args: dict[str, Any]) -> str:
    """Runs one input; returns its kind ("ok" or the typed error), raises on a bug."""
    call, _ = CALLS[name]
    try:
        kind = call(args)
    except ALLOWED as err:
        if name in FILE_CALLS and not isinstance(err, encircle.EncircleError):
            raise
        if isinstance(err, encircle.InternalError):
            raise
        words = str(err).split()
        return f"{type(err).__name__}: {' '.join(words[:3])}"
    # The command line reports its own outcome.
    return kind or "ok"


def fuzz(
    seconds: float | None, save: bool, examples: int = 200, start: int | None = None
) -> tuple[dict[str, int], dict[str, int], str]:
    """Runs every call's property in turn until `seconds` have passed, or (`seconds` None)
    each once on `examples` inputs drawn from the seed `start`; returns the number of inputs per
    call, how many of them were accepted (ran without an error) and a digest of the inputs."""
    counts = dict.fromkeys(CALLS, 0)
    accepted = dict.fromkeys(CALLS, 0)
    digest = hashlib.sha256()
    seen: set[tuple[str, str]] = set()
    if save:
        for path in CORPUS.glob("*.json"):
            entry = json.loads(path.read_text())
            seen.add((entry["call"], entry["kind"]))

    def prop_for(name: str, strategy: st.SearchStrategy[dict[str, Any]]) -> Callable[[], None]:
        @settings(
            max_examples=examples,
            deadline=None,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        @given(strategy)
        def prop(args: dict[str, Any]) -> None:
            counts[name] += 1
            digest.update(f"{name}{args!r}".encode())
            kind = outcome(name, args)
            accepted[name] += kind == "ok"
            if save and (name, kind) not in seen:
                seen.add((name, kind))
                _save(name, kind, args)

        return prop if start is None else seed(start)(prop)

    props = [prop_for(name, strategy) for name, (_, strategy) in CALLS.items()]
    if seconds is None:
        for prop in props:
            prop()
    else:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            for prop in props:
                prop()
                if time.monotonic() >= deadline:
                    break
    return counts, accepted, digest.hexdigest()[:16]


def _save(name: str, kind: str, args: dict[str, Any]) -> None:
    CORPUS.mkdir(parents=True, exist_ok=True)
    entry = {"call": name, "kind": kind, "args": args}
    text = json.dumps(entry, indent=1)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    (CORPUS / f"{name}-{digest}.json").write_text(text + "\n")


def _decode(args: dict[str, Any]) -> dict[str, Any]:
    if "target" in args:
        args["target"] = tuple(args["target"])
    for key in ("writes", "edits", "text_edits"):
        if key in args:
            args[key] = [tuple(item) for item in args[key]]
    return args


def replay() -> int:
    """Runs every corpus input once; returns their number."""
    paths = sorted(CORPUS.glob("*.json"))
    for path in paths:
        entry = json.loads(path.read_text())
        kind = outcome(entry["call"], _decode(entry["args"]))
        assert kind.split(":")[0] == entry["kind"].split(":")[0], (path, kind, entry["kind"])
    return len(paths)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=0.0, help="fuzzing budget [s]")
    parser.add_argument(
        "--examples", type=int, default=0, help="instead: N inputs per call, from --seed"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the --examples inputs")
    parser.add_argument("--replay", action="store_true", help="run the corpus once first")
    parser.add_argument("--save-corpus", action="store_true", help="add new kinds of input")
    args = parser.parse_args(argv)
    if args.replay:
        start = time.monotonic()
        print(f"replayed {replay()} corpus inputs in {time.monotonic() - start:.1f} s")
    if args.seconds > 0 and args.examples > 0:
        parser.error("--seconds and --examples are alternatives")
    if args.seconds > 0 or args.examples > 0:
        start = time.monotonic()
        counts, accepted, digest = (
            fuzz(args.seconds, args.save_corpus)
            if args.seconds > 0
            else fuzz(None, args.save_corpus, args.examples, args.seed)
        )
        elapsed = time.monotonic() - start
        total = sum(counts.values())
        detail = ", ".join(f"{k} {v} ({accepted[k]} accepted)" for k, v in counts.items())
        print(
            f"fuzzed {total} inputs in {elapsed:.0f} s without a failure ({detail}); "
            f"inputs digest {digest}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
