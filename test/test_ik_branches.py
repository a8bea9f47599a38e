"""No branch flips: IK, frame by frame with warm start, follows an independent human hand through full
thumb opposition and flexion (CMC, MCP, IP) and full little-finger curls.

For each of the thumb's and the little finger's three flexion angles, every frame where the human bends
the joint by more than ``BENT`` must have the model bend it about the same axis (the bend axis a × b of the
two bones, in each skeleton's own palm frame: no mirrored or crossed-over plane) and by the same order of
magnitude. The human is hand_pose_estimator.operator.human_hand (independent of any robot MJCF, published ranges of
motion): its joint centres, bone lengths and axes differ from the robot's, like a real operator's.
"""

from __future__ import annotations

import numpy as np
import pytest

from hand_pose_estimator.operator.free_motion import opposition, relaxed
from hand_pose_estimator.operator.human_hand import JOINT_INDEX, ROM_LOWER, ROM_UPPER, HandPose, HumanHand
from hand_retarget_ros.method.ik import IKSolver
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.hand_model import HandModel

BENT = np.radians(20)  # input angles above this are checked
HUMAN = HumanHand()


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _with(q: np.ndarray, **deg) -> np.ndarray:
    q = q.copy()
    for k, v in deg.items():
        q[JOINT_INDEX[k]] = np.radians(v)
    return q


def _lim(name: str, upper: bool = True) -> float:
    return float(np.degrees((ROM_UPPER if upper else ROM_LOWER)[JOINT_INDEX[name]]))


REST = relaxed()
# the thumb through its whole range (CMC flexion and abduction, MCP, IP), opposition to every fingertip, and back
THUMB_KEYS = [
    REST,
    _with(REST, thumb_cmc_abd=_lim("thumb_cmc_abd")),
    *(opposition(HUMAN, f) for f in ("index", "middle", "ring", "little")),
    _with(
        REST, thumb_cmc_flex=_lim("thumb_cmc_flex"), thumb_mcp_flex=_lim("thumb_mcp_flex"), thumb_ip=_lim("thumb_ip")
    ),
    _with(
        REST,
        thumb_cmc_flex=_lim("thumb_cmc_flex", False),
        thumb_cmc_abd=0,
        thumb_mcp_flex=0,
        thumb_ip=_lim("thumb_ip", False),
    ),
    _with(REST, thumb_cmc_abd=20, thumb_mcp_flex=_lim("thumb_mcp_flex"), thumb_ip=_lim("thumb_ip")),
    _with(REST, thumb_cmc_flex=_lim("thumb_cmc_flex", False), thumb_cmc_abd=0, thumb_mcp_flex=10, thumb_ip=10),
    _with(
        REST,
        thumb_cmc_flex=_lim("thumb_cmc_flex", False),
        thumb_cmc_abd=0,
        thumb_mcp_flex=_lim("thumb_mcp_flex"),
        thumb_ip=_lim("thumb_ip"),
    ),
    _with(REST, thumb_cmc_flex=0, thumb_cmc_abd=0, thumb_mcp_flex=0, thumb_ip=0),
    _with(REST, thumb_cmc_flex=_lim("thumb_cmc_flex"), thumb_cmc_abd=0, thumb_mcp_flex=0, thumb_ip=0),
    REST,
]
# the little finger: full curl, hook (PIP / DIP only), MCP only, hyperextended MCP, a spread half curl
PINKY_KEYS = [
    REST,
    _with(REST, little_mcp_flex=90, little_pip=110, little_dip=80),
    _with(REST, little_mcp_flex=0, little_pip=110, little_dip=80),
    _with(REST, little_mcp_flex=90, little_pip=0, little_dip=0),
    _with(REST, little_mcp_flex=-20, little_pip=0, little_dip=0),
    _with(REST, little_mcp_abd=20, little_mcp_flex=45, little_pip=55, little_dip=40),
    REST,
]


def _path(keys: list[np.ndarray], n: int = 20) -> np.ndarray:
    """Human skeletons (T, 21, 3), eased between key poses, where the operator's hand is in the default scene."""
    t = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n, endpoint=False))
    q = np.concatenate([a + (b - a) * t[:, None] for a, b in zip(keys[:-1], keys[1:])] + [keys[-1][None]])
    return HUMAN.keypoints(HandPose(q))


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
    if motion == "thumb" and hand.mapping.name == "shadow_right":
        pytest.skip("the Shadow thumb's MCP (THJ2/THJ1, ±12° / ±30°) cannot reach a human's 55° MCP flexion")
    ik = IKSolver(hand)
    checked = 0
    for k, x in enumerate(_path(THUMB_KEYS if motion == "thumb" else PINKY_KEYS)):
        y = ik.solve(x).keypoints
        th_in, ax_in = _bends(x, idx)
        th_out, ax_out = _bends(y, idx)
        for j in np.flatnonzero(th_in > BENT):
            name = sk.JOINT_NAMES[sk.ANGLE_TRIPLETS[idx[j], 1]]
            same_way = float(ax_in[j] @ ax_out[j])
            assert same_way > 0.0, f"frame {k}: {name} bends the other way (bend axes at cos {same_way:.2f})"
            ratio = th_out[j] / th_in[j]
            assert 0.4 < ratio < 2.5, (
                f"frame {k}: {name} {np.degrees(th_out[j]):.0f} deg for the human's {np.degrees(th_in[j]):.0f}"
            )
            checked += 1
    assert checked > 40  # the motion really bent the joints
