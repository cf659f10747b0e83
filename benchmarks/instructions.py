"""Instruction counts per agent-step under callgrind, checked against a committed baseline.

    python benchmarks/instructions.py            # measure, compare, exit 1 on a rise over 5%
    python benchmarks/instructions.py --update   # measure and rewrite the baseline file

Wall-clock rates on a shared 2-core machine move by tens of percent from one minute to the next;
instruction counts of the same binary and input repeat exactly, so they are what CI can gate on.
Each workload of the bench binary ``crates/encircle-core/benches/instructions.rs`` is run under
``valgrind --tool=callgrind`` collecting only inside its ``measured`` function (set-up and
warm-up excluded), and the counts are divided by the units the binary reports (agent-steps, or
pursuers queried). The gate is on the instructions executed in encircle's own code (the bench
binary, without libm and libc): glibc picks its sin/cos/atan2 variant for the CPU (``__sin_fma``
here), so the libm part of the total can differ between machines that run the same binary; the
total is printed beside it. A count that rises by more than ``--tolerance`` (5%) over
``benchmarks/instructions.json`` fails; the baseline is changed only deliberately, with
``--update`` and the reason in the commit message. A count that falls by more than the tolerance
is reported, so that the baseline can be tightened.

Counts depend on the compiler (``rustc -V``, recorded in the baseline), which the script
names when a check fails.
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
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from cargo_bench import build_bench  # noqa: E402 - lives next to this script

BASELINE = ROOT / "benchmarks" / "instructions.json"
TOLERANCE = 0.05


def self_cost_by_object(text: str) -> dict[str, int]:
    """Instructions executed in each ELF object (the binary, libm, libc...) of a callgrind
    output file: the self cost of its functions, summed.

    The format (valgrind's "Callgrind Format Specification"): ``ob=`` names the object of the
    functions that follow, as ``ob=(id) path`` the first time and ``ob=(id)`` after that;
    a cost line is a position and the event counts (here only Ir); the cost line right after a
    ``calls=`` line is the inclusive cost of that call, which belongs to the callee and is
    skipped here.
    """
    names: dict[str, str] = {}
    costs: dict[str, int] = {}
    current, after_call = "", False
    for line in text.splitlines():
        if line.startswith(("ob=", "cob=")):
            # cob= (the object of a call's target) can be the first to name an object.
            ref, _, name = line.partition("=")[2].partition(" ")
            if name:
                names[ref] = name
            if line.startswith("ob="):
                current = names.get(ref, ref)
        elif line.startswith("calls="):
            after_call = True
        elif line[:1].isdigit() or line[:1] in "+-*":
            if after_call:
                after_call = False
                continue
            fields = line.split()
            if len(fields) >= 2:
                costs[current] = costs.get(current, 0) + int(fields[1])
    return costs


def count(exe: Path, workload: str) -> dict[str, Any]:
    """Instructions per unit of ``workload``: in all (``instructions``) and in encircle's own
    code (``own``, the bench binary without libm and libc), with the unit's name."""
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
        text = out.read_text()
    totals = re.search(r"^(?:summary|totals):\s+(\d+)", text, re.MULTILINE)
    by_object = self_cost_by_object(text)
    if totals is None or int(totals.group(1)) == 0:
        raise RuntimeError(f"{workload}: callgrind collected nothing (was `measured` inlined?)")
    if sum(by_object.values()) != int(totals.group(1)):
        raise RuntimeError(f"{workload}: the objects' costs do not add up to callgrind's total")
    units = report["units"]
    return {
        "instructions": round(int(totals.group(1)) / units, 1),
        "own": round(by_object.get(str(exe.resolve()), 0) / units, 1),
        "per": report["unit"],
    }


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
    measured = {name: count(exe, name) for name in names}
    rustc = output("rustc", "-V")

    if args.update:
        data = {"rustc": rustc, "workloads": measured}
        tmp = args.baseline.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, args.baseline)
        for name, m in measured.items():
            print(f"{name:30s} {m['own']:9.1f} own {m['instructions']:9.1f} in all, per {m['per']}")
        print(f"wrote {args.baseline} ({rustc})")
        return 0

    base = json.loads(args.baseline.read_text())
    failed, missing = [], []
    print(f"{'workload':30s} {'own: baseline':>14s} {'now':>9s} {'change':>8s} {'in all':>9s}")
    for name, m in measured.items():
        old = base["workloads"].get(name)
        if old is None:
            print(f"{name:30s} {'-':>14s} {m['own']:9.1f}   (new: run --update)")
            missing.append(name)
            continue
        change = m["own"] / old["own"] - 1.0
        verdict = ""
        if change > args.tolerance:
            verdict = "  ROSE"
            failed.append(name)
        elif change < -args.tolerance:
            verdict = "  fell: tighten the baseline with --update"
        print(
            f"{name:30s} {old['own']:14.1f} {m['own']:9.1f} {change:+8.1%} "
            f"{m['instructions']:9.1f}{verdict}"
        )
    if missing:
        print(f"no baseline for {', '.join(missing)}: run with --update", file=sys.stderr)
    if failed:
        print(
            f"instructions per unit in encircle's own code of {', '.join(failed)} rose over "
            f"{args.tolerance:.0%} of {args.baseline} (baseline built with {base['rustc']}, now "
            f"{rustc}); if the rise is deliberate, rerun with --update and say why in the commit",
            file=sys.stderr,
        )
    if failed or missing:
        return 1
    print(f"instruction counts within {args.tolerance:.0%} of the baseline ({rustc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
