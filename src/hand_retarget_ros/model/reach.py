"""Whether a hand's base can bring its palm to the task object: checked when a hand is loaded into a scene, so
that a mapping whose base cannot reach (a slide range that keeps the hand above the table, a base placed beside
the scene) is refused with the reason instead of retargeting to nothing (docs/hands.md)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from scipy.optimize import minimize

from hand_retarget_ros.config import ConfigError
from hand_retarget_ros.model.object_distance import signed_distance

#: m: how close to the object's surface the palm point must be able to come (E_task's d_max, eq. 9)
REACH_TOLERANCE = 0.04
#: starts of the bounded search besides the neutral pose (seeded: the same answer on every load)
REACH_STARTS = 8


def palm_reach(hand: Any) -> tuple[float, np.ndarray]:  # a HandModel (which imports this module)
    """The least distance (m) from the palm point to the object's surface (its pose at load) over the base
    actuators' box, the fingers at the neutral pose, and the actions that reach it. A bounded quasi-Newton search
    (L-BFGS-B) from the neutral pose and from seeded random points of the box; it stops at the first start that
    comes within ``REACH_TOLERANCE``."""
    m = hand.model
    d = mujoco.MjData(m)
    a0 = hand.neutral_actions.copy()
    b = np.flatnonzero(hand.is_base)
    pos, quat = hand.object_pose(d)  # a fresh MjData holds qpos0: the object where the scene puts it
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    palm = hand.task_site_ids_filled[0]

    def distance(x: np.ndarray) -> float:
        a = a0.copy()
        a[b] = x
        hand.set_actions_qpos(d.qpos, a)
        mujoco.mj_kinematics(m, d)
        return float(signed_distance(d.site_xpos[palm], hand.object_shape, hand.object_size, pos, rot))

    if b.size == 0:
        return distance(np.empty(0)), a0
    lo, hi = hand.lower[b], hand.upper[b]
    rng = np.random.default_rng(0)
    starts = [np.clip(a0[b], lo, hi)] + [rng.uniform(lo, hi) for _ in range(REACH_STARTS)]
    best, best_x = np.inf, starts[0]
    for x0 in starts:
        r = minimize(lambda x: max(distance(x), 0.0) ** 2, x0, method="L-BFGS-B", bounds=list(zip(lo, hi)))
        dist = distance(r.x)
        if dist < best:
            best, best_x = dist, r.x
        if best <= REACH_TOLERANCE:
            break
    a = a0.copy()
    a[b] = best_x
    return best, a


def check_reach(hand: Any) -> None:
    """Raise ConfigError when the base cannot bring the palm within ``REACH_TOLERANCE`` of the object."""
    dist, _ = palm_reach(hand)
    if dist > REACH_TOLERANCE:
        ranges = ", ".join(
            f"{n} [{lo:.3g}, {hi:.3g}]"
            for n, lo, hi, is_b in zip(hand.actuator_names, hand.lower, hand.upper, hand.is_base)
            if is_b
        )
        raise ConfigError(
            f"hand mapping {hand.mapping.name}: its base cannot bring the palm point within "
            f"{100 * REACH_TOLERANCE:.0f} cm of the object (closest {100 * dist:.1f} cm over the base's ranges: "
            f"{ranges or 'no base joints'}); widen them (joint_ranges), place the hand (base_pos) or the object "
            "(the scene YAML)",
            None,
            "joint_ranges",
        )
