"""Instruction counts per agent-step under callgrind, checked against a committed baseline.

    python benchmarks/instructions.py            # measure, compare, exit 1 on a rise over 5%
    python benchmarks/instructions.py --update   # measure and rewrite the baseline file

Wall-clock rates on a shared 2-core machine move by tens of percent from one minute to the next;
instruction counts of the same binary and input repeat exactly, so they are what CI can gate on.
Each workload of the bench binary ``crates/encircle-core/benches/instructions.rs`` is run under
``valgrind --tool=callgrind`` collecting only inside its ``measured`` function (set-up and
warm-up excluded), and the total is divided by the units the binary reports (agent-steps, or
pursuers queried). A count that rises by more than ``--tolerance`` (5%) over
``benchmarks/instructions.json`` fails; the baseline is changed only deliberately, with
``--update`` and the reason in the commit message. A count that falls by more than the tolerance
is reported, so that the baseline can be tightened.

Counts depend on the compiler (``rustc -V``, recorded in the baseline) and slightly on which
variants of libm's sin/cos/atan2 glibc picks for the CPU; the script names both when a check
fails.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from cargo_bench import build_bench  # noqa: E402 - lives next to this script

BASELINE = ROOT / "benchmarks" / "instructions.json"
TOLERANCE = 0.05


def count(exe: Path, workload: str) -> tuple[float, str]:
    """Instructions per unit of ``workload`` and the unit's name."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--collect-atstart=no",
            "--toggle-collect=*instructions::measured*",
            f"--callgrind-out-file={out}",
            str(exe),
            workload,
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            tail = proc.stderr[-2000:]
            raise RuntimeError(f"{workload}: valgrind failed ({proc.returncode}): {tail}")
        report = json.loads(proc.stdout.strip().splitlines()[-1])
        totals = re.search(r"^(?:summary|totals):\s+(\d+)", out.read_text(), re.MULTILINE)
        if totals is None or int(totals.group(1)) == 0:
            raise RuntimeError(f"{workload}: callgrind collected nothing (was `measured` inlined?)")
    return int(totals.group(1)) / report["units"], report["unit"]


def output(*cmd: str | Path) -> str:
    """The standard output of ``cmd``, which must succeed."""
    return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="rewrite the baseline file")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE, help="allowed rise (0.05)")
    parser.add_argument("--baseline", type=Path, default=BASELINE, help="baseline JSON file")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (Debian: apt-get install valgrind)", file=sys.stderr)
        return 1
    exe = build_bench("instructions")
    names = output(exe, "--list").split()
    measured = {}
    for name in names:
        per_unit, unit = count(exe, name)
        measured[name] = {"instructions": round(per_unit, 1), "per": unit}
    rustc = output("rustc", "-V")

    if args.update:
        data = {"rustc": rustc, "workloads": measured}
        tmp = args.baseline.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, args.baseline)
        for name, m in measured.items():
            print(f"{name:32s} {m['instructions']:12.1f} instructions per {m['per']}")
        print(f"wrote {args.baseline} ({rustc})")
        return 0

    base = json.loads(args.baseline.read_text())
    failed = []
    print(f"{'workload':32s} {'baseline':>12s} {'now':>12s} {'change':>8s}")
    for name, m in measured.items():
        old = base["workloads"].get(name)
        if old is None:
            print(f"{name:32s} {'-':>12s} {m['instructions']:12.1f}   (new: run --update)")
            failed.append(name)
            continue
        change = m["instructions"] / old["instructions"] - 1.0
        verdict = ""
        if change > args.tolerance:
            verdict = "  ROSE"
            failed.append(name)
        elif change < -args.tolerance:
            verdict = "  fell: tighten the baseline with --update"
        print(
            f"{name:32s} {old['instructions']:12.1f} {m['instructions']:12.1f} "
            f"{change:+8.1%}{verdict}"
        )
    if failed:
        print(
            f"instruction counts of {', '.join(failed)} rose over {args.tolerance:.0%} of "
            f"{args.baseline} (baseline built with {base['rustc']}, now {rustc}); "
            "if the rise is deliberate, rerun with --update and say why in the commit",
            file=sys.stderr,
        )
        return 1
    print(f"instruction counts within {args.tolerance:.0%} of the baseline ({rustc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
