"""A second, third-party hand through a mapping YAML only: the Shadow Hand that gymnasium-robotics
ships (config/hands/shadow_right.yaml), plus a URDF four-fingered hand built on the fly (URDF +
compiler options + missing pinky keypoints).  Self-contained: nothing here reads /work/shared."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from hand_pose_estimator.operator.free_motion import free_motion_sequences  # noqa: E402
from hand_pose_estimator.operator.hand_roles import palm_normal  # noqa: E402
from hand_retarget_ros.config import ConfigError, find_config  # noqa: E402
from hand_retarget_ros.episodes.fidelity import fidelity  # noqa: E402
from hand_retarget_ros.method.ik import IKConfig, IKSolver  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model import skeleton as sk  # noqa: E402
from hand_retarget_ros.model.hand_mapping import resolve_pkg_path  # noqa: E402
from hand_retarget_ros.model.hand_model import BASE_JOINTS, HandMapping, HandModel  # noqa: E402
from hand_retarget_ros.model.object_distance import ObjectSurface  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402

SHADOW = "hands/shadow_right.yaml"
COUPLED = "FMRL"  # fingers whose J0 follows J1 through a tendon in the Shadow MJCF
J0_PER_J1 = 0.00805 / 0.00705  # tendon coefficients of T_*FJ1c


@pytest.fixture(scope="module")
def shadow() -> HandModel:
    return HandModel(SHADOW)


@pytest.fixture(scope="module")
def mpl() -> HandModel:
    return HandModel("hands/mpl_right.yaml")


def _fk(hand: HandModel, data, actions: np.ndarray) -> np.ndarray:
    hand.set_actions_qpos(data.qpos, actions)
    mujoco.mj_kinematics(hand.model, data)
    return hand.keypoints(data)


def _tip_err(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[sk.TIPS] - b[sk.TIPS], axis=-1)


def _shadow_pose(hand: HandModel, rng: np.random.Generator) -> np.ndarray:
    """A random configuration the real hand can take: 10-90 % of each range, J0 = 1.14·J1."""
    lo, hi = hand.lower, hand.upper
    a = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
    a[:3] = rng.uniform(-0.05, 0.05, 3)
    a[3:6] = rng.uniform(-0.5, 0.5, 3)
    names = hand.actuator_names
    for f in COUPLED:
        j1, j0 = names.index(f"robot0:{f}FJ1"), names.index(f"robot0:{f}FJ0")
        a[j0] = min(a[j1] * J0_PER_J1, hand.upper[j0])
    return a


# --- the mapping ----------------------------------------------------------------------------------
def test_pkg_uri_resolves_into_the_installed_wheel():
    p = resolve_pkg_path("pkg://gymnasium_robotics/envs/assets/hand/reach.xml")
    assert p.is_file() and p.name == "reach.xml"
    assert HandMapping.from_yaml(SHADOW).mjcf == p.resolve()
    with pytest.raises(FileNotFoundError):
        resolve_pkg_path("pkg://gymnasium_robotics/no/such/file.xml")
    with pytest.raises(FileNotFoundError):
        resolve_pkg_path("pkg://no_such_python_package_xyz/a.xml")


def test_shadow_model_structure(shadow):
    m = shadow.model
    assert shadow.n_act == 30 and m.nq == 30  # 6 base DoF + 24 hinges, nothing else
    assert shadow.kp_mask.all() and shadow.task_mask.all()
    assert (m.actuator_trntype[shadow.act_ids] == mujoco.mjtTrn.mjTRN_JOINT).all()
    assert shadow.actuator_names[:6] == list(BASE_JOINTS) and set(BASE_JOINTS) <= set(shadow.base_idx)
    # the re-parented subtree kept what references it: coupling tendons, sensors, contact pairs
    assert m.ntendon == 44 and m.npair == 19 and m.nsensor == 29
    # strip_world removed reach.xml's floor and marker sites
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor0") < 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "target0") < 0
    mount = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot0:hand mount")
    assert m.body(m.body_parentid[mount]).name == "hr_base_rx"
    # all 20 bones have a length, the hand is Shadow-sized (middle finger MCP->tip ~ 9.6 cm)
    assert (shadow.bone_lengths > 0.02).all()
    assert 0.09 < shadow.bone_lengths[9:12].sum() < 0.10


def test_shadow_base_moves_the_hand_rigidly(shadow):
    d = mujoco.MjData(shadow.model)
    a = shadow.neutral_actions.copy()
    k0 = _fk(shadow, d, a)
    a[shadow.base_idx["base_x"]] += 0.1
    np.testing.assert_allclose(_fk(shadow, d, a) - k0, np.tile([0.1, 0, 0], (21, 1)), atol=1e-9)
    a[shadow.base_idx["base_rz"]] += 0.5
    k2 = _fk(shadow, d, a)
    np.testing.assert_allclose(sk.bone_lengths(k2), sk.bone_lengths(k0), atol=1e-9)
    # at neutral: palm down, fingers along +y, wrist where our MPL hand has it
    np.testing.assert_allclose(k0[0], [0.0, -0.1, 0.2], atol=1e-6)
    assert k0[12, 1] - k0[0, 1] > 0.08


def test_shadow_in_the_scene_holds_its_pose():
    """gravcomp + the added base's actuators: the 5.3 kg hand+forearm neither sags nor blows up."""
    sim = Simulator(HandModel(SHADOW, scene=SceneConfig()))
    k0 = sim.keypoints().copy()
    assert sim.step(0.5)
    assert np.linalg.norm(sim.keypoints() - k0, axis=1).max() < 2e-3  # measured 0.9 mm


