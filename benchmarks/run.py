"""Every encircle benchmark in one run, side by side and as ratios (the tables of BENCHMARKS.md).

    python benchmarks/run.py                 # everything, about 5-8 minutes on 2 cores
    python benchmarks/run.py --quick         # smoke run, about 2 minutes (mostly the Rust build)
    python benchmarks/run.py --only python,parallel --seconds 1

Sections (``--only`` takes a comma-separated subset):

- ``rust``: ``cargo bench -p encircle-core --bench step -- --agent-steps``, the pure-Rust
  batched engine (law + step) for (E, n) in {(1, 6), (64, 6), (1024, 6), (256, 20)} at one thread
  and all threads, the bare law + arc against the full step, the nearest-colliding query (brute
  force against grid) and the swarm scaling (one environment, n = 10 ... 4000, each search
  method), parsed from its JSON lines;
- ``python``: the same grid through ``encircle.BatchEnv`` (one physics step per decision, and
  decision_dt = 0.25 s, i.e. 25 physics steps per call), with the NumPy baseline of
  ``benchmarks/numpy_baseline.py`` measured round-robin with it;
- ``parallel``: env-steps/s of the PettingZoo ParallelEnv (``encircle_v0.parallel_env``) for
  n = 4, 6, 8, 16 at decision_dt = dt and 0.25 s, against MPE2 ``simple_formation_v1`` and a
  PettingZoo ParallelEnv with no physics at all (the floor of the dict API), round-robin;
- ``sb3``: the share of SB3 PPO's ``learn`` wall-clock spent in ``EncircleVecEnv.step_wait``;
- ``render``: ``rgb_array`` frames/s of the ParallelEnv, and ``benchmarks/bench_render.py``.

Each rate is the best of ``--repeat`` timed runs of at least ``--seconds`` each, the least
disturbed by other load (this machine is shared); alternatives compared in a ratio are timed in
alternation, so that a burst of load hits them alike. No figure is asserted anywhere.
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

DT = 0.01
GRID = [(1, 6), (64, 6), (1024, 6), (256, 20)]
PARALLEL_N = [4, 6, 8, 16]
SECTIONS = ["rust", "python", "parallel", "sb3", "render"]

Chunk = Callable[[], int]


# ------------------------------------------------------------------------------------------------
# Measuring
# ------------------------------------------------------------------------------------------------


def compare(alternatives: dict[str, Chunk], seconds: float, repeat: int) -> dict[str, float]:
    """Best units/s of each alternative; each ``chunk()`` does some work and returns its units.
    The timed runs alternate between the alternatives (round-robin), ``repeat`` runs each."""
    for chunk in alternatives.values():
        chunk()  # warm-up
    best = dict.fromkeys(alternatives, 0.0)
    for _ in range(repeat):
        for name, chunk in alternatives.items():
            start, units = time.perf_counter(), 0
            while time.perf_counter() - start < seconds:
                units += chunk()
            best[name] = max(best[name], units / (time.perf_counter() - start))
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


def run_rust(args: argparse.Namespace) -> dict[str, Any]:
    """Builds and runs the bench binary's ``--agent-steps`` mode; returns its parsed lines."""
    cmd = ["cargo", "bench", "-p", "encircle-core", "--bench", "step", "--", "--agent-steps"]
    if args.quick:
        cmd.append("--quick")
    else:
        cmd += ["--seconds", str(args.seconds), "--repeat", str(args.repeat)]
    print("$", shlex.join(cmd), flush=True)
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stderr[-3000:])
        raise RuntimeError(f"{shlex.join(cmd)} failed with status {proc.returncode}")
    lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
    print(f"(build + run {time.perf_counter() - start:.0f} s)")
    out: dict[str, Any] = {"command": shlex.join(cmd), "batch": {}, "kernel": {}, "query": {}}
    out["swarm"], out["crossover"] = [], {}
    for x in lines:
        if x["kind"] == "config":
            out["config"] = x
        elif x["kind"] == "batch":
            out["batch"][(x["envs"], x["n"], x["threads"])] = x["agent_steps_per_s"]
        elif x["kind"] == "kernel":
            out["kernel"][x["n"]] = x
        elif x["kind"] == "query":
            out["query"][(x["n"], x["search"])] = x["queries_per_s"]
        elif x["kind"] == "swarm":
            out["swarm"].append(x)
        elif x["kind"] == "crossover":
            out["crossover"][x["n"]] = x
    return out


