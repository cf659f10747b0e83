"""The generalisation matrix of issue 22: controllers (laws by name, learned policies by path)
evaluated at several swarm sizes on the same held-out ``random-annulus`` episodes, with the
safety filter off and, optionally, on.

    python examples/swarm_generalisation.py --controllers no-avoidance \\
        runs/swarm/s0/policy.safetensors --sizes 3 6 12 20 40 --episodes 100 \\
        --out docs/results/swarm-generalisation.json

Writes a JSON list of evaluation reports (``encircle.learning.evaluation.report`` plus the
controller, n and filter) atomically and prints a Markdown table: collisions at 5 m (all, and
from the starts not proven unrecoverable), the enclosed fraction and the median time to
enclose per (controller, n, filter). With ``--from`` it prints the table of a JSON written
before, without running anything. Episodes are the
seeds ``--seed`` .. ``--seed + episodes - 1`` (held out from training, whose streams are
``(s, e)`` with s a training seed) on one engine thread; a progress bar counts episodes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from encircle import atomic
from encircle.learning.evaluation import load_controller, recoverable_cell, report, run_episodes
from encircle.tables import cell, markdown_table


def evaluate(args: argparse.Namespace) -> list[dict[str, Any]]:
    cells = [(c, n, f) for c in args.controllers for n in args.sizes for f in args.filters]
    seeds = range(args.seed, args.seed + args.episodes)
    reports = []
    with tqdm(total=len(cells) * args.episodes, unit="episode") as bar:
        for spec, n, kind in cells:
            controller = load_controller(spec)
            filter_keywords = {} if kind == "none" else {"safety_filter": kind}
            records = run_episodes(
                controller,
                seeds,
                scenario="random-annulus",
                n_pursuers=n,
                threads=1,
                progress=bar.update,
                **filter_keywords,
            )
            reports.append(report(records, spec=spec, n_pursuers=n, safety_filter=kind))
    return reports


def _label(spec: str) -> str:
    """A law's name, or a policy file's folder and stem (`s0/policy`: runs keep one folder per
    seed)."""
    return spec if "/" not in spec else "/".join(Path(spec).with_suffix("").parts[-2:])


def markdown(reports: list[dict[str, Any]]) -> str:
    heads = ["controller", "n", "filter", "collisions", "collision rate (95% CI)"]
    heads += ["from recoverable starts", "enclosed", "median time to enclose [s]"]
    rows = []
    for r in reports:
        lo, hi = r["collision_rate_ci95"]
        enclose = r["time_to_enclose"]
        rows.append(
            [
                _label(r["spec"]),
                str(r["n_pursuers"]),
                r["safety_filter"],
                f"{r['collisions']}/{r['episodes']}",
                f"{r['collision_rate']:.3f} [{lo:.3f}, {hi:.3f}]",
                recoverable_cell(r),
                f"{enclose['enclosed_fraction']:.2f}",
                cell(enclose["median"], ".1f"),
            ]
        )
    return markdown_table(heads, rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--controllers", nargs="+", help="law names or policies (needed unless --from)"
    )
    parser.add_argument("--sizes", nargs="+", type=int, default=[3, 6, 12, 20, 40])
    parser.add_argument("--filters", nargs="+", default=["none"], help='"none" or filter kinds')
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=10000, help="first held-out seed")
    parser.add_argument("--out", type=Path, help="JSON file for the reports")
    parser.add_argument("--from", dest="source", type=Path, help="print this JSON's table")
    args = parser.parse_args(argv)
    if args.source is not None:
        print(markdown(json.loads(args.source.read_text())))
        return 0
    if not args.controllers:
        parser.error("give --controllers (or --from a JSON written before)")
    reports = evaluate(args)
    if args.out is not None:
        atomic.write_text(args.out, json.dumps(reports, indent=1) + "\n")
    print(markdown(reports))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
