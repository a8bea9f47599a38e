"""The retarget parameters in one table (``TABLE``): name, default, description, range, read-only.

Everything that lists them is generated from it: retarget_node's declarations, :func:`retarget_config`
(parameters -> ``RetargetConfig``), :func:`config_values` (the diagnostics' listing of the running optimiser),
the ``replay`` CLI's flags (``replay_flags``) and the check of a parameter set or
YAML file (:func:`check_parameters`, :func:`check_yaml`). No ROS here: the node declares what this table says.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE
from hand_retarget_ros.method.budget import BudgetConfig
from hand_retarget_ros.method.particles import MODES
from hand_retarget_ros.method.retarget import METHODS, RetargetConfig
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.validation import MAX_TIMESTEP, RATE_RANGE_HZ

#: bounds of the energy weights
WEIGHT_RANGE = (0.0, 1e6)
EMPTY_BEHAVIORS = ("task_only", "hold")
#: a default taken from the scene YAML when the node starts (the camera's pose and frame)
FROM_SCENE = object()
#: ``Param.cli_default``: the flag's default is the parameter's
SAME = object()


def _none_if_negative(v: float) -> float | None:
    return None if v < 0 else v


def _none_if_not_positive(v: float) -> float | None:
    return None if v <= 0 else v


@dataclass(frozen=True)
class Param:
    """One retarget_node parameter. Its ROS type is its default's (bool, int, float, str, list of floats)."""

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive; numeric parameters only
    choices: tuple[str, ...] = ()
    read_only: bool = False
    # the RetargetConfig field it sets ("pso.swarm"); "" = read by the node itself, not the optimiser
    field: str = ""
    to_config: Callable[[Any], Any] | None = None  # value -> the field's (e.g. -1 -> None, the core's default)
    flag: str = ""  # the replay CLI's flag; "" = none (a live-only parameter)
    cli_default: Any = SAME  # the flag's default where it differs (None: worked out in replay_config)

    @property
    def rebuilds(self) -> bool:
        """Whether a change rebuilds the optimiser (the node reads its own parameters on use)."""
        return bool(self.field)


