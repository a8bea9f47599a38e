"""Fitness of the Hybrid PSO (paper eq. 3-9), vectorised over a batch of particles.

E = ω_pose·E_pose + ω_task·E_task,  E_pose = ω_p·E_p + ω_a·E_a  (eq. 3, 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import skeleton as sk


def default_joint_weights() -> np.ndarray:
    """ω_joint of eq. 5: thumb tip 10, other fingertips 3, every other joint 1 (paper §6)."""
    w = np.ones(sk.N_JOINTS)
    w[sk.TIPS] = 3.0
    w[sk.TIPS[0]] = 10.0
    return w


@dataclass
class EnergyWeights:
    """The paper's weights (§6) and the authors' 4 mm grip offset."""

    w_pose: float = 0.2
    w_task: float = 0.8
    w_p: float = 0.5
    w_a: float = 0.5
    joint: np.ndarray = field(default_factory=default_joint_weights)
    w_palm: float = 3.0
    w_ee: float = 1.0
    w_cost: float = 2.0
    d_max: float = 0.04
    grip_offset: float = 0.004  # optimum at 4 mm penetration, so that the fingers press (grip force)
    # Not in the paper: ω_smooth·mean(((a - a_prev) / range)²) keeps consecutive frames' solutions
    # together; 0 disables it (paper-faithful).
    w_smooth: float = 0.0
    # Not in the paper: ω_pen·E_pen (penetration_energy) keeps the phalanges outside the object, which the
    # kinematic evaluation would let them pass through; 0 disables it (paper-faithful).
    w_pen: float = 0.0
    # Not in the paper: a one-sided d_i (eq. 9), 0 once a point is deeper than grip_offset: a finger that the
    # object will stop anyway is not pulled back out (docs/retargeting.md "One-sided contact")
    one_sided: bool = False
    # Not in the paper: ω_bal·E_bal (balance_energy), the horizontal net push of the points pressed into the
    # object, which a squeeze that does not cancel turns into the object squirting out of the hand
    w_bal: float = 0.0

    def __post_init__(self):
        self.joint = np.asarray(self.joint, dtype=float)
        for name in ("w_pose", "w_task", "w_p", "w_a", "w_palm", "w_ee", "w_smooth", "w_pen", "w_bal"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite weight >= 0, got {v}")
        if not self.w_task + self.w_pose > 0:
            raise ValueError(f"w_task + w_pose must be > 0, got {self.w_task} + {self.w_pose}")
        for name in ("w_cost", "d_max"):  # E_task divides by ω_cost·d_max (eq. 8)
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v}")
        if not np.isfinite(self.grip_offset):
            raise ValueError(f"grip_offset must be finite, got {self.grip_offset}")
        if self.joint.shape != (sk.N_JOINTS,) or not np.isfinite(self.joint).all() or (self.joint < 0).any():
            raise ValueError(f"joint must be {sk.N_JOINTS} finite weights >= 0, got {self.joint.tolist()}")


def position_energy(x_prime: np.ndarray, y: np.ndarray, joint_w: np.ndarray) -> np.ndarray:
    """E_p (eq. 5): weighted MSE of the 21 keypoints, normalised by the two hand extents.

    x_prime (21, 3) rescaled input; y (N, 21, 3) model keypoints; joint_w (21,) with 0 for joints
    the model lacks.  Returns (N,).
    """
    norm = sk.hand_extent(x_prime) + sk.hand_extent(y)  # (N,)
    err = np.sum((x_prime - y) ** 2, axis=-1) / norm[..., None] ** 2  # (N, 21)
    return err @ joint_w / joint_w.sum()


def angle_energy(theta_x: np.ndarray, theta_y: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """E_a (eq. 9): mean squared difference of the 15 joint angles, over π.  Returns (N,)."""
    d = ((theta_x - theta_y) / np.pi) ** 2
    if mask is None:
        return d.mean(axis=-1)
    return (d * mask).sum(axis=-1) / max(mask.sum(), 1)


def contact_distances(signed: np.ndarray, w: EnergyWeights) -> np.ndarray:
    """d_i of eq. 9 from signed surface distances (N, 6): |sd + offset| when sd < d_max, else ω_cost·d_max."""
    inside = np.maximum(signed + w.grip_offset, 0.0) if w.one_sided else np.abs(signed + w.grip_offset)
    return np.where(signed < w.d_max, inside, w.w_cost * w.d_max)


def task_energy(signed: np.ndarray, w: EnergyWeights, point_mask: np.ndarray | None = None) -> np.ndarray:
    """E_task (eq. 8) from the (N, 6) signed distances of [palm, thumb..pinky tips] to the object."""
    d = contact_distances(signed, w) / (w.w_cost * w.d_max)
    pw = np.array([w.w_palm] + [w.w_ee] * 5)
    if point_mask is not None:
        pw = pw * point_mask
    return (d**2) @ pw / pw.sum()


def penetration_energy(signed: np.ndarray, clearance: np.ndarray, w: EnergyWeights) -> np.ndarray:
    """E_pen (not in the paper): mean squared depth, in E_task's units (eq. 8), by which the finger points of
    penetration.py come closer to the object's surface than their link's radius.  signed (N, P) -> (N,)."""
    depth = np.maximum(clearance - signed, 0.0) / (w.w_cost * w.d_max)
    return (depth**2).mean(axis=-1)


def net_push(signed: np.ndarray, normals: np.ndarray, point_mask: np.ndarray | None = None) -> np.ndarray:
    """Σ_i depth_i·(−n_i) (N, 3): the force, up to a common stiffness, that the points pressed into the object
    (depth = max(−sd, 0) of the (N, 6) signed distances, ``normals`` (N, 6, 3) outward) exert on it."""
    depth = np.maximum(-signed, 0.0)
    if point_mask is not None:
        depth = depth * point_mask
    return -(depth[..., None] * normals).sum(axis=-2)


def balance_energy(signed: np.ndarray, normals: np.ndarray, w: EnergyWeights, point_mask=None) -> np.ndarray:
    """E_bal (not in the paper): |horizontal net push|² in E_task's units (eq. 8); the table takes the vertical
    part.  (N,)"""
    f = net_push(signed, normals, point_mask)[..., :2] / (w.w_cost * w.d_max)
    return (f * f).sum(axis=-1)


def fitness(
    x_prime: np.ndarray,
    theta_x: np.ndarray,
    y: np.ndarray,
    signed: np.ndarray,
    w: EnergyWeights,
    joint_w: np.ndarray | None = None,
    angle_mask: np.ndarray | None = None,
    point_mask: np.ndarray | None = None,
    signed_pen: np.ndarray | None = None,
    clearance: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> np.ndarray:
    """E (eq. 3) of N particles: y (N, 21, 3) keypoints and (N, 6) signed contact distances; plus ω_pen·E_pen
    when ``signed_pen`` (N, P) of the penetration points and their ``clearance`` (P,) are given."""
    jw = w.joint if joint_w is None else joint_w
    e_pose = w.w_p * position_energy(x_prime, y, jw) + w.w_a * angle_energy(theta_x, sk.joint_angles(y), angle_mask)
    e = w.w_pose * e_pose
    if w.w_task != 0.0:
        e = e + w.w_task * task_energy(signed, w, point_mask)
    if w.w_pen > 0 and signed_pen is not None:
        e = e + w.w_pen * penetration_energy(signed_pen, clearance, w)
    if w.w_bal > 0 and normals is not None:
        e = e + w.w_bal * balance_energy(signed, normals, w, point_mask)
    return e
