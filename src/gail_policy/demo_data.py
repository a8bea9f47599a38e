"""Read a Minari demonstration dataset into (observation, action, episode) arrays for BC and GAIL.

Accepts the folder ``hand-retarget demos build --out DIR`` writes (``DIR/demos.json`` naming the dataset id and
the environment's kwargs, ``DIR/<id>/data`` the Minari data, ``DIR/initial_states.npy`` one reset state per
episode), a bare Minari dataset directory, or a dataset id under ``MINARI_DATASETS_PATH``.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import minari
import numpy as np
from minari import MinariDataset

BUILD_INDEX = "demos.json"  # written by `demos build` (gail_policy.demos): dataset_id, env_kwargs
INITIAL_STATES = "initial_states.npy"  # written by `demos build`: GraspEnv(initial_states=...), one per episode


@dataclass(frozen=True)
class DemoArrays:
    """Transitions of the demonstrations: ``obs[i]`` is the observation at which ``act[i]`` was taken."""

    obs: np.ndarray  # (N, obs_dim) float32
    act: np.ndarray  # (N, act_dim) float32
    episode: np.ndarray  # (N,) int: index of the transition's episode
    source: str  # the dataset path or id as given
    sha256: str  # hash of the dataset's files (order-independent of the directory listing)
    initial_states: np.ndarray | None = None  # (episodes, state size): each episode's reset state, if stored
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make kwargs the demonstrations were built for

    @property
    def episodes(self) -> int:
        return int(np.unique(self.episode).size)


def dataset_dir(spec: str | Path) -> Path:
    """The Minari ``data`` directory for a `demos build` folder, a dataset directory, its ``data`` folder or an id."""
    p = Path(spec)
    if (p / BUILD_INDEX).is_file():
        p = p / json.loads((p / BUILD_INDEX).read_text())["dataset_id"]
    for cand in (p / "data", p):
        if (cand / "metadata.json").is_file():
            return cand
    root = Path(minari.storage.get_dataset_path(str(spec))) / "data"
    if (root / "metadata.json").is_file():
        return root
    raise FileNotFoundError(f"{spec}: not a Minari dataset (no metadata.json in it, its data/ folder or {root})")


def hash_dir(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(q for q in path.rglob("*") if q.is_file()):
        h.update(os.fsencode(f.relative_to(path)))
        with f.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def load_transitions(spec: str | Path) -> DemoArrays:
    """All episodes of a Minari dataset; each episode's final observation (after its last action) is dropped."""
    data = dataset_dir(spec)
    ds = MinariDataset(data)
    obs, act, ep = [], [], []
    for i, e in enumerate(ds.iterate_episodes()):
        o = np.asarray(e.observations, dtype=np.float32)
        a = np.asarray(e.actions, dtype=np.float32)
        if o.ndim != 2 or a.ndim != 2:
            raise ValueError(f"{spec}: episode {e.id} has non-flat observations {o.shape} or actions {a.shape}")
        obs.append(o[: len(a)])
        act.append(a)
        ep.append(np.full(len(a), i, dtype=np.int64))
    if not obs:
        raise ValueError(f"{spec}: the dataset has no episodes")
    digest = hash_dir(data)
    root, states, kwargs = Path(spec), None, {}
    if (root / BUILD_INDEX).is_file():
        kwargs = dict(json.loads((root / BUILD_INDEX).read_text()).get("env_kwargs", {}))
    if (root / INITIAL_STATES).is_file():
        states = np.load(root / INITIAL_STATES)
        if len(states) != len(obs):
            raise ValueError(f"{root / INITIAL_STATES}: {len(states)} initial states for {len(obs)} episodes")
        digest = hashlib.sha256((digest + hash_dir_file(root / INITIAL_STATES)).encode()).hexdigest()
    return DemoArrays(np.concatenate(obs), np.concatenate(act), np.concatenate(ep), str(spec), digest, states, kwargs)


def hash_dir_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