_R, _B = RetargetConfig(), BudgetConfig()  # the defaults, as the core's dataclasses hold them
_R_PSO, _W = _R.pso, _R.weights
TABLE: tuple[Param, ...] = (
    Param("hand_yaml", DEFAULT_HAND, "hand-mapping YAML (path or relative to config/)", read_only=True),
    Param("scene_yaml", DEFAULT_SCENE, "scene YAML: object, table, timestep, camera->world transform", read_only=True),
    Param(
        "method",
        _R.method,
        "ik: the IK baseline | pso: PSO around the previous solution, no IK | hybrid: IK + PSO (Algorithm 1)",
        choices=METHODS,
        field="method",
        flag="--method",
    ),
    Param(
        "eval_mode",
        _R.eval_mode,
        "particle evaluation: physics = simulate `horizon` s per particle (the paper's) | kinematic = forward "
        "kinematics only (fast, ignores dynamics and contact forces)",
        choices=MODES,
        field="eval_mode",
        flag="--eval",
    ),
    Param("swarm", _R_PSO.swarm, "PSO swarm size", (1, 10000), field="pso.swarm", flag="--swarm"),
    Param(
        "iterations",
        _R_PSO.iterations,
        "PSO iterations (upper bound; stops on a 1e-4 stall)",
        (0, 10000),
        field="pso.iterations",
        flag="--iters",
    ),
    Param("w_task", _W.w_task, "ω_task (eq. 3)", WEIGHT_RANGE, field="weights.w_task", flag="--w-task"),
    Param(
        "w_pose",
        _W.w_pose,
        "ω_pose (eq. 3); replay's default: 1 - ω_task",
        WEIGHT_RANGE,
        field="weights.w_pose",
        flag="--w-pose",
        cli_default=None,
    ),
    Param(
        "horizon",
        _R.horizon,
        "s simulated per particle in physics mode",
        (1e-3, 2.0),
        field="horizon",
        flag="--horizon",
    ),
    Param(
        "threads",
        _R.threads,
        "native rollout threads of the physics evaluation and the physics check; 0 = one per CPU this process may "
        "use (taskset counts), at most 4",
        (0, 256),
        field="threads",
        flag="--threads",
    ),
    Param(
        "gating",
        _R_PSO.gating,
        "the full swarm only when > 2 fingertips are near the object (else 2 particles x 3 iterations)",
        field="pso.gating",
        flag="--gating",
    ),
    Param(
        "grip_offset",
        -1.0,
        "E_task's optimum penetration (m); < 0: the core's default (12 mm in kinematic mode, the authors' 4 mm in "
        "physics mode)",
        (-1.0, 0.05),
        field="grip_offset",
        to_config=_none_if_negative,
        flag="--grip-offset",
    ),
    Param(
        "w_smooth",
        _W.w_smooth,
        "temporal smoothness weight (not in the paper; 0 = off)",
        WEIGHT_RANGE,
        field="weights.w_smooth",
        flag="--w-smooth",
    ),
    Param(
        "seed",
        _R_PSO.seed,
        "PSO random seed (results are deterministic per seed)",
        (0, 2**31 - 1),
        field="pso.seed",
        flag="--seed",
    ),  # fmt: skip
    Param(
        "carry_held",
        _R.carry_held,
        "kinematic evaluation: an object the hand holds (thumb + another digit or the palm touching) moves with the "
        "palm, so E_task does not hold the hand back while the operator lifts (not in the paper)",
        field="carry_held",
        flag="--carry-held",
    ),
    Param(
        "verify_horizon",
        _R.verify_horizon,
        "physics check (s): the IK actions, the PSO's optimum, the previous answer and the previous grip on the IK's "
        "arm are simulated this long from the sim's state and the lowest E after it wins; 0 = off (not in the paper)",
        (0.0, 2.0),
        field="verify_horizon",
        flag="--verify-horizon",
    ),
    Param(
        "verify_timestep",
        _R.verify_timestep or 0.0,
        "the physics check's simulation step (s), capped where the hand's servos would go unstable "
        "(particles.coarse_model); 0 = the scene's timestep",
        (0.0, MAX_TIMESTEP),
        field="verify_timestep",
        to_config=_none_if_not_positive,
        flag="--verify-timestep",
    ),
    Param(
        "verify_disturb",
        _R.verify_disturb,
        "physics check: weight of the object-escape term (a candidate whose rollout pushes, rolls or drops the "
        "object away from the palm scores worse); 0 = rank by E alone (not in the paper)",
        WEIGHT_RANGE,
        field="verify_disturb",
        flag="--verify-disturb",
    ),
    Param(
        "verify_margin",
        _R.verify_margin,
        "physics check only while a palm or fingertip point, now or of a candidate, is this close to the object (m); "
        "farther, the swarm's answer stands unchecked",
        (0.001, 10.0),
        field="verify_margin",
        flag="--verify-margin",
    ),
    Param(
        "ik_pinch_weight",
        _R.ik.pinch_weight,
        "IK: weight of the thumb-tip -> fingertip vectors of the rescaled input (DexPilot-style, not in the paper), "
        "each times (1 - d / ik_pinch_distance)^2 for the input's thumb-finger distance d; 0 = off",
        WEIGHT_RANGE,
        field="ik.pinch_weight",
        flag="--ik-pinch-weight",
    ),
    Param(
        "ik_pinch_distance",
        _R.ik.pinch_distance,
        "IK: thumb-finger tip distance of the input (m) beyond which a thumb-tip -> fingertip vector has no weight",
        (1e-3, 1.0),
        field="ik.pinch_distance",
        flag="--ik-pinch-distance",
    ),
    Param(
        "ik_active_set",
        _R.ik.active_set,
        "IK: joints at a limit that a step pushes further out are held and the step re-solved for the others; "
        "false = clamp the full step (not in the paper)",
        field="ik.active_set",
        flag="--ik-active-set",
    ),
    Param(
        "ik_angle_weights_near",
        _R.ik.angle_weights_near,
        "IK: the hand YAML's ik_angle_weights have no effect while the input's nearest fingertip is within this of "
        "the object's bounding sphere (m): at the grasp the tips go where the human's are",
        (0.0, 10.0),
        field="ik.angle_weights_near",
        flag="--ik-angle-weights-near",
    ),
    Param(
        "ik_angle_weights_far",
        _R.ik.angle_weights_far,
        "IK: the hand YAML's ik_angle_weights apply in full while the input's nearest fingertip is at least this far "
        "from the object's bounding sphere (m), linearly less down to ik_angle_weights_near",
        (1e-3, 10.0),
        field="ik.angle_weights_far",
        flag="--ik-angle-weights-far",
    ),
    Param(
        "ik_tip_contact_distance",
        _R.ik.tip_contact_distance,
        "IK: a fingertip target that eq. 7's rescale puts farther from the object than the human's tip is moved to "
        "the human's distance, in full while that tip is within this of the surface (m), fading out at twice it; "
        "0 = off (not in the paper)",
        (0.0, 1.0),
        field="ik.tip_contact_distance",
        flag="--ik-tip-contact-distance",
    ),
    Param(
        "ik_scale_window",
        _R.ik.scale_window,
        "IK: eq. 7's scale factor is the median over this many frames (the operator's bones keep their lengths, an "
        "HPE's estimates of them do not); 1 = each frame's own, as in the paper",
        (1, 100000),
        field="ik.scale_window",
        flag="--ik-scale-window",
    ),
    Param(
        "ik_object_scale",
        _R.ik.object_scale,
        "IK: a hand larger than the operator's (eq. 7's s > 1) is rescaled about the object's centre near the object "
        "instead of about the wrist, so that its palm keeps s times the human's distance from the object; false = "
        "always about the wrist (not in the paper)",
        field="ik.object_scale",
        flag="--ik-object-scale",
    ),
    Param(
        "ik_object_scale_near",
        _R.ik.object_scale_near,
        "IK: the rescale is about the object's centre in full while the input's nearest fingertip is within this of "
        "the object's bounding sphere (m) ...",
        (0.0, 10.0),
        field="ik.object_scale_near",
        flag="--ik-object-scale-near",
    ),
    Param(
        "ik_object_scale_far",
        _R.ik.object_scale_far,
        "IK: ... and about the wrist beyond this (m), blended linearly between",
        (1e-3, 10.0),
        field="ik.object_scale_far",
        flag="--ik-object-scale-far",
    ),
    Param(
        "hold",
        _R.hold,
        "grasp latch: while the object is held, no gating and the fingers' PSO box centred on the grip (not in the "
        "paper)",
        field="hold",
        flag="--hold",
    ),
    Param(
        "release_distance",
        _R.release_distance,
        "grasp latch: an open hand has every IK fingertip this far from the object (m)",
        (1e-3, 1.0),
        field="release_distance",
        flag="--release-distance",
    ),
    Param(
        "release_frames",
        _R.release_frames,
        "grasp latch: open for this many frames lets the grip go",
        (1, 100000),
        field="release_frames",
        flag="--release-frames",
    ),
    Param(
        "empty_behavior",
        "task_only",
        "on 'no hand' (an empty skeleton): task_only = E_task-only PSO around the last actions, base held; "
        "hold = publish nothing",
        choices=EMPTY_BEHAVIORS,
    ),
    Param("skeleton_timeout_s", 0.5, "stop publishing when no skeleton arrived for this long (s)", (0.01, 60.0)),
    Param("state_timeout_s", 0.5, "a /sim/state older than this is stale: warned, and so diagnosed (s)", (0.01, 60.0)),
    Param("diagnostics_rate_hz", 1.0, "/diagnostics rate (Hz)", RATE_RANGE_HZ),
    Param(
        "sync",
        False,
        "the full work on every skeleton, no time budget (as the offline replay does): actions then come at the "
        "optimiser's rate when it is slower than the skeletons",
    ),
    Param(
        "budget_ms",
        _B.budget_ms,
        "per-skeleton time budget for IK + refinement (ms); 0 = budget_fraction of the measured skeleton interval",
        (0.0, 10000.0),
    ),
    Param(
        "budget_fraction",
        _B.fraction,
        "automatic budget: this share of the skeleton interval (the rest is left to the other callbacks and nodes); "
        "0 = by the CPUs the node may use: 0.6 on one, 0.85 on more",
        (0.0, 1.0),
    ),
    Param(
        "check_latency_ms",
        _B.check_latency_ms,
        "the physics check may run until this long after the skeleton arrived, past the automatic budget (at most 2 "
        "skeleton intervals; 0 = within the budget): a late full check grasps, a cut one does not",
        (0.0, 1000.0),
    ),
    Param(
        "lookahead",
        True,
        "delay compensation: before refining, roll the mirrored /sim/state forward from when the sim took it to "
        "when this answer will land (now + the refinement's running mean time), through the actions already sent "
        "(not in the paper)",
    ),
    Param(
        "publish_target_markers",
        True,
        "publish /retarget/target_markers: each skeleton as retargeted, in world (after camera->world)",
        read_only=True,
    ),
    Param("camera_frame_id", FROM_SCENE, "skeleton frame the camera->world transform applies to", read_only=True),
    Param("camera_position", FROM_SCENE, "camera optical frame origin in the world (m); default from scene_yaml"),
    Param(
        "camera_quat_wxyz",
        FROM_SCENE,
        "camera optical frame orientation in the world (w, x, y, z); default from scene_yaml",
    ),
)
BY_NAME: dict[str, Param] = {p.name: p for p in TABLE}
NAMES: tuple[str, ...] = tuple(BY_NAME)
#: the parameters a change of which rebuilds the optimiser
REBUILD = frozenset(p.name for p in TABLE if p.rebuilds)


