"""The shipped grasp policy live (sim_node + policy_node, real processes) beside ``policy eval`` offline (GraspEnv),
from the same held-out initial states of the checkpoint, deterministic actions.

Episode k starts from ``heldout_initial_states[k % N]``: offline ``GraspEnv.reset(options={"demo": i})`` and
``max_steps`` steps; live, ``hand-retarget teleop --source policy``'s session (:class:`Teleop`, the same held-out
states through :attr:`PolicyEpisodes.demos`): the state goes out on ``/sim/initial_state`` (sim_node restores it, a
new episode), policy_node acts on the sim's clock, and the episode (``max_steps`` control steps of simulated time)
is scored by ``metrics.episode_metrics`` on the sim's ``/object/pose`` z and ``/hand_model/contact_distances``
against the start state's object height. Also: the policy's forward pass in ms (one torch thread, in-process over
the offline episodes' observations, and the node's ``/diagnostics`` ``inference_ms``) and the actions rate.

Usage: .venv/bin/python bench/bench_policy_live.py [--episodes 20] [--checkpoint models/grasp_policy.pt]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from gail_policy.checkpoint import SHIPPED_CHECKPOINT, load_policy  # noqa: E402
from gail_policy.env import GraspEnv  # noqa: E402
from hand_retarget_ros.launcher import Teleop, TeleopOptions  # noqa: E402


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of k successes in n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def env_for(policy) -> GraspEnv:
    kw = dict(policy.meta.env_kwargs)
    kw["max_base_step"] = tuple(kw.get("max_base_step", (0.04, 0.2)))
    return GraspEnv(initial_states=policy.heldout_initial_states, **kw)


def offline(policy, starts: list[int]) -> tuple[list[bool], list[float]]:
    """(success per episode, forward-pass ms per step)."""
    env = env_for(policy)
    ok, ms = [], []
    for i in starts:
        obs, _ = env.reset(seed=0, options={"demo": i})
        done, info = False, {}
        while not done:
            t0 = time.perf_counter()
            a = policy.act(obs)
            ms.append((time.perf_counter() - t0) * 1e3)
            obs, _, term, trunc, info = env.step(a.astype(np.float64))
            done = term or trunc
        ok.append(bool(info["success"]))
    return ok, ms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="episodes live and offline (default 20)")
    ap.add_argument("--checkpoint", type=Path, default=SHIPPED_CHECKPOINT, help="policy checkpoint")
    a = ap.parse_args()
    torch.set_num_threads(1)
    policy = load_policy(a.checkpoint)
    starts = [k % len(policy.heldout_initial_states) for k in range(a.episodes)]
    off_ok, off_ms = offline(policy, starts)
    logs = Path("/tmp") / f"bench_policy_live_{os.getpid()}"

    opts = TeleopOptions(
        source="policy", episodes=len(starts), checkpoint=str(a.checkpoint), status="off", log_dir=str(logs)
    )
    tele = Teleop(opts)
    tele.policy_episodes.demos = starts
    try:
        summary = tele.run()
    finally:
        tele.close()
    if summary["error"]:
        raise SystemExit(f"bench_policy_live: {summary['error']}")
    eps = summary["policy"]["episodes"]
    live_ok = [bool(e["success"]) for e in eps]
    lr = [e["lifting_ratio"] for e in eps]
    for k, (i, e) in enumerate(zip(starts, eps)):
        print(f"episode {k + 1}: held-out state {i}: offline {off_ok[k]}, live {live_ok[k]} ({e['start']})")
    rate = summary["live"]["actions_rate_hz"]
    infer = np.array(summary["live"].get("policy_inference_ms", [np.nan]))
    seconds = summary["policy"]["episode_s"]

    n = len(starts)
    print(f"\n{policy.meta.stage} policy {a.checkpoint.name}, {n} episodes from held-out states, deterministic, "
          f"{seconds:g} s of simulated time each; load {os.getloadavg()[0]:.1f}")  # fmt: skip
    print("| run | success | 95 % Wilson |")
    print("| --- | --- | --- |")
    for label, ok in (("offline (policy eval, GraspEnv)", off_ok), ("live (sim_node + policy_node)", live_ok)):
        lo, hi = wilson(sum(ok), n)
        print(f"| {label} | {sum(ok)}/{n} = {sum(ok) / n:.2f} | [{lo:.2f}, {hi:.2f}] |")
    agree = sum(x == y for x, y in zip(off_ok, live_ok))
    print(f"per-episode agreement live vs offline: {agree}/{n}; live mean lifting ratio {np.mean(lr):.3f}")
    ms = np.array(off_ms)
    print(
        f"forward pass (1 thread): median {np.median(ms):.3f} ms, p95 {np.percentile(ms, 95):.3f} ms over "
        f"{len(ms)} steps in-process; node diagnostics inference_ms median {np.median(infer):.3f}, p95 "
        f"{np.percentile(infer, 95):.3f} ({len(infer)} samples)"
    )
    print(f"actions rate seen by a subscriber: {rate:.1f} Hz (configured {policy.meta.env_kwargs.get('control_hz')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
