"""URDF export (hand_retarget_ros.viz.urdf_export, `hand-retarget export-urdf`): the URDF loaded by yourdfpy (a URDF
library from PyPI) reproduces MuJoCo's forward kinematics of every keypoint site within 1 mm on random poses,
its joints are the names of /hand_model/joint_states, and the shipped urdf/mpl_right.urdf is a fresh export."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yourdfpy

from hand_retarget_ros.cli import main
from hand_retarget_ros.config import DEFAULT_HAND
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.viz.urdf_export import ROOT_LINK, frame_site_names, hand_urdf, model_urdf

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "urdf" / "mpl_right.urdf"
POSES = 25
TOL_M = 1e-3


def load(text: str, tmp_path: Path, name: str = "hand.urdf") -> yourdfpy.URDF:
    path = tmp_path / name
    path.write_text(text)
    urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    assert urdf.validate(), f"{name}: yourdfpy rejects the URDF"
    return urdf


def fk_errors(model, urdf, sites, configs) -> np.ndarray:
    """(poses x sites) distances between MuJoCo's site_xpos and the URDF's site link origin, both in world.
    ``configs``: (qpos, {urdf joint: value}) pairs."""
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites]
    errs = []
    for qpos, cfg in configs:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        urdf.update_cfg(cfg)
        world = np.array([urdf.get_transform(s, ROOT_LINK)[:3, 3] for s in sites])
        errs.append(np.linalg.norm(world - data.site_xpos[ids], axis=1))
    return np.array(errs)


@pytest.mark.parametrize("hand_yaml", [DEFAULT_HAND, "hands/shadow_right.yaml"])
def test_urdf_fk_matches_mujoco_sites(hand_yaml: str, tmp_path: Path) -> None:
    hand = HandModel(hand_yaml)
    urdf = load(hand_urdf(hand), tmp_path)
    assert sorted(urdf.actuated_joint_names) == sorted(hand.actuator_names)  # = /hand_model/joint_states names
    assert urdf.base_link == ROOT_LINK
    m = hand.model
    for name, j in zip(hand.actuator_names, hand.act_joint_ids):  # limits = the model's joint ranges
        assert np.allclose(urdf.joint_map[name].limit.lower, m.jnt_range[j, 0])
        assert np.allclose(urdf.joint_map[name].limit.upper, m.jnt_range[j, 1])
    sites = frame_site_names(hand)
    assert len(sites) >= 21 and set(sites) <= set(urdf.link_map)
    rng = np.random.default_rng(13)
    configs = []
    for _ in range(POSES):
        actions = rng.uniform(hand.lower, hand.upper)
        qpos = hand.model.qpos0.copy()
        hand.set_actions_qpos(qpos, actions)
        configs.append((qpos, dict(zip(hand.actuator_names, actions))))
    err = fk_errors(hand.model, urdf, sites, configs)
    print(
        print(
            f"{hand.mapping.name}: URDF vs MuJoCo site FK over {POSES} poses x {len(sites)} sites: "
            f"max {err.max():.3g} m, mean {err.mean():.3g} m"
        )
    )
    assert err.max() < TOL_M
    # the poses moved the hand: a URDF that ignored its joints would not pass
    spread = np.ptp(np.array([c[0][hand.act_qposadr] for c in configs]), axis=0)
    assert (spread > 0).all()


def test_urdf_geometry_of_the_default_hand(tmp_path: Path) -> None:
    """Every colliding geom is a collision + visual primitive (a capsule: cylinder + 2 spheres), in its colour."""
    hand = HandModel(DEFAULT_HAND)
    m = hand.model
    root = ET.fromstring(hand_urdf(hand))
    colliding = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    collisions = root.findall("link/collision")
    capsules = sum(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE for g in colliding)
    assert len(collisions) == len(colliding) + 2 * capsules
    assert len(root.findall("link/visual")) == 3 * sum(m.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE) + sum(
        m.geom_type == mujoco.mjtGeom.mjGEOM_BOX
    )
    palm = root.find("link[@name='palm']/collision[@name='palm']/geometry/box")
    assert np.allclose([float(v) for v in palm.get("size").split()], 2 * m.geom_size[m.geom("palm").id])
    colours = {c.get("rgba") for c in root.findall("material/color")}
    assert colours == {" ".join(f"{v:g}" for v in m.geom_rgba[colliding[0]].round(4))}
    # the forearm capsule does not collide in MuJoCo: visual only
    assert (
        root.find("link/collision[@name='forearm']") is None and root.find("link/visual[@name='forearm']") is not None
    )


COUPLED = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint name="slide" type="slide" axis="0 1 1" ref="0.05" range="-0.2 0.2"/>
      <joint name="hinge_a" axis="1 0 0" pos="0.02 0 0.01" ref="0.3" range="-1 1"/>
      <geom type="sphere" size="0.02"/>
      <body name="link1" pos="0 0 0.1" euler="0.2 -0.4 1.1">
        <joint name="hinge_b" axis="0 1 0" pos="0 0.01 -0.02" range="-1.5 1.5"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.05" size="0.01"/>
        <body name="link2" pos="0 0 0.05">
          <joint name="follower" axis="0 1 0" range="-3 3"/>
          <geom type="box" size="0.01 0.01 0.02" pos="0 0 0.02"/>
          <site name="tip" pos="0.003 0 0.04"/>
          <body name="link3" pos="0 0 0.04">
            <joint name="tendon_follower" axis="1 0 0" range="-3 3"/>
            <geom type="cylinder" size="0.008 0.015" pos="0 0 0.015" contype="0" conaffinity="0"/>
            <site name="tip2" pos="0 0.01 0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="couple"><joint joint="tendon_follower" coef="1"/><joint joint="hinge_a" coef="-0.5"/></fixed>
  </tendon>
  <equality>
    <joint joint1="follower" joint2="hinge_b" polycoef="0.1 0.8 0 0 0"/>
    <tendon tendon1="couple" polycoef="0.05 0 0 0 0"/>
  </equality>
  <actuator>
    <position name="act_slide" joint="slide"/><position name="act_a" joint="hinge_a"/>
    <position name="act_b" joint="hinge_b"/>
  </actuator>
</mujoco>
"""


