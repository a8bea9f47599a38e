"""MuJoCo scene wrapper shared by the replay CLI, the sim node and the evaluators."""

from __future__ import annotations

import mujoco
import numpy as np

from hand_retarget_ros.model.energies import EnergyWeights
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.object_distance import signed_distance
from hand_retarget_ros.validation import (
    JOINT_RANGE_MARGIN,
    MAX_OBJECT_DISTANCE,
    MAX_STATE_TIME,
    MAX_STATE_VELOCITY,
    MAX_UNLIMITED_HINGE,
    QUAT_NORM_TOLERANCE,
    StateBounds,
    unit_quaternion,
)

FULL_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: index of qpos[0] in a FULL_STATE vector (it starts with the time)
STATE_QPOS = 1


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in MuJoCo's (w, x, y, z) order."""
    w, x, y, z = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


class Simulator:
    """The scene stepping in (simulated) time, driven by position targets (actions)."""

    def __init__(self, hand: HandModel, weights: EnergyWeights | None = None):
        if hand.object_body < 0:
            raise ValueError("the hand model was built without a scene (no object)")
        self.hand = hand
        self.model = hand.model
        self.data = mujoco.MjData(self.model)
        self.weights = weights or EnergyWeights()
        self.nstate = mujoco.mj_stateSize(self.model, FULL_STATE)
        self.resets = 0
        self.reset()

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self, object_pos=None, object_quat=None, actions=None) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        a = self.hand.neutral_actions if actions is None else actions
        self.hand.set_actions_qpos(d.qpos, a)
        d.ctrl[self.hand.act_ids] = a
        adr = self.hand.object_qposadr
        if object_pos is not None:
            d.qpos[adr : adr + 3] = object_pos
        if object_quat is not None:
            q = unit_quaternion(object_quat)
            if q is None:
                raise ValueError(f"object quaternion must be 4 finite values, not all 0, got {object_quat}")
            d.qpos[adr + 3 : adr + 7] = q
        mujoco.mj_forward(m, d)
        self.object_rest_z = float(d.qpos[adr + 2])

    def apply(self, actions: np.ndarray) -> None:
        self.data.ctrl[self.hand.act_ids] = self.hand.clip(actions)

    def step(self, duration: float) -> bool:
        """Advance by ``duration`` seconds; on NaN/instability reset and return False."""
        n = max(1, int(round(duration / self.dt)))
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
        w = self.data.warning
        bad = any(
            w[k].number > 0
            for k in (
                mujoco.mjtWarning.mjWARN_BADQACC,
                mujoco.mjtWarning.mjWARN_BADQPOS,
                mujoco.mjtWarning.mjWARN_BADQVEL,
            )
        )  # MuJoCo auto-resets on these
        if bad or not np.isfinite(self.data.qpos).all():
            ctrl = self.data.ctrl.copy()
            self.reset()
            self.data.ctrl[:] = ctrl
            self.resets += 1
            return False
        return True

    def get_state(self, spec: int = FULL_STATE) -> np.ndarray:
        """``mj_getState`` of ``spec`` (default the full physics state, /sim/state's first part)."""
        s = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, s, spec)
        return s

    def set_state(self, state: np.ndarray, spec: int = FULL_STATE) -> None:
        """``mj_setState`` of ``spec``, then ``mj_forward`` for the derived quantities (it leaves the state,
        the solver's warm start included, as set)."""
        mujoco.mj_setState(self.model, self.data, np.asarray(state, float), spec)
        mujoco.mj_forward(self.model, self.data)

    @property
    def full_state_size(self) -> int:
        """Length of a /sim/state vector: the physics state, then the hand's ctrl."""
        return self.nstate + self.hand.n_act

    def full_state(self) -> np.ndarray:
        """The /sim/state vector (docs/contracts.md §2): ``mj_getState(mjSTATE_FULLPHYSICS)``, then the hand's ctrl;
        what sim_node publishes, replay records and the policy environment observes."""
        return np.concatenate([self.get_state(), self.data.ctrl[self.hand.act_ids]])

    @property
    def full_state_label(self) -> str:
        """The /sim/state layout label: ``state(<n>),ctrl(<n_act>)``."""
        return f"state({self.nstate}),ctrl({self.hand.n_act})"

    def set_full_state(self, state: np.ndarray) -> np.ndarray:
        """Restore a /sim/state vector (``mj_getState(mjSTATE_FULLPHYSICS)``, then the hand's ctrl; docs/contracts.md
        §2) and return its ctrl; the one restore of the env, the policy node and sim_node's /sim/initial_state."""
        state = np.asarray(state, float)
        if state.shape != (self.full_state_size,):
            raise ValueError(
                f"a /sim/state vector has {self.full_state_size} values "
                f"({self.full_state_label}), "
                f"got shape {state.shape}"
            )
        mujoco.mj_resetData(self.model, self.data)  # what the state does not hold (warm start) as at a reset
        self.set_state(state[: self.nstate])
        ctrl = state[self.nstate :].copy()
        self.data.ctrl[self.hand.act_ids] = ctrl
        return ctrl

    def state_bounds(self) -> StateBounds:
        """Bounds of a /sim/state vector (``validation.full_state_error``): time in [0, MAX_STATE_TIME]; each
        limited hinge or slide within its range +- JOINT_RANGE_MARGIN (an unlimited slide within
        MAX_OBJECT_DISTANCE, an unlimited hinge within MAX_UNLIMITED_HINGE); a free body's position within
        MAX_OBJECT_DISTANCE of the origin; quaternions unit; velocities within MAX_STATE_VELOCITY; the ctrl
        within the actuator's range +- JOINT_RANGE_MARGIN; the state's other parts (activations, plugin
        state) only finite."""
        m, h = self.model, self.hand
        free, ball, slide = (
            int(k) for k in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL, mujoco.mjtJoint.mjJNT_SLIDE)
        )
        q_lo, q_hi = np.full(m.nq, -np.inf), np.full(m.nq, np.inf)
        q_names = [f"qpos[{i}]" for i in range(m.nq)]
        quats = []
        for j in range(m.njnt):
            a, kind, name = int(m.jnt_qposadr[j]), int(m.jnt_type[j]), m.joint(j).name or f"joint{j}"
            if kind in (free, ball):
                if kind == free:
                    q_lo[a : a + 3], q_hi[a : a + 3] = -MAX_OBJECT_DISTANCE, MAX_OBJECT_DISTANCE
                    q_names[a : a + 3] = [f"{name} position {c}" for c in "xyz"]
                    a += 3
                q_lo[a : a + 4], q_hi[a : a + 4] = -1 - QUAT_NORM_TOLERANCE, 1 + QUAT_NORM_TOLERANCE
                q_names[a : a + 4] = [f"{name} quaternion {c}" for c in "wxyz"]
                quats.append(a)
                continue
            q_names[a] = f"joint {name}"
            if m.jnt_limited[j]:
                q_lo[a], q_hi[a] = m.jnt_range[j, 0] - JOINT_RANGE_MARGIN, m.jnt_range[j, 1] + JOINT_RANGE_MARGIN
            else:
                lim = MAX_OBJECT_DISTANCE if kind == slide else MAX_UNLIMITED_HINGE
                q_lo[a], q_hi[a] = -lim, lim
        st = mujoco.mjtState
        t_bit, q_bit, v_bit = int(st.mjSTATE_TIME), int(st.mjSTATE_QPOS), int(st.mjSTATE_QVEL)
        names, lo, hi, offset, quat_at = [], [], [], 0, []
        for bit in sorted(int(b) for b in st.__members__.values() if int(b) & (int(b) - 1) == 0):  # single parts
            if not bit & int(FULL_STATE):
                continue
            n = mujoco.mj_stateSize(m, bit)
            if bit == t_bit:
                part = (["time"], [0.0], [MAX_STATE_TIME])
            elif bit == q_bit:
                part = (q_names, q_lo, q_hi)
                quat_at = [offset + a for a in quats]
            elif bit == v_bit:
                v_names = [f"velocity {m.joint(int(j)).name or j} [{i}]" for i, j in enumerate(m.dof_jntid)]
                part = (v_names, [-MAX_STATE_VELOCITY] * n, [MAX_STATE_VELOCITY] * n)
            else:
                part = ([f"state part {bit} [{i}]" for i in range(n)], [-np.inf] * n, [np.inf] * n)
            names += list(part[0])
            lo.append(np.asarray(part[1], float))
            hi.append(np.asarray(part[2], float))
            offset += n
        names += [f"ctrl {a}" for a in h.actuator_names]
        lo.append(h.lower - JOINT_RANGE_MARGIN)
        hi.append(h.upper + JOINT_RANGE_MARGIN)
        return StateBounds(tuple(names), np.concatenate(lo), np.concatenate(hi), tuple(quat_at))

    # --- observations ---------------------------------------------------------------------------
    def keypoints(self) -> np.ndarray:
        return self.hand.keypoints(self.data)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.hand.object_pose(self.data)

    def signed_distances(self) -> np.ndarray:
        """Signed distance of palm centre + 5 fingertips to the object surface (6,)."""
        pos, quat = self.object_pose()
        return signed_distance(
            self.hand.task_points(self.data), self.hand.object_shape, self.hand.object_size, pos, quat_to_mat(quat)
        )

    def contact_distances(self) -> np.ndarray:
        """/hand_model/contact_distances: signed distance, ω_cost·d_max when beyond d_max (docs/contracts.md §2)."""
        sd = self.signed_distances()
        w = self.weights
        return np.where(sd < w.d_max, sd, w.w_cost * w.d_max)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        h = self.hand
        return self.data.qpos[h.act_qposadr].copy(), self.data.qvel[h.act_dofadr].copy()
