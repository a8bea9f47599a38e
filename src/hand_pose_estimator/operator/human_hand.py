"""An independent kinematic model of a right human hand (numpy forward kinematics, MANO keypoint order), built
from anthropometry and range-of-motion data, not from any robot MJCF: the "human" of the free-motion sequences
(free_motion.py) and of docs/retargeting.md "Fidelity to human motion".

Hand frame (at the wrist keypoint): x ulnar (towards the little finger), y distal (wrist -> middle MCP), z dorsal
(the back of the hand); the palm faces -z. With the identity wrist rotation this is the default scene's operator
pose: palm down, fingers along world +y, thumb towards -x.

Joints (21, :data:`JOINT_NAMES`): index..little MCP abduction (+ = ulnar) and flexion, PIP and DIP flexion; thumb
CMC flexion (across the palm, + = ulnar) and abduction (palmar, away from the palm plane) about two non-orthogonal,
non-intersecting axes, MCP flexion and a small MCP abduction, IP flexion. Flexion is positive towards the palm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

FINGER_NAMES = ("index", "middle", "ring", "little")
JOINT_NAMES: tuple[str, ...] = (
    "thumb_cmc_flex",
    "thumb_cmc_abd",
    "thumb_mcp_flex",
    "thumb_mcp_abd",
    "thumb_ip",
) + tuple(f"{f}_{j}" for f in FINGER_NAMES for j in ("mcp_abd", "mcp_flex", "pip", "dip"))
N_DOF = len(JOINT_NAMES)
JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}

# Active range of motion (degrees). Fingers and thumb MCP/IP: AAOS normal values (Greene & Heckman 1994,
# "The Clinical Measurement of Joint Motion"), which Hume et al. 1990 (J Hand Surg 15A) compare with functional ROM;
# thumb CMC arcs: Cooney et al. 1981 (J Bone Joint Surg 63A), flexion-extension ~53 deg, abduction-adduction ~42 deg.
_ROM_DEG = {
    "thumb_cmc_flex": (-15.0, 45.0),
    "thumb_cmc_abd": (-5.0, 40.0),
    "thumb_mcp_flex": (0.0, 55.0),
    "thumb_mcp_abd": (-8.0, 8.0),
    "thumb_ip": (-10.0, 80.0),
    "mcp_abd": (-20.0, 20.0),
    "mcp_flex": (-20.0, 90.0),
    "pip": (0.0, 110.0),
    "dip": (0.0, 80.0),
}
ROM_LOWER = np.radians([_ROM_DEG.get(n, _ROM_DEG.get(n.split("_", 1)[1], (0, 0)))[0] for n in JOINT_NAMES])
ROM_UPPER = np.radians([_ROM_DEG.get(n, _ROM_DEG.get(n.split("_", 1)[1], (0, 0)))[1] for n in JOINT_NAMES])

# Bone lengths (m), adult mean: phalanges after Buryanov & Kotiuk 2010 (Int. J. Morphol. 28(3)); the palm's
# wrist -> MCP keypoint distances and the thumb metacarpal are typical adult values of the same size.
PALM_LENGTH = {"index": 0.090, "middle": 0.088, "ring": 0.083, "little": 0.078}
PHALANX_LENGTH = {
    "thumb": (0.046, 0.031, 0.026),  # metacarpal, proximal, distal (+ pulp)
    "index": (0.040, 0.023, 0.019),  # proximal, middle, distal (+ pulp)
    "middle": (0.045, 0.027, 0.020),
    "ring": (0.042, 0.026, 0.020),
    "little": (0.033, 0.019, 0.018),
}
THUMB_CMC_OFFSET = 0.030  # wrist -> thumb CMC keypoint
# Directions in the hand frame (degrees): the MCPs fan out from the wrist (azimuth, + = ulnar) and the palm arches
# (elevation, - = palmar); straight fingers fan less than their metacarpals.
_MC_AZIMUTH = {"index": -16.0, "middle": -4.0, "ring": 8.0, "little": 20.0}
_MC_ELEVATION = {"index": 0.0, "middle": 0.0, "ring": -3.0, "little": -7.0}
_FINGER_AZIMUTH = {"index": -6.0, "middle": 0.0, "ring": 5.0, "little": 10.0}
# flexion axes tilt so that curled fingers converge towards the thumb's base (a fist's fingertips meet)
_FLEX_TILT = {"index": -4.0, "middle": 0.0, "ring": 4.0, "little": 8.0}

#: default wrist position in the default scene (world, m): where the default hand's wrist keypoint rests
DEFAULT_WRIST_POS = np.array([0.0, -0.1, 0.2])

#: the 20 bones of a :class:`HandShape`'s jitter: thumb (CMC offset, metacarpal, proximal, distal), then per finger
#: (palm, proximal, middle, distal)
N_BONES = 20


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _dir(azimuth_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def _frame(long_axis, flex_axis_hint) -> np.ndarray:
    """Columns (flexion axis, long axis, flexion axis x long axis), right-handed, the long axis exact."""
    u = _unit(long_axis)
    a = _unit(np.asarray(flex_axis_hint, float) - np.dot(flex_axis_hint, u) * u)
    return np.stack([a, u, np.cross(a, u)], axis=1)


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by ``angle`` (...) about the unit ``axis`` (3,) (Rodrigues)."""
    k = _unit(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = np.asarray(angle, float)[..., None, None]
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * (kx @ kx)


_X, _Y, _Z = np.eye(3)
# Finger frames at zero angles: long axis along the straight finger, flexion axis radial (-x) so that a positive
# rotation about it turns the finger palmar (-z).
_FINGER_FRAME = {f: _frame(_dir(_FINGER_AZIMUTH[f]), _rot(_Y, np.radians(_FLEX_TILT[f])) @ -_X) for f in FINGER_NAMES}
# Thumb at zero angles: the metacarpal points radially, distally and a little palmar, pronated so that its own
# flexion (MCP, IP) swings the tip across the palm, ulnar and palmar.
_THUMB_DIR = _unit([-0.62, 0.72, -0.30])
_THUMB_CMC_DIR = _unit([-0.75, 0.62, -0.22])
_THUMB_FRAME = _frame(_THUMB_DIR, np.cross(_THUMB_DIR, _unit([0.7, 0.0, -0.7])))
# CMC axes (hand frame): flexion about a near-palm-normal axis (+ = ulnar), then abduction about an axis in the
# metacarpal roughly perpendicular to it and to the metacarpal (+ = palmar); ~70 deg apart, not orthogonal.
_CMC_FLEX_AXIS = _unit([-0.15, -0.25, -1.0])
_CMC_ABD_AXIS_LOCAL = _THUMB_FRAME.T @ _unit(np.cross(_THUMB_DIR, [0.0, 0.0, -1.0]) + 0.35 * _CMC_FLEX_AXIS)
_CMC_ABD_OFFSET = 0.09  # of the metacarpal length: the two CMC axes do not intersect


@dataclass
class HandShape:
    """A subject's hand: a global scale and per-bone length factors (``bone_scale`` (20,), see :data:`N_BONES`).
    Only lengths vary: every direction and axis is the same for every subject, so joint angles mean the same."""

    scale: float = 1.0
    bone_scale: np.ndarray = field(default_factory=lambda: np.ones(N_BONES))

    @classmethod
    def random(cls, rng: np.random.Generator, scale_range=(0.88, 1.10), jitter: float = 0.05) -> HandShape:
        """A random subject: overall size uniform in ``scale_range`` (adult female .. male hand length), each bone
        independently ±``jitter`` (uniform)."""
        return cls(float(rng.uniform(*scale_range)), 1.0 + rng.uniform(-jitter, jitter, N_BONES))

    def lengths(self) -> dict[str, np.ndarray]:
        """Bone lengths (m) per finger: thumb (CMC offset, metacarpal, proximal, distal), fingers (palm, proximal,
        middle, distal)."""
        b = self.scale * np.asarray(self.bone_scale, float)
        out = {"thumb": b[0:4] * np.array((THUMB_CMC_OFFSET,) + PHALANX_LENGTH["thumb"])}
        for i, f in enumerate(FINGER_NAMES):
            out[f] = b[4 + 4 * i : 8 + 4 * i] * np.array((PALM_LENGTH[f],) + PHALANX_LENGTH[f])
        return out


@dataclass
class HandPose:
    """Joint angles (..., 21) radians in :data:`JOINT_NAMES` order and the wrist's 6-DoF pose in the world: position
    (..., 3) and rotation vector (..., 3) of the hand frame (module docstring)."""

    joints: np.ndarray
    wrist_pos: np.ndarray = field(default_factory=lambda: DEFAULT_WRIST_POS.copy())
    wrist_rotvec: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_dict(cls, angles_deg: dict[str, float], **kw) -> HandPose:
        """A pose from named angles in degrees (the rest 0)."""
        j = np.zeros(N_DOF)
        for k, v in angles_deg.items():
            j[JOINT_INDEX[k]] = np.radians(v)
        return cls(j, **kw)


def clip_to_rom(joints: np.ndarray) -> np.ndarray:
    """Joint angles (..., 21) clipped to the published active range of motion."""
    return np.clip(joints, ROM_LOWER, ROM_UPPER)


class HumanHand:
    """Forward kinematics of one subject's right hand: ``keypoints(pose)`` -> (..., 21, 3) world, MANO order."""

    def __init__(self, shape: HandShape | None = None):
        self.shape = shape or HandShape()
        self.len = self.shape.lengths()

    def keypoints(self, pose: HandPose) -> np.ndarray:
        """The 21 keypoints (..., 21, 3) in the world of ``pose`` (a batch of poses in, a batch out). Angles are
        used as given (clip with :func:`clip_to_rom` first to stay in the human range)."""
        q = np.asarray(pose.joints, float)
        batch = q.shape[:-1]
        q = q.reshape(-1, N_DOF)
        n = len(q)
        kp = np.zeros((n, 21, 3))
        lt = self.len["thumb"]
        # thumb: CMC flexion, offset along the metacarpal, CMC abduction, metacarpal, MCP, proximal, IP, distal
        kp[:, 1] = lt[0] * _THUMB_CMC_DIR
        r = _rot(_CMC_FLEX_AXIS, q[:, 0]) @ _THUMB_FRAME
        origin = kp[:, 1] + _CMC_ABD_OFFSET * lt[1] * (r @ _Y)
        r = r @ _rot(_CMC_ABD_AXIS_LOCAL, q[:, 1])
        kp[:, 2] = origin + (1 - _CMC_ABD_OFFSET) * lt[1] * (r @ _Y)
        r = r @ _rot(_Z, -q[:, 3]) @ _rot(_X, q[:, 2])
        kp[:, 3] = kp[:, 2] + lt[2] * (r @ _Y)
        r = r @ _rot(_X, q[:, 4])
        kp[:, 4] = kp[:, 3] + lt[3] * (r @ _Y)
        for i, f in enumerate(FINGER_NAMES):
            L = self.len[f]
            j0, k0 = 5 + 4 * i, 5 + 4 * i
            abd, mcp, pip, dip = (q[:, k0 + m] for m in range(4))
            kp[:, j0] = L[0] * _dir(_MC_AZIMUTH[f], _MC_ELEVATION[f])
            r = _FINGER_FRAME[f] @ _rot(_Z, abd) @ _rot(_X, mcp)
            kp[:, j0 + 1] = kp[:, j0] + L[1] * (r @ _Y)
            r = r @ _rot(_X, pip)
            kp[:, j0 + 2] = kp[:, j0 + 1] + L[2] * (r @ _Y)
            r = r @ _rot(_X, dip)
            kp[:, j0 + 3] = kp[:, j0 + 2] + L[3] * (r @ _Y)
        rw = Rotation.from_rotvec(
            np.broadcast_to(np.asarray(pose.wrist_rotvec, float), batch + (3,)).reshape(-1, 3).copy()
        )
        world = np.einsum("nij,nkj->nki", rw.as_matrix(), kp)
        world = world + np.broadcast_to(np.asarray(pose.wrist_pos, float), batch + (3,)).reshape(-1, 1, 3)
        return world.reshape(batch + (21, 3))