def print_rust(rust: dict[str, Any]) -> None:
    section("Pure-Rust batched engine (BatchSim::step, law + exact arc + metrics), agent-steps/s")
    threads_all = rust.get("config", {}).get("threads_all", "?")
    rows = []
    for e, n in GRID:
        one, all_ = rust["batch"].get((e, n, 1)), rust["batch"].get((e, n, 0))
        rows.append([f"{e} x {n}", fmt_rate(one), fmt_rate(all_), fmt_ratio(all_, one)])
    print(table(["E x n", "1 thread", f"all ({threads_all}) threads", "scaling"], rows))
    if rust["kernel"]:
        print("\nOne environment, one thread: the bare law + arc (geometry, Algorithm 1, law, arc;")
        print("no metrics, no closest-approach pass) against the full step.\n")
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
            "(SearchMethod::Auto uses brute force up to 32 pursuers), agent-steps/s:\n"
        )
        rows = []
        for n, x in sorted(rust["crossover"].items()):
            brute, grid = x["brute_agent_steps_per_s"], x["grid_agent_steps_per_s"]
            rows.append([str(n), fmt_rate(brute), fmt_rate(grid), fmt_ratio(grid, brute)])
        print(table(["n", "brute force", "grid", "grid / brute"], rows))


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


def batch_env_chunk(envs: int, n: int, threads: int, decision_dt: float) -> Chunk:
    """``BatchEnv.step(None)`` (analytic law) calls; returns agent-physics-steps done."""
    import encircle

    env = encircle.BatchEnv(
        envs,
        n_pursuers=n,
        dt=DT,
        decision_dt=decision_dt,
        threads=threads,
        on_collision="penalize",  # constant work: nobody leaves the simulation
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


def run_python(args: argparse.Namespace) -> dict[tuple[int, int], dict[str, float]]:
    section("Python batched API (encircle.BatchEnv) and the NumPy baseline, agent-steps/s")
    print(
        "BatchEnv: analytic law, actions None, on_collision='penalize'; agent-steps count physics\n"
        "steps (decision_dt = 0.25 s: 25 per call). Observations, rewards and numpy buffers are\n"
        "produced at every call. NumPy: benchmarks/numpy_baseline.py `step` (law + arc only).\n",
        flush=True,
    )
    out = {}
    for envs, n in GRID:
        alts = {
            "dt_1": batch_env_chunk(envs, n, 1, DT),
            "dt_all": batch_env_chunk(envs, n, 0, DT),
            "025_1": batch_env_chunk(envs, n, 1, 0.25),
            "025_all": batch_env_chunk(envs, n, 0, 0.25),
            "numpy": numpy_chunk(envs, n),
        }
        out[(envs, n)] = compare(alts, args.seconds, args.repeat)
        rates = ", ".join(f"{k} {fmt_rate(v)}" for k, v in out[(envs, n)].items())
        print(f"  {envs} x {n}: {rates}")
    return out


def print_grid(rust: dict[str, Any] | None, py: dict[tuple[int, int], dict[str, float]]) -> None:
    section("Side by side: (E, n) grid, agent-steps/s")
    r = (rust or {}).get("batch", {})
    rows = []
    for envs, n in GRID:
        p = py.get((envs, n), {})
        rows.append(
            [
                f"{envs} x {n}",
                fmt_rate(r.get((envs, n, 1))),
                fmt_rate(r.get((envs, n, 0))),
                fmt_rate(p.get("dt_1")),
                fmt_rate(p.get("dt_all")),
                fmt_rate(p.get("025_1")),
                fmt_rate(p.get("025_all")),
                fmt_rate(p.get("numpy")),
            ]
        )
    print(
        table(
            [
                "E x n",
                "Rust 1T",
                "Rust all",
                "BatchEnv dt 1T",
                "BatchEnv dt all",
                "BatchEnv 0.25 1T",
                "BatchEnv 0.25 all",
                "NumPy",
            ],
            rows,
        )
    )
    print("\nRatios (> 1: the first is faster):\n")
    rows = []
    for envs, n in GRID:
        p = py.get((envs, n), {})
        r1, ra = r.get((envs, n, 1)), r.get((envs, n, 0))
        rows.append(
            [
                f"{envs} x {n}",
                fmt_ratio(r1, p.get("numpy")),
                fmt_ratio(ra, p.get("numpy")),
                fmt_ratio(r1, p.get("dt_1")),
                fmt_ratio(ra, p.get("dt_all")),
                fmt_ratio(r1, p.get("025_1")),
                fmt_ratio(ra, p.get("025_all")),
                fmt_ratio(p.get("dt_1"), p.get("numpy")),
            ]
        )
    print(
        table(
            [
                "E x n",
                "Rust 1T / NumPy",
                "Rust all / NumPy",
                "Rust / BatchEnv dt (1T)",
                "(all)",
                "Rust / BatchEnv 0.25 (1T)",
                "(all)",
                "BatchEnv dt 1T / NumPy",
            ],
            rows,
        )
    )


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
        "encircle: encircle_v0.parallel_env(control='residual', on_collision='penalize'),\n"
        "random actions in [-1, 1]; `dt`: decision_dt = dt = 0.01 s (one physics step per\n"
        "env-step), `0.25`: 25 physics steps per env-step. MPE2 simple_formation_v1:\n"
        "continuous actions, max_cycles 25, resets included. floor: no physics, five dicts.\n",
        flush=True,
    )
    out = {}
    for n in PARALLEL_N:
        alts = {}
        for label, ddt in (("encircle_dt", DT), ("encircle_025", 0.25)):
            env = encircle.encircle_v0.parallel_env(
                n_pursuers=n, decision_dt=ddt, control="residual", on_collision="penalize"
            )
            alts[label] = parallel_chunk(env, -1.0, (1,))
        if simple_formation_v1 is not None:
            mpe = simple_formation_v1.parallel_env(N=n, continuous_actions=True)
            alts["mpe2"] = parallel_chunk(mpe, 0.0, (5,))
        alts["floor"] = parallel_chunk(floor_env(n), -1.0, (1,))
        out[n] = compare(alts, args.seconds, args.repeat)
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


