"""numpy <-> ROS message conversions used by the nodes (docs/live_graph.md).

Only message packages are imported here, never rclpy: the helpers are plain functions that the
nodes and the tests share. Stamps are integer nanoseconds since the epoch throughout the package.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension

NS = 1_000_000_000


def ns_to_stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a non-negative nanosecond count."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"negative stamp {ns} ns")
    return Time(sec=ns // NS, nanosec=ns % NS)


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str = "") -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def points_to_pose_array(points: np.ndarray, stamp_ns: int, frame_id: str) -> PoseArray:
    """PoseArray of (N, 3) positions with identity orientations (the skeleton / keypoint convention)."""
    msg = PoseArray(header=header(stamp_ns, frame_id))
    poses = []
    for x, y, z in np.asarray(points, dtype=np.float64).reshape(-1, 3).tolist():
        p = Pose()  # orientation defaults to identity
        q = p.position
        q.x, q.y, q.z = x, y, z
        poses.append(p)
    msg.poses = poses
    return msg


def pose_array_to_points(msg: PoseArray) -> np.ndarray:
    """(N, 3) float64 positions of a PoseArray; (0, 3) for an empty one."""
    n = len(msg.poses)
    out = np.empty((n, 3))
    for i, p in enumerate(msg.poses):
        q = p.position
        out[i] = q.x, q.y, q.z
    return out


def joint_state(
    names: Sequence[str], position: np.ndarray, stamp_ns: int, velocity: np.ndarray | None = None, frame_id: str = ""
) -> JointState:
    msg = JointState(header=header(stamp_ns, frame_id))
    msg.name = list(names)
    msg.position = np.asarray(position, dtype=np.float64).tolist()
    if velocity is not None:
        msg.velocity = np.asarray(velocity, dtype=np.float64).tolist()
    return msg


def joint_state_positions(msg: JointState) -> tuple[list[str], np.ndarray]:
    """(names, positions) of a JointState; positions may be shorter or longer than names (check it)."""
    return list(msg.name), np.asarray(msg.position, dtype=np.float64)


def pose_stamped(pos: np.ndarray, quat_wxyz: np.ndarray, stamp_ns: int, frame_id: str = "world") -> PoseStamped:
    msg = PoseStamped(header=header(stamp_ns, frame_id))
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in pos)
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    return msg


def pose_stamped_to_numpy(msg: PoseStamped) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion wxyz (4,)) of a PoseStamped."""
    p, o = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])


def float_array(values: np.ndarray, label: str = "") -> Float64MultiArray:
    """A 1-D Float64MultiArray; ``label`` names the dimension (e.g. the entries, comma separated)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=v.size, stride=v.size)]
    msg.data = v.tolist()
    return msg


def float_array_to_numpy(msg: Float64MultiArray) -> np.ndarray:
    return np.frombuffer(msg.data, dtype=np.float64).copy() if len(msg.data) else np.empty(0)


def image(arr: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> Image:
    """sensor_msgs/Image of an (H, W) or (H, W, C) C-contiguous array, filled without a per-element walk
    (docs/contracts.md §6: ``data.frombytes``; assigning the array itself iterates every element)."""
    a = np.ascontiguousarray(arr)
    msg = Image(header=header(stamp_ns, frame_id), height=a.shape[0], width=a.shape[1], encoding=encoding)
    msg.is_bigendian = 0
    msg.step = a.strides[0]
    msg.data.frombytes(a.reshape(-1).view(np.uint8))
    return msg


def image_to_numpy(msg: Image, dtype: np.dtype | type = np.uint8, channels: int = 1) -> np.ndarray:
    """(H, W[, C]) view of an Image's bytes as ``dtype`` (copy it to keep it past the message)."""
    a = np.frombuffer(msg.data, dtype=dtype)
    shape = (msg.height, msg.step // (np.dtype(dtype).itemsize * channels))
    a = a.reshape(shape + ((channels,) if channels > 1 else ()))
    return a[:, : msg.width]
