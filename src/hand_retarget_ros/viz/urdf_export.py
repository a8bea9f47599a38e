"""URDF export of a compiled hand (core, no rclpy): the MuJoCo model's kinematic tree as a URDF that
``robot_state_publisher`` can turn into TF from ``/hand_model/joint_states`` (docs/urdf.md).

Mapping (MuJoCo -> URDF):

* every body of the hand -> a link of the body's name, whose frame is the MuJoCo body frame; the link ``world``
  is the root, and the bodies under MuJoCo's world hang from it;
* a body's joints -> a revolute (limited hinge), continuous (unlimited hinge), prismatic (slide) or floating
  (free) joint each. A body with several joints (the MPL's ``hand_base`` with three slides, ``palm`` with the
  three wrist hinges) gets an empty intermediate link ``<body>__<joint>`` after every joint but its last; a
  hinge anchored off the body origin (``jnt_pos``) adds a fixed joint that moves the frame back onto the body;
  a body without joints hangs from its parent by a fixed joint ``<body>__fixed``;
* joint names: the actuator name for an actuated joint (the names of ``/hand_model/joint_states``), else
  the MuJoCo joint name; limits from ``jnt_range``; effort from the actuator's (or joint's) force range;
* a joint coupled to another by a joint equality or a two-joint tendon equality -> ``<mimic>`` when it has no
  actuator of its own (an actuated joint is published in joint_states; the coupling stays a comment);
* geoms -> ``<visual>`` (every geom) and ``<collision>`` (geoms with contype or conaffinity set) primitives:
  sphere, box, cylinder; a capsule as a cylinder plus two end spheres (URDF has no capsule); a colliding
  mesh or ellipsoid as the box of its axis-aligned bounding box in the geom frame; visual-only meshes,
  planes and height fields are skipped with a comment; ``<material>`` colours from the geom's (or its
  material's) rgba;
* the frame sites (for a :class:`HandModel`: keypoint, palm and fingertip sites) -> links named after the
  site, each on a fixed joint ``<site>__fixed``, so that URDF forward kinematics can be checked against
  MuJoCo's ``site_xpos``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel

ROOT_LINK = "world"  # the URDF's root link: MuJoCo's world body (robot_state_publisher's fixed frame)
DIGITS = 10  # significant digits of every number written (sub-nanometre on a hand's lengths)
COUPLING_TOL = 0.3  # rad: a limited two-joint tendon whose slack (range / |coef|) is below this counts as coupled

PRIMITIVES = {
    mujoco.mjtGeom.mjGEOM_SPHERE,
    mujoco.mjtGeom.mjGEOM_BOX,
    mujoco.mjtGeom.mjGEOM_CYLINDER,
    mujoco.mjtGeom.mjGEOM_CAPSULE,
}
BOXED = {mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_ELLIPSOID}  # colliding ones: their AABB box


@dataclass(frozen=True)
class Coupling:
    """``q[joint] = multiplier * q[source] + offset``, as MuJoCo's constraint ``source_text`` states it."""

    joint: int
    source: int
    multiplier: float
    offset: float
    source_text: str


@dataclass
class Pose:
    """A rigid transform: ``p_parent = R(quat) p_child + pos`` (quat w, x, y, z)."""

    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quat: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    def __mul__(self, other: Pose) -> Pose:
        rotated = np.zeros(3)
        mujoco.mju_rotVecQuat(rotated, np.asarray(other.pos, float), self.quat)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, self.quat, np.asarray(other.quat, float))
        return Pose(self.pos + rotated, quat)

    def is_identity(self) -> bool:
        return bool(np.allclose(self.pos, 0.0, atol=1e-12) and np.allclose(np.abs(self.quat[0]), 1.0, atol=1e-12))


def num(v: float) -> str:
    """A float as written in the URDF: DIGITS significant digits, no ``-0``, no round-off dust (< 1e-12)."""
    v = float(v)
    if abs(v) < 1e-12:
        return "0"
    return f"{v:.{DIGITS}g}"


def nums(values) -> str:
    return " ".join(num(v) for v in values)


