#!/usr/bin/env python3
"""Fidelity to free human motion, on every hand of config/hands/*.yaml (docs/retargeting.md "Fidelity to human
motion"), single core.

The independent human hand (hand_pose_estimator.operator.human_hand) performs the free-motion sequences
(hand_pose_estimator.operator.free_motion: finger-by-finger flexion, thumb opposition to each tip, fist / open, spread /
close, wrist rotation, a random mix) for a few subjects; each hand's IK (Retargeter method ik, frame by frame,
warm start, a cold start at each sequence's first frame) retargets them; the model's keypoints are compared with
the input by the 15 flexion angles (hand_retarget_ros.episodes.fidelity): mean error, the hold-still baseline (the first
output pose held), per-finger correlation over time, IK ms/frame (median).

Then a fingertip workspace summary per hand (and for the human hand): random joint configurations in the joint box
(base fixed; fingertips in the palm's frame, so wrist joints drop out), per finger the convex-hull volume of the
fingertip divided by the cube of the wrist -> middle-MCP distance (size-free), and the smallest thumb-tip to
fingertip distance divided by the same length; so model changes can be shown before / after.

Usage: .venv/bin/python bench/bench_fidelity.py [--subjects 2] [--rate 30] [--hands A.yaml ...] [--json FILE]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"  # single core, before numpy loads its BLAS

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from hand_pose_estimator.noise import SkeletonNoise  # noqa: E402
from hand_pose_estimator.noise_registry import NOISE_NAMES, make_noise, noise_arg  # noqa: E402
from hand_pose_estimator.operator.free_motion import SEQUENCE_NAMES, free_motion_sequences  # noqa: E402
from hand_pose_estimator.operator.human_hand import ROM_LOWER, ROM_UPPER, HandPose, HumanHand  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.episodes.fidelity import fidelity  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model import skeleton as sk  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FINGER_COLS = ("thumb", "index", "middle", "ring", "little")


def noisy_input(kp: np.ndarray, noise: SkeletonNoise | None, camera, rate_hz: float, seed: int):
    """What IK is given: the skeleton as is, or with a skeleton noise model applied in the camera frame
    (docs/noise_models.md); (T, 21, 3) world and the (T,) dropped mask."""
    if noise is None:
        return kp, np.zeros(len(kp), bool)
    cam, dropped = noise.apply(camera.to_camera(kp), rate_hz, np.random.default_rng(seed))
    return camera.to_world(cam), dropped


def retarget_sequence(
    rt: Retargeter, hand: HandModel, kp: np.ndarray, dropped: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """IK frame by frame with warm start (reset first): model keypoints (T, 21, 3) and ms per frame (T,); a
    dropped frame holds the last actions (ms NaN)."""
    rt.reset()
    d = mujoco.MjData(hand.model)
    out, ms = np.empty_like(kp), np.full(len(kp), np.nan)
    a = hand.neutral_actions
    for i, x in enumerate(kp):
        if dropped is None or not dropped[i]:
            t0 = time.perf_counter()
            a = rt.step(x, None).actions
            ms[i] = (time.perf_counter() - t0) * 1e3
        hand.set_actions_qpos(d.qpos, a)
        mujoco.mj_kinematics(hand.model, d)
        out[i] = hand.keypoints(d)
    return out, ms


def palm_frame_tips(kp: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N, 21, 3) keypoints -> (N, 5, 3) fingertips in the palm's frame (palm keypoints aligned to the first
    sample's, origin at the wrist): wrist joints and the base drop out."""
    palm = [j for j in sk.PALM_JOINTS if mask[j]]
    ref = kp[0, palm] - kp[0, 0]
    out = np.empty((len(kp), 5, 3))
    for i, k in enumerate(kp):
        rot, _ = Rotation.align_vectors(ref, k[palm] - k[0])
        out[i] = rot.apply(k[sk.TIPS] - k[0])
    return out


