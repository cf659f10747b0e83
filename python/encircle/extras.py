"""Optional dependencies: which extra of ``pip install "encircle[...]"`` provides a module, and
an import error that says so in one line instead of a bare ``ModuleNotFoundError``."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

#: The extra that installs each optional top-level module (pyproject.toml's extras).
EXTRA_OF = {
    "matplotlib": "plot",
    "PIL": "plot",
    "tqdm": "plot",
    "gymnasium": "env",
    "pettingzoo": "env",
    "stable_baselines3": "train",
    "torch": "train",
    "safetensors": "train",
    "tensorboard": "train",
    "rich": "train",
    "ray": "sweep",
    "rliable": "sweep",
    "mpe2": "bench",
    "supersuit": "bench",
    "torchrl": "marl",
    "tensordict": "marl",
    "benchmarl": "marl",
    "hydra": "marl",
}


class MissingExtraError(ModuleNotFoundError):
    """An optional dependency is missing; the message names the extra that installs it."""


def explain(err: ModuleNotFoundError, feature: str | None = None) -> str:
    """One line naming the missing module, what needs it and the extra that installs it."""
    module = (err.name or "").split(".")[0]
    extra = EXTRA_OF.get(module)
    what = f"{feature} needs" if feature else "needs"
    if extra is None:
        return f"{what} the module {module or err}, which is not installed"
    return f'{what} {module}, which is not installed: pip install "encircle[{extra}]"'


@contextmanager
def needed(feature: str) -> Iterator[None]:
    """Turns a missing optional module imported inside the block into a MissingExtraError
    that names ``feature`` and the extra to install."""
    try:
        yield
    except MissingExtraError:
        raise
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in EXTRA_OF:
            raise
        raise MissingExtraError(explain(err, feature), name=err.name) from None
