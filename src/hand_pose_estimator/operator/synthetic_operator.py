"""Synthetic operator: a human right hand (human proportions, randomisable shape) that reaches,
pre-shapes, grasps and lifts the object.

The operator's intent is planned on the robot model (a grasp that touches the object, found by least
squares on the model's kinematics); the skeleton the camera sees is that joint trajectory played on a
*human* hand: the same joint topology with human bone lengths, so its proportions differ from the
model's and retargeting has the domain gap the paper deals with.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import least_squares

from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.object_distance import signed_distance
from hand_retarget_ros.model.sim import quat_to_mat

FINGER_BODIES = {
    "thumb": ("thumb_prox", "thumb_dist", "kp_thumb_tip"),
    "index": ("index_mid", "index_dist", "kp_index_tip"),
    "middle": ("middle_mid", "middle_dist", "kp_middle_tip"),
    "ring": ("ring_mid", "ring_dist", "kp_ring_tip"),
    "pinky": ("pinky_mid", "pinky_dist", "kp_pinky_tip"),
}
MCP_BODIES = {
    "thumb": "thumb_meta",
    "index": "index_prox",
    "middle": "middle_prox",
    "ring": "ring_prox",
    "pinky": "pinky_prox",
}


@dataclass
class HumanHandShape:
    """Human bone lengths relative to the model: a global factor times per-finger, per-segment factors."""

    scale: float = 1.08
    palm_length: float = 1.0
    palm_width: float = 1.05
    finger: dict[str, list[float]] = field(
        default_factory=lambda: {
            "thumb": [1.05, 1.0, 0.95],
            "index": [0.95, 1.05, 1.0],
            "middle": [1.0, 1.05, 1.0],
            "ring": [0.97, 1.05, 1.0],
            "pinky": [1.0, 1.1, 1.05],
        }
    )

    @classmethod
    def random(cls, rng: np.random.Generator) -> "HumanHandShape":
        base = cls()
        return cls(
            scale=float(rng.uniform(1.02, 1.15)),
            palm_length=float(rng.uniform(0.95, 1.05)),
            palm_width=float(rng.uniform(0.95, 1.12)),
            finger={k: list(np.asarray(v) * rng.uniform(0.92, 1.08, 3)) for k, v in base.finger.items()},
        )


def human_hand_spec(mjcf: str, shape: HumanHandShape) -> mujoco.MjSpec:
    """The model's MJCF with human bone lengths (bodies, sites and capsules rescaled)."""
    spec = mujoco.MjSpec.from_file(mjcf)
    s = shape.scale
    for fname, bodies in FINGER_BODIES.items():
        mcp = spec.body(MCP_BODIES[fname])
        p = np.array(mcp.pos)
        mcp.pos = [p[0] * s, p[1] * s * shape.palm_width, p[2] * s * shape.palm_length]
        chain = [mcp] + [spec.body(b) for b in bodies[:2]]
        for seg, body in enumerate(chain):
            f = s * shape.finger[fname][seg]
            child = chain[seg + 1] if seg + 1 < len(chain) else None
            if child is not None:
                child.pos = list(np.array(child.pos) * f)
            else:
                tip = spec.site(bodies[2])
                tip.pos = list(np.array(tip.pos) * f)
            for g in body.geoms:
                if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    g.fromto = list(np.array(g.fromto) * f)
    palm = spec.geom("palm")
    palm.size = list(np.array(palm.size) * [s, s * shape.palm_width, s * shape.palm_length])
    palm.pos = list(np.array(palm.pos) * [s, s * shape.palm_width, s * shape.palm_length])
    return spec


