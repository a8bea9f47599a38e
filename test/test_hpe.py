"""Hand pose estimator core: preprocessing (synthetic arrays and rendered frames), the network, checkpoints
(round trip, corrupt and mismatched files), the dataset loaders, a tiny train-hpe run, the shipped model."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from hand_pose_estimator import preprocess as pp
from hand_pose_estimator.datasets import CropSet, FolderSource, build_crops, read_labels
from hand_pose_estimator.estimator import DEFAULT_CHECKPOINT, HandPoseEstimator, load_checkpoint, save_checkpoint
from hand_pose_estimator.network import HandPoseNet
from hand_retarget_ros.bags.read import read_skeleton_bag
from hand_retarget_ros.cli import main as cli_main
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.skeleton import mano_to_bighand
from render_helpers import operator_renderer

K = Intrinsics()  # 320x240, f = 285 px: the synthetic camera
TINY = {"size": 32, "channels": [4, 8, 8, 8], "reduce": 4, "fc": 16, "prior_dim": 5}


# --- synthetic arrays ----------------------------------------------------------------------------
def _backproject(u, v, z):
    return np.array([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z])


def scene_depth(hand=True, obj=True) -> tuple[np.ndarray, np.ndarray]:
    """A tilted table (0.55 m at the bottom row .. 0.9 m at the top), an 'object' disc on it and a
    'hand' (ellipse, 4 cm in front of the table) above the object; (depth mm uint16, hand centre mm)."""
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    # a plane in 3D has 1/z affine in (u, v): 0.9 m at the top row, 0.55 m at the bottom row
    z = 1.0 / (1 / 900.0 + (1 / 550.0 - 1 / 900.0) * v / 239.0)
    if obj:
        z = np.where((u - 160) ** 2 + (v - 150) ** 2 < 12**2, z - 60.0, z)  # ~23 cm^2, like the sphere
    centre = None
    if hand:
        m = ((u - 150) / 35) ** 2 + ((v - 110) / 45) ** 2 < 1
        zh = 520.0 + 0.2 * (v - 110)
        z = np.where(m, zh, z)
        sel = m
        pts = np.stack([(u[sel] - K.cx) * zh[sel] / K.fx, (v[sel] - K.cy) * zh[sel] / K.fy, zh[sel]], 1)
        centre = pts.mean(0)
    return np.rint(z).astype(np.uint16), centre


def test_plane_fit_recovers_a_known_plane() -> None:
    rng = np.random.default_rng(0)
    n = np.array([0.0, -0.6, -0.8])
    pts = rng.uniform(-300, 300, (500, 3))
    pts -= np.outer(pts @ n + 700.0, n)  # project onto n·p + 700 = 0 (700 mm away, facing the camera)
    out = pp.fit_plane(np.vstack([pts, rng.uniform(-300, 300, (100, 3)) + [0, 0, 400]]), 5.0, 40)
    normal, c0, inliers = out
    assert inliers >= 500 and abs(c0 - 700.0) < 1.0 and abs(abs(normal @ n) - 1) < 1e-4
    assert c0 > 0  # oriented towards the camera


def test_crop_finds_the_hand_above_table_and_object() -> None:
    depth, centre = scene_depth()
    blob = pp.crop(depth, K, config=pp.DetectorConfig(refine_iters=0))  # the hand blob's own centre of mass
    assert np.linalg.norm(blob.center * 1000 - centre) < 3.0, (blob.center * 1000, centre)
    c = pp.crop(depth, K)  # the cube's centre of mass also takes in the object's pixels inside it
    assert c is not None
    assert np.linalg.norm(c.center * 1000 - centre) < 15.0, (c.center * 1000, centre)
    assert c.image.shape == (96, 96) and c.image.dtype == np.float32
    assert c.image.min() >= -1 and c.image.max() <= 1
    # the table is removed: everything that is not hand or object is background (+1)
    hand_px = (c.image < 0.5).mean()
    assert 0.1 < hand_px < 0.6
    # the cube centre projects onto the crop centre; round trips of the normalisation
    assert np.allclose(c.project(c.center), [47.5, 47.5], atol=1e-6)
    pts = c.center + np.random.default_rng(1).normal(0, 0.05, (21, 3))
    assert np.allclose(c.to_camera(c.from_camera(pts)), pts)
    assert np.allclose(c.from_camera(c.center + [0.125, 0, 0]), [1, 0, 0])


def test_crop_normalisation_is_metric() -> None:
    """A fronto-parallel wall 50 mm behind the crop centre reads +0.4 in a 250 mm cube."""
    depth = np.full((240, 320), 650, np.uint16)
    cfg = pp.DetectorConfig(remove_plane=False)
    c = pp.crop(depth, K, config=cfg, center_m=np.array([0.0, 0.0, 0.6]))
    assert np.allclose(c.image, 0.4, atol=1e-5)
    assert np.allclose(c.to_camera(np.zeros(3)), [0, 0, 0.6])


def test_no_hand_gives_none() -> None:
    depth, _ = scene_depth(hand=False, obj=False)
    assert pp.crop(depth, K) is None  # the table alone
    depth, _ = scene_depth(hand=False, obj=True)
    assert pp.crop(depth, K) is None  # the object alone is too small for a hand
    assert pp.crop(np.zeros((240, 320), np.uint16), K) is None
    # speckle only: nothing sizeable
    sp = np.zeros((240, 320), np.uint16)
    sp[np.random.default_rng(0).random((240, 320)) < 0.002] = 500
    assert pp.crop(sp, K) is None
    with pytest.raises(ValueError, match="2-D"):
        pp.crop(np.zeros((2, 240, 320)), K)


def test_blob_selection_rules() -> None:
    """select='largest' (default): the blob whose cube holds the most; 'nearest': DeepPrior's rule."""
    depth = np.zeros((240, 320), np.uint16)
    depth[60:120, 40:90] = 500  # nearer, smaller
    depth[60:160, 190:270] = 700  # farther, larger
    u = lambda c: K.fx * c.center[0] / c.center[2] + K.cx  # noqa: E731
    c = pp.crop(depth, K, config=pp.DetectorConfig(remove_plane=False, select="nearest"))
    assert 40 <= u(c) <= 90 and abs(c.center[2] - 0.5) < 0.01
    c = pp.crop(depth, K, config=pp.DetectorConfig(remove_plane=False))
    assert 190 <= u(c) <= 270 and abs(c.center[2] - 0.7) < 0.01
    with pytest.raises(ValueError, match="select"):
        pp.crop(depth, K, config=pp.DetectorConfig(remove_plane=False, select="first"))


