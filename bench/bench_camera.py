"""What one frame of the synthetic depth camera costs on one CPU core: the clean render and the sensor noise model.

The synthetic camera (camera_node, ``make demo``'s source) renders the synthetic operator's human hand, the object
and the table with MuJoCo's offscreen renderer, then applies :class:`~hand_pose_estimator.depth_noise.DepthNoise`.
On a one-core graph this is CPU every other node waits for. The frames are a synthetic operator's reach, grasp and
lift (``--seed``), rendered once; the noise model then runs on each rendered frame. Reported per frame (median and
p90, ms of wall time, the process pinned to one core): the render, the noise model, both, and the camera rate one
core could sustain for them alone; and the noise's statistics (share of valid pixels dropped, spread of the kept
depth errors), so that two versions of the model can be compared for speed and for what they produce.

Run it on two commits (``bench/bench_before_after.py --base REV --benches camera``) for the ratio this / base.

    python bench/bench_camera.py [--frames 200] [--seed 3] [--out bench/out/camera.json]
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from hand_pose_estimator.depth_noise import DepthNoise  # noqa: E402
from hand_pose_estimator.depth_render import DepthRenderer  # noqa: E402
from hand_pose_estimator.operator.operator_camera import carried_object_poses  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig, SyntheticOperator  # noqa: E402
from hand_retarget_ros.config import DEFAULT_HAND  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.intrinsics import Intrinsics  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from hand_retarget_ros.model.skeleton import CameraExtrinsics  # noqa: E402

OUT = Path(__file__).resolve().parent / "out" / "camera.json"


def stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=200, help="frames rendered, spread over the demonstration")
    ap.add_argument("--seed", type=int, default=3, help="synthetic operator seed (the hand, the grasp)")
    ap.add_argument("--repeats", type=int, default=3, help="noise-model passes over the rendered frames")
    ap.add_argument("--all-cpus", action="store_true", help="do not pin the process to one CPU core")
    ap.add_argument("--out", type=Path, default=OUT, help="JSON with the numbers of the table")
    args = ap.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        ap.error("--frames and --repeats must be >= 1")
    if not args.all_cpus and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)

    scene = SceneConfig()
    demo = SyntheticOperator(HandModel(DEFAULT_HAND, scene)).generate(OperatorConfig(seed=args.seed))
    k = Intrinsics()
    renderer = DepthRenderer(demo.shape, k, CameraExtrinsics(), scene, None, seed=args.seed)
    poses = carried_object_poses(demo, renderer.actuator_names)
    idx = np.linspace(0, len(demo.intent) - 1, args.frames).round().astype(int)
    clean, render_ms = [], []
    try:
        for i in tqdm(idx, desc="render", unit="frame"):
            t = time.perf_counter()
            z, _ = renderer.render_metres(demo.intent[i], object_pose=(poses[i, :3], poses[i, 3:]))
            render_ms.append((time.perf_counter() - t) * 1e3)
            clean.append(z.copy())
    finally:
        renderer.close()

    noise, rng = DepthNoise(), np.random.default_rng(args.seed)
    noise_ms, dropped, err = [], [], []
    for _ in tqdm(range(args.repeats), desc="noise", unit="pass"):
        for z in clean:
            t = time.perf_counter()
            out = noise.apply(z, rng, k)
            noise_ms.append((time.perf_counter() - t) * 1e3)
            valid = z > 0
            kept = valid & (out > 0)
            dropped.append(float((valid & ~kept).sum() / max(valid.sum(), 1)))
            err.append(float(np.std(out[kept] - z[kept])) * 1e3)
    r, n = stats(render_ms), stats(noise_ms)
    total = r["median"] + n["median"]
    res = {
        "frames": int(args.frames),
        "image": [k.width, k.height],
        "pinned": not args.all_cpus,
        "render_ms": r,
        "noise_ms": n,
        "total_ms": total,
        "rate_hz": 1e3 / total,
        "dropped_share": float(np.mean(dropped)),
        "kept_error_std_mm": float(np.mean(err)),
    }
    where = "one core" if res["pinned"] else "all cores"
    print(f"synthetic camera, {k.width}x{k.height}, {args.frames} frames, {where}")
    print("| per frame | median ms | p90 ms |")
    print("|---|---|---|")
    print(f"| clean render | {r['median']:.2f} | {r['p90']:.2f} |")
    print(f"| DepthNoise.apply | {n['median']:.2f} | {n['p90']:.2f} |")
    print(f"| both | {total:.2f} | |")
    print(f"camera rate these alone allow: {res['rate_hz']:.1f} Hz; noise / render {n['median'] / r['median']:.2f}")
    print(
        f"noise statistics: {res['dropped_share'] * 100:.2f} % of valid pixels dropped, "
        f"kept depth error std {res['kept_error_std_mm']:.3f} mm"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
