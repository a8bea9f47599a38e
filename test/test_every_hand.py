"""What lets a hand other than the default grasp from the same demonstrations, each derived from the hand's model
or the scene: contact measured from the fingertip pads' surface, a physics check whose previous answer cannot hold
the hand away from the operator's arm, a base that can reach the object, and the scene's contact model."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from hand_pose_estimator.operator.synth_bag import synthesize, write_synth_bag  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator  # noqa: E402
from hand_retarget_ros import topics  # noqa: E402
from hand_retarget_ros.bags.read import read_skeleton_bag  # noqa: E402
from hand_retarget_ros.cli import build_parser, main  # noqa: E402
from hand_retarget_ros.config import ConfigError, load_scene  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_frames  # noqa: E402
from hand_retarget_ros.method.particles import KinematicEvaluator  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model.hand_model import HandMapping, HandModel  # noqa: E402
from hand_retarget_ros.model.reach import REACH_TOLERANCE, palm_reach  # noqa: E402
from hand_retarget_ros.model.servos import Servo  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402

SCENE = load_scene().scene


@pytest.fixture(scope="module")
def hands() -> dict[str, HandModel]:
    return {n: HandModel(f"hands/{n}_right.yaml", SCENE) for n in ("mpl", "shadow", "adroit")}


def test_pad_depths_come_from_the_fingertip_geoms(hands) -> None:
    """The MPL hand's tip sites sit on its pads; the Shadow's and Adroit's S_*tip sites sit ~5 mm (the thumb's
    ~8 mm) inside them. The optimiser's contact distances are measured from the pads' surface."""
    mpl, shadow, adroit = (hands[n].task_pad_depth[1:] for n in ("mpl", "shadow", "adroit"))
    assert mpl.max() < 0.004 and np.all(mpl[1:] < 1e-3), mpl
    for depth in (shadow, adroit):
        assert np.all((depth > 0.004) & (depth < 0.01)) and depth[0] > depth[1:].max(), depth
    hand = hands["shadow"]
    sim = Simulator(hand)
    sim.reset()
    ev = KinematicEvaluator(hand)
    ev.set_state(sim.get_state())
    np.testing.assert_allclose(ev.state_distances(), sim.signed_distances() - hand.task_pad_depth, atol=1e-9)


def test_a_previous_answer_keeps_to_the_box_around_this_frames_ik(hands) -> None:
    """The check's 'previous' candidate used to keep its global DoFs wherever they were: once it won, it could win
    every frame and hold the hand at the table while the operator lifted (the Adroit hand, 0 of 9 lifts)."""
    hand = hands["adroit"]
    sim = Simulator(hand)
    sim.reset()
    rt = Retargeter(hand, RetargetConfig())
    target = rt.prepare(hand.keypoints(sim.data))
    ik = hand.clip(target.center)
    stuck = ik.copy()
    up = hand.actuator_names.index("ARTy")
    stuck[up] -= 0.2  # 20 cm below where the operator's arm is now (the box: 8 cm, 20 % of ARTy's range)
    rt.last = stuck
    cands, names = rt._candidates(target, ik + 1e-3)
    previous = cands[names.index("previous")]
    half = rt.pso.half
    assert np.all(np.abs(previous - ik)[hand.is_base] <= half[hand.is_base] + 1e-12)
    assert previous[up] == pytest.approx(ik[up] - half[up])
    np.testing.assert_array_equal(previous[~hand.is_base], stuck[~hand.is_base])  # the fingers stay the grip's
    rt.close()


def test_a_base_that_cannot_reach_the_object_is_refused_at_load(hands) -> None:
    """Each shipped hand's base brings its palm point to the ball; a mapping whose base ranges keep the hand 25 cm
    up is refused when it is loaded into the scene, with the reason, and loads without a scene (nothing to reach).
    A joint range narrower than its actuator's ctrlrange (``joint_ranges``) bounds the actions too."""
    for name, hand in hands.items():
        dist, actions = palm_reach(hand)
        assert dist <= REACH_TOLERANCE, (name, dist)
        assert np.all((actions >= hand.lower) & (actions <= hand.upper)), name
    mp = HandMapping.from_yaml("config/hands/mpl_right.yaml")
    high = HandMapping(**{**mp.__dict__, "joint_ranges": {"base_z": [0.25, 0.3]}})
    with pytest.raises(ConfigError, match="cannot bring the palm point within 4 cm of the object") as e:
        HandModel(high, SCENE)
    assert "base_z [0.25, 0.3]" in str(e.value) and e.value.key == "joint_ranges"
    free = HandModel(high)
    k = free.actuator_names.index("base_z")
    assert (free.lower[k], free.upper[k]) == (0.25, 0.3)


