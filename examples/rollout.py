"""A random and an analytic rollout of the encircle ParallelEnv, with their metrics.

    python examples/rollout.py [--seed 0] [--gif out/rollout.gif]

The random rollout drives every pursuer with uniform random accelerations (``control="direct"``);
the analytic one lets the paper's sliding-mode law drive them. Both start from the same seeded
``random-annulus`` positions.
"""

from __future__ import annotations

import argparse

import numpy as np

from encircle import encircle_v1


def rollout(control: str, seed: int, render_mode: str | None = None) -> dict[str, float]:
    env = encircle_v1.parallel_env(control=control, render_mode=render_mode)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    total, steps, collisions = 0.0, 0, 0
    while env.agents:
        actions = {a: rng.uniform(-1.0, 1.0, 1) for a in env.agents}
        _, rewards, _, _, infos = env.step(actions if control != "analytic" else {})
        total += sum(rewards.values())
        collisions += sum(info["collided"] for info in infos.values())
        steps += 1
    summary = env.core.summary(0)
    return {
        "decisions": steps,
        "return (all pursuers)": round(total, 2),
        "collided pursuers": collisions,
        "min distance [m]": round(summary["min_distance"], 2),
        "time to enclose [s]": summary["time_to_enclose"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--gif", help="also record the analytic rollout to this .gif/.mp4 path")
    args = parser.parse_args()
    for control in ("direct", "analytic"):
        label = "random" if control == "direct" else "analytic"
        print(f"{label:>8}: {rollout(control, args.seed)}")
    if args.gif:
        from encircle.visual.recording import record_episode

        env = encircle_v1.parallel_env(control="analytic", render_mode="rgb_array")
        print(f"wrote {record_episode(env, args.gif, seed=args.seed)}")


if __name__ == "__main__":
    main()
