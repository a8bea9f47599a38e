"""Depth preprocessing for the hand pose estimator: find the hand, crop a metric cube around it.

The crop follows DeepPrior (Oberweger et al., CVWW 2015) and DeepPrior++ (ICCVW 2017): a cube of
``cube_mm`` (250 mm) edge centred on the hand's 3D centre of mass is projected into the image, the
window is resampled to ``size`` x ``size`` pixels and the depth inside the cube is normalised to
[-1, 1] (-1 = the cube's front face, +1 = its back face or no data). The network regresses the
21 joints as offsets from the cube centre in units of half the cube edge; ``Crop.to_camera`` maps
them back to metres in the camera optical frame (REP 103: x right, y down, z forward).

Finding the hand (``find_hand``) — a heuristic for a camera that looks *down* at a table, as the
synthetic camera does (config/scene.yaml: 0.45 m above the table, 0.5 m in front of the object):

1. Valid pixels: depth in [``min_depth_mm``, ``max_depth_mm``] (0 = no data).
2. The table: the dominant plane, found by RANSAC on a sparse grid of back-projected pixels and
   refined by least squares. When its inliers cover at least ``plane_min_fraction`` of the valid
   samples, every pixel on it (within ``plane_mm``, relaxed with the sensor's depth noise) or behind
   it (floor, background) is dropped. The nearest-pixel rule of DeepPrior alone fails in this view:
   the table's near edge, at the bottom of the image, is closer to the camera than the hand.
3. What is left (hand, arm, object, speckle) is opened with a 3x3 kernel (speckle), split at depth
   discontinuities larger than ``edge_mm`` (so a hand in front of the object is not merged with it)
   and labelled into 8-connected components.
4. Blobs with a metric area (pixels x (z/fx) x (z/fy)) of at least ``min_area_cm2`` are candidates.
   Each of the ``candidates`` largest gets a centre: the back-projected centre of mass of the blob,
   refined (``refine_iters`` mean-shift steps) as the centre of mass of all foreground points inside
   the cube around the current centre, which gathers finger pieces split off by step 3.
5. ``select="largest"`` (default): the hand is the candidate whose cube holds the most foreground
   (metric area). Above the table the hand (with its forearm) is the biggest thing in view; the
   object (a 3.5 cm sphere, ~38 cm^2) is smaller. The nearest-blob rule (``select="nearest"``,
   DeepPrior's) fails here: while the hand reaches in from far away it can be *farther* along the
   optical axis than the object. ``nearest`` remains for a hand held towards the camera.
6. "No hand" unless the chosen cube holds ``hand_area_cm2`` (40 cm^2) of foreground: a hand seen
   from the camera covers 40-200 cm^2 (99 % of the synthetic frames > 42), the object alone ~28.

With no dominant plane (e.g. a hand in front of a distant wall, the NYU/ICVL setting) step 2 is
skipped; use ``select="nearest"`` there when the body is in view.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hand_retarget_ros.model.intrinsics import Intrinsics


@dataclass
class DetectorConfig:
    """Parameters of ``find_hand`` (see the module docstring for the steps)."""

    min_depth_mm: float = 150.0
    max_depth_mm: float = 1500.0
    remove_plane: bool = True
    plane_mm: float = 10.0  # inlier band of the table plane at 1 m; grows with the depth noise (z^2)
    plane_min_fraction: float = 0.25  # of the valid grid samples
    ransac_iters: int = 48
    grid_stride: int = 4  # on the downsampled image
    edge_mm: float = 25.0
    min_area_cm2: float = 3.0  # a blob that can seed the hand (fingers split off by step 3 are small)
    hand_area_cm2: float = 40.0  # foreground area in the cube around the hand, else "no hand"
    select: str = "largest"  # largest: most foreground in the cube | nearest: DeepPrior's nearest blob
    candidates: int = 5  # blobs (by area) whose cubes "largest" compares
    refine_iters: int = 2
    downsample: int = 2  # the search runs on every 2nd pixel of every 2nd row

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict | None) -> "DetectorConfig":
        d = dict(d or {})
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown detector keys: {sorted(unknown)}")
        return cls(**d)


@dataclass
class Crop:
    """A normalised depth crop and the transform back to the camera frame.

    ``image``: (size, size) float32 in [-1, 1]; ``center``: (3,) metres, camera optical frame (the
    cube centre); ``cube``: cube edge in metres; ``affine``: 2x3 matrix image pixel -> crop pixel.
    """

    image: np.ndarray
    center: np.ndarray
    cube: float
    affine: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    coverage: float = 0.0  # fraction of crop pixels with hand/object data

    @property
    def size(self) -> int:
        return int(self.image.shape[0])

    def to_camera(self, norm: np.ndarray) -> np.ndarray:
        """Normalised cube offsets (..., 3) (units of half the cube edge) -> metres, camera frame."""
        return self.center + np.asarray(norm, np.float64) * (self.cube / 2)

    def from_camera(self, points_m: np.ndarray) -> np.ndarray:
        """Metres in the camera frame (..., 3) -> normalised cube offsets (the network's target)."""
        return (np.asarray(points_m, np.float64) - self.center) / (self.cube / 2)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) -> crop pixel coordinates (..., 2) (for plots and tests)."""
        p = np.asarray(points_m, np.float64)
        uv = np.stack([self.fx * p[..., 0] / p[..., 2] + self.cx, self.fy * p[..., 1] / p[..., 2] + self.cy], -1)
        return uv @ self.affine[:, :2].T + self.affine[:, 2]


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_RAY_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _rays(h: int, w: int, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (u - cx) / fx and (v - cy) / fy, cached per image size and intrinsics."""
    key = (h, w, float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy))
    r = _RAY_CACHE.get(key)
    if r is None:
        rx = ((np.arange(w, dtype=np.float32) - key[4]) / key[2])[None, :].repeat(h, 0)
        ry = ((np.arange(h, dtype=np.float32) - key[5]) / key[3])[:, None].repeat(w, 1)
        if len(_RAY_CACHE) > 8:
            _RAY_CACHE.clear()
        r = _RAY_CACHE[key] = (rx, ry)
    return r