# --- IK on the Shadow hand ------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shadow_ik_recovers_its_own_fk(shadow, seed):
    """Targets from the Shadow's FK at a random feasible pose: cold solve from neutral, then warm frames.
    Measured (60 seeds): mean tip error median 0.07 mm, max 0.27 mm (the residual comes from the
    scale factor: LFJ4 changes the wrist->little-MCP distance)."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(shadow.model)
    a = _shadow_pose(shadow, rng)
    ik = IKSolver(shadow)
    x = _fk(shadow, d, a)
    r = ik.solve(x)  # cold: Kabsch on the palm + up to 30 DLS iterations
    assert r.iterations <= ik.cfg.cold_iterations
    assert _tip_err(r.keypoints, x).mean() < 1e-3
    # a few warm frames of a smooth motion
    for k in range(5):
        a = shadow.clip(a + 0.02 * np.sin(np.arange(shadow.n_act) + k) * ~shadow.is_base)
        x = _fk(shadow, d, a)
        r = ik.solve(x)
        assert r.iterations <= ik.cfg.iterations
        assert _tip_err(r.keypoints, x).mean() < 1e-3


def _mpl_pose(mpl: HandModel, **targets) -> np.ndarray:
    a = mpl.neutral_actions.copy()
    for k, v in targets.items():
        a[mpl.actuator_names.index(k)] = v
    return a


def _flex(v: float, fingers=("index", "middle", "ring", "pinky")) -> dict:
    return {f"{f}_{j}": v for f in fingers for j in ("MCP", "PIP", "DIP")}


def test_mpl_skeleton_onto_shadow(mpl, shadow):
    """Cross-embodiment: skeletons from our MPL hand's FK, retargeted onto the Shadow hand.
    The tip error after rescaling (eq. 7) is a domain gap: the MPL pinky is 20 % shorter relative to
    the hand, and the thumbs differ.  Measured mean tip error per pose: 7.2, 2.9, 7.1, 11.0, 1.3 mm
    (worst single tips 26-28 mm: pinky open/pinch, thumb power)."""
    poses = {
        "open": _mpl_pose(mpl, thumb_ABD=0.8),
        "half_grasp": _mpl_pose(mpl, **_flex(0.5), thumb_ABD=1.0, thumb_MCP=0.3, thumb_PIP=0.3, thumb_DIP=0.2),
        "power": _mpl_pose(mpl, **_flex(0.9), thumb_ABD=1.2, thumb_MCP=0.5, thumb_PIP=0.4, thumb_DIP=0.3),
        "pinch": _mpl_pose(
            mpl, index_MCP=0.7, index_PIP=0.6, index_DIP=0.4, thumb_ABD=1.1, thumb_MCP=0.5, thumb_PIP=0.3, thumb_DIP=0.2
        ),
        "point_rotated": _mpl_pose(
            mpl,
            **_flex(1.2, ("middle", "ring", "pinky")),
            base_x=0.05,
            base_rz=0.6,
            base_ry=-0.4,
            base_rx=0.3,
            wrist_FLEX=0.3,
        ),
    }
    d = mujoco.MjData(mpl.model)
    ik = IKSolver(shadow)
    means = []
    for name, a in poses.items():
        x = _fk(mpl, d, a)
        ik.reset()
        r = ik.solve(x)
        for _ in range(3):
            r = ik.solve(x)
        assert 1.0 < r.scale < 1.1, name  # the Shadow is ~5 % larger than our MPL hand
        err = _tip_err(r.keypoints, r.x_prime)
        assert err.mean() < 0.015, (name, err)
        means.append(err.mean())
    assert np.mean(means) < 0.01


def _opposition(hand: HandModel, cfg: IKConfig) -> tuple[np.ndarray, np.ndarray, float]:
    """A human hand's thumb opposition to each fingertip (free_motion, subject 0) retargeted by IK onto ``hand``:
    the per-frame thumb-tip error (m), the thumb-tip -> index-tip vector error (m), and the thumb's flexion
    correlation with the input."""
    seq = free_motion_sequences(30.0, 0, names=("opposition",))[0]
    ik = IKSolver(hand, cfg)
    rs = [ik.solve(x) for x in seq.keypoints]
    xp, p = np.array([r.x_prime for r in rs]), np.array([r.keypoints for r in rs])
    t, i = sk.TIPS[0], sk.TIPS[1]
    tip = np.linalg.norm(p[:, t] - xp[:, t], axis=-1)
    vec = np.linalg.norm((p[:, i] - p[:, t]) - (xp[:, i] - xp[:, t]), axis=-1)
    return tip, vec, float(fidelity(xp, p, hand.kp_mask).finger_corr[0])


def test_ik_angle_weights_fade_out_near_the_object():
    """The hand YAML's ``ik_angle_weights`` apply in full while the input's nearest fingertip is at least
    ``angle_weights_far`` from the object and not at all within ``angle_weights_near``: at the grasp the IK is
    the unweighted hand's, away from it the weighted one's."""
    scene = SceneConfig()
    plain = HandModel(SHADOW, scene)
    weighted = HandModel(dataclasses.replace(plain.mapping, ik_angle_weights={"thumb": 30.0}), scene)
    cfg = IKConfig()
    ik = IKSolver(weighted, cfg)
    far, near = ik.angle_weights(np.inf), ik.angle_weights(0.0)
    thumb = sk.ANGLE_FINGER == sk.FINGERS.index("thumb")
    np.testing.assert_allclose(far[thumb], 30.0 * near[thumb])
    np.testing.assert_array_equal(far[~thumb], near[~thumb])
    mid = 0.5 * (cfg.angle_weights_near + cfg.angle_weights_far)
    np.testing.assert_allclose(ik.angle_weights(mid), 0.5 * (far + near))

    sim = Simulator(weighted)
    state = sim.get_state()
    ball, _ = weighted.object_pose(sim.data)
    radius = weighted.model.geom_rbound[weighted.object_geom]
    x = free_motion_sequences(30.0, 0, names=("opposition",))[0].keypoints[20]
    tips = x[sk.TIPS]
    nearest = np.linalg.norm(tips - tips.mean(0), axis=-1).argmin()  # place this tip 2 cm from the surface
    direction = (tips.mean(0) - x[0]) / np.linalg.norm(tips.mean(0) - x[0])
    x = x + (ball - direction * (radius + 0.02)) - tips[nearest]
    rt_w, rt_p = (Retargeter(h, RetargetConfig(method="ik")) for h in (weighted, plain))
    gap = rt_w.object_gap(x, state)
    assert gap <= 0.02 + 1e-9 and gap < cfg.angle_weights_near, gap
    assert rt_w.object_gap(x, None) == np.inf
    np.testing.assert_allclose(rt_w.prepare(x, state).center, rt_p.prepare(x, state).center, atol=1e-12)
    rt_w.reset(), rt_p.reset()
    assert np.abs(rt_w.prepare(x).center - rt_p.prepare(x).center).max() > 1e-3  # no state: the weights apply
    with pytest.raises(ValueError, match="angle_weights_near"):
        IKConfig(angle_weights_near=0.2, angle_weights_far=0.1)


def test_ik_tip_targets_come_no_farther_from_the_object_than_the_human_tips(shadow):
    """Eq. 7 scales about the wrist, so on a hand larger than the operator's the tips of a grasp are asked off the
    object. Near it the IK's target for such a tip moves along the surface normal to the human tip's distance: in
    full within ``tip_contact_distance`` of the surface, half at 1.5 times it, not at all beyond twice it; a tip that
    the rescale puts closer than the human's keeps its target, and so does everything without a known object."""
    r = 0.035
    surface = ObjectSurface("sphere", np.array([r]), np.array([0.3, -0.1, 0.2]), np.eye(3))
    ik = IKSolver(shadow, IKConfig(tip_contact_distance=0.04))
    rng = np.random.default_rng(0)
    x = surface.pos + rng.normal(0.0, 0.1, (21, 3))
    xp = surface.pos + rng.normal(0.0, 0.1, (21, 3))
    human = np.array([0.01, 0.06, 0.10, 0.02, -0.005])  # thumb, index, middle, ring, pinky tips
    scaled = np.array([0.015, 0.09, 0.12, 0.05, 0.01])
    scaled[0] = 0.005  # the thumb: asked closer than the human's
    for i, (h, s) in enumerate(zip(human, scaled)):
        u, v = rng.normal(size=3), rng.normal(size=3)
        x[sk.TIPS[i]] = surface.pos + (r + h) * u / np.linalg.norm(u)
        xp[sk.TIPS[i]] = surface.pos + (r + s) * v / np.linalg.norm(v)
    out = ik.contact_targets(x, xp, surface)
    expect = scaled.copy()
    expect[1] = scaled[1] - 0.5 * (scaled[1] - human[1])  # 1.5 x 0.04 from the surface: half way
    expect[3:] = human[3:]  # within 0.04: all the way to the human's distance
    np.testing.assert_allclose(surface.distance(out[sk.TIPS]), expect, atol=1e-8)
    rest = np.setdiff1d(np.arange(21), sk.TIPS)
    np.testing.assert_array_equal(out[rest], xp[rest])
    np.testing.assert_array_equal(out[sk.TIPS[[0, 2]]], xp[sk.TIPS[[0, 2]]])  # closer already; too far away
    moved = out[sk.TIPS] - xp[sk.TIPS]
    normals = surface.normal(xp[sk.TIPS])
    np.testing.assert_allclose(np.cross(moved, normals), 0.0, atol=1e-9)  # along the surface normal
    assert ik.contact_targets(x, xp, None) is xp
    assert IKSolver(shadow, IKConfig(tip_contact_distance=0.0)).contact_targets(x, xp, surface) is xp
    with pytest.raises(ValueError, match="tip_contact_distance"):
        IKConfig(tip_contact_distance=-0.01)

    # in the retargeter: the object where the sim state has it, and the IK's x' (the swarm's E_p target) is the
    # rescaled input with these targets
    hand = HandModel(SHADOW, SceneConfig())
    sim = Simulator(hand)
    state = sim.get_state()
    rt = Retargeter(hand, RetargetConfig(method="ik"))
    at = rt.object_surface(state)
    np.testing.assert_allclose(at.pos, hand.object_pose(sim.data)[0])
    assert rt.object_surface(None) is None
    grasp = free_motion_sequences(30.0, 0, names=("opposition",))[0].keypoints[20]
    grasp = grasp + at.pos - grasp[sk.TIPS].mean(0)  # the tips around the ball
    target = rt.prepare(grasp, state)
    s = sk.scale_factor(grasp, hand.bone_lengths, hand.bone_mask)
    assert np.abs(target.x_prime - sk.rescale(grasp, s)).max() > 1e-3  # some tip was moved
    xp = rt.ik.rescale(grasp, s, rt.object_gap(grasp, state), at)
    np.testing.assert_allclose(target.x_prime, rt.ik.contact_targets(grasp, xp, at))


