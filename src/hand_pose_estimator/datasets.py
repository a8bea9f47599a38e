"""Training and test data for the hand pose estimator, behind one loader interface.

A *frame source* yields :class:`Frame` objects — a depth image (uint16 mm, 0 = invalid), the 21
ground-truth joints (metres, camera optical frame, MANO order) and the intrinsics — from
``iter_frames(shard, shards)``, deterministically. Two sources:

- :class:`SyntheticSource`: MuJoCo depth renders (``depth_render.DepthRenderer``) of the synthetic
  operator's reach / grasp / lift trajectories (``SyntheticOperator.generate(OperatorConfig(seed))``)
  played on random human hands (``HumanHandShape.random``, random skin thickness), with random joint
  perturbations (coverage beyond the planned grasps), small random camera jitter and the depth sensor
  noise model at a random strength. Every group of ``frames_per_shape`` frames has its own hand; its
  trajectory, shape and perturbations come from ``numpy.random.default_rng([seed, group])``, so two
  sources with different seeds share no hand shape (the held-out sets use other seeds).
- :class:`FolderSource`: a real dataset in an NYU/ICVL-style layout::

      ROOT/labels.txt        one line per frame: ``filename x1 y1 z1 ... x21 y21 z21``
                             (joints in millimetres in the depth camera frame; '#' starts a comment)
      ROOT/intrinsics.yaml   the depth camera (``intrinsics.Intrinsics.from_yaml``: ROS
                             camera_calibration layout, or flat width/height/fx/fy/cx/cy)
      ROOT/<filename>        16-bit PNG depth in millimetres, 0 = invalid (paths relative to ROOT)

  ``joint_order="mano"`` expects docs/contracts.md §4 order (wrist, thumb CMC..tip, index MCP..tip, ...);
  ``"bighand"`` reorders BigHand2.2M labels (wrist, 5 MCPs T..P, then PIP/DIP/TIP per finger T..P)
  with ``hand_retarget_ros.model.skeleton.bighand_to_mano``. ``flip_y=True`` converts labels with y up
  (e.g. NYU's xyz export) to the optical frame's y down. Other datasets (NYU's 36 joints, ICVL's 16)
  need their own 21-joint selection first: write the labels file in one of the two orders.

:func:`build_crops` runs ``preprocess.crop`` on a source (optionally in worker processes) and gives a
:class:`CropSet` — normalised crops + normalised targets + crop centres — which can be cached to an
``.npz`` and wrapped as a ``torch.utils.data.Dataset``.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from hand_pose_estimator import preprocess as pp
from hand_pose_estimator.depth_noise import DepthNoise
from hand_pose_estimator.depth_render import DepthRenderer, random_thickness
from hand_pose_estimator.operator.hand_shape import HumanHandShape
from hand_pose_estimator.operator.operator_camera import carried_object_poses
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, load_scene
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.skeleton import N_JOINTS, CameraExtrinsics, bighand_to_mano

JOINT_ORDERS = ("mano", "bighand")


@dataclass
class Frame:
    depth_mm: np.ndarray  # (H, W) uint16, 0 = invalid
    joints: np.ndarray  # (21, 3) metres, camera optical frame, MANO order
    intrinsics: Intrinsics


# --------------------------------------------------------------------------------------------------
# synthetic renders
# --------------------------------------------------------------------------------------------------
@dataclass
class SyntheticConfig:
    """What :class:`SyntheticSource` renders (see the module docstring)."""

    samples: int = 1000
    seed: int = 0
    frames_per_shape: int = 40
    shapes_per_trajectory: int = 3
    finger_sigma: float = 0.15  # rad, Gaussian perturbation of every finger joint
    random_pose_prob: float = 0.25  # frames whose fingers move half way to a uniform random pose
    wrist_sigma: float = 0.15  # rad, perturbation of the wrist joints and the base rotation
    base_sigma: float = 0.015  # m, perturbation of the base position
    camera_sigma: float = 0.015  # m, camera position jitter (per frame)
    camera_rot_sigma: float = 0.03  # rad, camera orientation jitter (per frame)
    noise_scale: tuple[float, float] = (0.5, 1.5)  # DepthNoise().scaled(U(lo, hi)) per group; (0, 0) = clean
    hand_yaml: str = DEFAULT_HAND
    scene_yaml: str = DEFAULT_SCENE

    def to_dict(self) -> dict:
        d = asdict(self)
        d["noise_scale"] = list(self.noise_scale)
        return d


class SyntheticSource:
    """Frames rendered on the fly from :class:`SyntheticConfig` (deterministic per seed)."""

    def __init__(self, cfg: SyntheticConfig):
        self.cfg = cfg
        self.groups = max(1, -(-cfg.samples // cfg.frames_per_shape))

    def __len__(self) -> int:
        return self.cfg.samples

    def describe(self) -> dict:
        return {"kind": "synthetic", **self.cfg.to_dict()}

    def iter_frames(self, shard: int = 0, shards: int = 1) -> Iterator[tuple[int, Frame]]:
        """(index, frame) for the groups ``shard, shard + shards, ...`` (frames in index order within)."""
        c = self.cfg
        setup = load_scene(c.scene_yaml)
        scene, camera = setup.scene, setup.camera
        hand = HandModel(c.hand_yaml, scene)
        op = SyntheticOperator(hand)
        names = hand.actuator_names
        fingers = np.array(
            [i for i, n in enumerate(names) if n.split("_")[0] in ("thumb", "index", "middle", "ring", "pinky")]
        )
        wrist = np.array(
            [
                names.index(n)
                for n in ("wrist_PRO", "wrist_UDEV", "wrist_FLEX", "base_rx", "base_ry", "base_rz")
                if n in names
            ]
        )
        base = np.array([names.index(n) for n in ("base_x", "base_y", "base_z")])
        intr = Intrinsics()
        renderer = None
        demo_cache: dict[int, tuple] = {}
        r_cam = Rotation.from_quat(np.roll(camera.quat_wxyz, -1))
        try:
            for g in range(shard, self.groups, shards):
                rng = np.random.default_rng([c.seed, g])
                traj = g // max(1, c.shapes_per_trajectory)
                if traj not in demo_cache:
                    demo_cache.clear()
                    demo = op.generate(OperatorConfig(seed=int(c.seed * 1_000_003 + traj) % (2**31)))
                    demo_cache[traj] = (demo, carried_object_poses(demo, names))
                demo, poses = demo_cache[traj]
                shape = HumanHandShape.random(rng)
                thick = random_thickness(rng)
                lo, hi = c.noise_scale
                scale = float(rng.uniform(lo, hi)) if hi > 0 else 0.0
                noise = DepthNoise().scaled(scale) if scale > 0 else None
                if renderer is None:  # (render() gets the group's rng: the renderer's own seed is unused)
                    renderer = DepthRenderer(shape, intr, camera, scene, noise, hand_yaml=c.hand_yaml, thickness=thick)
                else:
                    renderer.set_shape(shape, thick)
                    renderer.noise = noise
                n0 = g * c.frames_per_shape
                for i in range(n0, min(n0 + c.frames_per_shape, c.samples)):
                    t = int(rng.integers(len(demo.intent)))
                    a = demo.intent[t].copy()
                    a[fingers] += rng.normal(0.0, c.finger_sigma, fingers.size)
                    if rng.random() < c.random_pose_prob:
                        a[fingers] = 0.5 * (a[fingers] + rng.uniform(hand.lower[fingers], hand.upper[fingers]))
                    a[wrist] += rng.normal(0.0, c.wrist_sigma, wrist.size)
                    a[base] += rng.normal(0.0, c.base_sigma, 3)
                    a = hand.clip(a)
                    dq = Rotation.from_rotvec(rng.normal(0.0, c.camera_rot_sigma, 3))
                    q = (r_cam * dq).as_quat()
                    renderer.camera = CameraExtrinsics(
                        camera.position + rng.normal(0.0, c.camera_sigma, 3), np.array([q[3], q[0], q[1], q[2]])
                    )
                    depth, joints = renderer.render(a, object_pose=poses[t], rng=rng)
                    yield i, Frame(depth, joints, intr)
        finally:
            if renderer is not None:
                renderer.close()


# --------------------------------------------------------------------------------------------------
# real data in a folder
# --------------------------------------------------------------------------------------------------
def read_labels(path: str | Path, joint_order: str = "mano", flip_y: bool = False) -> tuple[list[str], np.ndarray]:
    """(file names, (N, 21, 3) joints in metres, MANO order) of an NYU/ICVL-style labels file."""
    if joint_order not in JOINT_ORDERS:
        raise ValueError(f"joint_order must be one of {'|'.join(JOINT_ORDERS)}, got {joint_order!r}")
    names, rows = [], []
    with open(path) as f:
        for ln, line in enumerate(f, 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) != 1 + 3 * N_JOINTS:
                raise ValueError(
                    f"{path}:{ln}: expected a file name and {3 * N_JOINTS} numbers "
                    f"(21 joints x, y, z in mm), got {len(parts) - 1} numbers"
                )
            try:
                vals = np.array([float(v) for v in parts[1:]]).reshape(N_JOINTS, 3)
            except ValueError as e:
                raise ValueError(f"{path}:{ln}: {e}") from None
            if not np.isfinite(vals).all():
                raise ValueError(f"{path}:{ln}: non-finite joint coordinates")
            names.append(parts[0])
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path}: no labelled frames")
    j = np.stack(rows) / 1000.0
    if joint_order == "bighand":
        j = bighand_to_mano(j)
    if flip_y:
        j[..., 1] *= -1.0
    return names, j


class FolderSource:
    """A real depth dataset in the layout of the module docstring."""

    def __init__(
        self,
        root: str | Path,
        joint_order: str = "mano",
        flip_y: bool = False,
        labels: str = "labels.txt",
        intrinsics: str = "intrinsics.yaml",
    ):

        self.root = Path(root)
        if not self.root.is_dir():
            raise FileNotFoundError(f"dataset folder {self.root} does not exist")
        lab, intr = self.root / labels, self.root / intrinsics
        for p in (lab, intr):
            if not p.is_file():
                raise FileNotFoundError(f"{p} missing (a dataset folder needs {labels} and {intrinsics})")
        self.intrinsics = Intrinsics.from_yaml(intr)
        self.files, self.joints = read_labels(lab, joint_order, flip_y)
        self.joint_order, self.flip_y = joint_order, flip_y

    def __len__(self) -> int:
        return len(self.files)

    def describe(self) -> dict:
        return {
            "kind": "folder",
            "root": str(self.root),
            "frames": len(self),
            "joint_order": self.joint_order,
            "flip_y": self.flip_y,
        }

    def __getitem__(self, i: int) -> Frame:
        p = self.root / self.files[i]
        d = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if d is None:
            raise ValueError(f"{p}: not a readable image")
        if d.dtype != np.uint16 or d.ndim != 2:
            raise ValueError(f"{p}: expected a 16-bit single-channel PNG (mm), got {d.dtype} {d.shape}")
        k = self.intrinsics
        if d.shape != (k.height, k.width):
            raise ValueError(f"{p}: {d.shape[1]}x{d.shape[0]} image, intrinsics say {k.width}x{k.height}")
        return Frame(d, self.joints[i], k)

    def iter_frames(self, shard: int = 0, shards: int = 1) -> Iterator[tuple[int, Frame]]:
        for i in range(shard, len(self), shards):
            yield i, self[i]


class Subset:
    """Some indices of a folder source (train / validation split)."""

    def __init__(self, source: FolderSource, indices: np.ndarray):
        self.source, self.indices = source, np.asarray(indices, int)

    def __len__(self) -> int:
        return len(self.indices)

    def describe(self) -> dict:
        return {**self.source.describe(), "frames": len(self)}

    def iter_frames(self, shard: int = 0, shards: int = 1) -> Iterator[tuple[int, Frame]]:
        for k in range(shard, len(self), shards):
            yield k, self.source[int(self.indices[k])]


# --------------------------------------------------------------------------------------------------
# crops
# --------------------------------------------------------------------------------------------------
@dataclass
class CropSet:
    """Preprocessed frames: ``images`` (N, S, S) float16 in [-1, 1], ``targets`` (N, 21, 3) float32
    normalised cube offsets, ``centers`` (N, 3) crop centres (m), ``joints`` (N, 21, 3) ground truth (m);
    ``found`` (M,) which of the source's M frames gave a crop (the hand was detected)."""

    images: np.ndarray
    targets: np.ndarray
    centers: np.ndarray
    joints: np.ndarray
    found: np.ndarray
    cube: float
    meta: dict = field(default_factory=dict)
    kind: np.ndarray | None = None  # (N,) 0 = detector crop, 1 = second-pass crop

    def __post_init__(self) -> None:
        if self.kind is None:
            self.kind = np.zeros(len(self.images), np.int8)

    def __len__(self) -> int:
        return len(self.images)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(
            tmp,
            images=self.images,
            targets=self.targets,
            centers=self.centers,
            joints=self.joints,
            found=self.found,
            cube=np.float64(self.cube),
            meta=np.array(json.dumps(self.meta)),
            kind=self.kind,
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path) -> "CropSet":
        try:
            z = np.load(path, allow_pickle=False)
            return cls(
                z["images"],
                z["targets"],
                z["centers"],
                z["joints"],
                z["found"],
                float(z["cube"]),
                json.loads(str(z["meta"])),
                z["kind"],
            )
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f"{path}: not a crop cache ({e})") from None

    def subset(self, idx: np.ndarray) -> "CropSet":
        return CropSet(
            self.images[idx],
            self.targets[idx],
            self.centers[idx],
            self.joints[idx],
            self.found,
            self.cube,
            dict(self.meta),
            self.kind[idx],
        )

    def torch_dataset(self):
        import torch.utils.data  # heavy optional: torch (seconds to import; only training needs it)

        return torch.utils.data.TensorDataset(
            torch.from_numpy(np.ascontiguousarray(self.images)),
            torch.from_numpy(np.ascontiguousarray(self.targets, dtype=np.float32)),
        )