# --- rendered frames -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rendered():
    """Five noisy renders of an unseen operator and hand shape: [(depth mm, joints (21, 3) m)], intrinsics."""
    with operator_renderer(4242) as (demo, r, poses, intr):
        idx = np.linspace(10, len(demo.intent) - 1, 5).astype(int)  # reach, descend, grasp, lift, hold
        frames = [r.render(demo.intent[t], poses[t]) for t in idx]
    return frames, intr


def test_preprocessing_on_rendered_frames(rendered) -> None:
    frames, intr = rendered
    for depth, joints in frames:
        c = pp.crop(depth, intr)
        assert c is not None
        # the cube holds the hand: centre near the joints' centroid, every joint inside the cube
        assert np.linalg.norm(c.center - joints.mean(0)) < 0.06
        norm = c.from_camera(joints)
        assert np.abs(norm).max() < 1.1
        uv = c.project(joints)
        assert (uv > -3).all() and (uv < 99).all()
        # the hand is in the crop: most joints sit on foreground pixels
        iu = np.clip(np.rint(uv).astype(int), 0, 95)
        on_hand = c.image[iu[:, 1], iu[:, 0]] < 1.0
        assert on_hand.mean() > 0.5
        assert 0.05 < c.coverage < 0.7


# --- network -------------------------------------------------------------------------------------
def test_network_shapes_and_finite_outputs() -> None:
    torch.manual_seed(0)
    net = HandPoseNet().eval()
    with torch.inference_mode():
        y = net(torch.rand(2, 1, 96, 96) * 2 - 1)
    assert y.shape == (2, 21, 3) and torch.isfinite(y).all()
    tiny = HandPoseNet(TINY)
    targets = np.random.default_rng(0).normal(0, 0.3, (50, 21, 3))
    tiny.init_prior(targets)
    with torch.no_grad():  # a zero bottleneck gives the mean pose
        assert np.allclose(tiny.prior(torch.zeros(1, 5)).numpy().reshape(21, 3), targets.mean(0), atol=1e-5)
    with pytest.raises(ValueError, match="multiple of 16"):
        HandPoseNet({"size": 90})
    with pytest.raises(ValueError, match="unknown"):
        HandPoseNet({"layers": 3})


