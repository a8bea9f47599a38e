"""Positional Jacobians of a hand model's sites with respect to its actuated joints, in one numpy call.

Assembled from MuJoCo's joint axes and anchors after ``mj_kinematics`` (hinge: axis × lever, slide: axis)
instead of one ``mj_jacSite`` per site: the IK and the contact refinement need all keypoints and task
points every iteration, and one vectorised expression is several times cheaper than 21 + 6 calls.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel


class SiteJacobian:
    """d(site position)/d(actions) for a fixed list of sites of ``hand`` (hinge and slide joints only)."""

    def __init__(self, hand: HandModel, site_ids: np.ndarray):
        m = hand.model
        self.hand = hand
        self.site_ids = np.asarray(site_ids, int)
        # the actuated joints, then the joints that follow them (HandModel.mimic): their columns add to their sources'
        mm = hand.mimic
        self.joint_ids = hand.act_joint_ids if mm is None else np.concatenate([hand.act_joint_ids, mm.joint_ids])
        jtype = m.jnt_type[self.joint_ids]
        if not np.isin(jtype, [mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE]).all():
            raise ValueError("site Jacobians support hinge and slide joints only")
        self.slide_cols = np.flatnonzero(jtype == mujoco.mjtJoint.mjJNT_SLIDE)
        # which joints move each site: ancestors of the site's body
        jb = m.jnt_bodyid[self.joint_ids]
        self.depends = np.zeros((self.site_ids.size, self.joint_ids.size), bool)
        for i, s in enumerate(self.site_ids):
            b = m.site_bodyid[s]
            chain = set()
            while b > 0:
                chain.add(b)
                b = m.body_parentid[b]
            self.depends[i] = [x in chain for x in jb]
        self._J = np.empty((3, self.site_ids.size, self.joint_ids.size))

    def __call__(self, data: mujoco.MjData, points: np.ndarray) -> np.ndarray:
        """(3, K, n_act) Jacobian at ``points`` (K, 3), the sites' positions in ``data`` after FK; a reused buffer."""
        jid = self.joint_ids
        ax = data.xaxis[jid].T[:, None, :]  # (3, 1, n)
        lever = points.T[:, :, None] - data.xanchor[jid].T[:, None, :]  # (3, K, n)
        J = self._J
        J[0] = ax[1] * lever[2] - ax[2] * lever[1]
        J[1] = ax[2] * lever[0] - ax[0] * lever[2]
        J[2] = ax[0] * lever[1] - ax[1] * lever[0]
        if self.slide_cols.size:
            J[:, :, self.slide_cols] = ax[:, :, self.slide_cols]
        J *= self.depends
        mm, n = self.hand.mimic, self.hand.n_act
        if mm is None:
            return J
        out = J[:, :, :n].copy()
        np.add.at(out, (slice(None), slice(None), mm.source), J[:, :, n:] * mm.multiplier)
        return out