def test_ik_scale_factor_is_the_median_of_the_recent_frames(shadow):
    """Eq. 7's s is a property of the operator's hand, but an HPE's bone lengths change from frame to frame: the IK
    takes the median of the last ``scale_window`` frames' ratios (the first frame's own after a reset), so that one
    frame's wrong bones do not move every target."""
    x0 = _fk(shadow, mujoco.MjData(shadow.model), shadow.neutral_actions)
    wrist = x0[:1]
    f = np.array([1.0, 1.3, 0.8, 1.1, 2.0, 0.9, 1.0])  # how much larger than the hand each frame's skeleton is
    frames = [wrist + fk * (x0 - wrist) for fk in f]
    own = np.array([sk.scale_factor(x, shadow.bone_lengths, shadow.bone_mask) for x in frames])
    np.testing.assert_allclose(own, 1.0 / f, rtol=1e-9)
    ik = IKSolver(shadow, IKConfig(scale_window=3))
    got = [ik.solve(x).scale for x in frames]
    want = [np.median(own[max(0, i - 2) : i + 1]) for i in range(len(f))]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got[4] == pytest.approx(1 / 1.1)  # the 2x outlier frame moves nothing
    ik.reset()
    assert ik.solve(frames[4]).scale == pytest.approx(0.5)  # after a reset: the frame's own
    one = IKSolver(shadow, IKConfig(scale_window=1))
    np.testing.assert_allclose([one.solve(x).scale for x in frames], own, rtol=1e-12)  # the paper's per frame
    with pytest.raises(ValueError, match="scale_window"):
        IKConfig(scale_window=0)
    # method pso (IK on the first frame only) rescales with the same window
    rt = Retargeter(shadow, RetargetConfig(method="pso", ik=IKConfig(scale_window=3)))
    scales = []
    for x in frames:
        target = rt.prepare(x)
        rt.last = target.center
        scales.append(target.scale)
    np.testing.assert_allclose(scales, want, rtol=1e-12)


