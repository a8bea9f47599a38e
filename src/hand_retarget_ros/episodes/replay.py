"""Offline replay: a bag's skeleton stream -> IK / PSO / Hybrid PSO -> simulated hand -> output bag
+ grasp metrics.  The simulator steps at the bag's rate (stamp differences)."""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hand_retarget_ros import topics
from hand_retarget_ros.bags.read import SkeletonBag, read_skeleton_bag
from hand_retarget_ros.bags.typestore import POSE_ARRAY, BagError
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_INTRINSICS
from hand_retarget_ros.episodes.metrics import MetricsConfig, episode_metrics
from hand_retarget_ros.method.budget import Deadline
from hand_retarget_ros.method.in_flight import InFlight
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import WORLD_FRAMES
from hand_retarget_ros.viz.episode_video import PANEL_SIZE, EpisodeVideo

log = logging.getLogger("hand_retarget_ros.episodes.replay")


@dataclass
class ReplayOptions:
    hand: str = DEFAULT_HAND
    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: sk.CameraExtrinsics = field(default_factory=sk.CameraExtrinsics)
    retarget: RetargetConfig = field(default_factory=RetargetConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    skeleton_topic: str = topics.bag(topics.SKELETON)
    object_topic: str = topics.bag(topics.OBJECT_POSE)
    progress: bool = True
    # mp4 path: the episode rendered offscreen (MUJOCO_GL=egl) beside the camera's view of the skeleton (and of the
    # bag's ground truth), as `hand-retarget bag video` draws a recorded episode (hand_retarget_ros.viz.episode_video)
    video: str | None = None
    # also write /sim/state (full physics state + ctrl after each step, docs/contracts.md) and /sim/initial_state
    # (the same layout, once: the state the first step starts from) into the output bag: what an episode needs
    # to be reproduced (gail_policy.demos)
    record_state: bool = False
    # ms per frame for IK + refinement, as the live node's budget (budget.py; None = the full work): what the live
    # loop's cuts alone cost, without its delays
    budget_ms: float | None = None
    # ms from the state a frame is refined against to the moment its answer reaches the simulator, as live (0 =
    # none: each answer applies to the state it was computed from); ``lookahead`` compensates it as the live
    # node does (in_flight.py), rolling the state through the answers still in flight
    delay_ms: float = 0.0
    lookahead: bool = True


@dataclass
class ReplayResult:
    metrics: dict
    object_z: np.ndarray
    contact: np.ndarray
    actions: np.ndarray
    initial_state: np.ndarray | None = None  # /sim/state layout (state + ctrl) before the first step


#: the ground-truth skeleton topic that ``replay --video`` draws where the input bag has it
GT_TOPIC = topics.bag(topics.SKELETON_GT)


def advance_with_delay(sim: Simulator, pending: deque, start: float, end: float, steps: list[int]) -> bool:
    """Step ``sim`` from simulated time ``start`` to ``end``, applying each ``pending`` answer when it lands (one
    landing at ``end`` too: the next frame's state then holds it in its ctrl, as ``InFlight.schedule`` expects);
    whole steps counted from the first in ``steps[0]``, so that short segments add up instead of each rounding to
    a step.  False if a step was unstable (the scene was reset)."""
    ok = True
    while pending and pending[0][0] <= end:
        land, a = pending.popleft()
        n = int(round(max(land, start) / sim.dt)) - steps[0]
        if n > 0:
            ok = sim.step(n * sim.dt) and ok
            steps[0] += n
        sim.apply(a)
    n = int(round(end / sim.dt)) - steps[0]
    if n > 0:
        ok = sim.step(n * sim.dt) and ok
        steps[0] += n
    return ok


def replay_frames(
    bag: SkeletonBag,
    opts: ReplayOptions,
    writer: BagWriter | None = None,
    truth: dict[int, np.ndarray] | None = None,
) -> ReplayResult:
    """Retarget ``bag``'s frames through the simulator (into ``writer``, if any); ``truth``: ground-truth joints
    by stamp (camera frame) that the video draws beside the skeleton."""
    hand = HandModel(opts.hand, opts.scene)
    sim = Simulator(hand, opts.retarget.weights)
    obj_pos, obj_quat = bag.object_pose if bag.object_pose is not None else (None, None)
    sim.reset(obj_pos, obj_quat)
    rt = Retargeter(hand, opts.retarget)
    n = len(bag.frames)
    stamps = np.array([f.stamp_ns for f in bag.frames], dtype=np.int64)
    period = 1.0 / bag.rate_hz
    actions = hand.neutral_actions.copy()
    started = False
    obj_z, contact, acts = np.empty(n), np.empty((n, 6)), np.empty((n, hand.n_act))
    skipped = empty = 0
    iters = evals = gated = 0
    cuts: dict[str, int] = {}
    video = None
    initial_state = None
    if opts.video:
        every = max(1, int(round(bag.rate_hz / 30)))
        lookat = (*sim.object_pose()[0][:2], 0.14)
        video = EpisodeVideo(
            opts.video,
            hand.model,
            bag.rate_hz / every,
            every,
            PANEL_SIZE,
            Intrinsics.from_yaml(DEFAULT_INTRINSICS),
            lookat,
            0.8,
        )
    delay = opts.delay_ms * 1e-3
    pending: deque[tuple[float, np.ndarray]] = deque()  # (simulated time it lands, answer), with a delay
    in_flight = InFlight(keep_s=delay + 10 * period)
    t_sim, steps = 0.0, [0]  # simulated time since the start; whole steps taken (a list: advance_with_delay updates it)
    t0 = time.perf_counter()
    for k, fr in enumerate(tqdm(bag.frames, desc="replay", unit="frame", disable=not opts.progress)):
        dt = (stamps[k + 1] - stamps[k]) * 1e-9 if k + 1 < n else period
        dt = float(np.clip(dt, 0.0, 10 * period))
        x = None
        if fr.error is not None:
            skipped += 1
            log.warning("frame %d (stamp %d): %s; holding the last actions", k, fr.stamp_ns, fr.error)
        elif fr.joints is None:
            empty += 1
        else:
            x = fr.joints if fr.frame_id in WORLD_FRAMES else opts.camera.to_world(fr.joints)
            err = sk.validate(x)
            if err is not None:
                skipped += 1
                log.warning("frame %d (stamp %d): %s; holding the last actions", k, fr.stamp_ns, err)
                x = None
        if x is not None:
            t_frame = time.perf_counter()
            state = sim.get_state() if started else None
            target = rt.prepare(x, state)
            if not started:  # place the hand at the first pose instead of flinging it there
                sim.reset(obj_pos, obj_quat, actions=target.center)
                started = True
                state = sim.get_state()
            elif delay > 0 and opts.lookahead and rt.pso is not None:
                ctrl = sim.data.ctrl[hand.act_ids].copy()
                state = rt.predict(state, in_flight.schedule(t_sim, ctrl, t_sim + delay))
            deadline = None if opts.budget_ms is None else Deadline.after(opts.budget_ms * 1e-3, t_frame)
            res = rt.refine(target, state, deadline=deadline)
            if deadline is not None:
                for what in deadline.cut:
                    cuts[what] = cuts.get(what, 0) + 1
            actions = res.actions
            if delay > 0:
                pending.append((t_sim + delay, actions))
                in_flight.add(t_sim + delay, actions)
            iters += res.iterations
            evals += res.evaluations
            gated += res.gated
        if initial_state is None:
            initial_state = sim.full_state()
            if writer is not None and opts.record_state:
                writer.write_float_array(
                    topics.bag(topics.SIM_INITIAL_STATE), fr.stamp_ns, initial_state, label=sim.full_state_label
                )
        if delay == 0:
            sim.apply(actions)
            ok = sim.step(dt)
        else:
            ok = advance_with_delay(sim, pending, t_sim, t_sim + dt, steps)
        if not ok:
            log.error("frame %d: simulation became unstable; scene reset", k)
        t_sim += dt
        acts[k] = actions
        obj_pos_now, obj_quat_now = sim.object_pose()
        obj_z[k] = obj_pos_now[2]
        contact[k] = sim.contact_distances()
        if video is not None:
            lift_cm = 100 * (obj_z[k] - sim.object_rest_z)
            cam_joints = None
            if fr.joints is not None:
                cam_joints = opts.camera.to_camera(fr.joints) if fr.frame_id in WORLD_FRAMES else fr.joints
            gt = (truth or {}).get(fr.stamp_ns)
            err = (
                f"  err {np.linalg.norm(cam_joints - gt, axis=1).mean() * 1000:.1f} mm"
                if cam_joints is not None and gt is not None
                else ""
            )
            video.add(
                sim.data,
                f"{opts.retarget.method}  t={k / bag.rate_hz:4.2f}s  lift={lift_cm:+.1f}cm",
                skeleton=cam_joints,
                truth=gt,
                camera_text="skeleton" + err,
            )
        if writer is not None:
            q, qd = sim.joint_state()
            writer.write_joint_state(topics.bag(topics.ACTIONS), fr.stamp_ns, hand.actuator_names, actions)
            writer.write_joint_state(topics.bag(topics.JOINT_STATES), fr.stamp_ns, hand.actuator_names, q, qd)
            writer.write_pose_array(topics.bag(topics.KEYPOINTS), fr.stamp_ns, sim.keypoints(), "world")
            writer.write_pose_stamped(topics.bag(topics.OBJECT_POSE), fr.stamp_ns, obj_pos_now, obj_quat_now, "world")
            writer.write_float_array(
                topics.bag(topics.CONTACT_DISTANCES),
                fr.stamp_ns,
                contact[k],
                label="palm,thumb,index,middle,ring,pinky",
            )
            if opts.record_state:
                writer.write_float_array(
                    topics.bag(topics.SIM_STATE), fr.stamp_ns, sim.full_state(), label=sim.full_state_label
                )
    wall = time.perf_counter() - t0
    rt.close()
    if video is not None:
        video.close()
        log.info("wrote %s (%d frames)", opts.video, video.frames)
    m = episode_metrics(obj_z, sim.object_rest_z, contact, opts.metrics)
    m.update(
        {
            "fps": n / wall if wall > 0 else float("inf"),
            "skipped_frames": skipped,
            "empty_frames": empty,
            "method": opts.retarget.method,
            "eval": opts.retarget.eval_mode,
            "mean_pso_iterations": iters / max(1, n - skipped - empty),
            # frames whose budget (--budget-ms) cut each thing (budget.CUTS); {} without a budget
            "budget_cuts": cuts,
            "evaluations": evals,
            "gated_frames": int(gated),
            "sim_resets": sim.resets,
            "delay_ms": opts.delay_ms,
        }
    )
    return ReplayResult(m, obj_z, contact, acts, initial_state)


def replay_bag(
    in_bag: str | Path, out_bag: str | Path | None, opts: ReplayOptions, overwrite: bool = False
) -> ReplayResult:
    bag = read_skeleton_bag(in_bag, opts.skeleton_topic, opts.object_topic)
    if not bag.frames:
        raise BagError(f"{in_bag}: topic {opts.skeleton_topic} has no messages")
    truth = None
    if opts.video and bag.topics.get(GT_TOPIC) == POSE_ARRAY:
        truth = {
            f.stamp_ns: opts.camera.to_camera(f.joints) if f.frame_id in WORLD_FRAMES else f.joints
            for f in read_skeleton_bag(in_bag, GT_TOPIC).frames
            if f.joints is not None
        }
    if out_bag is None:
        return replay_frames(bag, opts, truth=truth)
    with BagWriter(out_bag, overwrite=overwrite) as w:
        return replay_frames(bag, opts, w, truth)
