"""Synthetic operator: a human right hand (human proportions, randomisable shape) that reaches,
pre-shapes, grasps and lifts the object.

The operator's intent is planned on the robot model (a grasp that touches the object, found by least
squares on the model's kinematics: :mod:`~hand_pose_estimator.operator.grasp_plan`); the skeleton the camera
sees is that joint trajectory played on a *human* hand: the same joint topology with human bone lengths
(:mod:`~hand_pose_estimator.operator.hand_shape`), so its proportions differ from the model's and retargeting
has the domain gap the paper deals with.

That operator favours the robot it was planned on: eq. 7's rescale about the wrist gives the planned grasp back on
that hand, however far the human's longer fingers reach into the object. ``OperatorConfig.plan_on = "human"``
plans the grasp on the human hand itself instead (fingertips on the object's surface, as a person's rest there),
so the demonstration is the same whatever robot hand it is retargeted onto.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from hand_pose_estimator.operator.grasp_plan import GraspPlanner
from hand_pose_estimator.operator.hand_shape import MCP_BODIES, HumanHandShape, human_hand_spec, rescaled_hand_spec
from hand_retarget_ros.config import DEFAULT_HAND
from hand_retarget_ros.model.hand_model import HandMapping, HandModel
from hand_retarget_ros.model.scene import SceneConfig

#: where the grasp is planned: on the robot model (played on human bone lengths) or on the human hand itself
PLAN_ON = ("robot", "human")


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
    human_squeeze: float = 0.02  # the same with plan_on="human": a person's fingers barely move as they grip
    object_jitter: float = 0.03  # m, uniform in x and y
    yaw_jitter: float = 0.25  # rad
    random_shape: bool = True
    plan_on: str = "robot"  # PLAN_ON: "human" plans on the operator's own hand, the same for every robot hand


@dataclass
class Demonstration:
    stamps_ns: np.ndarray  # (T,)
    skeleton_world: np.ndarray  # (T, 21, 3) the human hand, world frame
    intent: np.ndarray  # (T, n_act) model actions the operator meant (ground truth of the synthesis)
    object_pos: np.ndarray
    object_quat: np.ndarray
    shape: HumanHandShape
    actuator_names: list[str] | None = None  # the model ``intent`` is in (the human hand's with plan_on="human")


def human_hand_model(scene: SceneConfig, shape: HumanHandShape) -> HandModel:
    """The operator's own hand as a :class:`HandModel` in ``scene``: the default hand's topology with the human bone
    lengths of ``shape`` (:func:`human_hand_spec`, the hand the depth renderer draws), whatever robot is retargeted."""
    mapping = HandMapping.from_yaml(DEFAULT_HAND)
    with tempfile.TemporaryDirectory() as tmp:  # HandModel compiles from a file; the compiled model outlives it
        xml = Path(tmp) / "human_right.xml"
        xml.write_text(human_hand_spec(str(mapping.mjcf), shape).to_xml())
        return HandModel(replace(mapping, name="human_right", mjcf=xml), scene)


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
        """The demonstration of ``cfg``: planned on the robot model or, with ``plan_on="human"``, on the human hand
        of the seed's shape. Both draw the same object placement, approach, timing and hand shape from the seed."""
        if cfg.plan_on not in PLAN_ON:
            raise ValueError(f"OperatorConfig.plan_on must be one of {PLAN_ON}, got {cfg.plan_on!r}")
        rng = np.random.default_rng(cfg.seed)
        obj_pos = self.hand.scene.object_pos().copy()
        obj_pos[:2] += rng.uniform(-cfg.object_jitter, cfg.object_jitter, 2)
        obj_quat = np.asarray(self.hand.scene.object.quat, float)
        yaw = float(rng.uniform(-cfg.yaw_jitter, cfg.yaw_jitter))
        approach = float(rng.uniform(-0.05, 0.05))
        tscale = rng.uniform(0.85, 1.15) if cfg.random_shape else 1.0
        shape = HumanHandShape.random(rng) if cfg.random_shape else HumanHandShape()
        if cfg.plan_on == "human":
            human = human_hand_model(self.hand.scene, shape)
            path = self._path(GraspPlanner(human), obj_pos, obj_quat, yaw, approach, tscale, cfg, touching=True)
            m, qadr, sites = human.model, human.act_qposadr, human.kp_site_ids_filled
            names = human.actuator_names
        else:
            path = self._path(self.planner, obj_pos, obj_quat, yaw, approach, tscale, cfg)
            m, qadr, sites = self.human_model(shape)
            names = self.hand.actuator_names
        d = mujoco.MjData(m)
        skel = np.empty((len(path), len(sites), 3))
        for t, a in enumerate(path):
            d.qpos[qadr] = a
            mujoco.mj_kinematics(m, d)
            skel[t] = d.site_xpos[sites]
        stamps = (np.arange(len(path)) * 1e9 / cfg.rate_hz).astype(np.int64)
        return Demonstration(stamps, skel, path, obj_pos, obj_quat, shape, list(names))

    @staticmethod
    def _path(
        planner: GraspPlanner,
        obj_pos: np.ndarray,
        obj_quat: np.ndarray,
        yaw: float,
        approach: float,
        tscale: float,
        cfg: OperatorConfig,
        touching: bool = False,
    ) -> np.ndarray:
        """(T, n_act) actions of ``planner.hand``: reach, descend, close, squeeze, lift, hold. ``touching``: the
        grasp of :meth:`GraspPlanner.touching_plan` and the squeeze ``cfg.human_squeeze`` (a person's hand)."""
        h = planner.hand
        grasp = planner.touching_plan(obj_pos, obj_quat, yaw) if touching else planner.plan(obj_pos, obj_quat, yaw)
        squeeze = cfg.human_squeeze if touching else cfg.squeeze
        roles = planner.roles
        base = planner.base
        opened = grasp.copy()
        fingers = planner.fingers
        opened[fingers] = h.neutral_actions[fingers]
        if roles.opposition >= 0:
            opened[roles.opposition] = grasp[roles.opposition]
        pre = opened.copy()
        pre[base] += roles.base_shift([0, 0, 0.06])
        start = h.neutral_actions.copy()
        start[base] = pre[base] + roles.base_shift([approach, -0.1, 0.08])
        if roles.yaw >= 0:
            start[roles.yaw] = h.neutral_actions[roles.yaw] + roles.yaw_sign * yaw * 0.5
        if planner.generic:
            squeezed = planner.squeeze(grasp, obj_pos, squeeze)
        else:  # the flexion joints that closed from the open hand close further
            sign = roles.flex_sign[fingers]
            closing = (grasp[fingers] - opened[fingers]) * sign > 0
            squeezed = grasp.copy()
            squeezed[np.array(fingers)[closing]] += squeeze * sign[closing]
            squeezed = h.clip(squeezed)
        lifted = squeezed.copy()
        lifted[base] += roles.base_shift([0, 0, cfg.lift_height])
        seg = lambda s: max(2, int(round(s * tscale * cfg.rate_hz)))  # noqa: E731
        return np.concatenate(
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
