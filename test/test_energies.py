"""Tests of hand_retarget_ros.model.energies (paper eq. 3-9) and object_distance, against hand-computed values."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hand_retarget_ros.model import energies as en
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.energies import EnergyWeights
from hand_retarget_ros.model.object_distance import signed_distance

W = EnergyWeights()


def line_hand() -> np.ndarray:
    """Joint i at (0.01·i, 0, 0): wrist at the origin, hand extent 0.20 m (joint 20)."""
    x = np.zeros((21, 3))
    x[:, 0] = 0.01 * np.arange(21)
    return x


def two_joint_case() -> tuple[np.ndarray, np.ndarray]:
    """y = x' except the thumb tip (4) moved 1 cm along y and the index tip (8) 2 cm along z."""
    xp = line_hand()
    y = xp.copy()
    y[4] += [0.0, 0.01, 0.0]  # |(0.04, 0.01, 0)| = 0.041 < 0.20: extent unchanged
    y[8] += [0.0, 0.0, 0.02]  # |(0.08, 0, 0.02)| = 0.082 < 0.20
    return xp, y


# E_p of two_joint_case, by hand:
#   weights: thumb tip 10, 4 other tips 3, 16 other joints 1  -> sum = 10 + 12 + 16 = 38
#   normaliser: extent(x') + extent(y) = 0.20 + 0.20 = 0.40
#   thumb tip: 10 · (0.01 / 0.40)^2 = 10 · 0.000625 = 0.00625
#   index tip:  3 · (0.02 / 0.40)^2 =  3 · 0.0025   = 0.0075
#   E_p = (0.00625 + 0.0075) / 38 = 0.01375 / 38 = 3.6184210526e-4
EP_TWO_JOINT = 0.01375 / 38


def test_default_joint_weights():
    w = en.default_joint_weights()
    assert w.shape == (21,)
    assert w[4] == 10.0
    assert all(w[i] == 3.0 for i in (8, 12, 16, 20))
    assert w.sum() == 38.0
    np.testing.assert_array_equal(EnergyWeights().joint, w)


def test_position_energy_identical_is_zero():
    x = line_hand()
    np.testing.assert_array_equal(en.position_energy(x, x[None], W.joint), [0.0])


def test_position_energy_two_joints_by_hand():
    xp, y = two_joint_case()
    e = en.position_energy(xp, y[None], W.joint)
    assert e.shape == (1,)
    assert e[0] == pytest.approx(EP_TWO_JOINT, rel=1e-12)
    assert EP_TWO_JOINT == pytest.approx(3.6184210526e-4, rel=1e-9)


def test_position_energy_normaliser_uses_both_extents():
    # y's pinky tip moved 10 cm further out: extent(y) = 0.30, normaliser 0.50
    # error only at joint 20 (weight 3): 3 · (0.10 / 0.50)^2 / 38 = 3 · 0.04 / 38 = 0.12 / 38
    xp = line_hand()
    y = xp.copy()
    y[20, 0] += 0.10
    assert en.position_energy(xp, y[None], W.joint)[0] == pytest.approx(0.12 / 38, rel=1e-12)


def test_position_energy_masked_joint_weights():
    # thumb tip weight 0 (a model without that keypoint): only the index tip counts, over 38 - 10 = 28
    xp, y = two_joint_case()
    jw = W.joint.copy()
    jw[4] = 0.0
    assert en.position_energy(xp, y[None], jw)[0] == pytest.approx(0.0075 / 28, rel=1e-12)


def test_position_energy_batch():
    xp, y = two_joint_case()
    ys = np.stack([xp, y, y])
    np.testing.assert_allclose(en.position_energy(xp, ys, W.joint), [0.0, EP_TWO_JOINT, EP_TWO_JOINT], rtol=1e-12)


def test_angle_energy():
    tx = np.linspace(0.1, 1.5, 15)
    np.testing.assert_array_equal(en.angle_energy(tx, tx[None]), [0.0])
    ty = tx.copy()
    ty[6] += np.pi / 2  # ((π/2)/π)^2 / 15 = 0.25 / 15
    assert en.angle_energy(tx, ty[None])[0] == pytest.approx(0.25 / 15, rel=1e-12)
    ty[0] -= np.pi  # + (π/π)^2 / 15 = 1/15
    assert en.angle_energy(tx, ty[None])[0] == pytest.approx(1.25 / 15, rel=1e-12)
    # batch
    np.testing.assert_allclose(en.angle_energy(tx, np.stack([tx, ty])), [0.0, 1.25 / 15], rtol=1e-12)


