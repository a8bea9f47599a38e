"""A synthetic operator's demonstration as the depth camera sees it: :class:`OperatorCamera` (docs/hpe.md).

Shared by camera_node's synthetic source and ``hand-retarget synth --noise depth-hpe``, so both see the
same frames; :func:`carried_object_poses` moves the object with the hand after the grasp.
"""

from __future__ import annotations

import numpy as np

from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.depth_render import DepthRenderer, random_thickness
from hand_pose_estimator.operator.synthetic_operator import Demonstration, OperatorConfig, SyntheticOperator
from hand_retarget_ros.config import DEFAULT_HAND
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics

__all__ = ["OperatorCamera", "carried_object_poses"]


def carried_object_poses(demo: Demonstration, actuator_names: list[str]) -> np.ndarray:
    """(T, 7) object pose per frame (pos xyz + quat wxyz, world) for a demonstration: the object rests
    at ``demo.object_pos`` until the hand's lowest point (the grasp) and then rises and moves with the
    hand base (the operator lifts it), so that renders of the lift phase show the object in the hand."""
    a = np.asarray(demo.intent)
    base = a[:, [actuator_names.index(n) for n in ("base_x", "base_y", "base_z")]]
    z = base[:, 2]
    t_grasp = int(len(z) - 1 - np.argmin(z[::-1]))  # last frame at the lowest base height
    off = np.zeros_like(base)
    off[t_grasp:] = base[t_grasp:] - base[t_grasp]
    off[:, 2] = np.maximum(off[:, 2], 0.0)
    pos = demo.object_pos[None, :] + off
    quat = np.repeat(np.asarray(demo.object_quat, float)[None], len(a), axis=0)
    return np.concatenate([pos, quat], axis=1)


class OperatorCamera:
    """A synthetic operator's demonstration as the depth camera sees it: one :class:`DepthRenderer` (one GL
    context) re-shaped per demonstration, with the demonstration's human hand shape, a skin thickness seeded
    by the operator seed, and the object carried by the hand (:func:`carried_object_poses`). Shared by
    camera_node's synthetic source and ``hand-retarget synth --noise depth-hpe``, so both see the same frames.

    ``load(seed)`` generates and shows the demonstration of ``OperatorConfig(seed, rate_hz, plan_on)``; ``frame(k)``
    renders its frame ``k``: (depth uint16 mm, ground-truth joints (21, 3) in the optical frame).
    """

    def __init__(
        self,
        hand,
        intrinsics: Intrinsics,
        camera: CameraExtrinsics,
        scene: SceneConfig,
        noise: DepthNoise | None,
        rate_hz: float,
        *,
        hand_yaml: str = DEFAULT_HAND,
        max_range_m: float = 1.5,
        plan_on: str = "robot",
    ):
        self.hand, self.intrinsics, self.camera, self.scene = hand, intrinsics, camera, scene
        self.operator = SyntheticOperator(hand)
        self.noise, self.rate_hz, self.max_range_m = noise, float(rate_hz), max_range_m
        self.plan_on = plan_on
        # the operator's own hand (plan_on="human") is drawn on the default hand's topology, whatever robot
        self.hand_yaml = DEFAULT_HAND if plan_on == "human" else hand_yaml
        self.renderer: DepthRenderer | None = None
        self.seed: int | None = None

    def load(self, seed: int) -> Demonstration:
        self.demo = self.operator.generate(OperatorConfig(seed=int(seed), rate_hz=self.rate_hz, plan_on=self.plan_on))
        self.poses = carried_object_poses(self.demo, self.demo.actuator_names or self.hand.actuator_names)
        self.thickness = random_thickness(np.random.default_rng([int(seed), 1]))
        if self.renderer is None:
            self.renderer = DepthRenderer(
                self.demo.shape,
                self.intrinsics,
                self.camera,
                self.scene,
                self.noise,
                hand_yaml=self.hand_yaml,
                thickness=self.thickness,
                max_range_m=self.max_range_m,
                seed=int(seed),
            )
        else:
            self.renderer.set_shape(self.demo.shape, self.thickness)
            self.renderer.rng = np.random.default_rng(int(seed))
        self.seed = int(seed)
        return self.demo

    def __len__(self) -> int:
        return len(self.demo.intent)

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        assert self.renderer is not None, "load(seed) first"
        return self.renderer.render(self.demo.intent[k], self.poses[k])

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
