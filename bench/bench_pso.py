#!/usr/bin/env python3
"""Hybrid PSO throughput, next to the raw MuJoCo cost of the same particle evaluations.

Scenario: one synthetic demonstration (hand_pose_estimator.operator.synthetic_operator, --seed) on the MPL hand
and the default scene.  A real simulation of it is run first, driven by our IK (60 fps), and its full
state is recorded at every frame; the fixed-work rows use --frames frames spread evenly over the
grasp (the frames where more than 2 fingertips are within d_max of the object, so the hand is at the
object and the gate would open anyway).

Fixed-work rows: Hybrid PSO (pso.HybridPSO.refine) with --swarm x --iters, gating OFF and patience
larger than --iters, so that every iteration runs: per frame 1 (IK centre) + swarm (initial swarm)
+ swarm*iters particle evaluations (1276 at 25x50); "evals/frame" is the exact number of particle
evaluations the evaluator received, recorded (any extra probe refine() makes is included).
For each evaluation mode (kinematic; physics with --horizon; physics with a one-frame horizon 1/60 s)
and each thread count:
  PSO       wall time of refine() per frame (IK excluded): PSO update + fitness + evaluator;
  eval      wall time of the evaluator alone (Evaluator.set_state + evaluate) on the very batches the
            PSO issued, recorded in a dry run and replayed;
  raw       the same evaluations without our Python around them:
              kinematic: mj_kinematics called evals/frame times in a tight loop on one MjData (the
                floor); with 2 threads, two persistent Python threads, each with its own MjData,
                splitting the calls;
              physics: mujoco.rollout alone (a persistent rollout.Rollout pool, nthread=0 for 1 thread)
                on the same batch shapes (particles x nstep, one call per PSO iteration), with the same
                initial states and controls prebuilt and outputs preallocated, skip_checks=True.
  PSO/raw and eval/raw are our overhead factors (goal <= 1.2x); frames/s = 1 / PSO (goal: kinematic
  >= 60 Hz on 2 cores).
PSO, eval and raw run interleaved frame by frame (so that all three see the same machine load), the
whole set --repeats times; the table shows medians, the ratios are medians of per-repeat ratios.

Gated rows: the default configuration (RetargetConfig(): gating on, patience 5; kinematic) in a closed
loop over the whole trajectory: Retargeter.step (IK + Hybrid PSO) drives the simulation as the replay
CLI does; frames/s is averaged over all frames (IK included), and also given for the PSO alone.

Also printed: whether mj_kinematics releases the GIL (two Python threads on a 4000-body model, where
one call takes ~0.3 ms) -- it does, but on the 23-body hand a call is ~2 us and the Python between
calls holds the GIL, so threads cannot speed up the kinematic path (see method/particles.py); and the
production kinematic evaluator next to the same loop split over 2 persistent threads (an experiment
defined here, SplitKinematicEvaluator), on the same batches, with a check that both give identical
outputs.

On a shared machine absolute times move with other jobs (and with VM steal time, which the load
average does not show); the ratios, measured interleaved, are the robust numbers.  The defaults took
23 min on a contended 2-core machine (estimated ~6 min quiet); --physics-frames 1 --repeats 1 is quicker.

Usage: .venv/bin/python bench/bench_pso.py [--frames 30] [--physics-frames 5] [--repeats 3] [--out FILE]
Results also go to --out (JSON).
"""

from __future__ import annotations

import os

for _v in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
):
    os.environ.setdefault(_v, "1")  # numpy's BLAS on one core: threads are the variable under test

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout  # noqa: E402

import bench_common  # noqa: E402
from bench_common import HAND  # noqa: E402
from hand_pose_estimator.noise_registry import NOISE_NAMES, noise_arg  # noqa: E402
from hand_retarget_ros.method.ik import IKSolver  # noqa: E402
from hand_retarget_ros.method.particles import KinematicEvaluator, make_evaluator  # noqa: E402
from hand_retarget_ros.method.pso import HybridPSO, PSOConfig  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from hand_retarget_ros.model.sim import FULL_STATE, Simulator  # noqa: E402
from hand_retarget_ros.model.skeleton import CameraExtrinsics  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FPS = 60.0


