"""Tests of hand_retarget_ros.model.skeleton: joint orders, bone vectors, eq. 7 scale, joint angles,
validation and the camera extrinsics."""

from __future__ import annotations

import numpy as np
import pytest

from hand_retarget_ros.config import CameraSection
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.skeleton import CameraExtrinsics, look_at_quat

FINGER_DIRS = np.array([[1.0, 1.0, 0.0], [0.2, 1.0, 0.0], [0.0, 1.0, 0.0], [-0.2, 1.0, 0.0], [-0.4, 1.0, 0.0]])


def straight_hand(wrist=(0.1, -0.2, 0.5)) -> np.ndarray:
    """Every finger a straight ray from the wrist: joints of finger f at 3, 5, 7, 9 cm along its ray."""
    x = np.zeros((21, 3))
    x[0] = wrist
    for f, d in enumerate(FINGER_DIRS):
        d = d / np.linalg.norm(d)
        for k, r in enumerate((0.03, 0.05, 0.07, 0.09)):
            x[1 + 4 * f + k] = x[0] + r * d
    return x


def random_hand(seed: int = 0) -> np.ndarray:
    """A generic (non-planar, non-straight) skeleton with bones of 2-5 cm."""
    rng = np.random.default_rng(seed)
    x = np.zeros((21, 3))
    x[0] = rng.uniform(-0.2, 0.2, 3)
    for j in range(1, 21):
        d = rng.normal(size=3)
        x[j] = x[sk.PARENT[j]] + rng.uniform(0.02, 0.05) * d / np.linalg.norm(d)
    return x


# --- joint orders ----------------------------------------------------------------------------------

BIGHAND_NAMES = ["wrist"] + [f"{f}_mcp" for f in "TIMRP"] + [f"{f}_{k}" for f in "TIMRP" for k in ("pip", "dip", "tip")]


def mano_name_in_bighand(mano_name: str) -> str:
    """MANO joint name -> BigHand name (the thumb's BigHand MCP/PIP/DIP are MANO's CMC/MCP/IP)."""
    if mano_name == "wrist":
        return "wrist"
    finger, joint = mano_name.split("_")
    f = finger[0].upper()
    if finger == "thumb":
        return "T_" + {"cmc": "mcp", "mcp": "pip", "ip": "dip", "tip": "tip"}[joint]
    return f"{f}_{joint}"


def test_bighand_to_mano_matches_joint_names():
    bh = np.arange(21 * 3, dtype=float).reshape(21, 3)  # row i of BigHand = (3i, 3i+1, 3i+2)
    mano = sk.bighand_to_mano(bh)
    for i, name in enumerate(sk.JOINT_NAMES):
        j = BIGHAND_NAMES.index(mano_name_in_bighand(name))
        np.testing.assert_array_equal(mano[i], bh[j], err_msg=f"{name} should be BigHand {j}")


def test_bighand_specific_indices():
    bh = np.arange(21 * 3, dtype=float).reshape(21, 3)
    mano = sk.bighand_to_mano(bh)
    np.testing.assert_array_equal(mano[1], bh[1])  # thumb CMC = BigHand thumb "MCP"
    np.testing.assert_array_equal(mano[4], bh[8])  # thumb tip
    np.testing.assert_array_equal(mano[5], bh[2])  # index MCP
    np.testing.assert_array_equal(mano[8], bh[11])  # index tip
    np.testing.assert_array_equal(mano[17], bh[5])  # pinky MCP
    np.testing.assert_array_equal(mano[20], bh[20])  # pinky tip
    np.testing.assert_array_equal(sk.mano_to_bighand(mano)[11], mano[8])


def test_bighand_round_trip_batched():
    x = np.random.default_rng(1).normal(size=(2, 4, 21, 3))
    np.testing.assert_array_equal(sk.mano_to_bighand(sk.bighand_to_mano(x)), x)
    np.testing.assert_array_equal(sk.bighand_to_mano(sk.mano_to_bighand(x)), x)
    assert not np.array_equal(sk.bighand_to_mano(x), x)  # it does reorder


# --- bones, scale (eq. 7), rescale -----------------------------------------------------------------


def test_bone_vectors():
    x = random_hand()
    b = sk.bone_vectors(x)
    assert b.shape == (20, 3)
    np.testing.assert_allclose(b[0], x[1] - x[0])  # wrist -> thumb CMC
    np.testing.assert_allclose(b[4], x[5] - x[0])  # wrist -> index MCP
    np.testing.assert_allclose(b[5], x[6] - x[5])  # index MCP -> PIP
    np.testing.assert_allclose(b[19], x[20] - x[19])  # pinky DIP -> tip
    assert sk.bone_vectors(np.stack([x, x, x])).shape == (3, 20, 3)
    # straight_hand bones: 3 cm from the wrist, then 2 cm each
    np.testing.assert_allclose(sk.bone_lengths(straight_hand()), [0.03, 0.02, 0.02, 0.02] * 5, atol=1e-12)