def quat_to_rpy(quat: np.ndarray) -> np.ndarray:
    """URDF ``rpy`` (fixed-axis roll about x, then pitch about y, then yaw about z: R = Rz Ry Rx) of a wxyz quat."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat, float) / np.linalg.norm(quat))
    r = m.reshape(3, 3)
    if abs(r[2, 0]) > 1.0 - 1e-12:  # pitch = ±90°: only yaw - roll (or + roll) is defined; roll = 0
        return np.array([0.0, -math.copysign(math.pi / 2, r[2, 0]), math.atan2(-r[0, 1], r[1, 1])])
    return np.array([math.atan2(r[2, 1], r[2, 2]), math.asin(-r[2, 0]), math.atan2(r[1, 0], r[0, 0])])


def axis_angle_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, float), float(angle))
    return quat


def name_of(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, prefix: str) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"{prefix}{i}"


def couplings(model: mujoco.MjModel, actuated: set[int]) -> tuple[dict[int, Coupling], list[Coupling]]:
    """(mimic couplings by dependent joint, couplings of actuated joints that stay independent).

    Linear joint equalities (``q1 = c0 + c1 q2``), active at qpos0, and two-joint fixed tendons held at a
    length by a tendon equality (or, for the comment only, by a range narrower than COUPLING_TOL)."""
    found: list[Coupling] = []
    for e in range(model.neq):
        coef = model.eq_data[e, :5]
        if not model.eq_active0[e]:
            continue
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[e] >= 0 and not np.any(coef[2:]):
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            q10, q20 = model.qpos0[model.jnt_qposadr[j1]], model.qpos0[model.jnt_qposadr[j2]]
            # MuJoCo: q1 - q1_0 = c0 + c1 (q2 - q2_0)
            off = q10 + coef[0] - coef[1] * q20
            text = f"joint equality {name_of(model, mujoco.mjtObj.mjOBJ_EQUALITY, e, 'equality')}"
            found.append(Coupling(j1, j2, float(coef[1]), float(off), text))
        elif model.eq_type[e] == mujoco.mjtEq.mjEQ_TENDON and model.eq_obj2id[e] < 0:
            pair = tendon_pair(model, int(model.eq_obj1id[e]))
            if pair is not None:
                length = model.tendon_length0[model.eq_obj1id[e]] + coef[0]
                found.extend(pair_couplings(model, pair, length, actuated, f"tendon equality on {pair[4]}"))
    for t in range(model.ntendon):
        pair = tendon_pair(model, t)
        if pair is None or not model.tendon_limited[t]:
            continue
        lo, hi = model.tendon_range[t]
        if (hi - lo) / min(abs(pair[2]), abs(pair[3])) < COUPLING_TOL:
            found.extend(
                pair_couplings(model, pair, 0.5 * (lo + hi), actuated, f"the narrow range of tendon {pair[4]}")
            )
    mimic: dict[int, Coupling] = {}
    independent: list[Coupling] = []
    for c in found:
        if c.joint in actuated or c.joint in mimic:
            independent.append(c)
        else:
            mimic[c.joint] = c
    return mimic, independent


def tendon_pair(model: mujoco.MjModel, t: int) -> tuple[int, int, float, float, str] | None:
    """(joint a, joint b, coef a, coef b, name) of a fixed tendon over exactly two joints, else None."""
    adr, n = model.tendon_adr[t], model.tendon_num[t]
    if n != 2 or any(model.wrap_type[adr + k] != mujoco.mjtWrap.mjWRAP_JOINT for k in range(2)):
        return None
    ja, jb = int(model.wrap_objid[adr]), int(model.wrap_objid[adr + 1])
    return (
        ja,
        jb,
        float(model.wrap_prm[adr]),
        float(model.wrap_prm[adr + 1]),
        name_of(model, mujoco.mjtObj.mjOBJ_TENDON, t, "tendon"),
    )


def pair_couplings(model, pair, length: float, actuated: set[int], text: str) -> list[Coupling]:
    """``ca qa + cb qb = length`` solved for the unactuated joint (for the second one when both or neither are)."""
    ja, jb, ca, cb, _ = pair
    if ja not in actuated and jb in actuated:
        return [Coupling(ja, jb, -cb / ca, length / ca, text)]
    return [Coupling(jb, ja, -ca / cb, length / cb, text)]


class UrdfBuilder:
    """Builds the URDF element tree of one MuJoCo model (see the module docstring for the mapping)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        name: str,
        joint_names: Mapping[int, str] | None = None,
        frame_sites: Sequence[int] = (),
        header: Sequence[str] = (),
    ):
        self.m = model
        self.joint_names = dict(joint_names or {})
        self.frame_sites = list(frame_sites)
        self.robot = ET.Element("robot", name=name)
        for line in header:
            self.robot.append(ET.Comment(f" {line} "))
        self.materials: dict[tuple, str] = {}
        self.link_names: set[str] = set()
        self.joint_elems: set[str] = set()
        self.body_link: dict[int, str] = {0: ROOT_LINK}
        self.actuator_of = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)
                            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}  # fmt: skip
        self.mimic, self.independent = couplings(model, set(self.joint_names) | set(self.actuator_of))

    # --- names ------------------------------------------------------------------------------------
    def joint_name(self, j: int) -> str:
        return self.joint_names.get(j) or name_of(self.m, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")

    def add_link(self, name: str) -> ET.Element:
        if name in self.link_names:
            raise ValueError(f"URDF link name {name!r} is used twice (a body, site or intermediate link)")
        self.link_names.add(name)
        return ET.SubElement(self.robot, "link", name=name)

    def add_joint(self, name: str, kind: str, parent: str, child: str, origin: Pose) -> ET.Element:
        if name in self.joint_elems:
            raise ValueError(f"URDF joint name {name!r} is used twice")
        self.joint_elems.add(name)
        el = ET.SubElement(self.robot, "joint", name=name, type=kind)
        origin_elem(el, origin)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        return el

    # --- the tree ---------------------------------------------------------------------------------
    def build(self) -> ET.Element:
        m = self.m
        self.add_link(ROOT_LINK)
        for b in range(1, m.nbody):
            self.add_body(b)
        for s in self.frame_sites:
            site = name_of(m, mujoco.mjtObj.mjOBJ_SITE, s, "site")
            self.add_link(site)
            pose = Pose(m.site_pos[s].copy(), m.site_quat[s].copy())
            self.add_joint(f"{site}__fixed", "fixed", self.body_link[int(m.site_bodyid[s])], site, pose)
        for c in self.independent:
            self.robot.append(
                ET.Comment(
                    f" {self.joint_name(c.joint)} is coupled to {self.joint_name(c.source)} by {c.source_text} "
                    f"(q = {num(c.multiplier)} q_source + {num(c.offset)}) in MuJoCo; it has an actuator of its own "
                    "and a value in joint_states, so it is an independent joint here "
                )
            )
        ET.indent(self.robot, space="  ")
        return self.robot

    def add_body(self, b: int) -> None:
        m = self.m
        body = name_of(m, mujoco.mjtObj.mjOBJ_BODY, b, "body")
        parent = self.body_link[int(m.body_parentid[b])]
        pending = Pose(m.body_pos[b].copy(), m.body_quat[b].copy())  # parent link -> next joint frame
        joints = range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        if len(joints) == 0:
            self.add_joint(f"{body}__fixed", "fixed", parent, body, pending)
        for k, j in enumerate(joints):
            name = self.joint_name(j)
            jt = mujoco.mjtJoint(m.jnt_type[j])
            ref = m.qpos0[m.jnt_qposadr[j]] if jt in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE) else 0
            axis = m.jnt_axis[j].copy()
            # MuJoCo moves a body by q - qpos0 (the joint's ref); the -ref part goes into the URDF origin
            if jt == mujoco.mjtJoint.mjJNT_HINGE:
                anchor = Pose(m.jnt_pos[j].copy())
                origin = pending * anchor * Pose(quat=axis_angle_quat(axis, -ref))
                after = Pose(-m.jnt_pos[j])  # the hinge turns about the anchor, the body origin follows
            elif jt == mujoco.mjtJoint.mjJNT_SLIDE:
                origin, after = pending * Pose(-ref * axis), Pose()
            elif jt == mujoco.mjtJoint.mjJNT_FREE:
                origin, after = Pose(), Pose()  # MuJoCo's free joint sets the body's world pose outright
            else:
                raise ValueError(f"joint {name!r}: a ball joint has no URDF equivalent")
            last = k == len(joints) - 1
            child = body if last and after.is_identity() else f"{body}__{name}"
            el = self.add_joint(name, self.joint_kind(j), parent, child, origin)
            self.joint_details(el, j)
            if child != body:
                self.add_link(child)
            parent, pending = child, after
            if last and child != body:
                self.add_joint(f"{body}__fixed", "fixed", parent, body, pending)
        self.body_link[b] = body
        self.fill_link(self.add_link(body), b)

    def joint_kind(self, j: int) -> str:
        jt = mujoco.mjtJoint(self.m.jnt_type[j])
        if jt == mujoco.mjtJoint.mjJNT_FREE:
            return "floating"
        if jt == mujoco.mjtJoint.mjJNT_SLIDE:
            return "prismatic"
        return "revolute" if self.m.jnt_limited[j] else "continuous"

    def joint_details(self, el: ET.Element, j: int) -> None:
        m = self.m
        jt = mujoco.mjtJoint(m.jnt_type[j])
        if jt == mujoco.mjtJoint.mjJNT_FREE:
            return
        ET.SubElement(el, "axis", xyz=nums(m.jnt_axis[j]))
        effort = 0.0
        a = self.actuator_of.get(j)
        if a is not None and m.actuator_forcelimited[a]:
            effort = float(np.max(np.abs(m.actuator_forcerange[a]))) * float(abs(m.actuator_gear[a, 0]))
        elif m.jnt_actfrclimited[j]:
            effort = float(np.max(np.abs(m.jnt_actfrcrange[j])))
        if m.jnt_limited[j]:
            lo, hi = m.jnt_range[j]
        elif jt == mujoco.mjtJoint.mjJNT_SLIDE:  # URDF requires a prismatic joint's limits
            lo, hi = -1e3, 1e3
        else:
            lo = hi = None
        limit = {"effort": num(effort), "velocity": "0"}  # MuJoCo has no velocity limit: 0 = not given
        if lo is not None:
            limit = {"lower": num(lo), "upper": num(hi), **limit}
        ET.SubElement(el, "limit", **limit)
        dof = m.jnt_dofadr[j]
        ET.SubElement(el, "dynamics", damping=num(m.dof_damping[dof]), friction=num(m.dof_frictionloss[dof]))
        c = self.mimic.get(j)
        if c is not None:
            ET.SubElement(
                el, "mimic", joint=self.joint_name(c.source), multiplier=num(c.multiplier), offset=num(c.offset)
            )

    # --- link contents ------------------------------------------------------------------------------
    def fill_link(self, link: ET.Element, b: int) -> None:
        m = self.m
        if m.body_mass[b] > 0:
            inertial = ET.SubElement(link, "inertial")
            origin_elem(inertial, Pose(m.body_ipos[b].copy(), m.body_iquat[b].copy()))
            ET.SubElement(inertial, "mass", value=num(m.body_mass[b]))
            ixx, iyy, izz = m.body_inertia[b]
            ET.SubElement(inertial, "inertia", ixx=num(ixx), ixy="0", ixz="0", iyy=num(iyy), iyz="0", izz=num(izz))
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            self.add_geom(link, g)

    def add_geom(self, link: ET.Element, g: int) -> None:
        m = self.m
        gname = name_of(m, mujoco.mjtObj.mjOBJ_GEOM, g, "geom")
        gt = mujoco.mjtGeom(m.geom_type[g])
        colliding = bool(m.geom_contype[g] or m.geom_conaffinity[g])
        pose = Pose(m.geom_pos[g].copy(), m.geom_quat[g].copy())
        size = m.geom_size[g]
        parts: list[tuple[str, Pose, str, dict[str, str]]] = []  # (element name, pose, shape, shape attributes)
        if gt == mujoco.mjtGeom.mjGEOM_SPHERE:
            parts.append((gname, pose, "sphere", {"radius": num(size[0])}))
        elif gt == mujoco.mjtGeom.mjGEOM_BOX:
            parts.append((gname, pose, "box", {"size": nums(2 * size[:3])}))
        elif gt == mujoco.mjtGeom.mjGEOM_CYLINDER:
            parts.append((gname, pose, "cylinder", {"radius": num(size[0]), "length": num(2 * size[1])}))
        elif gt == mujoco.mjtGeom.mjGEOM_CAPSULE:  # URDF has no capsule: a cylinder and a sphere at each end
            parts.append((gname, pose, "cylinder", {"radius": num(size[0]), "length": num(2 * size[1])}))
            for k, end in enumerate((-1.0, 1.0)):
                cap = pose * Pose(np.array([0.0, 0.0, end * size[1]]))
                parts.append((f"{gname}__cap{k}", cap, "sphere", {"radius": num(size[0])}))
        elif gt in BOXED and colliding:
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            link.append(ET.Comment(f" {gname}: {gt.name[7:].lower()} geom as the box of its bounding box "))
            parts.append((gname, pose * Pose(centre.copy()), "box", {"size": nums(2 * half)}))
        else:
            why = "visual-only " if gt in BOXED else ""
            link.append(ET.Comment(f" {gname}: {why}{gt.name[7:].lower()} geom skipped "))
            return
        material = self.material(g)
        for part, part_pose, shape, attrs in parts:
            kinds = ("visual", "collision") if colliding else ("visual",)
            for kind in kinds:
                el = ET.SubElement(link, kind, name=part)
                origin_elem(el, part_pose)
                geometry = ET.SubElement(el, "geometry")
                ET.SubElement(geometry, shape, **attrs)
                if kind == "visual":
                    ET.SubElement(el, "material", name=material)

    def material(self, g: int) -> str:
        """Name of the top-level ``<material>`` with geom ``g``'s colour (its material's rgba, if it has one)."""
        m = self.m
        mat = m.geom_matid[g]
        rgba = m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]
        key = tuple(round(float(v), 4) for v in rgba)
        if key not in self.materials:
            name = (
                name_of(m, mujoco.mjtObj.mjOBJ_MATERIAL, mat, "material")
                if mat >= 0
                else "rgba_" + "_".join(f"{v:g}" for v in key)
            )
            while name in self.materials.values():
                name += "_"
            self.materials[key] = name
            el = ET.Element("material", name=name)
            ET.SubElement(el, "color", rgba=" ".join(f"{v:g}" for v in key))
            # top-level materials first, after the header comments
            self.robot.insert(sum(1 for c in self.robot if c.tag is ET.Comment or c.tag == "material"), el)
        return self.materials[key]


