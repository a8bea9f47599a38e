#!/usr/bin/env python3
"""Live-graph benchmark: the real node processes (hand_retarget_ros.launcher), measured from outside, on the whole
machine and with the graph pinned to fewer CPUs (``--cpus``: 0 = the whole machine, N = as ``taskset -c 0..N-1``).

(a) Keeping up: for each skeleton rate (30 and 60 Hz; the 30 Hz operator is synthesised at 30 Hz), the actions
    rate at a subscriber in this process as a share of the skeleton rate, and the frame latency (skeleton stamp,
    the player's publish time -> its actions at the subscriber) p50 / p95; with retarget_node's per-frame time
    budget (its /diagnostics: the budget, the p95 share of it used, and the share of frames that cut the PSO's
    iterations, the check's horizon or candidates, or the whole check). Physics evaluation with a short
    horizon (--physics-horizon) gets a row of its own unless --no-physics.
(b) Lifting ratio / success of the live graph (hybrid, kinematic) on seeded synthetic operators (hpe noise, 60
    Hz), next to the offline replay (``hand-retarget replay``) of the same bags with the live node's optimiser
    settings (config/retarget_node.yaml through the node's retarget_config), the full work on every frame.

Each row starts the whole graph afresh (~10 s of start-up on 2 cores) and streams one synthetic demonstration
(~5.5 s). Prints markdown tables; writes JSON to --out. The load average is printed with the numbers.

Usage: .venv/bin/python bench/bench_live.py [--seeds 0 1 2 3 4] [--rates 30 60] [--cpus 0 1] [--physics-horizon 0.02]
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
from bench_common import fmt, mean_sem, table_header  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag  # noqa: E402
from hand_retarget_ros.launcher import TeleopOptions, live_retarget_config, run_live  # noqa: E402


def make_bag(out: Path, seed: int, rate: float) -> Path:
    return bench_common.make_bag(out / "bags" / f"operator_seed{seed}_{rate:g}hz.mcap", seed, rate)


def live_run(bag: Path, cpus: int, eval_mode: str = "kinematic", params: dict | None = None) -> dict:
    return run_live(
        TeleopOptions(
            bag=str(bag),
            method="hybrid",
            eval_mode=eval_mode,
            status="off",
            params={"retarget_node": params or {}},
            startup_timeout=60.0,
            cpus=cpus,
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


def where(cpus: int) -> str:
    return "whole machine" if cpus == 0 else f"{cpus} CPU{'s' if cpus > 1 else ''}"


def cuts(r: dict) -> str:
    share = r.get("cut_share") or {}
    return " ".join(f"{k} {100 * v:.0f}%" for k, v in share.items() if k != "none") or "-"


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="synthetic operator seeds for (b)")
    ap.add_argument("--rates", type=float, nargs="+", default=[30.0, 60.0], help="skeleton rates (Hz) for (a)")
    ap.add_argument(
        "--cpus", type=int, nargs="+", default=[0, 1], help="0: whole machine, N: the graph on N CPUs (default 0 1)"
    )
    ap.add_argument("--physics-horizon", type=float, default=0.02, help="s simulated per particle in physics mode")
    ap.add_argument("--no-physics", action="store_true", help="skip the physics-evaluation row of (a)")
    ap.add_argument("--no-offline", action="store_true", help="skip the offline replays of (b)")
    ap.add_argument("--out", default="bench/out/bench_live.json", help="JSON results")
    a = ap.parse_args()
    out = Path(a.out)
    work = out.parent / "bench_live"
    work.mkdir(parents=True, exist_ok=True)
    results: dict = {"keep_up": [], "lifting": [], "cpus": os.cpu_count()}
    t0 = time.monotonic()
    runs: dict = {}
    for cpus in a.cpus:
        for rate in a.rates:
            live = live_run(make_bag(work, a.seeds[0], rate), cpus)
            runs[(cpus, rate)] = live
            results["keep_up"].append({"cpus": cpus, "rate_hz": rate, "eval": "kinematic", **live})
            print(f"{where(cpus)}, {rate:g} Hz done ({time.monotonic() - t0:.0f} s)", flush=True)
        if not a.no_physics:
            rate = max(a.rates)
            live = live_run(make_bag(work, a.seeds[0], rate), cpus, "physics", {"horizon": a.physics_horizon})
            results["keep_up"].append({"cpus": cpus, "rate_hz": rate, "eval": "physics", **live})
    for seed in a.seeds:
        bag = make_bag(work, seed, 60.0)
        row: dict = {"seed": seed, "live": {}}
        for cpus in a.cpus:
            reuse = seed == a.seeds[0] and (cpus, 60.0) in runs
            row["live"][cpus] = runs[(cpus, 60.0)] if reuse else live_run(bag, cpus)
        if not a.no_offline:
            row["offline"] = offline(bag)
        results["lifting"].append(row)
        print(f"seed {seed} done ({time.monotonic() - t0:.0f} s)", flush=True)

    n_cpu = results["cpus"]
    print(f"\n## (a) Keeping up: actions per skeleton and frame latency, hybrid, {n_cpu} CPUs in the machine\n")
    print(
        table_header(
            [
                "graph on",
                "eval",
                "skeletons",
                "actions / skeletons",
                "frame p50 ms",
                "frame p95 ms",
                "budget ms",
                "budget used p95",
                "frames that cut",
                "load avg",
            ]
        )  # fmt: skip
    )
    for r in results["keep_up"]:
        print(
            f"| {where(r['cpus'])} | {r['eval']} | {r['rate_hz']:g} Hz | {r['actions_rate_hz'] / r['rate_hz']:.2f} | "
            f"{fmt(r['frame_latency_p50_ms'])} | {fmt(r['frame_latency_p95_ms'])} | {fmt(r.get('budget_ms_median'))} | "
            f"{fmt(r.get('budget_used_p95_median'), '.2f')} | {cuts(r)} | {r['load']:.1f} |"
        )
    print("\n## (b) Lifting ratio: the live graph vs the offline replay of the same bags (hybrid, hpe noise, 60 Hz)\n")
    cols = ["seed"] + [f"live ({where(c)})" for c in a.cpus] + ([] if a.no_offline else ["offline replay"])
    print(table_header(cols))

    def cell(m: dict) -> str:
        return f"{m['lifting_ratio']:.3f} / {'yes' if m['success'] else 'no'}" if "lifting_ratio" in m else "-"

    rows = results["lifting"]
    for r in rows:
        cells = [str(r["seed"])] + [cell(r["live"][c]) for c in a.cpus]
        cells += [cell(r["offline"])] if "offline" in r else []
        print("| " + " | ".join(cells) + " |")

    def total(ms: list[dict]) -> str:
        lifts = [m.get("lifting_ratio", 0.0) for m in ms]
        return f"{mean_sem(lifts)} / {sum(bool(m.get('success')) for m in ms)}/{len(ms)}"

    summary = ["mean ± sem / success"] + [total([r["live"][c] for r in rows]) for c in a.cpus]
    if not a.no_offline:
        summary.append(total([r["offline"] for r in rows]))
    print("| " + " | ".join(summary) + " |")
    out.write_text(json.dumps(results, indent=1, default=str))
    print(f"\nwrote {out} ({time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