def test_ik_rescales_a_larger_hand_about_the_object_near_it(shadow):
    """Eq. 7 about the wrist puts a larger hand's palm where the human's is, as close to the object, with no room for
    its longer fingers. Near the object the IK rescales a hand larger than the operator's (s > 1) about the object's
    centre, so the palm keeps s times the human's distance from it, in the same direction: in full within
    ``object_scale_near`` of the object, half way between the wrist and the centre half way to ``object_scale_far``,
    about the wrist beyond it. A smaller hand (s < 1) always keeps the wrist, and so does no known object."""
    surface = ObjectSurface("sphere", np.array([0.035]), np.array([0.3, -0.1, 0.2]), np.eye(3))
    ik = IKSolver(shadow, IKConfig(object_scale_near=0.05, object_scale_far=0.15))
    x = surface.pos + np.random.default_rng(4).normal(0.0, 0.08, (21, 3))
    s = 1.25
    near = ik.rescale(x, s, 0.03, surface)
    np.testing.assert_allclose(near - surface.pos, s * (x - surface.pos), atol=1e-12)
    palm = sk.PALM_JOINTS
    d_human, d_robot = (np.linalg.norm(p[palm] - surface.pos, axis=1) for p in (x, near))
    np.testing.assert_allclose(d_robot, s * d_human)  # s times as far, in the human's directions
    centre = 0.5 * (x[0] + surface.pos)  # gap 0.10: half way
    np.testing.assert_allclose(ik.rescale(x, s, 0.10, surface), centre + s * (x - centre), atol=1e-12)
    np.testing.assert_array_equal(ik.rescale(x, s, 0.15, surface), sk.rescale(x, s))
    np.testing.assert_array_equal(ik.rescale(x, s, 0.03, None), sk.rescale(x, s))
    np.testing.assert_array_equal(ik.rescale(x, 0.9, 0.03, surface), sk.rescale(x, 0.9))
    off = IKSolver(shadow, IKConfig(object_scale=False))
    np.testing.assert_array_equal(off.rescale(x, s, 0.03, surface), sk.rescale(x, s))
    with pytest.raises(ValueError, match="object_scale_near"):
        IKConfig(object_scale_near=0.2, object_scale_far=0.1)


