"""Plausibility checks for what enters the graph from outside (docs/robustness.md): image layouts, camera
intrinsics, skeleton geometry, stamps, object poses, full simulation states, actions, timesteps and the bounds of
numeric parameters. Finite is not enough: a value must also be of a magnitude the scene can hold.

Core module (no rclpy): every check returns the reason a value is unusable, or None, so that a node can log
it (rate-limited) and a CLI can print it as its ``error:`` line. The nodes and the decoders call these; the
limits are here once.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

#: largest image side accepted (px): beyond any depth sensor, and keeps one frame's buffer bounded
MAX_IMAGE_SIDE = 16384
#: horizontal / vertical field of view a pinhole camera may have (degrees): fx, fy bounds follow from it
MIN_FOV_DEG, MAX_FOV_DEG = 1.0, 170.0
#: largest fx / fy ratio (non-square pixels, binning)
MAX_PIXEL_ASPECT = 4.0
#: the principal point may lie outside the image by at most this fraction of its size
PRINCIPAL_POINT_MARGIN = 0.5
#: a skeleton whose joints spread less than this across their second principal axis is degenerate (m)
MIN_SKELETON_SPREAD = 2e-3
#: a stamp this far ahead of the receiving node's clock is "in the future" (s)
MAX_FUTURE_S = 1.0
#: simulation timesteps accepted (s)
MIN_TIMESTEP, MAX_TIMESTEP = 1e-5, 0.05
#: an object's initial position may be this far from the world origin at most (m)
MAX_OBJECT_DISTANCE = 5.0
#: a full state's joint may lie this far outside its range (rad for hinges, m for slides; MuJoCo's limits are
#: soft), its ctrl this far outside the actuator's ctrl range
JOINT_RANGE_MARGIN = 0.1
#: largest |angle| of an unlimited hinge in a full state (rad; some 160 turns)
MAX_UNLIMITED_HINGE = 1e3
#: largest |velocity| of a full state (rad/s, m/s): far beyond a hand's motion or a dropped object's
MAX_STATE_VELOCITY = 100.0
#: largest simulated time of a full state (s)
MAX_STATE_TIME = 1e6
#: a full state's quaternions (free and ball joints) have a norm within this of 1 (a recorded state's are unit)
QUAT_NORM_TOLERANCE = 0.01
#: an action farther than this outside its ctrl range is reported when clipped (rounding is not)
ACTION_TOLERANCE = 1e-6
#: rate parameters (Hz): every timer-driven rate of the nodes lies in this range
RATE_RANGE_HZ = (0.1, 1000.0)


def image_layout_error(width: int, height: int, step: int, nbytes: int, pixel_bytes: int) -> str | None:
    """Why an image's ``width``, ``height``, ``step`` (bytes per row) and data length ``nbytes`` disagree, or None.

    ``data`` must hold exactly ``step * height`` bytes (sensor_msgs/Image: "size is step * rows"): a longer
    buffer is refused, not cut, because it means the sender's layout is not what its fields say. ``step`` may
    pad a row but must hold ``width`` whole pixels.
    """
    if not (1 <= width <= MAX_IMAGE_SIDE and 1 <= height <= MAX_IMAGE_SIDE):
        return f"inconsistent image: size {width}x{height} outside 1..{MAX_IMAGE_SIDE} px (empty or absurd)"
    if step < width * pixel_bytes:
        return f"inconsistent image: step {step} < {width} x {pixel_bytes} bytes per row"
    if step > width * pixel_bytes + 4096:
        return f"inconsistent image: step {step} pads a row of {width} x {pixel_bytes} bytes by more than 4096"
    if nbytes < height * step:
        return f"inconsistent image: truncated buffer, {nbytes} bytes for {height} rows of step {step}"
    if nbytes > height * step:
        return f"inconsistent image: {nbytes} bytes of data but step x height = {step} x {height} = {height * step}"
    return None


def intrinsics_error(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> str | None:
    """Why pinhole intrinsics are unusable or implausible for a ``width`` x ``height`` image, or None.

    Finite values; fx, fy giving a field of view in [MIN_FOV_DEG, MAX_FOV_DEG]; fx / fy within
    MAX_PIXEL_ASPECT; the principal point inside the image widened by PRINCIPAL_POINT_MARGIN on each side.
    """
    if not (1 <= width <= MAX_IMAGE_SIDE and 1 <= height <= MAX_IMAGE_SIDE):
        return f"image size {width}x{height} outside 1..{MAX_IMAGE_SIDE} px"
    vals = {"fx": fx, "fy": fy, "cx": cx, "cy": cy}
    for k, v in vals.items():
        if not math.isfinite(v):
            return f"{k} must be finite, got {v}"
    for k, v, side in (("fx", fx, width), ("fy", fy, height)):
        lo = side / (2 * math.tan(math.radians(MAX_FOV_DEG) / 2))
        hi = side / (2 * math.tan(math.radians(MIN_FOV_DEG) / 2))
        if not lo <= v <= hi:
            return (
                f"{k} {v:g} px is implausible for a {side} px side: expected {lo:.3g}..{hi:.4g} "
                f"(a {MIN_FOV_DEG:g}..{MAX_FOV_DEG:g} degree field of view)"
            )
    if not 1 / MAX_PIXEL_ASPECT <= fx / fy <= MAX_PIXEL_ASPECT:
        return f"fx / fy = {fx / fy:.3g} is implausible (pixel aspect beyond {MAX_PIXEL_ASPECT:g})"
    for k, v, side in (("cx", cx, width), ("cy", cy, height)):
        m = PRINCIPAL_POINT_MARGIN * side
        if not -m <= v <= side + m:
            return f"{k} {v:g} px lies far outside the {side} px image (expected {-m:g}..{side + m:g})"
    return None


def skeleton_shape_error(joints: np.ndarray) -> str | None:
    """Why finite (N, 3) joints are degenerate (all collinear or coincident), or None.

    A hand spans a plane at least: the joints' second principal extent must exceed MIN_SKELETON_SPREAD.
    """
    j = np.asarray(joints, float).reshape(-1, 3)
    if len(j) < 3:
        return f"skeleton has {len(j)} joints"
    s = np.linalg.svd(j - j.mean(0), compute_uv=False) / math.sqrt(len(j))
    if s[1] < MIN_SKELETON_SPREAD:
        return f"skeleton is degenerate: joints are collinear (spread {s[1] * 1e3:.2g} mm across the line)"
    return None


def stamp_error(stamp_ns: int, previous_ns: int | None, now_ns: int, max_future_s: float = MAX_FUTURE_S) -> str | None:
    """Why a message stamp is unusable, or None: 0 (unset), before the previous stamp of the stream, or more
    than ``max_future_s`` ahead of the receiver's clock ``now_ns`` (0: the clock is not known, no check)."""
    if stamp_ns <= 0:
        return "stamp is 0 (unset)"
    if previous_ns is not None and stamp_ns < previous_ns:
        return f"stamp goes backwards by {(previous_ns - stamp_ns) * 1e-9:.3g} s"
    if now_ns > 0 and stamp_ns - now_ns > max_future_s * 1e9:
        return f"stamp is {(stamp_ns - now_ns) * 1e-9:.3g} s in the future (clocks not synchronised?)"
    return None


