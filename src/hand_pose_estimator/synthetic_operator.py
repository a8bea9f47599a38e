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

from hand_retarget_ros.hand_model import HandModel
from hand_retarget_ros.object_distance import signed_distance
from hand_retarget_ros.sim import quat_to_mat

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


class GraspPlanner:
    """Finds the model's grasp of the object: fingertips on the surface, palm just above it."""

    def __init__(self, hand: HandModel):
        self.hand = hand
        self.data = mujoco.MjData(hand.model)
        n = hand.actuator_names
        self.base = [n.index(k) for k in ("base_x", "base_y", "base_z")]
        self.fingers = [i for i, k in enumerate(n) if k.split("_")[0] in FINGER_BODIES]
        m = hand.model
        self.mid_sites = [hand.kp_site_ids[i] for i in (2, 3, 6, 7, 10, 11, 14, 15, 18, 19)]
        self.nominal = hand.neutral_actions.copy()
        for k, v in dict(thumb_ABD=1.3, thumb_MCP=0.3, thumb_PIP=0.4, thumb_DIP=0.3).items():
            self.nominal[n.index(k)] = v
        for f in ("index", "middle", "ring", "pinky"):
            for j, v in zip(("ABD", "MCP", "PIP", "DIP"), (0.05, 0.8, 0.9, 0.6)):
                self.nominal[n.index(f"{f}_{j}")] = v
        self.nominal[n.index("middle_ABD")] = 0.0
        del m

    def plan(self, obj_pos: np.ndarray, obj_quat: np.ndarray, yaw: float, press: float = 0.004) -> np.ndarray:
        h, d = self.hand, self.data
        n = h.actuator_names
        a0 = self.nominal.copy()
        a0[n.index("base_rz")] = yaw
        rot = quat_to_mat(obj_quat)
        r_obj = h.object_size[0]
        # start with the palm centre above the object
        h.set_actions_qpos(d.qpos, a0)
        mujoco.mj_kinematics(h.model, d)
        palm = d.site_xpos[h.task_site_ids[0]]
        a0[self.base] += obj_pos + [0, 0, r_obj + 0.01] - palm
        idx = np.array(self.base + self.fingers)

        def resid(z):
            a = a0.copy()
            a[idx] = z
            h.set_actions_qpos(d.qpos, a)
            mujoco.mj_kinematics(h.model, d)
            tp = d.site_xpos[h.task_site_ids]
            sd = signed_distance(tp, h.object_shape, h.object_size, obj_pos, rot)
            mid = signed_distance(d.site_xpos[self.mid_sites], h.object_shape, h.object_size, obj_pos, rot)
            normals = tp - obj_pos
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            balance = (normals * [[3.0], [2.0], [1], [1], [1], [1]]).sum(0)  # contact normals cancel: a squeeze
            return np.concatenate(
                [
                    (sd[1:] + press) * 10.0,
                    balance * 0.05,
                    [(sd[0] - 0.004) * 10.0],
                    np.minimum(mid - 0.010, 0.0) * 20.0,
                    (z[3:] - self.nominal[self.fingers]) * 0.05,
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
        spec = human_hand_spec(str(self.hand.mapping.mjcf), shape)
        m = spec.compile()
        names = self.hand.actuator_names
        qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in names])
        sites = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in self.hand.kp_site_names])
        return m, qadr, sites

    def generate(self, cfg: OperatorConfig) -> Demonstration:
        h = self.hand
        rng = np.random.default_rng(cfg.seed)
        n = h.actuator_names
        scene = h.scene
        obj_pos = scene.object_pos().copy()
        obj_pos[:2] += rng.uniform(-cfg.object_jitter, cfg.object_jitter, 2)
        obj_quat = np.asarray(scene.object.quat, float)
        yaw = float(rng.uniform(-cfg.yaw_jitter, cfg.yaw_jitter))
        grasp = self.planner.plan(obj_pos, obj_quat, yaw)
        ib = n.index("base_z")
        opened = grasp.copy()
        fingers = self.planner.fingers
        opened[fingers] = h.neutral_actions[fingers]
        opened[n.index("thumb_ABD")] = grasp[n.index("thumb_ABD")]
        pre = opened.copy()
        pre[ib] += 0.06
        start = h.neutral_actions.copy()
        start[[n.index("base_x"), n.index("base_y"), ib]] = pre[[n.index("base_x"), n.index("base_y"), ib]] + [
            rng.uniform(-0.05, 0.05),
            -0.1,
            0.08,
        ]
        start[n.index("base_rz")] = yaw * 0.5
        closing = grasp[fingers] > opened[fingers]
        squeezed = grasp.copy()
        squeezed[np.array(fingers)[closing]] += cfg.squeeze
        squeezed = h.clip(squeezed)
        lifted = squeezed.copy()
        lifted[ib] += cfg.lift_height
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
