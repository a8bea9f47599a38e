"""sim_node's scene display (docs/contracts.md §2, §3): /sim/markers, /sim/transforms(_static), /tf, /tf_static."""

from __future__ import annotations

from collections.abc import Callable

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

try:  # live /tf and /tf_static only where tf2_msgs is installed (any ROS install; not the pip-only venv)
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

from hand_retarget_ros import topics
from hand_retarget_ros.config import SceneSetup
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS
from hand_retarget_ros.viz.frames import camera_transform, hand_base_body, scene_transforms
from hand_retarget_ros.viz.markers import SceneMarkers

#: /sim/transforms_static: every static transform reaches a late subscriber (a recorder started later)
STATIC_TRANSFORMS_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
#: /tf as tf2_ros publishes it
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class SceneOutputs:
    """/sim/markers, /sim/transforms(_static) and, with tf2_msgs, /tf and /tf_static of ``node``: the static
    camera frame once, the markers and the dynamic frames on timers (``marker_hz``, ``tf_hz``; 0 = off)."""

    def __init__(
        self,
        node: Node,
        hand: HandModel,
        sim: Simulator,
        setup: SceneSetup,
        marker_hz: float,
        tf_hz: float,
        frame_id: str,
        now_ns: Callable[[], int],
    ) -> None:
        self.hand, self.sim, self.frame_id, self.now_ns = hand, sim, frame_id, now_ns
        self.scene_markers = SceneMarkers(hand.model, hand.object_body)
        self.base_body = hand_base_body(hand)
        self.pub_tf = self.pub_tf_static = None
        if TFMessage is not None:
            self.pub_tf = node.create_publisher(TFMessage, topics.TF, TF_QOS)
            self.pub_tf_static = node.create_publisher(TFMessage, topics.TF_STATIC, LATCHED_QOS)
        else:
            node.get_logger().info(
                "tf2_msgs not importable: no live /tf, /tf_static (frames on /sim/transforms, /sim/transforms_static)"
            )
        static = camera_transform(setup.camera, setup.camera_frame_id, node.get_clock().now().nanoseconds)
        msg = rc.transform_stamped(static)
        node.create_publisher(TransformStamped, topics.SIM_TRANSFORMS_STATIC, STATIC_TRANSFORMS_QOS).publish(msg)
        if self.pub_tf_static is not None:
            self.pub_tf_static.publish(TFMessage(transforms=[msg]))
        self.marker_msg = None  # built once, then only stamps and poses change
        if marker_hz > 0:
            self.pub_markers = node.create_publisher(MarkerArray, topics.SIM_MARKERS, 10)
            node.create_timer(1.0 / marker_hz, self.publish_markers)
        if tf_hz > 0:
            self.pub_transforms = node.create_publisher(TransformStamped, topics.SIM_TRANSFORMS, 20)
            node.create_timer(1.0 / tf_hz, self.publish_transforms)

    def publish_markers(self) -> None:
        if not self.pub_markers.get_subscription_count():  # lazy, as the keypoints: 2 ms a message to build
            return
        prims = self.scene_markers.primitives(self.sim.data)
        stamp = self.now_ns()
        self.marker_msg = rc.marker_array(prims, stamp, self.frame_id, reuse=self.marker_msg)
        self.pub_markers.publish(self.marker_msg)

    def publish_transforms(self) -> None:
        tf = self.pub_tf is not None and self.pub_tf.get_subscription_count() > 0
        each = self.pub_transforms.get_subscription_count() > 0
        if not (tf or each):
            return
        stamp = self.now_ns()
        msgs = [rc.transform_stamped(t) for t in scene_transforms(self.hand, self.sim.data, stamp, self.base_body)]
        if each:
            for m in msgs:
                self.pub_transforms.publish(m)
        if tf:
            self.pub_tf.publish(TFMessage(transforms=msgs))
