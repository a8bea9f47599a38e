"""The paper's Fig. 6: grasp success vs initial-state noise σ for the demonstrations replayed open-loop, BC only and
BC + GAIL (issue 11).

Rows:
* ``demos open-loop``: each held-out demonstration's own actions (from ``--demos``) replayed from its (noised)
  initial state, ignoring the observation; past the demonstration's end the targets are held. An upper bound on
  what memorising the demonstration gives, and how much closed-loop control matters once σ > 0.
* ``BC``: the checkpoint's ``bc_policy`` (the behavioural-cloning network, GAIL's starting point).
* ``BC + GAIL``: the checkpoint's ``policy`` (left out when the checkpoint's stage is ``bc``).

Initial conditions: the held-out demonstrations' reset states the checkpoint stores (``heldout_initial_states``,
the BC validation episodes), cycled over the episodes (episode k starts from held-out state k mod n); the
dataset's own states where the checkpoint holds none. Episode k is seeded ``seed + EVAL_SEED_OFFSET + k`` for every
row and σ, so the rows see the same noise draws (uniform, std σ, on the hand's joints in rad / m and the object's
x, y in m: :meth:`gail_policy.env.GraspEnv.perturb`). Success and lift are the environment's (final-step info).

Writes ``results.json``, ``table.md`` and ``fig6_success_vs_sigma.png`` under ``--out``.

Usage: .venv/bin/python bench/bench_policy.py [--checkpoint models/grasp_policy.pt] [--demos DATASET]
       [--episodes 100] [--sigmas 0 0.005 0.01 0.02 0.04] [--out bench/out/policy]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from bench_common import table_header  # noqa: E402
from gail_policy import ENV_ID  # noqa: E402
from gail_policy.checkpoint import load_policy  # noqa: E402
from gail_policy.demo_data import load_demos  # noqa: E402
from gail_policy.evaluate import EVAL_SEED_OFFSET, open_loop, rollout  # noqa: E402
from gail_policy.gail import make_env  # noqa: E402

SIGMAS = (0.0, 0.005, 0.01, 0.02, 0.04)
OPEN_LOOP, BC, GAIL = "demos open-loop", "BC", "BC + GAIL"


@dataclass(frozen=True)
class Cell:
    row: str
    sigma: float
    episodes: int
    successes: int
    success_rate: float
    mean_lift: float  # m, final step


def match_episodes(states: np.ndarray, dataset_states: np.ndarray) -> list[int]:
    """For each of ``states`` the dataset episode with the identical reset state."""
    out = []
    for s in states:
        hit = np.flatnonzero(np.all(dataset_states == s[None], axis=1))
        if not len(hit):
            raise SystemExit("bench_policy: a held-out initial state of the checkpoint is not in --demos")
        out.append(int(hit[0]))
    return out


def mm(lift: float) -> str:
    return "-" if np.isnan(lift) else f"{round(1000 * lift) + 0} mm"  # + 0: no "-0"


def default_demos(checkpoint: Path) -> str | None:
    """The dataset the checkpoint was trained on, from train-policy's ``<checkpoint>.json``."""
    report = checkpoint.with_suffix(".json")
    if report.is_file():
        return json.loads(report.read_text()).get("dataset", {}).get("source")
    return None


