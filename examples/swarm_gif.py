"""An animated rollout of a learned policy (or a law) at any swarm size, e.g. the 40-pursuer
enclosure of docs/swarm.md:

    python examples/swarm_gif.py docs/results/policies/swarm-s0.safetensors --n-pursuers 40 \\
        --safety-filter priority --seed 10003 --out docs/figures/swarm-40.gif

The episode is a held-out ``random-annulus`` one (``--seed``) with the policy's own training
configuration, its size replaced by ``--n-pursuers`` and collisions only recorded
(``on_collision = "penalize"``), so it lasts the full 120 s. Prints the episode's summary.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from encircle import encircle_v1
from encircle.learning.evaluation import load_controller
from encircle.visual.recording import record_episode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("controller", help="a policy file or a law's name")
    parser.add_argument("--n-pursuers", type=int, default=40)
    parser.add_argument("--safety-filter", default="none")
    parser.add_argument("--seed", type=int, default=10000)
    parser.add_argument("--max-time", type=float, help="episode length [s] (the policy's own)")
    parser.add_argument("--out", type=Path, required=True, help=".gif or .mp4")
    args = parser.parse_args(argv)
    controller = load_controller(args.controller)
    keywords = dict(controller.env_config or {"control": "analytic", "law": controller.name})
    keywords.update(
        n_pursuers=args.n_pursuers,
        safety_filter=args.safety_filter,
        on_collision="penalize",
        metrics="full",
    )
    if args.max_time is not None:
        keywords["max_time"] = args.max_time
    env = encircle_v1.parallel_env(render_mode="rgb_array", **keywords)

    def act(agent: str, observation: np.ndarray) -> np.ndarray:
        if controller.policy is None:
            return np.zeros(1, dtype=np.float32)
        action = controller.policy.act(observation[None, :])[0]
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    path = record_episode(env, args.out, policy=act, seed=args.seed)
    summary = env.core.summary(0)
    print(
        f"{path}: collision {summary['collision']}, min distance {summary['min_distance']:.1f} m, "
        f"time to enclose {summary['time_to_enclose']}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