def refined_center(joints_m: np.ndarray) -> np.ndarray:
    """The centre of the second-pass crop: the centroid of the 21 joints (metres)."""
    return np.asarray(joints_m, np.float64).reshape(-1, N_JOINTS, 3).mean(1).reshape(np.shape(joints_m)[:-2] + (3,))


def _crop_shard(args: tuple) -> tuple[list[int], list[int], list, list, list, list, list]:
    source, shard, shards, cube_mm, size, det, refine_prob, jitter_mm, seed = args
    cv2.setNumThreads(1)
    cfg = pp.DetectorConfig.from_dict(det)
    ok, missed, imgs, tg, cen, jts, kind = [], [], [], [], [], [], []
    for i, fr in source.iter_frames(shard, shards):
        rng = np.random.default_rng([seed, i, 7])
        d = fr.depth_mm.astype(np.float32)
        centre, plane = pp.detect(d, fr.intrinsics, cube_mm, cfg)
        if centre is None:
            missed.append(i)
            continue
        refined = rng.random() < refine_prob
        if refined:  # the second pass: around the first pass's estimate of the hand centre
            centre = refined_center(fr.joints) * 1000.0 + rng.normal(0.0, jitter_mm, 3)
        c = pp.crop_at(d, fr.intrinsics, centre, cube_mm, size, plane, cfg)
        kind.append(int(refined))
        ok.append(i)
        imgs.append(c.image.astype(np.float16))
        tg.append(c.from_camera(fr.joints).astype(np.float32))
        cen.append(c.center)
        jts.append(np.asarray(fr.joints, np.float32))
    return ok, missed, imgs, tg, cen, jts, kind