def unit_quaternion(quat: Sequence[float]) -> np.ndarray | None:
    """``quat`` scaled to norm 1, or None when it is not 4 finite values or is 0.

    It is divided by its largest absolute component before the norm is taken, so that a quaternion of 1e200s
    (whose plain norm overflows to inf and would give 0 / inf = 0, then 0 / 0 = NaN downstream) or of
    1e-200s (whose norm underflows to 0) normalises like any other.
    """
    q = np.asarray(quat, float)
    if q.shape != (4,) or not np.isfinite(q).all():
        return None
    m = float(np.abs(q).max())
    if not m > 0:
        return None
    q = q / m
    return q / np.linalg.norm(q)


def object_pose_error(
    pos: Sequence[float], quat_wxyz: Sequence[float], table_top_z: float | None = None, radius: float = 0.0
) -> str | None:
    """Why an object's initial pose is unusable, or None: non-finite, a zero quaternion, farther than
    MAX_OBJECT_DISTANCE from the origin, or its centre below the table top (``table_top_z``) by more
    than its ``radius``. Any other quaternion is usable: :func:`unit_quaternion` normalises it, however large."""
    p, q = np.asarray(pos, float), np.asarray(quat_wxyz, float)
    if p.shape != (3,) or not np.isfinite(p).all():
        return f"position must be 3 finite values, got {p.tolist()}"
    if unit_quaternion(q) is None:
        return f"quaternion must be 4 finite values, not all 0, got {q.tolist()}"
    with np.errstate(over="ignore"):  # a distance beyond float range is inf, and refused as such
        dist = float(np.linalg.norm(p))
    if dist > MAX_OBJECT_DISTANCE:
        return f"position {p.tolist()} is {dist:.3g} m from the origin (> {MAX_OBJECT_DISTANCE:g} m)"
    if table_top_z is not None and p[2] < table_top_z - radius - 1e-6:
        return f"position z {p[2]:g} m is below the table top ({table_top_z:g} m)"
    return None


