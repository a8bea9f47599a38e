"""Hand skeleton conventions and math (paper §4.1, eq. 7; docs/contracts.md §4).

Joint order is MANO / MediaPipe (21 joints): 0 wrist; thumb 1 CMC, 2 MCP, 3 IP, 4 tip; index 5-8;
middle 9-12; ring 13-16; pinky 17-20.  All functions accept leading batch dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from hand_retarget_ros.validation import skeleton_shape_error

N_JOINTS = 21
#: Frame ids whose points are already in the world frame: no camera extrinsics are applied to them.
WORLD_FRAMES = ("world", "map", "odom")
N_ANGLES = 15

JOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    "index_mcp",
    "index_pip",
    "index_dip",
    "index_tip",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "middle_tip",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "ring_tip",
    "pinky_mcp",
    "pinky_pip",
    "pinky_dip",
    "pinky_tip",
)
FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
FINGER_JOINTS = np.array([[1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12], [13, 14, 15, 16], [17, 18, 19, 20]])
TIPS = FINGER_JOINTS[:, -1]
PALM_JOINTS = np.array([0, 5, 9, 13, 17])  # wrist + finger MCPs: the rigid palm
PARENT = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19])
BONE_CHILD = np.arange(1, N_JOINTS)  # bone i goes PARENT[i] -> i, 20 bones (N_joints - 1, eq. 7)

# The 15 relative angles of E_a (eq. 9): at each finger's three inner joints, the angle between the
# incoming and outgoing bone.  (a, b, c) = (joint before, joint, joint after).
ANGLE_TRIPLETS = np.array([[PARENT[j], j, j + 1] for f in FINGER_JOINTS for j in f[:3]])
#: (15,) the finger (0 thumb .. 4 little) of each flexion angle of ANGLE_TRIPLETS
ANGLE_FINGER = np.repeat(np.arange(len(FINGERS)), 3)

# BigHand2.2M order: wrist, MCP of T,I,M,R,P, then (PIP, DIP, TIP) for T,I,M,R,P.
# The thumb's BigHand "MCP" is the joint MANO calls CMC.
BIGHAND_TO_MANO = np.array([0, 1, 6, 7, 8, 2, 9, 10, 11, 3, 12, 13, 14, 4, 15, 16, 17, 5, 18, 19, 20])
MANO_TO_BIGHAND = np.argsort(BIGHAND_TO_MANO)


def bighand_to_mano(joints: np.ndarray) -> np.ndarray:
    """Reorder (..., 21, 3) joints from BigHand2.2M order to MANO order."""
    return np.asarray(joints)[..., BIGHAND_TO_MANO, :]


def mano_to_bighand(joints: np.ndarray) -> np.ndarray:
    """Reorder (..., 21, 3) joints from MANO order to BigHand2.2M order."""
    return np.asarray(joints)[..., MANO_TO_BIGHAND, :]


def bone_vectors(joints: np.ndarray) -> np.ndarray:
    """The 20 joint vectors J_i(x) = x[i] - x[parent(i)] of eq. 7, shape (..., 20, 3)."""
    joints = np.asarray(joints)
    return joints[..., BONE_CHILD, :] - joints[..., PARENT[BONE_CHILD], :]


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    b = bone_vectors(joints)
    return np.sqrt(np.einsum("...k,...k->...", b, b))


def scale_factor(x: np.ndarray, y_bone_lengths: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Global bone-length ratio s of eq. 7: mean over bones of |J_i(y)| / |J_i(x)|.

    ``y_bone_lengths`` are the model's 20 bone lengths (constant for a rigid-link hand); ``mask``
    selects the bones both hands have (e.g. a four-fingered hand lacks the pinky's).
    """
    lx = bone_lengths(x)
    ok = lx > 1e-6
    if mask is not None:
        ok &= mask
    if not ok.any():
        raise ValueError("no valid bones to compute the scale factor")
    return float((y_bone_lengths[ok] / lx[ok]).mean())


