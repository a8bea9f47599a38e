"""Particle evaluation: actions -> (model keypoints y, signed contact distances), two modes.

``kinematic``: qpos of the actuated joints set to the particle's targets, ``mj_kinematics``, distances
to the object where it is now.  Ignores dynamics entirely: actuator lag, gravity, contact forces,
penetration (fingers may pass through the object) and the object's reaction.
``physics`` (paper-faithful, the authors' code): from the frame's full sim state, hold the particle's
targets for ``horizon`` seconds with ``mujoco.rollout`` on native threads, then read keypoints and
distances from the final state.  Captures collisions, object motion and actuator dynamics; ignores
nothing the simulator models, at ``horizon/dt`` steps per particle.
"""

from __future__ import annotations

import copy
from typing import Protocol

import mujoco
import numpy as np
from mujoco import rollout

from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.held_object import ContactGroups, carried_pose, is_held, relative_pose
from hand_retarget_ros.model.object_distance import signed_distance
from hand_retarget_ros.model.sim import FULL_STATE, quat_to_mat

MODES = ("kinematic", "physics")


class Evaluator(Protocol):
    def set_state(self, state: np.ndarray) -> None: ...
    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class KinematicEvaluator:
    """Forward kinematics per particle on one reused MjData.

    Single-threaded on purpose, whatever ``nthread`` a caller asks for: mj_kinematics releases the GIL,
    but on a hand model a call is ~2 us and the Python around each call (qpos in, site_xpos out) holds
    the GIL for about as long, so two Python threads splitting the batch contend for the GIL and run no
    faster than one (measured: bench/bench_pso.py, the kinematic threads=2 row and its GIL line).  The
    loop is therefore kept as lean as Python allows: cached views of d.qpos / d.site_xpos (each
    attribute access builds a new array), np.copyto in and out, one full site_xpos copy per particle
    into a reused (N, nsite, 3) buffer, and the keypoint / task-site selection done once, vectorised.
    """

    def __init__(self, hand: HandModel, carry_held: bool = False):
        self.hand = hand
        self.model = hand.model
        self.data = mujoco.MjData(self.model)
        self.carry_held = carry_held
        self.groups = ContactGroups(hand)
        self.held = False
        self._rel = (np.zeros(3), np.eye(3))
        self._palm_buf = np.empty((0, 12))
        self.nq = self.model.nq
        self._qpos = self.data.qpos  # views into the MjData's buffers, valid for its lifetime
        self._site_xpos = self.data.site_xpos
        self._q0 = self.data.qpos.copy()  # qpos of the frame's state
        self._qbuf = np.empty((0, self.nq))  # particles' qpos, reused (grown on demand)
        self._sbuf = np.empty((0, self.model.nsite, 3))  # particles' site_xpos, reused

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, self.data, np.asarray(state, float), FULL_STATE)
        h = self.hand
        self._q0 = self.data.qpos.copy()
        self._frame_object()
        if self.carry_held and h.object_body >= 0:
            m, d = self.model, self.data
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            self.held = is_held(self.groups.in_contact(d))
            pb = self.groups.palm_body
            self._rel = relative_pose(d.xpos[pb], d.xmat[pb].reshape(3, 3), self.obj_pos, self.obj_rot)

    def _frame_object(self) -> None:
        """The object's pose in the frame's qpos (``_q0``), not carried (``held`` False)."""
        a = self.hand.object_qposadr
        self.obj_pos, self.obj_rot = self._q0[a : a + 3].copy(), quat_to_mat(self._q0[a + 3 : a + 7])
        self.held = False

    def _points(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (N, 21, 3) and task points (N, 6, 3) for N full qpos vectors (fresh arrays)."""
        h, m, d = self.hand, self.model, self.data
        n = qpos.shape[0]
        if self._sbuf.shape[0] < n:
            self._sbuf = np.empty((n, m.nsite, 3))
        sites = self._sbuf[:n]
        q, xs, kin, copyto = self._qpos, self._site_xpos, mujoco.mj_kinematics, np.copyto
        if self.held:  # the palm body's pose per particle too: the held object is carried with it
            if self._palm_buf.shape[0] < n:
                self._palm_buf = np.empty((n, 12))
            palm = self._palm_buf[:n]
            pb = self.groups.palm_body
            xpos, xmat = d.xpos[pb], d.xmat[pb]
            for row, out, po in zip(qpos, sites, palm):
                copyto(q, row)
                kin(m, d)
                copyto(out, xs)
                po[:3], po[3:] = xpos, xmat
            self._carried = carried_pose(palm[:, :3], palm[:, 3:].reshape(n, 3, 3), *self._rel)
        else:
            for row, out in zip(qpos, sites):  # mj_kinematics is 2 us: the loop is the batched form at swarm sizes
                copyto(q, row)
                kin(m, d)
                copyto(out, xs)
        # np.take, not sites[:, ids]: a C-contiguous copy (the fancy-indexed result is a transposed layout,
        # and numpy's reductions downstream would then round differently from the per-particle original)
        return np.take(sites, h.kp_site_ids_filled, axis=1), np.take(sites, h.task_site_ids_filled, axis=1)

    def _particle_qpos(self, actions: np.ndarray) -> np.ndarray:
        """(N, nq): the frame's qpos with each particle's actions written in (a reused buffer)."""
        n = actions.shape[0]
        if self._qbuf.shape[0] < n:
            self._qbuf = np.empty((n, self.nq))
        qpos = self._qbuf[:n]
        qpos[:] = self._q0
        self.hand.set_actions_qpos(qpos, actions)
        return qpos

    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = self.hand
        kp, tp = self._points(self._particle_qpos(actions))
        sd = signed_distance(tp, h.object_shape, h.object_size, *self._object_pose()) - h.task_pad_depth
        return kp, sd

    def state_distances(self) -> np.ndarray:
        """(6,) signed distances of the task points (palm centre, fingertips) to the object in the frame's state."""
        h = self.hand
        _, tp = self._points(self._q0[None])
        return signed_distance(tp, h.object_shape, h.object_size, *self._object_pose())[0] - h.task_pad_depth

    def _object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's position and rotation matrix the last ``evaluate`` measured against: the frame's, or
        while held (``carry_held``) per particle (N, 3), (N, 3, 3), carried with the palm."""
        return self._carried if self.held else (self.obj_pos, self.obj_rot)


#: a coarse rollout step stays at most this share of the position servos' explicit stability limit 2 / omega
STEP_SAFETY = 0.5


def joint_servos(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness (N m / rad, gear included) and DOF id of each actuator that drives a joint directly."""
    joint = model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT
    kp = model.actuator_gainprm[joint, 0] * model.actuator_gear[joint, 0] ** 2
    return kp, model.jnt_dofadr[model.actuator_trnid[joint, 0]]


def servo_step_limit(model: mujoco.MjModel) -> float:
    """The step (s) above which the stiffest position servo of ``model`` goes unstable: 2 / omega of its joint,
    omega = sqrt(kp / M_ii) with M_ii the joint's diagonal inertia (armature included) at qpos0. The servos'
    damping is not limited here: the coarse rollouts integrate it implicitly (``coarse_model``)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    m_full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, m_full)
    kp, dof = joint_servos(model)
    inertia = np.diag(m_full)[dof]
    ok = (kp > 0) & (inertia > 0)
    if not ok.any():
        return float("inf")
    return float(2.0 / np.sqrt(kp[ok] / inertia[ok]).max())


#: joint friction loss whose pull on its position servo's setpoint (frictionloss / kp) stays below this (rad) is
#: left out of the check's rollouts: each such DOF is a constraint row in every step
FRICTION_OFFSET_RAD = 0.01
#: the check's constraint solver stops at this relative improvement (MuJoCo's default 1e-8 asks for more Newton
#: iterations than a 0.15 s ranking of candidates can tell apart)
CHECK_TOLERANCE = 1e-6


def negligible_friction_dofs(model: mujoco.MjModel) -> np.ndarray:
    """DOF ids with friction loss that moves their joint position servo's setpoint by less than
    ``FRICTION_OFFSET_RAD``: 0.001 N m against kp = 2 N m / rad (0.5 mrad) on every finger of the Shadow and the
    Adroit hands. A DOF with no such servo keeps its friction loss."""
    kp, dof = joint_servos(model)
    fl = model.dof_frictionloss[dof]
    return np.unique(dof[(fl > 0) & (kp > 0) & (fl < FRICTION_OFFSET_RAD * kp)])


def coarse_model(model: mujoco.MjModel, timestep: float) -> mujoco.MjModel:
    """A copy of ``model`` that steps ``timestep`` s (at most ``STEP_SAFETY`` of :func:`servo_step_limit`, at
    least the model's own step) with the implicitfast integrator: a hand whose servo damping the model's Euler
    integrates explicitly (e.g. the Shadow's base hinges: 2 M / kv = 2.9 ms) then stays stable at a step 4x the
    scene's, as the MPL hand, whose file asks for implicitfast, already does.

    The copy also leaves out negligible joint friction loss (:func:`negligible_friction_dofs`) and solves its
    constraints to ``CHECK_TOLERANCE``: the Shadow's and the Adroit's checks then cost 0.81-0.89x, their rollouts'
    task points ending 0.2-0.4 mm (p99) from the model's own (docs/hands.md)."""
    out = copy.deepcopy(model)
    limit = STEP_SAFETY * servo_step_limit(model)
    out.opt.timestep = max(float(model.opt.timestep), min(float(timestep), limit))
    if out.opt.timestep > model.opt.timestep and out.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER:
        out.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    out.dof_frictionloss[negligible_friction_dofs(model)] = 0.0
    out.opt.tolerance = max(float(model.opt.tolerance), CHECK_TOLERANCE)
    return out


class PhysicsEvaluator(KinematicEvaluator):
    """Each particle's targets held for ``horizon`` s from the frame's state, batched with mujoco.rollout.

    The rollout inputs (initial states, controls) and outputs (states, sensordata) live in buffers reused
    across calls and sized to the largest batch seen; ``Rollout.rollout(..., skip_checks=True)`` then
    skips the wrapper's shape inference, tiling and allocation (the 0.7 MB state output of a 25 x 50-step
    batch is no longer allocated and page-faulted in every call).  One persistent pool: nthread=0 (rollouts
    on the calling thread) for one thread, else ``nthread`` workers with one MjData each.
    """

    def __init__(self, hand: HandModel, horizon: float = 0.1, nthread: int = 1, timestep: float | None = None):
        """``timestep``: simulate the rollouts with a coarser step than the model's, as far as the hand's servos
        stay stable at it (:func:`coarse_model`)."""
        super().__init__(hand)  # the simulation moves a held object itself: no carrying
        # options of its own: the rollout step and integrator, the Jacobian's form
        self.model = copy.deepcopy(hand.model) if timestep is None else coarse_model(hand.model, timestep)
        # the same constraint solution in sparse form: the check's rollouts at 0.71x the cost on the MPL hand
        # (nv 35, where MuJoCo's "auto" picks dense below nv 60), the same candidate picked in 466 of 466
        self.model.opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
        # no noslip pass: the Adroit's file asks for 20 iterations, a third of its step. Without them its offline
        # replays ran 1.5x faster with the same successes (7/8 under hpe), and under a 14 ms budget lifted 5/8
        # against 1/8 (docs/hands.md); no other hand here uses it
        self.model.opt.noslip_iterations = 0
        self.data = mujoco.MjData(self.model)
        self._qpos, self._site_xpos = self.data.qpos, self.data.site_xpos
        self.nstep = max(1, int(round(horizon / self.model.opt.timestep)))
        self.nthread = max(1, int(nthread))
        self.pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self.nstate = mujoco.mj_stateSize(self.model, FULL_STATE)
        self._cap = 0
        self.state = np.zeros(self.nstate)
        self._ctrl_spec = mujoco.mjtState.mjSTATE_CTRL.value

    def set_state(self, state: np.ndarray) -> None:
        self.state = np.asarray(state, float).copy()
        mujoco.mj_setState(self.model, self.data, self.state, FULL_STATE)
        self._q0 = self.data.qpos.copy()
        self._frame_object()  # for ``state_distances``; the rollouts move their own object
        if self._cap:
            self._init[:] = self.state

    def _reserve(self, n: int) -> None:
        if n <= self._cap:
            return
        m, k = self.model, self.nstep
        self._cap = n
        self._models = [m] * n  # skip_checks: one model per rollout, no singleton expansion
        self._init = np.empty((n, self.nstate))
        self._init[:] = self.state
        # flat, so that a shorter rollout (``nstep`` of ``_rollout``) gets C-contiguous (n, k, ...) views
        self._control_buf = np.empty(n * k * m.nu)
        self._states_buf = np.empty(n * k * self.nstate)
        self._sensordata_buf = np.empty(n * k * m.nsensordata)

    def _rollout(self, actions: np.ndarray, nstep: int | None = None) -> np.ndarray:
        """Final full states (N, nstate) of the N particles' rollouts of ``nstep`` steps (default: the horizon's;
        at most that): a view into a reused buffer."""
        n, m = actions.shape[0], self.model
        k = self.nstep if nstep is None else max(1, min(int(nstep), self.nstep))
        self._reserve(n)
        control = self._control_buf[: n * k * m.nu].reshape(n, k, m.nu)
        control[:] = self.data.ctrl  # controls the particles do not set: the frame's
        control[:, :, self.hand.act_ids] = np.asarray(actions, float)[:, None, :]  # held for every step
        states = self._states_buf[: n * k * self.nstate].reshape(n, k, self.nstate)
        self.pool.rollout(
            self._models[:n],
            self.datas,
            self._init[:n],
            control,
            control_spec=self._ctrl_spec,
            skip_checks=True,
            nstep=k,
            state=states,
            sensordata=self._sensordata_buf[: n * k * m.nsensordata].reshape(n, k, m.nsensordata),
        )
        self._states = states
        return states[:, -1, :]

    def object_disturbance(self, n: int) -> np.ndarray:
        """(n,) how far the last ``evaluate``'s first n rollouts let the object escape the hand (m): the growth of
        its distance to the palm centre, capped by its displacement in the world.  An object at rest (the hand
        approaching or leaving it), carried with the palm (the lift) or pulled towards it (a closing grip)
        scores 0; one pushed or rolled away, or dropped, scores how far it got."""
        a = self.hand.object_qposadr
        final = self._states[:n, -1, 1 : 1 + self.nq]
        palm0 = self._points(self._q0[None])[1][0, 0]
        palm1 = self._points(final)[1][:, 0]
        o0, o1 = self._q0[a : a + 3], final[:, a : a + 3]
        escape = np.linalg.norm(o1 - palm1, axis=1) - np.linalg.norm(o0 - palm0)
        return np.clip(np.minimum(escape, np.linalg.norm(o1 - o0, axis=1)), 0.0, None)

    def raw_rollout(self, actions: np.ndarray, nstep: int | None = None) -> np.ndarray:
        """Final full states (N, nstate) of the N particles' rollouts."""
        return self._rollout(actions, nstep).copy()

    def evaluate(self, actions: np.ndarray, nstep: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints and signed distances after ``nstep`` steps (default: the horizon's)."""
        h = self.hand
        final = self._rollout(actions, nstep)
        qpos = final[:, 1 : 1 + self.nq]  # FULLPHYSICS layout: time, qpos, qvel, ...
        kp, tp = self._points(qpos)
        a = h.object_qposadr
        sd = signed_distance(tp, h.object_shape, h.object_size, qpos[:, a : a + 3], quat_to_mat(qpos[:, a + 3 : a + 7]))
        return kp, sd - h.task_pad_depth

    def close(self) -> None:
        self.pool.close() if hasattr(self.pool, "close") else None


def make_evaluator(
    mode: str, hand: HandModel, horizon: float = 0.1, nthread: int = 1, carry_held: bool = False
) -> Evaluator:
    """``nthread`` applies to physics (rollout threads); kinematic mode is single-threaded, see
    KinematicEvaluator for why threads do not help it.  ``carry_held``: kinematic mode carries a held object
    with the palm (held_object.py)."""
    if mode == "kinematic":
        return KinematicEvaluator(hand, carry_held)
    if mode == "physics":
        return PhysicsEvaluator(hand, horizon=horizon, nthread=nthread)
    raise ValueError(f"unknown evaluation mode {mode!r}; expected one of {MODES}")