def retarget_config(p: dict[str, Any]) -> RetargetConfig:
    """The ``RetargetConfig`` a parameter set (name -> value) describes; a parameter it lacks keeps the core's
    default. Raises ``ValueError`` (the core configs' checks) for a set that cannot run."""
    kw: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for prm in TABLE:
        if not prm.field or prm.name not in p:
            continue
        v = p[prm.name] if prm.to_config is None else prm.to_config(p[prm.name])
        head, _, rest = prm.field.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = v
        else:
            kw[head] = v
    base = RetargetConfig()
    for head, values in nested.items():  # built whole, so each nested config checks its own fields once
        kw[head] = replace(getattr(base, head), **values)
    return RetargetConfig(**kw)


def budget_config(p: dict[str, Any]) -> BudgetConfig:
    fields = {"budget_ms": "budget_ms", "budget_fraction": "fraction", "check_latency_ms": "check_latency_ms"}
    return BudgetConfig(**{f: p[name] for name, f in fields.items() if name in p})


def _field_value(cfg: Any, path: str) -> Any:
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def config_values(cfg: RetargetConfig) -> list[tuple[str, str]]:
    """The optimiser's parameters as the running ``Retargeter`` holds them (name, value), for the diagnostics: a
    runtime change shows there once the optimiser has been rebuilt with it. ``grip_offset`` shows the effective
    value, a ``verify_timestep`` of the scene's shows 0."""
    out = []
    for prm in TABLE:
        if prm.field and prm.name != "method":
            v = _field_value(cfg, prm.field)
            v = 0.0 if v is None else v
            out.append((prm.name, f"{v:g}" if isinstance(v, float) else str(v)))
    return out


