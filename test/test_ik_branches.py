"""No branch flips: IK, frame by frame with warm start, follows an independent human hand through full
thumb opposition and flexion (CMC, MCP, IP) and full little-finger curls.

For each of the thumb's and the little finger's three flexion angles, every frame where the human bends
the joint by more than ``BENT`` must have the model bend it about the same axis (the bend axis a × b of the
two bones, in each skeleton's own palm frame: no mirrored or crossed-over plane) and by the same order of
magnitude. The human is a small kinematic hand written here from anatomy (not from any robot MJCF): its
joint centres, bone lengths and axes differ from the robot's, like a real operator's.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hand_retarget_ros import skeleton as sk
from hand_retarget_ros.hand_model import HandModel
from hand_retarget_ros.ik import IKSolver

D = np.deg2rad
BENT = D(20)  # input angles above this are checked
# human hand, palm frame x palmar, y radial (thumb side), z wrist -> fingers; metres
MCP = np.array([[0.0, 0.024, 0.086], [0.0, 0.004, 0.089], [-0.002, -0.014, 0.083], [-0.004, -0.030, 0.075]])
PHALANGES = np.array([[0.041, 0.024, 0.021], [0.046, 0.028, 0.022], [0.043, 0.027, 0.021], [0.034, 0.019, 0.019]])
SPLAY = np.array([0.08, 0.0, -0.08, -0.17])  # rad about the palmar normal, + radial
CMC = np.array([0.016, 0.021, 0.026])
THUMB = np.array([0.046, 0.033, 0.028])  # metacarpal, proximal, distal (to the tip)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def human_keypoints(fingers: np.ndarray, thumb: np.ndarray) -> np.ndarray:
    """(21, 3) palm-frame keypoints. fingers (4, 4): abduction, MCP, PIP, DIP flexion; thumb (4,): CMC
    palmar abduction, CMC flexion across the palm (coupled with pronation, as opposition is), MCP, IP."""
    kp = np.zeros((21, 3))
    for i, base in enumerate((5, 9, 13, 17)):
        p = MCP[i].copy()
        kp[base] = p
        spread = Rotation.from_rotvec([SPLAY[i] + fingers[i, 0], 0, 0])
        bend = 0.0
        for k in range(3):
            bend += fingers[i, k + 1]
            p = p + PHALANGES[i, k] * spread.apply(Rotation.from_rotvec([0, bend, 0]).apply([0, 0, 1]))
            kp[base + k + 1] = p
    abd, flex, mcp, ip = thumb
    u0 = _unit([0.25, 0.62, 0.74])  # metacarpal at rest: radial, distal, a little palmar
    pad0 = _unit(np.cross(np.cross(u0, _unit([0.35, -1, 0])), u0))  # the pad faces the ulnar side
    ax_abd = _unit(np.cross(u0, [1, 0, 0]))
    if np.dot(np.cross(ax_abd, u0), [1, 0, 0]) < 0:
        ax_abd = -ax_abd
    r = Rotation.from_rotvec([-flex, 0, 0]) * Rotation.from_rotvec(ax_abd * abd)
    r = r * Rotation.from_rotvec(u0 * (-0.7 * abd - 0.3 * max(flex, 0.0)))
    u, pad = r.apply(u0), r.apply(pad0)
    axis = _unit(np.cross(u, pad))
    p = CMC.copy()
    kp[1] = p
    p = p + THUMB[0] * u
    kp[2] = p
    bend = 0.0
    for k, th in enumerate((mcp, ip)):
        bend += th
        p = p + THUMB[k + 1] * Rotation.from_rotvec(axis * bend).apply(u)
        kp[3 + k] = p
    return kp


REST_FINGERS = np.array([[0, D(10), D(10), D(5)]] * 4)
REST_THUMB = np.array([D(10), 0.0, D(10), D(5)])
# published human ranges (AAOS, Joint Motion: Method of Measuring and Recording, 1965): finger MCP 0-90,
# PIP 0-100, DIP 0-90 deg; thumb CMC palmar abduction 0-70, MCP 0-50, IP -20-80 deg
THUMB_KEYS = [
    REST_THUMB,
    np.array([D(60), D(10), D(10), D(5)]),  # palmar abduction
    np.array([D(60), D(45), D(35), D(50)]),  # opposition towards the little finger, bending
    np.array([D(40), D(30), D(50), D(80)]),  # full MCP / IP flexion
    np.array([D(5), D(-10), D(5), D(-15)]),  # back, extended
    np.array([D(20), D(35), D(50), D(75)]),  # flexion across the palm
    REST_THUMB,
]
PINKY_KEYS = [
    REST_FINGERS[3],
    np.array([0.0, D(90), D(100), D(70)]),  # full curl
    np.array([0.0, 0.0, D(100), D(80)]),  # hook (PIP / DIP only)
    np.array([0.0, D(90), 0.0, 0.0]),  # MCP only
    np.array([D(-10), D(45), D(50), D(40)]),
    REST_FINGERS[3],
]


def _path(keys: list[np.ndarray], n: int = 25) -> np.ndarray:
    t = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n, endpoint=False))  # eased between key poses
    return np.concatenate([a + (b - a) * t[:, None] for a, b in zip(keys[:-1], keys[1:])] + [keys[-1][None]])


def _palm_frame(kp: np.ndarray) -> np.ndarray:
    """Rows: palmar normal, radial, distal, from the skeleton's wrist and index / little MCPs."""
    z = _unit((kp[5] + kp[17]) / 2 - kp[0])
    y = _unit(kp[5] - kp[17] - np.dot(kp[5] - kp[17], z) * z)
    return np.array([np.cross(y, z), y, z])


