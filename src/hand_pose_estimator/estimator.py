"""HandPoseEstimator: depth frame -> 21 joints (metres, camera optical frame, MANO order) or None.

Inference is two-pass (DeepPrior++'s centre refinement, done with the pose network itself): the first
pass crops around the detected hand's centre of mass (``preprocess.crop``); the cube is then re-centred
on the centroid of the first estimate and the network runs again on that crop. The training set holds
both kinds of crops (``datasets.build_crops(refine_prob=...)``). ``refine=False`` keeps the first pass.

Checkpoints (``save_checkpoint``) are plain dicts of tensors and JSON-like values, loadable with
``torch.load(path, weights_only=True)``: ``format``, ``net`` (the ``HandPoseNet`` config), ``state_dict``,
``preprocess`` (cube, size, detector parameters), ``train`` (how it was made).
"""

from __future__ import annotations

import pickle
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hand_pose_estimator import preprocess as pp
from hand_pose_estimator.network import HandPoseNet
from hand_retarget_ros.model.intrinsics import Intrinsics

FORMAT = "hand_pose_estimator/HandPoseNet-v1"
MODELS = Path(__file__).resolve().parent / "models"
DEFAULT_CHECKPOINT = MODELS / "hpe_small.pt"


def save_checkpoint(path: str | Path, model: HandPoseNet, preprocess: dict, train: dict | None = None) -> None:
    """Write a weights-only-loadable checkpoint (float32 state dict + config dicts)."""
    ck = {
        "format": FORMAT,
        "net": dict(model.config),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "preprocess": dict(preprocess),
        "train": dict(train or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ck, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path, device: str = "cpu") -> tuple[HandPoseNet, dict, dict]:
    """(model in eval mode, preprocess dict, the whole checkpoint dict); ValueError naming the path and
    the problem for a missing, corrupt or mismatched file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"HPE checkpoint {path}: no such file")
    try:
        ck = torch.load(path, map_location=device, weights_only=True)
    except (
        RuntimeError,
        pickle.UnpicklingError,
        EOFError,
        zipfile.BadZipFile,
        OSError,
        ValueError,
        AttributeError,
        TypeError,
        KeyError,
        IndexError,
    ) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"HPE checkpoint {path}: not a readable torch checkpoint ({msg})") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        fmt = ck.get("format") if isinstance(ck, dict) else type(ck).__name__
        raise ValueError(
            f"HPE checkpoint {path}: format {fmt!r}, expected {FORMAT!r} (a file written by hand-retarget train-hpe)"
        )
    for k in ("net", "state_dict", "preprocess"):
        if not isinstance(ck.get(k), dict):
            raise ValueError(f"HPE checkpoint {path}: missing or malformed {k!r}")
    pre = ck["preprocess"]
    for k in ("cube_mm", "size"):
        if k not in pre:
            raise ValueError(f"HPE checkpoint {path}: preprocess has no {k!r}")
    try:
        model = HandPoseNet(ck["net"])
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"HPE checkpoint {path}: bad network config: {e}") from None
    if int(pre["size"]) != int(model.config["size"]):
        raise ValueError(f"HPE checkpoint {path}: crop size {pre['size']} != network input {model.config['size']}")
    sd = ck["state_dict"]
    want = model.state_dict()
    missing, extra = sorted(set(want) - set(sd)), sorted(set(sd) - set(want))
    bad = [k for k in want if k in sd and tuple(sd[k].shape) != tuple(want[k].shape)]
    if missing or extra or bad:
        parts = []
        if missing:
            parts.append(f"missing {len(missing)} tensors (e.g. {missing[0]})")
        if extra:
            parts.append(f"{len(extra)} unexpected tensors (e.g. {extra[0]})")
        if bad:
            parts.append(f"shape mismatch for {bad[0]}: {tuple(sd[bad[0]].shape)} vs {tuple(want[bad[0]].shape)}")
        raise ValueError(f"HPE checkpoint {path}: weights do not match the network config: " + "; ".join(parts))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in sd.items()})
    if not all(torch.isfinite(v).all() for v in model.state_dict().values() if v.is_floating_point()):
        raise ValueError(f"HPE checkpoint {path}: weights contain NaN or inf")
    return model.to(device).eval(), pre, ck


@dataclass
class Prediction:
    joints: np.ndarray  # (21, 3) metres, camera frame
    crop: pp.Crop  # the crop of the last pass
    first: np.ndarray  # (21, 3) first-pass estimate
    preprocess_ms: float
    network_ms: float


class HandPoseEstimator:
    """``predict(depth_mm, intrinsics)`` -> (21, 3) metres in the camera optical frame, or None.

    Args:
        checkpoint: path of a ``train-hpe`` checkpoint; default the shipped ``models/hpe_small.pt``.
        device: ``cpu`` or ``cuda``.
        threads: torch intra-op threads (None: leave torch's setting).
        refine: second pass around the first estimate (see the module docstring).
    """

    def __init__(
        self, checkpoint: str | Path | None = None, device: str = "cpu", threads: int | None = None, refine: bool = True
    ):
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.path = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
        self.device = torch.device(device)
        self.model, pre, self.checkpoint = load_checkpoint(self.path, device)
        self.net = self.model
        self.cube_mm = float(pre["cube_mm"])
        self.size = int(pre["size"])
        if self.device.type == "cpu":
            self.net = self._frozen()
        self.detector = pp.DetectorConfig.from_dict(pre.get("detector"))
        self.refine = bool(refine) and bool(pre.get("refine", True))

    def _frozen(self):
        """The model as a frozen TorchScript graph for batch-1 inference (batch-norm folded into the convs,
        constants inlined): the same outputs, measured 1.2-1.5x faster per pass than eager on one core
        (bench_hpe); the eager model if tracing fails (an optimisation only)."""
        x = torch.ones(1, 1, self.size, self.size)
        try:
            with torch.no_grad():
                return torch.jit.freeze(torch.jit.trace(self.model.eval(), x))
        except Exception:  # noqa: BLE001
            return self.model

    def warmup(self, runs: int = 5) -> None:
        """A few inferences on a blank crop (the first calls of a fresh model, and TorchScript's profiling
        runs, are several times slower)."""
        for _ in range(runs):
            self._net(np.ones((self.size, self.size), np.float32))

    @torch.inference_mode()
    def _net(self, image: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(image, np.float32))[None, None].to(self.device)
        return self.net(x)[0].double().cpu().numpy()

    def predict_full(self, depth_mm: np.ndarray, intrinsics: Intrinsics) -> Prediction | None:
        """The estimate with its crop and timings, or None when no hand is found."""
        t0 = time.perf_counter()
        d = np.asarray(depth_mm)
        if d.ndim != 2:
            raise ValueError(f"depth image must be 2-D (H, W), got shape {d.shape}")
        d = d.astype(np.float32)
        centre, plane = pp.detect(d, intrinsics, self.cube_mm, self.detector)
        if centre is None:
            return None
        c = pp.crop_at(d, intrinsics, centre, self.cube_mm, self.size, plane, self.detector)
        t1 = time.perf_counter()
        first = c.to_camera(self._net(c.image))
        t2 = time.perf_counter()
        joints, net_ms, pre_ms = first, (t2 - t1) * 1e3, (t1 - t0) * 1e3
        if not np.isfinite(first).all():
            return None
        if self.refine and first[:, 2].mean() > self.detector.min_depth_mm / 1000.0:
            c = pp.crop_at(d, intrinsics, first.mean(0) * 1000.0, self.cube_mm, self.size, plane, self.detector)
            t3 = time.perf_counter()
            joints = c.to_camera(self._net(c.image))
            pre_ms += (t3 - t2) * 1e3
            net_ms += (time.perf_counter() - t3) * 1e3
        return Prediction(joints, c, first, pre_ms, net_ms)

    def predict(self, depth_mm: np.ndarray, intrinsics: Intrinsics) -> np.ndarray | None:
        """(21, 3) joints in metres (camera optical frame, MANO order), or None when no hand is found."""
        p = self.predict_full(depth_mm, intrinsics)
        return None if p is None else p.joints
