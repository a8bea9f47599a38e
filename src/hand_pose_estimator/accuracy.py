"""3D joint accuracy of a hand pose estimate (numpy only): the numbers of bench_hpe, train-hpe's report,
the live graph's HPE monitor and the recorded bags' analysis."""

from __future__ import annotations

import numpy as np

FINGER_SLICES = {
    "wrist": [0],
    "thumb": [1, 2, 3, 4],
    "index": [5, 6, 7, 8],
    "middle": [9, 10, 11, 12],
    "ring": [13, 14, 15, 16],
    "pinky": [17, 18, 19, 20],
}


def joint_errors(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(N, 21) Euclidean errors in mm of (N, 21, 3) predictions vs ground truth (metres)."""
    return np.linalg.norm(np.asarray(pred) - np.asarray(gt), axis=-1) * 1000.0


def summarize(err: np.ndarray, frames: int) -> dict:
    """Accuracy of (N, 21) errors (mm) over the detected frames, out of ``frames`` in the set; the
    max-error fractions count an undetected frame as a failure."""
    err = np.asarray(err, float).reshape(-1, 21)
    out = {"frames": int(frames), "detected": int(len(err)), "detection_rate": len(err) / max(frames, 1)}
    if len(err):
        out["mean_mm"] = float(err.mean())
        out["median_mm"] = float(np.median(err))
        out["per_finger_mm"] = {k: float(err[:, v].mean()) for k, v in FINGER_SLICES.items()}
        mx = err.max(1)
        for t in (20, 40):
            out[f"frac_max_below_{t}mm"] = float((mx < t).sum() / max(frames, 1))
    return out


def match_by_stamp(estimates: dict[int, np.ndarray], truth: dict[int, np.ndarray]) -> tuple[np.ndarray, int]:
    """Errors (N, 21) in mm of the estimates whose stamp has a ground truth, and the number of ground-truth
    frames that got an estimate at all (the denominator of :func:`summarize`: an empty estimate, no hand,
    is (0, 3) and counts as undetected; a frame the estimator never answered is not counted)."""
    answered = [s for s in truth if s in estimates]
    both = [s for s in answered if len(estimates[s]) == 21]
    if not both:
        return np.empty((0, 21)), len(answered)
    return joint_errors(np.stack([estimates[s] for s in both]), np.stack([truth[s] for s in both])), len(answered)
