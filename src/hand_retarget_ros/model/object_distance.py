"""Signed distance from points to the task object's surface, batched.

Closed-form per primitive instead of ``mj_geomDistance``: one numpy call covers every particle's six
points, where MuJoCo would need one Python call per point pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHAPES = ("sphere", "cylinder", "box", "capsule")


def signed_distance(points: np.ndarray, shape: str, size: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Signed distance (negative inside) of ``points`` (..., 3) to an object.

    ``size`` follows MuJoCo geom sizes: sphere (r,), cylinder/capsule (r, half-height), box (half-extents).
    ``pos`` (..., 3) and ``rot`` (..., 3, 3) may carry batch dims that broadcast against the points'
    leading dims with the point axis kept: points (N, K, 3), pos (N, 3), rot (N, 3, 3).
    """
    pos = np.asarray(pos, dtype=float)
    rot = np.asarray(rot, dtype=float)
    rel = np.asarray(points, dtype=float) - pos[..., None, :] if pos.ndim > 1 else np.asarray(points) - pos
    if rot.ndim > 2:
        local = np.einsum("...kj,...ji->...ki", rel, rot)  # rel @ R  ==  R^T rel
    else:
        local = rel @ rot
    if shape == "sphere":
        return np.linalg.norm(local, axis=-1) - size[0]
    if shape == "cylinder":
        r, h = size[0], size[1]
        dr = np.linalg.norm(local[..., :2], axis=-1) - r
        dz = np.abs(local[..., 2]) - h
        outside = np.linalg.norm(np.stack([np.maximum(dr, 0), np.maximum(dz, 0)], -1), axis=-1)
        return outside + np.minimum(np.maximum(dr, dz), 0.0)
    if shape == "capsule":
        r, h = size[0], size[1]
        z = np.clip(local[..., 2], -h, h)
        return np.linalg.norm(local - np.stack([np.zeros_like(z), np.zeros_like(z), z], -1), axis=-1) - r
    if shape == "box":
        q = np.abs(local) - np.asarray(size[:3])
        return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    raise ValueError(f"unknown object shape {shape!r}; expected one of {SHAPES}")


@dataclass(frozen=True)
class ObjectSurface:
    """The task object at one pose (``size`` as in :func:`signed_distance`, ``rot`` its rotation matrix)."""

    shape: str
    size: np.ndarray
    pos: np.ndarray
    rot: np.ndarray

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distances (...,) of ``points`` (..., 3), negative inside."""
        return signed_distance(points, self.shape, self.size, self.pos, self.rot)

    def normal(self, points: np.ndarray, eps: float = 1e-4) -> np.ndarray:
        """Unit outward normals (..., 3) at ``points``: the central-difference gradient of the signed distance,
        one formula for every shape where each closed form would be a case of its own."""
        p = np.asarray(points, dtype=float)
        g = np.stack([self.distance(p + eps * e) - self.distance(p - eps * e) for e in np.eye(3)], axis=-1)
        return g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-12)
