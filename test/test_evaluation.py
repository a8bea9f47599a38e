"""Tests of hand_retarget_ros.method.particles: kinematic and physics (mujoco.rollout) particle evaluation."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from hand_retarget_ros.config import load_scene
from hand_retarget_ros.method.particles import (
    CHECK_TOLERANCE,
    FRICTION_OFFSET_RAD,
    STEP_SAFETY,
    KinematicEvaluator,
    PhysicsEvaluator,
    coarse_model,
    make_evaluator,
    negligible_friction_dofs,
    servo_step_limit,
)
from hand_retarget_ros.model.hand_model import HandMapping, HandModel
from hand_retarget_ros.model.object_distance import signed_distance
from hand_retarget_ros.model.sim import FULL_STATE, quat_to_mat

N = 3


def object_pose(hand, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = 1 + hand.object_qposadr  # FULLPHYSICS layout: time, qpos, ...
    return state[a : a + 3], state[a + 3 : a + 7]


@pytest.fixture
def particles(hand, random_actions):
    rng = np.random.default_rng(0)
    return np.stack([random_actions(rng) for _ in range(N)])


def test_kinematic_matches_direct_fk(hand, fk, settled, particles):
    state = settled[0]
    ev = KinematicEvaluator(hand)
    ev.set_state(state)
    kp, sd = ev.evaluate(particles)
    assert kp.shape == (N, 21, 3) and sd.shape == (N, 6)
    qpos = state[1 : 1 + hand.model.nq]
    pos, quat = object_pose(hand, state)
    for i in range(N):
        x, tp = fk(particles[i], qpos)
        np.testing.assert_allclose(kp[i], x, atol=1e-12)
        np.testing.assert_allclose(
            sd[i],  # from the pads' surface (HandModel.task_pad_depth)
            signed_distance(tp, "sphere", np.array([0.035]), pos, quat_to_mat(quat)) - hand.task_pad_depth,
            atol=1e-12,
        )
        # the default object is a 3.5 cm sphere: |p - c| - r
        np.testing.assert_allclose(sd[i], np.linalg.norm(tp - pos, axis=1) - 0.035 - hand.task_pad_depth, atol=1e-12)
    assert not np.allclose(kp[0], kp[1])  # particles really are evaluated separately


def test_kinematic_object_moves_with_state(hand, settled, particles):
    state = settled[0].copy()
    ev = KinematicEvaluator(hand)
    ev.set_state(state)
    _, sd0 = ev.evaluate(particles)
    a = 1 + hand.object_qposadr
    state[a + 2] += 0.05  # object 5 cm higher
    ev.set_state(state)
    kp1, sd1 = ev.evaluate(particles)
    assert not np.allclose(sd0, sd1)
    # unchanged order and count when called twice
    kp2, sd2 = ev.evaluate(particles)
    np.testing.assert_array_equal(kp1, kp2)
    np.testing.assert_array_equal(sd1, sd2)


def test_physics_short_horizon(hand, settled, particles):
    state, ctrl = settled
    ev = PhysicsEvaluator(hand, horizon=0.01)
    assert ev.nstep == 5  # 0.01 s at 2 ms
    ev.set_state(state)
    kp, sd = ev.evaluate(particles)
    assert kp.shape == (N, 21, 3) and sd.shape == (N, 6)
    assert np.isfinite(kp).all() and np.isfinite(sd).all()
    # deterministic across two calls from the same state
    kp2, sd2 = ev.evaluate(particles)
    np.testing.assert_array_equal(kp, kp2)
    np.testing.assert_array_equal(sd, sd2)


def test_physics_hold_current_pose_matches_kinematics(hand, settled):
    state, ctrl = settled
    hold = np.repeat(ctrl[hand.act_ids][None], N, axis=0)
    qpos = state[1 : 1 + hand.model.nq]
    np.testing.assert_allclose(qpos[hand.act_qposadr], hold[0], atol=1e-6)  # settled: qpos = targets
    pe = PhysicsEvaluator(hand, horizon=0.01)
    pe.set_state(state)
    kp_p, sd_p = pe.evaluate(hold)
    ke = KinematicEvaluator(hand)
    ke.set_state(state)
    kp_k, sd_k = ke.evaluate(hold)
    assert np.linalg.norm(kp_p - kp_k, axis=-1).max() < 0.003
    np.testing.assert_allclose(sd_p, sd_k, atol=0.003)


def test_physics_simulates_actuator_lag(hand, settled, fk):
    """A new target is not reached in 0.01 s: physics keypoints lie between start and kinematic target."""
    state, ctrl = settled
    hold = ctrl[hand.act_ids].copy()
    moved = hold.copy()
    moved[hand.actuator_names.index("index_MCP")] = 1.2  # from 0.15
    pe = PhysicsEvaluator(hand, horizon=0.01)
    pe.set_state(state)
    kp, _ = pe.evaluate(np.stack([hold, moved]))
    qpos = state[1 : 1 + hand.model.nq]
    target, _ = fk(moved, qpos)
    start, _ = fk(hold, qpos)
    tip = 8
    d_total = np.linalg.norm(target[tip] - start[tip])
    d_done = np.linalg.norm(kp[1, tip] - start[tip])
    assert d_total > 0.05
    assert 1e-4 < d_done < d_total - 0.01
    # the other fingers are unaffected
    np.testing.assert_allclose(kp[1, 12], kp[0, 12], atol=1e-3)


def test_physics_object_pose_from_final_state(hand, settled, fk):
    state, ctrl = settled
    # drop the object from 5 cm above its rest height: after 0.05 s it has fallen ~1.2 cm (g t²/2)
    s = state.copy()
    a = 1 + hand.object_qposadr
    s[a + 2] += 0.05
    pe = PhysicsEvaluator(hand, horizon=0.05)
    pe.set_state(s)
    hold = ctrl[hand.act_ids][None]
    _, sd = pe.evaluate(hold)
    final = pe.raw_rollout(hold)[0]
    assert final.shape == (mujoco.mj_stateSize(hand.model, FULL_STATE),)
    pos = final[a : a + 3]
    assert s[a + 2] - pos[2] == pytest.approx(0.5 * 9.81 * 0.05**2, abs=2e-3)
    # distances are to the object where it is at the end of the rollout, from the final hand pose
    _, tp = fk(final[1 + hand.act_qposadr], final[1 : 1 + hand.model.nq])
    np.testing.assert_allclose(sd[0], np.linalg.norm(tp - pos, axis=1) - 0.035 - hand.task_pad_depth, atol=1e-12)
    ke = KinematicEvaluator(hand)
    ke.set_state(s)
    _, sd_before = ke.evaluate(hold)
    assert (sd[0] > sd_before[0] + 0.005).all()  # the hand is above the sphere: every point got farther
    assert final[0] == pytest.approx(s[0] + 0.05)  # time advanced by the horizon


def test_make_evaluator(hand):
    assert isinstance(make_evaluator("kinematic", hand), KinematicEvaluator)
    pe = make_evaluator("physics", hand, horizon=0.02)
    assert isinstance(pe, PhysicsEvaluator) and pe.nstep == 10
    with pytest.raises(ValueError):
        make_evaluator("magic", hand)


def test_coarse_check_step_stays_stable_on_an_euler_hand() -> None:
    """The Shadow hand as its file integrates it, with Euler (the scene sets implicitfast; a hand YAML's option asks
    for Euler again), whose explicit servo damping makes an 8 ms step diverge (its base hinges: 2 M / kv = 2.9 ms).
    The check's coarse copy switches to implicitfast and caps the step by the servos' stiffness limit: the same
    commands then stay finite and bounded."""
    mp = HandMapping.from_yaml("config/hands/shadow_right.yaml")
    shadow = HandModel(HandMapping(**{**mp.__dict__, "option": {"integrator": "euler"}}), load_scene().scene)
    assert shadow.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    coarse = coarse_model(shadow.model, 0.008)
    assert coarse.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert shadow.model.opt.timestep < coarse.opt.timestep <= STEP_SAFETY * servo_step_limit(shadow.model) < 0.008
    rng = np.random.default_rng(0)
    targets = shadow.lower + rng.random((8, shadow.n_act)) * (shadow.upper - shadow.lower)

    def divergences(model: mujoco.MjModel) -> int:
        """MuJoCo's bad-acceleration warnings (it resets the data on each) over the commands' rollouts."""
        d = mujoco.MjData(model)
        for a in targets:
            shadow.set_actions_qpos(d.qpos, shadow.neutral_actions)
            d.qvel[:] = 0
            d.ctrl[shadow.act_ids] = a
            for _ in range(int(0.15 / model.opt.timestep)):
                mujoco.mj_step(model, d)
        return int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)

    euler = copy.deepcopy(shadow.model)
    euler.opt.timestep = 0.008
    assert divergences(coarse) == 0 < divergences(euler)
    # a hand that already integrates implicitly at a step its servos allow keeps the requested step
    mpl = HandModel("hands/mpl_right.yaml", load_scene().scene)
    assert coarse_model(mpl.model, 0.008).opt.timestep == 0.008


def test_the_check_drops_only_negligible_friction_and_never_tightens_the_tolerance() -> None:
    """The check's coarse copy leaves out friction loss that moves a servo's setpoint by less than
    FRICTION_OFFSET_RAD (the Shadow's 24 finger DOFs: 0.001 N m against kp = 2 N m / rad) and keeps a friction
    that would move it more; its solver tolerance is CHECK_TOLERANCE, or the model's own where that is looser."""
    shadow = HandModel("hands/shadow_right.yaml", load_scene().scene)
    m = copy.deepcopy(shadow.model)
    has = np.flatnonzero(m.dof_frictionloss > 0)
    assert has.size == 24 and set(negligible_friction_dofs(m)) == set(has)
    strong = int(has[0])
    act = int(np.flatnonzero(m.jnt_dofadr[m.actuator_trnid[:, 0]] == strong)[0])
    m.dof_frictionloss[strong] = 2.0 * FRICTION_OFFSET_RAD * m.actuator_gainprm[act, 0] * m.actuator_gear[act, 0] ** 2
    coarse = coarse_model(m, 0.008)
    assert coarse.dof_frictionloss[strong] == m.dof_frictionloss[strong]
    assert not np.delete(coarse.dof_frictionloss, strong).any()
    assert m.opt.tolerance < CHECK_TOLERANCE and coarse.opt.tolerance == CHECK_TOLERANCE
    m.opt.tolerance = 1e-4
    assert coarse_model(m, 0.008).opt.tolerance == 1e-4
    assert m.dof_frictionloss[has[1]] > 0  # the hand's own model is left as it was