def test_shadow_thumb_at_its_limits_follows_opposition(shadow):
    """At full opposition the Shadow's THJ3, THJ2, THJ1 and THJ0 sit at their limits. Clamping the full
    Gauss-Newton step there left THJ4 (the rotation the other joints' share of the step was computed with) short
    of the constrained minimum: thumb tip up to 12.6 mm off and a thumb flexion correlation of 0.83. The active
    set (IKConfig.active_set) holds those joints and re-solves the step for the others: 6.0 mm and 0.94."""
    tip_c, _, r_c = _opposition(shadow, IKConfig(active_set=False))
    tip_a, _, r_a = _opposition(shadow, IKConfig(active_set=True))
    assert tip_a.max() < 0.008, tip_a.max()
    assert tip_a.max() < 0.7 * tip_c.max(), (tip_a.max(), tip_c.max())
    assert tip_a.mean() < tip_c.mean()
    assert r_a >= 0.9 and r_a > r_c, (r_a, r_c)


def test_pinch_vectors_bring_the_thumb_to_the_fingertip(shadow):
    """The thumb-tip -> fingertip residuals (IKConfig.pinch_weight) weight each vector by how close the input's
    thumb and finger are, and then match the thumb-index vector better than the keypoints alone (by 18 % on the
    Shadow, whose index tip moves with its distal joint coupled to the middle one; 23 % with that joint free)."""
    ik = IKSolver(shadow, IKConfig(pinch_weight=10.0, pinch_distance=0.1))
    x = np.zeros((sk.N_JOINTS, 3))
    x[sk.TIPS[1:], 0] = [0.02, 0.05, 0.1, 0.2]  # index 2 cm from the thumb tip, middle 5, ring 10, little 20
    w = ik.pinch_weights(x)
    np.testing.assert_allclose(w, [10.0 * 0.8**2, 10.0 * 0.5**2, 0.0, 0.0])
    assert not IKSolver(shadow).pinch_weights(x).any()  # off by default
    _, vec_0, _ = _opposition(shadow, IKConfig(active_set=True))
    _, vec_p, _ = _opposition(shadow, IKConfig(active_set=True, pinch_weight=30.0))
    assert vec_p.mean() < 0.9 * vec_0.mean(), (vec_p.mean(), vec_0.mean())


