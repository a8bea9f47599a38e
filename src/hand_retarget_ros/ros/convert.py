"""numpy <-> ROS message conversions used by the nodes (docs/live_graph.md).

Only message packages are imported here, never rclpy: the helpers are plain functions that the
nodes and the tests share. Stamps are integer nanoseconds since the epoch throughout the package.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, TransformStamped
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray, Header, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from hand_retarget_ros.model.skeleton import PARENT
from hand_retarget_ros.viz.frames import FrameTransform
from hand_retarget_ros.viz.markers import BOX, CYLINDER, SPHERE, MarkerPrimitives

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


_MARKER_TYPES = {SPHERE: Marker.SPHERE, BOX: Marker.CUBE, CYLINDER: Marker.CYLINDER}


def marker_array(
    prims: MarkerPrimitives,
    stamp_ns: int,
    frame_id: str = "world",
    ns_prefix: str = "sim",
    reuse: MarkerArray | None = None,
) -> MarkerArray:
    """One ADD marker per primitive: ns ``<ns_prefix>_<group>``, id = the primitive's index (stable per model).

    ``reuse``: an array this function built before for the same layout; only its stamp and poses are rewritten
    (a third of the time of building 50 markers anew).
    """
    if reuse is not None and len(reuse.markers) == len(prims):
        stamp = ns_to_stamp(stamp_ns)
        for m, p, q in zip(reuse.markers, prims.pos.tolist(), prims.quat_wxyz.tolist()):
            m.header.stamp = stamp
            pos, o = m.pose.position, m.pose.orientation
            pos.x, pos.y, pos.z = p
            o.w, o.x, o.y, o.z = q
        return reuse
    hdr = header(stamp_ns, frame_id)
    markers = []
    types = [_MARKER_TYPES[int(k)] for k in prims.kind]
    for i, (p, q, s, c) in enumerate(
        zip(prims.pos.tolist(), prims.quat_wxyz.tolist(), prims.scale.tolist(), prims.rgba.tolist())
    ):
        m = Marker(header=hdr, ns=f"{ns_prefix}_{prims.group[i]}", id=i, type=types[i], action=Marker.ADD)
        pos, o, sc, col = m.pose.position, m.pose.orientation, m.scale, m.color
        pos.x, pos.y, pos.z = p
        o.w, o.x, o.y, o.z = q
        sc.x, sc.y, sc.z = s
        col.r, col.g, col.b, col.a = c
        markers.append(m)
    return MarkerArray(markers=markers)


def skeleton_markers(
    points: np.ndarray,
    stamp_ns: int,
    frame_id: str,
    ns: str,
    radius: float = 0.007,
    rgba: Sequence[float] = (1.0, 0.6, 0.1, 1.0),
    lifetime_s: float = 0.5,
) -> MarkerArray:
    """A 21-joint skeleton as a ``SPHERE_LIST`` (``<ns>_joints``, id 0) and its 20 bones as a ``LINE_LIST``
    (``<ns>_bones``, id 1); an empty ``points`` gives a single ``DELETEALL`` (no hand)."""
    hdr = header(stamp_ns, frame_id)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return MarkerArray(markers=[Marker(header=hdr, action=Marker.DELETEALL)])
    life = Duration(sec=int(lifetime_s), nanosec=int(round((lifetime_s % 1.0) * NS)))
    colour = ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))
    as_points = [Point(x=x, y=y, z=z) for x, y, z in pts.tolist()]
    joints = Marker(header=hdr, ns=f"{ns}_joints", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD, lifetime=life)
    joints.pose.orientation.w = 1.0
    joints.scale.x = joints.scale.y = joints.scale.z = 2 * radius
    joints.color = colour
    joints.points = as_points
    bones = Marker(header=hdr, ns=f"{ns}_bones", id=1, type=Marker.LINE_LIST, action=Marker.ADD, lifetime=life)
    bones.pose.orientation.w = 1.0
    bones.scale.x = 0.6 * radius
    bones.color = colour
    bones.points = [as_points[j] for i in range(1, len(as_points)) for j in (int(PARENT[i]), i)]
    return MarkerArray(markers=[joints, bones])


def transform_stamped(t: FrameTransform, stamp_ns: int | None = None) -> TransformStamped:
    """geometry_msgs/TransformStamped of a core :class:`~hand_retarget_ros.viz.frames.FrameTransform`."""
    msg = TransformStamped(header=header(t.stamp_ns if stamp_ns is None else stamp_ns, t.parent))
    msg.child_frame_id = t.child
    tr, r = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = (float(v) for v in t.translation)
    r.w, r.x, r.y, r.z = (float(v) for v in t.quat_wxyz)
    return msg