def test_the_scene_sets_the_contact_model_of_every_hand(hands) -> None:
    """The scene's elliptic friction cones, impratio and integrator apply to every hand, whatever its file asks
    (the Shadow's and Adroit's files ask for pyramidal cones, impratio 1, Euler); a hand YAML's ``option`` wins."""
    for name, hand in hands.items():
        o = hand.model.opt
        assert o.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and o.impratio == SCENE.impratio == 5.0, name
        assert o.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST, name
    mp = HandMapping.from_yaml("config/hands/shadow_right.yaml")
    assert HandModel(mp).model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL  # no scene: the file's own
    own = HandModel(HandMapping(**{**mp.__dict__, "option": {"cone": "pyramidal", "impratio": 2.0}}), SCENE)
    assert own.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and own.model.opt.impratio == 2.0
    with pytest.raises(ValueError, match="cone must be one of pyramidal, elliptic"):
        type(SCENE)(cone="conical")
    with pytest.raises(ValueError, match="impratio must be >= 1"):
        type(SCENE)(impratio=0.5)


def test_a_shadow_hand_holds_the_human_operators_ball_with_the_scenes_contact_model(tmp_path) -> None:
    """The clean grasp of the operator that plans on its own hand (fingertips on the ball, not in it), replayed onto
    the Shadow hand with the shipped defaults: lifted with the scene's contact model; with the pyramidal cones and
    impratio 1 of the hand's file the same replay lets the ball slip (before issue 25's fix: 0 of 8 such grasps; with
    the file's tendon couplings honoured, lifting ratio 0.17 against the scene's 0.72)."""
    setup = load_scene()
    op = OperatorConfig(seed=0, plan_on="human")
    bag = tmp_path / "human_seed0.mcap"
    write_synth_bag(
        bag, synthesize("hands/shadow_right.yaml", SCENE, op, None, setup.camera), setup.camera, setup.camera_frame_id
    )
    frames = read_skeleton_bag(bag, topics.bag(topics.SKELETON), topics.bag(topics.OBJECT_POSE))
    lifted = {}
    for label, scene in (
        ("scene", SCENE),
        ("file", replace(SCENE, cone="pyramidal", impratio=1.0, integrator="euler")),
    ):
        opts = ReplayOptions(hand="hands/shadow_right.yaml", scene=scene, camera=setup.camera, progress=False)
        lifted[label] = replay_frames(frames, opts).metrics
    assert lifted["scene"]["success"] and not lifted["file"]["success"], lifted
    assert lifted["scene"]["lifting_ratio"] > 2 * lifted["file"]["lifting_ratio"], lifted


def test_the_operator_that_plans_on_its_own_hand_is_the_same_for_every_hand(hands) -> None:
    """``plan_on="human"``: the same skeleton whatever robot hand the operator is built with, fingertips resting on
    the ball (within 3 mm of its surface while it is held), where the robot-planned operator's reach into it and
    change with the hand; both draw the same object placement from the seed."""
    tip = [4, 8, 12, 16, 20]
    demos = {}
    for name, hand in hands.items():
        op = SyntheticOperator(hand)
        demos[name] = (op.generate(OperatorConfig(seed=2, plan_on="human")), op.generate(OperatorConfig(seed=2)))
    human, robot = demos["mpl"]
    np.testing.assert_array_equal(human.object_pos, robot.object_pos)
    for name, (h, r) in demos.items():
        np.testing.assert_array_equal(h.skeleton_world, human.skeleton_world, err_msg=name)
        assert h.actuator_names == hands["mpl"].actuator_names and r.actuator_names == hands[name].actuator_names
    assert not np.allclose(demos["shadow"][1].skeleton_world, robot.skeleton_world)
    held = human.object_pos + [0.0, 0.0, OperatorConfig().lift_height]  # the hold phase: the last frame
    r_ball = SCENE.object.size[0]
    gap = np.linalg.norm(human.skeleton_world[-1, tip] - held, axis=1) - r_ball
    assert np.all(np.abs(gap) < 0.003), gap
    assert np.all(np.linalg.norm(human.skeleton_world[-1] - held, axis=1) - r_ball > -0.003)  # no keypoint inside
    robot_gap = np.linalg.norm(robot.skeleton_world[-1, tip] - held, axis=1) - r_ball
    assert robot_gap.min() < -0.005, robot_gap
    with pytest.raises(ValueError, match="plan_on must be one of"):
        SyntheticOperator(hands["mpl"]).generate(OperatorConfig(plan_on="robots"))
    assert build_parser().parse_args(["synth", "x.mcap", "--operator", "human"]).operator == "human"
    assert build_parser().parse_args(["synth", "x.mcap"]).operator == "robot"


