"""What the synthetic operator needs to know about a hand, derived from its mapping and kinematic tree: the
actuators' roles (:func:`hand_roles`: finger, flexion and its curling direction, base slides, yaw hinge, thumb
opposition). How deep each fingertip task site sits inside its pad is the hand model's own
(``HandModel.task_pad_depth``, hand_retarget_ros.model.pads)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel


@dataclass
class HandRoles:
    """What the synthetic operator needs to know about a hand, derived from its mapping and kinematic tree."""

    finger: np.ndarray  # (n_act,) int: 0..4 thumb..little for a joint that moves one finger's keypoints only, else -1
    flex_sign: np.ndarray  # (n_act,) +1 / -1: the direction that curls the finger towards the palm (+1 if not flexion)
    is_flexion: np.ndarray  # (n_act,) bool: the joint moves its fingertip mostly along the palm normal
    slides: np.ndarray  # base slide actuator indices
    slide_axes: np.ndarray  # (3, len(slides)) their world axes at neutral
    yaw: int  # the base hinge closest to the world vertical (-1: none)
    yaw_sign: float
    opposition: int  # the thumb's most proximal actuated joint (kept at its grasp value while the hand opens)

    @property
    def fingers(self) -> list[int]:
        return [int(i) for i in np.flatnonzero(self.finger >= 0)]

    def base_shift(self, world: np.ndarray) -> np.ndarray:
        """Slide actuator increments that move the hand by ``world`` (3,) (least squares over the slides)."""
        return np.linalg.lstsq(self.slide_axes, np.asarray(world, float), rcond=None)[0]


def hand_roles(hand: HandModel) -> HandRoles:
    """Actuator roles from the kinematic tree at the neutral pose: which finger's keypoints (MANO chains) each
    actuated joint moves, whether it flexes (fingertip velocity along the palm normal, wrist x index-MCP x
    little-MCP of a right hand), the base slides' world axes, the base hinge about the vertical."""
    m = hand.model
    d = mujoco.MjData(m)
    hand.set_actions_qpos(d.qpos, hand.neutral_actions)
    mujoco.mj_kinematics(m, d)
    jb = m.jnt_bodyid[hand.act_joint_ids]

    def ancestors(body: int) -> set[int]:
        out = set()
        while body > 0:
            out.add(int(body))
            body = m.body_parentid[body]
        return out

    kp_anc = [ancestors(m.site_bodyid[s]) if s >= 0 else set() for s in hand.kp_site_ids]
    moves = np.array([[int(b) in a for a in kp_anc] for b in jb])  # (n_act, 21)
    finger = np.full(hand.n_act, -1)
    for k in range(hand.n_act):
        if hand.is_base[k] or moves[k, 0]:
            continue
        per = [moves[k, 1 + 4 * f : 5 + 4 * f].any() for f in range(5)]
        if sum(per) == 1:
            finger[k] = per.index(True)
    kp = hand.keypoints(d)
    normal = palm_normal(hand, kp)
    flex_sign = np.ones(hand.n_act)
    is_flex = np.zeros(hand.n_act, bool)
    opposition, depth = -1, 10**9
    for k in np.flatnonzero(finger >= 0):
        j = hand.act_joint_ids[k]
        tip = kp[4 + 4 * finger[k]]
        v = np.cross(d.xaxis[j], tip - d.xanchor[j])
        along = float(v @ normal)
        if abs(along) > 0.5 * np.linalg.norm(v):
            is_flex[k], flex_sign[k] = True, np.sign(along)
        if finger[k] == 0 and len(ancestors(jb[k])) < depth:
            opposition, depth = int(k), len(ancestors(jb[k]))
    jt = m.jnt_type[hand.act_joint_ids]
    base = np.flatnonzero(hand.is_base)
    slides = base[jt[base] == mujoco.mjtJoint.mjJNT_SLIDE]
    hinges = base[jt[base] == mujoco.mjtJoint.mjJNT_HINGE]
    axes = d.xaxis[hand.act_joint_ids[slides]].T if len(slides) else np.zeros((3, 0))
    yaw, yaw_sign = -1, 1.0
    if len(hinges):
        up = d.xaxis[hand.act_joint_ids[hinges], 2]
        yaw = int(hinges[np.argmax(np.abs(up))])
        yaw_sign = float(np.sign(up[np.argmax(np.abs(up))]))
    return HandRoles(finger, flex_sign, is_flex, slides, axes, yaw, yaw_sign, opposition)


def palm_normal(hand: HandModel, kp: np.ndarray) -> np.ndarray:
    """The palmar normal of a right hand (unit): index MCP x the outermost MCP the hand has (the little finger's,
    else the ring's or middle's: a four-fingered hand has no little finger), both from the wrist."""
    outer = next(i for i in (17, 13, 9) if hand.kp_mask[i])
    normal = np.cross(kp[5] - kp[0], kp[outer] - kp[0])
    return normal / (np.linalg.norm(normal) + 1e-12)
