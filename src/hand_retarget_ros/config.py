"""Configuration layer (core, no rclpy): where config files are found, the defaults written once, and
strict YAML -> dataclass loading whose mistakes raise :class:`ConfigError` naming the file and key path.

The scene YAML (config/scene.yaml) is read here only: :func:`load_scene` returns a :class:`SceneSetup`.
"""

from __future__ import annotations

import dataclasses
import re
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ament_index_python.packages import get_package_share_directory

from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics, look_at_quat

PACKAGE_DIR = Path(__file__).resolve().parent
CONFIG_DIRS = (PACKAGE_DIR.parents[1] / "config", PACKAGE_DIR / "config")

DEFAULT_HAND = "hands/mpl_right.yaml"  # hand mapping, relative to config/
DEFAULT_SCENE = "scene.yaml"  # object, table, timestep and camera pose, relative to config/
DEFAULT_INTRINSICS = "camera_intrinsics.yaml"  # the synthetic depth camera's lens, relative to config/
DEFAULT_CAMERA_FRAME = "camera_depth_optical_frame"  # frame id of the depth camera's optical frame (REP 103)


class ConfigError(ValueError):
    """A configuration mistake: ``str()`` is one line naming the file, the key path and what was expected.

    ``path`` and ``key`` may be None (a node parameter has no file; a whole-file problem no key).
    """

    def __init__(self, reason: str, path: str | Path | None = None, key: str | None = None):
        self.reason = " ".join(str(reason).split())  # one line: YAML parser messages span several
        self.path = None if path is None else Path(path)
        self.key = key or None
        super().__init__(": ".join(str(p) for p in (self.path, self.key, self.reason) if p is not None))


def find_config(rel: str | Path) -> Path:
    """Resolve a file under config/ (an existing path as is; else the source checkout or installed share/)."""
    p = Path(rel)
    if p.is_file():
        return p
    for d in CONFIG_DIRS:
        if (d / rel).is_file():
            return d / rel
    try:
        share = Path(get_package_share_directory("hand_retarget_ros")) / "config" / rel
        if share.is_file():
            return share
    except Exception:  # no ament index (AMENT_PREFIX_PATH unset) or the package not installed through colcon
        pass
    raise FileNotFoundError(f"config file {str(rel)!r} not found in {[str(d) for d in CONFIG_DIRS]}")


def find_shipped(rel: str | Path) -> Path:
    """A file the package ships beside config/ (e.g. ``models/grasp_policy.pt``): the source checkout's, else the
    installed share/hand_retarget_ros/ (colcon: through the ament index; pip: under ``sys.prefix``). The checkout's
    path when neither has it (for the caller's "no such file" message)."""
    checkout = PACKAGE_DIR.parents[1] / rel
    if checkout.is_file():
        return checkout
    shares = [Path(sys.prefix) / "share" / "hand_retarget_ros"]
    try:
        shares.insert(0, Path(get_package_share_directory("hand_retarget_ros")))
    except Exception:  # no ament index (AMENT_PREFIX_PATH unset) or the package not installed through colcon
        pass
    return next((d / rel for d in shares if (d / rel).is_file()), checkout)


def read_yaml(path_or_rel: str | Path) -> tuple[Path, dict[str, Any]]:
    """(resolved path, top-level mapping) of a YAML file found by :func:`find_config`; an empty file is {}."""
    path = find_config(path_or_rel)
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as e:
        raise ConfigError(f"not valid YAML: {e}", path) from None
    except UnicodeDecodeError:
        raise ConfigError("not a text file (YAML is UTF-8 text)", path) from None
    if data is None:
        return path, {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a mapping at the top level, got {type(data).__name__}", path)
    return path, dict(data)


def join_key(prefix: str, name: str | int) -> str:
    """``scene`` + ``object`` -> ``scene.object``; an int index -> ``size[2]``."""
    if isinstance(name, int):
        return f"{prefix}[{name}]"
    return f"{prefix}.{name}" if prefix else name


def check_keys(
    data: Any, valid: typing.Iterable[str], path: Path | None, key: str = "", required: typing.Iterable[str] = ()
) -> dict[str, Any]:
    """``data`` as a dict, after checking it is a mapping with only ``valid`` keys and all ``required`` ones."""
    valid = list(valid)
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"expected a mapping with keys {', '.join(valid)}; got {type(data).__name__} {data!r}", path, key
        )
    for k in data:
        if k not in valid:
            raise ConfigError(f"unknown key; valid keys: {', '.join(valid)}", path, join_key(key, str(k)))
    for k in required:
        if k not in data:
            raise ConfigError("missing required key", path, join_key(key, k))
    return dict(data)


def describe_type(hint: Any) -> str:
    """Words for a type hint in an error message."""
    if hint is bool:
        return "true or false"
    if hint is int:
        return "an integer"
    if hint is float:
        return "a number"
    if hint is str or hint is Path:
        return "a string"
    if hint is np.ndarray:
        return "a list of numbers"
    if dataclasses.is_dataclass(hint):
        return "a mapping"
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join("null" if a is type(None) else describe_type(a) for a in args)
    if origin is list or hint is list:
        return f"a list of {describe_type(args[0]).removeprefix('a ').removeprefix('an ')}s" if args else "a list"
    if origin is dict or hint is dict:
        return "a mapping"
    return getattr(hint, "__name__", str(hint))