@dataclass
class Frame:
    k: int  # index in the trajectory
    x_prime: np.ndarray  # IK's rescaled skeleton
    center: np.ndarray  # IK actions
    state: np.ndarray  # the simulation's full state at this frame


def scenario(seed: int, noise: str):
    """Synthetic demonstration, then a closed-loop IK-driven simulation of it; every frame's state. ``noise``: the
    skeleton noise spec of the skeletons fed to IK/PSO (``none``: the clean demonstration)."""
    scene = SceneConfig()
    res = bench_common.synth_operator(seed, noise=noise)
    demo = res.demo
    if noise != "none":
        cam = CameraExtrinsics()
        skel = [None if res.dropped[k] else cam.to_world(res.noisy_cam[k]) for k in range(len(res.dropped))]
    else:
        skel = list(demo.skeleton_world)
    hand = HandModel(HAND, scene)
    sim = Simulator(hand)
    ik = IKSolver(hand)
    first = next(x for x in skel if x is not None)
    sim.reset(demo.object_pos, demo.object_quat, actions=ik.solve(first).actions)
    frames, near = [], []
    d_max = sim.weights.d_max
    actions = None
    for k, x in enumerate(skel):
        state = sim.get_state()
        n_near = int((sim.signed_distances()[1:] < d_max).sum())
        if x is not None:
            r = ik.solve(x)
            actions = r.actions
            frames.append(Frame(k, r.x_prime, r.actions, state))
            near.append(n_near)
        sim.apply(actions)
        sim.step(1.0 / FPS)
    return hand, demo, skel, frames, np.array(near)


def grasp_frames(frames: list[Frame], near: np.ndarray, n: int) -> list[Frame]:
    idx = np.flatnonzero(near > 2)
    if idx.size == 0:
        raise SystemExit("no grasp frames (> 2 fingertips within d_max) in this trajectory")
    pick = idx[np.unique(np.linspace(0, idx.size - 1, min(n, idx.size)).round().astype(int))]
    return [frames[i] for i in pick]


class Recording:
    """Evaluator wrapper that records every evaluate() batch, per set_state (= per frame)."""

    def __init__(self, ev):
        self.ev = ev
        self.frames: list[tuple[np.ndarray, list[np.ndarray]]] = []

    def set_state(self, state):
        self.frames.append((np.array(state, float), []))
        self.ev.set_state(state)

    def evaluate(self, actions):
        self.frames[-1][1].append(np.array(actions, float))
        return self.ev.evaluate(actions)


def stats(ts: list[float]) -> dict:
    return {"median": float(np.median(ts)), "min": float(np.min(ts)), "max": float(np.max(ts)), "all": ts}


def fixed_cfg(args) -> PSOConfig:
    return PSOConfig(swarm=args.swarm, iterations=args.iters, gating=False, patience=args.iters + 10**6)


def _kin_loop(m, d, n):
    kin = mujoco.mj_kinematics
    for _ in range(n):
        kin(m, d)


