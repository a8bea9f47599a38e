"""Skeleton noise models: what a depth hand pose estimator gets wrong, applied to ground-truth skeletons.

Every model is a :class:`SkeletonNoise`: ``apply(skel_cam, rate_hz, rng)`` takes a ``(T, 21, 3)`` skeleton
sequence in the camera optical frame (metres, z = depth) and returns a noisy copy and a ``(T,)`` mask of
dropped frames (no hand detected). Models are seeded only through ``rng``, so a seed reproduces a sequence.
docs/noise_models.md describes each model, the HPE failure it imitates and its parameters; the spec strings
of ``--noise`` are parsed by :func:`hand_pose_estimator.noise_registry.make_noise`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from hand_retarget_ros.model.skeleton import FINGER_JOINTS

TIPS = np.array([4, 8, 12, 16, 20])
N_FINGERS = len(FINGER_JOINTS)


class SkeletonNoise(ABC):
    """A noise model of skeleton estimates (the common interface of every ``--noise`` model)."""

    @abstractmethod
    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copy of the (T, 21, 3) camera-frame skeletons and a (T,) bool mask of dropped frames."""


def ou_process(t_len: int, shape: tuple[int, ...], std: float, tau_s: float, rate_hz: float, rng) -> np.ndarray:
    """(T, *shape) stationary Ornstein-Uhlenbeck samples: std ``std``, correlation time ``tau_s``."""
    a = np.exp(-1.0 / (rate_hz * tau_s))
    q = np.sqrt(1 - a * a)
    out = np.empty((t_len, *shape))
    x = rng.normal(0, std, shape)
    for t in range(t_len):  # AR(1) recursion: sequential by nature, T is small
        x = a * x + q * rng.normal(0, std, shape)
        out[t] = x
    return out


