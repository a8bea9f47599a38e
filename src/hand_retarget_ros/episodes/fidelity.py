"""Fidelity of a retargeted motion to the human's: the 15 finger flexion angles of the model's keypoints vs the
input's, frame by frame (docs/retargeting.md "Fidelity to human motion").

A flexion angle is the angle between consecutive bones of a finger, the wrist included (the thumb's first bone
is wrist -> CMC): the relative angles of E_a (paper eq. 9), 0 = straight. They depend on neither the frame nor
the hand's size, so a human skeleton and a robot's keypoints compare directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hand_retarget_ros.model import skeleton as sk


def flexion_angles(kp: np.ndarray) -> np.ndarray:
    """The 15 flexion angles (radians) of (T, 21, 3) or (21, 3) keypoints, MANO order: thumb at keypoints 1, 2, 3,
    index at 5, 6, 7, ... little at 17, 18, 19; each the angle between bone (parent -> j) and bone (j -> child)."""
    kp = np.asarray(kp, float)
    if kp.shape[-2:] != (sk.N_JOINTS, 3):
        raise ValueError(f"keypoints must be (..., 21, 3), got {kp.shape}")
    return sk.joint_angles(kp)


def angle_mask(mask: np.ndarray | None) -> np.ndarray:
    """(15,) which flexion angles a (21,) keypoint mask defines (all three of the angle's keypoints present)."""
    if mask is None:
        return np.ones(sk.N_ANGLES, bool)
    mask = np.asarray(mask, bool)
    return mask[sk.ANGLE_TRIPLETS].all(axis=1)


@dataclass
class FidelityReport:
    """Flexion-angle agreement of a model trajectory with its input (degrees; correlations are Pearson r over
    time). Angles the mask leaves out, or that do not move in the input, are NaN in the per-angle arrays."""

    mean_error_deg: float  # mean |model - input| over frames and defined angles
    hold_still_deg: float  # the same with the model's first pose held for every frame (a do-nothing baseline)
    per_angle_error_deg: np.ndarray  # (15,)
    finger_corr: np.ndarray  # (5,) thumb..little: mean over the finger's defined angles of per_angle_corr
    per_angle_corr: np.ndarray  # (15,)
    n_frames: int = 0

    def to_dict(self) -> dict:
        def clean(a):
            return [None if not np.isfinite(v) else float(v) for v in np.asarray(a, float)]

        return {
            "mean_error_deg": float(self.mean_error_deg),
            "hold_still_deg": float(self.hold_still_deg),
            "per_angle_error_deg": clean(self.per_angle_error_deg),
            "finger_corr": clean(self.finger_corr),
            "per_angle_corr": clean(self.per_angle_corr),
            "n_frames": self.n_frames,
        }


def pearson(a: np.ndarray, b: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Column-wise Pearson r of (T, K) arrays; NaN where either column is constant (std < ``eps``, rad)."""
    a = a - a.mean(0)
    b = b - b.mean(0)
    sa, sb = np.sqrt((a * a).mean(0)), np.sqrt((b * b).mean(0))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (a * b).mean(0) / (sa * sb)
    r[(sa < eps) | (sb < eps)] = np.nan
    return r


def fidelity(input_kp: np.ndarray, model_kp: np.ndarray, mask: np.ndarray | None = None) -> FidelityReport:
    """Compare (T, 21, 3) model keypoints with the (T, 21, 3) input skeletons they were retargeted from.

    ``mask`` (21,): the model's keypoints that exist (a hand without a little finger has False there); angles
    touching a missing keypoint are left out. A model angle that does not move while the input's does gets
    correlation 0 (it follows nothing); an input angle that does not move gets NaN (nothing to follow)."""
    x = flexion_angles(np.asarray(input_kp, float).reshape(-1, sk.N_JOINTS, 3))
    y = flexion_angles(np.asarray(model_kp, float).reshape(-1, sk.N_JOINTS, 3))
    if x.shape != y.shape:
        raise ValueError(f"input and model trajectories differ in length: {x.shape[0]} vs {y.shape[0]}")
    am = angle_mask(mask)
    err = np.degrees(np.abs(y - x))
    hold = np.degrees(np.abs(y[:1] - x))
    per_err = np.where(am, err.mean(0), np.nan)
    corr = pearson(x, y)
    moving_in = x.std(0) >= 1e-6  # rad: below, rounding noise of a rigid motion
    corr[moving_in & (y.std(0) < 1e-6)] = 0.0
    corr[~am] = np.nan
    finger = np.full(5, np.nan)
    for f in range(5):
        c = corr[sk.ANGLE_FINGER == f]
        if np.isfinite(c).any():
            finger[f] = np.nanmean(c)
    return FidelityReport(
        mean_error_deg=float(err[:, am].mean()),
        hold_still_deg=float(hold[:, am].mean()),
        per_angle_error_deg=per_err,
        finger_corr=finger,
        per_angle_corr=corr,
        n_frames=int(x.shape[0]),
    )