# --- checkpoints ---------------------------------------------------------------------------------
def test_checkpoint_round_trip(tmp_path) -> None:
    torch.manual_seed(1)
    net = HandPoseNet(TINY).eval()
    p = tmp_path / "m.pt"
    save_checkpoint(p, net, {"cube_mm": 250.0, "size": 32, "detector": pp.DetectorConfig().to_dict()}, {"seed": 1})
    raw = torch.load(p, weights_only=True)  # plain tensors and JSON-like values only
    assert raw["net"]["size"] == 32 and raw["train"]["seed"] == 1
    back, pre, _ = load_checkpoint(p)
    x = torch.rand(3, 1, 32, 32)
    with torch.inference_mode():
        assert torch.allclose(net(x), back(x))
    assert pre["cube_mm"] == 250.0
    est = HandPoseEstimator(p)
    depth, _ = scene_depth()
    j = est.predict(depth, K)
    assert j.shape == (21, 3) and np.isfinite(j).all()
    assert est.predict(np.zeros((240, 320), np.uint16), K) is None


def test_corrupt_and_mismatched_checkpoints_give_clear_errors(tmp_path) -> None:
    net = HandPoseNet(TINY)
    good = tmp_path / "good.pt"
    save_checkpoint(good, net, {"cube_mm": 250.0, "size": 32})
    with pytest.raises(ValueError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(ValueError, match=r"junk\.pt: not a readable torch checkpoint"):
        HandPoseEstimator(junk)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:3000])
    with pytest.raises(ValueError, match=r"cut\.pt: not a readable torch checkpoint"):
        load_checkpoint(cut)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ValueError, match="format"):
        load_checkpoint(other)
    ck = torch.load(good, weights_only=True)
    ck["net"]["fc"] = 32  # config no longer matches the weights
    bad = tmp_path / "mismatch.pt"
    torch.save(ck, bad)
    with pytest.raises(ValueError, match=r"mismatch\.pt: weights do not match.*shape mismatch"):
        load_checkpoint(bad)
    ck = torch.load(good, weights_only=True)
    del ck["state_dict"]["prior.bias"]
    torch.save(ck, bad)
    with pytest.raises(ValueError, match="missing 1 tensors"):
        load_checkpoint(bad)
    ck = torch.load(good, weights_only=True)
    ck["state_dict"]["prior.bias"][0] = math.nan
    torch.save(ck, bad)
    with pytest.raises(ValueError, match="NaN"):
        load_checkpoint(bad)


# --- datasets ------------------------------------------------------------------------------------
def write_folder(root, frames, intr, order="mano", flip_y=False) -> None:
    root.mkdir(parents=True, exist_ok=True)
    intr.to_yaml(root / "intrinsics.yaml")
    lines = ["# filename then 21 x y z in mm"]
    for i, (depth, joints) in enumerate(frames):
        name = f"depth/{i:04d}.png"
        (root / "depth").mkdir(exist_ok=True)
        assert cv2.imwrite(str(root / name), depth)
        j = mano_to_bighand(joints) if order == "bighand" else joints.copy()
        if flip_y:
            j[:, 1] *= -1
        lines.append(name + " " + " ".join(f"{v:.3f}" for v in (j * 1000).reshape(-1)))
    (root / "labels.txt").write_text("\n".join(lines) + "\n")


def test_folder_dataset_loader(tmp_path, rendered) -> None:
    frames, intr = rendered
    for order, flip in (("mano", False), ("bighand", True)):
        root = tmp_path / order
        write_folder(root, frames, intr, order, flip)
        src = FolderSource(root, joint_order=order, flip_y=flip)
        assert len(src) == len(frames)
        fr = src[2]
        assert fr.depth_mm.dtype == np.uint16 and np.array_equal(fr.depth_mm, frames[2][0])
        assert np.allclose(fr.joints, frames[2][1], atol=1e-6)  # back in MANO order, metres, y down
        assert (fr.intrinsics.fx, fr.intrinsics.width) == (intr.fx, intr.width)
    cs = build_crops(src, progress=False)
    assert len(cs) == len(frames) and cs.found.all()
    assert np.allclose(cs.centers[:, None] + cs.targets * cs.cube / 2, cs.joints, atol=1e-5)
    cs.save(tmp_path / "c.npz")
    back = CropSet.load(tmp_path / "c.npz")
    assert np.array_equal(back.images, cs.images) and back.meta["source"]["kind"] == "folder"
    # malformed labels and missing files: errors that name the place
    (tmp_path / "bad.txt").write_text("a.png 1 2 3\n")
    with pytest.raises(ValueError, match=r"bad\.txt:1: expected a file name and 63 numbers"):
        read_labels(tmp_path / "bad.txt")
    with pytest.raises(ValueError, match="joint_order"):
        read_labels(tmp_path / "bad.txt", "nyu")
    with pytest.raises(FileNotFoundError, match="labels.txt"):
        FolderSource(tmp_path)


