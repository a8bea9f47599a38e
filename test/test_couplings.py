"""A hand file's joint couplings (model.couplings): limited fixed tendons, tendon and joint equalities and URDF
mimic joints are read from the compiled model and honoured by the kinematic reading of an action, so that what the IK
and the swarm aim at is where the simulator's servos put the hand (model.servos, ``hand-retarget info``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")
from scipy.optimize import minimize  # noqa: E402

from hand_retarget_ros.cli import main  # noqa: E402
from hand_retarget_ros.config import find_config, load_scene  # noqa: E402
from hand_retarget_ros.method.ik import IKSolver  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model.couplings import CouplingRow, Couplings, find_couplings  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.servos import TRACKING_LIMIT, kinematic_tracking  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402

SCENE = load_scene().scene


@pytest.fixture(scope="module")
def shadow() -> HandModel:
    return HandModel(find_config("hands/shadow_right.yaml"), SCENE)


def _nearest(a, k, lower, upper, rows):
    """min ½ (q - a)ᵀ K (q - a) on ``rows`` and the box, by a general solver."""
    c = np.array([r.coef for r in rows])
    lo, hi = np.array([r.lower for r in rows]), np.array([r.upper for r in rows])
    eq = lo == hi
    cons = [
        {"type": "ineq", "fun": lambda q: c[~eq] @ q - lo[~eq]},
        {"type": "ineq", "fun": lambda q: hi[~eq] - c[~eq] @ q},
    ]
    if eq.any():
        cons.append({"type": "eq", "fun": lambda q: c[eq] @ q - lo[eq]})
    return minimize(
        lambda q: 0.5 * ((q - a) ** 2 * k).sum(),
        np.clip(a, lower, upper),
        jac=lambda q: (q - a) * k,
        bounds=list(zip(lower, upper)),
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    ).x


def test_projection_is_where_servos_of_those_gains_come_to_rest() -> None:
    """Against a general solver of min ½ (q - a)ᵀ K (q - a) on the rows and the box, unequal stiffness: two
    overlapping rows (one block, weighed over its active sets) and an equality on other joints; and rows on disjoint
    joints alone (each its own closed form while it lands inside the box)."""
    n = 5
    lower, upper = np.full(n, -1.0), np.full(n, 1.0)
    k = np.array([1.0, 4.0, 2.0, 0.5, 3.0])
    band = CouplingRow("band", "tendon", np.array([0.7, -0.8, 0.0, 0.0, 0.0]), -0.05, 0.05)
    total = CouplingRow("sum", "tendon", np.array([0.0, 1.0, 1.0, 0.0, 0.0]), 0.0, 0.6)
    mimic = CouplingRow("mimic", "joint equality", np.array([0.0, 0.0, 0.0, 1.0, -0.5]), 0.1, 0.1)
    rng = np.random.default_rng(0)
    a = rng.uniform(-1.4, 1.4, (40, n))
    for rows in ([band, total, mimic], [band, mimic]):
        cp = Couplings(rows, lower, upper, k)
        got = cp.project(a)
        assert (cp.violation(got) < 1e-5).all() and (got >= lower).all() and (got <= upper).all()
        for ai, gi in zip(a, got):
            np.testing.assert_allclose(gi, _nearest(ai, k, lower, upper, rows), atol=1e-5)
        inside = np.array([0.0, 0.0, 0.0, 0.1, 0.0])
        np.testing.assert_array_equal(cp.project(inside), inside)  # a feasible action is left as it is
        np.testing.assert_allclose(cp.project(a.reshape(4, 10, n)), got.reshape(4, 10, n))  # any leading axes


def test_shadow_actions_stay_on_its_tendon_couplings_and_the_physics_agrees(shadow) -> None:
    """The Shadow's file ties each distal joint to the middle one (0.00705 J0 - 0.00805 J1 within ±1 mm of tendon);
    its other 40 limited tendons cannot bind inside the joint ranges and are left out. With the rows honoured the
    kinematic reading of random actions is where the servos hold the fingertips (median 0 mm); with them ignored,
    the fingertips came to rest 4-7 mm (median) from where the optimiser put them."""
    names = sorted(r.name for r in shadow.couplings.rows)
    assert names == [f"robot0:T_{f}J1c" for f in ("FF", "LF", "MF", "RF")]
    assert {r.source for r in shadow.couplings.rows} == {"tendon"}
    rng = np.random.default_rng(1)
    a = shadow.clip(shadow.lower + rng.random((50, shadow.n_act)) * (shadow.upper - shadow.lower))
    assert (shadow.couplings.violation(a) < 1e-5).all()
    j0, j1 = (shadow.actuator_names.index(f"robot0:FFJ{i}") for i in (0, 1))
    assert np.abs(0.00705 * a[:, j0] - 0.00805 * a[:, j1]).max() <= 0.001 + 1e-8

    honoured = kinematic_tracking(shadow)
    assert not honoured.flagged() and np.nanmax(honoured.p50) <= TRACKING_LIMIT, honoured.p50
    free = HandModel(find_config("hands/shadow_right.yaml"), SCENE)
    free.couplings = Couplings([], free.lower, free.upper, np.ones(free.n_act))
    ignored = kinematic_tracking(free)
    assert set(ignored.flagged()) >= {2, 3, 4, 5}, ignored.p50  # index..little tips
    assert np.nanmin(ignored.p50[2:]) > 3 * TRACKING_LIMIT, ignored.p50


def test_the_retargeters_answers_are_actions_the_hand_can_take(shadow) -> None:
    """IK and the swarm (whose particles are projected as they move) both return actions on the couplings."""
    rt = Retargeter(shadow, RetargetConfig(verify_horizon=0.0))
    sim = Simulator(shadow)
    rng = np.random.default_rng(2)
    d = mujoco.MjData(shadow.model)
    for _ in range(3):
        a = shadow.clip(shadow.neutral_actions + rng.normal(0, 0.3, shadow.n_act) * ~shadow.is_base)
        shadow.set_actions_qpos(d.qpos, a)
        mujoco.mj_kinematics(shadow.model, d)
        res = rt.step(shadow.keypoints(d), sim.get_state())
        assert (shadow.couplings.violation(res.ik_actions) < 1e-5).all()
        assert (shadow.couplings.violation(res.actions) < 1e-5).all()
    rt.close()


def _mimic_urdf() -> str:
    link = (
        '<link name="{}"><inertial><mass value="0.02"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0"'
        ' iyz="0"/></inertial><collision><geometry><sphere radius="0.006"/></geometry></collision></link>'
    )
    parts = [link.format("base_link")]
    for f, y in (("thumb", 0.04), ("index", 0.02), ("middle", 0.0), ("ring", -0.02)):
        parent = "base_link"
        for i, dz in enumerate((0.09 if f != "thumb" else 0.03, 0.045, 0.028)):
            mimic = f'<mimic joint="{f}_j1" multiplier="0.8" offset="0.05"/>' if i == 2 else ""
            parts += [
                link.format(f"{f}_l{i}"),
                f'<joint name="{f}_j{i}" type="revolute"><parent link="{parent}"/><child link="{f}_l{i}"/>'
                f'<origin xyz="0 {y if i == 0 else 0} {dz}"/><axis xyz="0 1 0"/>'
                f'<limit lower="-0.3" upper="1.5" effort="1" velocity="1"/>{mimic}</joint>',
            ]
            parent = f"{f}_l{i}"
        parts += [
            link.format(f"{f}_tip"),
            f'<joint name="{f}_tip_joint" type="fixed"><parent link="{parent}"/><child link="{f}_tip"/>'
            '<origin xyz="0 0 0.024"/></joint>',
        ]
    return '<robot name="mimic4">' + "".join(parts) + "</robot>"


def test_urdf_mimic_joints_follow_their_source_in_ik_and_in_the_simulator(tmp_path) -> None:
    """A URDF whose distal joints mimic the middle ones (q2 = 0.05 + 0.8 q1): MuJoCo makes each a joint equality; the
    loader gives it no servo of its own, leaves it out of the actions and moves it with its source in the kinematic
    reading (and the keypoint Jacobian), so IK recovers its own FK and the physics rests where the FK says; read
    without them, the tips come to rest away from it."""
    (tmp_path / "mimic4.urdf").write_text(_mimic_urdf())
    kps = ["{body: base_link}"]
    for f in ("thumb", "index", "middle", "ring"):
        kps += [f"{{body: {f}_l{i}}}" for i in range(3)] + [f"{{body: {f}_tip}}"]
    (tmp_path / "mimic4.yaml").write_text(
        "name: mimic4\nmjcf: mimic4.urdf\ncompiler: {balanceinertia: true, fusestatic: false}\n"
        f"keypoints: [{', '.join(kps + ['null'] * 4)}]\n"
        "palm_point: {body: base_link, pos: [0.01, 0, 0.05]}\n"
        "tip_points: [{body: thumb_tip}, {body: index_tip}, {body: middle_tip}, {body: ring_tip}, null]\n"
        "add_actuators: {kp: 2.0}\ngravcomp: true\n"
        "neutral: {index_j1: 0.2, middle_j1: 0.2, ring_j1: 0.2}\n"
    )
    hand = HandModel(tmp_path / "mimic4.yaml")
    assert hand.n_act == 8 and not any(n.endswith("_j2") for n in hand.actuator_names)
    assert hand.model.nu == 8  # no servo fights the equality
    info = hand.describe()["mimic"]
    assert {m["joint"]: m["follows"] for m in info} == {
        f"{f}_j2": f"{f}_j1" for f in ("thumb", "index", "middle", "ring")
    }
    assert all(m["multiplier"] == pytest.approx(0.8) and m["offset"] == pytest.approx(0.05) for m in info)
    assert len(hand.couplings) == 0  # nothing among the actuated joints
    d = mujoco.MjData(hand.model)
    a = hand.clip(np.random.default_rng(0).uniform(0.0, 1.2, hand.n_act))
    hand.set_actions_qpos(d.qpos, a)
    j2 = hand.model.joint("index_j2").qposadr[0]
    assert d.qpos[j2] == pytest.approx(0.05 + 0.8 * a[hand.actuator_names.index("index_j1")])
    mujoco.mj_kinematics(hand.model, d)
    x = hand.keypoints(d)
    x[17:] = x[0]
    ik = IKSolver(hand)
    for _ in range(4):
        r = ik.solve(x)
    assert np.linalg.norm(r.keypoints - x, axis=1)[hand.kp_mask].max() < 1e-3
    tr = kinematic_tracking(hand)
    assert not tr.flagged(), tr.p50
    hand.mimic = None  # the kinematic reading leaves the mimic joints where they were: the equality pulls them away
    assert set(kinematic_tracking(hand).flagged()) == {1, 2, 3, 4}


def test_find_couplings_reads_joint_and_tendon_equalities_between_actuated_joints() -> None:
    """An MJCF with a joint equality and a tendon equality between servoed joints: each becomes an equality row; a
    limited tendon whose range the joint box already keeps is left out."""
    xml = """
    <mujoco><worldbody><body><joint name="a" range="-1 1"/><geom size="0.01"/>
      <body><joint name="b" range="-1 1"/><geom size="0.01"/>
      <body><joint name="c" range="-1 1"/><geom size="0.01"/></body></body></body></worldbody>
    <tendon><fixed name="ab"><joint joint="a" coef="1"/><joint joint="b" coef="-1"/></fixed>
      <fixed name="wide" limited="true" range="-5 5"><joint joint="b" coef="1"/><joint joint="c" coef="1"/></fixed>
    </tendon>
    <equality><joint name="bc" joint1="c" joint2="b" polycoef="0.1 0.5 0 0 0"/><tendon name="t" tendon1="ab"/>
    </equality>
    <actuator><position joint="a" kp="1"/><position joint="b" kp="1"/><position joint="c" kp="1"/></actuator>
    </mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    rows = {r.name: r for r in find_couplings(m, np.arange(3), np.full(3, -1.0), np.full(3, 1.0))}
    assert set(rows) == {"bc", "t"}
    np.testing.assert_allclose(rows["bc"].coef, [0.0, -0.5, 1.0])
    assert rows["bc"].lower == rows["bc"].upper == pytest.approx(0.1)
    np.testing.assert_allclose(rows["t"].coef, [1.0, -1.0, 0.0])
    assert rows["t"].lower == rows["t"].upper == pytest.approx(0.0)


