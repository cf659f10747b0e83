"""Seeded search for the initial conditions of the built-in scenarios.

Runs :func:`encircle.paper.initial_search.search` (its docstring has the criteria) and prints the
best candidates ready to paste into the Rust scenario table.

Usage: ``python examples/search_initial_conditions.py --scenario paper-six --trials 3000 --seed 1``
"""

from __future__ import annotations

import argparse

from encircle.paper.initial_search import SEARCHES, search


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=sorted(SEARCHES), required=True)
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--refine",
        type=int,
        default=0,
        help="hill-climbing steps from the best sample (one grid step at a time)",
    )
    parser.add_argument("--top", type=int, default=3, help="candidates to print")
    args = parser.parse_args()
    ranked = search(
        args.scenario, args.trials, seed=args.seed, refine=args.refine, top=args.top, log=print
    )
    print(f"\n{args.scenario}: {len(ranked)} candidates kept (seed {args.seed})")
    for key, trial, outcome in ranked:
        print(f"\n# trial {trial}, key {key}\n{outcome.report()}")


if __name__ == "__main__":
    main()
