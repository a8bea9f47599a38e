"""Config-driven hand: a hand-mapping YAML names the MJCF, keypoint sites, actuator order, E_task
points and neutral pose, so another MJCF hand needs a YAML only (dex-retargeting style)."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import mujoco
import numpy as np

from hand_retarget_ros.config import ConfigError
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.couplings import Couplings, find_couplings, find_mimic_joints
from hand_retarget_ros.model.energies import default_joint_weights
from hand_retarget_ros.model.hand_mapping import HandMapping, spec_setting
from hand_retarget_ros.model.pads import pad_depths
from hand_retarget_ros.model.reach import check_reach
from hand_retarget_ros.model.scene import SceneConfig, add_scene

POINT_SITE_RADIUS = 0.004  # m, the keypoint / palm / tip sites the loader adds
BASE_JOINTS = ("base_x", "base_y", "base_z", "base_rz", "base_ry", "base_rx")  # slides, then hinges z-y-x


@contextlib.contextmanager
def _quiet_empty_prefix():
    """Swallow MuJoCo's "Attaching a spec with an empty prefix ..." warning (printed to stdout by the
    default handler) that add_base's re-attach triggers on attach and compile; others pass through."""
    prev = mujoco.get_mju_user_warning()

    def handler(msg: str) -> None:
        if "empty prefix" in msg:
            return
        if prev is not None:
            prev(msg)
        else:
            warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
            yield
    finally:
        mujoco.set_mju_user_warning(prev)


def _add_point_site(spec: mujoco.MjSpec, entry, name: str) -> str | None:
    if entry is None:
        return None
    if isinstance(entry, str):
        return entry
    body = spec.body(entry["body"])
    if body is None:
        raise ValueError(f"hand mapping names body {entry['body']!r} which the MJCF lacks")
    site = body.add_site(name=name, pos=entry.get("pos", [0, 0, 0]))
    # explicit, whatever defaults the body's childclass (or the file's main class) sets for sites
    site.type = mujoco.mjtGeom.mjGEOM_SPHERE
    site.size = [POINT_SITE_RADIUS, 0, 0]
    site.group = 4
    site.rgba = [1.0, 0.3, 0.1, 0.5]
    site.material = ""
    site.quat = [1.0, 0.0, 0.0, 0.0]
    return name


