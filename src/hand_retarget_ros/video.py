"""Offscreen MuJoCo video of a simulated episode (MUJOCO_GL=egl), written as mp4 with OpenCV."""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np


class EpisodeVideo:
    """Renders the scene every ``every``-th call from a camera orbiting-free view of the object."""

    def __init__(
        self, path: str | Path, model: mujoco.MjModel, fps: float, every: int = 1, size: tuple[int, int] = (640, 480)
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.renderer = mujoco.Renderer(model, size[1], size[0])
        self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not self.writer.isOpened():
            raise OSError(f"cannot open video file {self.path} for writing")
        self.every = max(1, every)
        self.calls = 0
        self.frames = 0
        self.cam = mujoco.MjvCamera()
        self.cam.distance, self.cam.azimuth, self.cam.elevation = 0.55, 125.0, -20.0

    def add(self, data: mujoco.MjData, text: str = "") -> None:
        self.calls += 1
        if (self.calls - 1) % self.every:
            return
        self.cam.lookat[:] = [0.0, 0.0, 0.09]
        self.renderer.update_scene(data, self.cam)
        img = np.ascontiguousarray(self.renderer.render()[:, :, ::-1])
        if text:
            cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        self.writer.write(img)
        self.frames += 1

    def close(self) -> None:
        self.writer.release()
        self.renderer.close()
