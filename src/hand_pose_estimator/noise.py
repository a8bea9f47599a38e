"""Noise model of a depth hand pose estimator applied to ground-truth skeletons (camera frame).

Per-joint white jitter (larger along the depth axis), a slowly drifting bias (Ornstein-Uhlenbeck,
per joint plus a common hand offset), occasional fingertip outliers lasting a few frames, and a few
dropped frames (no hand detected).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TIPS = np.array([4, 8, 12, 16, 20])


@dataclass
class HPENoise:
    jitter: float = 0.002  # m, std of white noise per joint
    depth_factor: float = 1.5  # depth (optical z) noise relative to x, y
    bias: float = 0.006  # m, stationary std of each joint's drifting bias
    hand_bias: float = 0.005  # m, stationary std of the common drifting offset
    tau: float = 0.8  # s, correlation time of the drift
    outlier_prob: float = 0.02  # per fingertip per frame
    outlier_size: tuple[float, float] = (0.02, 0.05)  # m
    outlier_frames: tuple[int, int] = (1, 4)
    drop_prob: float = 0.01  # frames with no detection

    @classmethod
    def preset(cls, name: str) -> "HPENoise | None":
        if name == "none":
            return None
        if name == "hpe":
            return cls()
        raise ValueError(f"unknown noise model {name!r}; expected 'none' or 'hpe'")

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
