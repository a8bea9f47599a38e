"""The Adroit hand that gymnasium-robotics ships (DAPG relocate scene), by config/hands/adroit_right.yaml alone:
its own global joints ARTx..ARRz as the base, file actuators replaced, sites the loader adds are spheres."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from hand_pose_estimator.operator.hand_roles import hand_roles  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator  # noqa: E402
from hand_retarget_ros.config import ConfigError  # noqa: E402
from hand_retarget_ros.episodes.metrics import episode_metrics  # noqa: E402
from hand_retarget_ros.method.ik import IKSolver  # noqa: E402
from hand_retarget_ros.method.particles import PhysicsEvaluator  # noqa: E402
from hand_retarget_ros.model import skeleton as sk  # noqa: E402
from hand_retarget_ros.model.hand_model import POINT_SITE_RADIUS, HandMapping, HandModel  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402

ADROIT = "hands/adroit_right.yaml"


@pytest.fixture(scope="module")
def adroit() -> HandModel:
    return HandModel(ADROIT)


def test_adroit_structure(adroit):
    m = adroit.model
    assert adroit.n_act == 30 and m.nq == 30 and m.nu == 30  # relocate's ball and mocap stripped
    assert adroit.is_base[:6].all() and not adroit.is_base[6:].any()
    assert adroit.kp_mask.all() and adroit.task_mask.all()
    sites = [s for s in adroit.kp_site_ids if m.site(s).name.startswith("hr_")]
    assert sites and all(m.site_type[s] == mujoco.mjtGeom.mjGEOM_SPHERE for s in sites)
    assert np.allclose(m.site_size[sites, 0], POINT_SITE_RADIUS)
    d = mujoco.MjData(m)
    adroit.set_actions_qpos(d.qpos, adroit.neutral_actions)
    mujoco.mj_kinematics(m, d)
    k = adroit.keypoints(d)
    np.testing.assert_allclose(k[0], [0.0, -0.1, 0.2], atol=0.01)  # where our MPL hand's wrist is
    assert k[12, 1] - k[0, 1] > 0.15 and (adroit.bone_lengths > 0.02).all()
    roles = hand_roles(adroit)
    assert roles.finger[8:].tolist() == [1] * 4 + [2] * 4 + [3] * 4 + [4] * 5 + [0] * 5
    assert adroit.actuator_names[roles.opposition] == "THJ4"


def test_adroit_ik_follows_its_own_fk(adroit):
    d = mujoco.MjData(adroit.model)
    rng = np.random.default_rng(0)
    lo, hi = adroit.lower, adroit.upper
    a = adroit.neutral_actions.copy()
    a[8:] = rng.uniform(lo[8:] + 0.2 * (hi[8:] - lo[8:]), hi[8:] - 0.2 * (hi[8:] - lo[8:]))
    ik = IKSolver(adroit)
    errs = []
    for k in range(6):
        b = adroit.clip(a + 0.03 * np.sin(np.arange(adroit.n_act) + k) * ~adroit.is_base)
        adroit.set_actions_qpos(d.qpos, b)
        mujoco.mj_kinematics(adroit.model, d)
        x = adroit.keypoints(d)
        r = ik.solve(x)
        errs.append(np.linalg.norm(r.keypoints[sk.TIPS] - x[sk.TIPS], axis=1).mean())
    assert np.mean(errs[2:]) < 5e-3, errs


def test_adroit_in_the_scene_is_stable():
    sim = Simulator(HandModel(ADROIT, scene=SceneConfig()))
    k0 = sim.keypoints().copy()
    assert sim.step(0.3) and sim.resets == 0
    assert np.linalg.norm(sim.keypoints() - k0, axis=1).max() < 5e-3


def test_bad_option_names_and_unstable_gains(tmp_path):
    base = HandMapping.from_yaml(ADROIT).__dict__
    with pytest.raises(ConfigError, match="valid names: .*timestep"):
        HandModel(HandMapping(**{**base, "option": {"no_such": 1}}))
    with pytest.raises(ConfigError, match="integrator"):
        HandModel(HandMapping(**{**base, "option": {"integrator": "nope"}}))
    h = HandModel(HandMapping(**{**base, "option": {"integrator": "implicitfast", "timestep": 0.004}}))
    assert h.model.opt.timestep == 0.004 and h.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    unstable = {**base["add_actuators"], "base_kp": [1e7, 1e7], "base_kv": [1.0, 1.0]}
    with pytest.raises(ConfigError, match="base_kp"):
        HandModel(HandMapping(**{**base, "add_actuators": unstable}))


def _played_intent_lift(hand_yaml: str, seed: int) -> dict:
    """The planned intent of a clean synthetic demonstration played straight into the sim (no IK)."""
    hand = HandModel(hand_yaml, scene=SceneConfig())
    demo = SyntheticOperator(hand).generate(OperatorConfig(seed=seed))
    sim = Simulator(hand)
    sim.reset(object_pos=demo.object_pos, object_quat=demo.object_quat, actions=demo.intent[0])
    z, contact = [], []
    for a in demo.intent:
        sim.apply(a)
        sim.step(1.0 / 60.0)
        z.append(sim.object_pose()[0][2])
        contact.append(sim.contact_distances())
    return episode_metrics(np.array(z), sim.object_rest_z, np.array(contact))


@pytest.mark.parametrize("hand_yaml", [ADROIT, "hands/mpl_right.yaml", "hands/shadow_right.yaml"])
def test_planned_grasp_lifts(hand_yaml):
    m = _played_intent_lift(hand_yaml, seed=0)
    assert m["success"] and m["max_lift"] > 0.15 and m["lifting_ratio"] > 0.5, m


def test_planned_grasp_thumb_opposes_the_fingers(adroit):
    """The grasp the planner finds for a hand without a hand-tuned pre-shape: the thumb on the far side of
    the object from the index and middle fingertips, every fingertip touching at or below the equator."""
    hand = HandModel(ADROIT, scene=SceneConfig())
    planner = SyntheticOperator(hand).planner
    obj = hand.scene.object_pos()
    a = planner.plan(obj, np.asarray(hand.scene.object.quat, float), 0.0)
    d = mujoco.MjData(hand.model)
    hand.set_actions_qpos(d.qpos, a)
    mujoco.mj_kinematics(hand.model, d)
    n = d.site_xpos[hand.task_site_ids[1:]] - obj
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    fm = n[1] + n[2]
    assert n[0] @ fm / np.linalg.norm(fm) < -0.5
    assert (n[:, 2] < 0.1).all()


def test_the_check_rollouts_skip_noslip_and_negligible_friction_and_land_where_the_sim_does():
    """The physics check's rollouts skip the Adroit file's 20 noslip iterations (a third of its step) and its
    fingers' friction loss (0.001 N m against kp = 2 N m / rad: one constraint row per DOF in every step), and
    solve to a looser tolerance. From a held, lifting grasp the candidates' task points end within 2 mm of where
    rollouts with the file's own settings put them relative to the object, over the check's horizon (measured:
    0.23 mm)."""
    hand = HandModel(ADROIT, scene=SceneConfig())
    ev = PhysicsEvaluator(hand, 0.15, 1, 0.008)
    ref = PhysicsEvaluator(hand, 0.15, 1, 0.008)
    ref.model.opt.noslip_iterations = hand.model.opt.noslip_iterations
    ref.model.dof_frictionloss[:] = hand.model.dof_frictionloss
    ref.model.opt.tolerance = hand.model.opt.tolerance
    assert hand.model.opt.noslip_iterations == 20 and ev.model.opt.noslip_iterations == 0
    assert (hand.model.dof_frictionloss > 0).sum() == 30 and not ev.model.dof_frictionloss.any()
    assert ev.model.opt.tolerance > hand.model.opt.tolerance
    demo = SyntheticOperator(hand).generate(OperatorConfig(seed=0))
    sim = Simulator(hand)
    sim.reset(object_pos=demo.object_pos, object_quat=demo.object_quat, actions=demo.intent[0])
    for a in demo.intent:
        sim.apply(a)
        sim.step(1.0 / 60.0)
        if sim.object_pose()[0][2] > sim.object_rest_z + 0.05:
            break
    assert sim.object_pose()[0][2] > sim.object_rest_z + 0.05  # held and lifting
    rng = np.random.default_rng(0)
    span = hand.upper - hand.lower
    actions = np.clip(a + rng.normal(0.0, 0.05, (6, hand.n_act)) * span, hand.lower, hand.upper)
    state = sim.get_state()
    ev.set_state(state)
    ref.set_state(state)
    sd, sd_ref = ev.evaluate(actions)[1], ref.evaluate(actions)[1]
    assert np.abs(sd - sd_ref).max() < 2e-3, np.abs(sd - sd_ref).max()
    assert (sd.min(1) < 0.01).all()  # each candidate still touches the ball
