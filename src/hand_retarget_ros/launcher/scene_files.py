"""The launcher's scene file for ``--object`` (scene files are read by ``hand_retarget_ros.config.load_scene``)."""

from __future__ import annotations

from pathlib import Path

import yaml

from hand_pose_estimator.operator.synth_bag import scene_for_object
from hand_retarget_ros.config import DEFAULT_SCENE, load_scene, read_yaml


def write_object_scene(shape: str | None, directory: Path) -> str | None:
    """config/scene.yaml with the object ``shape`` (:func:`scene_for_object`), written to ``directory`` for
    the sim, retarget and camera nodes; None when ``shape`` is None or already the scene's."""
    if shape is None:
        return None
    setup = load_scene(DEFAULT_SCENE)
    if setup.scene.object.shape == shape:
        return None
    _, d = read_yaml(setup.path)  # the other sections (camera) are written back as they are
    d["scene"] = scene_for_object(setup.scene, shape).to_dict()
    path = directory / DEFAULT_SCENE
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return str(path)
