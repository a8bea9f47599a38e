"""Offscreen MuJoCo video of a simulated episode (MUJOCO_GL=egl), written as mp4 with OpenCV.

:class:`EpisodeVideo` renders the scene; with ``camera_panel`` it puts the depth camera's view beside it (the
depth image colour-mapped, or a dark canvas when there is none, with the estimated skeleton -- and the ground
truth, where known -- projected through the camera's
:class:`~hand_retarget_ros.model.intrinsics.Intrinsics`): the side-by-side view of ``hand-retarget
replay --video``, ``hand-retarget bag video`` and ``make demo`` (:mod:`hand_retarget_ros.viz.bag_video`).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.skeleton import FINGER_JOINTS, N_JOINTS, PARENT

#: one panel of the side-by-side view, (width, height) in pixels
PANEL_SIZE = (320, 240)
#: BGR colours of the skeletons drawn into the camera panel
ESTIMATE_BGR = (255, 255, 255)
TRUTH_BGR = (80, 220, 80)
#: per finger (thumb .. pinky) joint dots of the estimate, BGR
FINGER_BGR = ((60, 60, 255), (60, 200, 255), (80, 255, 80), (255, 200, 60), (255, 80, 200))


def project_in_front(intrinsics: Intrinsics, points_cam: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates of (N, 3) optical-frame points through ``intrinsics``; NaN behind the camera."""
    p = np.asarray(points_cam, float).reshape(-1, 3).copy()
    p[:, 2] = np.where(p[:, 2] > 1e-6, p[:, 2], np.nan)
    return intrinsics.project(p)


def depth_colormap(depth_mm: np.ndarray, near_mm: float | None = None, far_mm: float | None = None) -> np.ndarray:
    """(H, W, 3) BGR of a depth image in millimetres (0 = invalid, drawn black): near red .. far blue (turbo),
    over ``near_mm`` .. ``far_mm`` (default: the valid pixels' 2nd and 98th percentiles)."""
    d = np.asarray(depth_mm, float)
    valid = d > 0
    if not valid.any():
        return np.zeros((*d.shape, 3), np.uint8)
    lo = np.percentile(d[valid], 2) if near_mm is None else near_mm
    hi = np.percentile(d[valid], 98) if far_mm is None else far_mm
    scaled = np.clip((hi - d) / max(hi - lo, 1.0), 0.0, 1.0) ** 2  # near = 1 (red in turbo); squared: more
    # of the colour range for the hand in front than for the table behind it
    img = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    img[~valid] = 0
    return img


def draw_skeleton(img: np.ndarray, uv: np.ndarray, bgr: tuple[int, int, int], joints: bool = True) -> None:
    """Draw a 21-joint skeleton (MANO order, pixel coordinates ``uv`` (21, 2)) into ``img`` in place: bones in
    ``bgr``, with ``joints`` a dot per joint coloured by finger."""
    uv = np.asarray(uv, float).reshape(N_JOINTS, 2)
    ok = np.isfinite(uv).all(axis=1) & (np.abs(uv) < 1e5).all(axis=1)
    pts = np.where(ok[:, None], uv, 0).round().astype(int)
    for j in range(1, N_JOINTS):
        if ok[j] and ok[PARENT[j]]:
            cv2.line(img, tuple(pts[PARENT[j]]), tuple(pts[j]), bgr, 1, cv2.LINE_AA)
    if joints:
        for f, chain in enumerate(FINGER_JOINTS):
            for j in chain:
                if ok[j]:
                    cv2.circle(img, tuple(pts[j]), 2, FINGER_BGR[f], -1, cv2.LINE_AA)
        if ok[0]:
            cv2.circle(img, tuple(pts[0]), 3, bgr, -1, cv2.LINE_AA)


def put_text(img: np.ndarray, text: str, row: int = 0, scale: float = 0.45) -> None:
    """A line of white text with a dark outline at the top left (``row`` 0, 1, ...)."""
    org = (6, 16 + int(row * 40 * scale))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)


