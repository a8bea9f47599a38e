"""Depth frame sources of the camera node (docs/hpe.md), without rclpy: a synthetic operator, a folder of
PNG frames, a rosbag2 image topic, an Intel RealSense.

Each source yields :class:`CameraFrame` (``uint16`` millimetres, 0 = invalid, REP 118) or the reason a
frame is unusable; :func:`check_frame` says whether a frame can be published at the expected size. The
node (``nodes/camera_node.py``) picks one from its parameters and publishes what it delivers.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

import hand_retarget_ros  # noqa: F401  (MUJOCO_GL=egl before mujoco)
from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.operator.operator_camera import OperatorCamera
from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.bags.read import read_topic_arrays
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.config import load_scene
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.intrinsics import Intrinsics

__all__ = [
    "BagCameraSource",
    "CameraFrame",
    "CameraSource",
    "FolderCameraSource",
    "RealSenseCameraSource",
    "SourceError",
    "SyntheticCameraSource",
    "check_frame",
]


class SourceError(Exception):
    """The source cannot deliver frames (no device, no driver, nothing to play): exit code 2."""


@dataclass
class CameraFrame:
    """One frame from a source: a depth image (uint16 mm), or the reason it is unusable."""

    depth_mm: np.ndarray | None
    error: str | None = None  # why the frame is unusable (the log key: one line per distinct reason)
    joints_cam: np.ndarray | None = None  # ground truth (synthetic)
    name: str = ""


def check_frame(depth: np.ndarray | None, width: int, height: int) -> str | None:
    """Why a depth frame can't be published (None when it can)."""
    if depth is None:
        return "no image"
    if depth.dtype != np.uint16:
        return f"not a 16-bit depth image (dtype {depth.dtype})"
    if depth.ndim != 2:
        return f"not a single-channel image (shape {depth.shape})"
    if depth.shape != (height, width):
        return f"wrong size {depth.shape[1]}x{depth.shape[0]} (expected {width}x{height})"
    if not depth.any():
        return "all pixels invalid (0)"
    return None


