"""Policy files that load without running code: weights as safetensors, architecture as JSON.

A saved policy is two files with one stem, written by :func:`save_policy` (and by
:func:`encircle.learning.training.train` as ``policy.safetensors`` + ``policy.json``):

- ``NAME.safetensors``: the tensors of the stable-baselines3 ``ActorCriticPolicy`` (weights
  only; the safetensors format holds nothing else, so reading it cannot execute code);
- ``NAME.json``, the sidecar: ``format`` / ``format_version``; ``architecture`` (``net_arch``,
  ``activation``, ``obs_dim``, ``action_dim``, ``action_low`` / ``action_high``,
  ``log_std_init``); ``env_config``, the environment keywords the policy was trained with;
  ``obs_normalization`` (VecNormalize's ``mean``, ``var``, ``epsilon`` and ``clip``, or null);
  ``weights_sha256``, the SHA-256 of the ``.safetensors`` file, so that a corrupt or
  mismatched pair is refused; ``versions`` of encircle, torch, stable-baselines3, safetensors
  and numpy; and whatever training metadata was passed (PPO settings, timesteps, wall-clock
  time).

:func:`load_policy` rebuilds the network from the sidecar (an SB3 ``ActorCriticPolicy``, so its
deterministic actions are SB3's) and loads the weights into it strictly.

**Which files are safe.** ``.safetensors`` + ``.json``: always. An SB3 ``.zip`` (``model.save``)
with a sidecar of this format beside it: safe too, because only its ``policy.pth`` entry is
read, with ``torch.load(weights_only=True)``, and nothing of its pickled ``data`` entry is
touched. ``load_policy(path, trust=True)`` (``--trust-policy-file`` on the command line) instead
loads a ``.zip`` with SB3's ``PPO.load``, which unpickles the file's ``data`` and so **executes
any code stored in it**: only for files you made yourself. ``load_policy("x.zip",
trust=True).save("x")`` converts such a file to the safe format.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from encircle import atomic
from encircle.exceptions import PolicyError
from encircle.learning.experiment import (
    LOADING_BYTES_PER_PARAMETER,
    check_memory,
    network_parameters,
)

__all__ = [
    "CHUNK_ROWS",
    "FORMAT",
    "FORMAT_VERSION",
    "Policy",
    "load_policy",
    "policy_of",
    "save_policy",
    "torch_threads",
]

FORMAT = "encircle-policy"
FORMAT_VERSION = 1
#: Observations are evaluated this many rows at a time (the last chunk padded with zeros):
#: torch's results depend in the last bits on the batch shape, so a fixed shape makes an
#: observation's action independent of how many others come with it.
CHUNK_ROWS = 256
#: Activations a sidecar may name (classes of ``torch.nn``).
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid")
#: SB3's ``features_extractor`` is the actor's ``pi_features_extractor`` under a second name
#: when the extractors are not shared: its weights are stored once, under the actor's name
#: (safetensors refuses tensors that share memory), and given both names when loaded.
ALIASED = "features_extractor."
#: The settings of a sidecar's ``encoder`` entry besides its name.
ENCODER_KEYS = ("neighbours", "width")
#: Largest ``policy.pth`` read from an SB3 zip [bytes] (the zip could claim anything).
MAX_ZIP_WEIGHTS_BYTES = 1 << 30


@dataclass(frozen=True)
class Policy:
    """A loaded policy: ``network`` is the SB3 ``ActorCriticPolicy``, ``meta`` the sidecar."""

    name: str
    network: Any
    meta: dict[str, Any]

    @property
    def obs_dim(self) -> int:
        return int(self.meta["architecture"]["obs_dim"])

    @property
    def action_dim(self) -> int:
        return int(self.meta["architecture"]["action_dim"])

    @property
    def env_config(self) -> dict[str, Any]:
        """The environment keywords the policy was trained with."""
        return dict(self.meta.get("env_config") or {})

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions, (m, action_dim) float32 within the action bounds, for an
        (m, obs_dim) array of observations (normalised first if the policy was trained so).

        Rows go through the network :data:`CHUNK_ROWS` at a time, the last chunk padded with
        zeros, so each row's action is the same whatever else is in the array."""
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise PolicyError(
                f"policy `{self.name}` takes observations of {self.obs_dim} numbers, got an "
                f"array of shape {obs.shape}: it was trained for another environment "
                f"configuration ({self.env_config})"
            )
        norm = self.meta.get("obs_normalization")
        if norm is not None:
            # VecNormalize.normalize_obs, from the stored statistics.
            mean, var = np.asarray(norm["mean"]), np.asarray(norm["var"])
            obs = np.clip(
                (obs - mean) / np.sqrt(var + norm["epsilon"]), -norm["clip"], norm["clip"]
            )
        import torch

        obs = obs.astype(np.float32)
        out = np.empty((len(obs), self.action_dim), dtype=np.float32)
        chunk = np.zeros((CHUNK_ROWS, self.obs_dim), dtype=np.float32)
        net = self.network
        space = net.action_space
        # SB3's predict(deterministic=True) for this Gaussian policy without its per-call
        # set-up (a third of the cost of an evaluation step): the mean action of the actor,
        # clipped to the action space; the same operations, so the same bits. One torch
        # thread: chunks this small cost more to share out than to compute, and a pool of
        # spinning threads beside the engine's own stalls both (measured 40x on a busy host).
        with torch_threads(1), torch.inference_mode():
            for start in range(0, len(obs), CHUNK_ROWS):
                rows = obs[start : start + CHUNK_ROWS]
                chunk[: len(rows)] = rows
                chunk[len(rows) :] = 0.0
                features = net.pi_features_extractor(torch.from_numpy(chunk))
                mean = net.action_net(net.mlp_extractor.forward_actor(features))
                out[start : start + len(rows)] = np.clip(
                    mean.numpy()[: len(rows)], space.low, space.high
                )
        return out

    def save(self, path: str | Path) -> Path:
        """Writes ``STEM.safetensors`` and ``STEM.json`` (the stem of `path`) atomically, the
        sidecar last; returns the ``.safetensors`` path."""
        from safetensors.torch import save

        stem = Path(path).with_suffix("")
        weights = stem.with_suffix(".safetensors")
        state = {
            k: v.detach().cpu().contiguous()
            for k, v in self.network.state_dict().items()
            if not k.startswith(ALIASED)
        }
        data = save(state)
        meta = {
            **self.meta,
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "weights_sha256": hashlib.sha256(data).hexdigest(),
            "versions": _versions(),
        }
        atomic.write_bytes(weights, data)
        atomic.write_text(stem.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
        return weights


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """Runs the block with torch's intra-op thread count set to `threads` (None: unchanged),
    and restores it afterwards."""
    import torch

    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def save_policy(
    model: Any,
    path: str | Path,
    *,
    env_config: dict[str, Any],
    extra: dict[str, Any] | None = None,
) -> Path:
    """Saves the policy of an SB3 PPO `model` in the safe format (see the module docs) as
    ``STEM.safetensors`` + ``STEM.json``; returns the ``.safetensors`` path.

    `env_config` holds the environment keywords the policy was trained with (JSON values);
    `extra` more metadata for the sidecar. A ``VecNormalize`` around the model's environment is
    stored as the observation normalisation."""
    return policy_of(model, env_config=env_config, extra=extra, name=Path(path).stem).save(path)


def policy_of(
    model: Any,
    *,
    env_config: dict[str, Any],
    extra: dict[str, Any] | None = None,
    name: str = "policy",
) -> Policy:
    """The :class:`Policy` of an SB3 PPO `model` as it is now (sharing its network, with a
    snapshot of its observation normalisation): what :func:`save_policy` writes, and what a
    periodic evaluation during training acts with."""
    meta: dict[str, Any] = dict(extra or {})
    meta["architecture"] = _architecture(model.policy)
    meta["env_config"] = env_config
    meta["obs_normalization"] = _normalization(model.get_vec_normalize_env())
    return Policy(name, model.policy, meta)


def load_policy(path: str | Path, *, trust: bool = False) -> Policy:
    """Loads a policy from ``STEM.safetensors``, ``STEM.json`` or an SB3 ``STEM.zip`` (with
    ``STEM.json`` beside it); see the module docs for which are safe. With ``trust=True`` a
    ``.zip`` is loaded by SB3's ``PPO.load``, which executes code stored in the file."""
    path = Path(path)
    stem = path.with_suffix("")
    sidecar = stem.with_suffix(".json")
    if path.suffix == ".zip" and trust:
        return _load_trusted_zip(path, sidecar)
    meta = _read_sidecar(sidecar)
    if path.suffix == ".zip":
        state = _torch_weights(_zip_weights(path), path)
    elif path.suffix in (".safetensors", ".json"):
        weights = stem.with_suffix(".safetensors")
        try:
            data = weights.read_bytes()
        except OSError as err:
            raise PolicyError(f"cannot read the policy weights `{weights}`: {err}") from None
        digest = hashlib.sha256(data).hexdigest()
        if meta.get("weights_sha256") != digest:
            raise PolicyError(
                f"`{weights}` does not belong to `{sidecar}` (SHA-256 {digest[:12]}..., the "
                f"sidecar says {str(meta.get('weights_sha256'))[:12]}...): corrupt or mismatched"
            )
        state = _safetensors_weights(data, weights)
    else:
        raise PolicyError(
            f"`{path}` is not a policy file: expected NAME.safetensors or NAME.json (the safe "
            "format) or an SB3 NAME.zip with NAME.json beside it"
        )
    _check_weights(state, path)
    network = _build(meta["architecture"], sidecar)
    if not network.share_features_extractor:
        actor = "pi_" + ALIASED
        state.update({k[3:]: v for k, v in state.items() if k.startswith(actor)})
    try:
        network.load_state_dict(state, strict=True)
    except (RuntimeError, ValueError) as err:
        first = str(err).strip().splitlines()[0]
        raise PolicyError(
            f"the weights of `{path}` do not fit the architecture in `{sidecar}`: {first}"
        ) from None
    network.set_training_mode(False)
    return Policy(stem.name, network, meta)


def _check_weights(state: dict[str, Any], path: Path) -> None:
    """Every tensor float32 (what SB3 trains; another dtype would be cast without a word) and
    finite (NaN weights would load and fail later, far from the file)."""
    import torch

    for name, tensor in state.items():
        if tensor.dtype != torch.float32:
            raise PolicyError(f"`{path}`: weight `{name}` is {tensor.dtype}, expected float32")
        if not bool(torch.isfinite(tensor).all()):
            raise PolicyError(f"`{path}`: weight `{name}` holds NaN or infinite values")


def _versions() -> dict[str, str]:
    import safetensors
    import stable_baselines3
    import torch

    import encircle

    return {
        "encircle": encircle.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "safetensors": safetensors.__version__,
        "numpy": np.__version__,
    }


def _architecture(policy: Any) -> dict[str, Any]:
    """The sidecar's description of an SB3 policy; refuses what :func:`_build` cannot rebuild."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from encircle.learning.encoders import DeepSetsExtractor

    obs_space, action_space = policy.observation_space, policy.action_space
    rebuildable = (
        type(policy) is ActorCriticPolicy
        and policy.features_extractor_class in (FlattenExtractor, DeepSetsExtractor)
        and not policy.use_sde
        and not policy.squash_output
        and isinstance(obs_space, spaces.Box)
        and len(obs_space.shape) == 1
        and isinstance(action_space, spaces.Box)
        and len(action_space.shape) == 1
        and policy.activation_fn.__name__ in ACTIVATIONS
    )
    if not rebuildable:
        raise PolicyError(
            "only SB3 MlpPolicy actor-critics (flat Box observations and actions, no gSDE, "
            f"activation one of {', '.join(ACTIVATIONS)}) can be saved in the safe format"
        )
    return {
        "policy": "ActorCriticPolicy",
        "net_arch": policy.net_arch,
        "activation": policy.activation_fn.__name__,
        "share_features_extractor": bool(policy.share_features_extractor),
        "obs_dim": int(obs_space.shape[0]),
        "action_dim": int(action_space.shape[0]),
        "action_low": [float(x) for x in action_space.low],
        "action_high": [float(x) for x in action_space.high],
        "log_std_init": float(policy.log_std_init),
        **_encoder(policy),
    }


def _encoder(policy: Any) -> dict[str, Any]:
    """The sidecar's ``encoder`` entry: absent for SB3's flatten extractor (so that sidecars
    from before encoders existed read the same), else its name and settings."""
    from encircle.learning.encoders import DeepSetsExtractor

    if policy.features_extractor_class is not DeepSetsExtractor:
        return {}
    kwargs = policy.features_extractor_kwargs
    return {"encoder": {"name": "deepsets", **{k: int(kwargs[k]) for k in ENCODER_KEYS}}}


def _normalization(vec_normalize: Any) -> dict[str, Any] | None:
    if vec_normalize is None or not vec_normalize.norm_obs:
        return None
    rms = vec_normalize.obs_rms
    return {
        "mean": rms.mean.tolist(),
        "var": rms.var.tolist(),
        "epsilon": float(vec_normalize.epsilon),
        "clip": float(vec_normalize.clip_obs),
    }


def _read_sidecar(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text())
    except OSError as err:
        raise PolicyError(f"cannot read the policy sidecar `{path}`: {err}") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise PolicyError(f"the policy sidecar `{path}` is not valid JSON: {err}") from None
    except RecursionError:
        raise PolicyError(f"the policy sidecar `{path}` nests too deep to be a sidecar") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise PolicyError(
            f'`{path}` is not an encircle policy sidecar (no "format": "{FORMAT}"); an '
            "older sidecar of a .zip can be converted only by loading the .zip with "
            "trust=True (--trust-policy-file), which executes code stored in it"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise PolicyError(
            f"`{path}` has format_version {meta.get('format_version')!r}; this version of "
            f"encircle reads {FORMAT_VERSION}"
        )
    _check_architecture(meta.get("architecture"), path)
    _check_network_memory(meta["architecture"], path)
    _check_normalization(meta.get("obs_normalization"), meta["architecture"]["obs_dim"], path)
    if not isinstance(meta.get("env_config", {}), dict):
        raise PolicyError(
            f'`{path}`: "env_config" must be an object of environment keywords, got '
            f"{type(meta['env_config']).__name__}"
        )
    return meta


def _finite(value: Any) -> bool:
    """A JSON number that is a finite float (an integer beyond float range is not: JSON allows
    any number of digits, and ``math.isfinite`` would raise on it)."""
    if type(value) not in (int, float):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _check_architecture(arch: Any, path: Path) -> None:
    def layers(value: Any) -> bool:
        return (
            isinstance(value, list)
            and len(value) <= 16
            and all(type(v) is int and 1 <= v <= 65536 for v in value)
        )

    def dim(value: Any) -> bool:
        return type(value) is int and 1 <= value <= 1 << 20

    def bounds(value: Any, n: int) -> bool:
        return isinstance(value, list) and len(value) == n and all(_finite(v) for v in value)

    ok = isinstance(arch, dict) and arch.get("policy") == "ActorCriticPolicy"
    if ok:
        net = arch.get("net_arch")
        ok = (
            (layers(net) or (isinstance(net, dict) and set(net) == {"pi", "vf"}))
            and (not isinstance(net, dict) or all(layers(v) for v in net.values()))
            and arch.get("activation") in ACTIVATIONS
            and isinstance(arch.get("share_features_extractor"), bool)
            and dim(arch.get("obs_dim"))
            and dim(arch.get("action_dim"))
            and bounds(arch.get("action_low"), arch["action_dim"])
            and bounds(arch.get("action_high"), arch["action_dim"])
            and _finite(arch.get("log_std_init"))
            and _valid_encoder(arch.get("encoder"), arch["obs_dim"])
        )
    if not ok:
        raise PolicyError(
            f'`{path}` has no valid "architecture": expected policy "ActorCriticPolicy", '
            'net_arch (a list of layer widths or {"pi": [...], "vf": [...]}), activation '
            f"(one of {', '.join(ACTIVATIONS)}), share_features_extractor, obs_dim, "
            "action_dim, action_low, action_high, log_std_init and optionally encoder "
            '({"name": "deepsets", "neighbours": k, "width": w})'
        )


def _check_network_memory(arch: dict[str, Any], path: Path) -> None:
    """The network that `arch` describes, and the weights read for it, against the memory
    limit before either is built or read."""
    encoder = arch.get("encoder")
    parameters = network_parameters(
        arch["obs_dim"],
        arch["action_dim"],
        arch["net_arch"],
        encoder["width"] if encoder else None,
        shared=arch["share_features_extractor"],
    )
    check_memory(
        f"`{path}`: a network of net_arch = {arch['net_arch']} on obs_dim = {arch['obs_dim']} "
        f"({parameters} parameters)",
        parameters * LOADING_BYTES_PER_PARAMETER,
    )


def _valid_encoder(encoder: Any, obs_dim: int) -> bool:
    """None (SB3's flatten extractor) or a DeepSets encoder's settings, its neighbour slots
    fitting an observation of ``obs_dim`` numbers."""
    from encircle.learning.encoders import HEAD, SLOT

    return encoder is None or (
        isinstance(encoder, dict)
        and encoder.get("name") == "deepsets"
        and set(encoder) == {"name", *ENCODER_KEYS}
        and all(type(encoder[k]) is int for k in ENCODER_KEYS)
        and 1 <= encoder["neighbours"] <= 64
        and 1 <= encoder["width"] <= 65536
        and obs_dim - SLOT * encoder["neighbours"] in (HEAD, HEAD + 2)
    )


def _check_normalization(norm: Any, obs_dim: int, path: Path) -> None:
    if norm is None:
        return

    def vector(value: Any) -> bool:
        return isinstance(value, list) and len(value) == obs_dim and all(_finite(v) for v in value)

    def positive(value: Any) -> bool:
        return _finite(value) and value > 0

    ok = (
        isinstance(norm, dict)
        and vector(norm.get("mean"))
        and vector(norm.get("var"))
        and min(norm["var"]) >= 0
        and positive(norm.get("epsilon"))
        and positive(norm.get("clip"))
    )
    if not ok:
        raise PolicyError(
            f'`{path}` has an invalid "obs_normalization": expected null or mean and var '
            f"({obs_dim} finite numbers each, var >= 0), epsilon > 0 and clip > 0"
        )


def _build(arch: dict[str, Any], path: Path) -> Any:
    """The untrained SB3 network described by `arch`, built without touching torch's global
    random state."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    low = np.array(arch["action_low"], dtype=np.float32)
    high = np.array(arch["action_high"], dtype=np.float32)
    if not (low <= high).all():
        raise PolicyError(f"`{path}`: action_low must not exceed action_high")
    with torch.random.fork_rng(devices=[]):
        return ActorCriticPolicy(
            spaces.Box(-np.inf, np.inf, (arch["obs_dim"],), np.float32),
            spaces.Box(low, high, dtype=np.float32),
            lambda _: 0.0,
            net_arch=arch["net_arch"],
            activation_fn=getattr(torch.nn, arch["activation"]),
            log_std_init=float(arch["log_std_init"]),
            share_features_extractor=arch["share_features_extractor"],
            **_extractor_arguments(arch.get("encoder")),
            ortho_init=False,
        )


def _extractor_arguments(encoder: dict[str, Any] | None) -> dict[str, Any]:
    from encircle.learning.encoders import extractor

    if encoder is None:
        return extractor("flatten", 0, 0)
    return extractor("deepsets", encoder["neighbours"], encoder["width"])


def _zip_weights(path: Path) -> bytes:
    """The ``policy.pth`` entry of an SB3 zip, read without looking at anything else."""
    try:
        with zipfile.ZipFile(path) as archive:
            info = archive.getinfo("policy.pth")
            if info.file_size > MAX_ZIP_WEIGHTS_BYTES:
                raise PolicyError(
                    f"`{path}`: policy.pth claims {info.file_size} bytes, more than "
                    f"{MAX_ZIP_WEIGHTS_BYTES}"
                )
            return archive.read(info)
    except PolicyError:
        raise
    except KeyError:
        raise PolicyError(f"`{path}` has no policy.pth: not an SB3 policy zip") from None
    # Any other exception too: a mutated archive fails in zlib, in a header's fields, ...
    except Exception as err:
        raise PolicyError(f"cannot read the zip `{path}`: {err}") from None


def _torch_weights(data: bytes, path: Path) -> dict[str, Any]:
    import torch

    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    # Any exception: these are untrusted bytes, and torch's restricted unpickler fails on
    # mutated ones with whatever its parsing hits (IndexError, AttributeError, ...).
    except Exception as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise PolicyError(
            f"refused the weights in `{path}`: they are not plain tensors ({first})"
        ) from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PolicyError(f"the policy.pth of `{path}` is not a dict of tensors")
    return state


def _safetensors_weights(data: bytes, path: Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load

    try:
        return load(data)
    except (SafetensorError, ValueError, RuntimeError) as err:
        raise PolicyError(f"`{path}` is not a valid safetensors file: {err}") from None


def _load_trusted_zip(path: Path, sidecar: Path) -> Policy:
    """SB3's own loader: unpickles (executes) the zip's ``data``. Only behind ``trust=True``."""
    from stable_baselines3 import PPO

    try:
        meta = json.loads(sidecar.read_text())
    except (OSError, ValueError) as err:
        raise PolicyError(
            f"`{path}` needs its sidecar `{sidecar}` for the environment configuration: {err}"
        ) from None
    try:
        model = PPO.load(path, device="cpu")
    except Exception as err:
        raise PolicyError(f"stable-baselines3 could not load `{path}`: {err}") from None
    meta["architecture"] = _architecture(model.policy)
    meta.setdefault("obs_normalization", None)
    model.policy.set_training_mode(False)
    return Policy(path.stem, model.policy, meta)
