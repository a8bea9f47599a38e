"""The policy's observation of the grasp scene: one function for the environment, the bag -> dataset converter and
the policy node (docs/imitation.md lists every slot with its unit and frame).

The authors' state (Antotsiou et al. 2018, §5), generalised to any hand YAML: the finger joints' angles and
velocities, the palm-object relative position and orientation, their velocity difference, and each fingertip's
distance to the object surface clipped at ``tip_clip``. Everything is computed from ``qpos`` / ``qvel`` alone
(``mj_kinematics`` + ``mj_comPos`` + ``mj_comVel``): a state restored from a bag gives the same vector as the
live simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.object_distance import signed_distance

TIP_NAMES = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class ObservationConfig:
    include_base: bool = False  # also the base (global) joints' angles (and velocities): the hand's world pose
    joint_velocities: bool = True  # the joints' velocities (the authors' state has them; see docs/imitation.md)
    tip_clip: float = 0.04  # m: fingertip-surface distances above this read as this


class Observer:
    """``Observer(hand)(data)`` -> the observation vector (float64, :attr:`size`); :attr:`names` names each slot."""

    def __init__(self, hand: HandModel, config: ObservationConfig | None = None):
        if hand.object_body < 0:
            raise ValueError("the observation needs a hand model built with a scene (no object)")
        if hand.task_site_ids[0] < 0:
            raise ValueError(f"hand mapping {hand.mapping.name}: the observation needs a palm_point")
        self.hand = hand
        self.config = config or ObservationConfig()
        self.joints = np.flatnonzero(np.ones(hand.n_act, bool) if self.config.include_base else ~hand.is_base)
        self.palm_site = int(hand.task_site_ids[0])
        self.tip_sites = hand.task_site_ids[1:]
        joint_names = [hand.actuator_names[k] for k in self.joints]
        self.names = (
            [f"q:{n}" for n in joint_names]
            + ([f"qd:{n}" for n in joint_names] if self.config.joint_velocities else [])
            + [f"obj_pos_palm:{a}" for a in "xyz"]
            + [f"obj_rot_palm:{a}" for a in "xyz"]
            + [f"rel_lin_vel_palm:{a}" for a in "xyz"]
            + [f"rel_ang_vel_palm:{a}" for a in "xyz"]
            + [f"tip_dist:{n}" for n in TIP_NAMES]
        )
        self.size = len(self.names)

    def __call__(self, data: mujoco.MjData) -> np.ndarray:
        h, m = self.hand, self.hand.model
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        mujoco.mj_comVel(m, data)
        q = data.qpos[h.act_qposadr[self.joints]]
        qd = data.qvel[h.act_dofadr[self.joints]] if self.config.joint_velocities else np.zeros(0)
        p_palm = data.site_xpos[self.palm_site]
        r_palm = data.site_xmat[self.palm_site].reshape(3, 3)
        p_obj = data.xpos[h.object_body]
        r_obj = data.xmat[h.object_body].reshape(3, 3)
        rel_pos = r_palm.T @ (p_obj - p_palm)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, (r_palm.T @ r_obj).ravel())
        rel_rot = np.empty(3)
        mujoco.mju_quat2Vel(rel_rot, quat, 1.0)  # rotation vector (axis * angle)
        v_palm, v_obj = np.empty(6), np.empty(6)  # [angular, linear], world frame
        mujoco.mj_objectVelocity(m, data, mujoco.mjtObj.mjOBJ_SITE, self.palm_site, v_palm, 0)
        mujoco.mj_objectVelocity(m, data, mujoco.mjtObj.mjOBJ_BODY, h.object_body, v_obj, 0)
        dv = v_obj - v_palm
        tips = np.full(5, self.config.tip_clip)
        have = self.tip_sites >= 0
        if have.any():
            d = signed_distance(data.site_xpos[self.tip_sites[have]], h.object_shape, h.object_size, p_obj, r_obj)
            tips[have] = np.minimum(d, self.config.tip_clip)
        return np.concatenate([q, qd, rel_pos, rel_rot, r_palm.T @ dv[3:], r_palm.T @ dv[:3], tips])


def observation_names(hand: HandModel, config: ObservationConfig | None = None) -> list[str]:
    """The slot names of :class:`Observer` for ``hand`` (``q:<actuator>``, ``qd:<actuator>``, ...)."""
    return Observer(hand, config).names
