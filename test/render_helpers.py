"""Noisy depth renders of a synthetic operator for the HPE tests (test_hpe.py, test_hpe_node.py)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.depth_render import DepthRenderer, Intrinsics
from hand_pose_estimator.operator.operator_camera import carried_object_poses
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator
from hand_retarget_ros.config import load_scene
from hand_retarget_ros.model.hand_model import HandModel


@contextlib.contextmanager
def operator_renderer(seed: int) -> Iterator[tuple]:
    """(demonstration, DepthRenderer with the depth noise, carried object poses, intrinsics) of the synthetic
    operator ``seed`` -- an operator and hand shape the shipped HPE did not see, for a seed outside its data."""
    setup = load_scene()
    scene, camera = setup.scene, setup.camera
    demo = SyntheticOperator(HandModel("hands/mpl_right.yaml", scene)).generate(OperatorConfig(seed=seed))
    intr = Intrinsics()
    with DepthRenderer(demo.shape, intr, camera, scene, DepthNoise(), seed=seed) as r:
        yield demo, r, carried_object_poses(demo, r.actuator_names), intr