def run_sb3(args: argparse.Namespace) -> dict[str, float]:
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
    inner = TimedVecEnv(num_envs, n_pursuers=6, control="residual")
    venv = VecMonitor(inner)
    # The project's training settings (encircle.training.build): 64x64 MLP, batch 2048, 5 epochs.
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=min(2048, venv.num_envs * n_steps),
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
    print(
        f"EncircleVecEnv({num_envs}, n_pursuers=6, control='residual', decision_dt=0.25): "
        f"{venv.num_envs} slots; PPO n_steps={n_steps}, batch "
        f"{min(2048, venv.num_envs * n_steps)}, 5 epochs, torch {torch.get_num_threads()} threads\n"
    )
    rows = [
        [
            f"{total}",
            f"{wall:.2f}",
            f"{inner.env_seconds:.3f}",
            f"{100 * share:.1f}%",
            fmt_rate(total / wall),
            fmt_rate(inner.steps * venv.num_envs / inner.env_seconds),
        ]
    ]
    print(
        table(
            [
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
    return {"wall": wall, "env": inner.env_seconds, "share": share, "steps": total}


# ------------------------------------------------------------------------------------------------
# Rendering
# ------------------------------------------------------------------------------------------------


def run_render(args: argparse.Namespace) -> dict[int, dict[str, float]]:
    section("rgb_array rendering, frames/s (700 x 700 RGB)")
    import encircle

    out = {}
    for n in (6, 20):
        env = encircle.encircle_v0.parallel_env(
            n_pursuers=n, render_mode="rgb_array", on_collision="penalize"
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

        out[n] = compare({"render": render, "step_render": step_render}, args.seconds, args.repeat)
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

    rust = res.get("rust", {}).get("batch", {})
    for e in (1, 64, 1024):
        v = rust.get((e, 6, 1))
        add(f"Rust 1 thread, {e} x 6 >= 10M agent-steps/s", v and v / 1e6, 10, "M agent-steps/s")
    py = res.get("python", {})
    for label, key, th in (("1 thread", "dt_1", 1), ("all threads", "dt_all", 0)):
        r, p = rust.get((1024, 6, th)), py.get((1024, 6), {}).get(key)
        add(
            f"Rust / BatchEnv at 1024 x 6 ({label}) <= 2",
            r / p if r and p else None,
            2.0,
            "ratio",
            higher=False,
        )
    par = res.get("parallel", {}).get(6, {})
    add("ParallelEnv n = 6, dt >= 50k env-steps/s", par.get("encircle_dt"), 5e4, "env-steps/s")
    mpe = par.get("mpe2")
    add(
        "ParallelEnv n = 6, dt >= 10x MPE2 simple_formation n = 6",
        par["encircle_dt"] / mpe if mpe and par.get("encircle_dt") else None,
        10,
        "ratio",
    )
    for (e, n), goal in (((1, 6), 100), ((1024, 6), 5)):
        numpy_rate = py.get((e, n), {}).get("numpy")
        for th, label in ((1, "1 thread"), (0, "all threads")):
            r = rust.get((e, n, th))
            add(
                f"Rust ({label}) / NumPy at {e} x {n} >= {goal}",
                r / numpy_rate if r and numpy_rate else None,
                goal,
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
    sb3 = res.get("sb3")
    add(
        "env share of SB3 PPO wall-clock < 10%",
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
    args.repeat = args.repeat or (1 if args.quick else 3)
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
    if "rust" in only:
        section("Building and running the Rust bench binary")
        res["rust"] = run_rust(args)
        print_rust(res["rust"])
        res["swarm"] = print_swarm(res["rust"], args.plot)
    if "python" in only:
        res["python"] = run_python(args)
    if "rust" in only or "python" in only:
        print_grid(res.get("rust"), res.get("python", {}))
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
