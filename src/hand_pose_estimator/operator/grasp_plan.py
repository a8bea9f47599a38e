"""The synthetic operator's intent: :class:`GraspPlanner` finds the model's grasp of the object by least squares
on the model's kinematics (fingertips on the surface, palm above it, thumb opposing the fingers), the pre-shape it
starts from and the squeeze that grips."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import least_squares

from hand_pose_estimator.operator.hand_roles import hand_roles, palm_normal
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.object_distance import signed_distance
from hand_retarget_ros.model.sim import quat_to_mat


class GraspPlanner:
    """Finds the model's grasp of the object: fingertips on the surface at or below its equator, palm just above
    it, the thumb opposing the index and middle fingers across it, each finger's flexion joints curled alike.

    The search starts from a pre-shape (the mapping's ``grasp_preshape``; else half of each long finger's
    flexion range in its curling direction and the thumb by :meth:`opposition_preshape`) and is weakly pulled
    towards it."""

    def __init__(self, hand: HandModel):
        self.hand = hand
        self.data = mujoco.MjData(hand.model)
        self.roles = hand_roles(hand)
        if len(self.roles.slides) < 3:
            raise ValueError(
                f"hand {hand.mapping.name}: the synthetic operator needs 3 base slides (add_base or base_joints)"
            )
        n = hand.actuator_names
        self.base = [int(i) for i in self.roles.slides]
        self.fingers = self.roles.fingers
        self.mid_sites = [hand.kp_site_ids[i] for i in (2, 3, 6, 7, 10, 11, 14, 15, 18, 19) if hand.kp_mask[i]]
        self.nominal = hand.neutral_actions.copy()
        preshape = dict(hand.mapping.grasp_preshape)
        r = self.roles
        # flexion joints of each long finger (index..little): they close together (one synergy per finger)
        self.synergy = [np.flatnonzero(r.is_flexion & (r.finger == f)) for f in range(1, 5)]
        self.synergy = [g for g in self.synergy if len(g) > 1]
        self.thumb = np.flatnonzero(r.finger == 0)
        # a hand-tuned pre-shape (the MPL hand's) keeps the planner's earlier objective and grip, so its
        # demonstrations stay as they were; the generic terms are for hands without one
        self.generic = not preshape
        if preshape:
            for k, v in preshape.items():
                self.nominal[n.index(k)] = v
        else:
            for k in np.flatnonzero(r.is_flexion & (r.finger > 0)):
                self.nominal[k] = hand.neutral_actions[k] + r.flex_sign[k] * 0.5 * (hand.upper[k] - hand.lower[k])
            self.nominal = hand.clip(self.nominal)
            self.nominal = self.opposition_preshape(self.nominal)
        # how deep each tip site sits inside its finger's pad: the press is planned at the pad's surface
        self.pad_depth = hand.task_pad_depth[1:] if self.generic else np.zeros(len(hand.task_site_ids_filled) - 1)

    def curl(self, a: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """How far each of ``joints`` is curled, as a fraction of its range (0 = fully open, 1 = fully curled)."""
        lo, hi = self.hand.lower[joints], self.hand.upper[joints]
        frac = (a[joints] - lo) / np.maximum(hi - lo, 1e-9)
        return np.where(self.roles.flex_sign[joints] > 0, frac, 1.0 - frac)

    def object_frame(self, a: np.ndarray) -> tuple[np.ndarray, float]:
        """Where the scene's object would be for pose ``a``: its centre just below the palm point, and its radius."""
        h, d = self.hand, self.data
        h.set_actions_qpos(d.qpos, a)
        mujoco.mj_kinematics(h.model, d)
        kp = h.keypoints(d)
        normal = palm_normal(h, kp)
        r_obj = float(h.object_size[0])
        return d.site_xpos[h.task_site_ids_filled[0]] + normal * (r_obj + 0.01), r_obj

    def opposition_preshape(self, a: np.ndarray) -> np.ndarray:
        """Thumb joints of the pre-shape by least squares: the thumb tip on the object's far side from the index
        and middle fingertips (opposing them across an object held under the palm), weakly pulled to neutral."""
        h, d = self.hand, self.data
        if len(self.thumb) == 0 or not h.task_mask[[1, 2, 3]].all():
            return a
        centre, r_obj = self.object_frame(a)
        fingers = d.site_xpos[h.task_site_ids[[2, 3]]].mean(0)
        away = centre - fingers
        normal = centre - d.site_xpos[h.task_site_ids_filled[0]]
        normal /= np.linalg.norm(normal)
        away -= (away @ normal) * normal  # across the object, in the palm's plane
        target = centre + r_obj * away / (np.linalg.norm(away) + 1e-12)
        idx = self.thumb

        def resid(z):
            b = a.copy()
            b[idx] = z
            h.set_actions_qpos(d.qpos, b)
            mujoco.mj_kinematics(h.model, d)
            return np.concatenate([(d.site_xpos[h.task_site_ids[1]] - target) * 10.0, (z - a[idx]) * 0.02])

        lo, hi = h.lower[idx], h.upper[idx]
        sol = least_squares(resid, np.clip(a[idx], lo, hi), bounds=(lo, hi), max_nfev=200)
        out = a.copy()
        out[idx] = sol.x
        return out

    def squeeze(self, grasp: np.ndarray, obj_pos: np.ndarray, amount: float) -> np.ndarray:
        """The grip: every finger joint (thumb included) that moves its fingertip towards the object's centre
        (|cos| > 0.5 between the tip's velocity and the tip -> centre direction) turns by ``amount`` that way."""
        h, d, r = self.hand, self.data, self.roles
        h.set_actions_qpos(d.qpos, grasp)
        mujoco.mj_kinematics(h.model, d)
        out = grasp.copy()
        for k in self.fingers:
            tip = d.site_xpos[h.task_site_ids_filled[1 + r.finger[k]]]
            if h.task_mask[1 + r.finger[k]] == 0:
                continue
            j = h.act_joint_ids[k]
            v = np.cross(d.xaxis[j], tip - d.xanchor[j])
            u = obj_pos - tip
            c = float(v @ u) / (np.linalg.norm(v) * np.linalg.norm(u) + 1e-12)
            if abs(c) > 0.5:
                out[k] += amount * np.sign(c)
        return h.clip(out)

    def touching_plan(self, obj_pos: np.ndarray, obj_quat: np.ndarray, yaw: float, clearance: float = 0.002):
        """The grasp as a person's hand holds the object: :meth:`plan` with each fingertip keypoint ``clearance`` m
        outside the surface (the pad touches, the tip's end stays out: a real hand cannot reach into the object)."""
        return self.plan(obj_pos, obj_quat, yaw, press=(self.pad_depth if self.generic else 0.0) - clearance)

    def plan(
        self, obj_pos: np.ndarray, obj_quat: np.ndarray, yaw: float, press: float | np.ndarray | None = None
    ) -> np.ndarray:
        """The grasp for the object at ``obj_pos``: each tip ``press`` m (one value, or one per finger) inside the
        object, measured from the finger pad's surface (``HandModel.task_pad_depth``) for hands without a
        hand-tuned pre-shape (default 0: the pad touches, the squeeze grips), from the tip site itself for the MPL
        hand (default 4 mm)."""
        h, d, r = self.hand, self.data, self.roles
        if press is None:
            press = 0.0 if self.generic else 0.004
        # tip-site target depth; the MPL hand's expression is kept as it was (bit-identical demonstrations)
        press_at = press - self.pad_depth if self.generic else press
        a0 = self.nominal.copy()
        if r.yaw >= 0:
            a0[r.yaw] = h.neutral_actions[r.yaw] + r.yaw_sign * yaw
        rot = quat_to_mat(obj_quat)
        r_obj = h.object_size[0]
        # start with the palm centre above the object
        h.set_actions_qpos(d.qpos, a0)
        mujoco.mj_kinematics(h.model, d)
        palm = d.site_xpos[h.task_site_ids[0]]
        a0[self.base] += r.base_shift(obj_pos + [0, 0, r_obj + 0.01] - palm)
        idx = np.array(self.base + self.fingers)
        nb = len(self.base)
        tmask = h.task_mask[1:] > 0

        def resid(z):
            a = a0.copy()
            a[idx] = z
            h.set_actions_qpos(d.qpos, a)
            mujoco.mj_kinematics(h.model, d)
            tp = d.site_xpos[h.task_site_ids_filled]
            sd = signed_distance(tp, h.object_shape, h.object_size, obj_pos, rot)
            mid = signed_distance(d.site_xpos[self.mid_sites], h.object_shape, h.object_size, obj_pos, rot)
            normals = tp - obj_pos
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            weights = np.array([[3.0], [2.0], [1], [1], [1], [1]]) * h.task_mask[:, None]
            balance = (normals * weights).sum(0)  # contact normals cancel: a squeeze
            # the thumb presses against the index and middle fingers, across the object
            opposition = np.zeros(3)
            if self.generic and h.task_mask[[1, 2, 3]].all():
                fm = normals[2] + normals[3]
                opposition = (normals[1] + fm / (np.linalg.norm(fm) + 1e-12)) * 0.3
            # fingertips at or below the object's equator: they lift it, not push it down and out
            below = np.maximum(normals[1:, 2] + 0.2, 0.0) * tmask * self.generic
            synergy = [(c - c.mean()) * 0.3 for c in (self.curl(a, g) for g in self.synergy) if self.generic]
            synergy = np.concatenate(synergy) if synergy else np.zeros(0)
            return np.concatenate(
                [
                    (sd[1:] + press_at) * 10.0 * tmask,
                    balance * 0.05,
                    [(sd[0] - 0.004) * 10.0],
                    np.minimum(mid - 0.010, 0.0) * 20.0,
                    (z[nb:] - self.nominal[self.fingers]) * 0.05,
                    opposition,
                    below,
                    synergy,
                ]
            )

        lo, hi = h.lower[idx], h.upper[idx]
        z0 = np.clip(a0[idx], lo, hi)
        sol = least_squares(resid, z0, bounds=(lo, hi), max_nfev=400)
        a = a0.copy()
        a[idx] = sol.x
        return a
