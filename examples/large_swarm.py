"""Large swarms (issue 22): a controller at n = 100 and 1000 pursuers with the circle scaled,
timed per step, with the engine's grid neighbour search.

    python examples/large_swarm.py --controller docs/results/policies/swarm-s0.safetensors \\
        --sizes 100 1000 --episodes 20 4 --out docs/results/large-swarm.json

Scaling rule (``scaled_scenario``): the desired radius grows with n so that the spacing on the
circle stays that of 20 pursuers on r_d = 100 m (2 pi r_d / n = 31.4 m), r_d = 5 n [m]; the
pursuers start in the annulus [r_d + 100, r_d + 600] m (the random-annulus scenario's
[200, 700] m at r_d = 100), at least ``--min-separation`` apart (30 m; without it a start of
1000 pursuers almost always holds a pair that no controller can keep 5 m apart). Episodes
last ``--max-time`` (300 s: a longer circle takes longer to fill than the 120 s of the small
swarms). The law's other parameters and the collision radius (5 m) are the defaults; a policy
keeps the parameters of the law it was trained over, its r_d replaced. Each size runs with the
safety filter off and with ``--filter`` on, on the held-out seeds ``--seed``.. (one engine
thread). Per cell it records the evaluation report (``encircle.learning.evaluation.report``),
the wall time per physics step of one episode (simulation and policy together, one thread)
and the process's peak resident memory after the cell. Written atomically as JSON, printed as
a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

import encircle
from encircle import EnvConfig, atomic
from encircle.learning.evaluation import load_controller, recoverable_cell, report, run_episodes
from encircle.tables import cell, markdown_table

#: Spacing on the circle kept as n grows [m]: 20 pursuers on r_d = 100 m.
SPACING_PURSUERS, SPACING_RADIUS = 20, 100.0


def scaled_scenario(n: int, min_separation: float = 0.0) -> encircle.Scenario:
    """The random-annulus scenario with n pursuers, r_d = 5 n [m], the annulus
    [r_d + 100, r_d + 600] m and starts at least `min_separation` [m] apart."""
    radius = SPACING_RADIUS * n / SPACING_PURSUERS
    text = (
        f'name = "annulus-{n}"\n[params]\nradius = {radius}\n'
        f"[random_annulus]\nn = {n}\nrange = [{radius + 100.0}, {radius + 600.0}]\n"
        f"min_separation = {min_separation}\n"
    )
    return encircle.Scenario.from_toml(text)


def run_cell(
    args: argparse.Namespace, n: int, kind: str, episodes: int, bar: tqdm
) -> dict[str, Any]:
    spec, first = args.controller, args.seed
    controller = load_controller(spec)
    scenario = scaled_scenario(n, args.min_separation)
    # A policy keeps the law it was trained over (its params), on the scaled circle.
    trained = EnvConfig.from_dict(controller.env_config or {}).params
    params = (trained or scenario.params).replace(radius=scenario.params.radius)
    changes: dict[str, Any] = {"scenario": scenario, "params": params, "max_time": args.max_time}
    if kind != "none":
        changes["safety_filter"] = kind
    start = time.perf_counter()
    records = run_episodes(
        controller,
        range(first, first + episodes),
        threads=1,
        batch=1,
        progress=bar.update,
        **changes,
    )
    seconds = time.perf_counter() - start
    physics_steps = episodes * round(args.max_time / scenario.dt)
    return report(
        records,
        spec=spec,
        n_pursuers=n,
        desired_radius=scenario.params.radius,
        safety_filter=kind,
        seconds_per_physics_step=seconds / physics_steps,
        peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    )


def markdown(reports: list[dict[str, Any]]) -> str:
    heads = ["n", "r_d [m]", "filter", "collisions", "from recoverable starts", "enclosed"]
    heads += ["median time to enclose [s]", "time per physics step [ms]", "peak memory [MiB]"]
    rows = []
    for r in reports:
        tte = r["time_to_enclose"]
        rows.append(
            [
                str(r["n_pursuers"]),
                f"{r['desired_radius']:g}",
                r["safety_filter"],
                f"{r['collisions']}/{r['episodes']}",
                recoverable_cell(r),
                f"{tte['enclosed_fraction']:.2f}",
                cell(tte["median"], ".1f"),
                f"{1000 * r['seconds_per_physics_step']:.2f}",
                f"{r['peak_rss_mib']:.0f}",
            ]
        )
    return markdown_table(heads, rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", required=True, help="a law's name or a policy file")
    parser.add_argument("--sizes", nargs="+", type=int, default=[100, 1000])
    parser.add_argument("--episodes", nargs="+", type=int, default=[20, 4], help="per size")
    parser.add_argument("--filter", default="priority", help="the safety filter to compare")
    parser.add_argument("--seed", type=int, default=10000, help="first held-out seed")
    parser.add_argument("--max-time", type=float, default=300.0, help="episode length [s]")
    parser.add_argument(
        "--min-separation", type=float, default=30.0, help="closest start of two pursuers [m]"
    )
    parser.add_argument("--out", type=Path, help="JSON file for the reports")
    args = parser.parse_args(argv)
    if len(args.episodes) != len(args.sizes):
        parser.error("give one --episodes count per size")
    reports = []
    total = 2 * sum(args.episodes)
    with tqdm(total=total, unit="episode") as bar:
        for n, episodes in zip(args.sizes, args.episodes, strict=True):
            for kind in ("none", args.filter):
                reports.append(run_cell(args, n, kind, episodes, bar))
    if args.out is not None:
        atomic.write_text(args.out, json.dumps(reports, indent=1) + "\n")
    print(markdown(reports))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