def rescaled_hand_spec(hand: HandModel, shape: HumanHandShape) -> mujoco.MjSpec:
    """Any hand's spec (a copy of ``hand.spec``) with human bone lengths: along each finger's keypoint chain
    the body offsets (and the keypoint sites' offsets) of segment k scale by ``scale * finger[k]``; the
    bodies between the wrist keypoint and a finger's first keypoint by ``scale`` times the palm factors'
    mean. Only kinematics: geoms keep their size."""
    m = hand.model
    spec = hand.spec.copy()
    s = shape.scale
    palm_f = s * 0.5 * (shape.palm_length + shape.palm_width)
    names = ["thumb", "index", "middle", "ring", "pinky"]

    def chain(body: int) -> list[int]:
        out = []
        while body > 0:
            out.append(int(body))
            body = m.body_parentid[body]
        return out

    wrist_body = m.site_bodyid[hand.kp_site_ids[0]]
    factor: dict[int, float] = {}
    site_factor: dict[int, float] = {}
    for f in range(5):
        ids = [1 + 4 * f + k for k in range(4)]
        if not hand.kp_mask[ids].all():
            continue
        bodies = [int(m.site_bodyid[hand.kp_site_ids[i]]) for i in ids]
        for seg in range(4):  # bodies above keypoint seg, below keypoint seg-1 (the wrist for seg 0)
            upper = wrist_body if seg == 0 else bodies[seg - 1]
            fac = palm_f if seg == 0 else s * shape.finger[names[f]][seg - 1]
            for b in chain(bodies[seg]):
                if b == upper or upper not in chain(b):
                    break
                factor.setdefault(b, fac)
            site_factor[hand.kp_site_ids[ids[seg]]] = palm_f if seg == 0 else s * shape.finger[names[f]][seg - 1]
        # the tip site's offset in its body belongs to the last segment
        site_factor[hand.kp_site_ids[ids[3]]] = s * shape.finger[names[f]][2]
    for b, fac in factor.items():
        body = spec.body(m.body(b).name)
        body.pos = list(np.array(body.pos) * fac)
    for sid, fac in site_factor.items():
        site = spec.site(m.site(sid).name)
        site.pos = list(np.array(site.pos) * fac)
    return spec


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
    normal = np.cross(kp[5] - kp[0], kp[17] - kp[0])
    normal /= np.linalg.norm(normal) + 1e-12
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


def pad_depths(hand: HandModel) -> np.ndarray:
    """How far (m) each fingertip task site (thumb..little) lies inside its body's collision geometry: a sphere's
    or capsule's radius less the site's distance from its centre / axis, the deepest over the body's colliding
    spheres and capsules (0 for a site outside them or a hand whose pads are other shapes, e.g. meshes)."""
    m = hand.model
    d = mujoco.MjData(m)
    hand.set_actions_qpos(d.qpos, hand.neutral_actions)
    mujoco.mj_kinematics(m, d)
    out = np.zeros(len(hand.task_site_ids_filled) - 1)
    for i, sid in enumerate(hand.task_site_ids_filled[1:]):
        if not hand.task_mask[1 + i]:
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
        self.pad_depth = pad_depths(hand) if self.generic else np.zeros(len(hand.task_site_ids_filled) - 1)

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
        normal = np.cross(kp[5] - kp[0], kp[17] - kp[0])  # palmar normal of a right hand (as hand_roles)
        normal /= np.linalg.norm(normal) + 1e-12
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

    def plan(self, obj_pos: np.ndarray, obj_quat: np.ndarray, yaw: float, press: float | None = None) -> np.ndarray:
        """The grasp for the object at ``obj_pos``: each tip ``press`` m inside the object, measured from the finger
        pad's surface (:func:`pad_depths`) for hands without a hand-tuned pre-shape (default 0: the pad touches,
        the squeeze grips), from the tip site itself for the MPL hand (default 4 mm)."""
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
            below = np.maximum(normals[1:, 2] + 0.2, 0.0) * tmask * 1.0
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


@dataclass
class OperatorConfig:
    """One synthetic demonstration; ``seed`` randomises object placement, approach, timing, hand shape."""

    seed: int = 0
    rate_hz: float = 60.0
    reach_s: float = 1.0
    descend_s: float = 0.8
    close_s: float = 0.6
    squeeze_s: float = 0.3
    lift_s: float = 1.5
    hold_s: float = 0.8
    lift_height: float = 0.2
    squeeze: float = 0.15  # rad the operator closes beyond the planned contact (grip)
    object_jitter: float = 0.03  # m, uniform in x and y
    yaw_jitter: float = 0.25  # rad
    random_shape: bool = True


@dataclass
class Demonstration:
    stamps_ns: np.ndarray  # (T,)
    skeleton_world: np.ndarray  # (T, 21, 3) the human hand, world frame
    intent: np.ndarray  # (T, n_act) model actions the operator meant (ground truth of the synthesis)
    object_pos: np.ndarray
    object_quat: np.ndarray
    shape: HumanHandShape


def _smooth(a0: np.ndarray, a1: np.ndarray, n: int) -> np.ndarray:
    s = (np.arange(1, n + 1) / n)[:, None]
    s = s * s * s * (10 - 15 * s + 6 * s * s)  # minimum-jerk profile
    return a0 + (a1 - a0) * s


