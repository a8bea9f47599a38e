"""Relative vs absolute global (base) actions: every demonstration of a dataset replayed open-loop in GraspEnv under
initial-state noise σ, once per convention (the measurement behind ``GraspEnvConfig.global_action``; issue 11).

Each episode's recorded joint targets are recovered from its actions (the dataset's convention, decoded from the
episode's initial ctrl), re-encoded in each convention (:class:`gail_policy.env.ActionCodec`) and played from the
episode's reset state with uniform noise of std σ (:meth:`GraspEnv.perturb`); past their end the targets are held.
With ``relative`` the base follows the recorded *changes* from wherever the noise put it; with ``absolute`` it
goes to the recorded positions. Episode j is seeded ``seed + j`` in both conventions, so both see the same noise.
Prints success per convention and σ (and the share of re-encoded actions clipped to [-1, 1]).

Usage: .venv/bin/python bench/bench_global_action.py --demos DATASET [--sigmas 0 0.01 0.02] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from bench_common import table_header  # noqa: E402
from gail_policy.demo_data import load_demos  # noqa: E402
from gail_policy.env import GLOBAL_ACTIONS, GraspEnv  # noqa: E402
from gail_policy.evaluate import open_loop, rollout  # noqa: E402

SIGMAS = (0.0, 0.01, 0.02)


def recorded_targets(env: GraspEnv, actions: np.ndarray, initial_ctrl: np.ndarray) -> np.ndarray:
    """The joint targets (T, n_act) that ``actions`` (``env``'s convention) give from ``initial_ctrl``."""
    prev, out = np.asarray(initial_ctrl, float), []
    for a in actions:
        prev = env.codec.decode(a, prev)
        out.append(prev)
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--demos", required=True, help="dataset (`hand-retarget demos build --out` folder)")
    ap.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the results as JSON here")
    a = ap.parse_args()
    t0 = time.perf_counter()
    d = load_demos(a.demos)
    if d.initial_states is None:
        raise SystemExit(f"bench_global_action: {a.demos} stores no initial states (not a `demos build` folder)")
    kwargs = {k: v for k, v in d.env_kwargs.items() if k != "global_action"}
    episodes = [np.asarray(e.actions) for e in d.dataset.iterate_episodes()]
    source = GraspEnv(initial_states=d.initial_states, **d.env_kwargs)
    nstate = source.sim.nstate
    targets = [recorded_targets(source, act, s[nstate:]) for act, s in zip(episodes, d.initial_states, strict=True)]
    steps = max(len(t) for t in targets)
    envs = {
        c: GraspEnv(initial_states=d.initial_states, **{**kwargs, "max_steps": steps}, global_action=c)
        for c in GLOBAL_ACTIONS
    }
    plays: dict[str, list[np.ndarray]] = {}
    clipped: dict[str, float] = {}  # share of relative base actions beyond [-1, 1] (absolute targets never are)
    for c, env in envs.items():
        plays[c] = [env.codec.encode_sequence(t, s[nstate:]) for t, s in zip(targets, d.initial_states, strict=True)]
        over = [
            np.abs(np.diff(np.vstack([s[nstate:][None], t]), axis=0) / env.codec.step)[:, env.codec.relative] > 1.0
            for t, s in zip(targets, d.initial_states, strict=True)
        ]
        clipped[c] = float(np.concatenate([o.ravel() for o in over]).mean()) if env.codec.relative.any() else 0.0
    success: dict[str, dict[float, float]] = {c: {} for c in envs}
    bar = tqdm(total=len(envs) * len(a.sigmas) * len(targets), desc="global action", unit="episode")
    for c, env in envs.items():
        for sigma in a.sigmas:
            ok = []
            for j, act in enumerate(plays[c]):
                r = rollout(env, open_loop(env, act), a.seed + j, {"demo": j, "sigma": sigma})
                ok.append(bool(r.success))
                bar.update(1)
            success[c][sigma] = float(np.mean(ok))
    bar.close()
    print(f"\n{len(targets)} demonstrations of {a.demos} (built {d.env_kwargs.get('global_action')}), open-loop:")
    print(table_header(["global action", "actions clipped", *[f"σ={s:g}" for s in a.sigmas]]))
    for c in envs:
        cells = " | ".join(f"{100 * success[c][s]:.0f} %" for s in a.sigmas)
        print(f"| {c} | {100 * clipped[c]:.2f} % | {cells} |")
    seconds = time.perf_counter() - t0
    print(f"({seconds:.0f} s)")
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        per_sigma = {c: {str(s): v for s, v in r.items()} for c, r in success.items()}
        res = {"demos": a.demos, "episodes": len(targets), "sigmas": a.sigmas, "seed": a.seed, "seconds": seconds,
               "clipped": clipped, "success": per_sigma}  # fmt: skip
        a.out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