def workspace(tips_rel: np.ndarray, size: float, mask: np.ndarray) -> dict:
    """tips_rel (N, 5, 3) fingertips in the palm frame: per-finger hull volume / size^3, min thumb-tip distance
    to each other fingertip / size."""
    vol, dmin = [], []
    for f in range(5):
        ok = mask[sk.TIPS[f]]
        vol.append(float(ConvexHull(tips_rel[:, f]).volume / size**3) if ok else None)
        if f:
            ok = ok and mask[sk.TIPS[0]]
            dmin.append(float(np.linalg.norm(tips_rel[:, 0] - tips_rel[:, f], axis=-1).min() / size) if ok else None)
    return {"tip_volume": vol, "thumb_min_dist": dmin}


def model_workspace(hand: HandModel, n: int, rng: np.random.Generator) -> dict:
    d = mujoco.MjData(hand.model)
    a = np.tile(hand.neutral_actions, (n, 1))
    fingers = ~hand.is_base
    a[:, fingers] = rng.uniform(hand.lower[fingers], hand.upper[fingers], (n, int(fingers.sum())))
    kp = np.empty((n, 21, 3))
    for i in range(n):
        hand.set_actions_qpos(d.qpos, a[i])
        mujoco.mj_kinematics(hand.model, d)
        kp[i] = hand.keypoints(d)
    tips = palm_frame_tips(kp, hand.kp_mask)
    return workspace(tips, float(np.linalg.norm(kp[0, 9] - kp[0, 0])), hand.kp_mask)


def human_workspace(n: int, rng: np.random.Generator) -> dict:
    hh = HumanHand()
    q = rng.uniform(ROM_LOWER, ROM_UPPER, (n, len(ROM_LOWER)))
    kp = hh.keypoints(HandPose(q))
    return workspace(
        palm_frame_tips(kp, np.ones(21, bool)), float(np.linalg.norm(kp[0, 9] - kp[0, 0])), np.ones(21, bool)
    )


def fidelity_rows(hand: HandModel, name: str, noise: str, per_seq: dict, ms: np.ndarray) -> list[dict]:
    """Table rows per sequence kind and for all together (per sequence, then frame-weighted means; the hold-still
    baseline holds each sequence's first pose)."""
    groups = {k: v for k, v in per_seq.items() if v[0]}
    groups["all"] = tuple(sum((v[i] for v in groups.values()), []) for i in range(3))
    rows = []
    for gname, (xs, ys, ts) in groups.items():
        reps = [fidelity(x, y, hand.kp_mask) for x, y in zip(xs, ys, strict=True)]
        truth = [fidelity(t, y, hand.kp_mask) for t, y in zip(ts, ys, strict=True)]
        w = np.array([r.n_frames for r in reps], float)
        corr = fidelity(np.concatenate(xs), np.concatenate(ys), hand.kp_mask).finger_corr
        corr_t = fidelity(np.concatenate(ts), np.concatenate(ys), hand.kp_mask).finger_corr
        rows.append(
            {
                "hand": name,
                "sequences": gname,
                "noise": noise,
                "frames": int(w.sum()),
                "mean_error_deg": float(np.average([r.mean_error_deg for r in reps], weights=w)),
                "hold_still_deg": float(np.average([r.hold_still_deg for r in reps], weights=w)),
                "finger_corr": [None if not np.isfinite(c) else float(c) for c in corr],
                "truth_error_deg": float(np.average([r.mean_error_deg for r in truth], weights=w)),
                "truth_finger_corr": [None if not np.isfinite(c) else float(c) for c in corr_t],
                "ik_ms_median": float(np.nanmedian(ms)),
            }
        )
    return rows