# --- URDF + compiler options + a four-fingered hand ------------------------------------------------
def _four_finger_urdf() -> str:
    def link(name, mass=0.02):
        return (
            f'<link name="{name}"><inertial><mass value="{mass}"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6"'
            f' ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><sphere radius="0.008"/></geometry>'
            f"</collision></link>"
        )

    def joint(name, parent, child, xyz, axis="0 1 0", rpy="0 0 0", kind="revolute"):
        lim = '<limit lower="-0.3" upper="1.6" effort="1" velocity="1"/>' if kind == "revolute" else ""
        return (
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{lim}</joint>'
        )

    parts = [link("base_link", 0.2)]
    fingers = {
        "thumb": ("0.02 0.04 0.03", "0 -0.8 0"),
        "index": ("0 0.03 0.09", "0 0 0"),
        "middle": ("0 0.0 0.095", "0 0 0"),
        "ring": ("0 -0.03 0.09", "0 0 0"),
    }
    for f, (xyz, rpy) in fingers.items():
        parts += [link(f"{f}_abd"), joint(f"{f}_j0", "base_link", f"{f}_abd", xyz, "1 0 0", rpy)]
        parent = f"{f}_abd"
        for i, dz in enumerate((0.0, 0.045, 0.028)):
            parts += [link(f"{f}_l{i}"), joint(f"{f}_j{i + 1}", parent, f"{f}_l{i}", f"0 0 {dz}")]
            parent = f"{f}_l{i}"
        parts += [link(f"{f}_tip", 0.005), joint(f"{f}_tip_joint", parent, f"{f}_tip", "0 0 0.024", kind="fixed")]
    return '<robot name="toy4">' + "".join(parts) + "</robot>"


def _four_finger_keypoints() -> list[str]:
    """The 17 keypoint entries (YAML flow) of the toy URDF hand: base_link, then per finger 3 links and the tip."""
    kps = ["{body: base_link}"]
    for f in ("thumb", "index", "middle", "ring"):
        kps += [f"{{body: {f}_l{i}}}" for i in range(3)] + [f"{{body: {f}_tip}}"]
    return kps


