"""foxglove_node: the live graph in the Foxglove app, over the Foxglove WebSocket protocol (foxglove-sdk).

A thin shell: it subscribes to the graph's display topics and serves them, converted by
:mod:`hand_retarget_ros.viz.foxglove_scene`, on a WebSocket server at ``address`` (``HOST:PORT``; docs/usage.md
"Watching it live"). Open ``https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://HOST:PORT`` (the node logs
it) and load ``config/foxglove_layout.json``. What it serves (the Foxglove topic <- the graph's):

* ``/scene/sim`` (SceneUpdate) <- ``sim/markers``: the hand's and the object's collision geoms and the table, in
  ``world``;
* ``/scene/hand_pose`` <- ``hand_pose/markers`` (the HPE skeleton, in the camera frame), ``/scene/target`` <-
  ``retarget/target_markers`` (the retarget target, in ``world``);
* ``/tf`` (FrameTransforms) <- ``sim/transforms`` with ``sim/transforms_static`` (every message also carries the
  static camera frame, so that a client that connects later has it);
* ``/camera/depth/skeleton`` (CompressedImage, JPEG) <- ``camera/depth/image_raw`` + ``camera_info`` with
  ``hand_pose/skeleton`` drawn on it, at most ``image_rate_hz``;
* ``/object/height`` (JSON: ``z_m``, ``lift_cm`` above ``object/initial_pose`` or the first pose) <- ``object/pose``;
* ``/rates`` (JSON, every ``rates_period_s``): the arrival rates in Hz of ``camera`` (depth images), ``skeleton``,
  ``actions``, ``sim`` (joint states), ``markers`` and ``transforms``, over the last ``rate_window_s``, with the
  newest ``retarget_loop_hz``, ``hpe_ms`` and ``sim_rtf`` of ``/diagnostics``.

A malformed message is logged (rate-limited) and skipped; the node keeps serving.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

import foxglove
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.channels import CompressedImageChannel, FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import CompressedImage
from geometry_msgs.msg import PoseArray, PoseStamped, TransformStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from visualization_msgs.msg import MarkerArray

from hand_retarget_ros import topics
from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros.ros.nodes.sim_scene import STATIC_TRANSFORMS_QOS
from hand_retarget_ros.viz.foxglove_scene import (
    DIAGNOSTIC_FIELDS,
    RateMeter,
    SceneConverter,
    app_url,
    depth_view_jpeg,
    diagnostic_values,
    frame_transforms,
    parse_address,
    timestamp,
)
from hand_retarget_ros.viz.frames import WORLD_FRAME, FrameTransform

NODE = "foxglove_node"
#: Foxglove topic -> the graph topic it shows (docs/live_graph.md)
SCENES = {
    "/scene/sim": topics.SIM_MARKERS,
    "/scene/hand_pose": topics.SKELETON_MARKERS,
    "/scene/target": topics.TARGET_MARKERS,
}
TF_TOPIC = "/tf"
IMAGE_TOPIC = "/camera/depth/skeleton"
HEIGHT_TOPIC = "/object/height"
RATES_TOPIC = "/rates"
RATE_NAMES = ("camera", "skeleton", "actions", "sim", "markers", "transforms")
HEIGHT_SCHEMA = {
    "title": "hand_retarget_ros.ObjectHeight",
    "type": "object",
    "properties": {"z_m": {"type": "number"}, "lift_cm": {"type": "number"}},
}
RATE_FIELDS = (*(f"{n}_hz" for n in RATE_NAMES), *DIAGNOSTIC_FIELDS.values())
RATES_SCHEMA = {
    "title": "hand_retarget_ros.Rates",
    "type": "object",
    "properties": {f: {"type": "number"} for f in RATE_FIELDS},
}


class FoxgloveNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__(NODE, **node_kwargs)
        address = declare(
            self,
            "address",
            "127.0.0.1:8765",
            "[HOST:]PORT of the WebSocket server (HOST 0.0.0.0: every interface; PORT 0: any free port)",
            True,
        )
        self.image_hz = declare(
            self,
            "image_rate_hz",
            10.0,
            "most depth + skeleton images a second on /camera/depth/skeleton (0: none, no depth subscription)",
            True,
            float_range=(0.0, 120.0),
        )
        self.jpeg_quality = declare(self, "jpeg_quality", 80, "JPEG quality of the image", True, int_range=(10, 100))
        rates_period = declare(
            self, "rates_period_s", 1.0, "period of /rates and of the status log", True, float_range=(0.1, 60.0)
        )
        window = declare(self, "rate_window_s", 2.0, "window of the rates on /rates", True, float_range=(0.2, 60.0))
        try:
            host, port = parse_address(address)
        except ValueError as e:
            raise ConfigError(f"address: {e}") from None
        self.limit = LogLimiter(self.get_logger())
        self.server = foxglove.start_server(name="hand_retarget_ros", host=host, port=port)
        self.url = app_url(host, self.server.port)
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.server.port}; open {self.url}")
        self.rates = RateMeter(window)
        self.scene_channels = {name: SceneUpdateChannel(name) for name in SCENES}
        self.tf_channel = FrameTransformsChannel(TF_TOPIC)
        self.height_channel = foxglove.Channel(HEIGHT_TOPIC, schema=HEIGHT_SCHEMA)
        self.rates_channel = foxglove.Channel(RATES_TOPIC, schema=RATES_SCHEMA)
        self.static: dict[str, Any] = {}  # child frame -> its static FrameTransform
        self.rest_z: float | None = None
        self.sent: dict[str, int] = {}

        for name, topic in SCENES.items():
            conv = SceneConverter(name.rsplit("/", 1)[-1])
            self.create_subscription(MarkerArray, topic, lambda m, n=name, c=conv: self._on_markers(n, c, m), 10)
        self.create_subscription(TransformStamped, topics.SIM_TRANSFORMS, self._on_transform, 20)
        self.create_subscription(
            TransformStamped, topics.SIM_TRANSFORMS_STATIC, self._on_static_transform, STATIC_TRANSFORMS_QOS
        )
        self.create_subscription(PoseStamped, topics.OBJECT_POSE, self._on_object, 10)
        self.create_subscription(PoseStamped, topics.OBJECT_INITIAL_POSE, self._on_initial_pose, LATCHED_QOS)
        self.create_subscription(PoseArray, topics.SKELETON, self._on_skeleton, 10)
        self.create_subscription(JointState, topics.ACTIONS, lambda _m: self.rates.tick("actions"), 10)
        self.create_subscription(JointState, topics.JOINT_STATES, lambda _m: self.rates.tick("sim"), 10)
        self.diag: dict[str, float] = {}
        self.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, lambda m: self.diag.update(diagnostic_values(m)), 20
        )
        self.depth: Image | None = None
        self.pinhole: Intrinsics | None = None
        self.skeleton: np.ndarray | None = None
        self.skeleton_frame = ""
        self.image_fresh = False
        if self.image_hz > 0:
            self.image_channel = CompressedImageChannel(IMAGE_TOPIC)
            self.create_subscription(Image, topics.DEPTH_IMAGE, self._on_depth, qos_profile_sensor_data)
            self.create_subscription(CameraInfo, topics.DEPTH_INFO, self._on_info, qos_profile_sensor_data)
            self.create_timer(1.0 / self.image_hz, self._publish_image)
        self.create_timer(rates_period, self._publish_rates)

    # -- scene and frames ---------------------------------------------------------------------------
    def _log(self, channel: str, send: Any) -> None:
        send()
        self.sent[channel] = self.sent.get(channel, 0) + 1

    def _on_markers(self, name: str, conv: SceneConverter, msg: MarkerArray) -> None:
        if name == "/scene/sim":
            self.rates.tick("markers")
        try:
            update = conv.update(msg)
        except (AttributeError, TypeError, ValueError) as e:
            self.limit(name, f"{SCENES[name]}: marker array skipped: {e}", "warning")
            return
        self._log(name, lambda: self.scene_channels[name].log(update))

    def _on_static_transform(self, msg: TransformStamped) -> None:
        self.static[msg.child_frame_id] = msg
        self._log(TF_TOPIC, lambda: self.tf_channel.log(self._frames([])))

    def _on_transform(self, msg: TransformStamped) -> None:
        self.rates.tick("transforms")
        self._log(TF_TOPIC, lambda: self.tf_channel.log(self._frames([msg])))

    def _frames(self, msgs: list[TransformStamped]) -> Any:
        return frame_transforms([*self.static.values(), *msgs])

    # -- object height ------------------------------------------------------------------------------
    def _on_initial_pose(self, msg: PoseStamped) -> None:
        self.rest_z = float(msg.pose.position.z)

    def _on_object(self, msg: PoseStamped) -> None:
        z = float(msg.pose.position.z)
        if not np.isfinite(z):
            self.limit("object", f"{topics.OBJECT_POSE}: non-finite height skipped", "warning")
            return
        if self.rest_z is None:
            self.rest_z = z
        sample = {"z_m": z, "lift_cm": 100.0 * (z - self.rest_z)}
        self._log(HEIGHT_TOPIC, lambda: self.height_channel.log(sample, log_time=time.time_ns()))

    # -- depth + skeleton image ---------------------------------------------------------------------
    def _on_depth(self, msg: Image) -> None:
        self.rates.tick("camera")
        self.depth, self.image_fresh = msg, True

    def _on_info(self, msg: CameraInfo) -> None:
        if self.pinhole is None or (self.pinhole.width, self.pinhole.height) != (msg.width, msg.height):
            try:
                self.pinhole = Intrinsics.from_k(msg.width, msg.height, msg.k)
            except (ValueError, TypeError) as e:
                self.limit("info", f"{topics.DEPTH_INFO}: skipped: {e}", "warning")

    def _on_skeleton(self, msg: PoseArray) -> None:
        self.rates.tick("skeleton")
        pts = rc.pose_array_to_points(msg)
        self.skeleton = pts if len(pts) and np.isfinite(pts).all() else None
        self.skeleton_frame = msg.header.frame_id

    def _skeleton_in_camera(self, camera_frame: str) -> np.ndarray | None:
        x = self.skeleton
        if x is None or self.skeleton_frame == camera_frame:
            return x
        cam = self.static.get(camera_frame)
        if self.skeleton_frame != WORLD_FRAME or cam is None or cam.header.frame_id != WORLD_FRAME:
            return None  # a frame this node cannot place
        t, r = cam.transform.translation, cam.transform.rotation
        pose = FrameTransform(WORLD_FRAME, camera_frame, [t.x, t.y, t.z], [r.w, r.x, r.y, r.z])
        return (x - pose.translation) @ pose.rotation  # p_cam = R^T (p_world - t)

    def _publish_image(self) -> None:
        if not self.image_fresh or self.depth is None or self.pinhole is None:
            return
        self.image_fresh = False
        msg = self.depth
        try:
            mm = depth_image_to_mm(msg)
            skeleton = self._skeleton_in_camera(msg.header.frame_id)
            label = "depth + HPE skeleton" if skeleton is not None else "depth (no hand)"
            jpeg = depth_view_jpeg(mm, self.pinhole, skeleton, label, self.jpeg_quality)
        except ValueError as e:
            self.limit("depth", f"{topics.DEPTH_IMAGE}: image skipped: {e}", "warning")
            return
        img = CompressedImage(
            timestamp=timestamp(msg.header.stamp), frame_id=msg.header.frame_id, data=jpeg, format="jpeg"
        )
        self._log(IMAGE_TOPIC, lambda: self.image_channel.log(img))

    # -- rates --------------------------------------------------------------------------------------
    def _publish_rates(self) -> None:
        r = self.rates.rates()
        sample = {f"{n}_hz": float(r.get(n, 0.0)) for n in RATE_NAMES} | self.diag
        self._log(RATES_TOPIC, lambda: self.rates_channel.log(sample, log_time=time.time_ns()))
        self.get_logger().debug("served " + json.dumps(dict(sorted(self.sent.items()))))

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveNode, NODE, args)


if __name__ == "__main__":
    sys.exit(main())
