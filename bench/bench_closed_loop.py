"""Downstream effect of the real front end (issue 4): grasping with the HPE in the loop vs. the ground-truth
skeleton plus the `hpe` noise model, IK vs. Hybrid PSO, on the same synthetic operators.

Skeleton streams per operator seed, all at the camera's 30 Hz:

* ``gt+hpe-noise``: the ground truth with the `hpe` noise model (docs/contracts.md §4; what bench_experiment uses);
* ``depth+HPE``: every frame rendered by the synthetic depth camera (sensor noise on, the operator's own hand
  shape and skin thickness) and estimated by the shipped network, frame-synchronously
  (``hand-retarget synth --noise depth-hpe``: camera_node's synthetic source + hpe_node, offline).

Each stream is replayed offline (``hand-retarget replay``) with IK, Hybrid PSO with kinematic evaluation (the
live default, config/retarget_node.yaml) and Hybrid PSO with physics evaluation (1/60 s horizon); Hybrid
runs are averaged over ``--pso-seeds``. With ``--live``, the same seeds also run live through
``hand-retarget teleop``: ``--source synthetic`` (camera_node -> hpe_node -> retarget -> sim, real time, frames
dropped when a node lags) and ``--source skeleton`` on the gt+hpe-noise bag, both Hybrid kinematic.

Prints markdown tables (skeleton error, lifting ratio mean ± s.e.m. and success per stream and method, the
ratio of the HPE stream to the noise model) and writes JSON under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from bench_common import mean_sem, table_header  # noqa: E402
from hand_pose_estimator.accuracy import joint_errors  # noqa: E402
from hand_pose_estimator.operator.synth_bag import SynthResult  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag  # noqa: E402
from hand_retarget_ros.launcher import TeleopOptions, live_retarget_config, run_live  # noqa: E402

STREAMS = ("gt+hpe-noise", "depth+HPE")
RATE_HZ = 30.0


def make_bag(job: tuple[str, int, Path]) -> tuple[str, int, str, dict]:
    """One stream's bag (cached) and its skeleton error against the ground truth."""
    stream, seed, out = job
    path = out / "bags" / f"{stream.replace('+', '_')}_seed{seed}.mcap"
    meta = path.with_suffix(".json")
    if path.exists() and meta.exists():
        return stream, seed, str(path), json.loads(meta.read_text())
    camera = load_scene().camera
    t0 = time.perf_counter()
    info: dict = {}

    def describe(res: SynthResult) -> None:
        gt = camera.to_camera(res.demo.skeleton_world)
        ok = ~res.dropped
        err = joint_errors(res.noisy_cam[ok], gt[ok])
        info.update(
            frames=int(len(ok)),
            dropped=int((~ok).sum()),
            mean_mm=float(err.mean()),
            max_below_20mm=float((err.max(1) < 20).mean()),
            gen_s=time.perf_counter() - t0,
        )
        if res.hpe_ms is not None:
            info["hpe_ms"] = float(np.nanmean(res.hpe_ms))

    bench_common.make_bag(path, seed, RATE_HZ, depth_hpe=stream == "depth+HPE", overwrite=True, on_write=describe)
    meta.write_text(json.dumps(info))
    return stream, seed, str(path), info


def methods(pso_seeds: int) -> dict[str, list]:
    """label -> RetargetConfigs (one per PSO seed): the live node's settings, method / eval swapped."""
    live = live_retarget_config()
    hyb = [replace(live, pso=replace(live.pso, seed=s)) for s in range(pso_seeds)]
    return {
        "IK": [replace(live, method="ik")],
        "Hybrid kinematic (live default)": hyb,
        "Hybrid physics, 1/60 s": [replace(c, eval_mode="physics", horizon=1.0 / 60.0) for c in hyb],
    }


def replay_job(job: tuple) -> tuple:
    stream, seed, method, k, bag, rc = job
    setup = load_scene()
    scene, camera = setup.scene, setup.camera
    m = replay_bag(bag, None, ReplayOptions(scene=scene, camera=camera, retarget=rc, progress=False)).metrics
    return stream, seed, method, k, {key: m[key] for key in ("lifting_ratio", "success", "max_lift", "fps")}