def origin_elem(parent: ET.Element, pose: Pose) -> None:
    ET.SubElement(parent, "origin", xyz=nums(pose.pos), rpy=nums(quat_to_rpy(pose.quat)))


def model_urdf(
    model: mujoco.MjModel,
    name: str,
    joint_names: Mapping[int, str] | None = None,
    frame_sites: Sequence[int] = (),
    header: Sequence[str] = (),
) -> str:
    """URDF text of a compiled MuJoCo model: joint ``j`` named ``joint_names[j]`` (default: its MuJoCo name),
    the sites ``frame_sites`` as fixed links, ``header`` lines as comments at the top."""
    robot = UrdfBuilder(model, name, joint_names, frame_sites, header).build()
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def frame_site_names(hand: HandModel) -> list[str]:
    """The sites a hand's URDF carries as links: keypoints (MANO order), palm point, fingertips; no repeats."""
    names = [*hand.kp_site_names, hand.palm_site_name, *hand.tip_site_names]
    return list(dict.fromkeys(n for n in names if n is not None))


def hand_urdf(hand: HandModel) -> str:
    """URDF text of a hand: joints named as in ``/hand_model/joint_states`` (the actuator names), the hand's
    keypoint, palm and fingertip sites as links, the hand's root body under the link ``world``."""
    m = hand.model
    names = {int(j): n for j, n in zip(hand.act_joint_ids, hand.actuator_names)}
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in frame_site_names(hand)]
    header = [
        f"URDF of the hand {hand.mapping.name} ({Path(hand.mapping.mjcf).name}), generated by "
        "`hand-retarget export-urdf`; do not edit (docs/urdf.md).",
        "Root link: world. Joint names = the actuator names of /hand_model/joint_states; "
        "MuJoCo capsules are cylinders + 2 spheres; velocity=0 means no limit given.",
    ]
    return model_urdf(m, hand.mapping.name, names, sites, header)


def write_hand_urdf(hand: HandModel, path: str | Path) -> Path:
    """Write :func:`hand_urdf` to ``path`` (parent folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(hand_urdf(hand))
    return path
