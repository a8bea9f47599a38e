#!/usr/bin/env python3
"""IK benchmark, single core.

(a) Our IK (hand_retarget_ros.method.ik) on our MPL hand, on a smooth keypoint trajectory generated from the
    MPL model's own FK at time-varying joint angles (60 fps, base moving too): ms/frame and tip error.
    The same for the Shadow hand (config/hands/shadow_right.yaml) and the Adroit hand
    (config/hands/adroit_right.yaml, its own global joints as the base) as other embodiments.
(b) Side by side with dex-retargeting 0.5 on the right Allegro hand (URDF from ../shared/peers):
    one keypoint stream, from the Allegro's own FK at smoothly varying joint angles, in dex-retargeting's
    operator frame (= the Allegro base_link frame: x palm normal, y pinky->thumb, z wrist->fingers) and
    shrunk to human size about the wrist by 1/1.6 (dex-retargeting's Allegro scaling factor), goes to
      - ours: fixed base, all 17 keypoints (our eq.-7 rescale recovers the size from bone lengths);
      - dex-retargeting "vector" (teleop config): wrist->tip vectors, which it scales by 1.6 itself;
        once with its default low-pass filter (alpha 0.2) and once without;
      - dex-retargeting "position" (offline config, floating dummy base): the 8 target link positions,
        at robot size (its config has no scaling factor), in the same frame.
    Every solution's fingertips (4 *_tip links) are computed with the same FK (MuJoCo on the URDF;
    dex-retargeting's joint order mapped by name, its dummy base pose applied) and compared with the
    ground truth.  ms/frame is the median wall time of one retarget call.

Usage: .venv/bin/python bench/bench_ik.py [--frames 1000] [--no-peer] [--peer-dir DIR] [--out FILE]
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
    os.environ[_v] = "1"  # single core, before numpy / torch load their BLAS

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from hand_retarget_ros.method.ik import IKSolver  # noqa: E402
from hand_retarget_ros.model import skeleton as sk  # noqa: E402
from hand_retarget_ros.model.hand_model import HandMapping, HandModel  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FPS = 60.0
ALLEGRO_SCALE = 1.6  # dex-retargeting's teleop/allegro_hand_right.yml scaling_factor
ALLEGRO_TIPS = ["link_15.0_tip", "link_3.0_tip", "link_7.0_tip", "link_11.0_tip"]  # thumb, index, middle, ring
ALLEGRO_KP_TIPS = np.array([4, 8, 12, 16])
DEFAULT_PEER_DIR = REPO.parent / "shared" / "peers" / "dex-urdf" / "robots" / "hands"


def smooth_actions(
    hand: HandModel, n: int, rng: np.random.Generator, base_amp=(0.04, 0.4), wrist_amp: float = 0.15, frac: float = 0.4
) -> np.ndarray:
    """(n, n_act) joint targets: per joint a sum of two sinusoids at 0.1-0.5 Hz, 60 fps.
    Fingers sweep 50 % ± ``frac`` of their range; the base moves ±4 cm / ±0.4 rad around neutral."""
    t = np.arange(n)[:, None] / FPS
    k = hand.n_act
    f1, f2 = rng.uniform(0.1, 0.3, k), rng.uniform(0.3, 0.5, k)
    p1, p2 = rng.uniform(0, 2 * np.pi, k), rng.uniform(0, 2 * np.pi, k)
    wave = 0.7 * np.sin(2 * np.pi * f1 * t + p1) + 0.3 * np.sin(2 * np.pi * f2 * t + p2)  # in [-1, 1]
    lo, hi = hand.lower, hand.upper
    a = (lo + hi) / 2 + frac * (hi - lo) * wave
    jtype = hand.model.jnt_type[hand.act_joint_ids]
    for j, nm in enumerate(hand.actuator_names):
        if hand.is_base[j]:  # slides move by base_amp[0] m, hinges by base_amp[1] rad
            amp = base_amp[0] if jtype[j] == mujoco.mjtJoint.mjJNT_SLIDE else base_amp[1]
            a[:, j] = hand.neutral_actions[j] + amp * wave[:, j]
        elif hand.mapping.ik_regularize.get(nm):  # wrist joints: small motions around neutral
            a[:, j] = hand.neutral_actions[j] + wrist_amp * wave[:, j]
    return hand.clip(a)


def fk_keypoints(hand: HandModel, actions: np.ndarray) -> np.ndarray:
    d = mujoco.MjData(hand.model)
    out = np.empty((len(actions), sk.N_JOINTS, 3))
    for i, a in enumerate(actions):
        hand.set_actions_qpos(d.qpos, a)
        mujoco.mj_kinematics(hand.model, d)
        out[i] = hand.keypoints(d)
    return out


def run_ours(hand: HandModel, stream: np.ndarray):
    ik = IKSolver(hand)
    ms = np.empty(len(stream))
    acts = np.empty((len(stream), hand.n_act))
    for i, x in enumerate(stream):
        t0 = time.perf_counter()
        r = ik.solve(x)
        ms[i] = (time.perf_counter() - t0) * 1e3
        acts[i] = r.actions
    return acts, ms


def self_fk_row(label: str, hand: HandModel, n: int, seed: int) -> dict:
    acts_gt = smooth_actions(hand, n, np.random.default_rng(seed))
    x = fk_keypoints(hand, acts_gt)
    acts, ms = run_ours(hand, x)
    y = fk_keypoints(hand, acts)
    tip = np.linalg.norm(y[:, sk.TIPS] - x[:, sk.TIPS], axis=-1)[:, hand.kp_mask[sk.TIPS]]
    return {
        "method": label,
        "ms_median": float(np.median(ms)),
        "ms_p90": float(np.percentile(ms, 90)),
        "tip_err_mm": float(tip.mean() * 1e3),
        "tip_err_p95_mm": float(np.percentile(tip, 95) * 1e3),
    }


# --- (b) Allegro ---------------------------------------------------------------------------------
def allegro_tips_fn(hand: HandModel):
    """q (16 joint angles keyed by MuJoCo joint name order) [+ a 4x4 base pose] -> (4, 3) tips."""
    m = hand.model
    d = mujoco.MjData(m)
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in ALLEGRO_TIPS]
    if min(bodies) < 0:
        raise RuntimeError(f"Allegro model lacks one of {ALLEGRO_TIPS}")

    def tips(qpos: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        p = d.xpos[bodies].copy()
        return p if base is None else p @ base[:3, :3].T + base[:3, 3]

    return tips


def dummy_base_pose(v: np.ndarray) -> np.ndarray:
    """dex-retargeting's dummy free joint (yourdfpy._add_dummy_joints): a chain of x, y, z prismatic
    then x, y, z revolute joints about the moving axes: T = Trans(v[:3]) · Rx · Ry · Rz."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("XYZ", v[3:6]).as_matrix()  # intrinsic x-y-z
    T[:3, 3] = v[:3]
    return T


