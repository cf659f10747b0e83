"""The BatchEnv rows of ``benchmarks/run.py``'s grid for two builds of encircle, side by side.

    python benchmarks/compare_builds.py --before ../old-checkout/python [--after python]

Each build runs in its own worker process (``PYTHONPATH`` = its ``python`` folder, so two
builds of ``encircle._native`` never meet in one interpreter); the timed runs alternate between
the two workers row by row, so that a burst of load on this shared machine hits both alike, and
the best of ``--repeat`` runs is kept (``run.py``'s rule). The table is agent-steps/s, one
thread, and the ratio after / before. Nothing is asserted: a refactor that should be neutral
shows ratios near 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# (envs, pursuers, decision_dt [s], metrics): run.py's BatchEnv rows at one thread.
ROWS = [
    (e, n, decision_dt, metrics)
    for (e, n) in [(1, 6), (64, 6), (1024, 6), (256, 20)]
    for decision_dt, metrics in [(0.01, "full"), (0.25, "full"), (0.25, "light")]
]


def worker(seconds: float) -> None:
    """Answers each row read from stdin with one timed rate on stdout."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from run import batch_env_chunk, timed

    measures = {}
    for line in sys.stdin:
        row = tuple(json.loads(line))
        if row not in measures:
            envs, n, decision_dt, metrics = row
            measures[row] = timed(batch_env_chunk(envs, n, 1, decision_dt, metrics), seconds)
        print(json.dumps(measures[row]()), flush=True)


def spawn(python_dir: Path, seconds: float) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(python_dir.resolve())}
    cmd = [sys.executable, __file__, "--worker", "--seconds", str(seconds)]
    return subprocess.Popen(cmd, env=env, text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)


def ask(proc: subprocess.Popen[str], row: tuple) -> float:
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps(row) + "\n")
    proc.stdin.flush()
    return float(json.loads(proc.stdout.readline()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, help="the python/ folder of the older build")
    parser.add_argument("--after", type=Path, default=ROOT / "python")
    parser.add_argument("--seconds", type=float, default=0.5, help="length of one timed run")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per figure")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args.seconds)
    if args.before is None:
        parser.error("--before is required")
    builds = {"before": spawn(args.before, args.seconds), "after": spawn(args.after, args.seconds)}
    print("| E x n | decision_dt [s] | metrics | before [agent-steps/s] | after | after / before |")
    print("|---|---|---|---|---|---|")
    for row in ROWS:
        best = dict.fromkeys(builds, 0.0)
        for _ in range(args.repeat):
            for name, proc in builds.items():
                best[name] = max(best[name], ask(proc, row))
        e, n, decision_dt, metrics = row
        ratio = best["after"] / best["before"]
        print(
            f"| {e} x {n} | {decision_dt} | {metrics} | {best['before']:.4g} | "
            f"{best['after']:.4g} | {ratio:.3f} |",
            flush=True,
        )
    for proc in builds.values():
        proc.communicate()


if __name__ == "__main__":
    main()
