"""A hand's position servos, each as the second-order system it is: stiffness, damping and the inertia it moves.

``hand-retarget info --hand`` prints them, so that whoever adds a hand sees an underdamped base or a finger servo
too stiff for the simulation step before a grasp fails on it (docs/hands.md, "Adding a hand"). Measured on the
shipped and bench hands: the Shadow's given base gains ring (damping ratio 0.14: a step overshoots 64 %); the
LEAP's URDF has no armature, so its 3 g links put its finger servos at up to 1.7 of omega * dt.

It also compares where the servos hold the hand with the kinematic reading of the same actions
(``kinematic_tracking``). The IK and the swarm's fitness read an action kinematically
(``HandModel.set_actions_qpos``); the simulator moves the joints with servos against gravity, joint couplings,
limits and the hand's own geoms. Where the two part, the optimiser aims the fingertips at places they never reach:
a file's coupling the loader missed, servos too weak to hold a finger up, fingers that collide with each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel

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


def hand_servos(hand: HandModel) -> list[Servo]:
    """The servo of each of ``hand``'s actuators, in action order (every one drives a joint: ``HandModel`` refuses
    others); an actuator that is not MuJoCo's position kind (force = kp (q* - q) - kv q') gets kp = kv = 0."""
    m = hand.model
    inertia = hand.actuator_inertias()
    out = []
    for k, a in enumerate(hand.act_ids):
        gain, bias = m.actuator_gainprm[a, 0], m.actuator_biasprm[a]
        position = gain > 0 and bias[1] == -gain
        g2 = float(m.actuator_gear[a, 0]) ** 2
        kp = float(gain) * g2 if position else 0.0
        kv = float(-bias[2]) * g2 + float(m.dof_damping[hand.act_dofadr[k]]) if position else 0.0
        out.append(Servo(hand.actuator_names[k], kp, kv, float(inertia[k]), float(m.opt.timestep)))
    return out


#: a task point whose median rest error exceeds this (m) is flagged: a systematic gap (a missed coupling, servos too
#: weak for the fingers' weight); the p95 also holds random poses where fingers of a self-colliding hand meet
TRACKING_LIMIT = 0.001


@dataclass
class Tracking:
    """Rest error of each E_task point over the samples (m; nan for a point the hand lacks)."""

    samples: int
    seconds: float
    p50: np.ndarray  # (6,)
    p95: np.ndarray  # (6,)
    worst_joints: list[tuple[str, float]]  # the actuators with the largest mean |rest - target| (rad or m)

    def flagged(self) -> list[int]:
        return [i for i, v in enumerate(self.p50) if np.isfinite(v) and v > TRACKING_LIMIT]

    def as_dict(self) -> dict:
        return {
            "samples": self.samples,
            "seconds": self.seconds,
            "p50_m": [None if not np.isfinite(v) else float(v) for v in self.p50],
            "p95_m": [None if not np.isfinite(v) else float(v) for v in self.p95],
            "worst_joints": [{"name": n, "mean_error": e} for n, e in self.worst_joints],
            "flagged": self.flagged(),
        }


def kinematic_tracking(hand: HandModel, samples: int = 16, seconds: float = 0.6, seed: int = 0) -> Tracking:
    """Hold ``samples`` random finger actions (base at neutral, each joint in the middle 80 % of its range, then
    ``HandModel.clip``) for ``seconds`` from rest at their kinematic pose, with the scene's object moved away;
    compare each E_task point with the kinematic reading in the palm body's frame."""
    m = hand.model
    rng = np.random.default_rng(seed)
    lo, hi = hand.lower, hand.upper
    a = lo + (0.1 + 0.8 * rng.random((samples, hand.n_act))) * (hi - lo)
    a[:, hand.is_base] = hand.neutral_actions[hand.is_base]
    a = hand.clip(a)
    palm = m.site_bodyid[hand.task_site_ids_filled[0]]
    kin, phys = mujoco.MjData(m), mujoco.MjData(m)
    steps = max(1, int(round(seconds / m.opt.timestep)))
    err = np.empty((samples, 6))
    joint_err = np.empty((samples, hand.n_act))

    def local(d: mujoco.MjData) -> np.ndarray:
        return (hand.task_points(d) - d.xpos[palm]) @ d.xmat[palm].reshape(3, 3)

    for k in range(samples):
        for d in (kin, phys):
            mujoco.mj_resetData(m, d)
            hand.set_actions_qpos(d.qpos, a[k])
            if hand.object_body >= 0:  # out of reach of the hand
                d.qpos[hand.object_qposadr : hand.object_qposadr + 3] = [10.0, 10.0, 10.0]
        mujoco.mj_kinematics(m, kin)
        phys.ctrl[hand.act_ids] = a[k]
        for _ in range(steps):
            mujoco.mj_step(m, phys)
        err[k] = np.linalg.norm(local(phys) - local(kin), axis=1)
        joint_err[k] = phys.qpos[hand.act_qposadr] - a[k]
    err[:, hand.task_mask == 0] = np.nan
    fingers = np.flatnonzero(~hand.is_base)
    mean = np.abs(joint_err[:, fingers]).mean(0)
    worst = [(hand.actuator_names[fingers[i]], float(mean[i])) for i in np.argsort(-mean)[:3]]
    return Tracking(samples, seconds, np.median(err, 0), np.percentile(err, 95, axis=0), worst)