def test_angle_energy_mask():
    tx = np.zeros(15)
    ty = np.zeros(15)
    ty[6] = np.pi / 2
    mask = np.ones(15)
    mask[10:] = 0.0  # 10 angles count
    assert en.angle_energy(tx, ty[None], mask)[0] == pytest.approx(0.25 / 10, rel=1e-12)
    mask[6] = 0.0
    assert en.angle_energy(tx, ty[None], mask)[0] == 0.0


def test_contact_distances():
    sd = np.array([[0.01, -0.01, -0.004, 0.0399, 0.04, 0.05]])
    # < d_max: |sd + 0.004|; >= d_max: ω_cost · d_max = 2 · 0.04 = 0.08
    expect = [[0.014, 0.006, 0.0, 0.0439, 0.08, 0.08]]
    np.testing.assert_allclose(en.contact_distances(sd, W), expect, atol=1e-15)


def test_task_energy_limits():
    far = np.full((1, 6), 0.5)
    assert en.task_energy(far, W)[0] == pytest.approx(1.0, abs=1e-15)  # every d_i/(ω_cost d_max) = 1
    grip = np.full((1, 6), -0.004)
    assert en.task_energy(grip, W)[0] == pytest.approx(0.0, abs=1e-15)


# mixed E_task case, by hand (w_palm 3, w_ee 1, ω_cost·d_max = 0.08):
#   point   sd      d_i      d_i/0.08   squared   weight
#   palm    0.0     0.004    0.05       0.0025    3   -> 0.0075
#   thumb  -0.004   0.0      0          0         1
#   index   0.05    0.08     1          1         1   -> 1
#   middle  0.036   0.04     0.5        0.25      1   -> 0.25
#   ring   -0.004   0.0      0          0         1
#   pinky   0.1     0.08     1          1         1   -> 1
#   E_task = (0.0075 + 1 + 0.25 + 1) / (5·1 + 3) = 2.2575 / 8 = 0.2821875
MIXED_SD = np.array([0.0, -0.004, 0.05, 0.036, -0.004, 0.1])


def test_task_energy_mixed_by_hand():
    assert en.task_energy(MIXED_SD[None], W)[0] == pytest.approx(0.2821875, rel=1e-12)


def test_task_energy_point_mask():
    # no pinky on the model: weights (3,1,1,1,1,0), sum 7 -> (0.0075 + 1 + 0.25) / 7
    mask = np.array([1, 1, 1, 1, 1, 0.0])
    assert en.task_energy(MIXED_SD[None], W, mask)[0] == pytest.approx(1.2575 / 7, rel=1e-12)


def test_task_energy_batch():
    sd = np.stack([MIXED_SD, np.full(6, 1.0), np.full(6, -0.004), MIXED_SD])
    np.testing.assert_allclose(en.task_energy(sd, W), [0.2821875, 1.0, 0.0, 0.2821875], rtol=1e-12, atol=1e-15)


def test_fitness_combines_with_paper_weights():
    xp, y = two_joint_case()
    theta_y = sk.joint_angles(y)
    theta_x = theta_y.copy()
    theta_x[2] += np.pi / 2  # E_a = 0.25 / 15
    e_p, e_a, e_task = EP_TWO_JOINT, 0.25 / 15, 0.2821875
    # E = 0.2 · (0.5 E_p + 0.5 E_a) + 0.8 E_task
    #   = 0.2 · (0.5 · 3.6184e-4 + 0.5 · 0.016667) + 0.8 · 0.2821875 = 0.0017028 + 0.22575 = 0.2274528
    expect = 0.2 * (0.5 * e_p + 0.5 * e_a) + 0.8 * e_task
    assert expect == pytest.approx(0.2274528, abs=1e-7)
    f = en.fitness(xp, theta_x, y[None], MIXED_SD[None], W)
    assert f.shape == (1,)
    assert f[0] == pytest.approx(expect, rel=1e-9)


