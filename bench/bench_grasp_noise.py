"""Grasp success under every skeleton noise model: IK vs Hybrid PSO (the paper's settings) vs Hybrid with
this project's defaults, offline (``hand-retarget replay``'s core), on unselected synthetic operators.

Rows: per robot hand of ``--hands`` (first column, the YAML's file stem; default the default hand), the clean
skeleton (``none``), each ``--noise`` model of docs/noise_models.md at its defaults, and optionally ``depth+HPE``
(every frame rendered by the synthetic depth camera and estimated by the shipped network).  The operator's bags
are the same for every hand (the default operator, ``bench_common.make_bag``); only the replay's hand changes.
Columns: lifting ratio mean ± s.e.m. over seeds × PSO seeds, and success.  Then the spread across PSO seeds on
one trajectory (the std of the lifting ratio over PSO seeds, averaged over trajectories) and the ratio of
each Hybrid to IK.  Writes JSON under --out; bags are cached there.

The paper's settings (``paper``): Algorithm 1 with the paper's 25 x 50 swarm and the additions of
docs/retargeting.md "Grasps under noise" switched off (no held-object carrying, no physics check); the
default until issue 10.  ``no disturbance term``: the shipped defaults with ``verify_disturb=0`` (the physics
check ranks by E alone; the defaults before the term).  ``0.1 s check``: the shipped defaults with the authors'
0.1 s particle horizon for the physics check (the default before 0.15 s).  ``defaults``: RetargetConfig() as
shipped (what config/retarget_node.yaml and ``replay`` use).

Usage: .venv/bin/python bench/bench_grasp_noise.py [--seeds 10] [--pso-seeds 2] [--noises none hpe ...]
           [--hands hands/shadow_right.yaml hands/adroit_right.yaml]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from bench_common import HAND, mean_sem, table_header  # noqa: E402
from hand_pose_estimator.noise_registry import NOISE_NAMES, noise_arg  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import PLAN_ON  # noqa: E402
from hand_retarget_ros.batch.runner import RunConfig, failed_result, map_tasks  # noqa: E402
from hand_retarget_ros.batch.tasks import ReplayTask, run_replay_task  # noqa: E402
from hand_retarget_ros.config import find_config, load_scene  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions  # noqa: E402
from hand_retarget_ros.method.pso import PSOConfig  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig  # noqa: E402

DEPTH = "depth+HPE"


def configs() -> dict[str, RetargetConfig]:
    """The compared methods (PSO seed set per run)."""
    new = RetargetConfig()
    paper = RetargetConfig(carry_held=False, verify_horizon=0.0, pso=PSOConfig())  # Algorithm 1, 25 x 50
    return {
        "IK": RetargetConfig(method="ik"),
        "Hybrid, paper": paper,
        "Hybrid, no disturbance term": RetargetConfig(verify_disturb=0.0),
        "Hybrid, 0.1 s check": RetargetConfig(verify_horizon=0.1),
        "Hybrid, defaults": new,
    }


def make_bag(job: tuple) -> Path:
    out, kind, seed, rate, plan_on = job
    path = bench_common.bag_path(out, kind, seed, plan_on)
    if kind == DEPTH:
        return bench_common.make_bag(path, seed, rate, depth_hpe=True, plan_on=plan_on)
    return bench_common.make_bag(path, seed, rate, noise=kind, plan_on=plan_on)


def hand_name(hand: str) -> str:
    """A hand's table label: its YAML's file stem (``hands/shadow_right.yaml`` -> ``shadow_right``)."""
    return Path(hand).stem


def ratio(x: float, base: float) -> str:
    return "-" if base == 0 else f"{x / base:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="operator seeds 0..N-1, unselected (default 10)")
    ap.add_argument("--pso-seeds", type=int, default=2, help="PSO seeds per Hybrid run (default 2)")
    ap.add_argument(
        "--noises",
        nargs="+",
        type=noise_arg,
        default=list(NOISE_NAMES),
        help=f"noise specs, each a row (default every model: {' '.join(NOISE_NAMES)})",
    )
    ap.add_argument("--depth-hpe", action="store_true", help="add the depth camera + shipped HPE row (~4 s/seed)")
    ap.add_argument(
        "--methods",
        nargs="+",
        default=None,
        help="Hybrid columns to run, by name, IK always (default all: 'Hybrid, paper' "
        "'Hybrid, no disturbance term' 'Hybrid, 0.1 s check' 'Hybrid, defaults')",
    )
    ap.add_argument(
        "--hands",
        nargs="+",
        metavar="YAML",
        default=[HAND],
        help="robot hands to replay onto, each a hand-mapping YAML (relative to config/ or a path), each a block "
        "of rows labelled by the file's stem; the operator's bags are the same for every hand "
        f"(default: {HAND}, the default hand)",
    )
    ap.add_argument(
        "--operator",
        choices=PLAN_ON,
        default="robot",
        help="where the synthetic operator plans its grasp (hand-retarget synth --operator): robot = on the "
        "default hand, played on human bone lengths (its fingertips reach 9-18 mm into the object) | human = on "
        "its own hand, fingertips on the surface (default robot)",
    )
    ap.add_argument("--rate", type=float, default=60.0, help="skeleton rate in Hz (default 60, the live skeleton's)")
    ap.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="replays at once (hand_retarget_ros.batch: 1 = in-process, N > 1 = a local Ray instance of N CPUs) "
        "and bag-making processes (default 2)",
    )
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run the replays on this Ray cluster instead")
    ap.add_argument("--out", type=Path, default=Path("bench/out/grasp_noise"), help="bags and results.json go here")
    a = ap.parse_args()
    kinds = [str(n) for n in a.noises] + ([DEPTH] if a.depth_hpe else [])
    for h in a.hands:
        try:
            find_config(h)
        except FileNotFoundError as e:
            ap.error(f"--hands: {e}")
    hands = {hand_name(h): h for h in a.hands}  # label -> YAML
    if len(hands) != len(a.hands):
        ap.error(f"--hands: two YAMLs share a file stem ({a.hands}); the tables label hands by it")
    seeds = list(range(a.seeds))
    cfgs = configs()
    if a.methods:
        unknown = set(a.methods) - set(cfgs)
        if unknown:
            ap.error(f"unknown --methods {sorted(unknown)}; choose from {list(cfgs)}")
        cfgs = {n: c for n, c in cfgs.items() if n in a.methods or n == "IK"}  # IK: the ratios' reference
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        bag_jobs = [(a.out, k, s, a.rate, a.operator) for k in kinds for s in seeds]
        bags = dict(
            zip(
                [(k, s) for _, k, s, _, _ in bag_jobs],
                tqdm(pool.map(make_bag, bag_jobs), total=len(bag_jobs), desc="bags"),
            )
        )
    setup = load_scene()
    keys, tasks = [], []
    for h, hand in hands.items():
        for k in kinds:
            for s in seeds:
                for name, cfg in cfgs.items():
                    for p in range(1 if cfg.method == "ik" else a.pso_seeds):
                        c = replace(cfg, pso=replace(cfg.pso, seed=p))
                        opts = ReplayOptions(
                            hand=hand, scene=setup.scene, camera=setup.camera, retarget=c, progress=False
                        )
                        bag = bags[k, s].absolute()
                        keys.append((h, k, name, s, p))
                        tasks.append(ReplayTask(len(tasks), str(bag), bag.stem, f"{h} | {name} | pso {p}", opts))
    res: dict[tuple, dict] = {}
    run = RunConfig(workers=a.jobs, address=a.ray)  # the batch runner: in-process, local Ray, or a cluster
    for i, r in map_tasks(run_replay_task, tasks, run, failed_result, desc="replays"):
        if r.error:
            raise SystemExit(f"{keys[i]}: {r.error}")
        res[keys[i]] = {**r.metrics, "wall_s": r.wall_s}
    wall = time.perf_counter() - t0
    names = list(cfgs)
    print(
        f"\n## Grasps under skeleton noise: seeds 0..{a.seeds - 1}, {a.pso_seeds} PSO seeds, {a.rate:g} Hz, "
        f"offline, hands {', '.join(hands)}, operator planned on the {a.operator} ({wall:.0f} s)\n"
    )
    print(table_header(["hand", "input"] + [f"{n}: lifting ratio" for n in names] + [f"{n}: success" for n in names]))
    summary: dict = {}
    for h in hands:
        for k in kinds:
            cells_lr, cells_sc = [], []
            for n in names:
                ms = [m for (hh, kk, nn, _, _), m in res.items() if (hh, kk, nn) == (h, k, n)]
                lr = [m["lifting_ratio"] for m in ms]
                sc = float(np.mean([m["success"] for m in ms]))
                # spread across PSO seeds on one trajectory, averaged over trajectories
                per_traj = [
                    [m["lifting_ratio"] for (hh, kk, nn, s, _), m in res.items() if (hh, kk, nn, s) == (h, k, n, t)]
                    for t in seeds
                ]
                spread = float(np.mean([np.std(x) for x in per_traj])) if a.pso_seeds > 1 else 0.0
                summary[f"{h} | {k} | {n}"] = {
                    "hand": h,
                    "lifting_ratio": float(np.mean(lr)),
                    "sem": float(np.std(lr) / np.sqrt(len(lr))),
                    "success": sc,
                    "seed_spread": spread,
                    "runs": len(ms),
                    "fps": float(np.mean([m["fps"] for m in ms])),
                }
                cells_lr.append(mean_sem(lr))
                cells_sc.append(f"{100 * sc:.0f} %")
            print(f"| {h} | {k} | " + " | ".join(cells_lr + cells_sc) + " |")
    hybrids = [n for n in names if n != "IK"]
    short = [n.removeprefix("Hybrid, ") for n in hybrids]
    print(
        "\n"
        + table_header(
            ["hand", "input"]
            + [f"{n} ÷ IK" for n in short]
            + [f"PSO-seed spread: {n}" for n in short]
            + [f"fps: {n}" for n in short]
        )
    )
    for h in hands:
        for k in kinds:
            ik = summary[f"{h} | {k} | IK"]["lifting_ratio"]
            rows = [summary[f"{h} | {k} | {n}"] for n in hybrids]
            cells = [ratio(r["lifting_ratio"], ik) for r in rows]
            cells += [f"{r['seed_spread']:.3f}" for r in rows] + [f"{r['fps']:.0f}" for r in rows]
            print(f"| {h} | {k} | " + " | ".join(cells) + " |")
    a.out.mkdir(parents=True, exist_ok=True)
    out = {
        "summary": summary,
        "runs": [
            {**m, "hand": h, "input": k, "method": n, "seed": s, "pso_seed": p} for (h, k, n, s, p), m in res.items()
        ],
        "hands": hands,
        "configs": {n: asdict(c) for n, c in cfgs.items()},
        "seeds": a.seeds,
        "pso_seeds": a.pso_seeds,
        "rate_hz": a.rate,
        "operator": a.operator,
    }
    (a.out / "results.json").write_text(json.dumps(out, indent=1, default=lambda x: np.asarray(x).tolist()))
    print(f"\nresults: {a.out / 'results.json'}")


if __name__ == "__main__":
    main()
