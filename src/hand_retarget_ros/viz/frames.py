"""The scene's coordinate frames as a TF tree, message-free (docs/contracts.md §3).

Part of the algorithmic core: no rclpy, no ROS message package. The tree has one root, ``world``:

* ``world -> camera_depth_optical_frame`` (static): the scene YAML's camera extrinsics, the same
  :class:`~hand_retarget_ros.model.skeleton.CameraExtrinsics` that the synthetic camera renders with and the
  retarget node applies to skeletons (``p_world = R p_cam + t``);
* ``world -> hand_base_link`` (dynamic): the hand after its 6 global DoF (the body that carries the last
  base joint; MPL: ``forearm``, a hand with ``add_base``: ``hr_base_rx``);
* ``world -> object`` (dynamic): the object body.

:func:`camera_transform` and :func:`scene_transforms` compute them; :func:`tf_message_cdr`,
:func:`transform_stamped_to_tf_cdr` and :func:`transforms_from_tf_cdr` (de)serialise ``tf2_msgs/msg/TFMessage``
with the rosbags Jazzy typestore, so that bags carry their frames where ``tf2_msgs`` is not installed.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from hand_retarget_ros.bags.typestore import TYPESTORE, msg_class
from hand_retarget_ros.model.hand_model import BASE_JOINTS, HandModel
from hand_retarget_ros.model.skeleton import CameraExtrinsics

__all__ = [
    "FrameTransform",
    "HAND_BASE_FRAME",
    "OBJECT_FRAME",
    "TF_MESSAGE",
    "TRANSFORM_STAMPED",
    "WORLD_FRAME",
    "camera_transform",
    "hand_base_body",
    "lookup",
    "scene_transforms",
    "tf_message_cdr",
    "transform_stamped_to_tf_cdr",
    "transforms_from_tf_cdr",
]

WORLD_FRAME = "world"
HAND_BASE_FRAME = "hand_base_link"
OBJECT_FRAME = "object"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"


@dataclass
class FrameTransform:
    """``child`` in ``parent``: ``p_parent = R(quat_wxyz) · p_child + translation`` (metres, w-first quaternion)."""

    parent: str
    child: str
    translation: np.ndarray
    quat_wxyz: np.ndarray
    stamp_ns: int = 0

    def __post_init__(self) -> None:
        self.translation = np.asarray(self.translation, dtype=np.float64).reshape(3)
        self.quat_wxyz = np.asarray(self.quat_wxyz, dtype=np.float64).reshape(4)

    @property
    def rotation(self) -> np.ndarray:
        w, x, y, z = self.quat_wxyz
        return Rotation.from_quat([x, y, z, w]).as_matrix()

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) given in ``child`` expressed in ``parent``."""
        return np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation


def camera_transform(camera: CameraExtrinsics, frame_id: str, stamp_ns: int = 0) -> FrameTransform:
    """``world -> frame_id`` (the camera's optical frame) from the scene's camera extrinsics."""
    q = camera.quat_wxyz / np.linalg.norm(camera.quat_wxyz)
    return FrameTransform(WORLD_FRAME, frame_id, camera.position.copy(), q, stamp_ns)


def hand_base_body(hand: HandModel) -> int:
    """Body id of the hand base: the deepest body holding one of the 6 global DoF, else the hand's root."""
    m = hand.model
    names = list(hand.base_joint_names) or list(BASE_JOINTS)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    bodies = [int(m.jnt_bodyid[j]) for j in ids if j >= 0]
    if bodies:
        return max(bodies)  # MuJoCo numbers bodies depth first: the last one is the deepest of a chain
    root = int(m.body_rootid[m.site_bodyid[hand.kp_site_ids[0]]])  # the world child above the wrist keypoint
    return root


def scene_transforms(
    hand: HandModel, data: mujoco.MjData, stamp_ns: int = 0, base_body: int | None = None
) -> list[FrameTransform]:
    """The dynamic frames of the sim now: ``world -> hand_base_link`` and ``world -> object`` (after mj_forward
    or mj_step, so that ``xpos`` / ``xquat`` are current). ``base_body``: :func:`hand_base_body`, if known."""
    b = hand_base_body(hand) if base_body is None else base_body
    out = [FrameTransform(WORLD_FRAME, HAND_BASE_FRAME, data.xpos[b].copy(), data.xquat[b].copy(), stamp_ns)]
    if hand.object_body >= 0:
        pos, quat = hand.object_pose(data)
        out.append(FrameTransform(WORLD_FRAME, OBJECT_FRAME, pos, quat / np.linalg.norm(quat), stamp_ns))
    return out


def lookup(transforms: Iterable[FrameTransform], parent: str, child: str) -> FrameTransform | None:
    """The last transform ``parent -> child`` among ``transforms`` (a direct edge only), or None."""
    found = None
    for t in transforms:
        if t.parent == parent and t.child == child:
            found = t
    return found


# -- tf2_msgs/msg/TFMessage through the rosbags typestore ------------------------------------------------


def _transform_stamped(t: FrameTransform) -> object:
    sec, nanosec = divmod(int(t.stamp_ns), 1_000_000_000)
    w, x, y, z = (float(v) for v in t.quat_wxyz)
    tx, ty, tz = (float(v) for v in t.translation)
    return msg_class(TRANSFORM_STAMPED)(
        header=msg_class("std_msgs/msg/Header")(
            stamp=msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec), frame_id=t.parent
        ),
        child_frame_id=t.child,
        transform=msg_class("geometry_msgs/msg/Transform")(
            translation=msg_class("geometry_msgs/msg/Vector3")(x=tx, y=ty, z=tz),
            rotation=msg_class("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w),
        ),
    )


def _from_transform_stamped(msg: object) -> FrameTransform:
    tr, r = msg.transform.translation, msg.transform.rotation
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return FrameTransform(msg.header.frame_id, msg.child_frame_id, [tr.x, tr.y, tr.z], [r.w, r.x, r.y, r.z], stamp)


def tf_message_cdr(transforms: Sequence[FrameTransform]) -> bytes:
    """CDR bytes of a ``tf2_msgs/msg/TFMessage`` holding ``transforms`` (each with its own stamp)."""
    msg = msg_class(TF_MESSAGE)(transforms=[_transform_stamped(t) for t in transforms])
    return bytes(TYPESTORE.serialize_cdr(msg, TF_MESSAGE))


def transform_stamped_to_tf_cdr(data: bytes | memoryview) -> bytes:
    """A serialised ``geometry_msgs/msg/TransformStamped`` as a serialised one-transform ``TFMessage``."""
    msg = TYPESTORE.deserialize_cdr(bytes(data), TRANSFORM_STAMPED)
    return bytes(TYPESTORE.serialize_cdr(msg_class(TF_MESSAGE)(transforms=[msg]), TF_MESSAGE))


def transforms_from_tf_cdr(data: bytes | memoryview) -> list[FrameTransform]:
    """The transforms of a serialised ``tf2_msgs/msg/TFMessage``."""
    msg = TYPESTORE.deserialize_cdr(bytes(data), TF_MESSAGE)
    return [_from_transform_stamped(t) for t in msg.transforms]
