#!/usr/bin/env python3
"""What each skeleton noise model (docs/noise_models.md) does to a synthetic operator's grasp demonstration.

For seeds 0..N-1 the default scene's synthetic operator (bench_common.synth_operator, 60 Hz, the same noise
seed ``seed + 7919`` as ``hand-retarget synth``) gets each ``--noise`` model at its defaults; the table gives, over
the frames that are not dropped, the mean per-joint 3D error and the mean fingertip error against the ground
truth (mm), and the fraction of dropped frames. Takes a few seconds on one core.

Usage: .venv/bin/python bench/bench_noise.py [--seeds 5] [--models hpe finger-drift ...]
"""

from __future__ import annotations

import argparse

import numpy as np

import bench_common
from bench_common import table_header
from hand_pose_estimator.noise_registry import NOISE_MODELS, noise_arg
from hand_retarget_ros.config import load_scene
from hand_retarget_ros.model.skeleton import TIPS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5, help="synthetic operators 0..N-1 (default 5)")
    ap.add_argument("--models", nargs="+", type=noise_arg, default=list(NOISE_MODELS), help="noise specs")
    a = ap.parse_args()
    camera = load_scene().camera
    print(f"Synthetic operator grasp demonstrations, seeds 0..{a.seeds - 1}, 60 Hz, errors over kept frames\n")
    print(table_header(["--noise", "mean joint error (mm)", "mean fingertip error (mm)", "dropped frames (%)"]))
    for spec in a.models:
        err, drop = [], []
        for seed in range(a.seeds):
            res = bench_common.synth_operator(seed, noise=spec)
            gt = camera.to_camera(res.demo.skeleton_world)
            err.append(np.linalg.norm(res.noisy_cam - gt, axis=-1)[~res.dropped] * 1000)
            drop.append(res.dropped)
        e = np.concatenate(err)
        d = np.concatenate(drop)
        print(f"| {spec} | {e.mean():.1f} | {e[:, TIPS].mean():.1f} | {100 * d.mean():.1f} |")


if __name__ == "__main__":
    main()