def convert(hint: Any, value: Any, path: Path | None, key: str) -> Any:
    """``value`` checked against the type hint ``hint`` (numbers as float where a float is expected;
    nested dataclasses built by :func:`build`); wrong type -> ConfigError naming ``key``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or isinstance(hint, (str, typing.TypeVar)):
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return convert(a, value, path, key)
            except ConfigError:
                pass
        raise ConfigError(f"expected {describe_type(hint)}, got {type(value).__name__} {value!r}", path, key)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return value if isinstance(value, hint) else build(hint, value, path, key)
    bad = ConfigError(f"expected {describe_type(hint)}, got {type(value).__name__} {value!r}", path, key)
    if hint is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    if hint is Path:
        if not isinstance(value, (str, Path)):
            raise bad
        return Path(value)
    if hint is np.ndarray:
        if not isinstance(value, (list, tuple, np.ndarray)):
            raise bad
        return np.asarray([convert(float, v, path, join_key(key, i)) for i, v in enumerate(value)], float)
    if origin is list or hint is list:
        if not isinstance(value, (list, tuple)):
            raise bad
        return [convert(args[0], v, path, join_key(key, i)) for i, v in enumerate(value)] if args else list(value)
    if origin is dict or hint is dict:
        if not isinstance(value, Mapping):
            raise bad
        if not args:
            return dict(value)
        return {
            convert(args[0], k, path, join_key(key, str(k))): convert(args[1], v, path, join_key(key, str(k)))
            for k, v in value.items()
        }
    return value


# Not dacite / pydantic: the configs stay plain dataclasses validated by their own __post_init__, and the one
# extra thing needed (file + key path in a one-line error) is ~100 lines, less than a dependency in the ROS env.
def build(cls: type, data: Any, path: Path | None, key: str = "") -> Any:
    """Strictly build the dataclass ``cls`` from the mapping ``data`` read from ``path`` at ``key``.

    Unknown key -> ConfigError listing the valid keys; a missing required key, a value of the wrong
    type (from the field's annotation) or a value ``cls.__post_init__`` rejects (a ValueError whose
    message starts with the field's name) -> ConfigError with the file and the key path.
    """
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    required = [f.name for f in fields if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    data = check_keys(data, names, path, key, required)
    hints = typing.get_type_hints(cls)
    kwargs = {k: convert(hints.get(k, Any), v, path, join_key(key, k)) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        m = re.match(r"[A-Za-z_]\w*", str(e))
        field = m.group(0) if m and m.group(0) in names else None
        raise ConfigError(str(e), path, join_key(key, field) if field else key) from None


@dataclass
class CameraSection:
    """The scene YAML's ``camera:`` section: the optical frame's pose in the world, by ``look_at`` or
    ``quat_wxyz`` (w, x, y, z); no pose given = :class:`~hand_retarget_ros.model.skeleton.CameraExtrinsics`' default."""

    frame_id: str = DEFAULT_CAMERA_FRAME
    position: list[float] | None = None
    look_at: list[float] | None = None
    quat_wxyz: list[float] | None = None

    def __post_init__(self):
        if self.look_at is not None and self.quat_wxyz is not None:
            raise ValueError(f"look_at and quat_wxyz both given ({self.look_at}, {self.quat_wxyz}): give one")
        if self.position is None and (self.look_at is not None or self.quat_wxyz is not None):
            raise ValueError("position is required with look_at or quat_wxyz")
        if self.position is not None and self.look_at is None and self.quat_wxyz is None:
            raise ValueError(f"position {self.position} needs look_at or quat_wxyz")
        if self.look_at is not None and (len(self.look_at) != 3 or self.look_at == self.position):
            raise ValueError(f"look_at must be 3 values other than position, got {self.look_at}")

    def extrinsics(self) -> CameraExtrinsics:
        if self.position is None:
            return CameraExtrinsics()
        if self.look_at is not None:
            return CameraExtrinsics(np.asarray(self.position, float), look_at_quat(self.position, self.look_at))
        return CameraExtrinsics(np.asarray(self.position, float), np.asarray(self.quat_wxyz, float))


@dataclass
class SceneSetup:
    """A loaded scene YAML: the task scene, the camera->world transform and the frame id it applies to."""

    scene: SceneConfig
    camera: CameraExtrinsics
    camera_frame_id: str
    path: Path


def load_scene(path_or_rel: str | Path = DEFAULT_SCENE) -> SceneSetup:
    """Read a scene YAML (``scene:`` -> SceneConfig, ``camera:`` -> CameraExtrinsics + frame id), strictly."""
    path, data = read_yaml(path_or_rel)
    data = check_keys(data, ("scene", "camera"), path)
    scene = build(SceneConfig, data.get("scene") or {}, path, "scene")
    section = build(CameraSection, data.get("camera") or {}, path, "camera")
    try:
        camera = section.extrinsics()
    except ValueError as e:
        m = re.match(r"[A-Za-z_]\w*", str(e))
        field = m.group(0) if m and m.group(0) in ("position", "quat_wxyz") else None
        raise ConfigError(str(e), path, join_key("camera", field) if field else "camera") from None
    return SceneSetup(scene, camera, section.frame_id, path)
