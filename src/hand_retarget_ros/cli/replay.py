"""`hand-retarget replay`: a bag's skeleton stream through IK + Hybrid PSO and the simulator, offline."""

from __future__ import annotations

import argparse
import json

from hand_pose_estimator.operator.synth_bag import scene_for_object
from hand_retarget_ros import topics
from hand_retarget_ros.cli.arguments import OBJECT_SHAPES, add_hand_scene_arguments
from hand_retarget_ros.config import load_scene
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.replay_flags import add_replay_flags, replay_config


def add_replay_arguments(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser("replay", help="retarget a bag's skeleton stream through the simulator; write a bag + metrics")
    r.add_argument("in_bag", help="input bag with a geometry_msgs/PoseArray skeleton topic (21 joints, MANO order)")
    r.add_argument("out_bag", nargs="?", default=None, help="output bag (omit to only print metrics)")
    add_method_arguments(r)
    r.add_argument("--json", action="store_true", help="print the metrics as one JSON object on the last line")
    r.add_argument(
        "--video",
        default=None,
        metavar="MP4",
        help="also write this mp4 (at most 30 fps): the simulated episode rendered offscreen (MUJOCO_GL=egl) beside "
        "the camera's view of the input skeleton (and of IN_BAG's /hand_pose/skeleton_gt, where it has one), "
        "640x480 each, the view following the hand",
    )
    r.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    r.add_argument("--overwrite", action="store_true", help="replace OUT_BAG if it exists")
    add_hand_scene_arguments(r)
    r.set_defaults(func=cmd_replay)


def add_method_arguments(r: argparse.ArgumentParser) -> None:
    """The method flags (the parameter table's), ``--budget-ms``, the topics and ``--object``: what replay and
    replay-batch share."""
    add_replay_flags(r)
    r.add_argument(
        "--budget-ms",
        type=_positive_float,
        default=None,
        help="give each frame's IK + refinement this many ms, as the live node's time budget does (the swarm stops "
        "early and the physics check is shortened or dropped to fit; the metrics count what was cut); default: the "
        "full work on every frame",
    )
    r.add_argument(
        "--delay-ms",
        type=_non_negative_float,
        default=0.0,
        help="land each frame's answer this many ms after the state it was refined against, as the live loop's "
        "delay does (the state's age plus the compute time; the simulator follows the previous answer meanwhile); "
        "default 0: each answer applies to the state it was computed from",
    )
    r.add_argument(
        "--lookahead",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="with --delay-ms: refine against the state rolled forward through the answers still in flight to "
        "when this answer lands, as retarget_node's `lookahead` parameter (its default) does",
    )
    r.add_argument("--topic", default=topics.bag(topics.SKELETON), help="skeleton topic in IN_BAG")
    r.add_argument(
        "--object-topic", default=topics.bag(topics.OBJECT_POSE), help="object pose topic (optional in IN_BAG)"
    )
    r.add_argument("--object", choices=OBJECT_SHAPES, default=None, help="object shape (default: the scene YAML's)")


def replay_options(a: argparse.Namespace, progress: bool = True, video: str | None = None) -> ReplayOptions:
    """The ``ReplayOptions`` of :func:`add_method_arguments`' flags and ``--hand`` / ``--scene``."""
    setup = load_scene(a.scene)
    scene, camera = setup.scene, setup.camera
    if a.object is not None:
        scene = scene_for_object(scene, a.object)
    return ReplayOptions(
        hand=a.hand,
        scene=scene,
        camera=camera,
        retarget=replay_config(a),
        skeleton_topic=a.topic,
        object_topic=a.object_topic,
        progress=progress,
        video=video,
        budget_ms=a.budget_ms,
        delay_ms=a.delay_ms,
        lookahead=a.lookahead,
    )


def _finite_float(text: str, low: float, strict: bool) -> float:
    """``text`` as a finite float above ``low`` (``strict``) or at least ``low``, else an argparse error."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v < float("inf") and (v > low if strict else v >= low)):
        raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low:g} and finite, got {text}")
    return v


def _positive_float(text: str) -> float:
    return _finite_float(text, 0.0, strict=True)


def _non_negative_float(text: str) -> float:
    return _finite_float(text, 0.0, strict=False)


def cmd_replay(a: argparse.Namespace) -> int:
    opts = replay_options(a, progress=not a.no_progress, video=a.video)
    res = replay_bag(a.in_bag, a.out_bag, opts, overwrite=a.overwrite)
    m = res.metrics
    print(
        f"{m['frames']} frames, {m['skipped_frames']} skipped, {m['empty_frames']} without hand | "
        f"{m['method']}/{m['eval']} | lifting ratio {m['lifting_ratio']:.3f} "
        f"({m['lifting_frames']}/{m['interest_frames']} frames of interest) | success {m['success']} | "
        f"max lift {m['max_lift'] * 100:.1f} cm | {m['fps']:.1f} frames/s"
    )
    if a.out_bag:
        print(f"wrote {a.out_bag}")
    if a.json:
        print(json.dumps(m))
    return 0