def test_urdf_refs_anchors_and_mimic_couplings(tmp_path: Path) -> None:
    """Joint refs, off-origin hinge anchors, a rotated root and two couplings (joint and tendon equality) of
    unactuated joints: the URDF's mimic joints follow MuJoCo's constraint manifold."""
    model = mujoco.MjModel.from_xml_string(COUPLED)
    names = {model.actuator_trnid[a, 0]: model.actuator(a).name for a in range(model.nu)}
    sites = [model.site("tip").id, model.site("tip2").id]
    text = model_urdf(model, "coupled", names, sites)
    urdf = load(text, tmp_path, "coupled.urdf")
    assert sorted(urdf.actuated_joint_names) == ["act_a", "act_b", "act_slide"]
    root = ET.fromstring(text)
    assert {
        j.get("name"): j.find("mimic").get("joint") for j in root.findall("joint") if j.find("mimic") is not None
    } == {
        "follower": "act_b",
        "tendon_follower": "act_a",
    }
    rng = np.random.default_rng(0)
    adr = {
        n: model.jnt_qposadr[model.joint(n).id] for n in ("slide", "hinge_a", "hinge_b", "follower", "tendon_follower")
    }
    configs = []
    for _ in range(POSES):
        q = model.qpos0.copy()
        s, a, b = rng.uniform(-0.2, 0.2), rng.uniform(-1, 1), rng.uniform(-1.5, 1.5)
        q[adr["slide"]], q[adr["hinge_a"]], q[adr["hinge_b"]] = s, a, b
        q[adr["follower"]] = 0.1 + 0.8 * b  # on the joint equality (follower, hinge_b have ref 0)
        q[adr["tendon_follower"]] = 0.05 + 0.5 * (a - 0.3)  # tendon length - length0 = 0.05
        configs.append((q, {"act_slide": s, "act_a": a, "act_b": b}))
    data = mujoco.MjData(model)  # the configurations satisfy MuJoCo's own equality constraints
    for q, _ in configs[:3]:
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert rows.sum() == 2 and np.abs(data.efc_pos[rows]).max() < 1e-12
    err = fk_errors(model, urdf, ["tip", "tip2"], configs)
    assert err.max() < 1e-6, err.max()


def test_shipped_urdf_is_a_fresh_export(tmp_path: Path) -> None:
    out = tmp_path / "mpl_right.urdf"
    assert main(["export-urdf", str(out)]) == 0
    assert SHIPPED.read_text() == out.read_text(), (
        f"{SHIPPED} is stale: regenerate it with `hand-retarget export-urdf {SHIPPED.relative_to(REPO)}`"
    )


def test_export_urdf_bad_yaml_is_one_error_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    assert main(["export-urdf", "--hand", str(bad), str(tmp_path / "x.urdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hand-retarget export-urdf: error:") and str(bad) in err[0]
    assert not (tmp_path / "x.urdf").exists()
