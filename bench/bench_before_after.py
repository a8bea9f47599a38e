#!/usr/bin/env python3
"""Run benchmarks on an earlier commit and on this checkout in one run, interleaved, and print the ratios.

A refactor must not cost speed or accuracy: this checks out ``--base`` (a git revision) in a temporary
worktree beside this checkout and runs each chosen bench script from both trees, alternately
(base, this, base, this, ... ``--repeats`` times) so that both see the same machine load. Each script
writes its JSON (``--out``); the table shows the median over repeats of each tracked number and the
ratio this / base (< 1 is faster for times, > 1 is faster for rates).

Each tree runs with its own ``src/`` first on ``PYTHONPATH`` and its own ``config/``, so the base runs
its own code even where the venv's editable install points at this checkout.

``experiment`` (a short bench_experiment.py run) and ``closed_loop`` (a short bench_closed_loop.py run), both
seeded and deterministic, run once per tree; its lifting ratios
come with their standard error over trajectories x PSO seeds, the error bar to compare the two trees by.

Usage: .venv/bin/python bench/bench_before_after.py --base HEAD~5 [--benches ik pso experiment] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[1]

#: per bench: the script's small-run arguments, and how to read the tracked numbers from its JSON
BENCH_ARGS = {
    "ik": ["--frames", "300", "--no-peer"],
    "pso": [
        "--frames",
        "10",
        "--physics-frames",
        "1",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--modes",
        "kinematic",
        "physics-frame",
        "--no-gil-check",
    ],
    # a short Fig. 5 run: the first 4 seeds, IK vs Hybrid 25x50 (2 PSO seeds), no physics row
    "experiment": [
        "--trajectories",
        "4",
        "--all-seeds",
        "--configs",
        "25x50",
        "--w-tasks",
        "0.8",
        "--pso-seeds",
        "2",
        "--physics-row",
        "0",
        "--jobs",
        "2",
    ],
    # the first 3 operators through the depth camera + HPE and with the noise model, replayed offline
    "closed_loop": ["--seeds", "3", "--pso-seeds", "1", "--jobs", "2"],
    # the synthetic depth camera's render and sensor noise model, one core
    "camera": ["--frames", "100"],
}
#: benches whose numbers are deterministic (fixed seeds): run once per tree, whatever --repeats says
DETERMINISTIC = {"experiment", "closed_loop"}


def metrics_ik(d: dict) -> dict[str, float]:
    out = {}
    for part in ("a", "b"):
        for r in d[part]:
            out[f"{r['method']}: ms/frame"] = r["ms_median"]
            out[f"{r['method']}: tip err mm"] = r["tip_err_mm"]
    return out


def metrics_pso(d: dict) -> dict[str, float]:
    out = {}
    for r in d["rows"]:
        lab = r["mode"] if r["mode"] == "kinematic" else f"{r['mode']} {r['horizon_s']:.3g} s"
        out[f"Hybrid PSO {lab}, {r['threads']} thr: ms/frame"] = r["pso_s"]["median"] * 1e3
        out[f"Hybrid PSO {lab}, {r['threads']} thr: evals/frame"] = r["evals_per_frame"]
    for g in d["gated"]:
        out[f"gated {g['mode']} closed loop: frames/s"] = g["fps"]
        out[f"gated {g['mode']} closed loop: lift cm"] = g["lifted_m"] * 100
    return out


def metrics_experiment(d: dict) -> dict[str, float]:
    out = {}
    for name, r in d["rows"].items():
        out[f"{name}: lifting ratio"] = r["lifting_ratio"]
        out[f"{name}: lifting ratio s.e.m."] = r["lifting_ratio_sem"]
        out[f"{name}: success"] = r["success"]
    return out


def metrics_closed_loop(d: dict) -> dict[str, float]:
    out = {}
    for key, runs in d["replay"].items():  # "stream | method" -> one dict per (seed, PSO seed)
        lr = [r["lifting_ratio"] for r in runs]
        out[f"{key}: lifting ratio"] = float(np.mean(lr))
        out[f"{key}: lifting ratio s.e.m."] = float(np.std(lr) / np.sqrt(len(lr)))
        out[f"{key}: success"] = float(np.mean([bool(r["success"]) for r in runs]))
    return out


def metrics_camera(d: dict) -> dict[str, float]:
    return {
        "clean render: ms/frame": d["render_ms"]["median"],
        "DepthNoise.apply: ms/frame": d["noise_ms"]["median"],
        "noise: dropped share": d["dropped_share"],
        "noise: kept error std mm": d["kept_error_std_mm"],
    }


READERS = {
    "ik": metrics_ik,
    "pso": metrics_pso,
    "experiment": metrics_experiment,
    "closed_loop": metrics_closed_loop,
    "camera": metrics_camera,
}


def tree_args(bench: str) -> list[str]:
    """Arguments that must point at this checkout's surroundings, not the temporary tree's."""
    if bench == "ik":  # the peer hands sit beside the checkout (bench_ik's default is relative to its tree)
        return ["--peer-dir", str(REPO.parent / "shared" / "peers" / "dex-urdf" / "robots" / "hands")]
    return []


def run_one(tree: Path, bench: str, extra: list[str], out: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    script = tree / "bench" / f"bench_{bench}.py"
    if not script.exists():  # a bench newer than the base: this checkout's script, run on the base's src/
        script = REPO / "bench" / f"bench_{bench}.py"
    cmd = [sys.executable, str(script), *BENCH_ARGS[bench], *extra, "--out", str(out)]
    p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}")
    result = out / "results.json" if out.is_dir() else out  # bench_experiment's / bench_closed_loop's --out: a folder
    return READERS[bench](json.loads(result.read_text()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__
    )
    ap.add_argument("--base", required=True, help="git revision to compare against (e.g. a commit hash, HEAD~3)")
    ap.add_argument(
        "--benches",
        nargs="+",
        choices=sorted(BENCH_ARGS),
        default=sorted(BENCH_ARGS),
        help="which bench/bench_<name>.py scripts to run (default: all of them)",
    )
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs per tree and bench (default 2)")
    ap.add_argument("--out", default=str(REPO / "bench" / "out" / "before_after.json"), help="JSON results file")
    args = ap.parse_args(argv)

    base_rev = subprocess.run(
        ["git", "rev-parse", "--short", args.base], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()
    head_rev = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    results: dict[str, dict[str, dict[str, list[float]]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_base_") as tmp:
        base_tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(base_tree), base_rev], cwd=REPO, check=True)
        try:
            trees = {"base": base_tree, "this": REPO}
            jobs = [
                (b, r, side)
                for b in args.benches
                for r in range(1 if b in DETERMINISTIC else args.repeats)
                for side in ("base", "this")
            ]
            for bench, rep, side in tqdm(jobs, desc="bench runs", unit="run"):
                out = Path(tmp) / (f"{bench}_{side}_{rep}" if bench in DETERMINISTIC else f"{bench}_{side}_{rep}.json")
                vals = run_one(trees[side], bench, tree_args(bench), out)
                for k, v in vals.items():
                    results.setdefault(bench, {}).setdefault(k, {}).setdefault(side, []).append(v)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=REPO, check=False)

    timed = [b for b in args.benches if b not in DETERMINISTIC]
    print(
        f"\nbase {base_rev} vs this checkout {head_rev}{' + uncommitted changes' if dirty else ''}"
        + (f"; {', '.join(timed)}: median of {args.repeats} alternating runs each" if timed else "")
        + (
            f"; {', '.join(sorted(set(args.benches) & DETERMINISTIC))}: one run each (deterministic)"
            if set(args.benches) & DETERMINISTIC
            else ""
        )
    )
    w = max(len(k) for b in results.values() for k in b)
    print(f"{'bench':<6} {'quantity':<{w}} {'base':>10} {'this':>10} {'this/base':>10}")
    table = []
    for bench, qs in results.items():
        for k, sides in qs.items():
            if set(sides) != {"base", "this"}:
                print(f"{bench:<6} {k:<{w}} only in {', '.join(sides)}")
                continue
            b, t = float(np.median(sides["base"])), float(np.median(sides["this"]))
            ratio = t / b if b else float("nan")
            table.append({"bench": bench, "quantity": k, "base": b, "this": t, "ratio": ratio})
            print(f"{bench:<6} {k:<{w}} {b:10.3f} {t:10.3f} {ratio:9.3f}x")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {"base": base_rev, "this": head_rev, "dirty": bool(dirty), "repeats": args.repeats, "rows": table}, indent=1
        )
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