def _plane_dist(points: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """|n·p + c| for (N, 3) points and (K, 3) planes -> (N, K), element-wise: no BLAS call (a threaded
    BLAS on a loaded machine turns this microsecond product into tens of milliseconds)."""
    return np.abs(
        points[:, 0:1] * normals[:, 0] + points[:, 1:2] * normals[:, 1] + points[:, 2:3] * normals[:, 2] + offsets
    )


def fit_plane(points: np.ndarray, thresh: float, iters: int, seed: int = 0) -> tuple[np.ndarray, float, int] | None:
    """RANSAC plane n·p + c = 0 of (N, 3) points (mm): (unit normal, c, inlier count), or None.

    Deterministic (fixed ``seed``); refined by least squares on the inliers (the smallest eigenvector
    of their 3x3 scatter). The normal is oriented towards the camera (the origin has a positive signed
    distance)."""
    points = np.asarray(points, np.float32)
    n = len(points)
    if n < 3:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, (iters, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.sqrt((nrm * nrm).sum(1))
    ok = ln > 1e-6
    if not ok.any():
        return None
    nrm = nrm[ok] / ln[ok, None]
    off = -(nrm * a[ok]).sum(1)
    counts = (_plane_dist(points, nrm, off) < thresh).sum(0)
    best = int(np.argmax(counts))
    inl = points[_plane_dist(points, nrm[best : best + 1], off[best : best + 1])[:, 0] < thresh].astype(np.float64)
    if len(inl) < 3:
        return None
    centroid = inl.mean(0)
    q = inl - centroid
    scatter = np.array([[(q[:, i] * q[:, j]).sum() for j in range(3)] for i in range(3)])
    normal = np.linalg.eigh(scatter)[1][:, 0]
    c0 = -float((normal * centroid).sum())
    if c0 < 0:  # orient towards the camera at the origin
        normal, c0 = -normal, -c0
    inliers = int((_plane_dist(points, normal[None].astype(np.float32), np.float32([c0]))[:, 0] < thresh).sum())
    return normal, c0, inliers


@dataclass
class Plane:
    """The table: n·p + c = 0 (mm, camera frame, n towards the camera); pixels with a signed distance
    below ``thresh`` are on or behind it."""

    normal: np.ndarray
    offset: float
    thresh: float


def find_plane(depth_mm: np.ndarray, intr: Intrinsics, cfg: DetectorConfig) -> Plane | None:
    """The dominant plane of a depth image (RANSAC on a ``grid_stride`` grid), or None when it covers
    less than ``plane_min_fraction`` of the valid samples."""
    d = depth_mm
    h, w = d.shape
    rx, ry = _rays(h, w, intr)
    s = max(1, int(cfg.grid_stride))
    dg = d[::s, ::s]
    g = (dg >= cfg.min_depth_mm) & (dg <= cfg.max_depth_mm)
    z = dg[g]
    if len(z) < 30:
        return None
    pts = np.stack([rx[::s, ::s][g] * z, ry[::s, ::s][g] * z, z], 1)
    zmed = float(np.median(z)) / 1000.0
    thresh = cfg.plane_mm + 5.0 * zmed * zmed  # + the sensor's z^2 noise (~1.5 mm at 0.5 m, 2 sigma)
    fit = fit_plane(pts, thresh, cfg.ransac_iters)
    if fit is None or fit[2] < cfg.plane_min_fraction * len(z):
        return None
    return Plane(np.asarray(fit[0], np.float32), float(fit[1]), float(thresh))


def foreground(
    depth_mm: np.ndarray,
    intr: Intrinsics,
    cfg: DetectorConfig,
    plane: Plane | None = None,
    window: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """Bool mask of valid pixels in front of ``plane`` (if any), speckle removed (3x3 cross opening: it
    keeps 3-px-wide fingers);
    ``window`` = (v0, v1, u0, u1) restricts it to that part of the image (the mask has its shape)."""
    h, w = depth_mm.shape
    v0, v1, u0, u1 = window or (0, h, 0, w)
    d = depth_mm[v0:v1, u0:u1]
    valid = (d >= cfg.min_depth_mm) & (d <= cfg.max_depth_mm)
    if plane is not None:
        rx, ry = _rays(h, w, intr)
        n = plane.normal
        k = n[0] * rx[v0:v1, u0:u1] + n[1] * ry[v0:v1, u0:u1] + n[2]
        valid &= d * k + np.float32(plane.offset) > plane.thresh  # > 0: between the camera and the plane
    m = cv2.morphologyEx(valid.view(np.uint8), cv2.MORPH_OPEN, _CROSS)
    return m.view(bool)


def _edges(d: np.ndarray, fg: np.ndarray, edge_mm: float) -> np.ndarray:
    """Pixels next to a depth jump > edge_mm between two foreground neighbours."""
    e = np.zeros_like(fg)
    dx = (np.abs(d[:, 1:] - d[:, :-1]) > edge_mm) & fg[:, 1:] & fg[:, :-1]
    dy = (np.abs(d[1:] - d[:-1]) > edge_mm) & fg[1:] & fg[:-1]
    e[:, 1:] |= dx
    e[:, :-1] |= dx
    e[1:] |= dy
    e[:-1] |= dy
    return e


def _cube_com(
    d: np.ndarray, fg: np.ndarray, intr: Intrinsics, c: np.ndarray, cube_mm: float, min_px: int = 20
) -> tuple[np.ndarray, float] | None:
    """(centre of mass (mm), metric area (cm^2)) of the foreground points inside the cube around ``c``."""
    h, w = d.shape
    half = cube_mm / 2
    z = max(c[2], 1.0)
    u, v = intr.fx * c[0] / z + intr.cx, intr.fy * c[1] / z + intr.cy
    hu, hv = intr.fx * half / max(z - half, 50.0), intr.fy * half / max(z - half, 50.0)
    u0, u1 = int(max(0, np.floor(u - hu))), int(min(w, np.ceil(u + hu) + 1))
    v0, v1 = int(max(0, np.floor(v - hv))), int(min(h, np.ceil(v + hv) + 1))
    if u1 <= u0 or v1 <= v0:
        return None
    rx, ry = _rays(h, w, intr)
    dd, mm = d[v0:v1, u0:u1], fg[v0:v1, u0:u1]
    zz = dd[mm]
    if zz.size < min_px:
        return None
    x, y = rx[v0:v1, u0:u1][mm] * zz, ry[v0:v1, u0:u1][mm] * zz
    ins = (np.abs(zz - c[2]) < half) & (np.abs(x - c[0]) < half) & (np.abs(y - c[1]) < half)
    if ins.sum() < min_px:
        return None
    area = float((zz[ins] ** 2).sum() / (intr.fx * intr.fy) / 100.0)
    return np.array([x[ins].mean(), y[ins].mean(), zz[ins].mean()]), area


def find_hand(
    depth_mm: np.ndarray,
    intr: Intrinsics,
    cube_mm: float = 250.0,
    cfg: DetectorConfig | None = None,
    fg: np.ndarray | None = None,
) -> np.ndarray | None:
    """The hand's 3D centre (mm, camera frame) in a float32 depth image, or None when no sizeable blob
    is in view. ``fg``: the foreground mask (default ``foreground`` with the image's dominant plane)."""
    cfg = cfg or DetectorConfig()
    d = np.asarray(depth_mm, np.float32)
    if fg is None:
        fg = foreground(d, intr, cfg, find_plane(d, intr, cfg) if cfg.remove_plane else None)
    if not fg.any():
        return None
    m = fg & ~_edges(d, fg, cfg.edge_mm)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m.view(np.uint8), connectivity=8)
    if n <= 1:
        return None
    # a blob smaller than min_area even at max_depth cannot count: skip them before any per-pixel work
    zmax = cfg.max_depth_mm
    min_px = cfg.min_area_cm2 * 100.0 / ((zmax / intr.fx) * (zmax / intr.fy))
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_px) + 1
    if big.size == 0:
        return None
    lab = labels.ravel()
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    zmean = np.bincount(lab, weights=d.ravel(), minlength=n) / np.maximum(cnt, 1)
    area_cm2 = cnt * (zmean / intr.fx) * (zmean / intr.fy) / 100.0
    cand = big[area_cm2[big] >= cfg.min_area_cm2]
    if cand.size == 0:
        return None
    if cfg.select == "nearest":
        cand = cand[np.argsort(zmean[cand])[:1]]
    elif cfg.select == "largest":
        cand = cand[np.argsort(-area_cm2[cand])[: max(1, cfg.candidates)]]
    else:
        raise ValueError(f"select must be 'largest' or 'nearest', got {cfg.select!r}")
    h, w = d.shape
    rx, ry = _rays(h, w, intr)
    best, best_area = None, -1.0
    for lb in cand:
        x, y, bw, bh = stats[lb, :4]
        sl = np.s_[y : y + bh, x : x + bw]
        sel = labels[sl] == lb
        zz = d[sl][sel]
        c = np.array([(rx[sl][sel] * zz).mean(), (ry[sl][sel] * zz).mean(), zz.mean()])
        for _ in range(cfg.refine_iters):
            r = _cube_com(d, fg, intr, c, cube_mm)
            if r is None:
                break
            c = r[0]
        r = _cube_com(d, fg, intr, c, cube_mm)
        if r is not None and r[1] > best_area:
            best, best_area = c, r[1]
    if best is None or best_area < cfg.hand_area_cm2:
        return None  # too little in the cube for a hand (e.g. the object alone)
    return best


def _window(
    intr: Intrinsics, center_mm: np.ndarray, cube_mm: float, h: int, w: int
) -> tuple[float, float, float, float, tuple[int, int, int, int]]:
    """Projected centre (u, v), half window (hu, hv) in pixels and the clipped pixel window."""
    z = float(center_mm[2])
    u = intr.fx * center_mm[0] / z + intr.cx
    v = intr.fy * center_mm[1] / z + intr.cy
    hu, hv = intr.fx * cube_mm / 2 / z, intr.fy * cube_mm / 2 / z
    win = (
        int(np.clip(np.floor(v - hv), 0, h)),
        int(np.clip(np.ceil(v + hv) + 1, 0, h)),
        int(np.clip(np.floor(u - hu), 0, w)),
        int(np.clip(np.ceil(u + hu) + 1, 0, w)),
    )
    return u, v, hu, hv, win


def crop_at(
    depth_mm: np.ndarray,
    intr: Intrinsics,
    center_mm: np.ndarray,
    cube_mm: float = 250.0,
    size: int = 96,
    plane: Plane | None = None,
    cfg: DetectorConfig | None = None,
) -> Crop:
    """The normalised crop of the cube centred at ``center_mm`` (camera frame, mm); pixels on or behind
    ``plane`` and speckle are blanked (background = +1)."""
    cfg = cfg or DetectorConfig()
    d = np.asarray(depth_mm, np.float32)
    h, w = d.shape
    half = cube_mm / 2
    z = float(center_mm[2])
    if not z > 0:
        raise ValueError(f"crop centre must be in front of the camera, got z = {z} mm")
    u, v, hu, hv, (v0, v1, u0, u1) = _window(intr, center_mm, cube_mm, h, w)
    sx, sy = size / (2 * hu), size / (2 * hv)
    # pixel centres at integer coordinates (OpenCV, ROS): the window [u - hu, u + hu] spans the crop's
    # [-0.5, size - 0.5]
    aff = np.array([[sx, 0.0, -sx * (u - hu) - 0.5], [0.0, sy, -sy * (v - hv) - 0.5]])
    if v1 > v0 and u1 > u0:
        fg = foreground(d, intr, cfg, plane, (v0, v1, u0, u1))
        sub = np.where(fg, d[v0:v1, u0:u1], np.float32(0.0))
        a_sub = aff.copy()
        a_sub[:, 2] += aff[:, :2] @ np.array([u0, v0], float)  # sub-image pixel -> crop pixel
        img = cv2.warpAffine(
            sub, a_sub, (size, size), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0
        )
    else:
        img = np.zeros((size, size), np.float32)
    rel = (img - np.float32(z)) / np.float32(half)
    far = (img <= 0) | (rel > 1.0)
    out = np.clip(rel, -1.0, 1.0)
    out[far] = 1.0
    return Crop(
        out.astype(np.float32),
        np.asarray(center_mm, np.float64) / 1000.0,
        cube_mm / 1000.0,
        aff,
        float(intr.fx),
        float(intr.fy),
        float(intr.cx),
        float(intr.cy),
        float((~far).mean()),
    )


@dataclass
class _Scaled:
    fx: float
    fy: float
    cx: float
    cy: float


def detect(
    depth_mm: np.ndarray, intrinsics: Intrinsics, cube_mm: float = 250.0, config: DetectorConfig | None = None
) -> tuple[np.ndarray | None, Plane | None]:
    """(hand centre in mm or None, table plane or None). Runs on every ``config.downsample``-th pixel
    (the centre of mass and the plane hardly change; the cost drops by its square)."""
    cfg = config or DetectorConfig()
    d = np.asarray(depth_mm, np.float32)
    k = max(1, int(cfg.downsample))
    if k > 1:
        d = d[::k, ::k]
        intr = _Scaled(intrinsics.fx / k, intrinsics.fy / k, intrinsics.cx / k, intrinsics.cy / k)
    else:
        intr = intrinsics
    plane = find_plane(d, intr, cfg) if cfg.remove_plane else None
    fg = foreground(d, intr, cfg, plane)
    return find_hand(d, intr, cube_mm, cfg, fg), plane


def crop(
    depth_mm: np.ndarray,
    intrinsics: Intrinsics,
    cube_mm: float = 250.0,
    size: int = 96,
    config: DetectorConfig | None = None,
    center_m: np.ndarray | None = None,
) -> Crop | None:
    """Find the hand in a depth frame (uint16 mm or float mm, 0 = invalid) and crop the cube around it.

    Returns None when no hand is found. ``center_m`` (camera frame, metres) skips the hand search and
    crops around that point instead (the table is still removed).
    """
    d = np.asarray(depth_mm)
    if d.ndim != 2:
        raise ValueError(f"depth image must be 2-D (H, W), got shape {d.shape}")
    d = d.astype(np.float32)
    cfg = config or DetectorConfig()
    c, plane = detect(d, intrinsics, cube_mm, cfg)
    if center_m is not None:
        c = np.asarray(center_m, np.float64) * 1000.0
    if c is None:
        return None
    return crop_at(d, intrinsics, c, cube_mm, size, plane, cfg)