@dataclass(frozen=True)
class StateBounds:
    """Per-value bounds of a /sim/state vector (``Simulator.state_bounds``): the name of each value (for the
    error), its lower and upper bound, and the index of the first value of each quaternion in it."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    quats: tuple[int, ...] = ()


def full_state_error(state: Sequence[float], bounds: StateBounds) -> str | None:
    """Why a /sim/state vector is unusable, or None: the wrong length, a non-finite value, a value outside its
    bounds (the first one named), or a quaternion whose norm is not 1 within QUAT_NORM_TOLERANCE."""
    s = np.asarray(state, float)
    n = len(bounds.names)
    if s.shape != (n,):
        return f"{s.size} values, expected {n}"
    bad = np.flatnonzero(~np.isfinite(s))
    if bad.size:
        return f"non-finite ({bad.size} of {n} values): the first {bounds.names[bad[0]]} = {s[bad[0]]}"
    out = np.flatnonzero((s < bounds.lower) | (s > bounds.upper))
    if out.size:
        i = out[0]
        return (
            f"out of bounds ({out.size} of {n} values): the first {bounds.names[i]} = {s[i]:.6g} "
            f"outside [{bounds.lower[i]:.6g}, {bounds.upper[i]:.6g}]"
        )
    for a in bounds.quats:
        norm = float(np.linalg.norm(s[a : a + 4]))  # bounded values: no overflow
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
            return f"{bounds.names[a].rsplit(' ', 1)[0]} (from index {a}) has norm {norm:.6g}, expected 1"
    return None


def joint_command_error(names: Sequence[str], pos: np.ndarray, known: Collection[str]) -> str | None:
    """Why a joint command (``names``, positions ``pos``) is unusable, or None: no names, a length mismatch, a name
    not in ``known``, a repeated name, a non-finite position. (Magnitudes: :func:`action_range_error`.)"""
    if not names:
        return "no joint names"
    if len(pos) != len(names):
        return f"{len(names)} names but {len(pos)} positions"
    unknown = [n for n in names if n not in known]
    if unknown:
        return f"unknown actuator names {unknown[:5]}{' ...' if len(unknown) > 5 else ''}"
    if len(set(names)) != len(names):
        return "duplicate actuator names"
    if not np.isfinite(pos).all():
        return "non-finite positions"
    return None


def action_range_error(actions: np.ndarray, lower: np.ndarray, upper: np.ndarray, names: Sequence[str]) -> str | None:
    """Why finite ``actions`` get clipped, or None: values beyond their actuator's ctrl range [``lower``,
    ``upper``] by more than ACTION_TOLERANCE (the count and the farthest one, named)."""
    a = np.asarray(actions, float)
    excess = np.maximum(lower - a, a - upper)
    out = np.flatnonzero(excess > ACTION_TOLERANCE)
    if not out.size:
        return None
    i = out[np.argmax(excess[out])]
    return (
        f"outside the ctrl range ({out.size} of {a.size} values): the farthest {names[i]} = {a[i]:.6g} "
        f"outside [{lower[i]:.6g}, {upper[i]:.6g}]"
    )


def timestep_error(dt: float, name: str = "timestep") -> str | None:
    """Why a simulation timestep (s) is unusable, or None: it must lie in [MIN_TIMESTEP, MAX_TIMESTEP]."""
    if not (math.isfinite(dt) and MIN_TIMESTEP <= dt <= MAX_TIMESTEP):
        return f"{name} must be in [{MIN_TIMESTEP:g}, {MAX_TIMESTEP:g}] s, got {dt}"
    return None


def reason_key(reason: str) -> str:
    """A rate-limiting key of a reason: its text without the numbers in it, so that one kind of problem with
    changing values is one key, and two kinds are two."""
    return re.sub(r"[-+]?\d[\d.e+-]*", "#", reason)
