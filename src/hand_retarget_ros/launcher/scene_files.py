"""The launcher's scene files: the scene a run uses, and a scene file for ``--object``.

The one place the launcher reads scene YAML (through the CLI's loader for now; it moves to
``hand_retarget_ros.config`` with the configuration layer).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from hand_pose_estimator.synth_bag import scene_for_object

from ..hand_model import find_config
from ..scene import SceneConfig
from ..skeleton import CameraExtrinsics

DEFAULT_SCENE = 'scene.yaml'


@dataclass(frozen=True)
class RunScene:
    """A scene file read: the hand mapping the synthetic operator uses, the scene, the depth camera."""

    hand: str
    scene: SceneConfig
    camera: CameraExtrinsics
    camera_frame_id: str


def load_scene(path: str | None = None) -> RunScene:
    """``path`` (default config/scene.yaml), as the nodes read it."""
    # the CLI imports the launcher (cli_teleop), so its loader is read at call time, not at import
    from ..cli import DEFAULT_HAND, _load_scene

    scene, camera, frame_id = _load_scene(path or DEFAULT_SCENE)
    return RunScene(DEFAULT_HAND, scene, camera, frame_id)


def write_object_scene(shape: str | None, directory: Path) -> str | None:
    """config/scene.yaml with the object ``shape`` (:func:`scene_for_object`), written to ``directory`` for
    the sim, retarget and camera nodes; None when ``shape`` is None or already the scene's."""
    if shape is None:
        return None
    with open(find_config(DEFAULT_SCENE)) as f:
        d = yaml.safe_load(f) or {}
    scene = SceneConfig.from_dict(d.get('scene', {}))
    if scene.object.shape == shape:
        return None
    d['scene'] = scene_for_object(scene, shape).to_dict()
    path = directory / DEFAULT_SCENE
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return str(path)