@pytest.mark.parametrize("center", [(0.0, 0.0, 0.0), (0.3, -1.0, 2.0), "wrist", "tip"])
def test_scale_factor_of_scaled_skeleton(center):
    x = random_hand(3)
    c = x[0] if center == "wrist" else x[8] if center == "tip" else np.array(center)
    big = c + 1.25 * (x - c)
    assert sk.scale_factor(big, sk.bone_lengths(x)) == pytest.approx(0.8, abs=1e-12)
    assert sk.scale_factor(x, sk.bone_lengths(big)) == pytest.approx(1.25, abs=1e-12)


def test_scale_factor_is_mean_of_ratios_and_rigid_invariant():
    x = random_hand(4)
    ly = sk.bone_lengths(x).copy()
    ly[:10] *= 2.0  # half the bones twice as long: mean ratio (10·2 + 10·1)/20 = 1.5
    assert sk.scale_factor(x, ly) == pytest.approx(1.5, abs=1e-12)
    # mask: only the doubled bones count
    mask = np.arange(20) < 10
    assert sk.scale_factor(x, ly, mask) == pytest.approx(2.0, abs=1e-12)
    # rotation + translation leave s = 1
    r = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert sk.scale_factor(x @ r.T + [1.0, 2.0, 3.0], sk.bone_lengths(x)) == pytest.approx(1.0, abs=1e-12)


def test_scale_factor_without_bones_raises():
    with pytest.raises(ValueError):
        sk.scale_factor(np.zeros((21, 3)), np.ones(20))


def test_rescale_keeps_wrist_and_restores_lengths():
    x = random_hand(5)
    c = np.array([0.5, 0.5, -0.5])
    big = c + 1.25 * (x - c)
    s = sk.scale_factor(big, sk.bone_lengths(x))
    xp = sk.rescale(big, s)
    np.testing.assert_array_equal(xp[0], big[0])
    np.testing.assert_allclose(sk.bone_lengths(xp), sk.bone_lengths(x), atol=1e-12)
    # the rescaled hand is the original translated by the wrist offset
    np.testing.assert_allclose(xp - xp[0], x - x[0], atol=1e-12)
    # explicit: a joint 10 cm from the wrist comes out 8 cm from it
    y = np.zeros((21, 3))
    y[5] = [0.1, 0.0, 0.0]
    np.testing.assert_allclose(sk.rescale(y, 0.8)[5], [0.08, 0.0, 0.0])
    assert sk.rescale(np.stack([x, big]), 0.5).shape == (2, 21, 3)


# --- joint angles, extent ------------------------------------------------------------------------

# arccos of a cosine near 1 loses half the digits: 1e-4 rad is what the semantics tests ask for.
ANGLE_ATOL = 1e-4


def test_joint_angles_straight_is_zero():
    th = sk.joint_angles(straight_hand())
    assert th.shape == (15,)
    np.testing.assert_allclose(th, 0.0, atol=ANGLE_ATOL)


def test_joint_angles_straight_is_exactly_zero():
    """BUG (precision): the 1e-12 added to |a|·|b| (≈ 4e-4 m² for 2 cm bones) shifts cos by ~2e-9,
    which arccos turns into 6-7e-5 rad for a straight finger; atan2(|a×b|, a·b) is exact."""
    np.testing.assert_allclose(sk.joint_angles(straight_hand()), 0.0, atol=1e-7)


def test_joint_angles_right_angle_bend_at_index_pip():
    x = straight_hand()
    d = FINGER_DIRS[1] / np.linalg.norm(FINGER_DIRS[1])
    perp = np.cross(d, [0.0, 0.0, 1.0])  # perpendicular to the index ray
    x[7] = x[6] + 0.02 * perp  # index PIP (6) bends by 90°, DIP and tip continue straight
    x[8] = x[7] + 0.02 * perp
    th = sk.joint_angles(x)
    expect = np.zeros(15)
    expect[4] = np.pi / 2  # angles: 3 per finger (MCP/PIP/DIP, thumb CMC/MCP/IP); index = finger 1 -> 3..5
    np.testing.assert_allclose(th, expect, atol=ANGLE_ATOL)


def test_joint_angles_thumb_cmc_and_batch():
    x = straight_hand()
    d = FINGER_DIRS[0] / np.linalg.norm(FINGER_DIRS[0])
    # bend the whole thumb by 60° at the CMC (joint 1): angle 0 is wrist-CMC-MCP
    r60 = np.array([[np.cos(np.pi / 3), -np.sin(np.pi / 3), 0], [np.sin(np.pi / 3), np.cos(np.pi / 3), 0], [0, 0, 1]])
    for j in (2, 3, 4):
        x[j] = x[1] + r60 @ (x[j] - x[1])
    th = sk.joint_angles(np.stack([straight_hand(), x]))
    assert th.shape == (2, 15)
    np.testing.assert_allclose(th[0], 0.0, atol=ANGLE_ATOL)
    expect = np.zeros(15)
    expect[0] = np.pi / 3
    np.testing.assert_allclose(th[1], expect, atol=ANGLE_ATOL)
    assert d @ (x[2] - x[1]) / 0.02 == pytest.approx(0.5)  # sanity of the construction


