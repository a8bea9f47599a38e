"""The independent human hand (hand_pose_estimator.operator.human_hand) and its free-motion sequences."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hand_pose_estimator.operator import human_hand as hh
from hand_pose_estimator.operator.free_motion import (
    OPPOSITION_GAP,
    SEQUENCE_NAMES,
    free_motion_sequences,
    opposition,
    relaxed,
)
from hand_retarget_ros.bags.read import read_skeleton_bag
from hand_retarget_ros.episodes.fidelity import fidelity, flexion_angles
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model import skeleton as sk


@pytest.fixture(scope="module")
def seqs():
    return free_motion_sequences(30.0, seed=3)


def test_rest_pose_in_the_default_scene():
    kp = hh.HumanHand().keypoints(hh.HandPose(np.zeros(hh.N_DOF)))
    assert kp.shape == (21, 3)
    assert np.allclose(kp[0], hh.DEFAULT_WRIST_POS)
    assert kp[12, 1] - kp[0, 1] > 0.15  # fingers along +y
    assert kp[4, 0] < kp[8, 0] < kp[20, 0]  # thumb towards -x, little finger towards +x (right hand, palm down)
    fist = hh.HumanHand().keypoints(hh.HandPose.from_dict({"index_mcp_flex": 90}))
    assert fist[8, 2] < kp[8, 2] - 0.03  # flexion goes palmar (-z, palm down)


def test_batch_matches_single_and_wrist_transform():
    h = hh.HumanHand()
    rng = np.random.default_rng(0)
    q = rng.uniform(hh.ROM_LOWER, hh.ROM_UPPER, (4, hh.N_DOF))
    rv = rng.normal(0, 0.5, (4, 3))
    pos = rng.normal(0, 0.1, (4, 3))
    batch = h.keypoints(hh.HandPose(q, pos, rv))
    for i in range(4):
        assert np.allclose(batch[i], h.keypoints(hh.HandPose(q[i], pos[i], rv[i])))
    # the wrist is a rigid transform: bone lengths and flexion angles do not change
    local = h.keypoints(hh.HandPose(q))
    assert np.allclose(sk.bone_lengths(batch), sk.bone_lengths(local))
    assert np.allclose(flexion_angles(batch), flexion_angles(local))


def test_sequences_stay_in_rom_and_cover_it(seqs):
    assert [s.name for s in seqs] == list(SEQUENCE_NAMES)
    for s in seqs:
        assert s.keypoints.shape == (len(s.joints), 21, 3) and np.isfinite(s.keypoints).all()
        assert (s.joints >= hh.ROM_LOWER - 1e-9).all() and (s.joints <= hh.ROM_UPPER + 1e-9).all(), s.name
    flex = next(s for s in seqs if s.name == "finger_flexion").joints
    for f in hh.FINGER_NAMES:  # each finger reaches full curl
        assert flex[:, hh.JOINT_INDEX[f"{f}_pip"]].max() == pytest.approx(hh.ROM_UPPER[hh.JOINT_INDEX[f"{f}_pip"]])
    free = next(s for s in seqs if s.name == "free").joints
    assert (free.max(0) - free.min(0) > np.radians(5)).all()  # the random mix moves every joint


@pytest.mark.parametrize("seed", [0, 1])
def test_opposition_reaches_each_fingertip(seed):
    h = hh.HumanHand(hh.HandShape.random(np.random.default_rng(seed)))
    for fi, f in enumerate(hh.FINGER_NAMES):
        q = opposition(h, f)
        assert (q >= hh.ROM_LOWER - 1e-9).all() and (q <= hh.ROM_UPPER + 1e-9).all()
        kp = h.keypoints(hh.HandPose(q))
        d = np.linalg.norm(kp[4] - kp[8 + 4 * fi])
        assert d < 0.015, (f, d)
        assert d >= OPPOSITION_GAP - 1e-3
    rest = h.keypoints(hh.HandPose(relaxed()))
    assert np.linalg.norm(rest[4] - rest[20]) > 0.05  # relaxed: the thumb is far from the little finger


def test_shape_changes_lengths_not_angles():
    rng = np.random.default_rng(5)
    q = hh.clip_to_rom(rng.uniform(hh.ROM_LOWER, hh.ROM_UPPER, (6, hh.N_DOF)))
    a = hh.HumanHand(hh.HandShape())
    b = hh.HumanHand(hh.HandShape.random(np.random.default_rng(1)))
    ka, kb = a.keypoints(hh.HandPose(q)), b.keypoints(hh.HandPose(q))
    la, lb = sk.bone_lengths(ka[0]), sk.bone_lengths(kb[0])
    assert np.abs(la / lb - 1).max() > 0.03
    assert np.allclose(flexion_angles(ka), flexion_angles(kb), atol=1e-9)


def test_subjects_differ_and_are_seeded():
    a, b = free_motion_sequences(30.0, seed=0, names=("free",)), free_motion_sequences(30.0, seed=0, names=("free",))
    c = free_motion_sequences(30.0, seed=1, names=("free",))
    assert np.array_equal(a[0].keypoints, b[0].keypoints)
    assert a[0].shape.scale != c[0].shape.scale


def test_synth_free_motion_bag_replays_through_ik(tmp_path):
    """`hand-retarget synth --motion free` (a real process) writes the ground truth and the noisy skeleton; the
    noise-free skeleton equals the ground truth and the IK replay follows the fingers."""
    clean, noisy = tmp_path / "clean.mcap", tmp_path / "noisy.mcap"
    for bag, noise in ((clean, "none"), (noisy, "hpe")):
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "hand_retarget_ros.cli",
                "synth",
                str(bag),
                "--motion",
                "free",
                "--rate",
                "15",
                "--sequences",
                "finger_flexion",
                "--noise",
                noise,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
    a, g = read_skeleton_bag(clean), read_skeleton_bag(clean, "/hand_pose/skeleton_gt")
    assert len(a.frames) == len(g.frames) > 30
    assert all(np.array_equal(x.joints, y.joints) for x, y in zip(a.frames, g.frames, strict=True))
    n = read_skeleton_bag(noisy)
    moved = [np.abs(x.joints - y.joints).max() for x, y in zip(n.frames, g.frames, strict=True) if x.joints is not None]
    assert 0.001 < np.median(moved) < 0.1  # noisy, but a hand
    out = tmp_path / "ik.mcap"
    replay_bag(clean, out, ReplayOptions(retarget=RetargetConfig(method="ik"), progress=False))
    model = read_skeleton_bag(out, "/hand_model/keypoints")  # world frame; flexion angles are frame-free
    rep = fidelity(np.array([f.joints for f in g.frames]), np.array([f.joints for f in model.frames]))
    assert rep.mean_error_deg < 15 and rep.finger_corr[1] > 0.8  # the index curl is followed
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "hand_retarget_ros.cli",
            "synth",
            str(tmp_path / "x.mcap"),
            "--motion",
            "free",
            "--sequences",
            "juggling",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "unknown juggling" in bad.stderr and "Traceback" not in bad.stderr
