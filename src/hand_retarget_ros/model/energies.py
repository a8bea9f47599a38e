"""Fitness of the Hybrid PSO (paper eq. 3-9), vectorised over a batch of particles.

E = ω_pose·E_pose + ω_task·E_task,  E_pose = ω_p·E_p + ω_a·E_a  (eq. 3, 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hand_retarget_ros.model import skeleton as sk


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

    def __post_init__(self):
        self.joint = np.asarray(self.joint, dtype=float)
        for name in ("w_pose", "w_task", "w_p", "w_a", "w_palm", "w_ee", "w_smooth"):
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
    return np.where(signed < w.d_max, np.abs(signed + w.grip_offset), w.w_cost * w.d_max)


def task_energy(signed: np.ndarray, w: EnergyWeights, point_mask: np.ndarray | None = None) -> np.ndarray:
    """E_task (eq. 8) from the (N, 6) signed distances of [palm, thumb..pinky tips] to the object."""
    d = contact_distances(signed, w) / (w.w_cost * w.d_max)
    pw = np.array([w.w_palm] + [w.w_ee] * 5)
    if point_mask is not None:
        pw = pw * point_mask
    return (d**2) @ pw / pw.sum()


def disturbance_energy(displacement: np.ndarray, w: EnergyWeights) -> np.ndarray:
    """Not in the paper: the physics check's penalty (N,) on letting the object escape the hand, from how far it
    got over the check's rollout (m, ``PhysicsEvaluator.object_disturbance``), normalised as E_task's distances
    are (eq. 8's ω_cost·d_max) and squared."""
    return (np.asarray(displacement, float) / (w.w_cost * w.d_max)) ** 2


def fitness(
    x_prime: np.ndarray,
    theta_x: np.ndarray,
    y: np.ndarray,
    signed: np.ndarray,
    w: EnergyWeights,
    joint_w: np.ndarray | None = None,
    angle_mask: np.ndarray | None = None,
    point_mask: np.ndarray | None = None,
) -> np.ndarray:
    """E (eq. 3) of N particles: y (N, 21, 3) keypoints and (N, 6) signed contact distances."""
    jw = w.joint if joint_w is None else joint_w
    e_pose = w.w_p * position_energy(x_prime, y, jw) + w.w_a * angle_energy(theta_x, sk.joint_angles(y), angle_mask)
    if w.w_task == 0.0:
        return w.w_pose * e_pose
    return w.w_pose * e_pose + w.w_task * task_energy(signed, w, point_mask)
