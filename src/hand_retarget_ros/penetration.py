"""Points along the hand's fingers that must stay outside the object, for the kinematic fitness.

The kinematic evaluation (evaluation.py) lets the fingers pass through the object.  E_task (eq. 8) then
rewards placing the fingertip task points 4 mm inside it while the phalanges behind them go deeper, a
pose the simulator cannot reach: the links hit the object first and the pads never touch (measured in
docs/retargeting.md "Penetration term").  The points here are the finger keypoints and the midpoints of
the finger bones, each with a clearance: how far the link's surface is from the point (the radius of its
body's collision geoms).  ``penetration_energy`` (energies.py) penalises a signed distance below it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from . import skeleton as sk

# as ints: a numpy integer never equals a mujoco enum member
_ROUND = tuple(int(t) for t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE))
_FLAT = tuple(int(t) for t in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_ELLIPSOID))


def body_radius(model: mujoco.MjModel, body: int, cap: float = 0.012) -> float:
    """Thickness of a body's collision geoms about their axis: the largest radius of its capsules, cylinders
    and spheres, or half the thinnest side of a box or ellipsoid, capped at ``cap``; 0 without a colliding geom."""
    r = 0.0
    for g in np.flatnonzero(model.geom_bodyid == body):
        if not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        t, size = int(model.geom_type[g]), model.geom_size[g]
        if t in _ROUND:
            r = max(r, float(size[0]))
        elif t in _FLAT:
            r = max(r, float(size.min()))
    return min(r, cap)


class PenetrationPoints:
    """The finger keypoints (wrist excluded) and finger-bone midpoints of a hand, with their clearances."""

    def __init__(self, model: mujoco.MjModel, kp_site_ids: np.ndarray, kp_mask: np.ndarray):
        radius = np.array([body_radius(model, model.site_bodyid[s]) for s in kp_site_ids]) * kp_mask
        kp = np.flatnonzero(kp_mask)
        kp = kp[kp != 0]
        # finger bones only (their parent is not the wrist), both ends present
        bones = [(int(sk.PARENT[c]), int(c)) for c in sk.BONE_CHILD if sk.PARENT[c] != 0 and kp_mask[[c, sk.PARENT[c]]].all()]
        self.kp = kp
        self.bone_a = np.array([a for a, _ in bones], int)
        self.bone_b = np.array([b for _, b in bones], int)
        self.clearance = np.concatenate([radius[kp], 0.5 * (radius[self.bone_a] + radius[self.bone_b])])

    def __len__(self) -> int:
        return self.clearance.size

    def points(self, y: np.ndarray) -> np.ndarray:
        """(..., P, 3) points from keypoints (..., 21, 3)."""
        mid = 0.5 * (y[..., self.bone_a, :] + y[..., self.bone_b, :])
        return np.concatenate([y[..., self.kp, :], mid], axis=-2)

    def jacobian(self, jk: np.ndarray) -> np.ndarray:
        """(3, P, n) Jacobian of the points from the keypoints' (3, 21, n): a bone's midpoint moves with the
        rigid link that carries both of its ends, so its Jacobian is their mean."""
        return np.concatenate([jk[:, self.kp], 0.5 * (jk[:, self.bone_a] + jk[:, self.bone_b])], axis=1)