class RawKinematics:
    """mj_kinematics evals/frame times, tight loop; threads > 1: split over that many persistent Python
    threads, one MjData each, started and joined through a barrier per frame (the best Python threads
    can do: no thread creation, no per-call Python besides the loop)."""

    def __init__(self, hand, rec: Recording, threads: int):
        self.m = hand.model
        self.threads = threads
        self.datas = [mujoco.MjData(self.m) for _ in range(threads)]
        self.frames = [(state, sum(len(a) for a in b)) for state, b in rec.frames]
        self.parts = [0] * threads
        self.stop = False
        if threads > 1:
            self.barrier = threading.Barrier(threads + 1)
            self.workers = [threading.Thread(target=self._work, args=(i,), daemon=True) for i in range(threads)]
            for w in self.workers:
                w.start()

    def _work(self, i: int) -> None:
        while True:
            self.barrier.wait()  # start
            if self.stop:
                return
            _kin_loop(self.m, self.datas[i], self.parts[i])
            self.barrier.wait()  # done

    def frame(self, k: int) -> float:
        m, (state, n) = self.m, self.frames[k]
        for d in self.datas:
            mujoco.mj_setState(m, d, state, FULL_STATE)
        if self.threads == 1:
            t0 = time.perf_counter()
            _kin_loop(m, self.datas[0], n)
            return time.perf_counter() - t0
        self.parts = [n // self.threads + (i < n % self.threads) for i in range(self.threads)]
        t0 = time.perf_counter()
        self.barrier.wait()
        self.barrier.wait()
        return time.perf_counter() - t0

    def close(self):
        if self.threads > 1:
            self.stop = True
            self.barrier.wait()
            for w in self.workers:
                w.join()


class RawRollout:
    """mujoco.rollout alone on the recorded batches: inputs prebuilt, outputs preallocated, skip_checks."""

    def __init__(self, hand, rec: Recording, nstep: int, threads: int):
        m = self.m = hand.model
        self.nstep = nstep
        self.pool = rollout.Rollout(nthread=threads if threads > 1 else 0)
        self.datas = [mujoco.MjData(m) for _ in range(max(1, threads))]
        nstate = mujoco.mj_stateSize(m, FULL_STATE)
        self.frames = []
        for state, batches in rec.frames:
            calls = []
            for a in batches:
                n = len(a)
                ctrl = np.zeros((n, m.nu))
                ctrl[:, hand.act_ids] = a
                calls.append(
                    (
                        [m] * n,
                        np.ascontiguousarray(np.repeat(state[None], n, 0)),
                        np.ascontiguousarray(np.repeat(ctrl[:, None], nstep, 1)),
                        np.empty((n, nstep, nstate)),
                        np.empty((n, nstep, m.nsensordata)),
                    )
                )
            self.frames.append(calls)

    def frame(self, k: int) -> float:
        spec, nstep, pool, datas = mujoco.mjtState.mjSTATE_CTRL.value, self.nstep, self.pool, self.datas
        t0 = time.perf_counter()
        for models, init, control, st, sd in self.frames[k]:  # skip_checks: one model per rollout, no tiling
            pool.rollout(
                models, datas, init, control, nstep=nstep, skip_checks=True, state=st, sensordata=sd, control_spec=spec
            )
        return time.perf_counter() - t0

    def close(self):
        self.pool.close()


class SplitKinematicEvaluator(KinematicEvaluator):
    """Experiment (not used by the package): the kinematic evaluator with its particle loop split over
    ``threads`` persistent Python threads, each with its own MjData -- what threads=2 would give if
    KinematicEvaluator did it.  Same results as the single-thread evaluator (checked in main)."""

    def __init__(self, hand, threads: int = 2):
        super().__init__(hand)
        self.threads = threads
        self.datas = [self.data] + [mujoco.MjData(self.model) for _ in range(threads - 1)]
        self.job = None
        self.stop = False
        self.barrier = threading.Barrier(threads)
        self.workers = [threading.Thread(target=self._work, args=(i,), daemon=True) for i in range(1, threads)]
        for w in self.workers:
            w.start()

    def set_state(self, state):
        super().set_state(state)
        for d in self.datas[1:]:
            mujoco.mj_setState(self.model, d, np.asarray(state, float), FULL_STATE)

    def _loop(self, i: int) -> None:
        qpos, sites = self.job
        lo, hi = len(qpos) * i // self.threads, len(qpos) * (i + 1) // self.threads
        d, m, kin, copyto = self.datas[i], self.model, mujoco.mj_kinematics, np.copyto
        q, xs = d.qpos, d.site_xpos
        for row, out in zip(qpos[lo:hi], sites[lo:hi]):
            copyto(q, row)
            kin(m, d)
            copyto(out, xs)

    def _work(self, i: int) -> None:
        while True:
            self.barrier.wait()
            if self.stop:
                return
            self._loop(i)
            self.barrier.wait()

    def _points(self, qpos):
        h = self.hand
        sites = np.empty((len(qpos), self.model.nsite, 3))
        self.job = (qpos, sites)
        self.barrier.wait()  # workers start
        self._loop(0)
        self.barrier.wait()  # all done
        return np.take(sites, h.kp_site_ids_filled, axis=1), np.take(sites, h.task_site_ids_filled, axis=1)

    def close(self):
        self.stop = True
        self.barrier.wait()
        for w in self.workers:
            w.join()


def split_check(hand, frames: list[Frame], cfg: PSOConfig, repeats: int) -> dict:
    """Evaluator alone, on the same recorded batches: production (1 thread) vs SplitKinematicEvaluator(2),
    interleaved per frame; also checks that both give identical outputs."""
    one = make_evaluator("kinematic", hand)
    rec = Recording(one)
    pso = HybridPSO(hand, rec, config=cfg)
    for f in frames:
        pso.refine(f.x_prime, f.center, f.state)
    two = SplitKinematicEvaluator(hand, 2)
    t = {"one": [], "two": []}
    for _ in range(repeats):
        acc = {"one": 0.0, "two": 0.0}
        for state, batches in rec.frames:
            for name, ev in (("one", one), ("two", two)):
                t0 = time.perf_counter()
                ev.set_state(state)
                for a in batches:
                    ev.evaluate(a)
                acc[name] += time.perf_counter() - t0
        for name in t:
            t[name].append(acc[name] / len(rec.frames))
    state, batches = rec.frames[-1]
    one.set_state(state)
    two.set_state(state)
    same = all(np.array_equal(x, y) for a in batches for x, y in zip(one.evaluate(a), two.evaluate(a)))
    two.close()
    return {"one_s": stats(t["one"]), "two_s": stats(t["two"]), "identical": bool(same)}


def measure(hand, ev, rec: Recording, frames: list[Frame], cfg: PSOConfig, raw, repeats: int) -> dict:
    """Per repeat and frame, interleaved so that all three see the same machine load: Hybrid PSO refine()
    (wall and process CPU), the evaluator alone on that frame's recorded batches, the raw cost.
    A fresh HybridPSO each repeat: the same work every time.  Returns per-repeat seconds per frame."""
    out = {"pso": [], "pso_cpu": [], "eval": [], "raw": []}
    for _ in range(repeats):
        pso = HybridPSO(hand, ev, config=cfg)
        acc = dict.fromkeys(out, 0.0)
        for k, f in enumerate(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            r = pso.refine(f.x_prime, f.center, f.state)
            acc["pso"] += time.perf_counter() - t0
            acc["pso_cpu"] += time.process_time() - c0
            state, batches = rec.frames[k]
            t0 = time.perf_counter()
            ev.set_state(state)
            for a in batches:
                ev.evaluate(a)
            acc["eval"] += time.perf_counter() - t0
            acc["raw"] += raw.frame(k)
        for key in out:
            out[key].append(acc[key] / len(frames))
    out["counted"], out["iterations"] = r.evaluations, r.iterations
    return out


def gil_check() -> dict:
    """Does mj_kinematics release the GIL?  Two threads on a big model (calls ~0.2 ms), and on the hand."""
    bodies = "".join(
        f'<body pos="{i % 50 * 0.1} {i // 50 * 0.1} 0"><joint type="free"/><geom size="0.01"/>'
        '<site/><body pos="0 0 0.1"><joint type="hinge"/><geom size="0.01"/><site/></body></body>'
        for i in range(2000)
    )
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><option><flag contact="disable"/></option><size memory="200M"/>'
        f"<worldbody>{bodies}</worldbody></mujoco>"
    )
    out = {}
    for name, model, n in (("big", m, 200), ("hand", HandModel(HAND, SceneConfig()).model, 20000)):
        ds = [mujoco.MjData(model) for _ in range(2)]
        sp = []
        for _ in range(5):
            t0 = time.perf_counter()
            _kin_loop(model, ds[0], 2 * n)
            serial = time.perf_counter() - t0
            ths = [threading.Thread(target=_kin_loop, args=(model, d, n)) for d in ds]
            t0 = time.perf_counter()
            for t in ths:
                t.start()
            for t in ths:
                t.join()
            sp.append(serial / (time.perf_counter() - t0))
        out[name] = {"call_us": serial / (2 * n) * 1e6, "speedup_2threads": float(np.median(sp))}
    return out


def gated_trajectory(hand, demo, skel, mode, horizon, threads) -> dict:
    """Default gated configuration, closed loop over the whole trajectory (as replay.py runs it)."""
    cfg = RetargetConfig(eval_mode=mode, horizon=horizon, threads=threads)
    sim = Simulator(hand, cfg.weights)
    rt = Retargeter(hand, cfg)
    first = next(x for x in skel if x is not None)
    sim.reset(demo.object_pos, demo.object_quat, actions=rt.ik.solve(first).actions)
    t_step = t_pso = 0.0
    n = gated = evals = 0
    actions = None
    refine = rt.pso.refine

    def timed_refine(*a):
        nonlocal t_pso
        t0 = time.perf_counter()
        r = refine(*a)
        t_pso += time.perf_counter() - t0
        return r

    rt.pso.refine = timed_refine
    for x in skel:
        if x is not None:
            t0 = time.perf_counter()
            r = rt.step(x, sim.get_state())
            t_step += time.perf_counter() - t0
            actions = r.actions
            n += 1
            gated += r.gated
            evals += r.evaluations
        sim.apply(actions)
        sim.step(1.0 / FPS)
    close = getattr(rt.pso.evaluator, "close", None)
    if close:
        close()
    return {
        "frames": n,
        "fps": n / t_step,
        "pso_fps": n / t_pso,
        "gated_frames": gated,
        "evals_per_frame": evals / n,
        "lifted_m": float(sim.object_pose()[0][2] - sim.object_rest_z),
    }


def fmt_t(s: dict) -> str:
    return f"{s['median'] * 1e3:9.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__
    )
    ap.add_argument(
        "--frames", type=int, default=30, help="grasp frames for the kinematic fixed-work rows (default 30)"
    )
    ap.add_argument(
        "--physics-frames",
        type=int,
        default=5,
        help="grasp frames for the physics fixed-work rows (default 5: the work per frame is "
        "fixed, and at --horizon 0.1 one frame is ~4 s on one core)",
    )
    ap.add_argument("--swarm", type=int, default=25, help="particles per PSO iteration (default 25)")
    ap.add_argument("--iters", type=int, default=50, help="PSO iterations, all run (default 50)")
    ap.add_argument(
        "--horizon",
        type=float,
        default=0.1,
        help="seconds each particle is simulated in the physics rows (default 0.1, the authors'); "
        "a one-frame horizon of 1/60 s is always reported too",
    )
    ap.add_argument(
        "--threads", type=int, nargs="+", default=[1, 2], help="thread counts to run each mode with (default: 1 2)"
    )
    ap.add_argument(
        "--modes",
        nargs="+",
        default=["kinematic", "physics", "physics-frame"],
        choices=["kinematic", "physics", "physics-frame"],
        help="rows: kinematic; physics at --horizon; physics-frame at 1/60 s (default: all)",
    )
    ap.add_argument("--repeats", type=int, default=3, help="timing repetitions, median reported (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="synthetic operator seed (default 0)")
    ap.add_argument(
        "--noise",
        type=noise_arg,
        default="none",
        help="skeletons fed to IK/PSO: the clean demonstration (default none) or with a skeleton noise model, "
        f"NAME or NAME:key=value,... ({', '.join(NOISE_NAMES)}; docs/noise_models.md)",
    )
    ap.add_argument(
        "--gated-modes",
        nargs="*",
        default=["kinematic"],
        choices=["kinematic", "physics", "physics-frame"],
        help="modes of the gated whole-trajectory rows (default: kinematic, the default "
        "RetargetConfig; physics modes run with the largest of --threads; the flag alone, "
        "with no mode, skips them)",
    )
    ap.add_argument("--no-gil-check", action="store_true", help="skip the GIL-release measurement")
    ap.add_argument("--out", default=str(REPO / "bench" / "out" / "bench_pso.json"), help="JSON results file")
    args = ap.parse_args()

    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    hand, demo, skel, frames, near = scenario(args.seed, args.noise)
    nstep_of = {"physics": args.horizon, "physics-frame": 1.0 / FPS}
    cfg = fixed_cfg(args)
    print(
        f"trajectory: {len(skel)} frames, {int((near > 2).sum())} with > 2 fingertips within d_max; "
        f"fixed work: Hybrid PSO {args.swarm}x{args.iters}, gating off, all iterations; "
        f"{args.repeats} repeats, median; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}"
    )
    rows = []
    for mode in args.modes:
        kind = "kinematic" if mode == "kinematic" else "physics"
        horizon = nstep_of.get(mode, args.horizon)
        sel = grasp_frames(frames, near, args.frames if kind == "kinematic" else args.physics_frames)
        for threads in args.threads:
            ev = make_evaluator(kind, hand, horizon=horizon, nthread=threads)
            rec = Recording(ev)
            pso = HybridPSO(hand, rec, config=cfg)
            for f in sel:  # dry run: records the batches, warms caches
                pso.refine(f.x_prime, f.center, f.state)
            evals = sum(len(a) for a in rec.frames[0][1])
            if kind == "kinematic":
                raw, nstep = RawKinematics(hand, rec, threads), 0
            else:
                nstep = ev.nstep
                raw = RawRollout(hand, rec, nstep, threads)
            t = measure(hand, ev, rec, sel, cfg, raw, args.repeats)
            raw.close()
            getattr(ev, "close", lambda: None)()
            s_pso, s_ev, s_raw = stats(t["pso"]), stats(t["eval"]), stats(t["raw"])
            # ratios: median over repeats of each repeat's ratio (numerator and denominator ran interleaved)
            r_pso = float(np.median(np.divide(t["pso"], t["raw"])))
            r_ev = float(np.median(np.divide(t["eval"], t["raw"])))
            row = {
                "mode": mode,
                "horizon_s": horizon if kind == "physics" else None,
                "nstep": nstep,
                "threads": threads,
                "frames": len(sel),
                "evals_per_frame": evals,
                "pso_counted": t["counted"],
                "iterations": t["iterations"],
                "pso_s": s_pso,
                "pso_cpu_s": stats(t["pso_cpu"]),
                "eval_s": s_ev,
                "raw_s": s_raw,
                "fps": 1.0 / s_pso["median"],
                "ratio_pso_raw": r_pso,
                "ratio_eval_raw": r_ev,
            }
            rows.append(row)
            print(
                f"  {mode} threads={threads}: {row['fps']:.2f} frames/s, PSO/raw {row['ratio_pso_raw']:.2f}, "
                f"eval/raw {row['ratio_eval_raw']:.2f}",
                flush=True,
            )

    gated = []
    for mode in args.gated_modes or []:
        kind = "kinematic" if mode == "kinematic" else "physics"
        threads = args.threads[0] if kind == "kinematic" else max(args.threads)
        g = gated_trajectory(hand, demo, skel, kind, nstep_of.get(mode, args.horizon), threads)
        g.update(mode=mode, threads=threads)
        gated.append(g)
    gil = None if args.no_gil_check else gil_check()
    split = None
    if "kinematic" in args.modes and any(t > 1 for t in args.threads):
        split = split_check(hand, grasp_frames(frames, near, args.frames), cfg, args.repeats)

    def label(r):
        if r["mode"] == "kinematic":
            return "kinematic"
        return f"physics {r['horizon_s']:.4g} s ({r['nstep']} st)"

    print()
    print(
        f"Hybrid PSO {args.swarm}x{args.iters}, gating off, every iteration run; ms per frame, median of {args.repeats}"
    )
    hdr = (
        f"{'mode':<31}{'thr':>4}{'frames':>7}{'evals/fr':>9}{'PSO ms':>10}{'PSO cpu':>10}{'eval ms':>10}"
        f"{'raw ms':>10}{'PSO/raw':>9}{'eval/raw':>9}{'frames/s':>10}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{label(r):<31}{r['threads']:>4}{r['frames']:>7}{r['evals_per_frame']:>9}{fmt_t(r['pso_s']):>10}"
            f"{fmt_t(r['pso_cpu_s']):>10}"
            f"{fmt_t(r['eval_s']):>10}{fmt_t(r['raw_s']):>10}{r['ratio_pso_raw']:>8.2f}x{r['ratio_eval_raw']:>8.2f}x"
            f"{r['fps']:>10.2f}"
        )
    for g in gated:
        h = nstep_of.get(g["mode"], 0.0)
        lab = label({"mode": g["mode"], "horizon_s": h, "nstep": int(round(h / hand.model.opt.timestep))})
        print(
            f"{'gated ' + lab:<31}{g['threads']:>4}{g['frames']:>7}{g['evals_per_frame']:>9.0f}"
            f"{'default RetargetConfig, whole trajectory closed loop':>68}"
            f"{g['fps']:>10.2f}"
        )
    print()
    print("raw = kinematic: mj_kinematics x evals/frame in a tight loop (2 threads: split over two persistent Python")
    print("      threads, one MjData each); physics: mujoco.rollout alone on the same batches (prebuilt inputs,")
    print("      preallocated outputs, skip_checks).  eval = our evaluator alone on the PSO's recorded batches.")
    print("PSO = HybridPSO.refine (PSO update + fitness + evaluator); PSO cpu = CPU time of this process per frame")
    print("(all its threads): close to PSO ms for 1 thread unless other jobs took the CPU.")
    print("Goals: PSO/raw <= 1.2x; kinematic >= 60 Hz.")
    kin2 = [r for r in rows if r["mode"] == "kinematic" and r["threads"] > 1]
    if kin2:
        print("kinematic with threads > 1 runs the same single-thread evaluator (make_evaluator ignores nthread in")
        print("kinematic mode): mj_kinematics releases the GIL, but a call is ~2 us and the Python between calls")
        print("holds it, so splitting the batch over threads is slower (raw column at 2 threads; split line below).")
    if split:
        o, t2 = split["one_s"]["median"], split["two_s"]["median"]
        print(
            f"kinematic evaluator split over 2 persistent threads (experiment, bench only): {t2 * 1e3:.2f} "
            f"ms/frame vs {o * 1e3:.2f} single-threaded ({o / t2:.2f}x; outputs identical: {split['identical']})"
        )
    for g in gated:
        print(
            f"gated {g['mode']}: {g['frames']} frames, {g['gated_frames']} gated (2x3), "
            f"{g['evals_per_frame']:.1f} evaluations/frame on average; frames/s includes IK "
            f"(PSO alone {g['pso_fps']:.1f} frames/s); object lifted {g['lifted_m'] * 100:.1f} cm"
        )
    if gil:
        b, h = gil["big"], gil["hand"]
        verdict = (
            "it releases the GIL"
            if b["speedup_2threads"] > 1.3
            else "no speed-up: the second core was busy (see load) or the GIL is held"
        )
        print(
            f"GIL: mj_kinematics on a 4000-body model ({b['call_us']:.0f} us/call), 2 threads: "
            f"{b['speedup_2threads']:.2f}x ({verdict}); on the hand ({h['call_us']:.1f} us/call): "
            f"{h['speedup_2threads']:.2f}x"
        )
    kin = [r for r in rows if r["mode"] == "kinematic"]
    if kin:
        best = max(kin, key=lambda r: r["fps"])
        print(
            f"goal kinematic >= 60 Hz: best {best['fps']:.1f} Hz (threads={best['threads']}) -> "
            f"{'met' if best['fps'] >= 60 else 'NOT met'}"
        )
    if rows:
        ok = [f"{label(r)}/{r['threads']}" for r in rows if r["ratio_pso_raw"] <= 1.2]
        print(
            f"goal PSO/raw <= 1.2x: met by {', '.join(ok) if ok else 'none'}; "
            f"eval/raw <= 1.2x: {sum(r['ratio_eval_raw'] <= 1.2 for r in rows)} of {len(rows)} rows"
        )
    print(f"load average at start {load0:.2f}, at end {os.getloadavg()[0]:.2f} (other jobs share the CPUs)")
    print(f"command: {' '.join([Path(sys.executable).name] + sys.argv)}  ({time.perf_counter() - t_start:.0f} s)")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {"args": vars(args), "rows": rows, "gated": gated, "gil": gil, "split": split, "cpus": os.cpu_count()},
            indent=1,
        )
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
