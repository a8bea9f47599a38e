"""The batch runner on this machine: tasks/s of the same replay tasks in-process, with ``--workers 2`` (a local Ray
instance started for the run) and on a 2-CPU Ray head on loopback, as ratios to in-process in one run; what Ray
adds per task (empty tasks on the connected cluster) and to start; and from these, the wall time of a 500-bag x
3-setting sweep on 1, 8 and 64 nodes of 16 cores.

Every mode runs the same tasks (``--bags`` cached synthetic operators, ``bench_common.make_bag``, through
``replay`` with the flags below, no output bags) and must give the in-process results exactly: the table says so.

The projection: ``start + ceil(tasks / cores) x (t_task + overhead)``, with t_task the in-process seconds per task
(one core of this machine), overhead Ray's per-task cost measured here, start the cluster run's wall time beyond
its tasks (connect, start the workers, import). It assumes the nodes' cores are as fast as these and the bags are
on shared storage; it leaves out the bags' transfer.

Usage: .venv/bin/python bench/bench_batch.py [--bags 8] [--method hybrid] [--eval kinematic] [--swarm 8] [--iters 5]
           [--noops 200] [--out bench/out/batch]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import ray  # noqa: E402

import bench_common  # noqa: E402
from hand_retarget_ros.batch.cluster import LoopbackCluster  # noqa: E402
from hand_retarget_ros.batch.grid import Setting  # noqa: E402
from hand_retarget_ros.batch.runner import RunConfig, map_tasks, noop, run_replays  # noqa: E402
from hand_retarget_ros.batch.tasks import plan_replays  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions  # noqa: E402
from hand_retarget_ros.method.replay_flags import replay_config  # noqa: E402

SWEEP_TASKS = 500 * 3
NODES = (1, 8, 64)
CORES_PER_NODE = 16


def rows_of(res) -> list[tuple]:
    return [(r.bag, r.setting, r.error, {k: v for k, v in r.metrics.items() if k != "fps"}) for r in res.results]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bags", type=int, default=8, help="synthetic operators (seeds 0..N-1), one task each")
    ap.add_argument("--method", default="hybrid", help="replay --method of every task")
    ap.add_argument("--eval", default="kinematic", help="replay --eval of every task")
    ap.add_argument("--swarm", type=int, default=8, help="replay --swarm")
    ap.add_argument("--iters", type=int, default=5, help="replay --iters")
    ap.add_argument("--noops", type=int, default=200, help="empty tasks for Ray's per-task overhead")
    ap.add_argument("--out", type=Path, default=Path("bench/out/batch"), help="bag cache and the JSON result")
    a = ap.parse_args()

    bags = [bench_common.make_bag(a.out / "bags" / f"op{s}.mcap", s) for s in range(a.bags)]
    # one rollout thread: a task is one core's work (the default, one per CPU, would make in-process use both cores)
    p = {"method": a.method, "eval_mode": a.eval, "swarm": a.swarm, "iterations": a.iters, "threads": 1}
    cfg = replay_config(p)
    setup = load_scene()
    settings = [Setting("", cfg)]
    opts = ReplayOptions(scene=setup.scene, camera=setup.camera, retarget=cfg, progress=False)
    tasks = plan_replays(bags, settings, opts, None)

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    base = run_replays(tasks, settings, RunConfig(progress=False))
    timings["in-process"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    local = run_replays(tasks, settings, RunConfig(workers=2, progress=False))
    timings["--workers 2 (local Ray)"] = time.perf_counter() - t0
    with LoopbackCluster(cpus=2) as head:
        t0 = time.perf_counter()
        on_cluster = run_replays(tasks, settings, RunConfig(address=head.address, progress=False))
        timings["2-CPU loopback cluster"] = time.perf_counter() - t0
        ray.init(address=head.address, log_to_driver=False, include_dashboard=False)
        try:
            remote = RunConfig(address=head.address, progress=False)
            list(map_tasks(noop, list(range(4)), remote, lambda _t, m: m))  # workers up
            t0 = time.perf_counter()
            list(map_tasks(noop, list(range(a.noops)), remote, lambda _t, m: m))
            noop_s = (time.perf_counter() - t0) / a.noops
        finally:
            ray.shutdown()
    equal = rows_of(local) == rows_of(base) == rows_of(on_cluster)
    n = len(tasks)
    t_task = timings["in-process"] / n
    start = max(0.0, timings["2-CPU loopback cluster"] - math.ceil(n / 2) * t_task)

    print(
        f"{n} tasks: {a.bags} bags x replay --method {a.method} --eval {a.eval} --swarm {a.swarm} --iters {a.iters} "
        f"--threads 1; "
        f"results equal to in-process in every mode: {'yes' if equal else 'NO'}"
    )
    print(bench_common.table_header(["mode", "wall s", "tasks/s", "ratio to in-process"]))
    for mode, wall in timings.items():
        print(f"| {mode} | {wall:.1f} | {n / wall:.2f} | {timings['in-process'] / wall:.2f} |")
    print()
    print(
        f"per task in-process: {t_task:.2f} s; Ray's overhead per empty task on the connected cluster: "
        f"{noop_s * 1e3:.1f} ms (wall, 2 CPUs); cluster run beyond its tasks (connect, workers, imports): {start:.1f} s"
    )
    print()
    print(f"projected {SWEEP_TASKS}-task sweep (500 bags x 3 settings) of these tasks:")
    print(bench_common.table_header(["nodes x 16 cores", "cores", "tasks per core", "wall"]))
    proj = {}
    for nodes in NODES:
        cores = nodes * CORES_PER_NODE
        per_core = math.ceil(SWEEP_TASKS / cores)
        wall = start + per_core * (t_task + noop_s)
        proj[nodes] = wall
        print(f"| {nodes} | {cores} | {per_core} | {wall / 60:.1f} min ({wall:.0f} s) |")
    serial = SWEEP_TASKS * t_task
    print(f"(one core of this machine, in-process: {serial / 60:.1f} min)")
    a.out.mkdir(parents=True, exist_ok=True)
    doc = {
        "tasks": n,
        "timings_s": timings,
        "per_task_s": t_task,
        "ray_overhead_per_task_s": noop_s,
        "cluster_start_s": start,
        "projection_s": proj,
        "equal": equal,
    }
    (a.out / "bench_batch.json").write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