def fmt_corr(c) -> str:
    return "/".join("-" if v is None or not np.isfinite(v) else f"{v:.2f}" for v in c)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--hands",
        nargs="*",
        metavar="YAML",
        default=None,
        help="robot hands to retarget onto, each a hand-mapping YAML (relative to config/ or a path, e.g. "
        "hands/shadow_right.yaml), each a block of rows labelled by the hand's name (first column); "
        "default: every config/hands/*.yaml",
    )
    p.add_argument("--subjects", type=int, default=2, help="random human subjects (seeds 0..N-1)")
    p.add_argument("--rate", type=float, default=30.0)
    p.add_argument("--workspace-samples", type=int, default=3000)
    p.add_argument(
        "--noise",
        nargs="+",
        type=noise_arg,
        default=["none", "hpe"],
        help="what IK is given: the clean skeleton and/or skeleton noise models on it, each NAME or "
        f"NAME:key=value,... ({', '.join(NOISE_NAMES)}; docs/noise_models.md); errors are measured against that "
        "input, as for a real recording (default: none hpe)",
    )
    p.add_argument("--json", default=None, help="write all numbers to this file")
    args = p.parse_args()
    hands = args.hands or sorted(str(x) for x in (REPO / "config" / "hands").glob("*.yaml"))
    setup = load_scene()
    scene, camera = setup.scene, setup.camera
    subjects = [free_motion_sequences(args.rate, seed) for seed in range(args.subjects)]
    rows, ws = [], {"human": human_workspace(args.workspace_samples, np.random.default_rng(0))}
    for path in hands:
        hand = HandModel(path, scene)
        name = hand.mapping.name
        rt = Retargeter(hand, RetargetConfig(method="ik"))
        for noise_name in args.noise:
            noise = make_noise(noise_name)
            per_seq = {s: ([], [], []) for s in SEQUENCE_NAMES}  # IK inputs, model keypoints, clean truth
            all_ms = []
            n_seq = sum(len(s) for s in subjects)
            with tqdm(total=n_seq, desc=f"{name}, noise {noise_name}", unit="seq") as bar:
                for k, seqs in enumerate(subjects):
                    for j, seq in enumerate(seqs):
                        x, dropped = noisy_input(seq.keypoints, noise, camera, seq.rate_hz, 1000 * k + j)
                        y, ms = retarget_sequence(rt, hand, x, dropped)
                        per_seq[seq.name][0].append(x[~dropped])
                        per_seq[seq.name][1].append(y[~dropped])
                        per_seq[seq.name][2].append(seq.keypoints[~dropped])
                        all_ms.append(ms)
                        bar.update()
            ms = np.concatenate(all_ms)
            rows += fidelity_rows(hand, name, noise_name, per_seq, ms)
        ws[name] = model_workspace(hand, args.workspace_samples, np.random.default_rng(0))
        rt.close()

    print(
        bench_common.table_header(
            [
                "hand",
                "noise",
                "sequences",
                "frames",
                "flexion err (deg)",
                "hold-still (deg)",
                "corr T/I/M/R/L",
                "vs truth: err (deg)",
                "vs truth: corr T/I/M/R/L",
                "IK ms/frame",
            ]
        )
    )
    for r in rows:
        print(
            f"| {r['hand']} | {r['noise']} | {r['sequences']} | {r['frames']} | {r['mean_error_deg']:.1f} | "
            f"{r['hold_still_deg']:.1f} | {fmt_corr(r['finger_corr'])} | "
            f"{r['truth_error_deg']:.1f} | {fmt_corr(r['truth_finger_corr'])} | {r['ik_ms_median']:.3f} |"
        )
    print("\nFingertip workspace (joint box, base fixed; lengths / wrist->middle-MCP distance L):")
    print(bench_common.table_header(["hand", "tip hull volume / L^3 T/I/M/R/L", "min thumb-tip distance / L I/M/R/L"]))
    for name, w in ws.items():
        vol = "/".join(bench_common.fmt(v, ".3f") for v in w["tip_volume"])
        dmin = "/".join(bench_common.fmt(v, ".3f") for v in w["thumb_min_dist"])
        print(f"| {name} | {vol} | {dmin} |")
    print(
        f"\n{args.subjects} subjects x {len(SEQUENCE_NAMES)} sequences at {args.rate:g} Hz; corr = Pearson r over "
        "time of the flexion angles, mean over each finger's 3 angles, on all sequences of the row concatenated; "
        "err / corr against what IK was given (the noisy input, as for a recording), 'vs truth' against the clean "
        "human motion (the same without noise)."
    )
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "workspace": ws}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