def camera_panel(
    pinhole: Intrinsics,
    size: tuple[int, int],
    depth_mm: np.ndarray | None = None,
    skeleton: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    text: str = "",
) -> np.ndarray:
    """The depth camera's view, ``size`` (width, height) BGR: ``depth_mm`` colour-mapped (a dark canvas of the
    pinhole's size without it), the ground truth ``truth`` and the estimate ``skeleton`` ((21, 3) m, optical
    frame) projected through ``pinhole``, and ``text``."""
    if depth_mm is not None:
        img = cv2.resize(depth_colormap(depth_mm), size, interpolation=cv2.INTER_NEAREST)
    else:
        img = np.full((size[1], size[0], 3), 40, np.uint8)
    scale = np.array([size[0] / pinhole.width, size[1] / pinhole.height])  # pinhole pixels -> panel pixels
    if truth is not None:
        draw_skeleton(img, project_in_front(pinhole, truth) * scale, TRUTH_BGR, joints=False)
    if skeleton is not None:
        draw_skeleton(img, project_in_front(pinhole, skeleton) * scale, ESTIMATE_BGR)
    if text:
        put_text(img, text)
    return img


class EpisodeVideo:
    """Renders the scene every ``every``-th call from a fixed view of ``lookat`` (``distance`` m away, from above
    the object's far side); ``size`` is the scene's
    (width, height). With ``camera_panel`` (:class:`Intrinsics`), each frame is the scene and the depth camera's
    view side by side (``2 * width`` wide), and the scene is rendered without shadows and anti-aliasing (a
    software GL renders it ~40x faster)."""

    def __init__(
        self,
        path: str | Path,
        model: mujoco.MjModel,
        fps: float,
        every: int = 1,
        size: tuple[int, int] = (640, 480),
        camera_panel: Intrinsics | None = None,
        lookat: tuple[float, float, float] = (0.0, 0.0, 0.09),
        distance: float = 0.55,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.size = (int(size[0]), int(size[1]))
        self.pinhole = camera_panel
        if camera_panel is not None:
            model.vis.quality.offsamples = 0  # MSAA: most of a software render's time, with the shadow map
        self.renderer = mujoco.Renderer(model, self.size[1], self.size[0])
        frame = (self.size[0] * (2 if camera_panel is not None else 1), self.size[1])
        self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, frame)
        if not self.writer.isOpened():
            self.renderer.close()
            raise OSError(f"cannot open video file {self.path} for writing")
        self.every = max(1, every)
        self.calls = 0
        self.frames = 0
        self.cam = mujoco.MjvCamera()
        self.cam.distance, self.cam.azimuth, self.cam.elevation = distance, 125.0, -20.0
        self.lookat = np.asarray(lookat, float)

    def render_scene(self, data: mujoco.MjData) -> np.ndarray:
        """The scene of ``data`` as a (height, width, 3) BGR image."""
        self.cam.lookat[:] = self.lookat
        self.renderer.update_scene(data, self.cam)
        if self.pinhole is not None:
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        return np.ascontiguousarray(self.renderer.render()[:, :, ::-1])

    def add(
        self,
        data: mujoco.MjData,
        text: str = "",
        skeleton: np.ndarray | None = None,
        depth_mm: np.ndarray | None = None,
        truth: np.ndarray | None = None,
        camera_text: str = "",
    ) -> bool:
        """One frame (kept every ``every``-th call; returns whether it was written): the scene of ``data`` with
        ``text``; with a camera panel also ``depth_mm``, the estimated ``skeleton`` and the ground truth
        ``truth`` ((21, 3) m, camera optical frame; ``None``: not drawn) and ``camera_text``."""
        self.calls += 1
        if (self.calls - 1) % self.every:
            return False
        img = self.render_scene(data)
        if text and self.pinhole is None:
            cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        elif text:
            put_text(img, text)
        if self.pinhole is not None:
            side = camera_panel(self.pinhole, self.size, depth_mm, skeleton, truth, camera_text)
            img = np.hstack([img, side])
        self.writer.write(img)
        self.frames += 1
        return True

    def close(self) -> None:
        self.writer.release()
        self.renderer.close()
