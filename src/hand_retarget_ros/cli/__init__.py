"""`hand-retarget`: command-line entry point (synth, replay, replay-batch, info, export-urdf, bag info / recover /
video / plot, demos, play, teleop, train-hpe, train-policy, policy eval).

Every error is one line on stderr, ``hand-retarget CMD: error: ...``, and exit code 2; a Python warning is one line,
``hand-retarget CMD: warning: ...`` (no source line). Each subcommand's handler is ``cmd_<subcommand>``.

- ``__init__``: ``main``, ``build_parser``, and the small subcommands (info, export-urdf, play).
- ``arguments``: arguments more than one subcommand takes (``--hand``/``--scene``, ``--object``, sizes).
- ``synth``, ``replay``: a synthetic demonstration bag; a bag through the optimiser offline.
- ``replay_batch``: many bags x parameter settings through replay, in-process or on Ray.
- ``bag``: bag info / recover / video / plot.
- ``demos``, ``teleop``: demonstration collection and the dataset; the live graph with its status line.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import warnings
from pathlib import Path
from typing import TextIO

import numpy as np

from gail_policy.cli_policy import add_eval_arguments as add_policy_eval_arguments
from gail_policy.cli_policy import add_train_arguments as add_train_policy_arguments
from gail_policy.cli_policy import cmd_policy_eval, cmd_train_policy
from hand_pose_estimator.train import add_arguments as add_train_hpe_arguments
from hand_pose_estimator.train import cmd_train_hpe
from hand_retarget_ros import topics
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.cli.arguments import add_hand_scene_arguments
from hand_retarget_ros.cli.bag import add_bag_arguments
from hand_retarget_ros.cli.demos import add_demos_arguments
from hand_retarget_ros.cli.replay import add_replay_arguments
from hand_retarget_ros.cli.replay_batch import add_replay_batch_arguments
from hand_retarget_ros.cli.synth import add_synth_arguments
from hand_retarget_ros.cli.teleop import add_teleop_arguments, cmd_teleop
from hand_retarget_ros.config import DEFAULT_HAND, ConfigError, find_config, load_scene
from hand_retarget_ros.model.hand_model import HandMapping, HandModel
from hand_retarget_ros.model.servos import TRACKING_LIMIT, hand_servos, kinematic_tracking
from hand_retarget_ros.ros.nodes.skeleton_player import main as play_main
from hand_retarget_ros.viz.urdf_export import hand_urdf, write_hand_urdf


def cmd_info(a: argparse.Namespace) -> int:
    setup = load_scene(a.scene)
    camera, frame_id = setup.camera, setup.camera_frame_id
    hand = HandModel(a.hand, setup.scene)
    info = hand.describe()
    info["servos"] = [s.as_dict() for s in hand_servos(hand)]
    info["tracking"] = kinematic_tracking(hand).as_dict()
    info["tip_stiffness"] = [None if not np.isfinite(k) else float(k) for k in hand.tip_stiffness()]
    if a.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"hand {info['name']}  ({info['mjcf']})")
    print(f"{len(info['actuators'])} actuators (action order), range, servo frequency and damping ratio at neutral:")
    width = max(12, *(len(act["name"]) for act in info["actuators"]))
    for i, (act, servo) in enumerate(zip(info["actuators"], info["servos"])):
        dyn = f"{servo['hz']:5.1f} Hz, {servo['damping_ratio']:.2f}" if servo["kp"] > 0 else "not a position servo"
        notes = "".join(f"; {n}" for n in servo["notes"])
        print(f"  {i:2d} {act['name']:<{width}s} [{act['lower']:+.3f}, {act['upper']:+.3f}]  {dyn}{notes}")
    for c in info["couplings"]:
        terms = " + ".join(f"{v:g}·{n}" for n, v in c["terms"].items())
        print(
            f"  coupling {c['name']} ({c['source']}): {c['lower']:g} <= {terms} <= {c['upper']:g} (actions kept on it)"
        )
    for mm in info["mimic"]:
        print(f"  {mm['joint']} follows {mm['follows']}: {mm['offset']:g} + {mm['multiplier']:g}·{mm['follows']}")
    tr = info["tracking"]
    mm = ["-" if v is None else f"{1000 * v:.1f}" for v in tr["p50_m"]]
    mm95 = ["-" if v is None else f"{1000 * v:.1f}" for v in tr["p95_m"]]
    print(
        f"kinematic vs physical rest ({tr['samples']} random actions held {tr['seconds']:g} s in free space), palm "
        f"and thumb..little tips, mm: p50 {'/'.join(mm)}, p95 {'/'.join(mm95)}"
    )
    stiff = ["-" if k is None else f"{k:.0f}" for k in info["tip_stiffness"]]
    print(f"fingertip stiffness in its softest direction, the base held (thumb..little, N/m): {'/'.join(stiff)}")
    if tr["flagged"]:
        worst = ", ".join(f"{j['name']} {j['mean_error']:.3f}" for j in tr["worst_joints"])
        print(
            f"  the median exceeds {1000 * TRACKING_LIMIT:g} mm: the optimiser aims where the hand does not go "
            f"(joints farthest from their targets: {worst}); look for a coupling or servos too weak for the fingers"
        )
    print("keypoint sites (MANO order):")
    for k, v in info["keypoints"].items():
        print(f"  {k:<11s} {v}")
    print(f"E_task points (palm, thumb..pinky): {', '.join(str(t) for t in info['task_points'])}")
    own = "collide with each other as the file says" if info["self_collision"] else "collide with the scene only"
    print(f"the hand's geoms {own} (self_collision)")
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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hand-retarget",
        description="Task-oriented hand motion retargeting (IK + Hybrid PSO) onto a simulated MuJoCo hand.",
    )
    sub = p.add_subparsers(dest="cmd", required=True)

    add_synth_arguments(sub)
    add_replay_arguments(sub)
    add_replay_batch_arguments(sub)

    i = sub.add_parser("info", help="print the hand model's actuators, keypoint sites, E_task points, scene objects")
    i.add_argument("--json", action="store_true", help="print as JSON")
    add_hand_scene_arguments(i)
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

    add_bag_arguments(sub)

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
    tp.set_defaults(func=cmd_train_policy)
    po = sub.add_parser("policy", help="grasp policy tools (evaluate a checkpoint in HandRetarget/Grasp-v0)")
    posub = po.add_subparsers(dest="policy_cmd", required=True)
    pe = posub.add_parser("eval", help="roll the policy out from held-out initial conditions; print the success rate")
    add_policy_eval_arguments(pe)
    pe.set_defaults(func=cmd_policy_eval)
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