class SyntheticOperator:
    """Generates demonstrations for a hand model + scene (the model must include the scene)."""

    def __init__(self, hand: HandModel):
        if hand.object_body < 0:
            raise ValueError("SyntheticOperator needs a hand model built with a scene")
        self.hand = hand
        self.planner = GraspPlanner(hand)

    def human_model(self, shape: HumanHandShape) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
        """The human hand (model, qpos addresses of the actions, keypoint site ids): for the MPL topology the
        hand the depth renderer draws (:func:`human_hand_spec`), else the hand's own kinematics rescaled
        (:func:`rescaled_hand_spec`)."""
        h = self.hand
        if all(mujoco.mj_name2id(h.model, mujoco.mjtObj.mjOBJ_BODY, b) >= 0 for b in MCP_BODIES.values()):
            m = human_hand_spec(str(h.mapping.mjcf), shape).compile()
            names = [h.model.joint(j).name for j in h.act_joint_ids]
            qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names])
            sites = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in h.kp_site_names])
            return m, qadr, sites
        m = rescaled_hand_spec(h, shape).compile()
        return m, h.act_qposadr.copy(), h.kp_site_ids_filled.copy()

    def generate(self, cfg: OperatorConfig) -> Demonstration:
        h = self.hand
        rng = np.random.default_rng(cfg.seed)
        scene = h.scene
        obj_pos = scene.object_pos().copy()
        obj_pos[:2] += rng.uniform(-cfg.object_jitter, cfg.object_jitter, 2)
        obj_quat = np.asarray(scene.object.quat, float)
        yaw = float(rng.uniform(-cfg.yaw_jitter, cfg.yaw_jitter))
        grasp = self.planner.plan(obj_pos, obj_quat, yaw)
        roles = self.planner.roles
        base = self.planner.base
        opened = grasp.copy()
        fingers = self.planner.fingers
        opened[fingers] = h.neutral_actions[fingers]
        if roles.opposition >= 0:
            opened[roles.opposition] = grasp[roles.opposition]
        pre = opened.copy()
        pre[base] += roles.base_shift([0, 0, 0.06])
        start = h.neutral_actions.copy()
        start[base] = pre[base] + roles.base_shift([rng.uniform(-0.05, 0.05), -0.1, 0.08])
        if roles.yaw >= 0:
            start[roles.yaw] = h.neutral_actions[roles.yaw] + roles.yaw_sign * yaw * 0.5
        if self.planner.generic:
            squeezed = self.planner.squeeze(grasp, obj_pos, cfg.squeeze)
        else:  # the flexion joints that closed from the open hand close further
            sign = roles.flex_sign[fingers]
            closing = (grasp[fingers] - opened[fingers]) * sign > 0
            squeezed = grasp.copy()
            squeezed[np.array(fingers)[closing]] += cfg.squeeze * sign[closing]
            squeezed = h.clip(squeezed)
        lifted = squeezed.copy()
        lifted[base] += roles.base_shift([0, 0, cfg.lift_height])
        tscale = rng.uniform(0.85, 1.15) if cfg.random_shape else 1.0
        seg = lambda s: max(2, int(round(s * tscale * cfg.rate_hz)))  # noqa: E731
        path = np.concatenate(
            [
                start[None],
                _smooth(start, pre, seg(cfg.reach_s)),
                _smooth(pre, opened, seg(cfg.descend_s)),
                _smooth(opened, grasp, seg(cfg.close_s)),
                _smooth(grasp, squeezed, seg(cfg.squeeze_s)),
                _smooth(squeezed, lifted, seg(cfg.lift_s)),
                np.repeat(lifted[None], seg(cfg.hold_s), axis=0),
            ]
        )
        shape = HumanHandShape.random(rng) if cfg.random_shape else HumanHandShape()
        m, qadr, sites = self.human_model(shape)
        d = mujoco.MjData(m)
        skel = np.empty((len(path), len(sites), 3))
        for t, a in enumerate(path):
            d.qpos[qadr] = a
            mujoco.mj_kinematics(m, d)
            skel[t] = d.site_xpos[sites]
        stamps = (np.arange(len(path)) * 1e9 / cfg.rate_hz).astype(np.int64)
        return Demonstration(stamps, skel, path, obj_pos, obj_quat, shape)
