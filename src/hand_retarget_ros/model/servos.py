"""A hand's position servos, each as the second-order system it is: stiffness, damping and the inertia it moves.

``hand-retarget info --hand`` prints them, so that whoever adds a hand sees an underdamped base or a finger servo
too stiff for the simulation step before a grasp fails on it (docs/hands.md, "Adding a hand"). Measured on the
shipped and bench hands: the Shadow's given base gains ring (damping ratio 0.14: a step overshoots 64 %); the
LEAP's URDF has no armature, so its 3 g links put its finger servos at up to 1.7 of omega * dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

#: a damping ratio below this: a step response overshoots by more than 37 % (exp(-pi z / sqrt(1 - z^2)))
UNDERDAMPED = 0.3
#: omega * timestep above this: within a factor 2 of where an explicitly integrated stiffness goes unstable
STIFF_FOR_STEP = 1.0


@dataclass(frozen=True)
class Servo:
    """One position actuator on a joint: kp (N/m or N m/rad) and kv (the servo's and the joint's own damping),
    gear included, and the inertia (kg or kg m^2, armature included) its joint moves at the hand's neutral pose."""

    name: str
    kp: float
    kv: float
    inertia: float
    timestep: float

    @property
    def omega(self) -> float:
        """Natural frequency (rad/s); nan for a joint without stiffness or inertia."""
        return math.sqrt(self.kp / self.inertia) if self.kp > 0 and self.inertia > 0 else math.nan

    @property
    def hz(self) -> float:
        return self.omega / (2 * math.pi)

    @property
    def damping_ratio(self) -> float:
        return self.kv / (2 * math.sqrt(self.kp * self.inertia)) if self.kp > 0 and self.inertia > 0 else math.nan

    @property
    def step_ratio(self) -> float:
        """omega * timestep: how finely the simulation step resolves the servo."""
        return self.omega * self.timestep

    @property
    def overshoot(self) -> float:
        """Overshoot of a step response (share of the step; 0 when critically damped or more)."""
        z = self.damping_ratio
        return math.exp(-math.pi * z / math.sqrt(1 - z * z)) if 0 <= z < 1 else 0.0

    def notes(self) -> list[str]:
        """What a user should look at: an underdamped servo, one the step barely resolves."""
        out = []
        if self.damping_ratio < UNDERDAMPED:
            out.append(f"underdamped: a step overshoots {100 * self.overshoot:.0f} %")
        if self.step_ratio > STIFF_FOR_STEP:
            out.append(f"stiff for the {1e3 * self.timestep:g} ms step (omega dt {self.step_ratio:.2f}; unstable at 2)")
        return out

    def as_dict(self) -> dict:
        """JSON-ready: null where the joint has no stiffness or inertia."""
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731
        return {
            "name": self.name,
            "kp": self.kp,
            "kv": self.kv,
            "inertia": self.inertia,
            "hz": finite(self.hz),
            "damping_ratio": finite(self.damping_ratio),
            "omega_dt": finite(self.step_ratio),
            "notes": self.notes(),
        }


def hand_servos(model: mujoco.MjModel, actuator_ids: np.ndarray, qpos: np.ndarray) -> list[Servo]:
    """The servo of each of ``actuator_ids`` (joint-driven position actuators; others get kp 0) with the
    joint-space inertia's diagonal at ``qpos`` (``HandModel.set_actions_qpos`` of its neutral actions)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    out = []
    for a in actuator_ids:
        on_joint = model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        gain, bias = model.actuator_gainprm[a, 0], model.actuator_biasprm[a]
        position = on_joint and gain > 0 and bias[1] == -gain  # MuJoCo's position actuator: force = kp (q* - q) - kv q'
        g2 = float(model.actuator_gear[a, 0]) ** 2
        dof = model.jnt_dofadr[model.actuator_trnid[a, 0]] if on_joint else -1
        out.append(
            Servo(
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator {a}",
                float(gain) * g2 if position else 0.0,
                float(-bias[2]) * g2 + (float(model.dof_damping[dof]) if dof >= 0 else 0.0) if position else 0.0,
                float(full[dof, dof]) if dof >= 0 else 0.0,
                float(model.opt.timestep),
            )
        )
    return out