class CameraSource:
    """A frame source. ``length`` is None for a live device; ``realtime`` sources are indexed by the wall
    clock (frames due while the node was busy are skipped)."""

    intrinsics: Intrinsics
    length: int | None = None
    realtime: bool = False

    def begin_pass(self, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Called before pass ``n`` (0, 1, ...); may return the object's start pose (pos, quat wxyz)."""
        return None

    def frame(self, k: int) -> CameraFrame | None:
        """Frame ``k`` of the pass (a live source ignores ``k``; None = no new frame yet)."""
        raise NotImplementedError

    def describe(self) -> str:
        return type(self).__name__

    def close(self) -> None:
        pass


class SyntheticCameraSource(CameraSource):
    """The synthetic operator's demonstration rendered with sensor noise (see the camera_node docstring)."""

    realtime = True

    def __init__(
        self,
        intrinsics: Intrinsics,
        hand_yaml: str,
        scene_yaml: str,
        seed: int,
        rate_hz: float,
        noise_scale: float,
        seed_step: int,
        max_range_m: float,
    ):
        self.intrinsics = intrinsics
        setup = load_scene(scene_yaml)
        self.scene, self.camera = setup.scene, setup.camera
        noise = DepthNoise().scaled(noise_scale) if noise_scale > 0 else None
        self.seed, self.seed_step = int(seed), int(seed_step)
        self.cam = OperatorCamera(
            HandModel(hand_yaml, self.scene),
            intrinsics,
            self.camera,
            self.scene,
            noise,
            rate_hz,
            hand_yaml=hand_yaml,
            max_range_m=max_range_m,
        )
        try:
            self.cam.load(self.seed)
        except (ValueError, FileNotFoundError):
            raise
        except Exception as e:  # noqa: BLE001 - no usable GL (EGL missing, bad MUJOCO_GL): exit 2, no traceback
            raise SourceError(
                f"offscreen depth rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): "
                f"{type(e).__name__}: {e}"
            ) from None
        self.length = len(self.cam)

    def begin_pass(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        seed = self.seed + n * self.seed_step
        if seed != self.cam.seed:
            self.cam.load(seed)
            self.length = len(self.cam)
        return self.cam.demo.object_pos, self.cam.demo.object_quat

    def frame(self, k: int) -> CameraFrame:
        depth, joints = self.cam.frame(k)
        return CameraFrame(depth, None, joints, f"seed {self.cam.seed} frame {k}")

    def describe(self) -> str:
        c = self.cam
        return (
            f"synthetic operator seed {c.seed}: {self.length} frames ({self.length / c.rate_hz:.1f} s), "
            f"hand scale {c.demo.shape.scale:.3f}, thickness {c.thickness:.2f}, object {self.scene.object.shape}, "
            f"noise {'on' if c.noise is not None else 'off'}"
        )

    def close(self) -> None:
        self.cam.close()


class FolderCameraSource(CameraSource):
    """16-bit PNG depth frames (mm) of a folder, sorted by file name, read as they are published."""

    def __init__(self, folder: Path, intrinsics: Intrinsics):
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png" and p.is_file())
        if not self.files:
            raise SourceError(f"{folder}: no .png depth frames")
        self.folder, self.intrinsics, self.length = folder, intrinsics, len(self.files)

    def frame(self, k: int) -> CameraFrame:
        p = self.files[k]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            return CameraFrame(None, "unreadable PNG", name=p.name)
        return CameraFrame(img, None, name=p.name)

    def describe(self) -> str:
        return f"{self.folder}: {self.length} PNG frames"


class BagCameraSource(CameraSource):
    """Depth images of a rosbag2 topic (all read at start)."""

    def __init__(self, path: Path, topic: str, info_topic: str, intrinsics: Intrinsics):
        try:
            self.msgs = read_topic_arrays(path, topic)
        except BagError as e:
            raise SourceError(str(e)) from None
        if not self.msgs:
            raise SourceError(f"{path}: topic {topic} has no messages")
        self.intrinsics = intrinsics
        self.from_bag_info = False
        if info_topic:
            try:
                infos = read_topic_arrays(path, info_topic)
            except BagError:
                infos = []
            if infos:
                ci = infos[0][1]
                self.intrinsics = Intrinsics.from_k(ci.width, ci.height, ci.k)
                self.from_bag_info = True
        self.path, self.topic, self.length = path, topic, len(self.msgs)

    def frame(self, k: int) -> CameraFrame:
        stamp, msg = self.msgs[k]
        name = f"message {k} (t={stamp})"
        try:
            return CameraFrame(depth_image_to_mm(msg), None, name=name)
        except ValueError as e:
            return CameraFrame(None, str(e), name=name)

    def describe(self) -> str:
        return (
            f"{self.path} {self.topic}: {self.length} images, intrinsics from "
            f"{'the bag' if self.from_bag_info else 'YAML'}"
        )


class RealSenseCameraSource(CameraSource):
    """An Intel RealSense depth stream via pyrealsense2 (imported here: an optional dependency)."""

    def __init__(self, width: int, height: int, fps: int, serial: str):
        try:
            import pyrealsense2 as rs  # heavy optional: pyrealsense2 (requirements-realsense.txt)
        except ImportError as e:
            raise SourceError(
                f"pyrealsense2 is not installed ({e}); install the optional extra with "
                "`pip install -r requirements-realsense.txt` (needs Debian's libusb-1.0-0)"
            ) from None
        try:
            ctx = rs.context()
            devices = list(ctx.query_devices())
        except Exception as e:  # noqa: BLE001 - librealsense raises RuntimeError subclasses of its own
            raise SourceError(f"RealSense: cannot enumerate devices: {e}") from None
        if not devices:
            raise SourceError("no RealSense device found (is it plugged in, over USB 3, with udev rules?)")
        self.rs = rs
        try:
            self.pipe = rs.pipeline(ctx)
            cfg = rs.config()
            if serial:
                cfg.enable_device(serial)
            cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
            profile = self.pipe.start(cfg)
            self.scale_mm = profile.get_device().first_depth_sensor().get_depth_scale() * 1000.0
            i = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        except Exception as e:  # noqa: BLE001
            raise SourceError(
                f"RealSense: cannot start a {width}x{height} z16 depth stream at {fps} Hz"
                f"{' on ' + serial if serial else ''}: {e}"
            ) from None
        self.intrinsics = Intrinsics(i.width, i.height, i.fx, i.fy, i.ppx, i.ppy)
        self.name = devices[0].get_info(rs.camera_info.name) if hasattr(devices[0], "get_info") else "RealSense"

    def frame(self, k: int) -> CameraFrame | None:
        frames = self.pipe.poll_for_frames()
        if not frames:
            return None
        depth = frames.get_depth_frame()
        if not depth:
            return None
        a = np.asanyarray(depth.get_data())
        if abs(self.scale_mm - 1.0) > 1e-6:
            a = np.clip(np.rint(a * self.scale_mm), 0, 65535).astype(np.uint16)
        return CameraFrame(np.ascontiguousarray(a, np.uint16), None, name=f"frame {depth.get_frame_number()}")

    def describe(self) -> str:
        k = self.intrinsics
        return f"{self.name}: {k.width}x{k.height} depth, {self.scale_mm:g} mm per unit"

    def close(self) -> None:
        try:
            self.pipe.stop()
        except Exception:  # noqa: BLE001
            pass
