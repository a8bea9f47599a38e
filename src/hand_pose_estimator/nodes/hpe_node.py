"""hpe_node: depth image + camera_info -> 21-joint hand skeleton (docs/hpe.md).

Subscribes ``/camera/depth/image_raw`` (``16UC1``/``mono16`` millimetres or ``32FC1`` metres, 0 or NaN =
invalid) and ``/camera/depth/camera_info`` (sensor-data QoS; the image subscription keeps only the
newest frame, so a slow estimate drops frames instead of queueing them). For each frame it runs
:class:`~hand_pose_estimator.estimator.HandPoseEstimator` and publishes, with the image's stamp and frame id:

* ``/hand_pose/skeleton`` (geometry_msgs/PoseArray): 21 joints, MANO order, metres, camera optical
  frame, identity orientations; an *empty* array when no hand is in view;
* ``/hand_pose/markers`` (visualization_msgs/MarkerArray): the joints as a sphere list and the bones
  as a line list (DELETEALL when no hand), for RViz / Foxglove.

``/diagnostics`` (``hpe_node``) reports per-frame times (``total_ms``, ``preprocess_ms``, ``network_ms``:
mean over the last period, and ``last_total_ms``), ``frame_rate_hz``, ``hand_rate`` (fraction of frames with a
hand), ``skipped_frames``, the checkpoint. Bad frames — an unsupported encoding, a size that disagrees with
camera_info, data longer or shorter than ``step x height``, all zeros, or no camera_info yet — are logged
(rate-limited, with the reason) and skipped: nothing is published for them; so is a CameraInfo whose
intrinsics are non-finite or implausible for its image size (``hand_retarget_ros.validation``).
``/diagnostics`` counts them (``skipped_frames``, ``rejected_camera_info``) and names the ``last_error``.
``marker_radius``, ``publish_markers`` and ``diagnostics_rate_hz`` apply when changed; the others are read-only.
A missing or broken checkpoint stops the node at start (``cannot start: ...``, exit code 2).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import numpy as np
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from hand_pose_estimator.estimator import DEFAULT_CHECKPOINT, HandPoseEstimator
from hand_pose_estimator.nodes import SENSOR_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros import topics
from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.skeleton import BONE_CHILD, PARENT
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.validation import RATE_RANGE_HZ, intrinsics_error, reason_key

#: sensor-data QoS (best effort, volatile) keeping only the newest depth frame
NEWEST_SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def depth_from_image(msg: Image, info: Intrinsics | None) -> tuple[np.ndarray | None, str | None]:
    """(float32 millimetres (H, W), None) or (None, why the frame is unusable); decoded by
    :func:`hand_retarget_ros.bags.depth_image.depth_image_to_mm` (whole millimetres, 0 = invalid)."""
    if info is None:
        return None, "no camera_info received yet"
    if (msg.width, msg.height) != (info.width, info.height):
        return None, (f"image is {msg.width}x{msg.height} but camera_info says {info.width}x{info.height}")
    try:
        d = depth_image_to_mm(msg).astype(np.float32)
    except ValueError as e:
        return None, str(e)
    if not d.any():
        return None, "all pixels are 0 (no depth)"
    return d, None


def intrinsics_from_camera_info(msg: CameraInfo) -> tuple[Intrinsics | None, str | None]:
    """(intrinsics, None) or (None, why the CameraInfo is unusable): non-finite, non-positive or implausible
    fx, fy, cx, cy for its image size (:func:`hand_retarget_ros.validation.intrinsics_error`), or distortion."""
    k = np.asarray(msg.k, float).reshape(-1)
    if k.size != 9:
        return None, f"unusable camera_info: K has {k.size} values, expected 9"
    err = intrinsics_error(int(msg.width), int(msg.height), k[0], k[4], k[2], k[5])
    if err is not None:
        return None, f"unusable camera_info: {err}"
    try:
        k = Intrinsics.from_k(msg.width, msg.height, msg.k)
    except (ValueError, TypeError) as e:
        return None, f"unusable camera_info: {e}"
    if any(abs(v) > 1e-9 for v in msg.d):
        return None, "camera_info has lens distortion: the HPE needs a rectified depth image (D = 0)"
    return k, None


class HPENode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("hpe_node", **node_kwargs)
        ck = declare(
            self,
            "checkpoint",
            "",
            f"HandPoseNet checkpoint (train-hpe); '' = the shipped {DEFAULT_CHECKPOINT.name}",
            True,
        )
        device = declare(self, "device", "cpu", "torch device: cpu | cuda", True)
        refine = declare(
            self,
            "refine",
            True,
            "second pass around the first estimate (DeepPrior++-style "
            "centre refinement: -0.4 mm error for +2.6 ms; bench_hpe)",
            True,
        )
        threads = declare(
            self,
            "threads",
            1,
            "torch intra-op threads (1: ~the 10 ms/frame budget on one core)",
            True,
            int_range=(1, 256),
        )
        rate = declare(self, "diagnostics_rate_hz", 1.0, "/diagnostics rate (applied live)", float_range=RATE_RANGE_HZ)
        self.marker_radius = declare(
            self,
            "marker_radius",
            0.007,
            "radius of the joint spheres in /hand_pose/markers (m; applied live)",
            float_range=(1e-4, 0.1),
        )
        self.publish_markers = declare(self, "publish_markers", True, "publish /hand_pose/markers (applied live)")
        if device not in ("cpu", "cuda"):
            raise ConfigError(f"device must be cpu or cuda, got {device!r}")
        if threads < 1:
            raise ConfigError(f"threads must be >= 1, got {threads}")
        if not (np.isfinite(rate) and rate > 0):
            raise ConfigError(f"diagnostics_rate_hz must be > 0, got {rate}")
        if not (np.isfinite(self.marker_radius) and self.marker_radius > 0):
            raise ConfigError(f"marker_radius must be > 0, got {self.marker_radius}")
        if device == "cuda":
            if not torch.cuda.is_available():
                raise ConfigError("device cuda: no CUDA device (or torch is a CPU build)")
        self.est = HandPoseEstimator(ck or None, device=device, threads=threads, refine=refine)
        self.est.warmup()
        self.errors = LogLimiter(self.get_logger())
        self.info: Intrinsics | None = None
        self.frames: deque[tuple[float, float, float, float, bool]] = deque()  # (t, total, pre, net, hand)
        self.last_total_ms = float("nan")
        self.skipped = 0
        self.rejected_info = 0
        self.last_error = ""
        self.last_hand = False
        self.pub_skel = self.create_publisher(PoseArray, topics.SKELETON, 10)
        self.pub_markers = self.create_publisher(MarkerArray, topics.SKELETON_MARKERS, 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(CameraInfo, topics.DEPTH_INFO, self._on_info, SENSOR_QOS)
        self.create_subscription(Image, topics.DEPTH_IMAGE, self._on_image, NEWEST_SENSOR_QOS)
        self.diag_timer = self.create_timer(1.0 / rate, self._publish_diagnostics)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.get_logger().info(
            f"HandPoseNet {self.est.path.name} ({self.est.size} px crops, cube "
            f"{self.est.cube_mm:g} mm, refine {self.est.refine}) on {device} x{threads}; "
            f"waiting for /camera/depth/image_raw"
        )

    def _post_set_parameters(self, params: list) -> None:
        """Apply a change at once (the descriptors' ranges have checked the values)."""
        for p in params:
            if p.name == "marker_radius":
                self.marker_radius = float(p.value)
            elif p.name == "publish_markers":
                self.publish_markers = bool(p.value)
            elif p.name == "diagnostics_rate_hz":
                self.destroy_timer(self.diag_timer)
                self.diag_timer = self.create_timer(1.0 / float(p.value), self._publish_diagnostics)
        self.get_logger().info("parameters changed: " + ", ".join(f"{p.name}={p.value}" for p in params))

    def _on_info(self, msg: CameraInfo) -> None:
        k, err = intrinsics_from_camera_info(msg)
        if err is not None:
            self.rejected_info += 1
            self.last_error = f"camera_info: {err}"
            self.errors(reason_key(err), f"ignoring /camera/depth/camera_info: {err}")
            return
        self.info = k

    def _on_image(self, msg: Image) -> None:
        t0 = time.perf_counter()
        stamp = rc.stamp_to_ns(msg.header.stamp)
        depth, err = depth_from_image(msg, self.info)
        if err is not None:
            self.skipped += 1
            self.last_error = f"image: {err}"
            # one severity for everything: rclpy refuses a second severity at LogLimiter's one call site
            self.errors(reason_key(err), f"skipping depth frame (stamp {stamp}): {err}")
            return
        try:
            p = self.est.predict_full(depth, self.info)
        except ValueError as e:  # a degenerate frame the checks let through: skip it, keep running
            self.skipped += 1
            self.last_error = f"estimator: {e}"
            self.errors(f"estimator {e}", f"skipping depth frame (stamp {stamp}): {e}")
            return
        frame = msg.header.frame_id
        pts = np.empty((0, 3)) if p is None else p.joints
        self.pub_skel.publish(rc.points_to_pose_array(pts, stamp, frame))
        if self.publish_markers:
            self.pub_markers.publish(self._markers(pts, msg.header))
        total = (time.perf_counter() - t0) * 1e3
        self.last_total_ms = total
        self.last_hand = p is not None
        self.frames.append(
            (
                time.monotonic(),
                total,
                p.preprocess_ms if p else float("nan"),
                p.network_ms if p else float("nan"),
                p is not None,
            )
        )

    def _markers(self, pts: np.ndarray, header) -> MarkerArray:
        arr = MarkerArray()
        if len(pts) == 0:
            arr.markers = [Marker(header=header, action=Marker.DELETEALL)]
            return arr
        life = rc.ns_to_stamp(500_000_000)
        joints = Marker(header=header, ns="hpe_joints", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        joints.pose.orientation.w = 1.0
        joints.scale.x = joints.scale.y = joints.scale.z = 2 * self.marker_radius
        joints.color = ColorRGBA(r=1.0, g=0.3, b=0.2, a=1.0)
        joints.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in pts]
        joints.lifetime.sec, joints.lifetime.nanosec = life.sec, life.nanosec
        bones = Marker(header=header, ns="hpe_bones", id=1, type=Marker.LINE_LIST, action=Marker.ADD)
        bones.pose.orientation.w = 1.0
        bones.scale.x = self.marker_radius * 0.6
        bones.color = ColorRGBA(r=0.2, g=0.8, b=1.0, a=1.0)
        bones.points = [joints.points[j] for c in BONE_CHILD for j in (PARENT[c], c)]
        bones.lifetime = joints.lifetime
        arr.markers = [joints, bones]
        return arr

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        period = 1.0
        while self.frames and now - self.frames[0][0] > period:
            self.frames.popleft()
        f = np.array([x[1:] for x in self.frames], float).reshape(-1, 4)

        def mean(c: int) -> float:
            ok = f[:, c][np.isfinite(f[:, c])]
            return float(ok.mean()) if ok.size else float("nan")

        if self.info is None:
            state, level = "waiting for camera_info", DiagnosticStatus.WARN
        elif not len(f):
            state, level = "no depth frames", DiagnosticStatus.WARN
        elif self.last_hand:
            state, level = "tracking", DiagnosticStatus.OK
        else:
            state, level = "no hand", DiagnosticStatus.OK
        st = DiagnosticStatus(name="hpe_node", hardware_id=self.est.path.name, level=level, message=state)
        st.values = [
            KeyValue(key=k, value=v)
            for k, v in (
                ("frame_rate_hz", f"{len(f) / period:.1f}"),
                ("total_ms", f"{mean(0):.3f}"),
                ("preprocess_ms", f"{mean(1):.3f}"),
                ("network_ms", f"{mean(2):.3f}"),
                ("last_total_ms", f"{self.last_total_ms:.3f}"),
                ("hand_rate", f"{float(f[:, 3].mean()) if len(f) else float('nan'):.3f}"),
                ("skipped_frames", str(self.skipped)),
                ("rejected_camera_info", str(self.rejected_info)),
                ("last_error", self.last_error),
                ("checkpoint", str(self.est.path)),
            )
        ]
        arr = DiagnosticArray(header=rc.header(self.get_clock().now().nanoseconds))
        arr.status = [st]
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(HPENode, "hpe_node", args)


if __name__ == "__main__":
    sys.exit(main())