def _bends(kp: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flexion angles and unit bend axes (palm frame) at the angle triplets ``idx``."""
    tri = sk.ANGLE_TRIPLETS[idx]
    a, b = kp[tri[:, 1]] - kp[tri[:, 0]], kp[tri[:, 2]] - kp[tri[:, 1]]
    axis = np.cross(a, b)
    axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
    return sk.joint_angles(kp)[idx], axis @ _palm_frame(kp).T


def _world(hand: HandModel) -> tuple[np.ndarray, np.ndarray]:
    """Wrist position and palm-frame -> world rotation of the hand's rest pose (palm down, fingers +y)."""
    d = mujoco.MjData(hand.model)
    hand.set_actions_qpos(d.qpos, hand.neutral_actions)
    mujoco.mj_kinematics(hand.model, d)
    y = hand.keypoints(d)
    return y[0], _palm_frame(y).T


@pytest.fixture(scope="module", params=["hands/mpl_right.yaml", "hands/shadow_right.yaml"])
def branch_hand(request) -> HandModel:
    if "shadow" in request.param:
        pytest.importorskip("gymnasium_robotics")
    return HandModel(request.param)


@pytest.mark.parametrize(
    "motion, idx",
    [("thumb", np.array([0, 1, 2])), ("pinky", np.array([12, 13, 14]))],
    ids=["thumb_opposition_flexion", "little_finger_curls"],
)
def test_no_branch_flips(branch_hand, motion, idx):
    hand = branch_hand
    wrist, rot = _world(hand)
    ik = IKSolver(hand)
    keys = THUMB_KEYS if motion == "thumb" else PINKY_KEYS
    checked = 0
    for k, pose in enumerate(_path(keys)):
        fingers, thumb = REST_FINGERS.copy(), REST_THUMB
        if motion == "thumb":
            thumb = pose
        else:
            fingers[3] = pose
        x = wrist + human_keypoints(fingers, thumb) @ rot.T
        y = ik.solve(x).keypoints
        th_in, ax_in = _bends(x, idx)
        th_out, ax_out = _bends(y, idx)
        for j in np.flatnonzero(th_in > BENT):
            name = sk.JOINT_NAMES[sk.ANGLE_TRIPLETS[idx[j], 1]]
            same_way = float(ax_in[j] @ ax_out[j])
            assert same_way > 0.5, f"frame {k}: {name} bends about a flipped axis (cos {same_way:.2f})"
            ratio = th_out[j] / th_in[j]
            assert 0.4 < ratio < 2.5, (
                f"frame {k}: {name} {np.degrees(th_out[j]):.0f} deg for the human's {np.degrees(th_in[j]):.0f}"
            )
            checked += 1
    assert checked > 40  # the motion really bent the joints
