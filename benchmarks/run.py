"""Every encircle benchmark in one run, side by side and as ratios (the tables of BENCHMARKS.md).

    python benchmarks/run.py                 # everything, about 5 minutes on 2 cores
    python benchmarks/run.py --quick         # smoke run, about 2 minutes (mostly the Rust build)
    python benchmarks/run.py --only grid,parallel --seconds 1

Sections (``--only`` takes a comma-separated subset):

- ``grid``: agent-steps/s for (E, n) in {(1, 6), (64, 6), (1024, 6), (256, 20)}, one thread and
  all threads, of the pure-Rust batched engine (law + step, ``BatchSim::step`` in the bench
  binary ``cargo bench -p encircle-core --bench step -- --batch E N THREADS SUBSTEPS``, 1 or 25
  physics steps per call), of ``encircle.BatchEnv`` (decision_dt = dt, one physics step per
  decision, and decision_dt = 0.25 s, 25 per call) and of the NumPy baseline
  (``benchmarks/numpy_baseline.py``), all timed in alternation;
- ``rust``: the rest of the bench binary's ``--agent-steps`` mode: the bare law + arc against the
  full step, the nearest-colliding query (brute force against grid), the brute/grid crossover
  for small n, the swarm scaling (one environment, n = 10 ... 4000, each search method),
  with its plot (``benchmarks/swarm_scaling.png``), and one environment of 1000, 10,000 and
  100,000 pursuers at constant density (time per step, memory);
- ``parallel``: env-steps/s of the PettingZoo ParallelEnv (``encircle_v1.parallel_env``) for
  n = 4, 6, 8, 16 at decision_dt = dt and 0.25 s, against MPE2 ``simple_formation_v1`` and a
  PettingZoo ParallelEnv with no physics at all (the floor of the dict API);
- ``sb3``: the share of SB3 PPO's ``learn`` wall-clock spent in ``EncircleVecEnv.step_wait``;
- ``render``: ``rgb_array`` frames/s of the ParallelEnv, and ``benchmarks/bench_render.py``.

Each rate is the best of ``--repeat`` timed runs of at least ``--seconds`` each, the least
disturbed by other load (this machine is shared); alternatives compared in a ratio are timed in
alternation, so that a burst of load hits them alike. No figure is asserted anywhere. A final
table checks the project's targets.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import numpy_baseline as nb  # noqa: E402 - lives next to this script
from cargo_bench import build_bench  # noqa: E402

DT = 0.01
GRID = [(1, 6), (64, 6), (1024, 6), (256, 20)]
PARALLEL_N = [4, 6, 8, 16]
SECTIONS = ["rust", "grid", "parallel", "sb3", "render"]

Chunk = Callable[[], int]  # does some work, returns its units (agent-steps, env-steps, frames)
Measure = Callable[[], float]  # one timed run, returns a rate


# ------------------------------------------------------------------------------------------------
# Measuring
# ------------------------------------------------------------------------------------------------


def timed(chunk: Chunk, seconds: float) -> Measure:
    """One timed run of ``chunk`` (called until ``seconds`` have passed) as a measure."""

    def measure() -> float:
        start, units = time.perf_counter(), 0
        while time.perf_counter() - start < seconds:
            units += chunk()
        return units / (time.perf_counter() - start)

    chunk()  # warm-up
    return measure


def compare(alternatives: dict[str, Measure], repeat: int) -> dict[str, float]:
    """Best rate of each alternative over ``repeat`` runs; the runs alternate between the
    alternatives (round-robin), so that a burst of load hits them alike."""
    best = dict.fromkeys(alternatives, 0.0)
    for _ in range(repeat):
        for name, measure in alternatives.items():
            best[name] = max(best[name], measure())
    return best


def fmt_rate(x: float | None) -> str:
    """A rate with an SI suffix: 12.3M, 456k, 789."""
    if x is None or not math.isfinite(x):
        return "n/a"
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:.3g}{suffix}"
    return f"{x:.3g}"


def fmt_ratio(a: float | None, b: float | None) -> str:
    if not a or not b:
        return "n/a"
    return f"{a / b:.2f}x" if a / b < 10 else f"{a / b:.0f}x"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown pipe table, columns padded."""
    widths = [max(len(str(r[k])) for r in [header, *rows]) for k in range(len(header))]
    lines = [
        "| " + " | ".join(str(c).rjust(w) for c, w in zip(r, widths, strict=True)) + " |"
        for r in rows
    ]
    head = "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)) + " |"
    rule = "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"
    return "\n".join([head, rule, *lines])