def test_urdf_four_fingered_hand(tmp_path):
    (tmp_path / "toy4.urdf").write_text(_four_finger_urdf())
    kps = _four_finger_keypoints()
    kps += ["null"] * 4  # no pinky
    (tmp_path / "toy4.yaml").write_text(
        "name: toy4\nmjcf: toy4.urdf\n"  # relative to the YAML
        "compiler: {balanceinertia: true, fusestatic: false}\n"
        f"keypoints: [{', '.join(kps)}]\n"
        "palm_point: {body: base_link, pos: [0.01, 0, 0.05]}\n"
        "tip_points: [{body: thumb_tip}, {body: index_tip}, {body: middle_tip}, {body: ring_tip}, null]\n"
        "add_actuators: {kp: 2.0}\n"
        "neutral: {index_j2: 0.2, middle_j2: 0.2, ring_j2: 0.2}\n"
    )
    hand = HandModel(tmp_path / "toy4.yaml")
    assert hand.n_act == 16 and not hand.is_base.any()
    assert hand.kp_mask.sum() == 17 and not hand.kp_mask[17:].any()
    assert not hand.bone_mask[16:].any() and hand.task_mask.tolist() == [1, 1, 1, 1, 1, 0]
    # fusestatic false kept the fixed tip links as bodies
    assert mujoco.mj_name2id(hand.model, mujoco.mjtObj.mjOBJ_BODY, "ring_tip") >= 0
    with pytest.raises(ValueError, match="compiler option"):
        HandModel(
            HandMapping(**{**HandMapping.from_yaml(tmp_path / "toy4.yaml").__dict__, "compiler": {"no_such_option": 1}})
        )
    # IK on its own FK: the masked pinky neither contributes nor breaks anything
    d = mujoco.MjData(hand.model)
    rng = np.random.default_rng(0)
    a = hand.clip(rng.uniform(0.0, 1.0, hand.n_act))
    x = _fk(hand, d, a)
    x[17:] = x[0]  # a missing finger may carry anything
    ik = IKSolver(hand)
    r = ik.solve(x)
    for _ in range(3):
        r = ik.solve(x)
    err = np.linalg.norm(r.keypoints - x, axis=1)[hand.kp_mask]
    assert err.max() < 1e-3, err
    # the synthetic operator's palm normal comes from the outermost MCP the hand has (here the ring's): the little
    # finger's, which repeats the wrist, gave a zero normal and a NaN grasp plan
    normal = palm_normal(hand, x)
    assert np.linalg.norm(normal) == pytest.approx(1.0) and normal @ (x[13] - x[0]) == pytest.approx(0.0, abs=1e-12)


def test_urdf_compiler_options_hold_under_an_added_base(tmp_path):
    """The YAML's compiler options reach the whole compile, the added base's re-attach included: a link whose
    inertia breaks A + B >= C (the Allegro URDF's) loads with balanceinertia, and is refused without it."""
    urdf = _four_finger_urdf().replace(
        '<link name="index_l0"><inertial><mass value="0.02"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6"',
        '<link name="index_l0"><inertial><mass value="0.02"/><inertia ixx="1e-6" iyy="1e-6" izz="5e-6"',
    )
    assert 'izz="5e-6"' in urdf
    (tmp_path / "toy4.urdf").write_text(urdf)
    kps = _four_finger_keypoints()
    text = (
        "name: toy4\nmjcf: toy4.urdf\nadd_base: true\nbase_pos: [0, -0.1, 0.2]\n"
        f"keypoints: [{', '.join(kps + ['null'] * 4)}]\n"
        "palm_point: {body: base_link, pos: [0.01, 0, 0.05]}\n"
        "tip_points: [{body: thumb_tip}, {body: index_tip}, {body: middle_tip}, {body: ring_tip}, null]\n"
        "add_actuators: {kp: 2.0}\n"
    )
    (tmp_path / "plain.yaml").write_text(text)
    with pytest.raises(ValueError, match="balanceinertia"):
        HandModel(tmp_path / "plain.yaml")
    (tmp_path / "balanced.yaml").write_text(text + "compiler: {balanceinertia: true}\n")
    hand = HandModel(tmp_path / "balanced.yaml")
    assert hand.is_base.sum() == 6 and hand.n_act == 22


def _hand_contacts(hand: HandModel, q: np.ndarray) -> tuple[int, int]:
    """(contacts between two geoms of the hand, contacts of the hand with the scene) at actions ``q``."""
    m = hand.model
    d = mujoco.MjData(m)
    hand.set_actions_qpos(d.qpos, q)
    mujoco.mj_forward(m, d)
    in_hand = [m.body_rootid[m.geom_bodyid[g]] != 0 and g != hand.object_geom for g in range(m.ngeom)]
    both = [in_hand[c.geom1] and in_hand[c.geom2] for c in d.contact[: d.ncon]]
    return sum(both), d.ncon - sum(both)