def test_train_hpe_on_a_tiny_folder_dataset(tmp_path, rendered) -> None:
    """train-hpe end to end (data, training, validation, checkpoint, held-out evaluation, JSON) on
    four frames, with the CLI's own parser."""
    frames, intr = rendered
    root = tmp_path / "data"
    write_folder(root, frames[:4], intr)
    out = tmp_path / "run" / "m.pt"
    threads = torch.get_num_threads()
    try:
        rc = cli_main(
            [
                "train-hpe",
                "--data",
                "folder",
                str(root),
                "--epochs",
                "2",
                "--batch",
                "2",
                "--size",
                "32",
                "--val-fraction",
                "0.25",
                "--out",
                str(out),
                "--no-progress",
                "--threads",
                "1",
                "--cache",
                str(tmp_path / "cache"),
            ]
        )
    finally:
        torch.set_num_threads(threads)
    assert rc == 0
    info = json.loads(out.with_suffix(".json").read_text())
    assert info["data"]["train_crops"] == 3 and info["data"]["val_crops"] == 1
    assert info["seed"] == 0 and "train-hpe --data folder" in info["command"]
    acc = info["accuracy"]
    assert acc["frames"] == 1 and set(acc["per_finger_mm"]) == {"wrist", "thumb", "index", "middle", "ring", "pinky"}
    assert len(info["training"]["history"]) == 2 and info["wall_time_s"]["train"] > 0
    assert list((tmp_path / "cache").glob("train_*.npz"))
    load_checkpoint(out)
    assert cli_main(["train-hpe", "--data", "imagenet"]) == 2


# --- the shipped model ---------------------------------------------------------------------------
def test_shipped_checkpoint(rendered) -> None:
    assert DEFAULT_CHECKPOINT.is_file() and DEFAULT_CHECKPOINT.stat().st_size <= 10 * 1024 * 1024
    info = json.loads(DEFAULT_CHECKPOINT.with_suffix(".json").read_text())
    for k in ("command", "seed", "data", "accuracy", "wall_time_s"):
        assert k in info
    assert info["accuracy"]["mean_mm"] > 0
    est = HandPoseEstimator(threads=None)
    frames, intr = rendered
    errs = []
    for depth, joints in frames:
        j = est.predict(depth, intr)
        assert j is not None and j.shape == (21, 3)
        errs.append(np.linalg.norm(j - joints, axis=1).mean() * 1000)
    assert np.mean(errs) < 30.0, errs


def test_frozen_graph_matches_the_eager_model(rendered) -> None:
    """The CPU estimator runs a frozen TorchScript graph: the same joints as the eager model."""
    est = HandPoseEstimator(threads=None)
    assert est.net is not est.model
    frames, intr = rendered
    depth, _ = frames[0]
    frozen = est.predict(depth, intr)
    est.net = est.model
    assert np.abs(est.predict(depth, intr) - frozen).max() < 1e-5


def test_synth_depth_hpe_bag_is_the_camera_and_hpe_offline(tmp_path) -> None:
    """`hand-retarget synth --noise depth-hpe`: every frame rendered and estimated; the bag's ground truth is the
    same operator's skeleton as the `hpe`-noise bag of that seed, the estimate is within a loose bound of it."""
    for noise in ("depth-hpe", "none"):
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "hand_retarget_ros.cli",
                "synth",
                str(tmp_path / f"{noise}.mcap"),
                "--noise",
                noise,
                "--rate",
                "10",
                "--seed",
                "2",
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr[-3000:]
        assert ("HPE mean joint error" in r.stdout) == (noise == "depth-hpe"), r.stdout
    est = read_skeleton_bag(tmp_path / "depth-hpe.mcap")
    gt = read_skeleton_bag(tmp_path / "depth-hpe.mcap", "/hand_pose/skeleton_gt")
    clean = read_skeleton_bag(tmp_path / "none.mcap")
    assert len(est.frames) == len(gt.frames) == len(clean.frames) > 40
    assert [f.stamp_ns for f in est.frames] == [f.stamp_ns for f in gt.frames]
    for g, c in zip(gt.frames, clean.frames):
        np.testing.assert_allclose(g.joints, c.joints, atol=1e-9)
    found = [(f.joints, g.joints) for f, g in zip(est.frames, gt.frames) if f.joints is not None]
    assert len(found) >= 0.9 * len(est.frames)
    err = np.mean([np.linalg.norm(a - b, axis=1).mean() for a, b in found]) * 1000
    assert 1.0 < err < 25.0, err  # an estimate, not a copy of the truth; a frame or transform bug is > 50 mm
