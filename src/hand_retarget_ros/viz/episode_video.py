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
PANEL_SIZE = (640, 480)
#: the followed view: the hand's longest extent (its geoms' centres, forearm to fingertips) spans this fraction of
#: the view's height; seen from the view's oblique angle the hand then covers about a third of the frame
HAND_FRACTION = 0.45
#: per frame, how far the followed view moves towards its new target (an exponential smoothing)
FOLLOW_GAIN = 0.15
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
    ``bgr``, with ``joints`` a dot per joint coloured by finger; lines and dots grow with the image (320 px
    wide: 1 px bones)."""
    k = max(1, round(img.shape[1] / 320))
    uv = np.asarray(uv, float).reshape(N_JOINTS, 2)
    ok = np.isfinite(uv).all(axis=1) & (np.abs(uv) < 1e5).all(axis=1)
    pts = np.where(ok[:, None], uv, 0).round().astype(int)
    for j in range(1, N_JOINTS):
        if ok[j] and ok[PARENT[j]]:
            cv2.line(img, tuple(pts[PARENT[j]]), tuple(pts[j]), bgr, k, cv2.LINE_AA)
    if joints:
        for f, chain in enumerate(FINGER_JOINTS):
            for j in chain:
                if ok[j]:
                    cv2.circle(img, tuple(pts[j]), 2 * k, FINGER_BGR[f], -1, cv2.LINE_AA)
        if ok[0]:
            cv2.circle(img, tuple(pts[0]), 3 * k, bgr, -1, cv2.LINE_AA)


def put_text(img: np.ndarray, text: str, row: int = 0, scale: float | None = None) -> None:
    """A line of white text on a dark translucent box at the top left (``row`` 0, 1, ...), in place.

    The box is as large as the text measures, so nothing of an earlier label can show around it; ``scale``
    defaults to the image's height (0.6 at 480 rows)."""
    scale = scale or max(0.4, img.shape[0] / 800.0)
    thick = 1 if scale < 0.55 else 2
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
    pad = max(3, int(6 * scale))
    x0, y0 = pad, pad + row * (h + base + 3 * pad)
    x1, y1 = min(img.shape[1], x0 + w + 2 * pad), min(img.shape[0], y0 + h + base + 2 * pad)
    box = img[y0:y1, x0:x1]
    box[:] = (box.astype(np.uint16) * 2 // 7).astype(np.uint8)  # darkened to 2/7: the text reads on any background
    org = (x0 + pad, y0 + pad + h)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thick, cv2.LINE_AA)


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
    """Renders the scene every ``every``-th call into an mp4; ``size`` is the scene's (width, height).

    The view follows the hand (``follow``, the default): it looks at a point between the hand and the object,
    from above the object's far side, at a distance where the hand spans about :data:`HAND_FRACTION` of the
    view's height and the object stays in view, smoothed from frame to frame (:data:`FOLLOW_GAIN`) so that it
    glides rather than jitters; ``lookat`` and ``distance`` are its start (without ``follow``: the fixed view).
    The area around the scene is a grey gradient instead of black. With ``camera_panel`` (:class:`Intrinsics`),
    each frame is the scene and the depth camera's view side by side (``2 * width`` wide); the scene is then
    rendered lit by the model's lights and the headlight but without shadows and multisampling (a software GL
    renders 640x480 in ~10 ms instead of ~110 ms). Labels go into a box of
    their own on the frame just rendered (:func:`put_text`)."""

    def __init__(
        self,
        path: str | Path,
        model: mujoco.MjModel,
        fps: float,
        every: int = 1,
        size: tuple[int, int] = PANEL_SIZE,
        camera_panel: Intrinsics | None = None,
        lookat: tuple[float, float, float] = (0.0, 0.0, 0.09),
        distance: float = 0.55,
        follow: bool = True,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.size = (int(size[0]), int(size[1]))
        self.pinhole = camera_panel
        if camera_panel is not None:
            model.vis.quality.offsamples = 0  # MSAA: most of a software render's time
        vis = model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, self.size[0]), max(vis.offheight, self.size[1])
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
        self.cam.distance, self.cam.azimuth, self.cam.elevation = distance, 125.0, -28.0
        self.lookat = np.asarray(lookat, float)
        self.distance = float(distance)
        self.follow = follow
        self._view: tuple[np.ndarray, float] | None = None
        self.tan_half_fovy = float(np.tan(np.radians(model.vis.global_.fovy) / 2))
        obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
        self.object_body = obj
        roots = model.body_rootid[model.geom_bodyid]
        obj_root = model.body_rootid[obj] if obj >= 0 else -1
        self.hand_geoms = np.flatnonzero((model.geom_bodyid > 0) & (roots != obj_root))
        h, w = self.size[1], self.size[0]
        ramp = np.linspace(150, 90, h, dtype=np.float32)[:, None, None]  # light at the top, darker below
        self.backdrop = np.broadcast_to(ramp, (h, w, 3)).astype(np.uint8)

    def view_target(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """Where the followed view wants to look now and from how far: the hand's geoms and the object."""
        pts = data.geom_xpos[self.hand_geoms] if len(self.hand_geoms) else np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        hand_c, extent = (lo + hi) / 2, float(np.max(hi - lo)) + 0.03
        if self.object_body < 0:
            return hand_c, 3 * extent / (2 * self.tan_half_fovy)
        obj = data.xpos[self.object_body]
        lookat = 0.65 * hand_c + 0.35 * obj
        sep = float(np.linalg.norm(hand_c - obj))
        span = max(extent / HAND_FRACTION, 2.2 * sep + extent)  # the height the view must show
        return lookat, float(np.clip(span / (2 * self.tan_half_fovy), 0.25, 2.0))

    def render_scene(self, data: mujoco.MjData) -> np.ndarray:
        """The scene of ``data`` as a (height, width, 3) BGR image."""
        if self.follow:
            target, dist = self.view_target(data)
            if self._view is None:
                self._view = (target, dist)
            else:
                (p, d), g = self._view, FOLLOW_GAIN
                self._view = (p + g * (target - p), d + g * (dist - d))
            self.cam.lookat[:], self.cam.distance = self._view[0], self._view[1]
        else:
            self.cam.lookat[:], self.cam.distance = self.lookat, self.distance
        self.renderer.update_scene(data, self.cam)
        if self.pinhole is not None:  # the shadow map is ~90 % of a software render's time
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        rgb = self.renderer.render()
        img = np.ascontiguousarray(rgb[:, :, ::-1])
        empty = ~rgb.any(axis=2)  # nothing drawn there: the backdrop instead of black
        img[empty] = self.backdrop[empty]
        return img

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
        if text:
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
