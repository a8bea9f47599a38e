"""Write a synthetic operator's demonstration as a rosbag2 (mcap), as a depth HPE would publish it:
PoseArray skeletons in the camera optical frame at the operator's rate, the ground truth
(``/hand_pose/skeleton_gt``), plus the object's pose.

The skeleton is the ground truth with a skeleton noise model (:class:`~hand_pose_estimator.noise.SkeletonNoise`),
or (:func:`synthesize_depth_hpe`) what the real front end makes of it: each frame rendered as the depth
camera sees it (:class:`~hand_pose_estimator.operator.operator_camera.OperatorCamera`, sensor noise on) and estimated by
the HPE network, frame-synchronously -- the live closed loop's camera -> HPE, without its dropped frames."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.noise import SkeletonNoise
from hand_pose_estimator.operator.operator_camera import OperatorCamera
from hand_pose_estimator.operator.synthetic_operator import Demonstration, OperatorConfig, SyntheticOperator
from hand_retarget_ros import topics
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.config import DEFAULT_INTRINSICS
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics

OBJECT_DEFAULTS = {"sphere": [0.035], "cylinder": [0.03, 0.045], "box": [0.03, 0.03, 0.04]}


@dataclass
class SynthResult:
    demo: Demonstration
    noisy_cam: np.ndarray  # (T, 21, 3) the published skeletons, camera optical frame
    dropped: np.ndarray  # (T,) frames published empty (no hand)
    hpe_ms: np.ndarray | None = None  # (T,) per-frame HPE time (depth-hpe only; NaN = no hand)


def scene_for_object(scene: SceneConfig, shape: str) -> SceneConfig:
    """``scene`` with the object ``shape`` of its default size, resting on the table (``scene`` if it has it)."""
    if shape == scene.object.shape:
        return scene
    return replace(scene, object=replace(scene.object, shape=shape, size=OBJECT_DEFAULTS[shape], pos=None))


def synthesize(
    hand_yaml: str, scene: SceneConfig, op: OperatorConfig, noise: SkeletonNoise | None, camera: CameraExtrinsics
) -> SynthResult:
    hand = HandModel(hand_yaml, scene)
    demo = SyntheticOperator(hand).generate(op)
    cam = camera.to_camera(demo.skeleton_world)
    dropped = np.zeros(len(cam), bool)
    if noise is not None:
        cam, dropped = noise.apply(cam, op.rate_hz, np.random.default_rng(op.seed + 7919))
    return SynthResult(demo, cam, dropped)


def synthesize_depth_hpe(
    hand_yaml: str,
    scene: SceneConfig,
    op: OperatorConfig,
    camera: CameraExtrinsics,
    estimator=None,
    intrinsics=None,
    depth_noise="default",
    progress: bool = False,
) -> SynthResult:
    """The operator of ``op`` seen by the synthetic depth camera and estimated by ``estimator`` (default:
    the shipped :class:`~hand_pose_estimator.estimator.HandPoseEstimator`, two passes as hpe_node runs it):
    camera_node's synthetic source and hpe_node, offline. ``depth_noise``: a DepthNoise, None (clean depth)
    or "default"; ``intrinsics`` default config/camera_intrinsics.yaml. The renders' ground-truth joints are
    the operator's skeleton (``camera.to_camera(demo.skeleton_world)``, what the bag gets)."""
    # heavy optional: torch (the estimator imports it at its top)
    from hand_pose_estimator.estimator import HandPoseEstimator

    hand = HandModel(hand_yaml, scene)
    k = intrinsics or Intrinsics.from_yaml(DEFAULT_INTRINSICS)
    est = estimator or HandPoseEstimator(threads=1)
    cam = OperatorCamera(
        hand,
        k,
        camera,
        scene,
        DepthNoise() if depth_noise == "default" else depth_noise,
        op.rate_hz,
        hand_yaml=hand_yaml,
        plan_on=op.plan_on,
    )
    try:
        demo = cam.load(op.seed)
        n = len(cam)
        out = np.zeros((n, 21, 3))
        dropped, ms = np.zeros(n, bool), np.full(n, np.nan)
        for i in tqdm(range(n), desc=f"depth + HPE, seed {op.seed}", unit="frame", disable=not progress):
            depth, _ = cam.frame(i)
            p = est.predict_full(depth, k)
            if p is None:
                dropped[i] = True
            else:
                out[i], ms[i] = p.joints, p.preprocess_ms + p.network_ms
    finally:
        cam.close()
    return SynthResult(demo, out, dropped, ms)


def write_skeleton_stream(
    w: BagWriter,
    stamps_ns: np.ndarray,
    skel_cam: np.ndarray,
    dropped: np.ndarray,
    gt_cam: np.ndarray,
    frame_id: str,
) -> None:
    """One frame per stamp: /hand_pose/skeleton (``skel_cam``, empty where ``dropped``: "no hand") and the ground
    truth /hand_pose/skeleton_gt (``gt_cam``), PoseArrays in the camera optical frame ``frame_id``."""
    for k, stamp in enumerate(stamps_ns):
        pts = np.empty((0, 3)) if dropped[k] else skel_cam[k]
        w.write_pose_array(topics.bag(topics.SKELETON), int(stamp), pts, frame_id)
        w.write_pose_array(topics.bag(topics.SKELETON_GT), int(stamp), gt_cam[k], frame_id)


def write_synth_bag(
    path: str | Path,
    res: SynthResult,
    camera: CameraExtrinsics,
    frame_id: str,
    overwrite: bool = False,
    t0_ns: int = 1_700_000_000_000_000_000,
) -> None:
    demo = res.demo
    gt_cam = camera.to_camera(demo.skeleton_world)
    with BagWriter(path, overwrite=overwrite) as w:
        w.write_pose_stamped(topics.bag(topics.OBJECT_POSE), t0_ns, demo.object_pos, demo.object_quat, "world")
        write_skeleton_stream(w, t0_ns + demo.stamps_ns, res.noisy_cam, res.dropped, gt_cam, frame_id)
