"""The launcher's scene files: the scene a run uses, and a scene file for ``--object``.

Scene files are read by the configuration layer (``hand_retarget_ros.config``); this module only picks the
file of a run and writes the ``--object`` variant.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from hand_pose_estimator.synth_bag import scene_for_object

from ..config import DEFAULT_HAND, DEFAULT_SCENE, read_yaml
from ..config import load_scene as load_scene_file
from ..scene import SceneConfig
from ..skeleton import CameraExtrinsics


@dataclass(frozen=True)
class RunScene:
    """A scene file read: the hand mapping the synthetic operator uses, the scene, the depth camera."""

    hand: str
    scene: SceneConfig
    camera: CameraExtrinsics
    camera_frame_id: str


def load_scene(path: str | None = None) -> RunScene:
    """``path`` (default config/scene.yaml), as the nodes read it."""
    s = load_scene_file(path or DEFAULT_SCENE)
    return RunScene(DEFAULT_HAND, s.scene, s.camera, s.camera_frame_id)


def write_object_scene(shape: str | None, directory: Path) -> str | None:
    """config/scene.yaml with the object ``shape`` (:func:`scene_for_object`), written to ``directory`` for
    the sim, retarget and camera nodes; None when ``shape`` is None or already the scene's."""
    if shape is None:
        return None
    setup = load_scene_file(DEFAULT_SCENE)
    if setup.scene.object.shape == shape:
        return None
    _, d = read_yaml(setup.path)  # the other sections (camera) are written back as they are
    d["scene"] = scene_for_object(setup.scene, shape).to_dict()
    path = directory / DEFAULT_SCENE
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return str(path)
