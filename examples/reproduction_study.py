"""Reproduction study: the paper's simulations and the choices it leaves open.

Runs :func:`encircle.paper.study.run_study`: the four paper scenarios with the paper's parameters,
one-factor-at-a-time sweeps away from them (K, boundary layer phi, dt, a_max, no avoidance) and
a collision rate with a Wilson 95 % interval over seeds of ``random-annulus``. Prints every
table as markdown, writes it to ``OUT/study_tables.md`` and the figures of
``docs/reproduction.md`` into ``OUT``.

Usage::

    python examples/reproduction_study.py --out docs/figures           # the full study
    python examples/reproduction_study.py --out /tmp/quick --quick     # tiny run

Everything is deterministic: re-running regenerates every number and figure.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from encircle.paper.study import Config, run_study


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="tiny run for the tests: 4 s, 2 seeds, 1 s GIFs, two scenarios drawn",
    )
    parser.add_argument("--seeds", type=int, default=50, help="random-annulus seeds, default 50")
    parser.add_argument("--no-gif", dest="gif", action="store_false", help="skip the GIFs")
    args = parser.parse_args(argv)
    flags = [f"--out {args.out}"] + ["--quick"] * args.quick + ["--no-gif"] * (not args.gif)
    if args.seeds != 50:
        flags.append(f"--seeds {args.seeds}")
    command = " ".join(["python examples/reproduction_study.py", *flags])
    config = Config(out=args.out, seeds=args.seeds, gif=args.gif, command=command)
    print(run_study(config.quick() if args.quick else config))
    print(f"wrote {args.out / 'study_tables.md'} and the figures in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