def value_error(prm: Param, v: Any) -> str | None:
    """Why ``v`` is not a value of ``prm`` (its type, range or choices), or None."""
    d = prm.default
    if d is FROM_SCENE:
        return None
    if isinstance(d, bool):
        ok, kind = isinstance(v, bool), "true or false"
    elif isinstance(d, int):
        ok, kind = isinstance(v, int) and not isinstance(v, bool), "an integer"
    elif isinstance(d, float):
        ok, kind = isinstance(v, (int, float)) and not isinstance(v, bool), "a number"
    else:
        ok, kind = isinstance(v, str), "a string"
    if not ok:
        return f"{prm.name} must be {kind}, got {v!r}"
    if prm.choices and v not in prm.choices:
        return f"{prm.name} must be one of {'|'.join(prm.choices)}, got {v!r}"
    if prm.range is not None and not (math.isfinite(v) and prm.range[0] <= v <= prm.range[1]):
        return f"{prm.name} must be in [{prm.range[0]:g}, {prm.range[1]:g}], got {v}"
    return None


def check_parameters(p: dict[str, Any]) -> str | None:
    """Why this parameter set cannot run, or None: each value against the table (unknown names, types, ranges,
    choices), then the core configs' own checks (RetargetConfig and the configs in it, BudgetConfig,
    CameraExtrinsics)."""
    unknown = sorted(set(p) - set(BY_NAME))
    if unknown:
        return f"unknown parameter(s) {', '.join(unknown)}; valid: {', '.join(NAMES)}"
    for name, v in p.items():
        err = value_error(BY_NAME[name], v)
        if err:
            return err
    try:
        budget_config(p)
        retarget_config(p)
    except ValueError as e:
        return str(e)
    if "camera_position" in p or "camera_quat_wxyz" in p:
        try:
            sk.CameraExtrinsics(
                np.asarray(p.get("camera_position", (0.0, 0.0, 0.0)), float),
                np.asarray(p.get("camera_quat_wxyz", (1.0, 0.0, 0.0, 0.0)), float),
            )
        except ValueError as e:  # its messages name `position` / `quat_wxyz`: the parameters are camera_*
            return f"camera_{e}"
    return None


def check_yaml(path: str | Path, node: str = "retarget_node") -> dict[str, Any]:
    """The ``node``'s parameters in a ROS parameter YAML (``node: ros__parameters: {...}``), checked as
    :func:`check_parameters` does; raises ``ValueError`` naming the file."""
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: {str(e).splitlines()[0]}") from None
    p = doc.get(node, {}).get("ros__parameters", {}) if isinstance(doc, dict) else None
    if not isinstance(p, dict):
        raise ValueError(f"{path}: expected {node}: ros__parameters: a mapping")
    err = check_parameters(p)
    if err:
        raise ValueError(f"{path}: {err}")
    return dict(p)
