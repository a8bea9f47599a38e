"""The simulated scene's collision geoms as display primitives in ``world``, message-free.

Part of the algorithmic core: no rclpy, no ROS message package (``ros.convert.marker_array`` turns a
:class:`MarkerPrimitives` into a ``visualization_msgs/MarkerArray``). :class:`SceneMarkers` is built once
from the compiled model: every geom that collides (``contype`` or ``conaffinity`` set) of the hand, the object
and the table becomes one or more primitives with a stable index:

* sphere -> sphere; ellipsoid -> a sphere scaled per axis; box -> box; cylinder -> cylinder;
* capsule -> a cylinder and a sphere at each end;
* mesh -> the box of its bounding box (the geom's AABB);
* planes (the floor) and the world's other static geoms are left out.

:meth:`SceneMarkers.primitives` places them for an ``MjData`` (vectorised: a few dozen geoms cost a few
microseconds of numpy).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["BOX", "CYLINDER", "MarkerPrimitives", "SPHERE", "SceneMarkers"]

#: primitive kinds (``MarkerPrimitives.kind``)
SPHERE, BOX, CYLINDER = 0, 1, 2

_G = mujoco.mjtGeom
TABLE_GEOM = "table"


@dataclass
class MarkerPrimitives:
    """M display primitives in the world frame.

    ``kind`` (M,) :data:`SPHERE` / :data:`BOX` / :data:`CYLINDER`; ``pos`` (M, 3) centres; ``quat_wxyz`` (M, 4);
    ``scale`` (M, 3) full extents as a ``visualization_msgs/Marker`` takes them (sphere: diameters, box: edge
    lengths, cylinder: diameter, diameter, height along its z); ``rgba`` (M, 4); ``group`` (M,) ``hand`` |
    ``object`` | ``table``; ``geom`` (M,) the MuJoCo geom id. Index i is stable for a model (the marker id).
    """

    kind: np.ndarray
    pos: np.ndarray
    quat_wxyz: np.ndarray
    scale: np.ndarray
    rgba: np.ndarray
    group: list[str]
    geom: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)


def _mat_to_quat_wxyz(mats: np.ndarray) -> np.ndarray:
    """(M, 9) row-major rotation matrices -> (M, 4) unit quaternions (w, x, y, z)."""
    out = np.empty((len(mats), 4))
    for i, m in enumerate(mats):
        mujoco.mju_mat2Quat(out[i], m)
    return out


class SceneMarkers:
    """The marker layout of a compiled model (which geom gives which primitives), fixed at construction."""

    def __init__(self, model: mujoco.MjModel, object_body: int = -1):
        self.model = model
        obj = object_body if object_body >= 0 else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
        table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM)
        geoms, kinds, offsets, scales, groups = [], [], [], [], []
        for g in range(model.ngeom):
            if not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue  # visual only
            body = int(model.geom_bodyid[g])
            if body == 0:
                if g != table:
                    continue  # the floor plane and other static world geoms
                group = "table"
            else:
                group = "object" if obj >= 0 and body == obj else "hand"
            t = int(model.geom_type[g])
            s = model.geom_size[g]
            prims: list[tuple[int, tuple[float, float, float], tuple[float, float, float]]] = []
            if t == _G.mjGEOM_SPHERE:
                prims.append((SPHERE, (0.0, 0.0, 0.0), (2 * s[0],) * 3))
            elif t == _G.mjGEOM_ELLIPSOID:
                prims.append((SPHERE, (0.0, 0.0, 0.0), tuple(2 * s)))
            elif t == _G.mjGEOM_BOX:
                prims.append((BOX, (0.0, 0.0, 0.0), tuple(2 * s)))
            elif t == _G.mjGEOM_CYLINDER:
                prims.append((CYLINDER, (0.0, 0.0, 0.0), (2 * s[0], 2 * s[0], 2 * s[1])))
            elif t == _G.mjGEOM_CAPSULE:
                prims.append((CYLINDER, (0.0, 0.0, 0.0), (2 * s[0], 2 * s[0], 2 * s[1])))
                prims.append((SPHERE, (0.0, 0.0, s[1]), (2 * s[0],) * 3))
                prims.append((SPHERE, (0.0, 0.0, -s[1]), (2 * s[0],) * 3))
            elif t in (_G.mjGEOM_MESH, _G.mjGEOM_SDF):
                aabb = model.geom_aabb[g]  # centre (3) and half sizes (3) in the geom frame
                prims.append((BOX, tuple(aabb[:3]), tuple(2 * aabb[3:])))
            else:
                continue  # planes, height fields
            for kind, off, scale in prims:
                geoms.append(g)
                kinds.append(kind)
                offsets.append(off)
                scales.append(scale)
                groups.append(group)
        self.geom = np.array(geoms, dtype=int)
        self.kind = np.array(kinds, dtype=int)
        self.offset = np.array(offsets, dtype=float).reshape(-1, 3)
        self.scale = np.array(scales, dtype=float).reshape(-1, 3)
        self.group = groups
        self.rgba = self._colours()
        self._has_offset = bool(np.any(self.offset))

    def _colours(self) -> np.ndarray:
        m = self.model
        rgba = m.geom_rgba[self.geom].copy()
        mat = m.geom_matid[self.geom]
        has_mat = mat >= 0
        rgba[has_mat] = m.mat_rgba[mat[has_mat]]
        return rgba

    def __len__(self) -> int:
        return len(self.geom)

    def primitives(self, data: mujoco.MjData) -> MarkerPrimitives:
        """The primitives where ``data`` (after mj_forward / mj_step) has the geoms."""
        xmat = data.geom_xmat[self.geom]
        pos = data.geom_xpos[self.geom].copy()
        if self._has_offset:
            pos += np.einsum("mij,mj->mi", xmat.reshape(-1, 3, 3), self.offset)
        return MarkerPrimitives(
            kind=self.kind,
            pos=pos,
            quat_wxyz=_mat_to_quat_wxyz(xmat),
            scale=self.scale,
            rgba=self.rgba,
            group=self.group,
            geom=self.geom,
        )
