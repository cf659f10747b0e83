"""``encircle_v1``: the PettingZoo entry points (the page: ``help(encircle.parallel_env)``).

>>> from encircle import encircle_v1
>>> env = encircle_v1.parallel_env(n_pursuers=4)
>>> observations, infos = env.reset(seed=0)
>>> sorted(observations)[:2]
['pursuer_0', 'pursuer_1']
"""

from __future__ import annotations

from typing import Any

from encircle.extras import needed

with needed("encircle.encircle_v1"):
    from pettingzoo.utils.conversions import parallel_to_aec

from encircle.envs.page import page
from encircle.envs.pettingzoo_env import EncircleParallelEnv

__all__ = ["EncircleParallelEnv", "env", "parallel_env"]


def parallel_env(**config: Any) -> EncircleParallelEnv:
    return EncircleParallelEnv(**config)


def env(**config: Any) -> Any:
    """The environment of :func:`parallel_env` through PettingZoo's AEC API
    (``parallel_to_aec``)."""
    return parallel_to_aec(parallel_env(**config))


parallel_env.__doc__ = page()
