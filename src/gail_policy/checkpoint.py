"""The policy checkpoint (``models/grasp_policy.pt``): tensors + plain metadata, ``torch.load(weights_only=True)``.

Layout (format ``FORMAT``, version ``FORMAT_VERSION``): ``policy`` (the shipped generator's state dict, BC + GAIL
or BC only, see ``stage``), ``bc_policy`` (the BC network, for comparisons), ``obs_mean`` / ``obs_std`` (the
standardisation the networks expect), ``obs_dim``, ``act_dim``, ``hidden``, ``activation``, ``hand``,
``action_convention``, ``env_id``, ``env_kwargs``, ``versions`` and, when the dataset stores reset states,
``heldout_initial_states`` (those of the validation episodes: `policy eval` starts from them). The resumable
training state lives in a separate file (:func:`train_state_path`) so the shipped file stays small.
"""

from __future__ import annotations

import pickle
import zipfile
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hand_retarget_ros.config import find_shipped

from .networks import ObsNorm, PolicyNet

#: the shipped policy (train-policy's default output): the checkout's models/ beside src/, or where setup.py installs
#: it (share/hand_retarget_ros/models/, with its .json)
SHIPPED_CHECKPOINT = find_shipped("models/grasp_policy.pt")
FORMAT = "hand_retarget_ros.grasp_policy"
FORMAT_VERSION = 1
REQUIRED = ("format", "format_version", "obs_dim", "act_dim", "hidden", "obs_mean", "obs_std", "policy")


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
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, zipfile.BadZipFile, EOFError, ValueError, OSError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"policy checkpoint {path}: not a readable torch file ({first})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError(f"policy checkpoint {path}: not a {FORMAT} checkpoint")
    if ck.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"policy checkpoint {path}: format version {ck.get('format_version')}, expected {FORMAT_VERSION}"
        )
    missing = [k for k in REQUIRED if k not in ck]
    if missing:
        raise CheckpointError(f"policy checkpoint {path}: missing {', '.join(missing)}")
    return ck


def load_policy(
    path: str | Path, obs_dim: int | None = None, act_dim: int | None = None, which: str = "policy"
) -> LoadedPolicy:
    """Load ``which`` ("policy" or "bc_policy"); ``obs_dim`` / ``act_dim``: the environment's, checked."""
    path = Path(path)
    ck = read_checkpoint(path)
    if obs_dim is not None and int(ck["obs_dim"]) != obs_dim:
        raise CheckpointError(
            f"policy checkpoint {path}: observation size {ck['obs_dim']} but the environment's is {obs_dim}"
        )
    if act_dim is not None and int(ck["act_dim"]) != act_dim:
        raise CheckpointError(
            f"policy checkpoint {path}: action size {ck['act_dim']} but the environment's is {act_dim}"
        )
    if which not in ck:
        raise CheckpointError(f"policy checkpoint {path}: has no {which}")
    meta = PolicyMeta(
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
    net = PolicyNet(meta.obs_dim, meta.act_dim, meta.hidden)
    try:
        net.load_state_dict(ck[which])
    except (RuntimeError, KeyError, TypeError) as e:
        first = str(e).strip().splitlines()[0]
        raise CheckpointError(
            f"policy checkpoint {path}: {which} weights do not fit the stated sizes ({first})"
        ) from None
    mean = np.asarray(ck["obs_mean"], dtype=np.float32)
    std = np.asarray(ck["obs_std"], dtype=np.float32)
    if mean.shape != (meta.obs_dim,) or std.shape != (meta.obs_dim,):
        raise CheckpointError(
            f"policy checkpoint {path}: observation statistics of shape {mean.shape}, not ({meta.obs_dim},)"
        )
    held = ck.get("heldout_initial_states")
    held = None if held is None else np.asarray(held, dtype=np.float64)
    return LoadedPolicy(net.eval(), ObsNorm(mean, std), meta, path, held)
