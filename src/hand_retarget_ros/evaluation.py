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

from typing import Protocol

import mujoco
import numpy as np
from mujoco import rollout

from .hand_model import HandModel
from .object_distance import signed_distance
from .sim import FULL_STATE, quat_to_mat

MODES = ("kinematic", "physics")


class Evaluator(Protocol):
    def set_state(self, state: np.ndarray) -> None: ...
    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class KinematicEvaluator:
    """Forward kinematics per particle on one reused MjData."""

    def __init__(self, hand: HandModel):
        self.hand = hand
        self.model = hand.model
        self.data = mujoco.MjData(self.model)
        self.nq = self.model.nq

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, self.data, np.asarray(state, float), FULL_STATE)
        h = self.hand
        a = h.object_qposadr
        self.obj_pos = self.data.qpos[a:a + 3].copy()
        self.obj_rot = quat_to_mat(self.data.qpos[a + 3:a + 7])

    def _points(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (N, 21, 3) and task points (N, 6, 3) for N full qpos vectors."""
        h, m, d = self.hand, self.model, self.data
        n = qpos.shape[0]
        kp = np.empty((n, h.kp_site_ids_filled.size, 3))
        tp = np.empty((n, 6, 3))
        for i in range(n):  # mj_kinematics is 2 µs: the loop is the batched form at swarm sizes
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            kp[i] = d.site_xpos[h.kp_site_ids_filled]
            tp[i] = d.site_xpos[h.task_site_ids_filled]
        return kp, tp

    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = self.hand
        qpos = np.repeat(self.data.qpos[None], actions.shape[0], axis=0)
        h.set_actions_qpos(qpos, actions)
        kp, tp = self._points(qpos)
        sd = signed_distance(tp, h.object_shape, h.object_size, self.obj_pos, self.obj_rot)
        return kp, sd


class PhysicsEvaluator(KinematicEvaluator):
    """Each particle's targets held for ``horizon`` s from the frame's state, batched with mujoco.rollout."""

    def __init__(self, hand: HandModel, horizon: float = 0.1, nthread: int = 1):
        super().__init__(hand)
        self.nstep = max(1, int(round(horizon / self.model.opt.timestep)))
        self.nthread = max(1, int(nthread))
        self.pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self.datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self.nstate = mujoco.mj_stateSize(self.model, FULL_STATE)

    def set_state(self, state: np.ndarray) -> None:
        self.state = np.asarray(state, float).copy()
        mujoco.mj_setState(self.model, self.data, self.state, FULL_STATE)

    def raw_rollout(self, actions: np.ndarray) -> np.ndarray:
        """Final full states (N, nstate) of the N particles' rollouts."""
        n = actions.shape[0]
        ctrl = np.repeat(self.data.ctrl[None], n, axis=0)
        ctrl[:, self.hand.act_ids] = actions
        init = np.repeat(self.state[None], n, axis=0)
        control = np.repeat(ctrl[:, None, :], self.nstep, axis=1)
        states, _ = self.pool.rollout(self.model, self.datas, init, control, nstep=self.nstep)
        return states[:, -1, :]

    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = self.hand
        final = self.raw_rollout(actions)
        qpos = final[:, 1:1 + self.nq]  # FULLPHYSICS layout: time, qpos, qvel, ...
        kp, tp = self._points(qpos)
        a = h.object_qposadr
        sd = signed_distance(tp, h.object_shape, h.object_size, qpos[:, a:a + 3], quat_to_mat(qpos[:, a + 3:a + 7]))
        return kp, sd

    def close(self) -> None:
        self.pool.close() if hasattr(self.pool, "close") else None


def make_evaluator(mode: str, hand: HandModel, horizon: float = 0.1, nthread: int = 1) -> Evaluator:
    if mode == "kinematic":
        return KinematicEvaluator(hand)
    if mode == "physics":
        return PhysicsEvaluator(hand, horizon=horizon, nthread=nthread)
    raise ValueError(f"unknown evaluation mode {mode!r}; expected one of {MODES}")
