"""`hand-retarget`: command-line entry point (synth, replay, info, export-urdf, bag info / recover / video / plot,
demos, play, teleop, train-hpe, train-policy, policy eval).

Every error is one line on stderr, ``hand-retarget CMD: error: ...``, and exit code 2; a Python warning is one line,
``hand-retarget CMD: warning: ...`` (no source line).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import warnings
from pathlib import Path
from typing import TextIO

from gail_policy.cli_policy import add_eval_arguments as add_policy_eval_arguments
from gail_policy.cli_policy import add_train_arguments as add_train_policy_arguments
from gail_policy.cli_policy import run_eval as run_policy_eval
from gail_policy.cli_policy import run_train as run_train_policy
from hand_pose_estimator.accuracy import joint_errors
from hand_pose_estimator.noise_registry import NOISE_NAMES, make_noise, noise_arg
from hand_pose_estimator.operator.free_motion import (
    SEQUENCE_NAMES,
    concatenate,
    free_motion_sequences,
    write_motion_bag,
)
from hand_pose_estimator.operator.synth_bag import scene_for_object, synthesize, synthesize_depth_hpe, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_pose_estimator.train import add_arguments as add_train_hpe_arguments
from hand_pose_estimator.train import run as run_train_hpe
from hand_retarget_ros import topics
from hand_retarget_ros.bags.crash_safe_writer import RecordingError
from hand_retarget_ros.bags.recovery import recover_bag
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.cli.bag import add_bag_info_arguments
from hand_retarget_ros.cli.demos import add_demos_arguments
from hand_retarget_ros.cli.teleop import add_teleop_arguments, run_teleop
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, ConfigError, find_config, load_scene
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.parameters import add_replay_flags, replay_config
from hand_retarget_ros.model.hand_model import HandMapping, HandModel
from hand_retarget_ros.ros.nodes.skeleton_player import main as play_main
from hand_retarget_ros.viz.bag_video import BagVideoOptions, bag_object, write_bag_video
from hand_retarget_ros.viz.plots import plot_bag
from hand_retarget_ros.viz.urdf_export import hand_urdf, write_hand_urdf


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--hand", default=DEFAULT_HAND, help=f"hand-mapping YAML (path, or relative to config/; default {DEFAULT_HAND})"
    )
    p.add_argument(
        "--scene",
        default=DEFAULT_SCENE,
        help=f"scene YAML with the object, table and camera->world transform (default config/{DEFAULT_SCENE})",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log every skipped frame and debug details")


def synth_free_motion(a: argparse.Namespace) -> int:
    """``synth --motion free``: the free-motion sequences of one subject (independent human hand), no object task."""
    if a.noise == "depth-hpe":
        raise ValueError("--motion free takes a skeleton noise model (depth-hpe renders the grasp demonstration only)")
    setup = load_scene(a.scene)
    names = tuple(a.sequences.split(",")) if a.sequences else SEQUENCE_NAMES
    unknown = sorted(set(names) - set(SEQUENCE_NAMES))
    if unknown:
        raise ValueError(f"--sequences: unknown {', '.join(unknown)}; choose from {', '.join(SEQUENCE_NAMES)}")
    seq = concatenate(free_motion_sequences(a.rate, a.seed, names=names))
    noise = make_noise(a.noise)
    dropped = write_motion_bag(
        a.out_bag, seq, setup.camera, setup.camera_frame_id, overwrite=a.overwrite, noise=noise, seed=a.seed
    )
    n = len(seq.keypoints)
    print(
        f"wrote {a.out_bag}: {n} skeleton frames at {a.rate:g} Hz ({n / a.rate:.1f} s), free motion "
        f"({', '.join(names)}), noise {a.noise}, {dropped} dropped frames"
    )
    return 0


def cmd_synth(a: argparse.Namespace) -> int:
    if a.motion == "free":
        return synth_free_motion(a)
    setup = load_scene(a.scene)
    scene, camera, frame_id = scene_for_object(setup.scene, a.object), setup.camera, setup.camera_frame_id
    op = OperatorConfig(seed=a.seed, rate_hz=a.rate)
    if a.noise == "depth-hpe":
        res = synthesize_depth_hpe(a.hand, scene, op, camera, progress=True)
        err = joint_errors(res.noisy_cam[~res.dropped], camera.to_camera(res.demo.skeleton_world)[~res.dropped])
        hpe = f" (HPE mean joint error {err.mean():.1f} mm)" if err.size else ""
    else:
        res = synthesize(a.hand, scene, op, make_noise(a.noise), camera)
        hpe = ""
    write_synth_bag(a.out_bag, res, camera, frame_id, overwrite=a.overwrite)
    n = len(res.demo.stamps_ns)
    print(
        f"wrote {a.out_bag}: {n} skeleton frames at {a.rate:g} Hz ({n / a.rate:.1f} s), object {a.object}, "
        f"noise {a.noise}, {int(res.dropped.sum())} dropped frames{hpe}"
    )
    return 0


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def cmd_replay(a: argparse.Namespace) -> int:
    setup = load_scene(a.scene)
    scene, camera = setup.scene, setup.camera
    if a.object is not None:
        scene = scene_for_object(scene, a.object)
    rc = replay_config(a)
    opts = ReplayOptions(
        hand=a.hand,
        scene=scene,
        camera=camera,
        retarget=rc,
        skeleton_topic=a.topic,
        object_topic=a.object_topic,
        progress=not a.no_progress,
        video=a.video,
        budget_ms=a.budget_ms,
    )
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


def cmd_info(a: argparse.Namespace) -> int:
    setup = load_scene(a.scene)
    camera, frame_id = setup.camera, setup.camera_frame_id
    info = HandModel(a.hand, setup.scene).describe()
    if a.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"hand {info['name']}  ({info['mjcf']})")
    print(f"{len(info['actuators'])} actuators (action order):")
    for i, act in enumerate(info["actuators"]):
        print(f"  {i:2d} {act['name']:<12s} [{act['lower']:+.3f}, {act['upper']:+.3f}]")
    print("keypoint sites (MANO order):")
    for k, v in info["keypoints"].items():
        print(f"  {k:<11s} {v}")
    print(f"E_task points (palm, thumb..pinky): {', '.join(str(t) for t in info['task_points'])}")
    print("scene objects:")
    for o in info["objects"]:
        print(f"  {o['name']}/{o['geom']}: {o['type']} size {o['size']}")
    print(f"camera {frame_id}: position {camera.position.tolist()}, quat wxyz {camera.quat_wxyz.round(4).tolist()}")
    return 0


def cmd_export_urdf(a: argparse.Namespace) -> int:
    hand = HandModel(a.hand)
    if a.out == "-":
        sys.stdout.write(hand_urdf(hand))
        return 0
    path = write_hand_urdf(hand, a.out)
    print(f"wrote {path}: URDF of {hand.mapping.name}, {hand.n_act} joints named as in /hand_model/joint_states")
    return 0


def cmd_bag_recover(a: argparse.Namespace) -> int:
    try:
        rep = recover_bag(a.path, a.out, force=a.force)
    except RecordingError as e:
        print(f"hand-retarget bag recover: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    if not rep.recovered:
        print(
            f"{rep.source}: complete already (metadata.yaml and indexed MCAP); nothing to do "
            f"(--force or -o OUT to rewrite)"
        )
        return 0
    span = (rep.end_ns - rep.start_ns) * 1e-9 if rep.start_ns is not None and rep.end_ns is not None else 0.0
    print(f"recovered {rep.messages} messages ({span:.2f} s) into {rep.output}")
    for problem in rep.problems:
        print(f"  source: {problem}")
    for topic, n in sorted(rep.counts.items()):
        print(f"  {topic}: {n}")
    if rep.metadata:
        m = rep.metadata
        added = " (appended to /episode/metadata)" if rep.appended_metadata else ""
        print(f"  episode {m.get('episode')}: {m.get('phase')}{added}, success {m.get('success')}")
    return 0


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` -> (width, height), each 32..1920."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 320x240, got {text!r}") from None
    if not (32 <= w <= 1920 and 32 <= h <= 1920):
        raise argparse.ArgumentTypeError(f"{text}: width and height must be within 32..1920")
    return w, h


def cmd_bag_video(a: argparse.Namespace) -> int:
    setup = load_scene(a.scene)
    shape = a.object or bag_object(a.bag)
    scene = scene_for_object(setup.scene, shape) if shape else setup.scene
    opts = BagVideoOptions(
        hand=a.hand, scene=scene, camera=setup.camera, size=a.size, max_fps=a.max_fps, progress=not a.no_progress
    )
    r = write_bag_video(a.bag, a.out, opts)
    print(
        f"wrote {r.path}: {r.frames} frames at {r.fps:.1f} fps, {r.frame_size[0]}x{r.frame_size[1]} "
        f"(states from {r.states_from}, {r.depth_images} depth images, {r.skeletons} skeletons)"
    )
    return 0


def cmd_bag_plot(a: argparse.Namespace) -> int:
    r = plot_bag(a.bag, a.out, load_scene(a.scene).camera)
    empty = [p for p, ok in r.has_data.items() if not ok]
    print(f"wrote {r.path}" + (f" (no data for: {', '.join(empty)})" if empty else ""))
    return 0


def cmd_play(a: argparse.Namespace) -> int:
    return play_main(
        overrides={
            "bag": a.bag,
            "topic": a.topic,
            "rate_scale": a.rate_scale,
            "loop": a.loop,
            "restamp": a.restamp,
            "start_delay_s": a.start_delay,
        }
    )


def cmd_teleop(a: argparse.Namespace) -> int:
    return run_teleop(a)


def cmd_train_hpe(a: argparse.Namespace) -> int:
    words = getattr(a, "command_line", [])
    a.argv = words[words.index("train-hpe") + 1 :] if "train-hpe" in words else None
    return run_train_hpe(a)


def synth_noise_arg(spec: str) -> str:
    """``synth --noise``: 'depth-hpe' or a skeleton noise spec (:func:`noise_arg`)."""
    if spec == "depth-hpe":
        return spec
    try:
        return noise_arg(spec)
    except argparse.ArgumentTypeError as e:
        unknown_model = spec.partition(":")[0] not in NOISE_NAMES
        raise argparse.ArgumentTypeError(f"{e}, or depth-hpe" if unknown_model else str(e)) from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hand-retarget",
        description="Task-oriented hand motion retargeting (IK + Hybrid PSO) onto a simulated MuJoCo hand.",
    )
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("synth", help="write a synthetic operator's grasp-and-lift demonstration as a rosbag2 (mcap)")
    s.add_argument("out_bag", help="output bag: a .mcap file or a rosbag2 directory")
    s.add_argument("--seed", type=int, default=0, help="randomises object placement, approach, timing, hand shape")
    s.add_argument("--object", choices=["sphere", "cylinder", "box"], default="sphere", help="object to grasp")
    s.add_argument(
        "--noise",
        type=synth_noise_arg,
        default="hpe",
        help="a skeleton noise model on the ground truth, NAME or NAME:key=value,... or A+B "
        f"({', '.join(NOISE_NAMES)}; docs/noise_models.md); 'hpe' (default): depth-HPE-like jitter, drifting "
        "bias, fingertip outliers, dropped frames; 'depth-hpe': the real front end -- every frame rendered by the "
        "synthetic depth camera (sensor noise on) and estimated by the shipped HPE network (~30 ms/frame on CPU)",
    )
    s.add_argument("--rate", type=float, default=60.0, help="skeleton rate in Hz (default 60, the paper's)")
    s.add_argument(
        "--motion",
        choices=["grasp", "free"],
        default="grasp",
        help="grasp: reach, grasp and lift the object (the default); free: an independent human hand moving through "
        "its range of motion (finger by finger, thumb opposition, fist, spread, wrist, a random mix), no object, "
        "for fidelity checks (`replay --method ik` and bench/bench_fidelity.py)",
    )
    s.add_argument(
        "--sequences",
        default="",
        help=f"--motion free: comma-separated subset of {','.join(SEQUENCE_NAMES)} (default: all, in that order)",
    )
    s.add_argument("--overwrite", action="store_true", help="replace OUT_BAG if it exists")
    _common(s)
    s.set_defaults(func=cmd_synth)

    r = sub.add_parser("replay", help="retarget a bag's skeleton stream through the simulator; write a bag + metrics")
    r.add_argument("in_bag", help="input bag with a geometry_msgs/PoseArray skeleton topic (21 joints, MANO order)")
    r.add_argument("out_bag", nargs="?", default=None, help="output bag (omit to only print metrics)")
    add_replay_flags(r)
    r.add_argument(
        "--budget-ms",
        type=_positive_float,
        default=None,
        help="give each frame's IK + refinement this many ms, as the live node's time budget does (the swarm stops "
        "early and the physics check is shortened or dropped to fit; the metrics count what was cut); default: the "
        "full work on every frame",
    )
    r.add_argument("--topic", default=topics.bag(topics.SKELETON), help="skeleton topic in IN_BAG")
    r.add_argument(
        "--object-topic", default=topics.bag(topics.OBJECT_POSE), help="object pose topic (optional in IN_BAG)"
    )
    r.add_argument(
        "--object", choices=["sphere", "cylinder", "box"], default=None, help="object shape (default: the scene YAML's)"
    )
    r.add_argument("--json", action="store_true", help="print the metrics as one JSON object on the last line")
    r.add_argument(
        "--video",
        default=None,
        metavar="MP4",
        help="also write this mp4 (at most 30 fps): the simulated episode rendered offscreen (MUJOCO_GL=egl) beside "
        "the camera's view of the input skeleton (and of IN_BAG's /hand_pose/skeleton_gt, where it has one), "
        "320x240 each",
    )
    r.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    r.add_argument("--overwrite", action="store_true", help="replace OUT_BAG if it exists")
    _common(r)
    r.set_defaults(func=cmd_replay)

    i = sub.add_parser("info", help="print the hand model's actuators, keypoint sites, E_task points, scene objects")
    i.add_argument("--json", action="store_true", help="print as JSON")
    _common(i)
    i.set_defaults(func=cmd_info)

    u = sub.add_parser(
        "export-urdf",
        help="write the hand's URDF (joints named as in /hand_model/joint_states, the collision geoms as "
        "primitives, keypoint sites as links) for robot_state_publisher (docs/urdf.md)",
    )
    u.add_argument("out", metavar="OUT.urdf", help="output file (parent folders are created; '-' = stdout)")
    u.add_argument(
        "--hand", default=DEFAULT_HAND, help=f"hand-mapping YAML (path, or relative to config/; default {DEFAULT_HAND})"
    )
    u.set_defaults(func=cmd_export_urdf)

    b = sub.add_parser(
        "bag",
        help="bag tools: what a bag holds; recover an unfinished recording; a recorded episode as a video or a plot",
    )
    bsub = b.add_subparsers(dest="bag_cmd", required=True)
    add_bag_info_arguments(
        bsub.add_parser(
            "info",
            help="a bag's path, storage, duration, start and end, message count, topics with types and counts, "
            "episode metadata, and whether it is complete or needs `bag recover` (as `ros2 bag info`)",
        )
    )
    br = bsub.add_parser(
        "recover",
        help="rebuild a complete rosbag2 (MCAP + metadata.yaml) from an unfinished or "
        "damaged recording, e.g. of a killed recorder_node",
    )
    br.add_argument("path", help="bag directory (metadata.yaml may be missing) or bare .mcap file")
    br.add_argument(
        "-o",
        "--out",
        default=None,
        help="write the recovered bag here (directory, or a .mcap file) and leave PATH alone; default: in place",
    )
    br.add_argument("--force", action="store_true", help="rewrite even if the bag is complete")
    br.set_defaults(func=cmd_bag_recover)
    bv = bsub.add_parser(
        "video",
        help="an mp4 of a recorded episode: the simulated hand and object rendered offscreen from the bag's "
        "/sim/state (or joint states + object pose) beside the depth image with the HPE skeleton",
    )
    bv.add_argument("bag", help="a recorded episode bag (directory or .mcap)")
    bv.add_argument("out", metavar="OUT.mp4", help="the video to write (parent folders are created)")
    bv.add_argument("--size", type=parse_size, default=(320, 240), help="one panel, WxH (default 320x240)")
    bv.add_argument(
        "--max-fps", type=float, default=30.0, help="every n-th recorded state so the video is at most this fast"
    )
    bv.add_argument(
        "--object",
        choices=["sphere", "cylinder", "box"],
        default=None,
        help="the object (default: the bag's episode metadata, else the scene YAML's)",
    )
    bv.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    _common(bv)
    bv.set_defaults(func=cmd_bag_video)
    bp = bsub.add_parser(
        "plot",
        help="a PNG of a recorded episode over time: object height with the lifting frames shaded, HPE error "
        "(with ground truth in the bag), camera->actions latency, PSO/action and HPE rates",
    )
    bp.add_argument("bag", help="a recorded episode bag (directory or .mcap)")
    bp.add_argument("out", metavar="OUT.png", help="the image to write (parent folders are created)")
    bp.add_argument(
        "--scene",
        default=DEFAULT_SCENE,
        help=f"scene YAML whose camera pose maps a skeleton in world to the camera (default config/{DEFAULT_SCENE})",
    )
    bp.set_defaults(func=cmd_bag_plot)

    dm = sub.add_parser("demos", help="demonstration bags (collect) and the imitation dataset built from them (build)")
    add_demos_arguments(dm)

    pl = sub.add_parser(
        "play",
        help="publish a bag's skeleton stream at its recorded timing (the skeleton_player "
        "node; needs the rclpy environment)",
    )
    pl.add_argument("bag", help="bag with a geometry_msgs/PoseArray skeleton topic")
    pl.add_argument("--rate-scale", type=float, default=1.0, help="playback speed factor (2 = twice as fast)")
    pl.add_argument("--loop", action="store_true", help="start over at the end instead of exiting")
    pl.add_argument(
        "--restamp",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="header.stamp = now at publish (default; --no-restamp keeps the bag's stamps)",
    )
    pl.add_argument("--topic", default=topics.bag(topics.SKELETON), help="skeleton topic in the bag and published")
    pl.add_argument("--start-delay", type=float, default=1.0, help="seconds to wait before the first frame")
    pl.set_defaults(func=cmd_play)

    t = sub.add_parser(
        "teleop",
        help="run the live graph (depth camera -> HPE, or a skeleton player; retarget, "
        "sim, optional recorder) as separate processes with a live status line",
    )
    add_teleop_arguments(t)
    t.set_defaults(func=cmd_teleop)

    th = sub.add_parser(
        "train-hpe",
        help="train the depth hand pose network on synthetic renders or a real "
        "dataset folder; writes a checkpoint + JSON report (hand_pose_estimator.train)",
    )
    add_train_hpe_arguments(th)
    th.set_defaults(func=cmd_train_hpe)

    # imitation learning (gail_policy): BC + GAIL training and policy evaluation
    tp = sub.add_parser(
        "train-policy",
        help="train the grasp policy on a Minari demonstration dataset: BC, then GAIL with TRPO; writes the "
        "checkpoint, <out>.json and CSV + PNG curves (gail_policy.cli_policy)",
    )
    add_train_policy_arguments(tp)
    tp.set_defaults(func=run_train_policy)
    po = sub.add_parser("policy", help="grasp policy tools (evaluate a checkpoint in HandRetarget/Grasp-v0)")
    posub = po.add_subparsers(dest="policy_cmd", required=True)
    pe = posub.add_parser("eval", help="roll the policy out from held-out initial conditions; print the success rate")
    add_policy_eval_arguments(pe)
    pe.set_defaults(func=run_policy_eval)
    return p


def check_model_file(a: argparse.Namespace) -> None:
    """``--hand``'s MJCF / URDF exists: else a ConfigError naming it and the hand YAML that points to it (the hand
    model would only name the model file). Other mistakes of the YAML are left to the command, in its order."""
    hand = getattr(a, "hand", None)
    if not isinstance(hand, str):
        return
    try:
        path = find_config(hand)
        mapping = HandMapping.from_yaml(path)
    except (ConfigError, OSError, ValueError):
        return
    if not Path(mapping.mjcf).is_file():
        raise ConfigError(f"model file {mapping.mjcf} not found", path, "mjcf")


def _warning_line(cmd: str, message: Warning | str, *_where: object, file: TextIO | None = None, **_: object) -> None:
    """``warnings.showwarning`` of the CLI: one line, no source line."""
    text = " ".join(str(message).split())
    print(f"hand-retarget {cmd}: warning: {text}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    a.command_line = list(sys.argv[1:] if argv is None else argv)  # train-hpe records it
    logging.basicConfig(level=logging.WARNING, format="[%(levelname)s] %(name)s: %(message)s", stream=sys.stderr)
    logging.getLogger("hand_retarget_ros").setLevel(logging.DEBUG if getattr(a, "verbose", False) else logging.INFO)
    with warnings.catch_warnings():  # restored on return (main called in-process, e.g. by the tests)
        warnings.showwarning = lambda *w, **kw: _warning_line(a.cmd, *w, **kw)
        return _run(a)


def _run(a: argparse.Namespace) -> int:
    try:
        check_model_file(a)
        return a.func(a)
    # a ConfigError names the file and key (as the nodes do); a library's message may span lines: one line here
    except (ConfigError, BagError, ValueError, FileNotFoundError, FileExistsError, OSError) as e:
        print(f"hand-retarget {a.cmd}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
