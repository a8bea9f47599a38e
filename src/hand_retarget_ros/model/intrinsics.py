"""Pinhole intrinsics of a depth image, with ROS CameraInfo and camera_calibration YAML conversion.

One class for the renderer, the camera driver, preprocessing and the HPE node; YAML files are read through
the config layer (``hand_retarget_ros.config``: mistakes raise ConfigError naming the file and key).
(image_geometry's PinholeCameraModel has no PyPI wheel here.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hand_retarget_ros.config import ConfigError, build, check_keys, convert, join_key, read_yaml

#: keys of the ROS camera_calibration layout, of its matrices, and of a CameraInfo-like mapping
CALIBRATION_KEYS = (
    "image_width",
    "image_height",
    "camera_name",
    "camera_matrix",
    "distortion_model",
    "distortion_coefficients",
    "rectification_matrix",
    "projection_matrix",
)
MATRIX_KEYS = ("rows", "cols", "data")
CAMERA_INFO_KEYS = (
    "width",
    "height",
    "k",
    "K",
    "d",
    "D",
    "distortion_model",
    "r",
    "R",
    "p",
    "P",
    "binning_x",
    "binning_y",
)


@dataclass
class Intrinsics:
    """Pinhole intrinsics of the depth image (optical frame, REP 103; OpenCV pixel convention)."""

    width: int = 320
    height: int = 240
    fx: float = 285.0
    fy: float = 285.0
    cx: float = 160.0
    cy: float = 120.0

    def __post_init__(self) -> None:
        self.width, self.height = int(self.width), int(self.height)
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in (self.fx, self.fy, self.cx, self.cy))
        if self.width < 1 or self.height < 1:
            raise ValueError(f"width and height must be positive, got {self.width}x{self.height}")
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not (np.isfinite(v) and (v > 0 or name in ("cx", "cy"))):
                raise ValueError(f"{name} must be {'> 0' if name in ('fx', 'fy') else 'finite'}, got {v}")

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fy))))

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same lens at another resolution (pixel-centre convention kept)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5
        )

    def project(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) pixel coordinates (u, v) of (..., 3) points in the optical frame."""
        p = np.asarray(points, float)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], -1)

    def backproject(self, depth_m: np.ndarray) -> np.ndarray:
        """(H, W, 3) optical-frame points of a depth image in metres (invalid pixels give z = 0)."""
        z = np.asarray(depth_m, np.float32)
        h, w = z.shape
        u = (np.arange(w, dtype=np.float32) - self.cx) / self.fx
        v = (np.arange(h, dtype=np.float32) - self.cy) / self.fy
        return np.stack([z * u[None, :], z * v[:, None], z], -1)

    # --- ROS CameraInfo / YAML -------------------------------------------------------------------
    def to_camera_info_dict(self) -> dict[str, Any]:
        """Fields of sensor_msgs/CameraInfo: ``width, height, distortion_model`` (plumb_bob), ``d``
        (5 zeros), ``k`` (9), ``r`` (identity, 9), ``p`` (12), ``binning_x/y`` (0)."""
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "plumb_bob",
            "d": [0.0] * 5,
            "k": self.K.reshape(-1).tolist(),
            "r": np.eye(3).reshape(-1).tolist(),
            "p": np.hstack([self.K, np.zeros((3, 1))]).reshape(-1).tolist(),
            "binning_x": 0,
            "binning_y": 0,
        }

    @classmethod
    def from_k(cls, width: int, height: int, k: Any) -> "Intrinsics":
        """From a row-major 3x3 K (e.g. CameraInfo.k)."""
        k = np.asarray(k, float).reshape(3, 3)
        return cls(int(width), int(height), k[0, 0], k[1, 1], k[0, 2], k[1, 2])

    @classmethod
    def from_dict(cls, d: dict) -> "Intrinsics":
        """From either the ROS camera_calibration YAML layout (``image_width``, ``image_height``,
        ``camera_matrix: {data: [...]}``), a CameraInfo-like dict (``width``, ``height``, ``k``) or flat
        ``width, height, fx, fy, cx, cy``. Nonzero distortion coefficients are rejected (the renderer and
        the HPE assume a rectified image)."""
        dist = d.get("distortion_coefficients", d.get("d"))
        if isinstance(dist, dict):
            dist = dist.get("data")
        if dist is not None and np.any(np.abs(np.asarray(dist, float)) > 1e-9):
            raise ValueError("intrinsics with lens distortion are not supported: rectify the images (D must be 0)")
        if "camera_matrix" in d:
            return cls.from_k(d["image_width"], d["image_height"], d["camera_matrix"]["data"])
        if "k" in d or "K" in d:
            return cls.from_k(d["width"], d["height"], d.get("k", d.get("K")))
        known = set(cls.__dataclass_fields__)
        missing = known - set(d)
        if missing:
            raise ValueError(f"intrinsics need {sorted(known)}; missing {sorted(missing)}")
        return cls(**{k: d[k] for k in known})

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Intrinsics":
        """Load a YAML written by :meth:`to_yaml` / ROS camera_calibration, a CameraInfo-like one (``width,
        height, k[, d]``) or a flat one (``width, height, fx, fy, cx, cy``), strictly: unknown or missing keys,
        wrong types and bad values raise ConfigError naming the file and key. A top-level ``intrinsics:`` key
        is looked into; a relative path is also looked for under config/."""
        path, d = read_yaml(path)
        key = ""
        if "intrinsics" in d:
            d, key = d["intrinsics"], "intrinsics"
        if not isinstance(d, dict):
            raise ConfigError(f"expected a mapping, got {type(d).__name__}", path, key)
        if "camera_matrix" in d:
            d = check_keys(d, CALIBRATION_KEYS, path, key, required=("image_width", "image_height"))
            for m in ("camera_matrix", "distortion_coefficients", "rectification_matrix", "projection_matrix"):
                if m in d:
                    check_keys(d[m], MATRIX_KEYS, path, join_key(key, m), required=("data",))
            size, k_key, dist_key = ("image_width", "image_height"), "camera_matrix.data", "distortion_coefficients"
            k = d["camera_matrix"]["data"]
            dist = d.get("distortion_coefficients", {}).get("data")
        elif "k" in d or "K" in d:
            d = check_keys(d, CAMERA_INFO_KEYS, path, key, required=("width", "height"))
            size, k_key, dist_key = ("width", "height"), "k" if "k" in d else "K", "d" if "d" in d else "D"
            k, dist = d[k_key], d.get(dist_key)
        else:  # flat: all six, as from_dict wants them
            names = list(cls.__dataclass_fields__)
            return build(cls, check_keys(d, names, path, key, required=names), path, key)
        w, h = (convert(int, d[n], path, join_key(key, n)) for n in size)
        k = convert(list[float], k, path, join_key(key, k_key))
        if len(k) != 9:
            raise ConfigError(
                f"expected the 9 values of the row-major 3x3 camera matrix, got {len(k)}", path, join_key(key, k_key)
            )
        if dist is not None and np.any(np.abs(convert(list[float], dist, path, join_key(key, dist_key))) > 1e-9):
            raise ConfigError(
                "intrinsics with lens distortion are not supported: rectify the images (D must be 0)",
                path,
                join_key(key, dist_key),
            )
        try:
            return cls.from_k(w, h, k)
        except ValueError as e:
            raise ConfigError(str(e), path, key) from None

    def to_yaml(self, path: str | Path, camera_name: str = "depth") -> None:
        """Write the ROS camera_calibration layout (readable by camera_info_manager)."""
        ci = self.to_camera_info_dict()
        d = {
            "image_width": self.width,
            "image_height": self.height,
            "camera_name": camera_name,
            "camera_matrix": {"rows": 3, "cols": 3, "data": ci["k"]},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {"rows": 1, "cols": 5, "data": ci["d"]},
            "rectification_matrix": {"rows": 3, "cols": 3, "data": ci["r"]},
            "projection_matrix": {"rows": 3, "cols": 4, "data": ci["p"]},
        }
        Path(path).write_text(yaml.safe_dump(d, sort_keys=False))