def run_dex(kind: str, urdf_dir: Path, refs: np.ndarray, mj_joint_names: list[str], override=None):
    # heavy optional: dex_retargeting (requirements-bench.txt; bench_allegro checks first that it imports)
    from dex_retargeting.constants import HandType, RetargetingType, RobotName, get_default_config_path
    from dex_retargeting.retargeting_config import RetargetingConfig  # heavy optional: dex_retargeting

    RetargetingConfig.set_default_urdf_dir(str(urdf_dir))
    rtype = {"position": RetargetingType.position, "vector": RetargetingType.vector}[kind]
    cfg_path = get_default_config_path(RobotName.allegro, rtype, HandType.right)
    retargeting = RetargetingConfig.load_from_file(cfg_path, override=override).build()
    names = list(retargeting.joint_names)
    dummy = [f"dummy_{a}_{k}_joint" for k in ("translation", "rotation") for a in "xyz"]
    has_dummy = all(n in names for n in dummy)
    idx = [names.index(n) for n in mj_joint_names]  # dex joint order -> MuJoCo joint order
    ms = np.empty(len(refs))
    qs, bases = np.empty((len(refs), len(mj_joint_names))), []
    for i, ref in enumerate(refs):
        t0 = time.perf_counter()
        q = retargeting.retarget(ref)
        ms[i] = (time.perf_counter() - t0) * 1e3
        qs[i] = q[idx]
        bases.append(dummy_base_pose(q[[names.index(n) for n in dummy]]) if has_dummy else None)
    return qs, bases, ms, retargeting, np.asarray(q, float)


