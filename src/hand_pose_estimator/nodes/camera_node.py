"""camera_node: the depth camera driver of the front end (docs/hpe.md).

Publishes ``sensor_msgs/Image`` (``16UC1``, millimetres, 0 = invalid; REP 118) on
``/camera/depth/image_raw`` and the matching ``sensor_msgs/CameraInfo`` on ``/camera/depth/camera_info``
(sensor-data QoS, frame ``camera_depth_optical_frame``; both with the same stamp), at ``rate_hz``.

``source``:

* ``synthetic``: a synthetic operator (``SyntheticOperator(HandModel(hand_yaml, scene))``, seed ``seed``,
  its random human hand shape and a random skin thickness) rendered by
  :class:`~hand_pose_estimator.depth_render.DepthRenderer` with the
  :class:`~hand_pose_estimator.depth_noise.DepthNoise` sensor model, in real time (the frame shown is the
  one due at the wall-clock time: frames are skipped, not slowed, when rendering lags). The object rests on the
  table until the grasp and then moves with the hand.
  Also publishes the ground truth on ``/hand_pose/skeleton_gt`` (PoseArray, optical frame, the image's
  stamp) and, before each pass, the object's start pose on ``/object/initial_pose`` (transient local; the
  sim resets the scene there). ``loop``: start again, with seed ``seed + pass * loop_seed_step``.
* ``file``: ``input_path`` = a folder of 16-bit PNG depth frames (millimetres, sorted by name) with the
  intrinsics from ``intrinsics_yaml`` (default ``<folder>/intrinsics.yaml`` if present, else
  ``config/camera_intrinsics.yaml``), or a rosbag2 (directory or .mcap/.db3) whose ``bag_topic``
  carries ``16UC1``/``mono16``/``32FC1`` images (intrinsics from ``bag_camera_info_topic`` when the bag has
  it). Played at ``rate_hz``, every frame once per pass.
* ``realsense``: an Intel RealSense (pyrealsense2, optional: ``pip install -r requirements-realsense.txt``;
  it needs Debian's ``libusb-1.0-0``). Defaults as realsense-ros publishes the depth stream: 848x480 z16
  at 30 Hz, frame ``camera_depth_optical_frame``, intrinsics from the device (its depth stream is
  undistorted). realsense-ros' own topic is ``/camera/camera/depth/image_rect_raw``: remap if a graph
  expects that name. No pyrealsense2 or no device: one error line, exit code 2.

Bad frames (unreadable PNG, not 16-bit, wrong size, all zeros, an undecodable bag image) are logged
(rate-limited, with the reason) and skipped; the node keeps running. A source that cannot start exits
with code 2 and a ``cannot start: <reason>`` line, as do bad parameters and config files. Without ``loop``
the node exits 0 at the end of a finite source.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

import hand_retarget_ros  # noqa: F401  (MUJOCO_GL=egl before mujoco)
from hand_pose_estimator.frame_sources import (
    BagCameraSource,
    CameraFrame,
    CameraSource,
    FolderCameraSource,
    RealSenseCameraSource,
    SourceError,
    SyntheticCameraSource,
    check_frame,
)
from hand_pose_estimator.nodes import LATCHED_QOS, SENSOR_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros import topics
from hand_retarget_ros.config import DEFAULT_CAMERA_FRAME, DEFAULT_HAND, DEFAULT_INTRINSICS, DEFAULT_SCENE, find_config
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import make_executor
from hand_retarget_ros.validation import MAX_IMAGE_SIDE, RATE_RANGE_HZ

SOURCES = ("synthetic", "file", "realsense")
REALSENSE_SIZE = (848, 480)


def camera_info_msg(k: Intrinsics, frame_id: str) -> CameraInfo:
    d = k.to_camera_info_dict()
    msg = CameraInfo(height=k.height, width=k.width, distortion_model=d["distortion_model"])
    msg.header.frame_id = frame_id
    msg.d = d["d"]
    msg.k, msg.r, msg.p = d["k"], d["r"], d["p"]
    return msg


class CameraNode(Node):
    """The driver: one source, a publisher pair (image + camera_info), optional ground truth (see the
    module docstring); ``run`` publishes in the calling thread (the GL context of the synthetic source
    lives there) and returns the exit code."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("camera_node", **node_kwargs)
        source = declare(self, "source", "synthetic", "synthetic | file | realsense", True)
        self.rate_hz = declare(
            self,
            "rate_hz",
            30.0,
            "frame rate (wall clock); realsense: the stream's fps",
            True,
            float_range=RATE_RANGE_HZ,
        )
        intr_yaml = declare(
            self,
            "intrinsics_yaml",
            "",
            "intrinsics YAML (ROS camera_calibration layout or flat fx, fy, cx, cy, width, height); "
            "'' = <folder>/intrinsics.yaml for a PNG folder if present, else "
            f"config/{DEFAULT_INTRINSICS} (realsense: the device's)",
            True,
        )
        width = declare(
            self, "width", 0, "image width; 0 = the intrinsics' (realsense: 848)", True, int_range=(0, MAX_IMAGE_SIDE)
        )
        height = declare(
            self, "height", 0, "image height; 0 = the intrinsics' (realsense: 480)", True, int_range=(0, MAX_IMAGE_SIDE)
        )
        self.frame_id = declare(self, "frame_id", DEFAULT_CAMERA_FRAME, "frame of image and camera_info", True)
        self.loop = declare(self, "loop", False, "start again at the end of a finite source instead of exiting", True)
        self.start_delay = declare(
            self,
            "start_delay_s",
            1.0,
            "wait after the initial object pose before the first frame (s)",
            True,
            float_range=(0.0, 3600.0),
        )
        self.min_subscribers = declare(
            self,
            "wait_for_subscribers",
            0,
            "after start_delay_s, also wait until the image topic has this many subscribers",
            True,
            int_range=(0, 100),
        )
        hand_yaml = declare(self, "hand_yaml", DEFAULT_HAND, "synthetic: hand mapping (actions, keypoints)", True)
        scene_yaml = declare(self, "scene_yaml", DEFAULT_SCENE, "synthetic: scene (object, table, camera pose)", True)
        seed = declare(
            self,
            "seed",
            0,
            "synthetic: operator seed (object placement, motion, hand shape)",
            True,
            int_range=(0, 2**31 - 1),
        )
        seed_step = declare(
            self,
            "loop_seed_step",
            1,
            "synthetic: seed increment per loop pass (0 = replay)",
            True,
            int_range=(0, 1000000),
        )
        noise_scale = declare(
            self,
            "noise_scale",
            1.0,
            "synthetic: depth sensor noise strength; 0 = clean",
            True,
            float_range=(0.0, 100.0),
        )
        max_range = declare(
            self, "max_range_m", 1.5, "synthetic: depth beyond this is invalid (m)", True, float_range=(0.01, 100.0)
        )
        self.publish_gt = declare(
            self,
            "publish_ground_truth",
            True,
            "synthetic: publish /hand_pose/skeleton_gt and /object/initial_pose",
            True,
        )
        path = declare(
            self, "input_path", "", "file: folder of 16-bit PNGs, or a rosbag2 directory / .mcap / .db3", True
        )
        bag_topic = declare(self, "bag_topic", topics.bag(topics.DEPTH_IMAGE), "file (bag): image topic", True)
        bag_info = declare(
            self,
            "bag_camera_info_topic",
            topics.bag(topics.DEPTH_INFO),
            "file (bag): CameraInfo topic for the intrinsics ('' = YAML)",
            True,
        )
        serial = declare(self, "serial", "", "realsense: device serial number ('' = the first one)", True)

        if source not in SOURCES:
            raise ConfigError(f"source must be one of {' | '.join(SOURCES)}, got {source!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"rate_hz must be > 0, got {self.rate_hz}")
        if width < 0 or height < 0 or (width == 0) != (height == 0):
            raise ConfigError(f"width and height must both be > 0 (or both 0), got {width}x{height}")
        if not self.start_delay >= 0:
            raise ConfigError(f"start_delay_s must be >= 0, got {self.start_delay}")
        if not noise_scale >= 0:
            raise ConfigError(f"noise_scale must be >= 0, got {noise_scale}")
        if not max_range > 0:
            raise ConfigError(f"max_range_m must be > 0, got {max_range}")
        self.log = LogLimiter(self.get_logger())
        self.source_name = source
        self.source = self._open(
            source,
            intr_yaml,
            width,
            height,
            hand_yaml,
            scene_yaml,
            seed,
            seed_step,
            noise_scale,
            max_range,
            path,
            bag_topic,
            bag_info,
            serial,
        )
        self.intrinsics = self.source.intrinsics
        self.pub_img = self.create_publisher(Image, topics.DEPTH_IMAGE, SENSOR_QOS)
        self.pub_info = self.create_publisher(CameraInfo, topics.DEPTH_INFO, SENSOR_QOS)
        self.info = camera_info_msg(self.intrinsics, self.frame_id)
        synthetic = isinstance(self.source, SyntheticCameraSource)
        self.pub_gt = (
            self.create_publisher(PoseArray, topics.SKELETON_GT, 10) if synthetic and self.publish_gt else None
        )
        self.pub_init = (
            self.create_publisher(PoseStamped, topics.OBJECT_INITIAL_POSE, LATCHED_QOS)
            if synthetic and self.publish_gt
            else None
        )
        k = self.intrinsics
        self.get_logger().info(
            f"{source}: {self.source.describe()}; {k.width}x{k.height} fx {k.fx:g} fy {k.fy:g} "
            f"cx {k.cx:g} cy {k.cy:g}, {self.rate_hz:g} Hz, frame {self.frame_id}"
        )
        self.published = self.skipped = self.late = 0
        self._busy_s: list[float] = []

    def _open(
        self,
        source: str,
        intr_yaml: str,
        width: int,
        height: int,
        hand_yaml: str,
        scene_yaml: str,
        seed: int,
        seed_step: int,
        noise_scale: float,
        max_range: float,
        path: str,
        bag_topic: str,
        bag_info: str,
        serial: str,
    ) -> CameraSource:
        def intrinsics(default: Path | None = None) -> Intrinsics:
            p = Path(intr_yaml) if intr_yaml else default
            p = p if p is not None and p.is_file() else find_config(intr_yaml or DEFAULT_INTRINSICS)
            k = Intrinsics.from_yaml(p)
            return k.scaled(width, height) if width and (width, height) != (k.width, k.height) else k

        if source == "realsense":
            w, h = (width, height) if width else REALSENSE_SIZE
            return RealSenseCameraSource(w, h, int(round(self.rate_hz)), serial)
        if source == "synthetic":
            return SyntheticCameraSource(
                intrinsics(), hand_yaml, scene_yaml, seed, self.rate_hz, noise_scale, seed_step, max_range
            )
        if not path:
            raise ConfigError("source 'file' needs parameter 'input_path' (a PNG folder or a bag)")
        p = Path(path).expanduser()
        if not p.exists():
            raise SourceError(f"{p}: no such file or folder")
        if (
            p.is_dir()
            and not (p / "metadata.yaml").is_file()
            and not any(p.glob("*.mcap"))
            and not any(p.glob("*.db3"))
        ):
            return FolderCameraSource(p, intrinsics(p / "intrinsics.yaml"))
        return BagCameraSource(p, bag_topic, bag_info, intrinsics())

    # --- publishing -------------------------------------------------------------------------------
    def _publish(self, fr: CameraFrame) -> bool:
        k = self.intrinsics
        err = fr.error or check_frame(fr.depth_mm, k.width, k.height)
        if err is not None:
            self.skipped += 1
            self.log(err, f"skipping bad frame {fr.name}: {err}", "warning")
            return False
        stamp = self.get_clock().now().nanoseconds
        self.info.header.stamp = rc.ns_to_stamp(stamp)
        self.pub_info.publish(self.info)  # first: a subscriber then has the intrinsics of the first image
        self.pub_img.publish(rc.image(fr.depth_mm, "16UC1", stamp, self.frame_id))
        if self.pub_gt is not None and fr.joints_cam is not None:
            self.pub_gt.publish(rc.points_to_pose_array(fr.joints_cam, stamp, self.frame_id))
        self.published += 1
        return True

    def _begin_pass(self, n: int) -> None:
        pose = self.source.begin_pass(n)
        if n:
            self.get_logger().info(f"pass {n + 1}: {self.source.describe()}")
        if pose is not None and self.pub_init is not None:
            self.pub_init.publish(rc.pose_stamped(pose[0], pose[1], self.get_clock().now().nanoseconds, "world"))

    def run(self) -> int:
        """Publish until the source ends (or forever with ``loop`` / a live device); exit code."""
        ex = make_executor(self.context)
        ex.add_node(self)
        period = 1.0 / self.rate_hz

        # paced on the wall clock also on use_sim_time: the camera (a device, or its stand-in) is the real-time
        # source; its stamps come from get_clock(), so they are simulated time there
        def wait_until(t: float) -> None:
            while (rem := t - time.monotonic()) > 0:
                ex.spin_once(timeout_sec=rem)

        try:
            n = 0
            self._begin_pass(0)
            wait_until(time.monotonic() + self.start_delay)
            t_wait = time.monotonic()
            while self.pub_img.get_subscription_count() < self.min_subscribers:
                if time.monotonic() - t_wait > 5.0:
                    self.get_logger().info(
                        f"waiting for {self.min_subscribers} subscribers of the depth image "
                        f"({self.pub_img.get_subscription_count()} now)"
                    )
                    t_wait = time.monotonic()
                ex.spin_once(timeout_sec=0.02)
            while self.context.ok():
                self._play_pass(n, period, wait_until, ex)
                length = self.source.length
                late = f", {self.late} skipped to keep real time" if self.late else ""
                self.get_logger().info(
                    f"pass {n + 1}: published {self.published} frames, skipped "
                    f"{self.skipped} bad ones" + (f" of {length}" if length else "") + late
                )
                if length is None or not self.loop:
                    break
                n += 1
                self.published = self.skipped = self.late = 0
                self._begin_pass(n)
            wait_until(time.monotonic() + 0.2)
        finally:
            ex.remove_node(self)
        return 0

    def _play_pass(self, n: int, period: float, wait_until: Callable[[float], None], ex: Any) -> None:
        src = self.source
        t0 = time.monotonic()
        k = -1
        t_report = t0
        while True:
            if src.length is None:  # live: poll at twice the frame rate
                ex.spin_once(timeout_sec=period / 2)
                fr = src.frame(0)
                if fr is not None:
                    self._publish(fr)
                continue
            if src.realtime:
                due = max(k + 1, int((time.monotonic() - t0) / period))
                self.late += due - k - 1
                k = due
            else:
                k += 1
            if k >= src.length:
                return
            wait_until(t0 + k * period)
            t = time.monotonic()
            try:
                fr = src.frame(k)
            except Exception as e:  # noqa: BLE001 - a frame the source fails on is skipped, the node runs on
                fr = CameraFrame(None, f"source error {type(e).__name__}: {e}", name=f"frame {k}")
            if not self.context.ok():  # shut down (Ctrl-C) while this frame was rendered: nothing to publish to
                return
            self._publish(fr)
            self._busy_s.append(time.monotonic() - t)
            if t - t_report > 5.0 and self._busy_s:
                ms = 1e3 * float(np.mean(self._busy_s))
                behind = "" if ms < 1e3 * period else f" (slower than {self.rate_hz:g} Hz: frames are skipped)"
                self.get_logger().info(f"{self.published} frames, {ms:.1f} ms per frame{behind}")
                self._busy_s.clear()
                t_report = t

    def destroy_node(self) -> None:
        if getattr(self, "source", None) is not None:
            self.source.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(CameraNode, "camera_node", args, spin=lambda node: node.run(), fatal={SourceError: 2})


if __name__ == "__main__":
    sys.exit(main())
