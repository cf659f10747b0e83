"""Feature extractors for one pursuer's observation: how a policy reads its neighbours.

The observation (``docs/environment.md``) is the pursuer's own head (8 numbers: range error,
bearing, the law's nearest colliding pursuer and command), k neighbour slots of 5 numbers
(mask, x / r_s, y / r_s, cos dchi, sin dchi, nearest first; ``EnvConfig.neighbours`` = k) and,
with ``observe_target_velocity``, 2 more at the end. Two encoders, named in
``[ppo] encoder``:

- ``"flatten"`` (the default): SB3's ``FlattenExtractor``; the MLP sees every slot at its own
  input, so what it learns about slot m is tied to position m.
- ``"deepsets"``: :class:`DeepSetsExtractor`, a permutation-invariant encoder (Zaheer et al.
  2017, as in MACBF and GCBF+): one network phi maps each slot to ``encoder_width`` features,
  the masked sum over the slots is concatenated with the head. The same weights read every
  neighbour, and the sum grows with the number of neighbours sensed instead of saturating a
  fixed input, which is what lets a policy trained at one density act at another. It reads the
  mask directly, so it needs raw observations (``obs_normalization = false``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from torch import nn

from encircle.exceptions import ConfigError
from encircle.learning.experiment import ENCODERS

__all__ = ["HEAD", "SLOT", "DeepSetsExtractor", "extractor"]

#: Numbers of the observation's head, before the neighbour slots.
HEAD = 8
#: Numbers per neighbour slot (the first is the mask).
SLOT = 5


class DeepSetsExtractor(BaseFeaturesExtractor):
    """``DeepSetsExtractor(observation_space, neighbours, width)``: features are the head (and
    the target-velocity tail), then ``sum_m mask_m phi(slot_m)`` of ``width`` numbers, phi a
    two-layer Tanh network of the slot's 4 geometric numbers."""

    def __init__(self, observation_space: gymnasium.spaces.Box, neighbours: int, width: int):
        obs_dim = int(observation_space.shape[0])
        own = obs_dim - SLOT * neighbours
        if neighbours < 1 or own not in (HEAD, HEAD + 2):
            raise ConfigError(
                f"a DeepSets encoder over {neighbours} neighbour slots does not fit an "
                f"observation of {obs_dim} numbers (8 + 5 k, plus 2 with the target's velocity)"
            )
        super().__init__(observation_space, features_dim=own + width)
        self.neighbours = neighbours
        self.phi = nn.Sequential(
            nn.Linear(SLOT - 1, width), nn.Tanh(), nn.Linear(width, width), nn.Tanh()
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        end = HEAD + SLOT * self.neighbours
        slots = obs[:, HEAD:end].reshape(-1, self.neighbours, SLOT)
        pooled = (slots[..., :1] * self.phi(slots[..., 1:])).sum(dim=1)
        return torch.cat([obs[:, :HEAD], obs[:, end:], pooled], dim=1)


def extractor(name: str, neighbours: int, width: int) -> dict[str, Any]:
    """The ``policy_kwargs`` of SB3's ``ActorCriticPolicy`` that select encoder ``name``."""
    if name == "flatten":
        return {"features_extractor_class": FlattenExtractor}
    if name == "deepsets":
        return {
            "features_extractor_class": DeepSetsExtractor,
            "features_extractor_kwargs": {"neighbours": neighbours, "width": width},
        }
    raise ConfigError(f"encoder {name!r} is not one of: {', '.join(ENCODERS)}")
