"""The policy checkpoint (``models/grasp_policy.pt``): tensors + plain metadata, ``torch.load(weights_only=True)``.

Layout (format ``FORMAT``, version ``FORMAT_VERSION``): ``policy`` (the shipped generator's state dict, BC + GAIL
or BC only, see ``stage``), ``bc_policy`` (the BC network, for comparisons), ``obs_mean`` / ``obs_std`` (the
standardisation the networks expect), ``obs_dim``, ``act_dim``, ``hidden``, ``activation``, ``hand``,
``action_convention``, ``env_id``, ``env_kwargs``, ``versions`` and, when the dataset stores reset states,
``heldout_initial_states`` (those of the validation episodes: `policy eval` starts from them). The resumable
training state lives in a separate file (:func:`train_state_path`) so the shipped file stays small.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gail_policy.networks import ObsNorm, PolicyNet
from hand_retarget_ros.config import find_shipped

#: the shipped policy (train-policy's default output): the checkout's models/ beside src/, or where setup.py installs
#: it (share/hand_retarget_ros/models/, with its .json)
SHIPPED_CHECKPOINT = find_shipped("models/grasp_policy.pt")
FORMAT = "hand_retarget_ros.grasp_policy"
FORMAT_VERSION = 1
REQUIRED = ("format", "format_version", "obs_dim", "act_dim", "hidden", "obs_mean", "obs_std", "policy")
#: the type of each entry a checkpoint may hold (a file of the right format with the wrong content is refused)
TYPES: dict[str, type | tuple[type, ...]] = {
    "obs_dim": int,
    "act_dim": int,
    "hidden": (list, tuple),
    "obs_mean": torch.Tensor,
    "obs_std": torch.Tensor,
    "policy": dict,
    "bc_policy": dict,
    "heldout_initial_states": torch.Tensor,
    "env_id": str,
    "env_kwargs": dict,
    "versions": dict,
}


class CheckpointError(ValueError):
    """A policy checkpoint that cannot be used; the message is one line naming the file."""


@dataclass(frozen=True)
class PolicyMeta:
    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...]
    hand: str = ""
    action_convention: str = ""
    env_id: str = ""
    stage: str = "bc"  # "bc" or "bc+gail": which network ``policy`` holds
    versions: dict[str, str] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make kwargs of the training environment


@dataclass
class LoadedPolicy:
    """A policy ready to act on raw observations (standardisation included, actions clipped to [-1, 1])."""

    net: PolicyNet
    norm: ObsNorm
    meta: PolicyMeta
    path: Path
    heldout_initial_states: np.ndarray | None = None  # reset states of demonstrations not trained on

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(self.norm.apply(obs))
        return np.clip(self.net(x).numpy(), -1.0, 1.0)


def versions() -> dict[str, str]:
    """The trainer's library versions, from the installed distributions (no import of the libraries)."""
    return {"torch": str(torch.__version__)} | {
        name: metadata.version(dist)
        for name, dist in (
            ("stable_baselines3", "stable-baselines3"),
            ("sb3_contrib", "sb3-contrib"),
            ("gymnasium", "gymnasium"),
        )
    }


def train_state_path(path: str | Path) -> Path:
    """``models/grasp_policy.pt`` -> ``models/grasp_policy.train.pt`` (TRPO, discriminator, optimisers, history)."""
    p = Path(path)
    return p.with_name(p.stem + ".train.pt")


def save_policy(
    path: str | Path,
    meta: PolicyMeta,
    norm: ObsNorm,
    policy: PolicyNet,
    bc_policy: PolicyNet | None = None,
    heldout_initial_states: np.ndarray | None = None,
) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ck: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "obs_dim": meta.obs_dim,
        "act_dim": meta.act_dim,
        "hidden": list(meta.hidden),
        "activation": "tanh",
        "hand": meta.hand,
        "action_convention": meta.action_convention,
        "env_id": meta.env_id,
        "stage": meta.stage,
        "versions": dict(meta.versions),
        "env_kwargs": dict(meta.env_kwargs),
        "obs_mean": torch.as_tensor(norm.mean),
        "obs_std": torch.as_tensor(norm.std),
        "policy": policy.state_dict(),
    }
    if bc_policy is not None:
        ck["bc_policy"] = bc_policy.state_dict()
    if heldout_initial_states is not None and len(heldout_initial_states):
        ck["heldout_initial_states"] = torch.as_tensor(np.asarray(heldout_initial_states, dtype=np.float64))
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ck, tmp)
    tmp.replace(path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw dict, with one-line errors for a missing, corrupt or foreign file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"policy checkpoint {path}: no such file")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": the error below says it all
            warnings.simplefilter("ignore")
            ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - a text file, a foreign zip or pickle: torch's unpickler raises anything
        raise CheckpointError(f"policy checkpoint {path}: not a readable torch file ({torch_load_error(e)})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"policy checkpoint {path}: not a {FORMAT} checkpoint")
    if ck.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"policy checkpoint {path}: format version {ck.get('format_version')}, expected {FORMAT_VERSION}"
        )
    missing = [k for k in REQUIRED if k not in ck]
    if missing:
        raise CheckpointError(f"policy checkpoint {path}: missing {', '.join(missing)}")
    wrong = [f"{k} ({type(ck[k]).__name__})" for k, t in TYPES.items() if k in ck and not isinstance(ck[k], t)]
    if wrong:
        raise CheckpointError(f"policy checkpoint {path}: wrong type of {', '.join(wrong)}")
    return ck


