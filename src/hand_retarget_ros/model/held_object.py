"""Whether the hand holds the object, from the contacts of a simulator state, and where a held object goes.

E_task (eq. 8) measures distances to the object where it is now.  Once the hand grips it, that makes every
particle that lifts the hand look worse than one that stays with the resting object, so the optimiser holds
the hand back while the operator lifts (measured: docs/retargeting.md "Held object").  In the kinematic
evaluation a held object is therefore carried with the palm: its pose relative to the palm body stays what
the state says, for every particle.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel


class ContactGroups:
    """Each hand body's group, 0 for the palm and the bodies shared by several fingers, 1..5 for the bodies on
    only the thumb's .. little finger's chain (root to tip site); ``in_contact`` reads a state's contacts."""

    def __init__(self, hand: HandModel):
        m = hand.model
        self.hand = hand
        chains = []
        for s in hand.task_site_ids[1:]:
            chain = set()
            b = m.site_bodyid[s] if s >= 0 else 0
            while b > 0:
                chain.add(int(b))
                b = m.body_parentid[b]
            chains.append(chain)
        self.group = np.full(m.nbody, -1)
        hand_bodies = set().union(*chains) if chains else set()
        for b in hand_bodies:
            owners = [f for f, c in enumerate(chains) if b in c]
            self.group[b] = owners[0] + 1 if len(owners) == 1 else 0
        self.palm_body = int(m.site_bodyid[hand.task_site_ids_filled[0]])
        self.group[self.palm_body] = 0

    def in_contact(self, data: mujoco.MjData) -> np.ndarray:
        """(6,) bool: palm, thumb..little touching the object in ``data`` (collision already run)."""
        m, h = self.hand.model, self.hand
        out = np.zeros(6, bool)
        n = data.ncon
        if n == 0 or h.object_body < 0:
            return out
        g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
        b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
        other = np.where(b1 == h.object_body, b2, np.where(b2 == h.object_body, b1, -1))
        other = other[other >= 0]
        groups = self.group[other]
        out[groups[groups >= 0]] = True
        return out


def is_held(touching: np.ndarray) -> bool:
    """A grip: the thumb and at least one other finger or the palm touch the object (opposition)."""
    return bool(touching[1] and (touching[0] or touching[2:].any()))


def carried_pose(
    palm_pos: np.ndarray, palm_mat: np.ndarray, rel_pos: np.ndarray, rel_mat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The object's world pose (N, 3), (N, 3, 3) for palm poses (N, 3), (N, 3, 3) when it keeps the pose
    ``rel`` in the palm's frame."""
    pos = palm_pos + np.einsum("nij,j->ni", palm_mat, rel_pos)
    return pos, np.einsum("nij,jk->nik", palm_mat, rel_mat)


def relative_pose(
    palm_pos: np.ndarray, palm_mat: np.ndarray, obj_pos: np.ndarray, obj_mat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The object's pose in the palm's frame."""
    return palm_mat.T @ (obj_pos - palm_pos), palm_mat.T @ obj_mat


class GraspLatch:
    """Hysteresis on the gate of Algorithm 1: while the object is held, the optimiser keeps running and keeps
    the fingers where they grip, whatever a few noisy skeletons say; the grip is let go only when the
    operator's hand (the IK solution) has stayed open, every fingertip beyond ``release_distance`` of the
    object, for ``release_frames`` consecutive frames (a deliberate release, not an estimator glitch)."""

    def __init__(self, release_distance: float = 0.06, release_frames: int = 10):
        self.release_distance = release_distance
        self.release_frames = release_frames
        self.open_frames = 0
        self.latched = False

    def reset(self) -> None:
        self.open_frames = 0
        self.latched = False

    def update(self, touching: np.ndarray, ik_signed: np.ndarray, tip_mask: np.ndarray) -> bool:
        """Whether to hold this frame: ``touching`` (6,) from the state, ``ik_signed`` (6,) at the IK solution."""
        opened = bool((ik_signed[1:][tip_mask > 0] > self.release_distance).all())
        self.open_frames = self.open_frames + 1 if opened else 0
        if self.open_frames >= self.release_frames:
            self.latched = False
        elif is_held(touching):
            self.latched = True
        elif not touching.any():
            self.latched = False
        return self.latched