def test_a_urdf_hands_geoms_collide_with_the_scene_not_each_other(tmp_path):
    """A URDF cannot say which of its collision geoms may touch (MuJoCo makes them all collide): by default the
    hand's geoms collide with the table and the object and not with each other, as our MPL MJCF's do;
    ``self_collision: true`` keeps MuJoCo's. Found on a pose where two fingers of the toy hand overlap."""
    (tmp_path / "toy4.urdf").write_text(_four_finger_urdf())
    text = (
        "name: toy4\nmjcf: toy4.urdf\ncompiler: {balanceinertia: true, fusestatic: false}\n"
        f"keypoints: [{', '.join(_four_finger_keypoints() + ['null'] * 4)}]\n"
        "palm_point: {body: base_link, pos: [0.01, 0, 0.05]}\n"
        "tip_points: [{body: thumb_tip}, {body: index_tip}, {body: middle_tip}, {body: ring_tip}, null]\n"
        "add_actuators: {kp: 2.0}\n"
    )
    (tmp_path / "default.yaml").write_text(text)
    (tmp_path / "self.yaml").write_text(text + "self_collision: true\n")
    plain, own = HandModel(tmp_path / "default.yaml", SceneConfig()), HandModel(tmp_path / "self.yaml", SceneConfig())
    assert not plain.self_collision and own.self_collision
    rng = np.random.default_rng(0)
    poses = [plain.lower + rng.random(plain.n_act) * (plain.upper - plain.lower) for _ in range(200)]
    touching = [q for q in poses if _hand_contacts(own, q)[0] > 0]
    assert touching, "no pose of the toy hand with two fingers touching"
    assert all(_hand_contacts(plain, q)[0] == 0 for q in touching)
    # the scene still collides with the hand: every hand geom's masks meet the table's and the object's
    m = plain.model
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    for g in range(m.ngeom):
        if m.body_rootid[m.geom_bodyid[g]] != 0 and g != plain.object_geom:
            for other in (table, plain.object_geom):
                ct, ca = m.geom_contype, m.geom_conaffinity
                assert (ct[g] & ca[other]) or (ct[other] & ca[g]), (m.geom(g).name, m.geom(other).name)
    # an MJCF hand keeps the file's masks: our MPL's are already scene-only, the Shadow's explicit finger pairs stay
    shadow = HandModel(SHADOW, SceneConfig())
    assert shadow.self_collision and shadow.model.npair > 0


def test_ik_angle_weights_trade_the_thumbs_position_for_its_flexion(shadow, tmp_path):
    """``ik_angle_weights`` scales a finger's flexion-angle terms in the IK: on the Shadow's opposition the thumb's
    flexion then follows the human's more closely, and its tip less (the trade docs/hands.md measures). A finger
    the skeleton does not have, or a negative factor, is refused at load."""
    weighted = HandModel(dataclasses.replace(shadow.mapping, ik_angle_weights={"thumb": 30.0}))
    tip_0, _, r_0 = _opposition(shadow, IKConfig())
    tip_w, _, r_w = _opposition(weighted, IKConfig())
    assert r_w > r_0 + 0.02 and r_w > 0.97, (r_w, r_0)
    assert tip_w.mean() > tip_0.mean(), (tip_w.mean(), tip_0.mean())
    text = find_config(SHADOW).read_text()  # its mjcf is a pkg:// path: the copy loads from anywhere
    (tmp_path / "ok.yaml").write_text(text + "ik_angle_weights: {thumb: 30.0}\n")
    assert HandMapping.from_yaml(tmp_path / "ok.yaml").ik_angle_weights == {"thumb": 30.0}
    for bad in ("{toe: 2.0}", "{thumb: -1.0}", "{thumb: .inf}"):
        (tmp_path / "bad.yaml").write_text(text + f"ik_angle_weights: {bad}\n")
        with pytest.raises(ConfigError, match="ik_angle_weights"):
            HandMapping.from_yaml(tmp_path / "bad.yaml")