def test_fitness_pose_only_and_batch():
    xp, y = two_joint_case()
    theta_x = sk.joint_angles(xp)
    n = 5
    ys = np.repeat(y[None], n, axis=0)
    ys[0] = xp  # particle 0 matches x' exactly
    sd = np.full((n, 6), -0.004)  # all points in the grip optimum: E_task = 0
    f = en.fitness(xp, theta_x, ys, sd, W)
    assert f.shape == (n,)
    assert f[0] == pytest.approx(0.0, abs=1e-15)
    e_a = en.angle_energy(theta_x, sk.joint_angles(y)[None])[0]
    assert e_a > 0.0
    np.testing.assert_allclose(f[1:], 0.2 * (0.5 * EP_TWO_JOINT + 0.5 * e_a), rtol=1e-9)
    # ω_task = 0: the task term is ignored even for far points
    w0 = EnergyWeights(w_task=0.0)
    np.testing.assert_allclose(en.fitness(xp, theta_x, ys, np.full((n, 6), 9.0), w0), f, rtol=1e-12)


# --- object_distance ---------------------------------------------------------------------------

I3 = np.eye(3)


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@pytest.mark.parametrize(
    "shape,size,point,expect",
    [
        # sphere r 3.5 cm at (0, 0, 0.035)
        ("sphere", [0.035], [0.0, 0.0, 0.1], 0.1 - 0.035 - 0.035),
        ("sphere", [0.035], [0.0, 0.0, 0.035], -0.035),
        ("sphere", [0.035], [0.035, 0.0, 0.035], 0.0),
        ("sphere", [0.035], [0.03, 0.04, 0.035], 0.05 - 0.035),
        # box half-extents (2, 3, 4) cm
        ("box", [0.02, 0.03, 0.04], [0.05, 0.0, 0.035], 0.03),
        ("box", [0.02, 0.03, 0.04], [0.05, 0.07, 0.035], 0.05),  # edge: |(0.03, 0.04)|
        ("box", [0.02, 0.03, 0.04], [0.05, 0.07, 0.115], np.sqrt(0.03**2 + 0.04**2 + 0.04**2)),  # corner
        ("box", [0.02, 0.03, 0.04], [0.01, 0.0, 0.035], -0.01),  # inside: nearest face x
        ("box", [0.02, 0.03, 0.04], [0.0, 0.0, 0.07], -0.005),  # inside: nearest face +z
        ("box", [0.02, 0.03, 0.04], [0.02, 0.01, 0.035], 0.0),  # on the face
        # cylinder r 3 cm, half-height 5 cm
        ("cylinder", [0.03, 0.05], [0.05, 0.0, 0.035], 0.02),
        ("cylinder", [0.03, 0.05], [0.0, 0.0, 0.115], 0.03),
        ("cylinder", [0.03, 0.05], [0.0, 0.05, 0.115], np.sqrt(0.02**2 + 0.03**2)),  # beyond the rim
        ("cylinder", [0.03, 0.05], [0.01, 0.0, 0.035], -0.02),
        ("cylinder", [0.03, 0.05], [0.0, 0.0, 0.08], -0.005),
        ("cylinder", [0.03, 0.05], [0.0, 0.03, 0.0], 0.0),
        # capsule r 2 cm, half-height 5 cm
        ("capsule", [0.02, 0.05], [0.05, 0.0, 0.035], 0.03),
        ("capsule", [0.02, 0.05], [0.0, 0.0, 0.135], 0.03),
        ("capsule", [0.02, 0.05], [0.03, 0.0, 0.125], 0.03),  # |(0.03, 0.04)| - 0.02 from the end cap
        ("capsule", [0.02, 0.05], [0.0, 0.0, 0.035], -0.02),
        ("capsule", [0.02, 0.05], [0.0, 0.0, 0.105], 0.0),  # on the cap's pole
    ],
)
def test_signed_distance_axis_aligned(shape, size, point, expect):
    pos = np.array([0.0, 0.0, 0.035])
    d = signed_distance(np.array([point]), shape, np.array(size), pos, I3)
    assert d.shape == (1,)
    assert d[0] == pytest.approx(expect, abs=1e-12)


