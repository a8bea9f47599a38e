"""Active-stereo depth sensor noise model applied to clean renders: :class:`DepthNoise` (docs/hpe.md).

No rendering here: it takes a clean depth image in metres (``DepthRenderer.render_metres``) and returns
the image a RealSense-like sensor would deliver (0 = invalid).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from hand_retarget_ros.model.intrinsics import Intrinsics

__all__ = ["DepthNoise"]


@dataclass
class DepthNoise:
    """Active-stereo depth sensor model (RealSense D435-like at 0.3-0.8 m), applied to a clean depth
    image in metres. In order:

    1. *stereo occlusion shadow*: pixels of the reference (left) imager that the right imager, at
       ``baseline_m`` along +x, cannot see, i.e. the invalid band on the left of foreground objects;
       exact per row from the disparities (a reverse running maximum, no loops);
    2. *edges*: pixels next to a depth jump > ``edge_jump_m`` (dilated by ``edge_width_px``) are
       dropped with probability ``edge_prob``;
    3. *oblique surfaces*: the surface normal from the back-projected depth gradients; drop probability
       rises linearly from 0 at ``oblique_start_deg`` to ``oblique_prob`` at ``oblique_full_deg`` between
       normal and viewing ray;
    4. *speckle*: seeds with probability ``speckle_prob`` grown to 3x3 blobs, plus single-pixel dropout
       ``dropout_prob``, plus low-frequency holes (``patch_prob`` of the area, ``patch_px`` wide), the
       stand-in for IR-dark or specular patches (the renderer knows no materials);
    5. *depth noise and quantisation*: disparity d = ``focal_px``·b/z gets Gaussian noise
       ``sigma_disparity_px`` and is rounded to ``disparity_step_px``, so both the noise and the step
       between depth levels grow as z² (Δz ≈ z²·Δd/(f·b): 0.5 mm at 0.3 m, 1.5 mm at 0.5 m, 3.7 mm at
       0.8 m for the defaults); then a small depth-independent Gaussian ``sigma_depth_m``.

    ``focal_px`` is the stereo matcher's focal length at its native resolution (D435 depth at 848x480:
    about 425 px), independent of the resolution the image is rendered at. ``apply`` returns float32
    metres, 0 = invalid; invalid input pixels (0) stay invalid.
    """

    baseline_m: float = 0.050
    focal_px: float = 425.0
    sigma_disparity_px: float = 0.05
    disparity_step_px: float = 0.125
    sigma_depth_m: float = 0.0003
    shadow: bool = True
    edge_jump_m: float = 0.015
    edge_width_px: int = 1
    edge_prob: float = 0.6
    oblique_start_deg: float = 65.0
    oblique_full_deg: float = 85.0
    oblique_prob: float = 0.9
    speckle_prob: float = 0.001
    dropout_prob: float = 0.002
    patch_prob: float = 0.01
    patch_px: int = 12

    @classmethod
    def none(cls) -> "DepthNoise":
        """A model that changes nothing (for tests and ablations)."""
        return cls(
            sigma_disparity_px=0.0,
            disparity_step_px=0.0,
            sigma_depth_m=0.0,
            shadow=False,
            edge_prob=0.0,
            oblique_prob=0.0,
            speckle_prob=0.0,
            dropout_prob=0.0,
            patch_prob=0.0,
        )

    def scaled(self, factor: float) -> "DepthNoise":
        """Every noise magnitude and probability times ``factor`` (augmentation strength)."""
        f = float(factor)
        return replace(
            self,
            sigma_disparity_px=self.sigma_disparity_px * f,
            sigma_depth_m=self.sigma_depth_m * f,
            edge_prob=min(1.0, self.edge_prob * f),
            oblique_prob=min(1.0, self.oblique_prob * f),
            speckle_prob=self.speckle_prob * f,
            dropout_prob=self.dropout_prob * f,
            patch_prob=self.patch_prob * f,
        )

    def apply(self, depth_m: np.ndarray, rng: np.random.Generator, intrinsics: Intrinsics | None = None) -> np.ndarray:
        """Noisy copy of an (H, W) depth image in metres (0 = invalid); ``intrinsics`` of the image
        (default: :class:`Intrinsics` scaled to its size)."""
        z = np.asarray(depth_m, np.float32)
        h, w = z.shape
        k = intrinsics if intrinsics is not None else Intrinsics().scaled(w, h)
        valid = z > 0
        u = rng.random((4, h, w), np.float32)  # one draw for every per-pixel decision
        drop = np.zeros((h, w), bool)
        if self.shadow and self.baseline_m > 0:
            drop |= self._shadow(z, valid, k.fx)
        if self.edge_prob > 0:
            drop |= self._edges(z, valid) & (u[0] < self.edge_prob)
        if self.oblique_prob > 0:
            p = self.oblique_prob * np.clip(
                (self._view_angle_deg(z, k) - self.oblique_start_deg)
                / max(self.oblique_full_deg - self.oblique_start_deg, 1e-6),
                0,
                1,
            )
            drop |= u[1] < p
        if self.speckle_prob > 0:
            seeds = (u[2] < self.speckle_prob).astype(np.uint8)
            drop |= cv2.dilate(seeds, np.ones((3, 3), np.uint8)).astype(bool)
        if self.dropout_prob > 0:
            drop |= u[3] > 1.0 - self.dropout_prob
        if self.patch_prob > 0:
            drop |= self._patches(h, w, rng)
        keep = valid & ~drop
        fb = np.float32(self.focal_px * self.baseline_m)
        out = z
        if self.sigma_disparity_px > 0 or self.disparity_step_px > 0:
            d = fb / np.where(keep, z, np.float32(1.0))
            if self.sigma_disparity_px > 0:
                d += rng.standard_normal((h, w), np.float32) * np.float32(self.sigma_disparity_px)
            if self.disparity_step_px > 0:
                step = np.float32(self.disparity_step_px)
                d = np.round(d / step) * step
            keep &= d > 0
            out = fb / np.where(keep, d, np.float32(1.0))
        if self.sigma_depth_m > 0:
            out = out + rng.standard_normal((h, w), np.float32) * np.float32(self.sigma_depth_m)
        keep &= out > 0
        return np.where(keep, out, np.float32(0.0)).astype(np.float32, copy=False)

    # --- pieces ----------------------------------------------------------------------------------
    def _shadow(self, z: np.ndarray, valid: np.ndarray, fx: float) -> np.ndarray:
        """Pixels hidden from the right imager: background at u is occluded by a foreground pixel u2 > u
        when u2 - d(u2) <= u - d(u), i.e. max_{u2>u}(d(u2) - u2) > d(u) - u (d in image pixels)."""
        h, w = z.shape
        d = np.where(valid, fx * self.baseline_m / np.where(valid, z, 1.0), 0.0)
        key = np.where(valid, d - np.arange(w, dtype=np.float32)[None, :], -np.inf)
        right_max = np.full_like(key, -np.inf)
        right_max[:, :-1] = np.maximum.accumulate(key[:, ::-1], axis=1)[:, ::-1][:, 1:]
        return valid & (right_max > key + 0.5)

    def _edges(self, z: np.ndarray, valid: np.ndarray) -> np.ndarray:
        jump = np.zeros_like(z)
        both = valid[:, 1:] & valid[:, :-1]
        dx = np.where(both, np.abs(z[:, 1:] - z[:, :-1]), 0.0)
        jump[:, 1:] = np.maximum(jump[:, 1:], dx)
        jump[:, :-1] = np.maximum(jump[:, :-1], dx)
        both = valid[1:] & valid[:-1]
        dy = np.where(both, np.abs(z[1:] - z[:-1]), 0.0)
        jump[1:] = np.maximum(jump[1:], dy)
        jump[:-1] = np.maximum(jump[:-1], dy)
        edge = (jump > self.edge_jump_m).astype(np.uint8)
        if self.edge_width_px > 0:
            n = 2 * int(self.edge_width_px) + 1
            edge = cv2.dilate(edge, np.ones((n, n), np.uint8))
        return edge.astype(bool) & valid

    @staticmethod
    def _view_angle_deg(z: np.ndarray, k: Intrinsics) -> np.ndarray:
        """Angle between the surface normal and the viewing ray, degrees (0 where the depth is invalid).

        With P(u, v) = z·r, r = ((u-cx)/fx, (v-cy)/fy, 1), the normal ∂P/∂u × ∂P/∂v is proportional to
        n = (-fx·z_u, -fy·z_v, a·fx·z_u + b·fy·z_v + z) and n·r = z, so cos θ = z / (|n| |r|): closed form
        from central depth differences, no cross products."""
        h, w = z.shape
        zu = np.zeros_like(z)
        zv = np.zeros_like(z)
        zu[:, 1:-1] = (z[:, 2:] - z[:, :-2]) * 0.5
        zv[1:-1] = (z[2:] - z[:-2]) * 0.5
        a = ((np.arange(w, dtype=np.float32) - k.cx) / k.fx)[None, :]
        b = ((np.arange(h, dtype=np.float32) - k.cy) / k.fy)[:, None]
        gx, gy = zu * np.float32(k.fx), zv * np.float32(k.fy)
        n2 = gx * gx + gy * gy + (a * gx + b * gy + z) ** 2
        cos = z / np.sqrt(n2 * (a * a + b * b + 1.0) + 1e-12)
        ang = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        return np.where(z > 0, ang, 0.0)

    def _patches(self, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
        s = max(int(self.patch_px), 1)
        low = rng.random((h // s + 2, w // s + 2)).astype(np.float32)
        up = cv2.resize(low, (w + 2 * s, h + 2 * s), interpolation=cv2.INTER_LINEAR)[s : s + h, s : s + w]
        # the lowest patch_prob quantile of a smooth random field: blobs covering that share of the image
        return up < np.quantile(up[::3, ::3], min(self.patch_prob, 1.0))
