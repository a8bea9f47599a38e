"""The ROS 2 Jazzy message types the bag modules (de)serialise with, and what they share.

Part of the algorithmic core: no rclpy. Messages are (de)serialised with the ``rosbags`` library and its
ROS 2 Jazzy typestore, so bags written here open in ``ros2 bag``, Foxglove and the ``mcap`` tools.
"""

from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_typestore

__all__ = [
    "BagError",
    "FLOAT64_MULTI_ARRAY",
    "JOINT_STATE",
    "MAX_ABS_COORD_M",
    "NUM_JOINTS",
    "POSE_ARRAY",
    "POSE_STAMPED",
    "STRING_TYPE",
    "TYPESTORE",
    "bag_topic_name",
    "msg_class",
]

#: Joints per skeleton (MANO / MediaPipe order, docs/live_graph.md).
NUM_JOINTS = 21
#: A joint coordinate beyond this magnitude (metres) is taken as garbage, not a hand.
MAX_ABS_COORD_M = 10.0

POSE_ARRAY = "geometry_msgs/msg/PoseArray"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
STRING_TYPE = "std_msgs/msg/String"

#: The ROS 2 Jazzy message types used for every (de)serialisation of the bag modules. Build message
#: objects for ``BagWriter.write`` from it, e.g. ``msg_class('std_msgs/msg/String')(data='x')``.
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class BagError(Exception):
    """A bag cannot be read or written as asked; the message names the path and the problem."""


def bag_topic_name(graph_name: str, namespace: str = "/") -> str:
    """The name a recorded topic is stored under in a bag (docs/contracts.md §2 "Namespaces"): its graph name
    with the recorder's ``namespace`` taken off, so that ``/left/hand_pose/skeleton`` recorded in ``/left``
    is ``/hand_pose/skeleton`` in the bag and every reader finds it by the one name. A name outside the
    namespace (``/tf``, ``/diagnostics``) stays as it is; a relative one gets a leading ``/``."""
    ns = namespace.rstrip("/")
    if ns and graph_name.startswith(ns + "/"):
        return graph_name[len(ns) :]
    return graph_name if graph_name.startswith("/") else "/" + graph_name


def msg_class(msgtype: str) -> Any:
    """The :data:`TYPESTORE` class for ``msgtype`` (e.g. ``'sensor_msgs/msg/JointState'``)."""
    try:
        return TYPESTORE.types[msgtype]
    except KeyError:
        raise BagError(f"unknown message type {msgtype!r} (not in the ROS 2 Jazzy typestore)") from None