def check_same_fk(retargeting, tips_fn, q_dex: np.ndarray, mj_idx: list[int]) -> float:
    """Largest |tip(pinocchio, dex's own FK) - tip(MuJoCo)| at q_dex (m): validates the joint-name
    mapping and the dummy-base convention that the error evaluation relies on."""
    robot = retargeting.optimizer.robot
    names = list(retargeting.joint_names)
    robot.compute_forward_kinematics(q_dex)
    pin = np.array([robot.get_link_pose(robot.get_link_index(b))[:3, 3] for b in ALLEGRO_TIPS])
    dummy = [f"dummy_{a}_{k}_joint" for k in ("translation", "rotation") for a in "xyz"]
    base = dummy_base_pose(q_dex[[names.index(n) for n in dummy]]) if dummy[0] in names else None
    return float(np.abs(tips_fn(q_dex[mj_idx], base) - pin).max())


def bench_allegro(args, rows: list, notes: list) -> None:
    urdf_dir = Path(args.peer_dir)
    urdf = urdf_dir / "allegro_hand" / "allegro_hand_right.urdf"
    if not urdf.is_file():
        notes.append(
            f"(b) skipped: Allegro URDF not found at {urdf} (the peer data in ../shared is absent; pass --peer-dir)"
        )
        return
    mapping = dataclasses.replace(HandMapping.from_yaml(REPO / "bench" / "allegro_right.yaml"), mjcf=urdf.resolve())
    hand = HandModel(mapping)
    mj_names = [hand.model.joint(j).name for j in range(hand.model.njnt)]
    assert hand.actuator_names == mj_names and (hand.act_qposadr == np.arange(16)).all()
    tips_fn = allegro_tips_fn(hand)

    n = args.frames
    q_gt = smooth_actions(hand, n, np.random.default_rng(args.seed + 1))
    k_gt = fk_keypoints(hand, q_gt)  # robot size, base_link frame = operator frame
    tip_gt = np.array([tips_fn(q) for q in q_gt])
    assert np.allclose(tip_gt, k_gt[:, ALLEGRO_KP_TIPS], atol=1e-9)
    wrist = k_gt[:, :1]
    x_h = wrist + (k_gt - wrist) / ALLEGRO_SCALE  # the "human-size" stream everybody starts from
    x_h[:, ~hand.kp_mask] = x_h[:, :1]

    def add_row(label, qs, ms, bases=None, extra=None):
        tips = np.array([tips_fn(q, None if bases is None else bases[i]) for i, q in enumerate(qs)])
        e = np.linalg.norm(tips - tip_gt, axis=-1)
        rows.append(
            {
                "method": label,
                "ms_median": float(np.median(ms)),
                "ms_p90": float(np.percentile(ms, 90)),
                "tip_err_mm": float(e.mean() * 1e3),
                "tip_err_p95_mm": float(np.percentile(e, 95) * 1e3),
                **(extra or {}),
            }
        )

    acts, ms = run_ours(hand, x_h)
    add_row("ours IK, Allegro (17 keypoints, fixed base)", acts, ms, extra={"ref": True})

    if args.no_peer:
        notes.append("(b) dex-retargeting rows skipped (--no-peer)")
        return
    try:
        import torch  # heavy optional: torch (dex-retargeting loads it; one thread, as the rest of the bench)

        torch.set_num_threads(1)
        import dex_retargeting  # noqa: F401  (heavy optional: requirements-bench.txt)
    except Exception as e:  # not installed, or a broken install
        notes.append(
            f"(b) dex-retargeting rows skipped: cannot import it ({type(e).__name__}: {e}); "
            f"install with: .venv/bin/pip install -r requirements-bench.txt"
        )
        return

    # vector: wrist -> tip vectors of the human-size stream (dex scales them by 1.6)
    vec = (x_h[:, ALLEGRO_KP_TIPS] - x_h[:, :1]).astype(np.float32)
    # position: its 8 target links (tips of T,I,M,R, then link_14/2/6/10 = human 2, 6, 10, 14) at robot size
    pos = (wrist + ALLEGRO_SCALE * (x_h - wrist))[:, [4, 8, 12, 16, 2, 6, 10, 14]].astype(np.float32)
    for label, kind, refs, override in [
        ("dex-retargeting position (offline cfg)", "position", pos, None),
        ("dex-retargeting vector (teleop cfg, LPF 0.2)", "vector", vec, None),
        ("dex-retargeting vector (no LPF)", "vector", vec, {"low_pass_alpha": -1}),
    ]:
        try:
            qs, bases, ms, rt, q_raw = run_dex(kind, urdf_dir, refs, mj_names, override)
        except Exception as e:
            notes.append(f"(b) {label} failed: {type(e).__name__}: {e}")
            continue
        names = list(rt.joint_names)
        fk_gap = check_same_fk(rt, tips_fn, q_raw, [names.index(j) for j in mj_names])
        notes.append(
            f"(b) {label}: FK cross-check at its last solution, |tips(pinocchio) - tips(MuJoCo)| "
            f"max {fk_gap * 1e3:.2g} mm" + ("  <-- MISMATCH, errors above are suspect" if fk_gap > 1e-5 else "")
        )
        add_row(label, qs, ms, bases, extra={"fk_check_mm": fk_gap * 1e3})