def plot(cells: list[Cell], path: Path, title: str) -> Path:
    import matplotlib  # heavy optional: matplotlib, only when the figure is written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy optional: matplotlib

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for row in dict.fromkeys(c.row for c in cells):
        pts = [(c.sigma, c.success_rate) for c in cells if c.row == row]
        ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], marker="o", label=row)
    ax.set_xlabel("initial-state noise σ (m / rad)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, default=Path("models/grasp_policy.pt"))
    ap.add_argument("--demos", default=None, help="dataset for the open-loop row (default: the checkpoint's JSON's)")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per σ and row (default 100)")
    ap.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-episode-steps", type=int, default=None, help="episode length (default: the env's)")
    ap.add_argument("--out", type=Path, default=Path("bench/out/policy"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()

    gail = load_policy(a.checkpoint, which="policy")
    bc = load_policy(a.checkpoint, which="bc_policy")
    demos_spec = a.demos or default_demos(a.checkpoint)
    demos = load_demos(demos_spec) if demos_spec else None
    held = gail.heldout_initial_states
    if held is None:
        if demos is None or demos.initial_states is None:
            raise SystemExit("bench_policy: the checkpoint has no held-out initial states; pass --demos DATASET")
        print("bench_policy: the checkpoint stores no held-out states: starting from all of --demos (seen ones)")
        held = demos.initial_states
    policies = {BC: bc} | ({GAIL: gail} if gail.meta.stage == "bc+gail" else {})
    envs = {
        name: make_env(ENV_ID, {"eps": 0.0}, None, a.max_episode_steps, **p.meta.env_kwargs, initial_states=held)
        for name, p in policies.items()
    }
    actors = {name: p.act for name, p in policies.items()}
    demo_actions: list[np.ndarray] = []
    if demos is not None and demos.initial_states is not None:
        episodes = list(demos.dataset.iterate_episodes())
        demo_actions = [np.asarray(episodes[j].actions) for j in match_episodes(held, demos.initial_states)]
        kw = {**demos.env_kwargs, "initial_states": held}
        envs = {OPEN_LOOP: make_env(ENV_ID, {"eps": 0.0}, None, a.max_episode_steps, **kw)} | envs
    else:
        print("bench_policy: no --demos dataset: the open-loop row is left out")

    cells: list[Cell] = []
    bar = tqdm(total=len(envs) * len(a.sigmas) * a.episodes, desc="bench_policy", unit="episode")
    for row, env in envs.items():
        for sigma in a.sigmas:
            succ, lifts = [], []
            for k in range(a.episodes):
                i = k % len(held)
                act = open_loop(env, demo_actions[i]) if row == OPEN_LOOP else actors[row]
                r = rollout(env, act, a.seed + EVAL_SEED_OFFSET + k, {"demo": i, "sigma": sigma})
                succ.append(bool(r.success))
                lifts.append(r.lift if r.lift is not None else float("nan"))
                bar.update(1)
            cells.append(Cell(row, sigma, a.episodes, sum(succ), float(np.mean(succ)), float(np.nanmean(lifts))))
            bar.set_postfix(row=row, sigma=sigma, success=f"{cells[-1].success_rate:.2f}")
        env.close()
    bar.close()

    lines = [table_header(["row", *[f"σ={s:g}" for s in a.sigmas]])]
    for row in envs:
        cs = [c for c in cells if c.row == row]
        lines.append(f"| {row} | " + " | ".join(f"{100 * c.success_rate:.0f} % ({mm(c.mean_lift)})" for c in cs) + " |")
    table = "\n".join(lines)
    print(f"\nsuccess (mean final lift), {a.episodes} episodes per cell from {len(held)} held-out initial states:")
    print(table)
    a.out.mkdir(parents=True, exist_ok=True)
    png = plot(cells, a.out / "fig6_success_vs_sigma.png", f"{a.checkpoint.name}: success vs σ ({a.episodes} ep.)")
    (a.out / "table.md").write_text(table + "\n")
    result = {
        "checkpoint": str(a.checkpoint),
        "stage": gail.meta.stage,
        "demos": demos_spec,
        "heldout_states": int(len(held)),
        "episodes": a.episodes,
        "sigmas": a.sigmas,
        "seed": a.seed,
        "max_episode_steps": a.max_episode_steps,
        "seconds": time.perf_counter() - t0,
        "cells": [asdict(c) for c in cells],
        "png": str(png),
    }
    (a.out / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {a.out / 'results.json'}, {a.out / 'table.md'}, {png} ({result['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
