"""Tests of hand_retarget_ros.method.ik: FK -> IK round trips on our hand, warm starts, eq. 7 scaling."""

from __future__ import annotations

import numpy as np
import pytest

from hand_retarget_ros.method.ik import IKConfig, IKSolver, euler_zyx_to_matrix, matrix_to_euler_zyx
from hand_retarget_ros.model import skeleton as sk

TOL = 0.003  # m, max over the 21 keypoints


def max_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=-1).max())


def in_limits(hand, q: np.ndarray) -> bool:
    return bool((q >= hand.lower - 1e-12).all() and (q <= hand.upper + 1e-12).all())


@pytest.mark.parametrize("seed", range(8))
def test_round_trip_random_poses(hand, fk, random_actions, seed):
    q = random_actions(np.random.default_rng(seed))
    x, _ = fk(q)
    ik = IKSolver(hand)
    r = ik.solve(x)
    assert r.scale == pytest.approx(1.0, abs=1e-9)  # the model's own keypoints
    assert max_err(r.keypoints, x) < TOL
    assert in_limits(hand, r.actions)
    assert r.actions.shape == (29,)
    # the reported keypoints are the FK of the reported actions, and error is their weighted RMS
    np.testing.assert_allclose(fk(r.actions)[0], r.keypoints, atol=1e-12)
    w = hand.joint_weights
    assert r.error == pytest.approx(np.sqrt(((r.x_prime - r.keypoints) ** 2).sum(-1) @ w / w.sum()), rel=1e-9)
    assert r.error < TOL


def test_round_trip_recovers_finger_joints(hand, fk, random_actions):
    """Fingers: the keypoints pin the finger joints down (the thumb's two CMC axes too)."""
    q = random_actions(np.random.default_rng(42))
    r = IKSolver(hand).solve(fk(q)[0])
    finger = np.array(
        [n.split("_")[0] in ("index", "middle", "ring", "pinky") and not n.endswith("ABD") for n in hand.actuator_names]
    )
    np.testing.assert_allclose(r.actions[finger], q[finger], atol=0.02)


def test_warm_start_smooth_sequence(hand, fk, random_actions):
    rng = np.random.default_rng(7)
    qa, qb = random_actions(rng), random_actions(rng)
    ik = IKSolver(hand)
    cfg = ik.cfg
    wrist_steps = []
    prev_wrist = None
    for k in range(20):
        q = qa + (qb - qa) * k / 19
        x, _ = fk(q)
        r = ik.solve(x)
        assert max_err(r.keypoints, x) < TOL, f"frame {k}"
        assert in_limits(hand, r.actions)
        if k > 0:
            assert r.iterations <= cfg.iterations, f"frame {k} was not warm-started"
            wrist_steps.append(np.linalg.norm(x[0] - prev_wrist))
        prev_wrist = x[0]
    assert max(wrist_steps) < cfg.jump_threshold  # the sequence really was smooth


def test_jump_triggers_cold_start(hand, fk, random_actions):
    rng = np.random.default_rng(8)
    qa = random_actions(rng)
    ik = IKSolver(hand, IKConfig(iterations=1))
    ik.solve(fk(qa)[0])
    qb = random_actions(rng)  # another pose (fingers too: the palm alignment alone doesn't solve it) ...
    qb[hand.base_idx["base_z"]] = qa[hand.base_idx["base_z"]] + 0.1  # ... 10 cm higher: > jump_threshold
    xb, _ = fk(qb)
    assert np.linalg.norm(xb[0] - fk(qa)[0][0]) > ik.cfg.jump_threshold
    r = ik.solve(xb)
    assert r.iterations > 1  # one warm iteration would have been the limit
    assert max_err(r.keypoints, xb) < TOL


def test_reset_forgets_previous_frame(hand, fk, random_actions):
    q = random_actions(np.random.default_rng(9))
    x, _ = fk(q)
    ik = IKSolver(hand)
    a = ik.solve(x)
    ik.reset()
    assert ik.prev is None
    b = ik.solve(x)
    np.testing.assert_array_equal(a.actions, b.actions)  # both cold from neutral: identical
    assert a.iterations == b.iterations


def test_scaled_skeleton(hand, fk, random_actions):
    q = random_actions(np.random.default_rng(10))
    x, _ = fk(q)
    big = sk.rescale(x, 1.1)  # ×1.1 about the wrist
    r = IKSolver(hand).solve(big)
    assert r.scale == pytest.approx(1 / 1.1, abs=1e-9)
    np.testing.assert_allclose(r.x_prime, x, atol=1e-12)  # rescaling about the wrist undoes it
    assert max_err(r.keypoints, x) < TOL
    assert in_limits(hand, r.actions)


