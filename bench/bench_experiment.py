"""The paper's experiment (§6.2, Fig. 5) on seeded synthetic operators with a skeleton noise model (`--noise`,
default `hpe`; docs/noise_models.md).

Left: lifting ratio of IK vs Hybrid PSO at swarm x iterations in {5x5, 25x25, 25x50, 100x100}.
Right: trajectory success vs ω_task in {0, 0.2, 0.5, 0.8, 1} (ω_pose = 1 - ω_task) at --wtask-size (default 25x50).
As in the paper, the trajectories are ones where IK mostly fails: by default the first N seeds whose
IK replay is not successful (``--all-seeds`` takes the first N seeds whatever IK does).
Prints markdown tables and writes PNG plots + JSON under --out.
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from bench_common import HAND, table_header  # noqa: E402
from hand_pose_estimator.noise_registry import NOISE_NAMES, noise_arg  # noqa: E402
from hand_retarget_ros.batch.runner import RunConfig, failed_result, map_tasks  # noqa: E402
from hand_retarget_ros.batch.tasks import ReplayTask, TaskResult, run_replay_task  # noqa: E402
from hand_retarget_ros.episodes.replay import ReplayOptions  # noqa: E402
from hand_retarget_ros.method.pso import PSOConfig  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig  # noqa: E402
from hand_retarget_ros.model.energies import EnergyWeights  # noqa: E402


def make_bag(seed: int, out: Path, noise: str = "hpe") -> Path:
    return bench_common.make_bag(bench_common.bag_path(out, noise, seed), seed, noise=noise)


def replay_task(i: int, job: tuple) -> ReplayTask:
    """A job as a batch-runner task (hand_retarget_ros.batch): its bag under its RetargetConfig."""
    key, bag, method, swarm, iters, w_task, eval_mode, horizon, extra = job
    pso_seed = key[-1] if isinstance(key, tuple) else 0  # keys end with the PSO seed
    w = EnergyWeights(w_task=w_task, w_pose=1.0 - w_task)
    rc = RetargetConfig(
        method=method,
        eval_mode=eval_mode,
        horizon=horizon,
        weights=w,
        grip_offset=extra.get("grip_offset"),
        pso=PSOConfig(swarm=swarm, iterations=iters, seed=pso_seed),
    )
    bag = Path(bag).absolute()
    return ReplayTask(i, str(bag), bag.stem, str(key), ReplayOptions(hand=HAND, retarget=rc, progress=False))


def metrics_of(r: TaskResult, key) -> dict:
    if r.error:
        raise SystemExit(f"{key}: {r.error}")
    return {**r.metrics, "wall_s": r.wall_s}


def run_one(job: tuple) -> tuple:
    return job[0], metrics_of(run_replay_task(replay_task(0, job)), job[0])


def summarize(ms: list[dict]) -> dict:
    return {
        "lifting_ratio": float(np.mean([m["lifting_ratio"] for m in ms])),
        "lifting_ratio_std": float(np.std([m["lifting_ratio"] for m in ms])),
        "lifting_ratio_sem": float(np.std([m["lifting_ratio"] for m in ms]) / np.sqrt(len(ms))),
        "mean_pso_iterations": float(np.mean([m["mean_pso_iterations"] for m in ms])),
        "success": float(np.mean([m["success"] for m in ms])),
        "fps": float(np.mean([m["fps"] for m in ms])),
        "n": len(ms),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectories", type=int, default=10, help="number of trajectories (default 10, the paper's)")
    ap.add_argument(
        "--all-seeds",
        action="store_true",
        help="use seeds 0..N-1 instead of the first N seeds on which IK fails (the paper's selection)",
    )
    ap.add_argument("--max-seed", type=int, default=60, help="how many seeds to scan for IK failures")
    ap.add_argument("--configs", default="5x5,25x25,25x50,100x100", help="swarm x iterations list for Fig. 5 left")
    ap.add_argument("--w-tasks", default="0,0.2,0.5,0.8,1", help="ω_task values for Fig. 5 right")
    ap.add_argument(
        "--wtask-size",
        default="25x50",
        help="swarm x iterations of the ω_task sweep (default 25x50, the paper's; 15x20 = the shipped defaults)",
    )
    ap.add_argument(
        "--eval",
        choices=["kinematic", "physics"],
        default="kinematic",
        help="particle evaluation mode (physics is ~20-50x slower)",
    )
    ap.add_argument("--horizon", type=float, default=1 / 60, help="physics horizon in s (the authors' 0.1 is slowest)")
    ap.add_argument(
        "--grip-offset",
        type=float,
        default=0.012,
        help="also run 25x50 with this E_task penetration optimum in m, next to the default (the "
        "authors' 4 mm); default 0.012: a deeper kinematic target that squeezes harder",
    )
    ap.add_argument(
        "--pso-seeds",
        type=int,
        default=3,
        help="PSO seeds per trajectory (results vary a lot between seeds; means are over all runs)",
    )
    ap.add_argument(
        "--physics-row",
        type=float,
        default=1 / 60,
        metavar="HORIZON",
        help="with --eval kinematic, also run Hybrid 25x50 in physics mode with this horizon (s) on the "
        "same trajectories, one PSO seed (0 = skip; physics is ~20x slower)",
    )
    ap.add_argument(
        "--noise",
        type=noise_arg,
        default="hpe",
        help=f"skeleton noise model of the operators, NAME or NAME:key=value,... ({', '.join(NOISE_NAMES)}; "
        "docs/noise_models.md; default hpe)",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="worker processes for the IK scan; replays at once for the Hybrid runs (1 = in-process, N > 1 = a "
        "local Ray instance of N CPUs)",
    )
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run the Hybrid runs on this Ray cluster")
    ap.add_argument("--out", default="bench/out/experiment", help="output folder for bags, JSON and plots")
    a = ap.parse_args()
    out = Path(a.out)
    (out / "bags").mkdir(parents=True, exist_ok=True)
    configs = [tuple(int(v) for v in c.split("x")) for c in a.configs.split(",")]
    w_tasks = [float(v) for v in a.w_tasks.split(",")]
    wsw, wit = (int(v) for v in a.wtask_size.split("x"))

    with ProcessPoolExecutor(a.jobs) as pool:
        # 1. trajectories and their IK baseline
        seeds, ik = [], {}
        scan = range(a.trajectories) if a.all_seeds else range(a.max_seed)
        bar = tqdm(total=a.trajectories, desc="selecting trajectories", unit="traj")
        for chunk in np.array_split(np.array(list(scan)), max(1, len(scan) // (2 * a.jobs))):
            bags = list(pool.map(make_bag, [int(s) for s in chunk], [out] * len(chunk), [a.noise] * len(chunk)))
            jobs = [(int(s), b, "ik", 1, 0, 0.8, "kinematic", a.horizon, {}) for s, b in zip(chunk, bags)]
            for s, m in pool.map(run_one, jobs):
                if len(seeds) < a.trajectories and (a.all_seeds or not m["success"]):
                    seeds.append(s)
                    ik[s] = m
                    bar.update()
            if len(seeds) >= a.trajectories:
                break
        bar.close()
        bags = {s: bench_common.bag_path(out, a.noise, s) for s in seeds}
        # 2. hybrid runs, each trajectory with --pso-seeds PSO seeds
        jobs = []
        runs = [(s, r) for s in seeds for r in range(a.pso_seeds)]
        for sw, it in configs:
            jobs += [(("size", sw, it, s, r), bags[s], "hybrid", sw, it, 0.8, a.eval, a.horizon, {}) for s, r in runs]
        for wt in w_tasks:
            if wt != 0.8:
                jobs += [(("wtask", wt, s, r), bags[s], "hybrid", wsw, wit, wt, a.eval, a.horizon, {}) for s, r in runs]
        if a.grip_offset is not None:
            jobs += [
                (("grip", s, r), bags[s], "hybrid", 25, 50, 0.8, a.eval, a.horizon, {"grip_offset": a.grip_offset})
                for s, r in runs
            ]
        if a.physics_row > 0 and a.eval == "kinematic":
            jobs += [(("phys", s, 0), bags[s], "hybrid", 25, 50, 0.8, "physics", a.physics_row, {}) for s in seeds]
    # the batch runner: in-process (--jobs 1), a local Ray instance (--jobs N) or a cluster (--ray)
    res = {}
    tasks = [replay_task(i, job) for i, job in enumerate(jobs)]
    run = RunConfig(workers=a.jobs, address=a.ray)
    for i, r in map_tasks(run_replay_task, tasks, run, failed_result, desc="hybrid PSO runs"):
        res[jobs[i][0]] = metrics_of(r, jobs[i][0])

    rows = [("IK", summarize([ik[s] for s in seeds]))]
    for sw, it in configs:
        rows.append((f"Hybrid {sw}x{it}", summarize([res[("size", sw, it, s, r)] for s, r in runs])))
    if a.grip_offset is not None:
        rows.append(
            (f"Hybrid 25x50, grip {a.grip_offset * 1000:g} mm", summarize([res[("grip", s, r)] for s, r in runs]))
        )
    if a.physics_row > 0 and a.eval == "kinematic":
        rows.append(
            (
                f"Hybrid 25x50, physics {a.physics_row * 1000:.1f} ms horizon",
                summarize([res[("phys", s, 0)] for s in seeds]),
            )
        )
    ik_ratio = rows[0][1]["lifting_ratio"]
    sel = "first seeds where IK fails" if not a.all_seeds else "seeds 0..N-1"
    print(
        f"\nFig. 5 left: {len(seeds)} trajectories ({sel}: {seeds}) x {a.pso_seeds} PSO seeds, eval={a.eval}, "
        f"noise {a.noise}"
    )
    print(
        table_header(
            [
                "method",
                "runs",
                "lifting ratio (mean ± s.e.m.; std)",
                "vs IK",
                "success",
                "PSO iterations/frame",
                "frames/s",
            ]
        )
    )
    for name, r in rows:
        ratio = r["lifting_ratio"] / ik_ratio if ik_ratio > 0 else float("inf")
        print(
            f"| {name} | {r['n']} | {r['lifting_ratio']:.3f} ± {r['lifting_ratio_sem']:.3f}; "
            f"{r['lifting_ratio_std']:.3f} "
            f"| {ratio:.2f}x | {r['success']:.0%} | {r['mean_pso_iterations']:.1f} | {r['fps']:.0f} |"
        )
    wrows = []
    for wt in w_tasks:
        ms = (
            [res[("size", wsw, wit, s, r)] if wt == 0.8 else res[("wtask", wt, s, r)] for s, r in runs]
            if (wsw, wit) in configs or wt != 0.8
            else None
        )
        if ms:
            wrows.append((wt, summarize(ms)))
    print(
        f"\nFig. 5 right: success vs ω_task ({wsw}x{wit}, ω_pose = 1 - ω_task); IK success {rows[0][1]['success']:.0%}"
    )
    print(table_header(["ω_task", "success", "lifting ratio"]))
    for wt, r in wrows:
        print(f"| {wt:g} | {r['success']:.0%} | {r['lifting_ratio']:.3f} |")

    import matplotlib.pyplot as plt  # heavy optional: matplotlib (only the figure needs it)

    plt.switch_backend("Agg")
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    names = [n for n, _ in rows]
    ax[0].bar(
        names,
        [r["lifting_ratio"] * 100 for _, r in rows],
        yerr=[r["lifting_ratio_sem"] * 100 for _, r in rows],
        capsize=3,
        color=["gray"] + ["tab:blue"] * (len(rows) - 1),
    )
    ax[0].set_ylabel("lifting frames in sequence of interest (%, ± s.e.m.)")
    ax[0].set_title(f"Lifting ratio, {len(seeds)} {a.noise} trajectories ({a.eval})")
    ax[0].tick_params(axis="x", rotation=30)
    ax[1].bar([f"{w:g}" for w, _ in wrows], [r["success"] * 100 for _, r in wrows], color="tab:green")
    ax[1].axhline(rows[0][1]["success"] * 100, color="gray", ls="--", label="IK")
    ax[1].set_xlabel("ω_task (ω_pose = 1 - ω_task)")
    ax[1].set_ylabel("successful trajectories (%)")
    ax[1].set_title("Success vs ω_task (25x50)")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out / "fig5.png", dpi=120)
    (out / "results.json").write_text(
        json.dumps(
            {
                "seeds": seeds,
                "eval": a.eval,
                "noise": a.noise,
                "ik": {str(s): ik[s] for s in seeds},
                "rows": {n: r for n, r in rows},
                "w_task": {str(w): r for w, r in wrows},
                "runs": {"/".join(map(str, k)): m for k, m in res.items()},
            },
            indent=1,
        )
    )
    print(f"\nwrote {out / 'fig5.png'} and {out / 'results.json'}")


if __name__ == "__main__":
    main()