def section(title: str) -> None:
    print(f"\n## {title}\n", flush=True)


# ------------------------------------------------------------------------------------------------
# Machine
# ------------------------------------------------------------------------------------------------


def version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def command_output(cmd: list[str]) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unavailable"


def machine() -> dict[str, Any]:
    """nproc, CPU model, OS and the versions of everything measured."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "os": platform.platform(),
        "python": platform.python_version(),
        "rustc": command_output(["rustc", "--version"]),
        "commit": command_output(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"]),
        "load_average": os.getloadavg(),
        "versions": {
            p: version(p)
            for p in [
                "encircle",
                "numpy",
                "gymnasium",
                "pettingzoo",
                "mpe2",
                "stable_baselines3",
                "torch",
                "matplotlib",
            ]
        },
    }


# ------------------------------------------------------------------------------------------------
# Pure Rust
# ------------------------------------------------------------------------------------------------


def rust_lines(exe: Path, flags: list[str]) -> list[dict[str, Any]]:
    """Runs the bench binary with ``flags`` and returns its JSON lines."""
    proc = subprocess.run([str(exe), *flags], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{exe.name} {shlex.join(flags)} failed: {proc.stderr[-2000:]}")
    return [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]


def rust_batch(
    exe: Path, envs: int, n: int, threads: int, substeps: int, seconds: float
) -> Measure:
    """One timed run of ``BatchSim::step(None, substeps)`` in the bench binary, as a measure."""
    flags = ["--batch", str(envs), str(n), str(threads), str(substeps)]
    flags += ["--seconds", str(seconds), "--repeat", "1"]
    return lambda: rust_lines(exe, flags)[0]["agent_steps_per_s"]


def run_rust(args: argparse.Namespace, exe: Path) -> dict[str, Any]:
    """The bench binary's ``--agent-steps`` mode (all but the (E, n) grid, which the ``grid``
    section interleaves with Python); returns its parsed lines."""
    flags = ["--agent-steps", "--only", "kernel,query,crossover,swarm,scale"]
    flags += ["--quick"] if args.quick else []
    flags += ["--seconds", str(args.seconds), "--repeat", str(args.repeat)]
    cmd = ["cargo", "bench", "-p", "encircle-core", "--bench", "step", "--", *flags]
    print("$", shlex.join(cmd), flush=True)
    start = time.perf_counter()
    lines = rust_lines(exe, flags)
    print(f"({time.perf_counter() - start:.0f} s)")
    out: dict[str, Any] = {"command": shlex.join(cmd), "kernel": {}, "query": {}}
    out["swarm"], out["crossover"], out["scale"] = [], {}, []
    for x in lines:
        if x["kind"] == "config":
            out["config"] = x
        elif x["kind"] == "kernel":
            out["kernel"][x["n"]] = x
        elif x["kind"] == "query":
            out["query"][(x["n"], x["search"])] = x["queries_per_s"]
        elif x["kind"] == "swarm":
            out["swarm"].append(x)
        elif x["kind"] == "crossover":
            out["crossover"][x["n"]] = x
        elif x["kind"] == "scale":
            out["scale"].append(x)
    return out


def print_rust(rust: dict[str, Any]) -> None:
    section("Pure-Rust engine: where a step's time goes, and the neighbour search")
    if rust["kernel"]:
        print("One environment, one thread: the bare law + arc (geometry, Algorithm 1, law, arc;")
        print("no metrics, no closest-approach pass) against the full step, agent-steps/s.\n")
        rows = []
        for n, k in sorted(rust["kernel"].items()):
            kern, full = k["kernel_agent_steps_per_s"], k["step_agent_steps_per_s"]
            share = 1.0 - full / kern
            rows.append([str(n), fmt_rate(kern), fmt_rate(full), f"{100 * share:.0f}%"])
        print(table(["n", "law + arc", "full step", "time outside law + arc"], rows))
    if rust["query"]:
        print("\nNearest-colliding query (rebuild + Algorithm 1 for every pursuer), pursuers/s:\n")
        rows = []
        for n in sorted({n for n, _ in rust["query"]}):
            brute, grid = rust["query"].get((n, "brute")), rust["query"].get((n, "grid"))
            rows.append([str(n), fmt_rate(brute), fmt_rate(grid), fmt_ratio(grid, brute)])
        print(table(["n", "brute force", "grid", "grid / brute"], rows))
    if rust["crossover"]:
        print(
            "\nFull step, one environment, whole episodes: brute force against grid for small n\n"
            "(SearchMethod::Auto uses brute force up to 16 pursuers), agent-steps/s:\n"
        )
        rows = []
        for n, x in sorted(rust["crossover"].items()):
            brute, grid = x["brute_agent_steps_per_s"], x["grid_agent_steps_per_s"]
            rows.append([str(n), fmt_rate(brute), fmt_rate(grid), fmt_ratio(grid, brute)])
        print(table(["n", "brute force", "grid", "grid / brute"], rows))
    if rust["scale"]:
        print(
            "\nOne environment at the density of the 100-pursuer annulus, grid, one thread:\n"
            "time per physics step and the memory the environment holds (resident set growth).\n"
        )
        rows = []
        for x in rust["scale"]:
            per_agent = 1e9 * x["seconds_per_step"] / x["n"]
            mib = x["resident_bytes"] / 2**20
            rows.append(
                [
                    f"{x['n']:,}",
                    f"{1e3 * x['seconds_per_step']:.2f} ms",
                    f"{per_agent:.0f} ns",
                    f"{mib:.1f} MiB",
                    f"{x['resident_bytes'] / x['n']:.0f} B",
                ]
            )
        print(table(["n", "per step", "per agent-step", "memory", "per pursuer"], rows))


def print_swarm(rust: dict[str, Any], plot: Path | None) -> dict[int, dict[str, float]]:
    """The swarm table (ns per agent-step) and the PNG; returns {n: {series: ns}}."""
    section("Large swarms: one environment, one thread, ns per agent-step (lower is better)")
    series: dict[int, dict[str, float]] = {}
    for x in rust["swarm"]:
        key = x["search"] if x["layout"] == "annulus" else "constant-density"
        series.setdefault(x["n"], {})[key] = 1e9 / x["agent_steps_per_s"]
    base = series.get(10, {}).get("auto")
    rows = []
    for n, s in sorted(series.items()):
        rows.append(
            [
                str(n),
                f"{s.get('auto', math.nan):.0f}",
                f"{s.get('grid', math.nan):.0f}",
                f"{s.get('brute', math.nan):.0f}",
                fmt_ratio(s.get("brute"), s.get("grid")),
                fmt_ratio(s.get("auto"), base),
                f"{s.get('constant-density', math.nan):.0f}",
            ]
        )
    print(
        "random-annulus (200-700 m, so density grows with n); the first 1 s of episodes.\n"
        "`constant density`: the annulus widened so the density stays that of n = 100.\n"
    )
    print(
        table(
            [
                "n",
                "auto",
                "grid",
                "brute",
                "brute / grid",
                "auto / auto(n=10)",
                "constant density (auto)",
            ],
            rows,
        )
    )
    if plot is not None and series:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
        ns = sorted(series)
        styles = {
            "auto": ("auto (brute <= 32 < grid)", "o-"),
            "grid": ("grid", "s--"),
            "brute": ("brute force", "^:"),
            "constant-density": ("auto, constant density", "d-."),
        }
        for key, (label, style) in styles.items():
            pts = [(n, series[n][key]) for n in ns if key in series[n]]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, style, label=label)
        base_ns = series.get(10, {}).get("auto")
        if base_ns:
            ax.axhline(
                2 * base_ns, color="0.5", lw=0.8, ls="--", label="target: 2 x auto at n = 10"
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("pursuers n (one environment)")
        ax.set_ylabel("ns per agent-step (one thread)")
        ax.set_title("encircle swarm scaling (random-annulus, law + step + metrics)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(plot)
        plt.close(fig)
        print(f"\nplot: {plot.relative_to(ROOT) if plot.is_relative_to(ROOT) else plot}")
    return series


# ------------------------------------------------------------------------------------------------
# Python batched API and NumPy
# ------------------------------------------------------------------------------------------------


def batch_env_chunk(
    envs: int, n: int, threads: int, decision_dt: float, metrics: str = "full"
) -> Chunk:
    """``BatchEnv.step(None)`` (analytic law) calls; returns agent-physics-steps done."""
    import encircle

    env = encircle.BatchEnv(
        envs,
        n_pursuers=n,
        dt=DT,
        decision_dt=decision_dt,
        threads=threads,
        control="analytic",
        on_collision="penalize",  # constant work: nobody leaves the simulation
        metrics=metrics,
    )
    env.reset(seed=0)
    substeps = round(decision_dt / DT)
    calls = max(1, 20_000 // (envs * n * substeps))
    units = calls * envs * n * substeps

    def chunk() -> int:
        for _ in range(calls):
            env.step(None)
        return units

    return chunk


def numpy_chunk(envs: int, n: int) -> Chunk:
    p = nb.Params()
    state = {"s": nb.random_annulus(envs, n)}
    target = np.zeros((envs, 2))
    calls = max(1, 2_000 // (envs * n))

    def chunk() -> int:
        for _ in range(calls):
            state["s"], _, _ = nb.step(state["s"], target, p, DT)
        return calls * envs * n

    return chunk


def run_grid(args: argparse.Namespace, exe: Path) -> dict[tuple[int, int], dict[str, float]]:
    """The (E, n) grid: the Rust bench binary, BatchEnv and NumPy, timed in alternation."""
    section("(E, n) grid: Rust engine, Python BatchEnv and NumPy, timed in alternation")
    print(
        "Rust: BatchSim::step(None, s) in the bench binary, s = 1 or 25 physics steps per call.\n"
        "BatchEnv: analytic law, actions None, on_collision='penalize'; agent-steps count\n"
        "physics steps (decision_dt = dt: 1 per call; 0.25 s: 25 per call); observations,\n"
        "rewards and numpy buffers are produced at every call.\n"
        "NumPy: benchmarks/numpy_baseline.py `step` (law + arc only, no metrics).\n"
        "1T: one thread; all: every core (rayon).\n",
        flush=True,
    )
    out = {}
    sec = args.seconds
    for envs, n in GRID:
        alts = {
            "rust_1": rust_batch(exe, envs, n, 1, 1, sec),
            "rust_all": rust_batch(exe, envs, n, 0, 1, sec),
            "dt_1": timed(batch_env_chunk(envs, n, 1, DT), sec),
            "dt_all": timed(batch_env_chunk(envs, n, 0, DT), sec),
            "rust25_1": rust_batch(exe, envs, n, 1, 25, sec),
            "rust25_all": rust_batch(exe, envs, n, 0, 25, sec),
            "025_1": timed(batch_env_chunk(envs, n, 1, 0.25), sec),
            "025_all": timed(batch_env_chunk(envs, n, 0, 0.25), sec),
            "025_1_light": timed(batch_env_chunk(envs, n, 1, 0.25, "light"), sec),
            "numpy": timed(numpy_chunk(envs, n), sec),
        }
        out[(envs, n)] = compare(alts, args.repeat)
        rates = ", ".join(f"{k} {fmt_rate(v)}" for k, v in out[(envs, n)].items())
        print(f"  {envs} x {n}: {rates}", flush=True)
    return out


def print_grid(grid: dict[tuple[int, int], dict[str, float]]) -> None:
    print("\nagent-steps/s:\n")
    cols = [
        ("Rust 1T", "rust_1"),
        ("Rust all", "rust_all"),
        ("BatchEnv dt 1T", "dt_1"),
        ("BatchEnv dt all", "dt_all"),
        ("Rust x25 1T", "rust25_1"),
        ("Rust x25 all", "rust25_all"),
        ("BatchEnv 0.25 1T", "025_1"),
        ("BatchEnv 0.25 all", "025_all"),
        ("BatchEnv 0.25 1T light", "025_1_light"),
        ("NumPy", "numpy"),
    ]
    rows = [[f"{e} x {n}"] + [fmt_rate(grid[(e, n)].get(key)) for _, key in cols] for e, n in grid]
    print(table(["E x n"] + [c for c, _ in cols], rows))
    print("\nRatios (> 1: the first is faster):\n")
    pairs = [
        ("Rust 1T / NumPy", "rust_1", "numpy"),
        ("Rust all / NumPy", "rust_all", "numpy"),
        ("Rust / BatchEnv dt, 1T", "rust_1", "dt_1"),
        ("all", "rust_all", "dt_all"),
        ("Rust x25 / BatchEnv 0.25, 1T", "rust25_1", "025_1"),
        ("all", "rust25_all", "025_all"),
        ("Rust all / 1T", "rust_all", "rust_1"),
        ("BatchEnv dt 1T / NumPy", "dt_1", "numpy"),
    ]
    rows = [
        [f"{e} x {n}"] + [fmt_ratio(grid[(e, n)].get(a), grid[(e, n)].get(b)) for _, a, b in pairs]
        for e, n in grid
    ]
    print(table(["E x n"] + [p for p, _, _ in pairs], rows))


# ------------------------------------------------------------------------------------------------
# PettingZoo: encircle ParallelEnv, MPE2 and the dict-API floor
# ------------------------------------------------------------------------------------------------


def floor_env(n: int, obs_dim: int = 28) -> Any:
    """A PettingZoo ParallelEnv with no physics: it only builds the five per-agent dicts."""
    from gymnasium import spaces
    from pettingzoo import ParallelEnv

    class FloorEnv(ParallelEnv):
        """The floor of the dict API: obs copies, rewards, flags and empty infos, nothing else."""

        metadata = {"name": "floor_v0"}  # noqa: RUF012 - PettingZoo reads the class attribute

        def __init__(self) -> None:
            self.possible_agents = [f"agent_{i}" for i in range(n)]
            self.agents = []
            self._obs = np.zeros((n, obs_dim), np.float32)
            self._space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
            self._action = spaces.Box(-1.0, 1.0, (1,), np.float32)

        def observation_space(self, agent: str) -> Any:
            return self._space

        def action_space(self, agent: str) -> Any:
            return self._action

        def reset(self, seed: int | None = None, options: dict | None = None) -> tuple:
            self.agents = list(self.possible_agents)
            return {a: self._obs[i].copy() for i, a in enumerate(self.agents)}, {
                a: {} for a in self.agents
            }

        def step(self, actions: dict) -> tuple:
            obs = self._obs
            agents = self.agents
            return (
                {a: obs[i].copy() for i, a in enumerate(agents)},
                dict.fromkeys(agents, 0.0),
                dict.fromkeys(agents, False),
                dict.fromkeys(agents, False),
                {a: {} for a in agents},
            )

    return FloorEnv()


def parallel_chunk(env: Any, low: float, shape: tuple[int, ...], steps: int = 200) -> Chunk:
    """``env.step`` with pre-generated random actions for ``steps`` steps; resets included."""
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    pool = [
        {a: rng.uniform(low, 1.0, shape).astype(np.float32) for a in env.possible_agents}
        for _ in range(64)
    ]

    def chunk() -> int:
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step(pool[k % 64])
        return steps

    return chunk


def run_parallel(args: argparse.Namespace) -> dict[int, dict[str, float]]:
    section("PettingZoo parallel API, one environment, env-steps/s")
    import encircle

    try:
        from mpe2 import simple_formation_v1
    except ImportError:
        simple_formation_v1 = None
        print("mpe2 is not installed (`pip install mpe2`): its column is n/a")
    print(
        "encircle: encircle_v1.parallel_env(control='residual', on_collision='penalize'),\n"
        "random actions in [-1, 1]; `dt`: decision_dt = dt = 0.01 s (one physics step per\n"
        "env-step), `0.25`: 25 physics steps per env-step. MPE2 simple_formation_v1:\n"
        "continuous actions, max_cycles 25, resets included. floor: no physics, five dicts.\n",
        flush=True,
    )
    out = {}
    for n in PARALLEL_N:
        alts = {}
        for label, ddt in (("encircle_dt", DT), ("encircle_025", 0.25)):
            env = encircle.encircle_v1.parallel_env(
                n_pursuers=n, decision_dt=ddt, control="residual", on_collision="penalize"
            )
            alts[label] = timed(parallel_chunk(env, -1.0, (1,)), args.seconds)
        if simple_formation_v1 is not None:
            mpe = simple_formation_v1.parallel_env(N=n, continuous_actions=True)
            alts["mpe2"] = timed(parallel_chunk(mpe, 0.0, (5,)), args.seconds)
        alts["floor"] = timed(parallel_chunk(floor_env(n), -1.0, (1,)), args.seconds)
        out[n] = compare(alts, args.repeat)
        print(f"  n = {n}: " + ", ".join(f"{k} {fmt_rate(v)}" for k, v in out[n].items()))
    rows = []
    for n, r in out.items():
        rows.append(
            [
                str(n),
                fmt_rate(r.get("encircle_dt")),
                fmt_rate(r.get("encircle_025")),
                fmt_rate(r.get("mpe2")),
                fmt_rate(r.get("floor")),
                fmt_ratio(r.get("encircle_dt"), r.get("mpe2")),
                fmt_ratio(r.get("encircle_025"), r.get("mpe2")),
                f"{100 * r['encircle_dt'] / r['floor']:.0f}%",
            ]
        )
    print()
    print(
        table(
            [
                "n",
                "encircle dt",
                "encircle 0.25",
                "MPE2 formation",
                "dict floor",
                "encircle dt / MPE2",
                "encircle 0.25 / MPE2",
                "encircle dt / floor",
            ],
            rows,
        )
    )
    return out


# ------------------------------------------------------------------------------------------------
# SB3 PPO
# ------------------------------------------------------------------------------------------------


def run_sb3(args: argparse.Namespace) -> dict[str, Any]:
    """PPO ``learn`` over ``EncircleVecEnv`` with the environment's step_wait timed, once with
    torch and the engine on every core (the defaults) and once with each on one thread
    (``torch.set_num_threads(1)``, ``threads=1``), which keeps them from contending."""
    section("SB3 PPO: share of learn() wall-clock spent in the environment")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from encircle.sb3 import EncircleVecEnv

    class TimedVecEnv(EncircleVecEnv):
        """EncircleVecEnv that adds up the wall time of its step_wait and reset."""

        env_seconds = 0.0
        steps = 0

        def step_wait(self) -> Any:
            start = time.perf_counter()
            out = super().step_wait()
            self.env_seconds += time.perf_counter() - start
            self.steps += 1
            return out

        def reset(self) -> Any:
            start = time.perf_counter()
            out = super().reset()
            self.env_seconds += time.perf_counter() - start
            return out

    num_envs, n_steps, rollouts = (4, 32, 2) if args.quick else (16, 128, 3)
    batch_size = min(2048, num_envs * 6 * n_steps)
    print(
        f"EncircleVecEnv({num_envs}, n_pursuers=6, control='residual', decision_dt=0.25): "
        f"{num_envs * 6} slots; PPO n_steps={n_steps}, batch {batch_size}, 5 epochs, 64x64 MLP\n"
        f"{rollouts} rollouts (a small fixed setting; benchmarks/training_throughput.py times\n"
        "encircle train at its shipped defaults, split into env, inference and update)\n"
    )
    out: dict[str, Any] = {}
    rows = []
    torch_default = torch.get_num_threads()
    for threads in (0, 1):
        torch.set_num_threads(torch_default if threads == 0 else 1)
        inner = TimedVecEnv(num_envs, n_pursuers=6, control="residual", threads=threads)
        venv = VecMonitor(inner)
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=5,
            policy_kwargs={"log_std_init": -1.5, "net_arch": [64, 64]},
            device="cpu",
            seed=0,
            verbose=0,
        )
        total = rollouts * venv.num_envs * n_steps
        start = time.perf_counter()
        model.learn(total_timesteps=total)
        wall = time.perf_counter() - start
        share = inner.env_seconds / wall
        out[threads] = {"wall": wall, "env": inner.env_seconds, "share": share, "steps": total}
        rows.append(
            [
                f"{torch.get_num_threads()}",
                "all" if threads == 0 else str(threads),
                f"{total}",
                f"{wall:.2f}",
                f"{inner.env_seconds:.3f}",
                f"{100 * share:.1f}%",
                fmt_rate(total / wall),
                fmt_rate(inner.steps * venv.num_envs / inner.env_seconds),
            ]
        )
    torch.set_num_threads(torch_default)
    print(
        table(
            [
                "torch threads",
                "engine threads",
                "agent-steps",
                "learn() s",
                "step_wait + reset s",
                "env share",
                "training agent-steps/s",
                "env alone agent-steps/s",
            ],
            rows,
        )
    )
    return out


# ------------------------------------------------------------------------------------------------
# Rendering
# ------------------------------------------------------------------------------------------------


def run_render(args: argparse.Namespace) -> dict[int, dict[str, float]]:
    section("rgb_array rendering, frames/s (700 x 700 RGB)")
    import encircle

    out = {}
    for n in (6, 20):
        env = encircle.encircle_v1.parallel_env(
            n_pursuers=n, control="analytic", render_mode="rgb_array", on_collision="penalize"
        )
        env.reset(seed=0)
        assert env.render().shape == (700, 700, 3)

        def render(env: Any = env) -> int:
            for _ in range(20):
                env.render()
            return 20

        def step_render(env: Any = env) -> int:
            for _ in range(20):
                if not env.agents:
                    env.reset()
                env.step({})
                env.render()
            return 20

        alts = {
            "render": timed(render, args.seconds),
            "step_render": timed(step_render, args.seconds),
        }
        out[n] = compare(alts, args.repeat)
    rows = [[str(n), fmt_rate(r["render"]), fmt_rate(r["step_render"])] for n, r in out.items()]
    print(table(["n", "ParallelEnv.render()", "step + render"], rows))
    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_render.py")]
    cmd += ["--frames", "200", "--mpl-frames", "20", "--repeat", "1"] if args.quick else []
    cmd += [] if args.quick else ["--frames", "1500", "--mpl-frames", "100", "--repeat", "3"]
    print(f"\n$ {shlex.join(cmd)}\n")
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    print("    " + "\n    ".join((proc.stdout + proc.stderr[-2000:]).strip().splitlines()))
    return out


# ------------------------------------------------------------------------------------------------
# Targets
# ------------------------------------------------------------------------------------------------


def print_targets(res: dict[str, Any]) -> None:
    section("Targets")
    rows: list[list[str]] = []

    def add(name: str, value: float | None, goal: float, text: str, higher: bool = True) -> None:
        if value is None:
            rows.append([name, text, "n/a", "not measured"])
            return
        met = value >= goal if higher else value <= goal
        by = value / goal if higher else goal / value
        verdict = "met" if met else f"missed: {by:.2f} of the goal"
        rows.append([name, text, f"{value:.3g}", verdict])

    grid = res.get("grid", {})

    def ratio(a: float | None, b: float | None) -> float | None:
        return a / b if a and b else None

    # The performance issue's table first, then the earlier targets that still stand.
    for key, label, goal in (("025_1", "", 15), ("025_1_light", ', metrics="light"', 25)):
        for e in (1, 1024):
            v = grid.get((e, 6), {}).get(key)
            add(
                f"BatchEnv 1 thread, {e} x 6, 25 physics steps per call{label} >= {goal}M "
                "agent-steps/s",
                v and v / 1e6,
                goal,
                "M agent-steps/s",
            )
    g = grid.get((1024, 6), {})
    add(
        "BatchEnv 1024 x 6, one step per call: all threads / one thread >= 2",
        ratio(g.get("dt_all"), g.get("dt_1")),
        2.0,
        "ratio",
    )
    add(
        "BatchEnv 1024 x 6, one step per call, 1 thread: Rust / BatchEnv <= 1.3",
        ratio(g.get("rust_1"), g.get("dt_1")),
        1.3,
        "ratio",
        higher=False,
    )
    add(
        "BatchEnv 1024 x 6, one step per call, all threads: BatchEnv / NumPy >= 5",
        ratio(g.get("dt_all"), g.get("numpy")),
        5.0,
        "ratio",
    )
    par = res.get("parallel", {}).get(6, {})
    add("ParallelEnv n = 6, dt >= 100k env-steps/s", par.get("encircle_dt"), 1e5, "env-steps/s")
    add(
        "ParallelEnv n = 6, dt >= 10x MPE2 simple_formation n = 6",
        ratio(par.get("encircle_dt"), par.get("mpe2")),
        10,
        "ratio",
    )
    add(
        "Rust (1 thread) / NumPy at 1 x 6 >= 100",
        ratio(grid.get((1, 6), {}).get("rust_1"), grid.get((1, 6), {}).get("numpy")),
        100,
        "ratio",
    )
    swarm = res.get("swarm", {})
    a10, a1000 = swarm.get(10, {}).get("auto"), swarm.get(1000, {}).get("auto")
    add(
        "cost per agent-step n = 1000 / n = 10 <= 2",
        a1000 / a10 if a10 and a1000 else None,
        2.0,
        "ratio",
        higher=False,
    )
    for threads, label in ((0, "torch, engine on all cores"), (1, "torch, engine 1 thread each")):
        sb3 = res.get("sb3", {}).get(threads)
        add(
            f"env share of SB3 PPO wall-clock < 10% ({label})",
            sb3 and 100 * sb3["share"],
            10,
            "%",
            higher=False,
        )
    render = res.get("render", {}).get(6, {}).get("render")
    add("rgb_array n = 6 >= 1000 frames/s", render, 1000, "frames/s")
    print(table(["target", "unit", "measured", "verdict"], rows))


# ------------------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="short runs: a smoke test")
    parser.add_argument("--seconds", type=float, help="length of one timed run (default 0.5)")
    parser.add_argument("--repeat", type=int, help="timed runs per figure; the best is kept")
    parser.add_argument("--only", help=f"comma-separated sections of {','.join(SECTIONS)}")
    parser.add_argument(
        "--plot",
        type=Path,
        help="PNG of the swarm scaling (default benchmarks/swarm_scaling.png; none with --quick)",
    )
    parser.add_argument("--json", type=Path, help="also write every figure to this JSON file")
    args = parser.parse_args()
    args.seconds = args.seconds or (0.1 if args.quick else 0.5)
    args.repeat = args.repeat or (1 if args.quick else 5)
    only = set(args.only.split(",")) if args.only else set(SECTIONS)
    unknown = only - set(SECTIONS)
    if unknown:
        parser.error(f"unknown sections {sorted(unknown)}; choose from {SECTIONS}")
    if args.plot is None and not args.quick:
        args.plot = ROOT / "benchmarks" / "swarm_scaling.png"

    started = time.perf_counter()
    info = machine()
    print("# encircle benchmarks\n")
    print("command:", shlex.join([sys.executable, *sys.argv]))
    print(f"machine: {info['nproc']} CPUs, {info['cpu']}, {info['os']}")
    print(f"python {info['python']}, {info['rustc']}, commit {info['commit']}")
    print("versions:", ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    print("load average at start: " + ", ".join(f"{x:.2f}" for x in info["load_average"]))
    print(f"timing: best of {args.repeat} runs of >= {args.seconds} s each")

    res: dict[str, Any] = {"machine": info}
    if "rust" in only or "grid" in only:
        section("Building the Rust bench binary")
        try:
            exe = build_bench("step")
        except (OSError, RuntimeError) as err:
            print(f"skipping the rust and grid sections: {err}")
            only -= {"rust", "grid"}
    if "grid" in only:
        res["grid"] = run_grid(args, exe)
        print_grid(res["grid"])
    if "rust" in only:
        res["rust"] = run_rust(args, exe)
        print_rust(res["rust"])
        res["swarm"] = print_swarm(res["rust"], args.plot)
    if "parallel" in only:
        res["parallel"] = run_parallel(args)
    if "sb3" in only:
        res["sb3"] = run_sb3(args)
    if "render" in only:
        res["render"] = run_render(args)
    print_targets(res)
    print(
        f"\nload average at end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}; "
        f"total {time.perf_counter() - started:.0f} s"
    )
    if args.json is not None:

        def keys(x: Any) -> Any:
            if isinstance(x, dict):
                return {
                    "x".join(map(str, k)) if isinstance(k, tuple) else str(k): keys(v)
                    for k, v in x.items()
                }
            if isinstance(x, list | tuple):
                return [keys(v) for v in x]
            return x

        args.json.write_text(json.dumps(keys(res), indent=1))


if __name__ == "__main__":
    main()