def rescale(x: np.ndarray, s: float) -> np.ndarray:
    """x' of eq. 7.  The paper writes x' = s·x; we scale about the wrist so that the hand stays where
    the operator put it (scaling about the camera origin would move it by (1 - s)·depth)."""
    wrist = x[..., :1, :]
    return wrist + s * (x - wrist)


def joint_angles(joints: np.ndarray) -> np.ndarray:
    """The 15 relative 3D joint angles θ of eq. 9 (radians), shape (..., 15)."""
    joints = np.asarray(joints)
    a = joints[..., ANGLE_TRIPLETS[:, 1], :] - joints[..., ANGLE_TRIPLETS[:, 0], :]
    b = joints[..., ANGLE_TRIPLETS[:, 2], :] - joints[..., ANGLE_TRIPLETS[:, 1], :]
    c = np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        -1,
    )
    # atan2(|a×b|, a·b): exact near 0 and π, where arccos of a normalised dot product is not
    return np.arctan2(np.sqrt(np.einsum("...k,...k->...", c, c)), np.einsum("...k,...k->...", a, b))


def hand_extent(joints: np.ndarray) -> np.ndarray:
    """‖max(finger)‖ of eq. 6: the largest wrist-to-joint distance, shape (...)."""
    joints = np.asarray(joints)
    return np.linalg.norm(joints - joints[..., :1, :], axis=-1).max(axis=-1)


def validate(joints: np.ndarray, max_abs: float = 10.0) -> str | None:
    """Reason why a skeleton can't be retargeted, or None when it is usable (shape, finite, within ``max_abs`` m,
    no coincident joints, not collinear: :func:`hand_retarget_ros.validation.skeleton_shape_error`)."""
    j = np.asarray(joints)
    if j.shape != (N_JOINTS, 3):
        return f"expected {N_JOINTS} joints of shape ({N_JOINTS}, 3), got shape {j.shape}"
    if not np.isfinite(j).all():
        return "skeleton contains NaN or inf"
    if np.abs(j).max() > max_abs:
        return f"skeleton coordinates exceed {max_abs} m"
    if bone_lengths(j).min() < 1e-4:
        return "skeleton has coincident joints"
    return skeleton_shape_error(j)


@dataclass
class CameraExtrinsics:
    """Pose of the camera optical frame (REP 103: z forward, x right, y down) in the world (z up)."""

    position: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.45, 0.45]))
    quat_wxyz: np.ndarray = field(default_factory=lambda: look_at_quat([0.0, 0.45, 0.45], [0.0, -0.05, 0.08]))

    def __post_init__(self):
        self.position = np.asarray(self.position, float)
        self.quat_wxyz = np.asarray(self.quat_wxyz, float)
        if self.position.shape != (3,) or not np.isfinite(self.position).all():
            raise ValueError(f"position must be 3 finite values, got {self.position.tolist()}")
        if self.quat_wxyz.shape != (4,) or not np.isfinite(self.quat_wxyz).all() or not np.any(self.quat_wxyz):
            raise ValueError(f"quat_wxyz must be 4 finite values, not all 0, got {self.quat_wxyz.tolist()}")

    @property
    def rotation(self) -> np.ndarray:
        w, x, y, z = self.quat_wxyz
        return Rotation.from_quat([x, y, z, w]).as_matrix()

    def to_world(self, p_cam: np.ndarray) -> np.ndarray:
        return np.asarray(p_cam) @ self.rotation.T + self.position

    def to_camera(self, p_world: np.ndarray) -> np.ndarray:
        return (np.asarray(p_world) - self.position) @ self.rotation


def look_at_quat(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (w, x, y, z) of an optical frame at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along `up`: any horizontal x will do
        x = np.cross(z, [0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    q = Rotation.from_matrix(np.stack([x, y, z], axis=1)).as_quat()
    return np.array([q[3], q[0], q[1], q[2]])
