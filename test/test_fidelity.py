"""Flexion angles and the fidelity report (hand_retarget_ros.episodes.fidelity)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hand_retarget_ros.episodes.fidelity import FidelityReport, angle_mask, fidelity, flexion_angles
from hand_retarget_ros.model import skeleton as sk


def straight_hand() -> np.ndarray:
    """Every finger a straight line out of the wrist (all flexion angles 0)."""
    kp = np.zeros((21, 3))
    for f, joints in enumerate(sk.FINGER_JOINTS):
        d = np.array([np.sin(0.3 * (f - 2)), np.cos(0.3 * (f - 2)), 0.0])
        for k, j in enumerate(joints):
            kp[j] = d * 0.03 * (k + 1)
    return kp


def bent_index(theta: float) -> np.ndarray:
    """The straight hand with the index bent by ``theta`` at its PIP (keypoint 6), in the x-z plane."""
    kp = straight_hand()
    pip = kp[6]
    d = kp[7] - pip
    axis = np.cross(d, [0.0, 0.0, 1.0])
    rot = Rotation.from_rotvec(theta * axis / np.linalg.norm(axis)).as_matrix()  # about a line normal to the bone
    kp[7:9] = pip + (kp[7:9] - pip) @ rot.T
    assert np.isclose(np.linalg.norm(kp[7] - pip), np.linalg.norm(d))
    return kp


def test_straight_is_zero_and_right_angle_is_half_pi():
    assert np.allclose(flexion_angles(straight_hand()), 0.0, atol=1e-9)
    a = flexion_angles(bent_index(np.pi / 2))
    assert a.shape == (15,)
    assert np.isclose(a[4], np.pi / 2)  # index's second angle: at keypoint 6
    assert np.allclose(np.delete(a, 4), 0.0, atol=1e-9)


def test_batch_shape_and_size_invariance():
    kp = np.stack([bent_index(t) for t in np.linspace(0, 1.5, 7)])
    a = flexion_angles(kp)
    assert a.shape == (7, 15)
    assert np.allclose(flexion_angles(2.5 * kp + [1.0, -2.0, 3.0]), a)
    with pytest.raises(ValueError):
        flexion_angles(np.zeros((20, 3)))


def moving(n: int = 40) -> np.ndarray:
    return np.stack([bent_index(t) for t in 1.2 * np.sin(np.linspace(0, np.pi, n))])


def test_identical_input_is_perfect():
    x = moving()
    r = fidelity(x, x)
    assert isinstance(r, FidelityReport)
    assert r.mean_error_deg == pytest.approx(0.0, abs=1e-9)
    assert r.per_angle_corr[4] == pytest.approx(1.0)
    assert r.finger_corr[1] == pytest.approx(1.0)  # index: its one moving angle
    assert np.isnan(r.finger_corr[0])  # thumb does not move: nothing to correlate
    assert r.n_frames == len(x)


def test_hold_still_baseline_and_frozen_model():
    x = moving()
    r = fidelity(x, x)
    assert r.hold_still_deg > 1.0  # the input moves: holding its first pose is wrong
    frozen = np.repeat(x[:1], len(x), 0)
    rf = fidelity(x, frozen)
    assert rf.mean_error_deg == pytest.approx(rf.hold_still_deg)
    assert rf.per_angle_corr[4] == 0.0  # a model that does not move follows nothing
    anti = np.stack([bent_index(t) for t in 1.2 - 1.2 * np.sin(np.linspace(0, np.pi, 40))])
    assert fidelity(x, anti).per_angle_corr[4] == pytest.approx(-1.0)


def test_mask_leaves_out_missing_keypoints():
    x = moving()
    y = x.copy()
    y[:, 17:] = np.random.default_rng(0).normal(0, 0.05, (len(y), 4, 3))  # a four-fingered model: garbage there
    mask = np.ones(21, bool)
    mask[17:] = False
    assert angle_mask(mask).sum() == 12
    r = fidelity(x, y, mask)
    assert np.isnan(r.per_angle_error_deg[12:]).all() and np.isnan(r.finger_corr[4])
    assert r.mean_error_deg == pytest.approx(0.0, abs=1e-9)
    assert fidelity(x, y).mean_error_deg > 1.0  # without the mask the garbage counts
