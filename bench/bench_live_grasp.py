"""Live grasp success under skeleton noise: ``hand-retarget teleop --source skeleton --noise N`` (the real
node processes, the shipped config/retarget_node.yaml) for IK and Hybrid on unselected operator seeds, each
Hybrid seed run ``--runs`` times (PSO seed 0, 1, ...), beside the offline replay of the same bag with
``hand-retarget replay``'s defaults.

Prints per noise model and method: the offline lifting ratio mean ± s.e.m. and success, then for each
``--cpus`` setting (0 = the whole machine, N = the graph pinned to N CPUs as ``taskset -c 0..N-1`` does) the
live lifting ratio and success, the actions rate as a share of the skeleton rate, and the frame latency p95
(skeleton stamp -> its actions at an outside subscriber), side by side. ~25 s per live run; JSON under --out.

Usage: .venv/bin/python bench/bench_live_grasp.py [--noises hpe] [--seeds 10] [--runs 2] [--cpus 0 1]
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from bench_common import mean_sem, table_header  # noqa: E402
from hand_pose_estimator.noise_registry import noise_arg  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import PLAN_ON  # noqa: E402
from hand_retarget_ros.config import DEFAULT_HAND, find_config, load_scene  # noqa: E402
from hand_retarget_ros.launcher import TeleopOptions, run_live  # noqa: E402

RATE_HZ = 60.0  # the skeleton source's rate
from hand_retarget_ros.batch.runner import RunConfig, failed_result, map_tasks  # noqa: E402
from hand_retarget_ros.batch.tasks import ReplayTask, run_replay_task  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions  # noqa: E402
from hand_retarget_ros.method.parameters import check_parameters, retarget_config  # noqa: E402


def offline_task(
    i: int, bag: Path, method: str, pso_seed: int, hand: str = DEFAULT_HAND, params: dict | None = None
) -> ReplayTask:
    """``hand-retarget replay BAG --method METHOD --seed K --hand HAND`` with every other setting at its default,
    but for the retarget_node ``params`` that are optimiser settings (the same overrides as the live runs; the live
    budget's are not), as a task of the batch runner (hand_retarget_ros.batch)."""
    setup = load_scene()
    cfg = replace(retarget_config(params or {}), method=method)
    cfg = replace(cfg, pso=replace(cfg.pso, seed=pso_seed))
    opts = ReplayOptions(hand=hand, scene=setup.scene, camera=setup.camera, retarget=cfg, progress=False)
    return ReplayTask(i, str(bag.absolute()), bag.stem, f"{method} seed {pso_seed}", opts)


def offline_all(tasks: list[ReplayTask], run: RunConfig) -> list[dict]:
    """The offline column of every row, through the batch runner (in-process, local Ray or a cluster)."""
    out: dict[int, dict] = {}
    for i, r in map_tasks(run_replay_task, tasks, run, failed_result, desc="offline replays"):
        if r.error:
            raise SystemExit(f"{r.bag}: {r.error}")
        out[i] = {k: r.metrics[k] for k in ("lifting_ratio", "success", "max_lift")}
    return [out[i] for i in range(len(tasks))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--noises", nargs="+", type=noise_arg, default=["hpe"], help="noise specs (default hpe)")
    ap.add_argument("--seeds", type=int, default=10, help="operator seeds 0..N-1, unselected (default 10)")
    ap.add_argument("--runs", type=int, default=2, help="live runs per seed for Hybrid, PSO seeds 0.. (default 2)")
    ap.add_argument("--methods", nargs="+", default=["ik", "hybrid"], choices=["ik", "hybrid"], help="methods")
    ap.add_argument(
        "--cpus",
        type=int,
        nargs="+",
        default=[0, 1],
        help="live settings: 0 = the whole machine, N = the graph pinned to the first N CPUs (default: 0 1)",
    )
    ap.add_argument(
        "--hand",
        default=DEFAULT_HAND,
        metavar="YAML",
        help="robot hand, offline and live (teleop --hand): a hand-mapping YAML, relative to config/ or a path "
        f"(default {DEFAULT_HAND})",
    )
    ap.add_argument(
        "--operator",
        choices=PLAN_ON,
        default="robot",
        help="where the synthetic operator plans its grasp (hand-retarget synth --operator): robot = on the default "
        "hand | human = on its own hand, fingertips on the surface (default robot)",
    )
    ap.add_argument("--out", type=Path, default=Path("bench/out/live_grasp"), help="bags and results.json")
    ap.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="offline replays at once (1 = in-process, default; N > 1 = a local Ray instance of N CPUs); the live "
        "runs are one at a time",
    )
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run the offline replays on this Ray cluster")
    ap.add_argument(
        "--retarget-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a retarget_node parameter over the shipped YAML for the live runs (repeatable; VALUE parsed as YAML, "
        "e.g. w_smooth=0.1); the offline column applies the optimiser's among them over replay's defaults (the "
        "live budget's, e.g. budget_ms, stay live only)",
    )
    a = ap.parse_args()
    try:
        find_config(a.hand)
    except FileNotFoundError as e:
        ap.error(f"--hand: {e}")
    extra = {}
    for item in a.retarget_param:
        name, sep, value = item.partition("=")
        if not sep or not name:
            ap.error(f"--retarget-param wants NAME=VALUE, got {item!r}")
        extra[name] = yaml.safe_load(value)  # teleop's launcher gives an int a float where the YAML holds one
    err = check_parameters(extra)
    if err:
        ap.error(f"--retarget-param: {err}")
    rows = []
    jobs = [
        (str(n), m, s, r)
        for n in a.noises
        for m in a.methods
        for s in range(a.seeds)
        for r in range(1 if m == "ik" else a.runs)
    ]
    bags = [bench_common.bag_path(a.out, noise, seed, a.operator) for noise, _, seed, _ in jobs]
    for bag, (noise, _, seed, _) in zip(bags, jobs, strict=True):
        bench_common.make_bag(bag, seed, RATE_HZ, noise=noise, plan_on=a.operator)
    # the offline column first, all at once (the live runs below want the machine to themselves)
    tasks = [
        offline_task(i, bag, method, run, a.hand, extra) for i, (bag, (_, method, _, run)) in enumerate(zip(bags, jobs))
    ]
    offline = offline_all(tasks, RunConfig(workers=a.jobs, address=a.ray))
    for (noise, method, seed, run), bag, off in tqdm(list(zip(jobs, bags, offline, strict=True)), desc="live"):
        row = dict(
            noise=noise, method=method, seed=seed, run=run, hand=a.hand, operator=a.operator, offline=off, live={}
        )
        for cpus in a.cpus:
            params = {"retarget_node": {"seed": run, **extra}}
            row["live"][cpus] = run_live(
                TeleopOptions(bag=str(bag), method=method, hand=a.hand, status="off", params=params, cpus=cpus)
            )
        rows.append(row)
    where = ", ".join("whole machine" if c == 0 else f"{c} CPU{'s' if c > 1 else ''}" for c in a.cpus)
    print(
        f"\n## Live grasps under noise: seeds 0..{a.seeds - 1}, Hybrid x {a.runs} runs, skeletons at {RATE_HZ:g} Hz; "
        f"live on: {where}; hand {Path(a.hand).stem}, operator planned on the {a.operator}\n"
    )
    cols = ["noise", "method", "offline lifting ratio", "offline success"]
    for c in a.cpus:
        tag = "all" if c == 0 else f"{c} cpu"
        cols += [f"live lifting ({tag})", f"live success ({tag})"]
        cols += [f"actions/skeletons ({tag})", f"frame p95 ms ({tag})"]
    print(table_header(cols))
    for noise in dict.fromkeys(r["noise"] for r in rows):
        for method in a.methods:
            rs = [r for r in rows if r["noise"] == noise and r["method"] == method]
            off = [r["offline"]["lifting_ratio"] for r in rs]
            cells = [noise, method, mean_sem(off), f"{100 * np.mean([r['offline']['success'] for r in rs]):.0f} %"]
            for c in a.cpus:
                lv = [r["live"][c] for r in rs]
                share = [x["actions_rate_hz"] / RATE_HZ for x in lv if x.get("actions_rate_hz")]
                lat = [x["frame_latency_p95_ms"] for x in lv if x.get("frame_latency_p95_ms")]
                cells += [
                    mean_sem([x.get("lifting_ratio", 0.0) for x in lv]),
                    f"{100 * np.mean([bool(x.get('success')) for x in lv]):.0f} %",
                    f"{np.median(share):.2f}" if share else "-",
                    f"{np.median(lat):.1f}" if lat else "-",
                ]
            print("| " + " | ".join(cells) + " |")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "results.json").write_text(json.dumps(rows, indent=1, default=str))
    print(f"\nresults: {a.out / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
