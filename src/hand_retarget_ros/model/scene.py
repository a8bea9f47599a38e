"""Task scene: table and object, configurable from YAML, added to a hand's MjSpec."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from hand_retarget_ros.model.object_distance import SHAPES
from hand_retarget_ros.validation import object_pose_error, timestep_error

#: option attributes MuJoCo stores as enums: a YAML may name the value (integrator: implicitfast)
ENUM_SETTINGS = {
    "integrator": (mujoco.mjtIntegrator, "mjINT_"),
    "cone": (mujoco.mjtCone, "mjCONE_"),
    "jacobian": (mujoco.mjtJacobian, "mjJAC_"),
    "solver": (mujoco.mjtSolver, "mjSOL_"),
}


def enum_names(key: str) -> list[str]:
    """The value names of the enum option ``key`` (ENUM_SETTINGS), lower case: ``euler``, ``implicitfast``, ..."""
    enum, prefix = ENUM_SETTINGS[key]
    return [n[len(prefix) :].lower() for n in enum.__members__]


def enum_value(key: str, name: str) -> int:
    """The integer MuJoCo stores for the value ``name`` (one of :func:`enum_names`) of the enum option ``key``."""
    enum, prefix = ENUM_SETTINGS[key]
    return int(getattr(enum, prefix + name.upper()))


@dataclass
class ObjectConfig:
    shape: str = "sphere"  # sphere (the authors' dataset), cylinder, box
    size: list[float] = field(default_factory=lambda: [0.035])  # MuJoCo geom size
    mass: float = 0.1
    friction: list[float] = field(default_factory=lambda: [1.0, 0.02, 0.001])
    pos: list[float] | None = None  # default: resting on the table at the origin
    quat: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])

    def __post_init__(self):
        if self.shape not in SHAPES[:3]:
            raise ValueError(f"shape must be one of sphere, cylinder, box; got {self.shape!r}")
        need = {"sphere": 1, "cylinder": 2, "box": 3}[self.shape]
        if len(self.size) < need or not all(np.isfinite(v) and v > 0 for v in self.size[:need]):
            raise ValueError(f"size: a {self.shape} needs {need} positive values, got {self.size}")
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"mass must be > 0, got {self.mass}")
        if len(self.friction) != 3 or not all(np.isfinite(v) and v >= 0 for v in self.friction):
            raise ValueError(f"friction must be 3 values >= 0 (sliding, torsional, rolling), got {self.friction}")
        if self.pos is not None and (len(self.pos) != 3 or not np.isfinite(self.pos).all()):
            raise ValueError(f"pos must be 3 finite values (or absent), got {self.pos}")
        if len(self.quat) != 4 or not np.isfinite(self.quat).all() or not np.any(self.quat):
            raise ValueError(f"quat must be 4 finite values (w, x, y, z), not all 0, got {self.quat}")
        self.size = [float(v) for v in self.size[:need]]

    @property
    def rest_height(self) -> float:
        """Height of the centre above the table top when resting upright."""
        return self.size[0] if self.shape == "sphere" else self.size[-1]


@dataclass
class SceneConfig:
    object: ObjectConfig = field(default_factory=ObjectConfig)
    table_height: float = 0.0  # z of the table top
    table_half_size: list[float] = field(default_factory=lambda: [0.45, 0.45, 0.02])
    table_friction: list[float] = field(default_factory=lambda: [0.8, 0.02, 0.001])
    timestep: float = 0.002
    # the contact model of grasping, for every hand whatever its own file sets (a hand YAML's ``option`` still
    # wins): pyramidal cones with impratio 1 let a held object slip (docs/hands.md, "Contact physics")
    cone: str = "elliptic"  # pyramidal | elliptic
    impratio: float = 5.0  # friction-to-normal impedance ratio (elliptic cones)
    integrator: str = "implicitfast"  # euler | rk4 | implicit | implicitfast

    def __post_init__(self):
        if not np.isfinite(self.table_height):
            raise ValueError(f"table_height must be finite, got {self.table_height}")
        if len(self.table_half_size) != 3 or not all(np.isfinite(v) and v > 0 for v in self.table_half_size):
            raise ValueError(f"table_half_size must be 3 positive values, got {self.table_half_size}")
        if len(self.table_friction) != 3 or not all(np.isfinite(v) and v >= 0 for v in self.table_friction):
            raise ValueError(f"table_friction must be 3 values >= 0, got {self.table_friction}")
        err = timestep_error(self.timestep)
        if err is not None:
            raise ValueError(err)
        for key in ("cone", "integrator"):
            if str(getattr(self, key)).lower() not in enum_names(key):
                raise ValueError(f"{key} must be one of {', '.join(enum_names(key))}, got {getattr(self, key)!r}")
        if not (np.isfinite(self.impratio) and self.impratio >= 1.0):
            raise ValueError(f"impratio must be >= 1, got {self.impratio}")
        if self.object.pos is not None:  # where the sim would place it: not 1 km away, not inside the table
            err = object_pose_error(self.object.pos, self.object.quat, self.table_height, self.object.rest_height)
            if err is not None:
                raise ValueError(f"object {err}")

    def object_pos(self) -> np.ndarray:
        if self.object.pos is not None:
            return np.asarray(self.object.pos, float)
        return np.array([0.0, 0.0, self.table_height + self.object.rest_height])

    def to_dict(self) -> dict:
        return asdict(self)


def add_scene(spec: mujoco.MjSpec, cfg: SceneConfig) -> None:
    """Add the table (static) and the free object to ``spec``."""
    spec.option.timestep = cfg.timestep
    spec.option.cone = enum_value("cone", cfg.cone)
    spec.option.impratio = float(cfg.impratio)
    spec.option.integrator = enum_value("integrator", cfg.integrator)
    wb = spec.worldbody
    hs = cfg.table_half_size
    wb.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=hs,
        pos=[0, 0, cfg.table_height - hs[2]],
        friction=cfg.table_friction,
        contype=1,
        conaffinity=1,
        rgba=[0.45, 0.35, 0.25, 1],
        solref=[0.004, 1],
        solimp=[0.95, 0.99, 0.001, 0.5, 2],
    )
    wb.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2, 2, 0.1],
        pos=[0, 0, cfg.table_height - 0.75],
        contype=1,
        conaffinity=1,
        rgba=[0.3, 0.3, 0.3, 1],
    )
    o = cfg.object
    body = wb.add_body(name="object", pos=cfg.object_pos(), quat=o.quat)
    body.add_freejoint(name="object_free")
    gtype = {
        "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
        "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
        "box": mujoco.mjtGeom.mjGEOM_BOX,
    }[o.shape]
    size = list(o.size) + [0.0] * (3 - len(o.size))
    body.add_geom(
        name="object_geom",
        type=gtype,
        size=size,
        mass=o.mass,
        friction=o.friction,
        contype=1,
        conaffinity=3,
        condim=6,
        rgba=[0.2, 0.5, 0.9, 1],  # 6: rolling friction stops a rolling ball
        solref=[0.004, 1],
        solimp=[0.95, 0.99, 0.001, 0.5, 2],
    )
    wb.add_camera(name="overview", pos=[0.0, 0.55, 0.5], xyaxes=[-1, 0, 0, 0, -0.6, 0.8])