def test_hand_extent():
    x = straight_hand()
    assert sk.hand_extent(x) == pytest.approx(0.09)
    x[12] = x[0] + [0.0, 0.0, 0.15]
    assert sk.hand_extent(x) == pytest.approx(0.15)
    np.testing.assert_allclose(sk.hand_extent(np.stack([straight_hand(), x])), [0.09, 0.15])


# --- validate ------------------------------------------------------------------------------------


def test_validate_good_and_bad():
    x = random_hand(6)
    assert sk.validate(x) is None
    msg = sk.validate(x[:20])
    assert msg is not None and "20" in msg
    bad = x.copy()
    bad[3, 1] = np.nan
    assert "NaN" in sk.validate(bad)
    bad[3, 1] = np.inf
    assert sk.validate(bad) is not None
    huge = x.copy()
    huge[7] = [0.0, 0.0, 50.0]
    assert sk.validate(huge) is not None
    assert sk.validate(x * 1000.0 + 20.0) is not None  # millimetres by mistake
    same = x.copy()
    same[6] = same[5]
    assert sk.validate(same) is not None
    assert sk.validate(np.zeros(0)) is not None


def test_validate_wrong_width_message():
    """BUG: a (21, 2) array reports "expected 21 joints, got 21"."""
    msg = sk.validate(np.ones((21, 2)))
    assert msg is not None
    assert "got 21" not in msg, msg


# --- camera extrinsics ---------------------------------------------------------------------------


def test_camera_round_trip_and_rotation():
    cam = CameraExtrinsics()
    r = cam.rotation
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    p = np.random.default_rng(7).normal(size=(5, 21, 3))
    np.testing.assert_allclose(cam.to_camera(cam.to_world(p)), p, atol=1e-12)
    np.testing.assert_allclose(cam.to_world(cam.to_camera(p)), p, atol=1e-12)
    np.testing.assert_allclose(cam.to_world(np.zeros(3)), cam.position)  # optical centre


@pytest.mark.parametrize(
    "eye,target",
    [
        ([0.0, 0.45, 0.45], [0.0, -0.05, 0.08]),  # the default
        ([0.6, -0.3, 0.4], [0.0, 0.1, 0.0]),
        ([-0.2, 0.0, 0.1], [0.3, 0.05, 0.12]),
    ],
)
def test_camera_looks_at_target(eye, target):
    cam = CameraSection(position=eye, look_at=target).extrinsics()  # the scene YAML's camera: section
    dist = np.linalg.norm(np.subtract(target, eye))
    np.testing.assert_allclose(cam.to_camera(np.array(target)), [0.0, 0.0, dist], atol=1e-12)
    r = cam.rotation
    np.testing.assert_allclose(r[:, 2], (np.subtract(target, eye)) / dist, atol=1e-12)  # optical z
    assert r[2, 1] < 0.0  # image y points down in the world (REP 103 optical frame, z up world)
    assert abs(r[2, 0]) < 1e-12  # image x is horizontal: no roll
    # a point 1 m ahead and 10 cm to the image right lands at x = +0.1 in the camera frame
    p = np.array(eye) + r[:, 2] + 0.1 * r[:, 0]
    np.testing.assert_allclose(cam.to_camera(p), [0.1, 0.0, 1.0], atol=1e-12)


def test_camera_default_and_quat_dict():
    cam = CameraExtrinsics()
    np.testing.assert_allclose(cam.to_camera(np.array([0.0, -0.05, 0.08]))[:2], 0.0, atol=1e-12)
    again = CameraSection(position=cam.position.tolist(), quat_wxyz=cam.quat_wxyz.tolist()).extrinsics()
    np.testing.assert_allclose(again.rotation, cam.rotation, atol=1e-12)
    # identity quaternion: camera axes = world axes
    ident = CameraSection(position=[1.0, 2.0, 3.0], quat_wxyz=[1.0, 0.0, 0.0, 0.0]).extrinsics()
    np.testing.assert_allclose(ident.to_world(np.array([0.1, 0.2, 0.3])), [1.1, 2.2, 3.3])


def test_look_at_straight_down():
    """BUG: a camera right above its target (optical z parallel to world up) must still get a valid
    orientation; look_at_quat divides by |z × up| = 0 and scipy raises LinAlgError."""
    q = look_at_quat([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    assert np.isfinite(q).all()
    cam = CameraExtrinsics(np.array([0.0, 0.0, 1.0]), q)
    np.testing.assert_allclose(cam.to_camera(np.zeros(3)), [0.0, 0.0, 1.0], atol=1e-9)
