"""The one reader of a demonstration dataset: Minari episodes, reset states and env kwargs; flat arrays for BC/GAIL.

Accepts the folder ``hand-retarget demos build --out DIR`` writes (``DIR/demos.json`` naming the dataset id and
the environment's kwargs, ``DIR/<id>/data`` the Minari data, ``DIR/initial_states.npy`` one reset state per
episode; :func:`gail_policy.demos.build_dataset` writes them under the names defined here), a bare Minari dataset
directory, or a dataset id under ``MINARI_DATASETS_PATH``.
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

DATASET_ID = "handretarget/grasp-v0"  # the Minari id `demos build` writes by default
BUILD_INDEX = "demos.json"  # written by `demos build`: dataset_id, bags, steps, env_kwargs, skipped
INITIAL_STATES_FILE = "initial_states.npy"  # written by `demos build`: GraspEnv(initial_states=...), one per episode


@dataclass
class DemoDataset:
    """A demonstration dataset as stored: the Minari dataset plus what `demos build` keeps beside it."""

    dataset: MinariDataset
    data_dir: Path  # the Minari ``data`` directory
    source: str  # the dataset path or id as given
    initial_states: np.ndarray | None = None  # (episodes, nstate + n_act): GraspEnv(initial_states=...), if stored
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make kwargs the demonstrations were built for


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


def hash_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_demos(spec: str | Path) -> DemoDataset:
    """The dataset at ``spec`` with, for a `demos build` folder, its initial states and env kwargs."""
    data = dataset_dir(spec)
    ds = MinariDataset(data)
    root, states, kwargs = Path(spec), None, {}
    if (root / BUILD_INDEX).is_file():
        kwargs = dict(json.loads((root / BUILD_INDEX).read_text()).get("env_kwargs", {}))
    if (root / INITIAL_STATES_FILE).is_file():
        states = np.load(root / INITIAL_STATES_FILE)
        if len(states) != ds.total_episodes:
            raise ValueError(
                f"{root / INITIAL_STATES_FILE}: {len(states)} initial states for {ds.total_episodes} episodes"
            )
    return DemoDataset(ds, data, str(spec), states, kwargs)


def load_transitions(spec: str | Path) -> DemoArrays:
    """All episodes of :func:`load_demos`'s dataset; each episode's final observation (after its last action) is
    dropped."""
    d = load_demos(spec)
    obs, act, ep = [], [], []
    for i, e in enumerate(d.dataset.iterate_episodes()):
        o = np.asarray(e.observations, dtype=np.float32)
        a = np.asarray(e.actions, dtype=np.float32)
        if o.ndim != 2 or a.ndim != 2:
            raise ValueError(f"{spec}: episode {e.id} has non-flat observations {o.shape} or actions {a.shape}")
        obs.append(o[: len(a)])
        act.append(a)
        ep.append(np.full(len(a), i, dtype=np.int64))
    if not obs:
        raise ValueError(f"{spec}: the dataset has no episodes")
    digest = hash_dir(d.data_dir)
    if d.initial_states is not None:
        digest = hashlib.sha256((digest + hash_file(Path(spec) / INITIAL_STATES_FILE)).encode()).hexdigest()
    return DemoArrays(
        np.concatenate(obs), np.concatenate(act), np.concatenate(ep), d.source, digest, d.initial_states, d.env_kwargs
    )
