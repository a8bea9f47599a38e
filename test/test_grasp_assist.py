"""The grasp assists of issue 10 (docs/retargeting.md "Grasps under noise"): contact groups and the held
test, the held object carried with the palm in the kinematic evaluation, the grasp latch, the physics check,
and the end-to-end promise on synthetic operators: a right grasp stays right, a noisy one is rescued."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hand_pose_estimator.noise_registry import make_noise
from hand_pose_estimator.operator.grasp_plan import GraspPlanner
from hand_pose_estimator.operator.synth_bag import synthesize, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.config import DEFAULT_HAND, load_scene
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.particles import KinematicEvaluator, PhysicsEvaluator
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter, StepResult
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.held_object import ContactGroups, GraspLatch, is_held
from hand_retarget_ros.model.sim import Simulator

SETUP = load_scene()


@pytest.fixture(scope="module")
def hand() -> HandModel:
    return HandModel(DEFAULT_HAND, SETUP.scene)


@pytest.fixture
def grip(hand):
    """A full state with the hand closed on the object at its planned grasp (kinematically placed)."""
    sim = Simulator(hand, RetargetConfig().weights)
    pos = SETUP.scene.object_pos().copy()
    quat = np.asarray(SETUP.scene.object.quat, float)
    grasp = GraspPlanner(hand).plan(pos, quat, 0.0)
    sim.reset(pos, quat, actions=grasp)
    return sim, grasp


def test_contact_groups_see_a_grip_and_an_open_hand(hand, grip):
    sim, grasp = grip
    groups = ContactGroups(hand)
    d = sim.data
    mujoco.mj_forward(hand.model, d)
    touching = groups.in_contact(d)
    assert touching[1] and touching[2:].any(), touching  # thumb and a finger: opposition
    assert is_held(touching)
    lifted = grasp.copy()
    lifted[hand.base_idx["base_z"]] += 0.15
    hand.set_actions_qpos(d.qpos, lifted)
    mujoco.mj_forward(hand.model, d)
    assert not groups.in_contact(d).any()
    assert not is_held(np.array([False, True, False, False, False, False]))  # the thumb alone is no grip


def test_held_object_moves_with_the_palm_in_the_kinematic_evaluation(hand, grip):
    sim, grasp = grip
    state = sim.get_state()
    up = np.stack([grasp, grasp])
    up[1, hand.base_idx["base_z"]] += 0.05
    carried = KinematicEvaluator(hand, carry_held=True)
    carried.set_state(state)
    assert carried.held
    _, sd = carried.evaluate(up)
    np.testing.assert_allclose(sd[1], sd[0], atol=1e-9)  # lifting the hand keeps the grip's distances
    plain = KinematicEvaluator(hand, carry_held=False)
    plain.set_state(state)
    _, sd_plain = plain.evaluate(up)
    np.testing.assert_allclose(sd_plain[0], sd[0], atol=1e-9)
    assert sd_plain[1, 0] - sd_plain[0, 0] > 0.04  # the resting object stays behind: the palm leaves it


def test_grasp_latch_holds_through_glitches_and_lets_go_on_a_deliberate_release():
    latch = GraspLatch(release_distance=0.06, release_frames=3)
    grip = np.array([True, True, True, False, False, False])
    none = np.zeros(6, bool)
    near, far = np.full(6, 0.01), np.full(6, 0.2)
    mask = np.ones(5)
    assert not latch.update(none, near, mask)
    assert latch.update(grip, near, mask)
    assert latch.update(grip, far, mask)  # two frames of an open skeleton: a glitch, keep the grip
    assert latch.update(grip, far, mask)
    assert not latch.update(grip, far, mask)  # the third: released
    assert latch.update(grip, near, mask)  # closing again re-latches
    assert not latch.update(none, near, mask)  # nothing touches: the object is gone


def test_physics_check_returns_a_candidate_no_worse_than_ik_after_the_rollout(hand, grip):
    sim, grasp = grip
    cfg = RetargetConfig(verify_horizon=0.05)
    rt = Retargeter(hand, cfg)
    x = hand.keypoints(sim.data)  # the model's own keypoints: IK lands on the grasp
    target = rt.prepare(x)
    res = rt.refine(target, sim.get_state())
    e, _ = rt.verify_scores(target, sim.get_state(), np.stack([hand.clip(target.center), res.actions]))
    assert e[1] <= e[0] + 1e-12
    rt.close()


def test_physics_check_runs_only_while_the_hand_is_near_the_object(hand, grip):
    """verify_margin: beyond it no candidate reaches the object within the horizon, and the check is skipped."""
    sim, grasp = grip
    far = grasp.copy()
    far[hand.base_idx["base_z"]] += 0.3
    for actions, checked in ((grasp, True), (far, False)):
        sim.reset(SETUP.scene.object_pos(), SETUP.scene.object.quat, actions=actions)
        skeleton = hand.keypoints(sim.data)
        counts = []
        for horizon in (0.0, 0.05):
            rt = Retargeter(hand, RetargetConfig(verify_horizon=horizon))
            counts.append(rt.refine(rt.prepare(skeleton), sim.get_state()).evaluations)
            rt.close()
        assert (counts[1] > counts[0]) == checked, (checked, counts)


def test_physics_check_simulates_each_distinct_candidate_once(hand, grip):
    """Identical candidates (a gated swarm returns the IK actions; an unchanged previous answer) share one rollout."""
    sim, grasp = grip
    sim.reset(SETUP.scene.object_pos(), SETUP.scene.object.quat, actions=grasp)
    rt = Retargeter(hand, RetargetConfig())
    target = rt.prepare(hand.keypoints(sim.data))
    ik = hand.clip(target.center)
    for last, rollouts in ((ik, 1), (ik + 0.01, 3)):  # 3: IK = the optimum, the previous, its grip on the IK arm
        rt.last = hand.clip(last)
        res = StepResult(ik.copy(), target.ik_actions, target.scale, target.ik_error)
        rt._verify(res, target, sim.get_state(), None)
        assert res.evaluations == rollouts, (rollouts, res.evaluations)
    rt.close()


def test_object_disturbance_counts_only_the_object_escaping_the_hand(hand, grip):
    """The physics check's disturbance (PhysicsEvaluator.object_disturbance): a held grip and a lift that
    carries the object score ~0; a ball rolling away from the palm scores how far it got, one rolling
    towards it 0."""
    sim, grasp = grip
    check = PhysicsEvaluator(hand, 0.1, 1, 0.004)
    lifted = grasp.copy()
    lifted[hand.base_idx["base_z"]] += 0.05
    check.set_state(sim.get_state())
    a = hand.object_qposadr
    rose = check.raw_rollout(lifted[None])[0, 1 + a + 2] - sim.object_pose()[0][2]
    check.evaluate(np.stack([grasp, lifted]))
    moved = check.object_disturbance(2)
    assert rose > 0.01, rose  # the lift carried the object up ...
    # ... and neither counts as disturbing it beyond the few mm a kinematically placed grip settles by
    assert moved.max() < 0.006 and moved[1] < 0.15 * rose, (moved, rose)
    above = grasp.copy()
    above[hand.base_idx["base_z"]] += 0.12  # the hand lifted clear of the ball: nothing touches it
    dof = hand.model.jnt_dofadr[hand.model.body_jntadr[hand.object_body]]
    scores = {}
    for sign in (1.0, -1.0):
        sim.reset(SETUP.scene.object_pos(), SETUP.scene.object.quat, actions=above)
        palm, o0 = hand.task_points(sim.data)[0], sim.object_pose()[0]
        away = (o0 - palm)[:2] / np.linalg.norm((o0 - palm)[:2])
        sim.data.qvel[dof : dof + 2] = sign * 0.4 * away  # 0.4 m/s, from or towards the palm
        check.set_state(sim.get_state())
        o1 = check.raw_rollout(above[None])[0, 1 + a : 1 + a + 3]
        check.evaluate(above[None])
        growth = np.linalg.norm(o1 - palm) - np.linalg.norm(o0 - palm)  # the held hand's palm stays put
        scores[sign] = (check.object_disturbance(1)[0], growth, np.linalg.norm(o1 - o0))
    out, towards = scores[1.0], scores[-1.0]
    assert out[2] > 0.02 and towards[2] > 0.02, scores  # both rolled a few cm
    assert out[0] > 0.003 and abs(out[0] - out[1]) < 5e-4, scores  # away: by how much farther from the palm
    assert towards[0] < 1e-3, scores  # towards the palm: no escape
    check.close()


def _bag(tmp_path, seed: int, noise: str, rate: float = 30.0):
    res = synthesize(
        DEFAULT_HAND, SETUP.scene, OperatorConfig(seed=seed, rate_hz=rate), make_noise(noise), SETUP.camera
    )
    path = tmp_path / f"{noise}_{seed}.mcap"
    write_synth_bag(path, res, SETUP.camera, SETUP.camera_frame_id)
    return path


def _lift(path, cfg: RetargetConfig) -> float:
    opts = ReplayOptions(scene=SETUP.scene, camera=SETUP.camera, retarget=cfg, progress=False)
    return replay_bag(path, None, opts).metrics["lifting_ratio"]


def test_a_right_grasp_stays_right(tmp_path):
    """Clean skeleton: the shipped Hybrid lifts at least 0.97x what IK lifts (issue 10's "never worse")."""
    path = _bag(tmp_path, 1, "none")
    ik = _lift(path, RetargetConfig(method="ik"))
    hybrid = _lift(path, RetargetConfig())
    assert ik > 0.5
    assert hybrid >= 0.97 * ik, (hybrid, ik)


def test_a_noisy_grasp_that_ik_drops_is_lifted(tmp_path):
    """HPE noise, an operator on which IK does not lift: the shipped Hybrid does. (Operator 0: since the IK's scale
    factor is a median over frames, its IK lifts operator 5, the bag this test used before, 0.53.)"""
    path = _bag(tmp_path, 0, "hpe", rate=60.0)
    ik = _lift(path, RetargetConfig(method="ik"))
    hybrid = _lift(path, RetargetConfig())
    assert hybrid > ik + 0.3, (hybrid, ik)
