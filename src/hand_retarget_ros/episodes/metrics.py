"""Grasp metrics of the paper's §6.2 (docs/contracts.md §7): lifting frames, sequence of interest, lifting
ratio, trajectory success."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MetricsConfig:
    touch: float = 0.01  # m: a point "touches" / is "close to" the object within this distance
    lifted: float = 0.01  # m: the object is "above the table" when raised this much from rest
    palm_max: float = 0.2  # m: palm-object distance bound of a lifting frame
    success_height: float = 0.17  # m: a lift this high makes the trajectory successful
    interest_points: int = 2  # the sequence of interest starts when this many of the 6 points touch


#: s after the last skeleton that an episode's frames still count (docs/contracts.md §7 scores the demonstration): the
#: pipeline's latency fits well inside; the hand relaxing after the stream has stopped (the retarget node's
#: skeleton_timeout_s, 0.5 s, then the sim's watchdog, 0.5 s) does not
SCORE_TAIL_S = 0.5


def scored_frames(frame_t: np.ndarray, last_skeleton_t: float | None, tail: float = SCORE_TAIL_S) -> int:
    """How many of an episode's frames (receipt times ``frame_t``, ascending, in seconds or any unit that
    ``last_skeleton_t`` and ``tail`` share) are scored: those up to ``tail`` after the last skeleton; all of
    them when no skeleton time is known."""
    if last_skeleton_t is None:
        return len(frame_t)
    return int(np.searchsorted(np.asarray(frame_t, float), last_skeleton_t + tail, side="right"))


def lifting_mask(height: np.ndarray, contact: np.ndarray, cfg: MetricsConfig | None = None) -> np.ndarray:
    """(T,) bool: the lifting frames of a trajectory -- the object raised more than ``cfg.lifted`` above rest
    (``height``, (T,) m), the palm within ``cfg.palm_max`` and at least one of the 6 points touching (``contact``,
    (T, 6) distances, palm first)."""
    cfg = cfg or MetricsConfig()
    height = np.asarray(height, float)
    contact = np.asarray(contact, float).reshape(len(height), -1)
    return (height > cfg.lifted) & (contact[:, 0] < cfg.palm_max) & (contact < cfg.touch).any(axis=1)


def episode_metrics(object_z: np.ndarray, rest_z: float, contact: np.ndarray, cfg: MetricsConfig | None = None) -> dict:
    """Metrics of one trajectory: object_z (T,) object centre height; contact (T, 6) distances of
    palm + 5 tips to the object surface (palm first)."""
    cfg = cfg or MetricsConfig()
    object_z = np.asarray(object_z, float)
    contact = np.asarray(contact, float)
    t_len = len(object_z)
    if t_len == 0:
        return {
            "frames": 0,
            "interest_frames": 0,
            "lifting_frames": 0,
            "lifting_ratio": 0.0,
            "success": False,
            "max_lift": 0.0,
            "interest_start": None,
        }
    height = object_z - rest_z
    touching = contact < cfg.touch
    lifting = lifting_mask(height, contact, cfg)
    start_idx = np.flatnonzero(touching.sum(axis=1) >= cfg.interest_points)
    if start_idx.size:
        s = int(start_idx[0])
        interest = t_len - s
        lift_frames = int(lifting[s:].sum())
    else:
        s, interest, lift_frames = None, 0, 0
    success = bool(lifting[-1] or height.max() > cfg.success_height)
    return {
        "frames": int(t_len),
        "interest_start": s,
        "interest_frames": int(interest),
        "lifting_frames": lift_frames,
        "lifting_ratio": float(lift_frames / interest) if interest else 0.0,
        "success": success,
        "max_lift": float(height.max()),
    }
