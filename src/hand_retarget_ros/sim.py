"""MuJoCo scene wrapper shared by the replay CLI, the sim node and the evaluators."""

from __future__ import annotations

import mujoco
import numpy as np

from .energies import EnergyWeights
from .hand_model import HandModel
from .object_distance import signed_distance

FULL_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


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
            d.qpos[adr + 3 : adr + 7] = np.asarray(object_quat) / np.linalg.norm(object_quat)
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

    def set_full_state(self, state: np.ndarray) -> np.ndarray:
        """Restore a /sim/state vector (``mj_getState(mjSTATE_FULLPHYSICS)``, then the hand's ctrl; docs/contracts.md
        §2) and return its ctrl; the one restore of the env, the policy node and sim_node's /sim/initial_state."""
        state = np.asarray(state, float)
        if state.shape != (self.full_state_size,):
            raise ValueError(
                f"a /sim/state vector has {self.full_state_size} values "
                f"(state({self.nstate}),ctrl({self.hand.n_act})), "
                f"got shape {state.shape}"
            )
        mujoco.mj_resetData(self.model, self.data)  # what the state does not hold (warm start) as at a reset
        self.set_state(state[: self.nstate])
        ctrl = state[self.nstate :].copy()
        self.data.ctrl[self.hand.act_ids] = ctrl
        return ctrl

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