def live_job(source: str, seed: int, bag: str | None) -> dict:
    return run_live(
        TeleopOptions(
            source=source,
            bag=bag,
            seed=seed,
            rate=RATE_HZ,
            method="hybrid",
            eval_mode="kinematic",
            status="off",
            startup_timeout=90.0,
        )
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="operator seeds 0..N-1, unselected (default 10)")
    ap.add_argument("--pso-seeds", type=int, default=2, help="PSO seeds per Hybrid configuration (default 2)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for bags and replays (default 2)")
    ap.add_argument(
        "--live",
        type=int,
        default=0,
        metavar="N",
        help="also run the first N seeds live (teleop, both sources; ~25 s each, the whole machine)",
    )
    ap.add_argument("--live-only", action="store_true", help="skip the offline replays (the live runs only)")
    ap.add_argument("--out", default="bench/out/closed_loop", help="bags and results.json go here")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(a.seeds))
    t_start = time.perf_counter()

    bags: dict[tuple[str, int], str] = {}
    skel: dict[str, list[dict]] = {s: [] for s in STREAMS}
    with ProcessPoolExecutor(a.jobs) as ex:
        jobs = [(s, seed, out) for seed in seeds for s in STREAMS]
        for stream, seed, path, info in tqdm(ex.map(make_bag, jobs), total=len(jobs), desc="skeleton streams"):
            bags[stream, seed] = path
            skel[stream].append(info)
        cfgs = {} if a.live_only else methods(a.pso_seeds)
        jobs = [
            (s, seed, m, k, bags[s, seed], rc)
            for m, rcs in cfgs.items()
            for k, rc in enumerate(rcs)
            for seed in seeds
            for s in STREAMS
        ]
        res: dict[tuple[str, str], list[dict]] = {}
        for stream, seed, method, k, m in tqdm(ex.map(replay_job, jobs), total=len(jobs), desc="replays"):
            res.setdefault((stream, method), []).append(dict(m, seed=seed, pso_seed=k))

    live: dict[str, list[dict]] = {}
    for seed in tqdm(seeds[: a.live], desc="live runs", disable=not a.live):
        live.setdefault("live closed loop (camera -> HPE)", []).append(
            dict(live_job("synthetic", seed, None), seed=seed)
        )
        live.setdefault("live skeleton player (gt+hpe-noise)", []).append(
            dict(live_job("skeleton", seed, bags["gt+hpe-noise", seed]), seed=seed)
        )

    print(
        f"\n## Closed loop vs noise model: seeds 0..{a.seeds - 1} at {RATE_HZ:g} Hz "
        f"(load {os.getloadavg()[0]:.1f}, {time.perf_counter() - t_start:.0f} s)\n"
    )
    print(
        table_header(
            ["skeleton stream", "mean joint error", "frames with max error < 20 mm", "dropped frames", "HPE ms/frame"]
        )
    )
    for s in STREAMS:
        i = skel[s]
        ms = f"{np.mean([x['hpe_ms'] for x in i]):.1f}" if "hpe_ms" in i[0] else "-"
        print(
            f"| {s} | {np.mean([x['mean_mm'] for x in i]):.1f} mm "
            f"| {100 * np.mean([x['max_below_20mm'] for x in i]):.0f} % "
            f"| {sum(x['dropped'] for x in i)}/{sum(x['frames'] for x in i)} | {ms} |"
        )
    if not cfgs:
        print("(offline replays skipped: --live-only)")
    print("\n" + table_header(["method", "stream", "lifting ratio (mean ± s.e.m.)", "success", "runs"]))
    for m in cfgs:
        for s in STREAMS:
            r = res[s, m]
            print(
                f"| {m} | {s} | {mean_sem([x['lifting_ratio'] for x in r])} | "
                f"{100 * np.mean([x['success'] for x in r]):.0f} % | {len(r)} |"
            )
    print("\n" + table_header(["method", "depth+HPE ÷ gt+hpe-noise (lifting ratio)", "Hybrid ÷ IK on depth+HPE"]))
    ik_hpe = np.mean([x["lifting_ratio"] for x in res["depth+HPE", "IK"]]) if cfgs else 0.0
    for m in cfgs:
        a_ = np.mean([x["lifting_ratio"] for x in res["depth+HPE", m]])
        b_ = np.mean([x["lifting_ratio"] for x in res["gt+hpe-noise", m]])
        r1 = f"{a_ / b_:.2f}" if b_ > 0 else "-"
        r2 = f"{a_ / ik_hpe:.2f}" if ik_hpe > 0 and m != "IK" else "-"
        print(f"| {m} | {r1} | {r2} |")
    if live:
        print(
            "\n"
            + table_header(
                [
                    "live run (Hybrid kinematic)",
                    "lifting ratio",
                    "success",
                    "HPE error",
                    "frame -> first actions p50 / p95",
                    "all actions p50 / p95",
                    "actions Hz",
                ]
            )
        )
        for label, runs in live.items():
            hpe = [r["hpe"]["mean_mm"] for r in runs if r.get("hpe", {}).get("detected")]
            print(
                f"| {label} | {mean_sem([r.get('lifting_ratio', 0.0) for r in runs])} | "
                f"{100 * np.mean([bool(r.get('success')) for r in runs]):.0f} % | "
                f"{f'{np.mean(hpe):.1f} mm' if hpe else '-'} | "
                f"{np.median([r['frame_latency_p50_ms'] for r in runs]):.0f} / "
                f"{np.median([r['frame_latency_p95_ms'] for r in runs]):.0f} ms | "
                f"{np.median([r['latency_p50_ms'] for r in runs]):.0f} / "
                f"{np.median([r['latency_p95_ms'] for r in runs]):.0f} ms | "
                f"{np.mean([r['actions_rate_hz'] for r in runs]):.1f} |"
            )
    (out / ("results_live.json" if a.live_only else "results.json")).write_text(
        json.dumps(
            {
                "skeleton": skel,
                "replay": {f"{s} | {m}": v for (s, m), v in res.items()},
                "live": live,
                "seeds": seeds,
                "pso_seeds": a.pso_seeds,
            },
            indent=1,
            default=str,
        )
    )
    print(f"\nresults: {out / ('results_live.json' if a.live_only else 'results.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
