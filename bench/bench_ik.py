#!/usr/bin/env python3
"""IK benchmark, single core.

(a) Our IK (hand_retarget_ros.method.ik) on our MPL hand, on a smooth keypoint trajectory generated from the
    MPL model's own FK at time-varying joint angles (60 fps, base moving too): ms/frame and tip error.
    The same for the Shadow hand (config/hands/shadow_right.yaml) and the Adroit hand
    (config/hands/adroit_right.yaml, its own global joints as the base) as other embodiments.
(b) Side by side with dex-retargeting 0.5 on the right Allegro and the right LEAP hand (URDFs from
    ../shared/peers, mappings bench/allegro_right.yaml and bench/leap_right.yaml, both on a fixed base here):
    per hand one keypoint stream, from the hand's own FK at smoothly varying joint angles, in dex-retargeting's
    operator frame (= the URDF's root link frame: x palm normal, y pinky->thumb, z wrist->fingers) and
    shrunk to human size about the wrist by 1/1.6 (dex-retargeting's scaling factor for both hands), goes to
      - ours: fixed base, all 17 keypoints (our eq.-7 rescale recovers the size from bone lengths);
      - dex-retargeting "vector" (teleop config): origin-link->tip vectors, which it scales by 1.6 itself;
        once with its default low-pass filter (alpha 0.2) and once without;
      - dex-retargeting "position" (offline config, floating dummy base): the 8 target link positions,
        at robot size (its config has no scaling factor), in the same frame.
    Every solution's fingertips (the 4 tip links dex-retargeting targets) and its 15 flexion angles (of the
    mapping's keypoints, as bench_fidelity measures them) are computed with the same FK (MuJoCo on the URDF;
    dex-retargeting's joint order mapped by name, its dummy base pose applied) and compared with the
    ground truth.  ms/frame is the median wall time of one retarget call.
(c) The same two hands on human motion: the free-motion sequences of hand_pose_estimator (one subject, 30 Hz:
    finger-by-finger flexion, thumb opposition, fist / open, spread, free mix), each frame's palm turned onto the
    robot's (Kabsch on the wrist and MCPs, so the input is in the operator frame), given to our IK (fixed base) and
    to dex-retargeting's vector retargeting (teleop config, wrist->tip vectors, no low-pass filter). Fidelity as
    bench_fidelity measures it: the robot's 15 flexion angles against the human's, mean error and correlation per
    finger (hand_retarget_ros.episodes.fidelity).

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

from hand_pose_estimator.operator.free_motion import concatenate, free_motion_sequences  # noqa: E402
from hand_retarget_ros.episodes.fidelity import fidelity  # noqa: E402
from hand_retarget_ros.method.ik import IKSolver  # noqa: E402
from hand_retarget_ros.model import skeleton as sk  # noqa: E402
from hand_retarget_ros.model.hand_model import BASE_JOINTS, HandMapping, HandModel  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FPS = 60.0
PEER_SCALE = 1.6  # dex-retargeting's teleop/{allegro,leap}_hand_right.yml scaling_factor
KP_TIPS = np.array([4, 8, 12, 16])  # thumb, index, middle, ring tips (MANO order)
POS_TARGETS = [4, 8, 12, 16, 2, 6, 10, 14]  # the keypoints of dex-retargeting's position targets (offline configs)
DEFAULT_PEER_DIR = REPO.parent / "shared" / "peers" / "dex-urdf" / "robots" / "hands"


@dataclasses.dataclass
class PeerHand:
    """A hand of the side-by-side rows: its URDF under --peer-dir, our mapping, dex-retargeting's robot name, the
    4 tip links and the link the vector targets start from (both from dex-retargeting's configs)."""

    label: str
    urdf: str
    yaml: str
    robot: str  # dex_retargeting.constants.RobotName member
    tips: list[str]
    origin: str
    fixed_base: bool = False  # the mapping adds a floating base: drop it (operator frame = root link frame)


PEERS = [
    PeerHand(
        "Allegro",
        "allegro_hand/allegro_hand_right.urdf",
        "allegro_right.yaml",
        "allegro",
        ["link_15.0_tip", "link_3.0_tip", "link_7.0_tip", "link_11.0_tip"],
        "wrist",
        fixed_base=True,
    ),
    PeerHand(
        "LEAP",
        "leap_hand/leap_hand_right.urdf",
        "leap_right.yaml",
        "leap",
        ["thumb_tip_head", "index_tip_head", "middle_tip_head", "ring_tip_head"],
        "base",
        fixed_base=True,
    ),
]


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


# --- (b) Allegro, LEAP ----------------------------------------------------------------------------
def actions_qpos(hand: HandModel, actions: np.ndarray) -> np.ndarray:
    """(N, nq) qpos of a fixed-base hand at (N, n_act) actions (MuJoCo joint order)."""
    q = np.zeros((len(actions), hand.model.nq))
    hand.set_actions_qpos(q, actions)
    return q


def points_fn(hand: HandModel, tip_bodies: list[str]):
    """qpos (MuJoCo joint order) [+ a 4x4 base pose] -> ((4, 3) tip-link positions, (21, 3) keypoints)."""
    m = hand.model
    d = mujoco.MjData(m)
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in tip_bodies]
    if min(bodies) < 0:
        raise RuntimeError(f"{hand.mapping.name} lacks one of {tip_bodies}")

    def points(qpos: np.ndarray, base: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        p, k = d.xpos[bodies].copy(), hand.keypoints(d)
        if base is not None:
            p, k = p @ base[:3, :3].T + base[:3, 3], k @ base[:3, :3].T + base[:3, 3]
        return p, k

    return points


def dummy_base_pose(v: np.ndarray) -> np.ndarray:
    """dex-retargeting's dummy free joint (yourdfpy._add_dummy_joints): a chain of x, y, z prismatic
    then x, y, z revolute joints about the moving axes: T = Trans(v[:3]) · Rx · Ry · Rz."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("XYZ", v[3:6]).as_matrix()  # intrinsic x-y-z
    T[:3, 3] = v[:3]
    return T


def run_dex(kind: str, peer: PeerHand, urdf_dir: Path, refs: np.ndarray, mj_joint_names: list[str], override=None):
    # heavy optional: dex_retargeting (requirements-bench.txt; bench_peer checks first that it imports)
    from dex_retargeting.constants import HandType, RetargetingType, RobotName, get_default_config_path
    from dex_retargeting.retargeting_config import RetargetingConfig  # heavy optional: dex_retargeting

    RetargetingConfig.set_default_urdf_dir(str(urdf_dir))
    rtype = {"position": RetargetingType.position, "vector": RetargetingType.vector}[kind]
    cfg_path = get_default_config_path(getattr(RobotName, peer.robot), rtype, HandType.right)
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


def check_same_fk(retargeting, points, tips: list[str], q_dex: np.ndarray, mj_idx: list[int]) -> float:
    """Largest |tip(pinocchio, dex's own FK) - tip(MuJoCo)| at q_dex (m): validates the joint-name
    mapping and the dummy-base convention that the error evaluation relies on."""
    robot = retargeting.optimizer.robot
    names = list(retargeting.joint_names)
    robot.compute_forward_kinematics(q_dex)
    pin = np.array([robot.get_link_pose(robot.get_link_index(b))[:3, 3] for b in tips])
    dummy = [f"dummy_{a}_{k}_joint" for k in ("translation", "rotation") for a in "xyz"]
    base = dummy_base_pose(q_dex[[names.index(n) for n in dummy]]) if dummy[0] in names else None
    return float(np.abs(points(q_dex[mj_idx], base)[0] - pin).max())


def peer_model(peer: PeerHand, urdf: Path) -> HandModel:
    mapping = dataclasses.replace(HandMapping.from_yaml(REPO / "bench" / peer.yaml), mjcf=urdf.resolve())
    if peer.fixed_base:
        base = set(BASE_JOINTS) if mapping.add_base else set()  # add_base's actuators are named for its joints
        mapping = dataclasses.replace(
            mapping,
            add_base=False,
            actuators=[a for a in mapping.actuators if a not in base] if mapping.actuators else None,
            pso_box={k: v for k, v in mapping.pso_box.items() if k not in base},
            base_pos=None,
            base_quat=None,
        )
    return HandModel(mapping)


def bench_peer(args, peer: PeerHand, rows: list, notes: list) -> None:
    urdf_dir = Path(args.peer_dir)
    urdf = urdf_dir / peer.urdf
    if not urdf.is_file():
        notes.append(
            f"(b) {peer.label} skipped: URDF not found at {urdf} "
            "(the peer data in ../shared is absent; pass --peer-dir)"
        )
        return
    hand = peer_model(peer, urdf)
    mj_names = [hand.model.joint(j).name for j in range(hand.model.njnt)]
    assert hand.model.nq == len(mj_names) == hand.n_act, "a fixed-base hand of hinge joints"
    points = points_fn(hand, peer.tips)

    n = args.frames
    q_gt = actions_qpos(hand, smooth_actions(hand, n, np.random.default_rng(args.seed + 1)))
    gt = [points(q) for q in q_gt]
    tip_gt, k_gt = np.array([p for p, _ in gt]), np.array([k for _, k in gt])  # robot size, root link frame
    theta_gt = sk.joint_angles(k_gt)
    mask = hand.angle_mask > 0
    wrist = k_gt[:, :1]
    x_h = wrist + (k_gt - wrist) / PEER_SCALE  # the "human-size" stream everybody starts from
    x_h[:, ~hand.kp_mask] = x_h[:, :1]

    def add_row(label, qs, ms, bases=None, extra=None):
        got = [points(q, None if bases is None else bases[i]) for i, q in enumerate(qs)]
        tips, kps = np.array([p for p, _ in got]), np.array([k for _, k in got])
        e = np.linalg.norm(tips - tip_gt, axis=-1)
        flex = np.degrees(np.abs(sk.joint_angles(kps) - theta_gt))[:, mask]
        rows.append(
            {
                "method": f"{label}, {peer.label}",
                "ms_median": float(np.median(ms)),
                "ms_p90": float(np.percentile(ms, 90)),
                "tip_err_mm": float(e.mean() * 1e3),
                "tip_err_p95_mm": float(np.percentile(e, 95) * 1e3),
                "flex_err_deg": float(flex.mean()),
                **(extra or {}),
            }
        )

    acts, ms = run_ours(hand, x_h)
    add_row("ours IK (17 keypoints, fixed base)", actions_qpos(hand, acts), ms, extra={"ref": True})

    if args.no_peer:
        notes.append(f"(b) {peer.label}: dex-retargeting rows skipped (--no-peer)")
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

    # vector: origin-link -> tip vectors at human size (dex scales them by 1.6); the origin link need not be our
    # wrist keypoint (LEAP: the root link's origin, 19 mm from it), so they are taken from the links themselves
    origin = points_fn(hand, [peer.origin])
    o_gt = np.array([origin(q)[0][0] for q in q_gt])
    vec = ((tip_gt - o_gt[:, None]) / PEER_SCALE).astype(np.float32)
    # position: its 8 target links (tips of T,I,M,R, then the PIP-side links = human 2, 6, 10, 14) at robot size
    pos = (wrist + PEER_SCALE * (x_h - wrist))[:, POS_TARGETS].astype(np.float32)
    for label, kind, refs, override in [
        ("dex-retargeting position (offline cfg)", "position", pos, None),
        ("dex-retargeting vector (teleop cfg, LPF 0.2)", "vector", vec, None),
        ("dex-retargeting vector (no LPF)", "vector", vec, {"low_pass_alpha": -1}),
    ]:
        try:
            qs, bases, ms, rt, q_raw = run_dex(kind, peer, urdf_dir, refs, mj_names, override)
        except Exception as e:
            notes.append(f"(b) {peer.label} {label} failed: {type(e).__name__}: {e}")
            continue
        names = list(rt.joint_names)
        fk_gap = check_same_fk(rt, points, peer.tips, q_raw, [names.index(j) for j in mj_names])
        notes.append(
            f"(b) {peer.label} {label}: FK cross-check at its last solution, |tips(pinocchio) - tips(MuJoCo)| "
            f"max {fk_gap * 1e3:.2g} mm" + ("  <-- MISMATCH, errors above are suspect" if fk_gap > 1e-5 else "")
        )
        add_row(label, qs, ms, bases, extra={"fk_check_mm": fk_gap * 1e3})


def human_stream(hand: HandModel, seed: int) -> np.ndarray:
    """(T, 21, 3) human free motion, each frame's palm rotated onto the robot's palm at its neutral pose and the
    wrist put on the robot's wrist keypoint: the operator frame, at human size."""
    seqs = free_motion_sequences(30.0, seed)
    kp = concatenate(seqs).keypoints
    d = mujoco.MjData(hand.model)
    hand.set_actions_qpos(d.qpos, hand.neutral_actions)
    mujoco.mj_kinematics(hand.model, d)
    robot = hand.keypoints(d)
    palm = [j for j in sk.PALM_JOINTS if hand.kp_mask[j]]
    ref = robot[palm] - robot[0]
    out = np.empty_like(kp)
    for i, k in enumerate(kp):
        rot, _ = Rotation.align_vectors(ref, k[palm] - k[0])
        out[i] = robot[0] + rot.apply(k - k[0])
    return out


def bench_human(args, peer: PeerHand, rows: list, notes: list) -> None:
    urdf = Path(args.peer_dir) / peer.urdf
    if not urdf.is_file():
        return  # said in (b)
    hand = peer_model(peer, urdf)
    mj_names = [hand.model.joint(j).name for j in range(hand.model.njnt)]
    x = human_stream(hand, args.seed)
    points = points_fn(hand, peer.tips)

    def add_row(label: str, qs: np.ndarray, ms: np.ndarray, ref: bool = False) -> None:
        rep = fidelity(x, np.array([points(q)[1] for q in qs]), hand.kp_mask)
        rows.append(
            {
                "method": f"{label}, {peer.label}",
                "ms_median": float(np.median(ms)),
                "flex_err_deg": rep.mean_error_deg,
                "hold_still_deg": rep.hold_still_deg,
                "finger_corr": [None if not np.isfinite(c) else float(c) for c in rep.finger_corr],
                "frames": rep.n_frames,
                **({"ref": True} if ref else {}),
            }
        )

    acts, ms = run_ours(hand, x)
    add_row("ours IK (fixed base)", actions_qpos(hand, acts), ms, ref=True)
    if args.no_peer:
        return
    vec = (x[:, KP_TIPS] - x[:, :1]).astype(np.float32)
    try:
        qs, _, ms, _, _ = run_dex("vector", peer, Path(args.peer_dir), vec, mj_names, {"low_pass_alpha": -1})
    except Exception as e:  # not installed (said in (b)), or it failed on this input
        notes.append(f"(c) {peer.label} dex-retargeting vector skipped: {type(e).__name__}: {e}")
        return
    add_row("dex-retargeting vector (no LPF)", qs, ms)


def print_human_table(rows: list) -> None:
    if not rows:
        return
    print("\n(c) human free motion (1 subject, 30 Hz), operator frame: flexion fidelity against the human's")
    w = max(len(r["method"]) for r in rows)
    print(
        f"{'method':<{w}}  {'ms/frame':>8}  {'vs ours':>7}  {'flex err deg':>12}  {'hold-still deg':>14}  corr T/I/M/R"
    )
    ref = rows[0]
    for r in rows:
        if r.get("ref"):
            ref = r
        corr = "/".join("-" if c is None else f"{c:.2f}" for c in r["finger_corr"][:4])
        print(
            f"{r['method']:<{w}}  {r['ms_median']:8.3f}  {r['ms_median'] / ref['ms_median']:6.2f}x"
            f"  {r['flex_err_deg']:12.2f}  {r['hold_still_deg']:14.2f}  {corr}"
        )


def print_table(title: str, rows: list) -> None:
    if not rows:
        return
    ref = next((r for r in rows if r.get("ref")), rows[0])
    print(f"\n{title}")
    w = max(len(r["method"]) for r in rows)
    flex = any("flex_err_deg" in r for r in rows)
    head = f"{'method':<{w}}  {'ms/frame':>8}  {'p90 ms':>7}  {'vs ours':>7}  {'tip err mm':>10}  {'p95 mm':>7}"
    print(head + (f"  {'flexion err deg':>15}" if flex else ""))
    for r in rows:
        if "flex_err_deg" in r:  # each hand's rows against its own "ours" row
            ref = next((q for q in rows if q.get("ref") and q["method"].endswith(r["method"].split(", ")[-1])), ref)
        print(
            f"{r['method']:<{w}}  {r['ms_median']:8.3f}  {r['ms_p90']:7.3f}  {r['ms_median'] / ref['ms_median']:6.2f}x"
            f"  {r['tip_err_mm']:10.2f}  {r['tip_err_p95_mm']:7.2f}"
            + (f"  {r['flex_err_deg']:15.2f}" if "flex_err_deg" in r else "")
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
        help="dex-urdf robots/hands folder holding allegro_hand/ and leap_hand/ (default ../shared/peers/...)",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the joint trajectories (default 0)")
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
    for peer in PEERS:
        bench_peer(args, peer, rows_b, notes)
    print_table(
        "(b) Allegro and LEAP right, one stream per hand, tips and flexion by MuJoCo FK on the URDF "
        "(ratio: ms vs ours on that hand)",
        rows_b,
    )
    rows_c = []
    for peer in PEERS:
        bench_human(args, peer, rows_c, notes)
    print_human_table(rows_c)
    for n in notes:
        print(n)

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"frames": args.frames, "a": rows_a, "b": rows_b, "c": rows_c, "notes": notes}, indent=1))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