class HandModel:
    """A compiled hand (+ optional scene) with the index maps the retargeting core needs."""

    def __init__(self, mapping: HandMapping | str | Path, scene: SceneConfig | None = None):
        self.mapping = mapping if isinstance(mapping, HandMapping) else HandMapping.from_yaml(mapping)
        self.scene = scene
        spec = self._build_spec()
        self.spec = spec
        with _quiet_empty_prefix():
            self.model = spec.compile()
        self._index()
        self._base_gains()
        # (6,) how far each task point (palm, thumb..little tips) lies inside its pad: the optimiser measures
        # contact from the pad's surface, whichever point of the finger the hand's file marks as its tip
        qpos = self.model.qpos0.copy()
        self.set_actions_qpos(qpos, self.neutral_actions)
        tips = np.where(self.task_mask[1:] > 0, self.task_site_ids_filled[1:], -1)
        self.task_pad_depth = np.concatenate([[0.0], pad_depths(self.model, qpos, tips)])
        if self.scene is not None and self.object_body >= 0:  # a base that cannot bring the palm there is refused
            check_reach(self)

    # --- construction -------------------------------------------------------------------------
    def _build_spec(self) -> mujoco.MjSpec:
        mp = self.mapping
        if not Path(mp.mjcf).is_file():
            raise FileNotFoundError(f"hand mapping {mp.name}: model file {mp.mjcf} not found")
        spec = mujoco.MjSpec.from_file(str(mp.mjcf))  # .xml (MJCF) or .urdf
        for k, v in (mp.compiler or {}).items():  # first: add_base's copy of the spec compiles with them
            spec_setting(spec.compiler, "compiler", k, v, f"hand mapping {mp.name}")
        root_name = mp.root_body or spec.worldbody.first_body().name
        self.base_joint_names = (list(BASE_JOINTS) if mp.add_base else []) + list(mp.base_joints or [])
        self.auto_gain_actuators: list[str] = []
        if mp.strip_world:
            self._strip_world(spec, root_name)
        for jn, rng in mp.joint_ranges.items():
            j = spec.joint(jn)
            if j is None or len(rng) != 2 or not rng[0] < rng[1]:
                raise ConfigError(
                    f"needs a joint of the model and [lower < upper], got {rng!r}", None, f"joint_ranges.{jn}"
                )
            j.range = [float(v) for v in rng]
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        if mp.add_base:
            self._add_base(spec, root_name)
        if mp.replace_actuators:
            if mp.add_actuators is None:
                raise ValueError(f"hand mapping {mp.name}: replace_actuators needs add_actuators")
            gone = {a.name for a in spec.actuators}
            for a in list(spec.actuators):
                spec.delete(a)
            for sen in list(spec.sensors):  # e.g. actuatorfrc sensors of the deleted actuators
                if sen.objtype == mujoco.mjtObj.mjOBJ_ACTUATOR and sen.objname in gone:
                    spec.delete(sen)
        self.kp_site_names = [_add_point_site(spec, e, f"hr_kp_{i}") for i, e in enumerate(mp.keypoints)]
        self.palm_site_name = _add_point_site(spec, mp.palm_point, "hr_palm")
        self.tip_site_names = [_add_point_site(spec, e, f"hr_tip_{i}") for i, e in enumerate(mp.tip_points)]
        if mp.add_actuators is not None:
            kp = float(mp.add_actuators.get("kp", 5.0))
            kv = float(mp.add_actuators.get("kv", 0.1 * kp))
            auto = "base_kp" not in mp.add_actuators  # base gains from the model's mass (base_gains)
            base_kp = [float(v) for v in mp.add_actuators.get("base_kp", [1.0, 1.0])]
            base_kv = [float(v) for v in mp.add_actuators.get("base_kv", [0.0, 0.0])]
            actuated = {a.target for a in spec.actuators}
            # a joint another drives through a linear joint equality (a URDF <mimic>) follows it: no servo of its own
            actuated |= {
                e.name1
                for e in spec.equalities
                if e.type == mujoco.mjtEq.mjEQ_JOINT and e.active and e.name2 and not any(e.data[2:5])
            }
            for j in spec.joints:
                if j.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE) and j.name not in actuated:
                    if j.name in self.base_joint_names:
                        k = int(j.type == mujoco.mjtJoint.mjJNT_HINGE)
                        jkp, jkv = base_kp[k], base_kv[k]
                        if auto:
                            self.auto_gain_actuators.append(j.name)
                    else:
                        jkp, jkv = kp, kv
                    a = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
                    a.set_to_position(kp=jkp, kv=jkv)
                    if j.range[1] > j.range[0]:
                        a.ctrlrange = j.range
                        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if not self.self_collision:
            self._no_self_collision(spec)
        if mp.gravcomp:
            root = spec.body("hr_base") if mp.add_base else spec.body(root_name)
            for b in [root] + list(root.find_all(mujoco.mjtObj.mjOBJ_BODY)):
                b.gravcomp = 1.0
        if self.scene is not None:
            add_scene(spec, self.scene)
        for k, v in (mp.option or {}).items():  # after the scene: the hand's own options win over its physics
            spec_setting(spec.option, "option", k, v, f"hand mapping {mp.name}")
        return spec

    @property
    def self_collision(self) -> bool:
        """Whether the hand's own geoms collide with each other (``HandMapping.self_collision`` resolved)."""
        sc = self.mapping.self_collision
        return sc if sc is not None else Path(self.mapping.mjcf).suffix.lower() != ".urdf"

    @staticmethod
    def _no_self_collision(spec: mujoco.MjSpec) -> None:
        """Every colliding geom of the hand (the spec before the scene is added) on contype 2, conaffinity 1: it
        collides with the scene's table and object (contype 1) and not with the hand's other geoms, the masks of our
        MPL MJCF.  Explicit contact pairs are kept.  On the LEAP's 74 collision boxes it takes a step near the grasp
        from 84 to 61 us (3 of its 5 contacts there were finger against finger)."""
        for g in spec.geoms:
            if g.contype or g.conaffinity:
                g.contype, g.conaffinity = 2, 1

    @staticmethod
    def _strip_world(spec: mujoco.MjSpec, root_name: str) -> None:
        """Remove everything under <worldbody> but the hand's root subtree (cameras and lights stay)."""
        wb = spec.worldbody
        for b in list(wb.bodies):
            if b.name != root_name:
                spec.delete(b)
        for e in list(wb.geoms) + list(wb.sites):
            spec.delete(e)

    def _add_base(self, spec: mujoco.MjSpec, root_name: str) -> None:
        """Put the root body under 3 slides + 3 hinges (z-y-x, world-aligned at base_pos).

        MjSpec cannot re-parent a body inside one spec (attach_body refuses a body of the same spec),
        so the root subtree is deleted and re-attached from a deep copy of the spec; the copy's assets
        are dropped first so that the subtree binds to the (identical) ones still in ``spec``.
        Actuators, tendons, sensors, contact pairs, excludes and equalities that reference the subtree
        travel with it."""
        mp = self.mapping
        if spec.body(root_name) is None:
            raise ValueError(f"hand mapping {mp.name}: root body {root_name!r} not in the model")
        if spec.body(root_name).parent.name != "world":
            raise ValueError(f"hand mapping {mp.name}: root body {root_name!r} must be a child of the world")
        src = spec.copy()
        for assets in (src.meshes, src.materials, src.textures, src.hfields, src.skins):
            for a in list(assets):
                src.delete(a)
        spec.delete(spec.body(root_name))  # cascades to actuators, tendons, sensors ... of the subtree
        for k in list(spec.keys):  # keyframes no longer match nq
            spec.delete(k)
        root = src.body(root_name)
        for j in list(root.joints):  # a floating hand's free joint: the added base replaces it
            if j.type == mujoco.mjtJoint.mjJNT_FREE:
                src.delete(j)
        if mp.reset_root_pose:
            root.pos = [0.0, 0.0, 0.0]
            root.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
            root.quat = [1.0, 0.0, 0.0, 0.0]
        base = spec.worldbody.add_body(name="hr_base", pos=mp.base_pos)
        chain = base
        for jn, (jt, axis, rng) in zip(
            BASE_JOINTS,
            [
                ("slide", [1, 0, 0], [-0.3, 0.3]),
                ("slide", [0, 1, 0], [-0.3, 0.3]),
                ("slide", [0, 0, 1], [-0.3, 0.3]),
                ("hinge", [0, 0, 1], [-np.pi, np.pi]),
                ("hinge", [0, 1, 0], [-1.5, 1.5]),
                ("hinge", [1, 0, 0], [-np.pi, np.pi]),
            ],
        ):
            if jn != "base_x":
                chain = chain.add_body(name=f"hr_{jn}")
            chain.mass, chain.inertia = 0.05, [1e-5, 1e-5, 1e-5]
            chain.explicitinertial = True
            chain.add_joint(
                name=jn,
                type=getattr(mujoco.mjtJoint, f"mjJNT_{jt.upper()}"),
                axis=axis,
                range=rng,
                damping=5.0 if jt == "slide" else 1.0,
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            )
        frame = chain.add_frame(quat=mp.base_quat)
        with _quiet_empty_prefix():  # names are kept on purpose
            frame.attach_body(root, "", "")

    def _index(self) -> None:
        m = self.model
        mp = self.mapping
        names = mp.actuators or [m.actuator(i).name for i in range(m.nu)]
        self.actuator_names: list[str] = list(names)
        ids = []
        for n in names:
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
            if i < 0:
                raise ValueError(f"hand mapping {mp.name}: actuator {n!r} not in the model")
            if m.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT:
                raise ValueError(f"actuator {n!r} must drive a joint directly (position target = joint angle)")
            ids.append(i)
        self.act_ids = np.array(ids)
        self.n_act = len(ids)
        jnt = m.actuator_trnid[self.act_ids, 0]
        self.act_joint_ids = jnt
        self.act_qposadr = m.jnt_qposadr[jnt]
        self.act_dofadr = m.jnt_dofadr[jnt]
        lo = m.actuator_ctrlrange[self.act_ids, 0].copy()
        hi = m.actuator_ctrlrange[self.act_ids, 1].copy()
        lim = m.actuator_ctrllimited[self.act_ids].astype(bool)
        jlo, jhi = m.jnt_range[jnt, 0], m.jnt_range[jnt, 1]
        jl = m.jnt_limited[jnt].astype(bool)
        lo = np.where(lim, np.where(jl, np.maximum(lo, jlo), lo), np.where(jl, jlo, -np.pi))  # a ctrlrange, within
        hi = np.where(lim, np.where(jl, np.minimum(hi, jhi), hi), np.where(jl, jhi, np.pi))  # the joint's range
        self.lower, self.upper = lo, hi
        # the file's tendon and equality couplings among the actuated joints: actions are kept on them (``clip``)
        self.couplings = Couplings(find_couplings(m, jnt, lo, hi), lo, hi, self.actuator_stiffness())
        self.mimic = find_mimic_joints(m, jnt)
        base = set(BASE_JOINTS) | set(self.base_joint_names)
        for n in self.base_joint_names:
            if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) < 0:
                raise ValueError(f"hand mapping {mp.name}: base joint {n!r} not in the model")
        self.is_base = np.array([m.joint(j).name in base for j in jnt])
        self.base_idx = {m.joint(j).name: k for k, j in enumerate(jnt) if m.joint(j).name in base}

        def sid(name):
            if name is None:
                return -1
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
            if i < 0:
                raise ValueError(f"hand mapping {mp.name}: site {name!r} not in the model")
            return i

        self.kp_site_ids = np.array([sid(n) for n in self.kp_site_names])
        self.kp_mask = self.kp_site_ids >= 0
        if not self.kp_mask[0]:
            raise ValueError(f"hand mapping {mp.name}: the wrist keypoint (index 0) is required")
        self.kp_site_ids_filled = np.where(self.kp_mask, self.kp_site_ids, self.kp_site_ids[0])
        self.task_site_ids = np.array([sid(self.palm_site_name)] + [sid(n) for n in self.tip_site_names])
        self.task_mask = (self.task_site_ids >= 0).astype(float)
        self.task_site_ids_filled = np.where(self.task_site_ids >= 0, self.task_site_ids, self.kp_site_ids[0])
        self.bone_mask = self.kp_mask[sk.BONE_CHILD] & self.kp_mask[sk.PARENT[sk.BONE_CHILD]]
        self.angle_mask = self.kp_mask[sk.ANGLE_TRIPLETS].all(axis=1).astype(float)
        jw = np.asarray(mp.joint_weights, float) if mp.joint_weights else None
        self.joint_weights = (jw if jw is not None else default_joint_weights()) * self.kp_mask
        self.neutral_actions = self._neutral()
        # the model's bone lengths are constant for rigid links: read them once at the neutral pose
        d = mujoco.MjData(m)
        self.set_actions_qpos(d.qpos, self.neutral_actions)
        mujoco.mj_kinematics(m, d)
        self.bone_lengths = sk.bone_lengths(self.keypoints(d))
        self.bone_lengths[~self.bone_mask] = 0.0
        # scene indices
        self.object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        if self.object_body >= 0:
            self.object_qposadr = m.jnt_qposadr[m.body_jntadr[self.object_body]]
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object_geom")
            self.object_geom = g
            self.object_shape = self.scene.object.shape
            self.object_size = np.array(self.scene.object.size)

    def actuator_inertias(self) -> np.ndarray:
        """(n_act,) the mass (slide, kg) or inertia (hinge, kg m^2) each actuator's joint moves at the neutral pose:
        the joint's diagonal entry of the joint-space inertia matrix (armature included)."""
        m = self.model
        d = mujoco.MjData(m)
        self.set_actions_qpos(d.qpos, self.neutral_actions)
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        return full[self.act_dofadr, self.act_dofadr]

    def actuator_stiffness(self) -> np.ndarray:
        """(n_act,) each actuator's servo stiffness on its joint, |kp| gear^2 (N/m or N m/rad), as the model has it
        now (automatic base gains are set after ``_index``)."""
        m = self.model
        gear = m.actuator_gear[self.act_ids, 0]
        return np.abs(m.actuator_gainprm[self.act_ids, 0]) * gear * gear

    def tip_stiffness(self) -> np.ndarray:
        """(5,) N/m: each fingertip point's stiffness (thumb..little; nan where the hand has none) in its softest
        direction, from its finger's servos alone (the base held), at the neutral pose: 1 / the largest eigenvalue of
        J K^-1 J^T, for the point's Jacobian J on the finger joints and their servo stiffness K (kp gear^2). A
        position servo grips with this times how far inside the object its target is."""
        m = self.model
        d = mujoco.MjData(m)
        self.set_actions_qpos(d.qpos, self.neutral_actions)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        k = self.actuator_stiffness()
        fingers = ~self.is_base & (k > 0)
        out = np.full(5, np.nan)
        jac = np.zeros((3, m.nv))
        for t in range(5):
            sid = self.task_site_ids[t + 1]
            if sid < 0:
                continue
            mujoco.mj_jacSite(m, d, jac, None, sid)
            j = jac[:, self.act_dofadr[fingers]]
            compliance = float(np.linalg.eigvalsh((j / k[fingers]) @ j.T)[-1])
            out[t] = 1.0 / compliance if compliance > 0 else np.inf
        return out

    def base_masses(self) -> dict[str, float]:
        """Base actuator -> :meth:`actuator_inertias`' entry for it."""
        inertia = self.actuator_inertias()
        return {self.actuator_names[k]: float(inertia[k]) for k in np.flatnonzero(self.is_base)}

    def _base_gains(self) -> None:
        """Gains of the base's position actuators: automatic ones (add_actuators without base_kp) become
        kp = M w^2, kv = 2 M w - c (critically damped at w = 2 pi base_hz for the mass M the joint moves and the
        joint's own damping c, w capped at 0.2 / timestep so that the integrator resolves it); where c alone
        overdamps that, kp = c w (at most M (0.5 / timestep)^2), kv = 0, so the servo still settles within
        about 1 / w (the Adroit's file damps its rotations with c = 20 against M = 0.011 kg m^2: kp = M w^2 took
        11 s to turn the hand). Given gains are checked (kp dt^2 / M <= 1)."""
        m, mp = self.model, self.mapping
        if not self.is_base.any():
            return
        dt = float(m.opt.timestep)
        masses = self.base_masses()
        hz = float((mp.add_actuators or {}).get("base_hz", 2.0))
        w = min(2 * np.pi * hz, 0.2 / dt)
        euler = m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        for k in np.flatnonzero(self.is_base):
            name, a = self.actuator_names[k], self.act_ids[k]
            mass = masses[name]
            if name in self.auto_gain_actuators:
                c = float(m.dof_damping[self.act_dofadr[k]])
                kp = max(mass * w * w, min(c * w, mass * (0.5 / dt) ** 2))
                kv = max(0.0, 2.0 * np.sqrt(kp * mass) - c)
                m.actuator_gainprm[a, 0] = kp
                m.actuator_biasprm[a, 1:3] = [-kp, -kv]
                act = self.spec.actuator(name)  # the spec too, should anyone compile it again
                act.set_to_position(kp=kp, kv=kv)
                continue
            kp, kv = float(m.actuator_gainprm[a, 0]), -float(m.actuator_biasprm[a, 2])
            if kp * dt * dt / mass > 1.0 or (euler and kv * dt / mass > 2.0):  # w dt > 1; explicit damping
                raise ConfigError(
                    f"hand mapping {mp.name}: base actuator {name!r} (kp {kp:g}, kv {kv:g}) is unstable at timestep "
                    f"{dt:g} s for the {mass:.3g} it moves (need kp dt^2/M <= 1 and, with the Euler integrator, "
                    f"kv dt/M <= 2); lower add_actuators.base_kp/base_kv, drop them for automatic gains, "
                    "or set option.timestep",
                    None,
                    "add_actuators.base_kp",
                )

    def _neutral(self) -> np.ndarray:
        a = np.clip(np.zeros(self.n_act), self.lower, self.upper)
        for n, v in self.mapping.neutral.items():
            if n not in self.actuator_names:
                raise ValueError(f"neutral pose names unknown actuator {n!r}")
            a[self.actuator_names.index(n)] = v
        return a

    # --- accessors ----------------------------------------------------------------------------
    def set_actions_qpos(self, qpos: np.ndarray, actions: np.ndarray) -> None:
        """Write actions (joint targets) into qpos (..., nq) in place: the kinematic reading of an action. A joint
        that follows an actuated one by a joint equality (``mimic``) is written too."""
        qpos[..., self.act_qposadr] = actions
        mm = self.mimic
        if mm is not None:
            qpos[..., mm.qposadr] = mm.offset + mm.multiplier * np.asarray(actions)[..., mm.source]

    def clip(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` (..., n_act) within the joint ranges and on the file's couplings (``couplings``): where the
        simulator's servos can put the joints, so that a kinematic reading of them is the physical one."""
        if len(self.couplings):
            return self.couplings.project(actions)
        return np.clip(actions, self.lower, self.upper)

    def keypoints(self, data: mujoco.MjData) -> np.ndarray:
        """The model's 21 keypoints (observation y), world frame; missing ones repeat the wrist."""
        return data.site_xpos[self.kp_site_ids_filled].copy()

    def task_points(self, data: mujoco.MjData) -> np.ndarray:
        """Palm centre + 5 fingertips (6, 3)."""
        return data.site_xpos[self.task_site_ids_filled].copy()

    def object_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        a = self.object_qposadr
        return data.qpos[a : a + 3].copy(), data.qpos[a + 3 : a + 7].copy()

    def describe(self) -> dict:
        m = self.model
        return {
            "name": self.mapping.name,
            "mjcf": str(self.mapping.mjcf),
            "actuators": [
                {"name": n, "lower": float(lo), "upper": float(hi)}
                for n, lo, hi in zip(self.actuator_names, self.lower, self.upper)
            ],
            "keypoints": {sk.JOINT_NAMES[i]: n for i, n in enumerate(self.kp_site_names)},
            "task_points": [self.palm_site_name] + list(self.tip_site_names),
            "couplings": [r.as_dict(self.actuator_names) for r in self.couplings.rows],
            "mimic": []
            if self.mimic is None
            else [
                {
                    "joint": m.joint(j).name,
                    "follows": self.actuator_names[k],
                    "offset": float(o),
                    "multiplier": float(c),
                }
                for j, k, o, c in zip(self.mimic.joint_ids, self.mimic.source, self.mimic.offset, self.mimic.multiplier)
            ],
            "self_collision": self.self_collision,
            "objects": [
                {
                    "name": m.body(m.geom_bodyid[g]).name,
                    "geom": m.geom(g).name,
                    "type": mujoco.mjtGeom(m.geom_type[g]).name[7:].lower(),
                    "size": m.geom_size[g].tolist(),
                }
                for g in range(m.ngeom)
                if m.geom_bodyid[g] == self.object_body or m.geom(g).name == "table"
            ],
        }