def build_crops(
    source,
    cube_mm: float = 250.0,
    size: int = 96,
    detector: pp.DetectorConfig | None = None,
    workers: int = 1,
    progress: bool = True,
    desc: str = "frames",
    refine_prob: float = 0.0,
    refine_jitter_mm: float = 10.0,
    seed: int = 0,
) -> CropSet:
    """Preprocess every frame of ``source`` (``workers`` processes, spawn; order preserved).

    Frames where the hand is not detected are left out (``found``). With probability ``refine_prob`` a
    frame's crop is the *second-pass* one (``estimator.HandPoseEstimator`` re-crops around its first
    estimate): centred at the joints' centroid plus Gaussian ``refine_jitter_mm`` per axis; ``kind``
    in the meta says which (0 = detector, 1 = second pass)."""
    det = (detector or pp.DetectorConfig()).to_dict()
    n = len(source)
    workers = max(1, int(workers))
    # shards of ~500 frames: a progress bar that moves, at ~1 s of set-up (models, GL context) per shard
    shards = max(workers * 4, min(64, n // 500)) if workers > 1 else 1
    jobs = [(source, s, shards, cube_mm, size, det, refine_prob, refine_jitter_mm, seed) for s in range(shards)]
    results = []
    bar = tqdm(total=n, desc=desc, disable=not progress, unit="frame", dynamic_ncols=True)
    if workers == 1:
        for j in jobs:
            results.append(_crop_shard(j))
            bar.update(len(results[-1][0]) + len(results[-1][1]))
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap_unordered(_crop_shard, jobs):
                results.append(r)
                bar.update(len(r[0]) + len(r[1]))
    bar.close()
    idx = np.concatenate([np.asarray(r[0], int) for r in results])
    order = np.argsort(idx, kind="stable")

    def cat(k: int, shape: tuple[int, ...]) -> np.ndarray:
        return np.stack([x for r in results for x in r[k]])[order] if len(idx) else np.zeros((0, *shape), np.float32)

    found = np.zeros(n, bool)
    found[idx] = True
    kind = np.concatenate([np.asarray(r[6], np.int8) for r in results])[order] if len(idx) else np.zeros(0, np.int8)
    return CropSet(
        cat(2, (size, size)).astype(np.float16),
        cat(3, (N_JOINTS, 3)).astype(np.float32),
        cat(4, (3,)).astype(np.float64),
        cat(5, (N_JOINTS, 3)).astype(np.float32),
        found,
        cube_mm / 1000.0,
        {
            "source": source.describe(),
            "cube_mm": cube_mm,
            "size": size,
            "detector": det,
            "frames": n,
            "detected": int(found.sum()),
            "refine_prob": refine_prob,
            "refine_jitter_mm": refine_jitter_mm,
        },
        kind,
    )