def test_info_lists_the_couplings_and_how_far_the_physics_rests_from_the_kinematic_reading(capsys) -> None:
    """``hand-retarget info``: the Shadow's four coupling rows and the rest check (no point flagged), in the JSON and
    the text."""
    assert main(["info", "--hand", "hands/shadow_right.yaml", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in info["couplings"]] == [f"robot0:T_{f}J1c" for f in ("FF", "MF", "RF", "LF")]
    assert info["couplings"][0]["terms"] == {"robot0:FFJ1": -0.00805, "robot0:FFJ0": 0.00705}
    assert info["mimic"] == [] and info["tracking"]["flagged"] == [] and info["tracking"]["samples"] == 16
    assert [round(k) for k in info["tip_stiffness"]] == [60, 39, 39, 40, 40]
    assert main(["info", "--hand", "hands/shadow_right.yaml"]) == 0
    out = capsys.readouterr().out
    assert "coupling robot0:T_FFJ1c (tendon): -0.001 <= -0.00805·robot0:FFJ1 + 0.00705·robot0:FFJ0 <= 0.001" in out
    assert "kinematic vs physical rest (16 random actions held 0.6 s in free space)" in out
    assert "the median exceeds" not in out
    assert "fingertip stiffness in its softest direction, the base held (thumb..little, N/m): 60/39/39/40/40" in out