def test_signed_distance_rotated_box():
    size = np.array([0.02, 0.03, 0.04])
    pos = np.array([0.1, 0.2, 0.3])
    r = rot_z(np.pi / 2)  # local x -> world y, local y -> world -x: world extents (3, 2, 4) cm
    pts = pos + np.array([[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.05]])
    np.testing.assert_allclose(signed_distance(pts, "box", size, pos, r), [0.02, 0.03, 0.01], atol=1e-12)
    np.testing.assert_allclose(signed_distance(pts, "box", size, pos, I3), [0.03, 0.02, 0.01], atol=1e-12)
    # a 2 cm cube turned 45° about z: along world x the nearest feature is the vertical edge at 2√2 cm
    cube = np.array([0.02, 0.02, 0.02])
    d = signed_distance(np.array([[0.05, 0.0, 0.0]]), "box", cube, np.zeros(3), rot_z(np.pi / 4))
    assert d[0] == pytest.approx(0.05 - 0.02 * np.sqrt(2), abs=1e-12)


def test_signed_distance_rotated_cylinder():
    # lying along world x (local z -> world x by a 90° turn about y)
    r = rot_y(np.pi / 2)
    size = np.array([0.03, 0.05])
    pts = np.array([[0.08, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.04]])
    np.testing.assert_allclose(signed_distance(pts, "cylinder", size, np.zeros(3), r), [0.03, 0.02, 0.01], atol=1e-12)


def test_signed_distance_batched_pose():
    rng = np.random.default_rng(0)
    n, k = 4, 6
    pts = rng.uniform(-0.1, 0.1, (n, k, 3))
    pos = rng.uniform(-0.05, 0.05, (n, 3))
    rots = np.stack([rot_z(a) @ rot_y(b) for a, b in rng.uniform(-2, 2, (n, 2))])
    for shape, size in [
        ("sphere", [0.03]),
        ("box", [0.02, 0.03, 0.04]),
        ("cylinder", [0.03, 0.05]),
        ("capsule", [0.02, 0.05]),
    ]:
        size = np.array(size)
        batched = signed_distance(pts, shape, size, pos, rots)
        assert batched.shape == (n, k)
        for i in range(n):
            np.testing.assert_allclose(batched[i], signed_distance(pts[i], shape, size, pos[i], rots[i]), atol=1e-15)
    # the rotation matters for a box
    assert not np.allclose(
        signed_distance(pts, "box", np.array([0.02, 0.03, 0.04]), pos, rots),
        signed_distance(pts, "box", np.array([0.02, 0.03, 0.04]), pos, np.broadcast_to(I3, rots.shape)),
    )


def test_signed_distance_unknown_shape():
    with pytest.raises(ValueError):
        signed_distance(np.zeros((1, 3)), "torus", np.array([0.1]), np.zeros(3), I3)


GEOM_XML = """<mujoco><worldbody>
  <body pos="0.01 0.02 0.03" quat="0.9 0.2 -0.3 0.25"><geom type="{shape}" size="{size}"/></body>
  <body mocap="true"><geom type="sphere" size="1e-6"/></body>
</worldbody></mujoco>"""


@pytest.mark.parametrize(
    "shape,size",
    [("sphere", [0.035]), ("box", [0.02, 0.03, 0.04]), ("cylinder", [0.03, 0.05]), ("capsule", [0.02, 0.05])],
)
def test_signed_distance_agrees_with_mujoco(shape, size):
    """Oracle: MuJoCo's mj_geomDistance between the rotated object and a 1 µm sphere at each point
    (negative = penetration depth), inside and outside."""
    m = mujoco.MjModel.from_xml_string(GEOM_XML.format(shape=shape, size=" ".join(map(str, size))))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    pos, rot = d.geom_xpos[0].copy(), d.geom_xmat[0].reshape(3, 3).copy()
    pts = pos + np.random.default_rng(0).uniform(-0.04, 0.04, (60, 3))
    ours = signed_distance(pts, shape, np.array(size), pos, rot)
    ref = np.empty(len(pts))
    for i, p in enumerate(pts):
        d.mocap_pos[0] = p
        mujoco.mj_kinematics(m, d)
        ref[i] = mujoco.mj_geomDistance(m, d, 0, 1, 1.0, None) + 1e-6
    assert (ref < 0).sum() >= 5 and (ref > 0).sum() >= 5  # both sides sampled
    np.testing.assert_allclose(ours, ref, atol=1e-9)