def jitter_noise(shape: tuple[int, ...], jitter: float, depth_factor: float, rng) -> np.ndarray:
    """White per-joint noise of std ``jitter`` (m) on x, y and ``depth_factor`` times that on the optical z."""
    return rng.normal(0, jitter, shape) * np.array([1.0, 1.0, depth_factor])


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` normalised along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: ``v`` (..., 3) rotated by ``angle`` (...) rad about the unit ``axis`` (..., 3)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, -1, keepdims=True) * (1 - c)


def straighten(prev: np.ndarray, bone: np.ndarray, keep: np.ndarray, *distal: np.ndarray) -> tuple[np.ndarray, ...]:
    """``bone`` (and the ``distal`` bones, rigidly) turned towards ``prev``'s direction, so that the angle
    between them (the joint's flexion) becomes ``keep`` times what it was."""
    axis = unit(np.cross(bone, prev))
    turn = (1 - keep) * np.arccos(np.clip(np.sum(unit(prev) * unit(bone), -1), -1, 1))
    return tuple(rotate(b, axis, turn) for b in (bone, *distal))


def palm_frames(skel: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal palm frames (columns) from the wrist, middle, index and pinky MCPs."""
    x = unit(skel[:, 9] - skel[:, 0])
    z = unit(np.cross(x, skel[:, 17] - skel[:, 5]))
    return np.stack([x, np.cross(z, x), z], -1)


def episodes(t_len: int, rate_hz: float, per_s: float, dur_s: tuple[float, float], rng) -> list[tuple[int, int]]:
    """Frame ranges [start, end) of episodes starting at ``per_s`` per second, lasting U(dur_s) seconds."""
    starts = np.flatnonzero(rng.random(t_len) < per_s / rate_hz)
    lengths = np.maximum(1, np.round(rng.uniform(*dur_s, starts.size) * rate_hz).astype(int))
    return [(int(s), int(min(t_len, s + n))) for s, n in zip(starts, lengths)]


@dataclass
class HPENoise(SkeletonNoise):
    """``hpe``: a generic depth HPE (per-joint jitter and drifting bias, hand offset, tip outliers, drops)."""

    jitter: float = 0.002  # m, std of white noise per joint
    depth_factor: float = 1.5  # depth (optical z) noise relative to x, y
    bias: float = 0.006  # m, stationary std of each joint's drifting bias
    hand_bias: float = 0.005  # m, stationary std of the common drifting offset
    tau: float = 0.8  # s, correlation time of the drift
    outlier_prob: float = 0.02  # per fingertip per frame
    outlier_size: tuple[float, float] = (0.02, 0.05)  # m
    outlier_frames: tuple[int, int] = (1, 4)
    drop_prob: float = 0.01  # frames with no detection

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copy of (T, 21, 3) and a (T,) mask of dropped frames."""
        t_len, nj, _ = skel_cam.shape
        axis = np.array([1.0, 1.0, self.depth_factor])
        a = np.exp(-1.0 / (rate_hz * self.tau))
        q = np.sqrt(1 - a * a)
        bias = np.empty((t_len, nj, 3))
        hand = np.empty((t_len, 3))
        b = rng.normal(0, self.bias, (nj, 3))
        c = rng.normal(0, self.hand_bias, 3)
        for t in range(t_len):  # AR(1) recursion: sequential by nature, T is small
            b = a * b + q * rng.normal(0, self.bias, (nj, 3))
            c = a * c + q * rng.normal(0, self.hand_bias, 3)
            bias[t], hand[t] = b, c
        noisy = skel_cam + (bias + hand[:, None, :] + rng.normal(0, self.jitter, skel_cam.shape)) * axis
        starts = np.argwhere(rng.random((t_len, TIPS.size)) < self.outlier_prob)
        for t, k in starts:
            d = rng.normal(size=3)
            d *= rng.uniform(*self.outlier_size) / np.linalg.norm(d)
            noisy[t : t + rng.integers(*self.outlier_frames, endpoint=True), TIPS[k]] += d
        dropped = rng.random(t_len) < self.drop_prob
        return noisy, dropped


@dataclass
class FingerDrift(SkeletonNoise):
    """``finger-drift``: a finger estimated consistently a bit more/less bent or spread for seconds (the
    HPE's per-finger pose bias), each finger's chain rotated rigidly about its first joint (MCP; thumb CMC)."""

    flexion_deg: float = 12.0  # deg, stationary std of each finger's flexion offset
    abduction_deg: float = 8.0  # deg, stationary std of each finger's abduction (spread) offset
    tau: float = 2.5  # s, correlation time of the offsets
    jitter: float = 0.002  # m, white noise per joint
    depth_factor: float = 1.5  # depth jitter relative to x, y

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        t_len = len(skel_cam)
        std = np.radians([self.flexion_deg, self.abduction_deg])
        ang = ou_process(t_len, (N_FINGERS, 2), 1.0, self.tau, rate_hz, rng) * std  # (T, 5, 2) rad
        root = skel_cam[:, FINGER_JOINTS[:, 0]]  # (T, 5, 3)
        chain = skel_cam[:, FINGER_JOINTS[:, 1:]] - root[:, :, None]  # (T, 5, 3, 3)
        normal = unit(np.cross(skel_cam[:, 5] - skel_cam[:, 0], skel_cam[:, 17] - skel_cam[:, 0]))[:, None]
        flex_axis = unit(np.cross(normal, chain[:, :, 0]))  # lateral axis: perpendicular to palm normal and bone
        abd_axis = np.broadcast_to(normal, flex_axis.shape)
        for axis, k in ((flex_axis, 0), (abd_axis, 1)):
            chain = rotate(chain, axis[:, :, None], ang[:, :, None, k])
        noisy = skel_cam.copy()
        noisy[:, FINGER_JOINTS[:, 1:]] = root[:, :, None] + chain
        noisy += jitter_noise(skel_cam.shape, self.jitter, self.depth_factor, rng)
        return noisy, np.zeros(t_len, bool)


@dataclass
class ShortTips(SkeletonNoise):
    """``short-tips``: distal segments estimated short (tips pulled towards the palm, ``mode="short"``) or the
    fingers estimated too open (distal joints straightened, ``mode="open"``), the classic depth-HPE failure on
    thin, self-occluded fingertips. Each finger gets a factor f drifting slowly in [scale_min, scale_max]."""

    mode: str = "short"  # "short": tip bone length x f, DIP bone x 1-(1-f)*dip_share; "open": flexion x f
    scale_min: float = 0.6  # lowest factor f
    scale_max: float = 0.8  # highest factor f
    dip_share: float = 0.4  # how much of the tip's change the bone / joint before it gets
    tau: float = 3.0  # s, correlation time of each finger's factor
    jitter: float = 0.002  # m, white noise per joint
    depth_factor: float = 1.5  # depth jitter relative to x, y

    def __post_init__(self) -> None:
        if self.mode not in ("short", "open"):
            raise ValueError(f"short-tips: mode must be 'short' or 'open', got {self.mode!r}")
        if not 0 <= self.scale_min <= self.scale_max:
            raise ValueError(f"short-tips: need 0 <= scale_min <= scale_max, got {self.scale_min}, {self.scale_max}")

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        t_len = len(skel_cam)
        u = ndtr(ou_process(t_len, (N_FINGERS,), 1.0, self.tau, rate_hz, rng))  # uniform marginal in [0, 1]
        f_tip = (self.scale_min + (self.scale_max - self.scale_min) * u)[..., None]  # (T, 5, 1)
        f_dip = 1 - (1 - f_tip) * self.dip_share
        j = skel_cam[:, FINGER_JOINTS]  # (T, 5, 4, 3): root, PIP, DIP, tip (thumb: CMC, MCP, IP, tip)
        b1, b2, b3 = j[:, :, 1] - j[:, :, 0], j[:, :, 2] - j[:, :, 1], j[:, :, 3] - j[:, :, 2]
        if self.mode == "short":
            b2, b3 = b2 * f_dip, b3 * f_tip
        else:  # the flexion at the PIP reduced by f_dip (the distal chain turned with it), then at the DIP by f_tip
            b2, b3 = straighten(b1, b2, f_dip[..., 0], b3)
            b3 = straighten(b2, b3, f_tip[..., 0])[0]
        noisy = skel_cam.copy()
        noisy[:, FINGER_JOINTS[:, 2]] = j[:, :, 1] + b2
        noisy[:, FINGER_JOINTS[:, 3]] = j[:, :, 1] + b2 + b3
        noisy += jitter_noise(skel_cam.shape, self.jitter, self.depth_factor, rng)
        return noisy, np.zeros(t_len, bool)


@dataclass
class Occlusion(SkeletonNoise):
    """``occlusion``: fingers hidden behind the hand or the object for a while: the HPE holds its last estimate
    of them (or, with probability ``open_guess``, guesses a straight finger), relative to the visible palm."""

    rate: float = 0.5  # episodes per second
    min_s: float = 0.3  # s, shortest episode
    max_s: float = 1.5  # s, longest episode
    max_fingers: int = 2  # each episode hides 1..max_fingers adjacent fingers
    open_guess: float = 0.0  # probability an episode shows a straight finger instead of the held one
    jitter: float = 0.002  # m, white noise per joint (added before the hold: a held joint is exactly constant
    # in the palm frame)
    depth_factor: float = 1.5  # depth jitter relative to x, y

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        t_len = len(skel_cam)
        noisy = skel_cam + jitter_noise(skel_cam.shape, self.jitter, self.depth_factor, rng)
        hidden = np.zeros((t_len, N_FINGERS), bool)
        guess = np.zeros((t_len, N_FINGERS), bool)
        for s, e in episodes(t_len, rate_hz, self.rate, (self.min_s, self.max_s), rng):
            n = int(rng.integers(1, self.max_fingers, endpoint=True))
            first = int(rng.integers(0, N_FINGERS - n, endpoint=True))
            hidden[s:e, first : first + n] = True
            guess[s:e, first : first + n] |= rng.random() < self.open_guess
        rot, origin = palm_frames(noisy), noisy[:, 0]
        for f in range(N_FINGERS):
            runs = np.flatnonzero(np.diff(np.r_[0, hidden[:, f].astype(int), 0]))
            for s, e in zip(runs[::2], runs[1::2]):
                ref = max(s - 1, 0)
                joints = FINGER_JOINTS[f, 1:]
                held = noisy[ref, joints]
                if guess[s, f]:  # straight along the bone into the finger's root, the bone lengths kept
                    root, prev = noisy[ref, FINGER_JOINTS[f, 0]], noisy[ref, 0]
                    lengths = np.linalg.norm(np.diff(noisy[ref, FINGER_JOINTS[f]], axis=0), axis=-1)
                    held = root + np.cumsum(lengths)[:, None] * unit(root - prev)
                local = (held - origin[ref]) @ rot[ref]  # palm coordinates
                noisy[s:e, joints] = origin[s:e, None] + np.einsum("tij,kj->tki", rot[s:e], local)
        return noisy, np.zeros(t_len, bool)


@dataclass
class HandOffset(SkeletonNoise):
    """``hand-offset``: the whole hand estimated 2-3 cm off (a wrong hand centre / depth), a random direction
    per episode that drifts slowly; the HPE jumps to a new offset when an episode ends."""

    magnitude: float = 0.025  # m, centre of the offset's norm
    magnitude_spread: float = 0.005  # m, the norm is uniform in magnitude +- this
    min_s: float = 1.0  # s, shortest episode (one direction and norm)
    max_s: float = 4.0  # s, longest episode
    drift: float = 0.3  # std of the direction's drift (a unit-vector perturbation, ~rad)
    tau: float = 2.0  # s, correlation time of the drift
    jitter: float = 0.002  # m, white noise per joint
    depth_factor: float = 1.5  # depth jitter relative to x, y

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        t_len = len(skel_cam)
        bounds, t = [0], 0
        while t < t_len:
            t += max(1, int(round(rng.uniform(self.min_s, self.max_s) * rate_hz)))
            bounds.append(min(t, t_len))
        idx = np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))  # episode of each frame
        n_ep = len(bounds) - 1
        direction = unit(rng.normal(size=(n_ep, 3)))
        norm = rng.uniform(self.magnitude - self.magnitude_spread, self.magnitude + self.magnitude_spread, n_ep)
        wander = ou_process(t_len, (3,), self.drift, self.tau, rate_hz, rng)
        offset = unit(direction[idx] + wander) * norm[idx, None]
        noisy = skel_cam + offset[:, None] + jitter_noise(skel_cam.shape, self.jitter, self.depth_factor, rng)
        return noisy, np.zeros(t_len, bool)


@dataclass
class FrameDrops(SkeletonNoise):
    """``frame-drops``: bursts of frames with no hand detected (motion blur, the hand at the image border,
    detector misses), plus isolated misses."""

    burst_rate: float = 0.3  # bursts per second
    min_s: float = 0.05  # s, shortest burst (at least one frame)
    max_s: float = 0.5  # s, longest burst
    drop_prob: float = 0.01  # isolated dropped frames, per frame
    jitter: float = 0.002  # m, white noise per joint
    depth_factor: float = 1.5  # depth jitter relative to x, y

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        t_len = len(skel_cam)
        dropped = rng.random(t_len) < self.drop_prob
        for s, e in episodes(t_len, rate_hz, self.burst_rate, (self.min_s, self.max_s), rng):
            dropped[s:e] = True
        noisy = skel_cam + jitter_noise(skel_cam.shape, self.jitter, self.depth_factor, rng)
        return noisy, dropped


@dataclass
class Compose(SkeletonNoise):
    """Several models applied in sequence (``a+b`` in a spec); a frame is dropped if any model drops it."""

    models: tuple[SkeletonNoise, ...] = ()

    def apply(self, skel_cam: np.ndarray, rate_hz: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        out, dropped = skel_cam, np.zeros(len(skel_cam), bool)
        for m in self.models:
            out, d = m.apply(out, rate_hz, rng)
            dropped |= d
        return out, dropped
