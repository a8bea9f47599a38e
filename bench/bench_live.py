#!/usr/bin/env python3
"""Live-graph benchmark: the real node processes (hand_retarget_ros.launcher), measured from outside.

(a) End-to-end latency: skeleton stamp (the player restamps every frame with its publish time) ->
    /hand_model/actions received by a subscriber in this process (the launcher's monitor node);
    p50 / p95 at 30 and 60 Hz skeleton rates (the 30 Hz operator is synthesised at 30 Hz). "steady"
    leaves out the first second of the stream (cold-start IK, DDS warm-up).
(b) The retarget node's achieved PSO loop rate (its /diagnostics ``loop_rate_hz``, median while the
    stream runs; the node's timer asks for pso_rate_hz = 60) per evaluation mode: kinematic, and physics
    with a short horizon (--physics-horizon, default 0.02 s = 10 steps per particle).
(c) Lifting ratio / success / max lift of the live graph (hybrid, kinematic) on seeded synthetic
    operators (hpe noise), next to the offline replay (``hand-retarget replay``) of the same bags with
    the live node's optimiser settings (config/retarget_node.yaml through the node's retarget_config).

Each row starts the whole graph afresh (~10 s of start-up on 2 cores) and streams one synthetic
demonstration (~5.5 s). Prints markdown tables; writes JSON to --out. Numbers depend on the machine's
load: the load average is printed with them.

Usage: .venv/bin/python bench/bench_live.py [--seeds 0 1 2 3 4] [--rates 30 60] [--physics-horizon 0.02]
                                            [--no-physics] [--no-offline] [--out bench/out/bench_live.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import bench_common  # noqa: E402
from bench_common import fmt, table_header  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.launcher import TeleopOptions, live_retarget_config, run_live  # noqa: E402
from hand_retarget_ros.replay import ReplayOptions, replay_bag  # noqa: E402


def make_bag(out: Path, seed: int, rate: float) -> Path:
    return bench_common.make_bag(out / "bags" / f"operator_seed{seed}_{rate:g}hz.mcap", seed, rate)


def live_run(bag: Path, eval_mode: str = "kinematic", params: dict | None = None, timeout: float = 60.0) -> dict:
    return run_live(
        TeleopOptions(
            bag=str(bag),
            method="hybrid",
            eval_mode=eval_mode,
            status="off",
            params={"retarget_node": params or {}},
            startup_timeout=timeout,
        )
    )


def offline(bag: Path) -> dict:
    """``hand-retarget replay`` of the bag with exactly the live node's optimiser settings
    (config/retarget_node.yaml through the node's own retarget_config)."""
    setup = load_scene()
    scene, camera = setup.scene, setup.camera
    opts = ReplayOptions(scene=scene, camera=camera, retarget=live_retarget_config(), progress=False)
    m = replay_bag(bag, None, opts).metrics
    return {k: m[k] for k in ("lifting_ratio", "success", "max_lift", "fps")}


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="synthetic operator seeds for (c)")
    ap.add_argument("--rates", type=float, nargs="+", default=[30.0, 60.0], help="skeleton rates (Hz) for (a)")
    ap.add_argument("--physics-horizon", type=float, default=0.02, help="s simulated per particle in physics mode")
    ap.add_argument("--no-physics", action="store_true", help="skip the physics-evaluation row of (b)")
    ap.add_argument("--no-offline", action="store_true", help="skip the offline replays of (c)")
    ap.add_argument("--out", default="bench/out/bench_live.json", help="JSON results")
    a = ap.parse_args()
    out = Path(a.out)
    work = out.parent / "bench_live"
    work.mkdir(parents=True, exist_ok=True)
    results: dict = {"latency": [], "loop_rate": [], "lifting": [], "cpus": os.cpu_count()}
    t0 = time.monotonic()

    # (a) latency at each skeleton rate (seed 0), (b) kinematic loop rate from the 60 Hz run
    runs: dict = {}
    for rate in a.rates:
        live = live_run(make_bag(work, a.seeds[0], rate))
        runs[rate] = live
        results["latency"].append({"rate_hz": rate, **live})
        print(f"latency run {rate:g} Hz done ({time.monotonic() - t0:.0f} s)", flush=True)
    hpe_rate = max(a.rates)
    results["loop_rate"].append({"eval": "kinematic", "horizon": None, **runs[hpe_rate]})
    if not a.no_physics:
        live = live_run(make_bag(work, a.seeds[0], hpe_rate), "physics", {"horizon": a.physics_horizon})
        results["loop_rate"].append({"eval": "physics", "horizon": a.physics_horizon, **live})
        print(f"physics run done ({time.monotonic() - t0:.0f} s)", flush=True)

    # (c) lifting ratio, live vs offline, same bags
    for seed in a.seeds:
        bag = make_bag(work, seed, 60.0)
        live = runs[60.0] if seed == a.seeds[0] and 60.0 in runs else live_run(bag)
        row = {"seed": seed, "live": live}
        if not a.no_offline:
            row["offline"] = offline(bag)
        results["lifting"].append(row)
        print(f"seed {seed} done ({time.monotonic() - t0:.0f} s)", flush=True)

    print(
        f"\n## End-to-end latency (skeleton stamp -> /hand_model/actions at an external subscriber), "
        f"hybrid / kinematic, {results['cpus']} CPUs\n"
    )
    print(
        "frame: the first actions of each new skeleton frame; all: every actions message (the PSO timer "
        "republishes the latest target between frames, so these include the frame's age).\n"
    )
    print(
        table_header(
            ["skeleton rate", "actions rate", "frame p50 ms", "frame p95 ms", "all p50 ms", "all p95 ms", "load avg"]
        )
    )
    for r in results["latency"]:
        print(
            f"| {r['rate_hz']:g} Hz | {r['actions_rate_hz']:.1f} Hz | {fmt(r['frame_latency_p50_ms'])} | "
            f"{fmt(r['frame_latency_p95_ms'])} | {fmt(r['latency_p50_ms'])} | {fmt(r['latency_p95_ms'])} | "
            f"{r['load']:.1f} |"
        )
    print(f"\n## Live PSO loop rate (retarget_node /diagnostics, pso_rate_hz 60, {hpe_rate:g} Hz skeletons)\n")
    print(table_header(["eval", "horizon", "loop rate (median)", "actions rate", "frame p50 ms", "load avg"]))
    for r in results["loop_rate"]:
        hz = f"{r['horizon']:g} s" if r["horizon"] else "-"
        print(
            f"| {r['eval']} | {hz} | {fmt(r['pso_loop_hz_median'])} Hz | {r['actions_rate_hz']:.1f} Hz | "
            f"{fmt(r['frame_latency_p50_ms'])} | {r['load']:.1f} |"
        )
    print(
        "\n## Lifting ratio: live graph vs offline replay of the same bag (hybrid, kinematic, hpe noise, "
        "the live node's parameters)\n"
    )
    print(table_header(["seed", "live: ratio / success / max lift", "offline replay: ratio / success / max lift"]))
    for r in results["lifting"]:
        lv, off = r["live"], r.get("offline")
        live_s = (
            f"{lv['lifting_ratio']:.3f} / {lv['success']} / {100 * lv['max_lift']:.1f} cm"
            if "lifting_ratio" in lv
            else "-"
        )
        off_s = (
            "-" if off is None else f"{off['lifting_ratio']:.3f} / {off['success']} / {100 * off['max_lift']:.1f} cm"
        )
        print(f"| {r['seed']} | {live_s} | {off_s} |")
    if results["lifting"] and "offline" in results["lifting"][0]:
        n = len(results["lifting"])
        live_mean = sum(r["live"].get("lifting_ratio", 0.0) for r in results["lifting"]) / n
        off_mean = sum(r["offline"]["lifting_ratio"] for r in results["lifting"]) / n
        live_succ = sum(bool(r["live"].get("success")) for r in results["lifting"])
        off_succ = sum(bool(r["offline"]["success"]) for r in results["lifting"])
        print(f"| mean | {live_mean:.3f} / {live_succ}/{n} | {off_mean:.3f} / {off_succ}/{n} |")
    out.write_text(json.dumps(results, indent=1, default=str))
    print(f"\nwrote {out} ({time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
