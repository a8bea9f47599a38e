"""Accuracy and speed of the shipped hand pose estimator on held-out synthetic depth (issue 4 evidence).

Two held-out test sets, rendered with the depth sensor noise model, from seeds the training never saw
(new operator trajectories, new random hand shapes and skin thickness):

- ``perturbed``: the training generator's distribution (operator frames + random joint perturbations,
  camera jitter, noise strength 0.5-1.5x);
- ``trajectories``: the synthetic operator's reach / grasp / lift frames as the camera node renders them
  (no perturbation, no jitter, noise 1x) — what the closed loop sees.

Reported: mean / median / per-finger 3D joint error (mm) over the frames with a detected hand, the
detection rate, the fraction of frames whose worst joint is within 20 / 40 mm (an undetected frame
counts as a miss), and the inference time per frame (preprocessing + both network passes) with the
process pinned to one CPU core and one torch / OpenCV thread — during the test sets (each estimate right
after a render in the same process) and back to back on stored frames (a dedicated HPE process).
``--ablation`` adds the single-pass estimator (no re-centred second crop) on the perturbed set.

    python bench/bench_hpe.py [--frames 1000] [--trajectory-frames 500] [--ablation]
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from hand_pose_estimator.datasets import SyntheticConfig, SyntheticSource  # noqa: E402
from hand_pose_estimator.estimator import DEFAULT_CHECKPOINT, HandPoseEstimator  # noqa: E402
from hand_pose_estimator.train import evaluate  # noqa: E402

OUT = Path(__file__).resolve().parent / "out"
SEED = 900_001  # neither the training (0), validation (100001) nor the train-hpe test set (200002)


def table(rows: list[tuple[str, dict, dict]]) -> str:
    fingers = ("wrist", "thumb", "index", "middle", "ring", "pinky")
    out = [
        "| test set | frames | detected | mean mm | median mm | " + " | ".join(fingers) + " | max<20mm | max<40mm |",
        "|" + "---|" * (7 + len(fingers)),
    ]
    for name, acc, _ in rows:
        pf = acc.get("per_finger_mm", {})
        nan = float("nan")
        out.append(
            f"| {name} | {acc['frames']} | {acc['detection_rate'] * 100:.1f} % "
            f"| {acc.get('mean_mm', nan):.2f} | "
            f"{acc.get('median_mm', nan):.2f} | "
            + " | ".join(f"{pf.get(f, nan):.1f}" for f in fingers)
            + f" | {acc.get('frac_max_below_20mm', 0) * 100:.1f} % "
            f"| {acc.get('frac_max_below_40mm', 0) * 100:.1f} % |"
        )
    out += [
        "",
        "| test set | total ms/frame (mean) | p95 | preprocessing ms | network ms (both passes) |",
        "|---|---|---|---|---|",
    ]
    for name, _, t in rows:
        out.append(
            f"| {name} | {t['total_ms_mean']:.2f} | {t['total_ms_p95']:.2f} | {t['preprocess_ms_mean']:.2f} | "
            f"{t['network_ms_mean']:.2f} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", default=str(DEFAULT_CHECKPOINT), help="checkpoint to measure (default: shipped)")
    p.add_argument("--frames", type=int, default=1000, help="frames of the perturbed test set")
    p.add_argument("--trajectory-frames", type=int, default=500, help="frames of the trajectory test set")
    p.add_argument("--ablation", action="store_true", help="also the single-pass estimator on the perturbed set")
    p.add_argument(
        "--timing-frames",
        type=int,
        default=300,
        help="frames rendered first, then estimated back to back for the latency figures",
    )
    p.add_argument("--out", default=str(OUT / "bench_hpe.json"), help="JSON results")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one CPU core
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    est = HandPoseEstimator(a.checkpoint, threads=1)
    est.warmup()
    sets = {
        "perturbed": SyntheticConfig(samples=a.frames, seed=SEED),
        "trajectories": SyntheticConfig(
            samples=a.trajectory_frames,
            seed=SEED + 1,
            finger_sigma=0.0,
            random_pose_prob=0.0,
            wrist_sigma=0.0,
            base_sigma=0.0,
            camera_sigma=0.0,
            camera_rot_sigma=0.0,
            noise_scale=(1.0, 1.0),
        ),
    }
    rows, results = [], {}
    t0 = time.perf_counter()
    for name, cfg in sets.items():
        if cfg.samples <= 0:
            continue
        acc, timing = evaluate(est, SyntheticSource(cfg), progress=not a.no_progress, desc=name)
        rows.append((name, acc, timing))
        results[name] = {"config": cfg.to_dict(), "accuracy": acc, "timing": timing}
    if a.ablation and a.frames > 0:
        single = HandPoseEstimator(a.checkpoint, threads=1, refine=False)
        single.warmup()
        acc, timing = evaluate(
            single, SyntheticSource(sets["perturbed"]), progress=not a.no_progress, desc="single pass"
        )
        rows.append(("perturbed, single pass", acc, timing))
        results["perturbed_single_pass"] = {"accuracy": acc, "timing": timing}
    # latency of a dedicated HPE process: stored frames back to back (above, each estimate follows a
    # render in the same process, which leaves the caches cold)
    if a.timing_frames > 0:
        timing_set = SyntheticSource(SyntheticConfig(samples=a.timing_frames, seed=SEED + 2))
        stored = [fr for _, fr in timing_set.iter_frames()]
        lat = {}
        eager = HandPoseEstimator(a.checkpoint, threads=1, refine=True)
        eager.net = eager.model  # the baseline: the eager torch model (no frozen TorchScript graph)
        for name, e in (
            ("two passes", est),
            ("single pass", HandPoseEstimator(a.checkpoint, threads=1, refine=False)),
            ("two passes, eager torch (baseline)", eager),
        ):
            e.warmup()
            ms = []
            for rep in range(2):
                for fr in stored:
                    t = time.perf_counter()
                    e.predict_full(fr.depth_mm, fr.intrinsics)
                    if rep:
                        ms.append((time.perf_counter() - t) * 1e3)
            lat[name] = {
                "frames": len(ms),
                "mean_ms": float(np.mean(ms)),
                "median_ms": float(np.median(ms)),
                "p95_ms": float(np.percentile(ms, 95)),
            }
        results["latency_back_to_back"] = lat
    info_path = Path(a.checkpoint).with_suffix(".json")
    train_info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    doc = {
        "checkpoint": a.checkpoint,
        "checkpoint_bytes": Path(a.checkpoint).stat().st_size,
        "training_command": train_info.get("command"),
        "cpu": platform.processor() or platform.machine(),
        "threads": 1,
        "affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "torch": torch.__version__,
        "wall_s": time.perf_counter() - t0,
        "results": results,
    }
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(table(rows))
    lat = results.get("latency_back_to_back", {})
    if lat:
        base = lat["two passes, eager torch (baseline)"]["median_ms"]
        print(
            "\n| back to back, 1 core, preprocessing included | mean ms | median ms | p95 ms | eager two-pass ÷ this |"
        )
        print("|---|---|---|---|---|")
        for name, v in lat.items():
            print(
                f"| {name} ({v['frames']} frames) | {v['mean_ms']:.2f} | {v['median_ms']:.2f} | {v['p95_ms']:.2f} "
                f"| {base / v['median_ms']:.2f}x |"
            )
    print(f"\nwrote {a.out} ({doc['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
