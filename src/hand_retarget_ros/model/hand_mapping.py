"""The hand-mapping YAML (config/hands/*.yaml) as a typed dataclass, read strictly: which model file, which of its
points are the 21 keypoints and the E_task points, and what the loader adds or changes (``HandModel`` builds it)."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import mujoco

from hand_retarget_ros.config import PACKAGE_DIR, ConfigError, build, read_yaml
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.scene import ENUM_SETTINGS, enum_names, enum_value


def resolve_pkg_path(uri: str) -> Path:
    """``pkg://PACKAGE/rel/path`` -> the file inside the installed Python package PACKAGE
    (e.g. ``pkg://gymnasium_robotics/envs/assets/hand/reach.xml``), found via importlib."""
    rest = uri[len("pkg://") :]
    pkg, _, rel = rest.partition("/")
    spec = importlib.util.find_spec(pkg)
    if spec is None:
        raise FileNotFoundError(f"{uri}: Python package {pkg!r} is not installed")
    roots = list(spec.submodule_search_locations or []) or [str(Path(spec.origin).parent)]
    for root in roots:
        cand = Path(root) / rel
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"{uri}: no file {rel!r} in package {pkg!r} ({roots})")


@dataclass
class HandMapping:
    """Contents of a hand-mapping YAML (config/hands/*.yaml)."""

    name: str
    mjcf: Path  # MJCF or URDF; relative to the YAML, or pkg://python_package/path/in/package.xml
    keypoints: list  # 21 entries (MANO order): site name, {body, pos}, or None
    palm_point: str | dict | None
    tip_points: list  # 5 entries thumb..pinky: site name, {body, pos}, or None
    actuators: list[str] | None = None  # action order; default: model order
    add_base: bool = False  # add 3 slides + 3 hinges (z-y-x) above the root body
    base_pos: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_quat: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    root_body: str | None = None  # body to put under the added base (default: first child of world)
    reset_root_pose: bool = False  # with add_base: zero the root body's own pose (base_pos/quat place it)
    strip_world: bool = False  # drop the file's other world content (floor, lights, target markers)
    gravcomp: bool = False  # gravity-compensate the hand's bodies (a floating hand held by its base)
    # whether the hand's geoms collide with each other: None = as the file says for an MJCF, and no for a URDF (which
    # cannot say; MuJoCo makes every URDF collision geom collide with every other); False = they collide with the
    # object and the table only (a file's explicit contact pairs stay); True = as the file says
    self_collision: bool | None = None
    # MjSpec compiler / option overrides, any attribute MuJoCo has: e.g. {autolimits: false, fusestatic: false},
    # {timestep: 0.002, integrator: implicitfast}; enum values by name (integrator, cone, jacobian, solver)
    compiler: dict | None = None
    option: dict | None = None
    # the file's own joints that move the whole hand (e.g. Adroit's ARTx..ARRz); add_base implies BASE_JOINTS
    base_joints: list[str] | None = None
    joint_ranges: dict[str, list[float]] = field(default_factory=dict)  # joint -> [lower, upper] replacing the file's
    # {kp, kv[, base_kp: [slide, hinge], base_kv: [slide, hinge], base_hz]}: position actuators for unactuated joints;
    # base gains default to critical damping at base_hz (2 Hz) for the mass each base joint moves (base_gains)
    add_actuators: dict | None = None
    replace_actuators: bool = False  # with add_actuators: delete the file's actuators, one per joint instead
    neutral: dict[str, float] = field(default_factory=dict)
    ik_regularize: dict[str, float] = field(default_factory=dict)  # joint -> pull towards neutral
    ik_angle_weights: dict[str, float] = field(default_factory=dict)  # finger -> factor on its IK flexion-angle terms
    pso_box: dict[str, float] = field(default_factory=dict)  # actuator -> absolute PSO box half-width
    joint_weights: list[float] | None = None
    # the synthetic operator's grasp pre-shape (actuator -> target: its grasp search's start, prior; def. GraspPlanner)
    grasp_preshape: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "HandMapping":
        """Strictly (``config.build``): unknown, missing or mistyped keys raise ConfigError naming the file."""
        path, d = read_yaml(path)
        raw = d.get("mjcf")
        if not isinstance(raw, str):
            raise ConfigError(
                "missing required key" if raw is None else f"expected a string, got {raw!r}", path, "mjcf"
            )
        try:
            mjcf = resolve_pkg_path(raw) if raw.startswith("pkg://") else Path(raw).expanduser()
        except FileNotFoundError as e:
            raise ConfigError(str(e), path, "mjcf") from None
        if not mjcf.is_absolute():
            cand = [path.parent / mjcf, PACKAGE_DIR / "models" / mjcf.name]
            mjcf = next((c for c in cand if c.is_file()), cand[0])
        mapping = build(cls, {**d, "mjcf": mjcf.resolve()}, path)
        if len(mapping.keypoints) != sk.N_JOINTS:
            raise ConfigError(
                f"must list {sk.N_JOINTS} entries in MANO order, got {len(mapping.keypoints)}", path, "keypoints"
            )
        if len(mapping.tip_points) != 5:
            raise ConfigError(f"must list 5 entries (thumb..pinky), got {len(mapping.tip_points)}", path, "tip_points")
        for f, v in mapping.ik_angle_weights.items():
            if f not in sk.FINGERS or not (isinstance(v, (int, float)) and 0 <= v < float("inf")):
                raise ConfigError(f"expected {sk.FINGERS} -> a factor >= 0, got {f}: {v!r}", path, "ik_angle_weights")
        probe = mujoco.MjSpec()
        for group in ("compiler", "option"):
            for k, v in (getattr(mapping, group) or {}).items():
                spec_setting(getattr(probe, group), group, k, v, path)
        return mapping


def spec_setting(target, group: str, key: str, value, path: Path | None = None) -> None:
    """Set ``target.key = value`` on an MjSpec's ``compiler`` or ``option`` (``group``): an unknown name or a
    value MuJoCo refuses -> ConfigError naming ``group.key`` (and listing the valid names)."""
    valid = sorted(a for a in dir(target) if not a.startswith("_"))
    if key not in valid:
        raise ConfigError(f"unknown {group} option; valid names: {', '.join(valid)}", path, f"{group}.{key}")
    if key in ENUM_SETTINGS and isinstance(value, str):
        if value.lower() not in enum_names(key):
            raise ConfigError(f"expected one of {', '.join(enum_names(key))}, got {value!r}", path, f"{group}.{key}")
        value = enum_value(key, value)
    try:
        setattr(target, key, value)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"MuJoCo refuses {value!r}: {e}", path, f"{group}.{key}") from None