def print_table(title: str, rows: list) -> None:
    if not rows:
        return
    ref = next((r for r in rows if r.get("ref")), rows[0])
    print(f"\n{title}")
    w = max(len(r["method"]) for r in rows)
    print(f"{'method':<{w}}  {'ms/frame':>8}  {'p90 ms':>7}  {'vs ours':>7}  {'tip err mm':>10}  {'p95 mm':>7}")
    for r in rows:
        print(
            f"{r['method']:<{w}}  {r['ms_median']:8.3f}  {r['ms_p90']:7.3f}  {r['ms_median'] / ref['ms_median']:6.2f}x"
            f"  {r['tip_err_mm']:10.2f}  {r['tip_err_p95_mm']:7.2f}"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__
    )
    ap.add_argument("--frames", type=int, default=1000, help="frames per trajectory (default 1000, 60 fps)")
    ap.add_argument("--no-peer", action="store_true", help="skip the dex-retargeting rows")
    ap.add_argument(
        "--peer-dir",
        default=str(DEFAULT_PEER_DIR),
        help="dex-urdf robots/hands folder holding allegro_hand/ (default ../shared/peers/...)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(REPO / "bench" / "out" / "bench_ik.json"), help="JSON results file")
    args = ap.parse_args(argv)

    print(f"bench_ik: {args.frames} frames, 1 thread, numpy {np.__version__}, mujoco {mujoco.__version__}")
    rows_a = [
        self_fk_row(
            "ours IK, MPL hand (self FK, 21 kp, 6-DoF base)", HandModel("hands/mpl_right.yaml"), args.frames, args.seed
        )
        | {"ref": True}
    ]
    try:
        rows_a.append(
            self_fk_row(
                "ours IK, Shadow hand (self FK, 21 kp, 6-DoF base)",
                HandModel("hands/shadow_right.yaml"),
                args.frames,
                args.seed,
            )
        )
    except Exception as e:  # gymnasium-robotics missing
        print(f"(a) Shadow row skipped: {type(e).__name__}: {e}")
    try:
        rows_a.append(
            self_fk_row(
                "ours IK, Adroit hand (self FK, 21 kp, own 6 global joints)",
                HandModel("hands/adroit_right.yaml"),
                args.frames,
                args.seed,
            )
        )
    except Exception as e:  # gymnasium-robotics missing
        print(f"(a) Adroit row skipped: {type(e).__name__}: {e}")
    print_table("(a) our IK, own-FK trajectories (ms/frame: median of one IKSolver.solve)", rows_a)

    rows_b, notes = [], []
    bench_allegro(args, rows_b, notes)
    print_table("(b) Allegro right, one stream, tips by MuJoCo FK on the URDF (ratio: ms vs ours)", rows_b)
    for n in notes:
        print(n)

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"frames": args.frames, "a": rows_a, "b": rows_b, "notes": notes}, indent=1))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