def torch_load_error(e: Exception) -> str:
    """One line of why ``torch.load`` refused a file (its weights-only unpickler's long advice left out)."""
    text = str(e).strip()
    m = re.search(r"WeightsUnpickler error:\s*(.+?)\s*(?:\n\s*\n|$)", text, re.S)
    if m:  # a pickle of something other than tensors and plain values, or not a pickle at all
        return f"not weights-only data: {' '.join(m.group(1).split())}"
    first = text.splitlines()[0] if text else ""
    if isinstance(e, (RuntimeError, OSError)) and first:  # torch's and the OS's messages stand alone
        return first
    return f"{type(e).__name__}: {first}" if first else type(e).__name__


def load_policy(
    path: str | Path, obs_dim: int | None = None, act_dim: int | None = None, which: str = "policy"
) -> LoadedPolicy:
    """Load ``which`` ("policy" or "bc_policy"); ``obs_dim`` / ``act_dim``: the environment's, checked."""
    path = Path(path)
    ck = read_checkpoint(path)
    if which not in ck:
        raise CheckpointError(f"policy checkpoint {path}: has no {which}")
    try:
        meta = _meta(ck, which)
        mean = np.asarray(ck["obs_mean"], dtype=np.float32)
        std = np.asarray(ck["obs_std"], dtype=np.float32)
        held = ck.get("heldout_initial_states")
        held = None if held is None else np.asarray(held, dtype=np.float64)
    except (TypeError, ValueError, AttributeError) as e:  # a value of the wrong type
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"policy checkpoint {path}: malformed content ({first})") from None
    if obs_dim is not None and meta.obs_dim != obs_dim:
        raise CheckpointError(
            f"policy checkpoint {path}: observation size {meta.obs_dim} but the environment's is {obs_dim}"
        )
    if act_dim is not None and meta.act_dim != act_dim:
        raise CheckpointError(
            f"policy checkpoint {path}: action size {meta.act_dim} but the environment's is {act_dim}"
        )
    net = PolicyNet(meta.obs_dim, meta.act_dim, meta.hidden)
    try:
        net.load_state_dict(ck[which])
    except (RuntimeError, KeyError, TypeError, AttributeError) as e:
        text = " ".join(str(e).split())  # torch's is several lines: "Error(s) in loading ...", then the keys
        first = text[:300] + ("..." if len(text) > 300 else "") if text else type(e).__name__
        raise CheckpointError(
            f"policy checkpoint {path}: {which} weights do not fit the stated sizes ({first})"
        ) from None
    if mean.shape != (meta.obs_dim,) or std.shape != (meta.obs_dim,):
        raise CheckpointError(
            f"policy checkpoint {path}: observation statistics of shape {mean.shape}, not ({meta.obs_dim},)"
        )
    return LoadedPolicy(net.eval(), ObsNorm(mean, std), meta, path, held)


def _meta(ck: dict[str, Any], which: str) -> PolicyMeta:
    return PolicyMeta(
        obs_dim=int(ck["obs_dim"]),
        act_dim=int(ck["act_dim"]),
        hidden=tuple(int(h) for h in ck["hidden"]),
        hand=str(ck.get("hand", "")),
        action_convention=str(ck.get("action_convention", "")),
        env_id=str(ck.get("env_id", "")),
        stage=str(ck.get("stage", "")) if which == "policy" else "bc",
        versions={str(k): str(v) for k, v in dict(ck.get("versions", {})).items()},
        env_kwargs=dict(ck.get("env_kwargs", {})),
    )