def test_scaled_and_moved_skeleton(hand, fk, random_actions):
    """Scaled ×1.1 about a point 30 cm away: s is still 1/1.1, x' is the hand moved by the wrist offset."""
    q = random_actions(np.random.default_rng(11))
    x, _ = fk(q)
    c = x[0] + np.array([0.0, 0.0, 0.3])
    big = c + 1.1 * (x - c)  # wrist moves by 0.1 · (x0 - c) = 3 cm down
    r = IKSolver(hand).solve(big)
    assert r.scale == pytest.approx(1 / 1.1, abs=1e-9)
    np.testing.assert_allclose(r.x_prime[0], big[0])
    target = x + (big[0] - x[0])
    np.testing.assert_allclose(r.x_prime, target, atol=1e-12)
    assert max_err(r.keypoints, target) < TOL


def test_euler_zyx_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform([-np.pi, -1.4, -np.pi], [np.pi, 1.4, np.pi])
        r = euler_zyx_to_matrix(a)
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(matrix_to_euler_zyx(r), a, atol=1e-9)
    # Rz(90°): x -> y
    np.testing.assert_allclose(euler_zyx_to_matrix(np.array([np.pi / 2, 0, 0])) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_round_trip_straight_adducted_flexed_thumb(hand, fk):
    """Thumb straight (PIP = DIP = 0), ABD 0 and moved towards the index at the CMC (thumb_MCP 0.5), everything
    else neutral.  With thumb_MCP's old axis (in the plane of the ABD axis and the metacarpal) the MCP = 0
    edge was a fold of the (ABD, MCP) -> thumb-direction map: warm-started DLS from the neutral pose crossed it
    onto the mirror branch and stalled there with ~10 mm error.  Both CMC axes are now perpendicular to the
    metacarpal, so a cold start and smooth warm-started tracking both reach it."""
    q = hand.neutral_actions.copy()
    q[hand.actuator_names.index("thumb_ABD")] = 0.0
    q[hand.actuator_names.index("thumb_MCP")] = 0.5
    x, _ = fk(q)
    assert max_err(IKSolver(hand).solve(x).keypoints, x) < TOL, "cold start"
    ik = IKSolver(hand)
    for k in range(21):  # smooth approach from neutral
        r = ik.solve(fk(hand.neutral_actions + (q - hand.neutral_actions) * k / 20)[0])
        assert max_err(r.keypoints, r.x_prime) < TOL, f"warm tracking, frame {k}"


def test_bounded_step_holds_the_joints_a_step_pushes_past_their_limits(hand):
    """IKSolver._bounded_step: a joint at its upper limit that the full step pushes further up, and one at its lower
    limit pushed further down, are held (step 0); the others get the exact step of the reduced normal equations;
    a joint at a limit that the step moves back inside keeps its share."""
    ik = IKSolver(hand)
    n = hand.n_act
    rng = np.random.default_rng(3)
    a = rng.normal(size=(n, n))
    H = a @ a.T + n * np.eye(n)
    q = 0.5 * (hand.lower + hand.upper)
    q[7], q[12], q[20] = hand.upper[7], hand.lower[12], hand.upper[20]
    g = rng.normal(size=n)
    full = np.linalg.solve(H, g)
    g += H[:, 7] * (1.0 - full[7]) + H[:, 12] * (-1.0 - full[12]) + H[:, 20] * (-1.0 - full[20])
    full = np.linalg.solve(H, g)  # pushes 7 up (out), 12 down (out), 20 down (in)
    assert full[7] > 0 and full[12] < 0 and full[20] < 0
    dq = ik._bounded_step(H, g, q, full)
    assert dq[7] == 0.0 and dq[12] == 0.0
    free = np.ones(n, bool)
    free[[7, 12]] = False
    for _ in range(3):  # the reduced step may push another joint out: then it is held too
        ref = np.zeros(n)
        ref[free] = np.linalg.solve(H[np.ix_(free, free)], g[free])
        out = free & (((q <= hand.lower) & (ref < 0)) | ((q >= hand.upper) & (ref > 0)))
        if not out.any():
            break
        free &= ~out
    np.testing.assert_allclose(dq, ref, atol=1e-10)
    assert dq[20] < 0  # moved back inside: not held


def test_bounded_step_with_every_joint_held_is_no_step(hand):
    """A hand resting on its limits (every joint at one, the step pushing each further out: a fixed-base Allegro's
    fingers at rest) gets a zero step, not a failed solve of an empty system."""
    ik = IKSolver(hand)
    q = hand.lower.copy()
    dq = ik._bounded_step(np.eye(hand.n_act), -np.ones(hand.n_act), q, -np.ones(hand.n_act))
    np.testing.assert_array_equal(dq, np.zeros(hand.n_act))
