#!/usr/bin/env python3
"""The physics check's cost and accuracy per hand: its shipped coarse model against the hand's own solver settings.

Scenario, per ``--hands``: a synthetic operator planned on the human hand (``plan_on="human"``, ``--seed``,
``--noise``) is retargeted in closed loop with the shipped defaults (``Retargeter.step`` driving the simulation,
as ``hand-retarget replay`` does), and every batch the physics check rolls out (its start state and candidates)
is recorded. Those batches are then rolled out again, without the optimiser around them, by three models:

  fine     the hand's own model at the scene's step: the reference the accuracy columns measure against;
  before   the check's coarse step (``particles.coarse_model``) with the hand's own friction loss and solver
           tolerance: the check as it was before it dropped them;
  shipped  ``particles.coarse_model`` as the check uses it.

``ms/check`` is the median thread CPU time of one batch (``--repeats`` interleaved passes, the least of their
medians); ``ratio`` is shipped / before in the same run. The error columns give how far the rollouts' task
points (palm centre, fingertips) and the object end from the fine model's, over all candidates: the part of the
check's error that the coarse model itself adds.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

import bench_common  # noqa: E402
from hand_pose_estimator.noise_registry import NOISE_NAMES  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.method.particles import PhysicsEvaluator  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402
from hand_retarget_ros.model.skeleton import CameraExtrinsics  # noqa: E402

FPS = 60.0


def record_checks(hand: HandModel, seed: int, noise: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start state, candidates) of every physics check of one closed-loop retargeting of the operator."""
    res = bench_common.synth_operator(seed, FPS, noise=noise, plan_on="human")
    cam = CameraExtrinsics()
    if noise == "none":
        skel = list(res.demo.skeleton_world)
    else:
        skel = [None if res.dropped[k] else cam.to_world(res.noisy_cam[k]) for k in range(len(res.dropped))]
    sim, rt = Simulator(hand), Retargeter(hand, RetargetConfig())
    batches: list[tuple[np.ndarray, np.ndarray]] = []
    verifier, rollout = rt.verifier, rt.verifier._rollout

    def recording(actions, nstep=None):
        batches.append((verifier.state.copy(), np.array(actions, float)))
        return rollout(actions, nstep)

    verifier._rollout = recording
    actions, started = hand.neutral_actions.copy(), False
    for x in skel:
        if x is not None:
            state = sim.get_state() if started else None
            target = rt.prepare(x, state)
            if not started:
                sim.reset(res.demo.object_pos, res.demo.object_quat, actions=target.center)
                started = True
            actions = rt.refine(target, sim.get_state()).actions
        sim.apply(actions)
        sim.step(1.0 / FPS)
    rt.close()
    return batches


def rollouts(ev: PhysicsEvaluator, batches, hand: HandModel) -> tuple[list[float], np.ndarray, np.ndarray]:
    """Thread CPU time per batch, and the task points (N, 6, 3) and object positions (N, 3) the rollouts end at."""
    times, tps, objs = [], [], []
    a = hand.object_qposadr
    for state, cands in batches:
        ev.set_state(state)
        t0 = time.thread_time()
        final = ev._rollout(cands)
        times.append(time.thread_time() - t0)
        tps.append(ev._points(final[:, 1 : 1 + ev.nq])[1].copy())
        objs.append(final[:, 1 + a : 4 + a].copy())
    return times, np.concatenate(tps), np.concatenate(objs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--hands",
        nargs="+",
        default=["hands/mpl_right.yaml", "hands/shadow_right.yaml", "hands/adroit_right.yaml"],
        help="hand mappings (config/ paths or files) to measure, one row each",
    )
    ap.add_argument("--seed", type=int, default=0, help="synthetic operator seed")
    ap.add_argument("--noise", default="hpe", help=f"skeleton noise model ({', '.join(NOISE_NAMES)} or a spec)")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved timing passes over the recorded batches")
    args = ap.parse_args()
    scene = load_scene().scene
    cfg = RetargetConfig()
    rows = []
    for path in args.hands:
        hand = HandModel(path, scene)
        batches = record_checks(hand, args.seed, args.noise)
        if not batches:
            rows.append((path, 0) + ("-",) * 6)
            continue
        fine = PhysicsEvaluator(hand, cfg.verify_horizon, 1, None)
        fine.model.opt.noslip_iterations = hand.model.opt.noslip_iterations
        shipped = PhysicsEvaluator(hand, cfg.verify_horizon, 1, cfg.verify_timestep)
        before = PhysicsEvaluator(hand, cfg.verify_horizon, 1, cfg.verify_timestep)
        before.model.dof_frictionloss[:] = hand.model.dof_frictionloss
        before.model.opt.tolerance = hand.model.opt.tolerance
        _, tp_ref, obj_ref = rollouts(fine, batches, hand)
        med: dict[str, list[float]] = {"before": [], "shipped": []}
        err = {}
        for _ in tqdm(range(args.repeats), desc=path, unit="pass"):
            for name, ev in (("before", before), ("shipped", shipped)):
                times, tp, obj = rollouts(ev, batches, hand)
                med[name].append(float(np.median(times)))
                if name not in err:  # the rollouts are deterministic: every pass ends where the first did
                    err[name] = (np.linalg.norm(tp - tp_ref, axis=-1), np.linalg.norm(obj - obj_ref, axis=-1))
        tb, ts = min(med["before"]), min(med["shipped"])
        err_before, err_shipped = err["before"], err["shipped"]
        cell = lambda e: f"{np.percentile(e[0], 50) * 1e3:.2f} / {np.percentile(e[0], 99) * 1e3:.2f}"  # noqa: E731
        ocell = lambda e: f"{np.percentile(e[1], 50) * 1e3:.2f} / {np.percentile(e[1], 90) * 1e3:.1f}"  # noqa: E731
        rows.append(
            (
                path,
                len(batches),
                f"{tb * 1e3:.2f}",
                f"{ts * 1e3:.2f}",
                f"{ts / tb:.2f}",
                f"{cell(err_before)}  {cell(err_shipped)}",
                f"{ocell(err_before)}  {ocell(err_shipped)}",
                f"{shipped.model.opt.timestep * 1e3:.1f}",
            )
        )
        for ev in (fine, shipped, before):
            ev.close()
    cols = (
        "hand",
        "checks",
        "before ms/check",
        "shipped ms/check",
        "ratio",
        "task pts mm p50/p99: before  shipped",
        "object mm p50/p90: before  shipped",
        "step ms",
    )
    print(bench_common.table_header(cols))
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")


if __name__ == "__main__":
    main()
