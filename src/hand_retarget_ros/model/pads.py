"""How deep each fingertip task point of a hand sits inside its pad: the distance the optimiser's contact
measure subtracts, so that a hand whose file marks its tips at the finger's centre (the Shadow's and Adroit's
``S_*tip`` sites) is measured from the pad's surface like one that marks them on it (the MPL hand)."""

from __future__ import annotations

import mujoco
import numpy as np


def pad_depths(m: mujoco.MjModel, qpos: np.ndarray, tip_sites: np.ndarray) -> np.ndarray:
    """How far (m) each of the sites ``tip_sites`` (-1: none) lies inside its body's collision geometry at
    ``qpos``: a sphere's or capsule's radius less the site's distance from its centre / axis, the deepest over the
    body's colliding spheres and capsules (0 for a site outside them or a hand whose pads are other shapes, e.g.
    meshes)."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    out = np.zeros(len(tip_sites))
    for i, sid in enumerate(tip_sites):
        if sid < 0:
            continue
        p = d.site_xpos[sid]
        body = m.site_bodyid[sid]
        for g in np.flatnonzero(m.geom_bodyid == body):
            if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue
            c, radius = d.geom_xpos[g], m.geom_size[g, 0]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                dist = np.linalg.norm(p - c)
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
                s = np.clip((p - c) @ axis, -m.geom_size[g, 1], m.geom_size[g, 1])
                dist = np.linalg.norm(p - c - s * axis)
            else:
                continue
            out[i] = max(out[i], radius - dist)
    return out
