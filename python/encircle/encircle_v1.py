"""``encircle_v0``: the PettingZoo entry points (see :mod:`encircle.parallel_env` for the docs).

>>> from encircle import encircle_v0
>>> env = encircle_v0.parallel_env(n_pursuers=4, control="residual")
>>> observations, infos = env.reset(seed=0)
>>> sorted(observations)[:2]
['pursuer_0', 'pursuer_1']
"""

from __future__ import annotations

from typing import Any

from encircle.extras import needed

with needed("encircle.encircle_v0"):
    from pettingzoo.utils.conversions import parallel_to_aec

from encircle import parallel_env as _page
from encircle.parallel_env import EncircleParallelEnv

__all__ = ["EncircleParallelEnv", "env", "parallel_env"]


def parallel_env(**config: Any) -> EncircleParallelEnv:
    return EncircleParallelEnv(**config)


def env(**config: Any) -> Any:
    """The environment of :func:`parallel_env` through PettingZoo's AEC API
    (``parallel_to_aec``)."""
    return parallel_to_aec(parallel_env(**config))


# The environment page (spaces, observation, reward, arguments) is one text, shown by
# help(encircle_v0.parallel_env).
parallel_env.__doc__ = _page.__doc__
