"""Recording an episode of the ParallelEnv to a GIF (or an MP4 where ffmpeg exists)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from encircle.envs.pettingzoo_env import EncircleParallelEnv
from encircle.visual.render import stamp_time
from encircle.visual.video import save_video

__all__ = ["record_episode"]

Policy = Callable[[str, np.ndarray], Any]


def record_episode(
    env: EncircleParallelEnv,
    path: str | Path,
    *,
    policy: Policy | None = None,
    seed: int | None = None,
    max_frames: int = 2000,
    fps: int | None = None,
) -> Path:
    """Runs one episode of `env` (built with ``render_mode="rgb_array"``) and writes its frames.

    `policy(agent, observation)` gives each live agent's action; by default analytic pursuers
    get none and learned ones a zero action. Each frame shows the simulated time (``t = 12.34
    s``) and a scale bar in metres. The file type follows the suffix (.gif or .mp4).
    """
    if env.render_mode != "rgb_array":
        raise ValueError(
            f"record_episode needs an env made with render_mode='rgb_array', "
            f"not {env.render_mode!r}"
        )
    core = env.core
    # Simulated time [s] of the current decision.
    decision_dt = core.substeps * core.dt

    def frame() -> np.ndarray:
        return stamp_time(env.render(), core.elapsed[0] * decision_dt)

    observations, _ = env.reset(seed=seed)
    frames = [frame()]
    while env.agents and len(frames) < max_frames:
        if policy is None:
            actions = {a: np.zeros(1, dtype=np.float32) for a in env.agents}
        else:
            actions = {a: policy(a, observations[a]) for a in env.agents}
        observations, *_ = env.step(actions)
        frames.append(frame())
    return save_video(frames, path, fps=fps or env.metadata["render_fps"])
