"""Write a synthetic operator's demonstration as a rosbag2 (mcap), as a depth HPE would publish it:
PoseArray skeletons in the camera optical frame at the operator's rate, plus the object's pose."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hand_retarget_ros.bag_io import BagWriter
from hand_retarget_ros.hand_model import HandModel
from hand_retarget_ros.scene import SceneConfig
from hand_retarget_ros.skeleton import CameraExtrinsics

from .noise import HPENoise
from .synthetic_operator import Demonstration, OperatorConfig, SyntheticOperator

OBJECT_DEFAULTS = {"sphere": [0.035], "cylinder": [0.03, 0.045], "box": [0.03, 0.03, 0.04]}


@dataclass
class SynthResult:
    demo: Demonstration
    noisy_cam: np.ndarray
    dropped: np.ndarray


def scene_for_object(scene: SceneConfig, shape: str) -> SceneConfig:
    if shape == scene.object.shape:
        return scene
    d = scene.to_dict()
    d["object"].update(shape=shape, size=OBJECT_DEFAULTS[shape], pos=None)
    return SceneConfig.from_dict(d)


def synthesize(hand_yaml: str, scene: SceneConfig, op: OperatorConfig, noise: HPENoise | None,
               camera: CameraExtrinsics) -> SynthResult:
    hand = HandModel(hand_yaml, scene)
    demo = SyntheticOperator(hand).generate(op)
    cam = camera.to_camera(demo.skeleton_world)
    dropped = np.zeros(len(cam), bool)
    if noise is not None:
        cam, dropped = noise.apply(cam, op.rate_hz, np.random.default_rng(op.seed + 7919))
    return SynthResult(demo, cam, dropped)


def write_synth_bag(path: str | Path, res: SynthResult, camera: CameraExtrinsics, frame_id: str,
                    overwrite: bool = False, t0_ns: int = 1_700_000_000_000_000_000) -> None:
    demo = res.demo
    gt_cam = camera.to_camera(demo.skeleton_world)
    with BagWriter(path, overwrite=overwrite) as w:
        w.write_pose_stamped("/object/pose", t0_ns, demo.object_pos, demo.object_quat, "world")
        for k, st in enumerate(demo.stamps_ns):
            stamp = int(t0_ns + st)
            pts = np.empty((0, 3)) if res.dropped[k] else res.noisy_cam[k]
            w.write_pose_array("/hand_pose/skeleton", stamp, pts, frame_id)
            w.write_pose_array("/hand_pose/skeleton_gt", stamp, gt_cam[k], frame_id)