def test_info_gives_each_servos_frequency_and_damping_and_flags_the_bad_ones(hands, capsys) -> None:
    """``hand-retarget info`` reports each actuator as the second-order system it is at the neutral pose: the
    Adroit's automatic base servos are critically damped at the 2 Hz they are built for; the Shadow's given base
    gains ring and are flagged; a servo the step barely resolves is flagged too."""
    for name, cmd in (("adroit", ["--json"]), ("shadow", ["--json"]), ("shadow", [])):
        assert main(["info", "--hand", f"hands/{name}_right.yaml", *cmd]) == 0
        out = capsys.readouterr().out
        if cmd:
            servos = {s["name"]: s for s in json.loads(out)["servos"]}
            assert list(servos) == hands[name].actuator_names
            if name == "adroit":
                art = servos["ARTx"]
                assert art["hz"] == pytest.approx(2.0) and art["damping_ratio"] == pytest.approx(1.0)
                assert not any(s["notes"] for s in servos.values())
            else:
                assert servos["base_x"]["damping_ratio"] < 0.3 and "underdamped" in servos["base_x"]["notes"][0]
                assert not servos["robot0:FFJ2"]["notes"]
        else:
            line = next(t for t in out.splitlines() if " base_x " in t)
            assert "1.4 Hz, 0.14; underdamped: a step overshoots 64 %" in line, line
    stiff = Servo("j", kp=2.0, kv=0.0, inertia=2e-6, timestep=0.002)  # the LEAP's 3 g links, without armature
    assert stiff.step_ratio == pytest.approx(2.0) and any("stiff for the 2 ms step" in n for n in stiff.notes())
    assert Servo("j", kp=2.0, kv=0.0, inertia=0.0, timestep=0.002).notes() == []  # no inertia: nothing to say


def _pushed_tip(hand: HandModel, tip: int, force: np.ndarray, seconds: float = 1.5) -> np.ndarray:
    """Where fingertip ``tip`` (1..5) rests, in its finger's base body frame, with the servos holding the neutral
    pose, the object out of reach and ``force`` (N, world) applied at the tip point; the base welded in place."""
    m = hand.model
    d = mujoco.MjData(m)
    hand.set_actions_qpos(d.qpos, hand.neutral_actions)
    if hand.object_body >= 0:
        d.qpos[hand.object_qposadr : hand.object_qposadr + 3] = [10.0, 10.0, 10.0]
    d.ctrl[hand.act_ids] = hand.neutral_actions
    sid = hand.task_site_ids[tip]
    body = m.site_bodyid[sid]
    base_q = d.qpos[hand.act_qposadr[hand.is_base]].copy()
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = 0.0
        mujoco.mj_applyFT(m, d, force, np.zeros(3), d.site_xpos[sid], body, d.qfrc_applied)
        mujoco.mj_step(m, d)
        d.qpos[hand.act_qposadr[hand.is_base]] = base_q  # the base held, as tip_stiffness assumes
        d.qvel[hand.act_dofadr[hand.is_base]] = 0.0
    mujoco.mj_kinematics(m, d)
    return d.site_xpos[sid].copy()


def test_tip_stiffness_is_what_the_simulators_servos_give(hands) -> None:
    """``HandModel.tip_stiffness`` (``hand-retarget info``): a force on a fingertip in its softest direction moves it
    by force / the stiffness, as the simulator has it (within 25 %; friction loss and the finite push make the
    simulated fingers 9-20 % stiffer). The Shadow's fingertips are about a third as stiff as the default hand's."""
    for name, tip in (("mpl", 3), ("shadow", 2)):
        hand = hands[name]
        k = hand.tip_stiffness()[tip - 1]
        m, d = hand.model, mujoco.MjData(hand.model)
        hand.set_actions_qpos(d.qpos, hand.neutral_actions)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jac = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jac, None, hand.task_site_ids[tip])
        stiffness = hand.actuator_stiffness()
        fingers = ~hand.is_base
        j = jac[:, hand.act_dofadr[fingers]]
        n = np.linalg.eigh((j / stiffness[fingers]) @ j.T)[1][:, -1]  # the softest direction
        f = 0.2  # N: the Shadow's joints' friction loss (0.001 N m) is then 5 % of the torque it makes
        moved = (_pushed_tip(hand, tip, f * n) - _pushed_tip(hand, tip, -f * n)) @ n / 2
        assert moved == pytest.approx(f / k, rel=0.25), (name, moved, f / k)
    mpl, shadow = hands["mpl"].tip_stiffness(), hands["shadow"].tip_stiffness()
    assert mpl.min() == pytest.approx(113, abs=2) and shadow.max() < 0.6 * mpl.min(), (mpl, shadow)
