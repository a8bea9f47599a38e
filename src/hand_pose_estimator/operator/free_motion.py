"""Free human hand motion through the range of motion, on the independent human hand (human_hand.py): each finger
alone, thumb opposition to each fingertip, fist / open hand, spread / close, wrist rotations and a seeded random
mix, as (T, 21, 3) world skeletons where the operator's hand is in the default scene (palm down above the table,
fingers along +y). Minimum-jerk moves between key poses. ``write_motion_bag`` makes a skeleton bag of one for
``hand-retarget replay``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from hand_pose_estimator.noise import SkeletonNoise
from hand_pose_estimator.operator.human_hand import (
    DEFAULT_WRIST_POS,
    FINGER_NAMES,
    JOINT_INDEX,
    ROM_LOWER,
    ROM_UPPER,
    HandPose,
    HandShape,
    HumanHand,
    clip_to_rom,
)
from hand_pose_estimator.operator.synth_bag import write_skeleton_stream
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.model.skeleton import CameraExtrinsics

SEQUENCE_NAMES = ("finger_flexion", "opposition", "fist_open", "spread_close", "wrist", "free")
OPPOSITION_GAP = 0.008  # m between the thumb tip and the fingertip keypoints when the pads touch


@dataclass
class MotionSequence:
    """One named free-motion sequence of one subject."""

    name: str
    keypoints: np.ndarray  # (T, 21, 3) world
    joints: np.ndarray  # (T, 21) the human joint angles (human_hand.JOINT_NAMES), radians
    wrist_rotvec: np.ndarray  # (T, 3)
    rate_hz: float
    shape: HandShape


def relaxed() -> np.ndarray:
    """A relaxed hand: fingers slightly curled, thumb alongside the index."""
    d = {"thumb_cmc_abd": 10, "thumb_mcp_flex": 10, "thumb_ip": 10}
    for f in FINGER_NAMES:
        d.update({f"{f}_mcp_flex": 15, f"{f}_pip": 20, f"{f}_dip": 10})
    return HandPose.from_dict(d).joints


def curl(q: np.ndarray, finger: str, frac: float = 1.0) -> np.ndarray:
    """``q`` with ``finger`` (or "thumb") curled to ``frac`` of its flexion ROM."""
    q = q.copy()
    names = ("cmc_flex", "mcp_flex", "ip") if finger == "thumb" else ("mcp_flex", "pip", "dip")
    for n in names:
        i = JOINT_INDEX[f"{finger}_{n}"]
        q[i] = frac * ROM_UPPER[i]
    if finger != "thumb":
        q[JOINT_INDEX[f"{finger}_mcp_abd"]] = 0.0
    return q


def opposition(hand: HumanHand, finger: str, q0: np.ndarray | None = None) -> np.ndarray:
    """The pose where the thumb pad meets ``finger``'s pad: thumb (5 DoF) and that finger's flexion solved within
    the ROM for a tip-to-tip gap of :data:`OPPOSITION_GAP`, near a typical opposition posture."""
    q0 = relaxed() if q0 is None else q0
    fi = FINGER_NAMES.index(finger)
    tip = 8 + 4 * fi
    idx = np.r_[0:5, [JOINT_INDEX[f"{finger}_{n}"] for n in ("mcp_flex", "pip", "dip")]]
    prior = np.radians([30.0, 25.0, 20.0, 0.0, 20.0, 45.0, 50.0, 25.0])

    def resid(z):
        q = q0.copy()
        q[idx] = z
        k = hand.keypoints(HandPose(q))
        d = k[4] - k[tip]
        n = np.linalg.norm(d)
        return np.r_[d * (1 - OPPOSITION_GAP / max(n, 1e-9)), 0.01 * (z - prior)]

    sol = least_squares(resid, np.clip(prior, ROM_LOWER[idx], ROM_UPPER[idx]), bounds=(ROM_LOWER[idx], ROM_UPPER[idx]))
    q = q0.copy()
    q[idx] = sol.x
    return q


def min_jerk(q0: np.ndarray, q1: np.ndarray, n: int) -> np.ndarray:
    """(n, ...) from just after ``q0`` to ``q1`` on a minimum-jerk profile."""
    s = (np.arange(1, n + 1) / n).reshape((-1,) + (1,) * np.ndim(q0))
    s = s**3 * (10 - 15 * s + 6 * s * s)
    return q0 + (q1 - q0) * s


def through(keys: list[np.ndarray], durations: list[float], rate_hz: float) -> np.ndarray:
    """Minimum-jerk path through key poses (the first included), ``durations[i]`` s from key i to key i+1."""
    out = [keys[0][None]]
    for a, b, dt in zip(keys[:-1], keys[1:], durations, strict=True):
        out.append(min_jerk(a, b, max(2, int(round(dt * rate_hz)))))
    return np.concatenate(out)


def _sequences(hand: HumanHand, rate_hz: float, rng: np.random.Generator, move_s: float, free_s: float):
    r = relaxed()
    zero_w = np.zeros(3)
    t = lambda k: rng.uniform(0.85, 1.15) * move_s * k  # noqa: E731  (per-move timing variation)
    # each finger alone: relaxed -> full curl -> relaxed
    keys = [r]
    for f in ("thumb",) + FINGER_NAMES:
        keys += [curl(r, f), r]
    yield "finger_flexion", through(keys, [t(1) for _ in keys[1:]], rate_hz), None
    # thumb opposition to each fingertip in turn
    keys = [r]
    for f in FINGER_NAMES:
        keys += [opposition(hand, f, r), r]
    yield "opposition", through(keys, [t(1) for _ in keys[1:]], rate_hz), None
    # fist / open hand (open: fingers straight, slight MCP hyperextension, thumb out)
    opened = HandPose.from_dict(
        {"thumb_cmc_flex": -10, "thumb_cmc_abd": 5, **{f"{f}_mcp_flex": -10 for f in FINGER_NAMES}}
    ).joints
    fist = r.copy()
    for f in FINGER_NAMES:
        fist = curl(fist, f, 0.95)
    fist[:5] = np.radians([40.0, 20.0, 50.0, 0.0, 60.0])  # thumb wrapped over the curled fingers
    keys = [r, opened, fist, opened, fist, r]
    yield "fist_open", through(keys, [t(1) for _ in keys[1:]], rate_hz), None
    # spread / close: abduction away from the middle finger (index radial, ring and little ulnar), thumb out
    spread, close = opened.copy(), opened.copy()
    for f, sgn in zip(FINGER_NAMES, (-1.0, 0.0, 1.0, 1.0), strict=True):
        spread[JOINT_INDEX[f"{f}_mcp_abd"]] = sgn * np.radians(20.0)
        close[JOINT_INDEX[f"{f}_mcp_abd"]] = -sgn * np.radians(5.0)
    spread[JOINT_INDEX["thumb_cmc_flex"]] = np.radians(-15.0)
    keys = [r, spread, close, spread, close, r]
    yield "spread_close", through(keys, [t(1) for _ in keys[1:]], rate_hz), None
    # wrist: pronation/supination (about the forearm, y), flexion/extension (about x), radial/ulnar deviation (z)
    rot_keys = [zero_w]
    for axis, (lo, hi) in zip(np.eye(3)[[1, 0, 2]], ((-60.0, 60.0), (-50.0, 50.0), (-20.0, 25.0)), strict=True):
        rot_keys += [axis * np.radians(lo), axis * np.radians(hi), zero_w]
    dur = [t(1) for _ in rot_keys[1:]]
    rv = through(rot_keys, dur, rate_hz)
    yield "wrist", np.repeat(r[None], len(rv), 0), rv
    # free: a random walk of all joints within the ROM (DIP loosely coupled to PIP, as in most people)
    keys, dur = [r], []
    while sum(dur) < free_s:
        q = rng.uniform(ROM_LOWER, ROM_UPPER)
        for f in FINGER_NAMES:
            q[JOINT_INDEX[f"{f}_dip"]] = 0.6 * q[JOINT_INDEX[f"{f}_pip"]] * 80 / 110 + rng.uniform(-0.2, 0.2)
        keys.append(clip_to_rom(q))
        dur.append(rng.uniform(0.6, 1.2))
    keys.append(r)
    dur.append(0.8)
    yield "free", through(keys, dur, rate_hz), None


def free_motion_sequences(
    rate_hz: float = 30.0,
    seed: int = 0,
    *,
    shape: HandShape | None = None,
    names: tuple[str, ...] = SEQUENCE_NAMES,
    wrist_pos: np.ndarray = DEFAULT_WRIST_POS,
    move_s: float = 0.9,
    free_s: float = 10.0,
) -> list[MotionSequence]:
    """The free-motion sequences (:data:`SEQUENCE_NAMES`) of one subject: ``shape`` or a random one from ``seed``
    (which also draws the timing and the free mix). ``move_s`` seconds per move between key poses."""
    rng = np.random.default_rng(seed)
    shape = shape if shape is not None else HandShape.random(rng)
    hand = HumanHand(shape)
    out = []
    for name, q, rv in _sequences(hand, rate_hz, rng, move_s, free_s):
        if name not in names:
            continue
        rv = np.zeros((len(q), 3)) if rv is None else rv
        kp = hand.keypoints(HandPose(q, np.asarray(wrist_pos, float), rv))
        out.append(MotionSequence(name, kp, q, rv, rate_hz, shape))
    return out


def concatenate(seqs: list[MotionSequence], name: str = "all") -> MotionSequence:
    """Several sequences of one subject, one after the other (their rates must agree)."""
    rates = {s.rate_hz for s in seqs}
    if len(rates) != 1:
        raise ValueError(f"sequences at different rates {sorted(rates)}")
    return MotionSequence(
        name,
        np.concatenate([s.keypoints for s in seqs]),
        np.concatenate([s.joints for s in seqs]),
        np.concatenate([s.wrist_rotvec for s in seqs]),
        seqs[0].rate_hz,
        seqs[0].shape,
    )


def write_motion_bag(
    path: str | Path,
    seq: MotionSequence,
    camera: CameraExtrinsics,
    frame_id: str,
    overwrite: bool = False,
    t0_ns: int = 1_700_000_000_000_000_000,
    noise: SkeletonNoise | None = None,
    seed: int = 0,
) -> int:
    """``seq`` as a skeleton bag like ``hand_pose_estimator.operator.synth_bag``'s: /hand_pose/skeleton PoseArrays
    in the camera
    optical frame ``frame_id`` (with ``noise``: the HPE noise model applied, dropped frames empty) and the ground
    truth on /hand_pose/skeleton_gt. Returns the number of dropped frames."""
    gt = camera.to_camera(seq.keypoints)
    cam, dropped = gt, np.zeros(len(gt), bool)
    if noise is not None:
        cam, dropped = noise.apply(gt, seq.rate_hz, np.random.default_rng(seed + 7919))
    stamps = t0_ns + np.round(np.arange(len(gt)) * 1e9 / seq.rate_hz).astype(np.int64)
    with BagWriter(path, overwrite=overwrite) as w:
        write_skeleton_stream(w, stamps, cam, dropped, gt, frame_id)
    return int(dropped.sum())
