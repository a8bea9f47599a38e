"""Live grasp success under skeleton noise: ``hand-retarget teleop --source skeleton --noise N`` (the real
node processes, the shipped config/retarget_node.yaml) for IK and Hybrid on unselected operator seeds, each
Hybrid seed run ``--runs`` times (PSO seed 0, 1, ...), beside the offline replay of the same bag with
``hand-retarget replay``'s defaults.

Prints per noise model and method: lifting ratio mean ± s.e.m. and success, live and offline; the retarget
node's PSO loop rate (median of its /diagnostics) and the frame latency p95 (skeleton stamp -> actions).
The whole machine per run (~25 s each); writes JSON under --out.

Usage: .venv/bin/python bench/bench_live_grasp.py [--noises hpe] [--seeds 10] [--runs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import re
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from bench_common import mean_sem, table_header  # noqa: E402
from hand_pose_estimator.noise_registry import noise_arg  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.launcher import TeleopOptions, run_live  # noqa: E402
from hand_retarget_ros.replay import ReplayOptions, replay_bag  # noqa: E402
from hand_retarget_ros.retarget import RetargetConfig  # noqa: E402


def offline(bag: Path, method: str, pso_seed: int) -> dict:
    """``hand-retarget replay BAG --method METHOD --seed K`` with every other setting at its default."""
    setup = load_scene()
    cfg = RetargetConfig(method=method)
    cfg = replace(cfg, pso=replace(cfg.pso, seed=pso_seed))
    m = replay_bag(bag, None, ReplayOptions(scene=setup.scene, camera=setup.camera, retarget=cfg, progress=False))
    return {k: m.metrics[k] for k in ("lifting_ratio", "success", "max_lift")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--noises", nargs="+", type=noise_arg, default=["hpe"], help="noise specs (default hpe)")
    ap.add_argument("--seeds", type=int, default=10, help="operator seeds 0..N-1, unselected (default 10)")
    ap.add_argument("--runs", type=int, default=2, help="live runs per seed for Hybrid, PSO seeds 0.. (default 2)")
    ap.add_argument("--methods", nargs="+", default=["ik", "hybrid"], choices=["ik", "hybrid"], help="methods")
    ap.add_argument("--out", type=Path, default=Path("bench/out/live_grasp"), help="bags and results.json")
    ap.add_argument(
        "--retarget-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a retarget_node parameter over the shipped YAML for the live runs (repeatable; VALUE parsed as YAML, "
        "e.g. sync=true); the offline column keeps replay's defaults",
    )
    a = ap.parse_args()
    extra = {}
    for item in a.retarget_param:
        name, sep, value = item.partition("=")
        if not sep or not name:
            ap.error(f"--retarget-param wants NAME=VALUE, got {item!r}")
        extra[name] = yaml.safe_load(value)
    rows = []
    jobs = [
        (str(n), m, s, r)
        for n in a.noises
        for m in a.methods
        for s in range(a.seeds)
        for r in range(1 if m == "ik" else a.runs)
    ]
    for noise, method, seed, run in tqdm(jobs, desc="live runs"):
        bag = a.out / "bags" / f"{re.sub(r'[^A-Za-z0-9.-]+', '_', noise)}_seed{seed}.mcap"
        bench_common.make_bag(bag, seed, 60.0, noise=noise)
        live = run_live(
            TeleopOptions(bag=str(bag), method=method, status="off", params={"retarget_node": {"seed": run, **extra}})
        )
        rows.append(dict(noise=noise, method=method, seed=seed, run=run, live=live, offline=offline(bag, method, run)))
    print(f"\n## Live grasps under noise: seeds 0..{a.seeds - 1}, Hybrid x {a.runs} runs, skeleton source at 60 Hz\n")
    print(
        table_header(
            [
                "noise",
                "method",
                "live lifting ratio",
                "live success",
                "offline lifting ratio",
                "offline success",
                "PSO loop Hz (median)",
                "frame latency p95 ms",
            ]  # fmt: skip
        )
    )
    for noise in dict.fromkeys(r["noise"] for r in rows):
        for method in a.methods:
            rs = [r for r in rows if r["noise"] == noise and r["method"] == method]
            live = [r["live"].get("lifting_ratio", 0.0) for r in rs]
            off = [r["offline"]["lifting_ratio"] for r in rs]
            ls = np.mean([bool(r["live"].get("success")) for r in rs])
            os_ = np.mean([r["offline"]["success"] for r in rs])
            loop = [r["live"].get("pso_loop_hz_median") for r in rs if r["live"].get("pso_loop_hz_median")]
            lat = [r["live"].get("frame_latency_p95_ms") for r in rs if r["live"].get("frame_latency_p95_ms")]
            print(
                f"| {noise} | {method} | {mean_sem(live)} | {100 * ls:.0f} % | {mean_sem(off)} | {100 * os_:.0f} % | "
                f"{np.median(loop) if loop else float('nan'):.1f} | {np.median(lat) if lat else float('nan'):.1f} |"
            )
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(rows, indent=1, default=str))
    print(f"\nresults: {a.out / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
