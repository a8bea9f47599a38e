"""A hand's position servos, each as the second-order system it is: stiffness, damping and the inertia it moves.

``hand-retarget info --hand`` prints them, so that whoever adds a hand sees an underdamped base or a finger servo
too stiff for the simulation step before a grasp fails on it (docs/hands.md, "Adding a hand"). Measured on the
shipped and bench hands: the Shadow's given base gains ring (damping ratio 0.14: a step overshoots 64 %); the
LEAP's URDF has no armature, so its 3 g links put its finger servos at up to 1.7 of omega * dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
