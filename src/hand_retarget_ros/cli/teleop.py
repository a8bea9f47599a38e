"""`hand-retarget teleop`: the command line of the launcher (:mod:`hand_retarget_ros.launcher`) -- its
arguments, and the run's summary printed.

Starts ``sim_node``, ``retarget_node``, optionally ``recorder_node`` (``--record``) and the front end of
``--source``, waits until they are connected, then streams (see :mod:`hand_retarget_ros.launcher.session`).
While it runs, the launcher's monitor node prints one status line (carriage-return updated on a
terminal): actions rate, the retarget node's own actions rate (``/diagnostics``: one action per skeleton),
latency (now minus the actions' header stamp, which is the skeleton's publish time: the player restamps),
object height
above rest and the lifting state. Ctrl-C (or ``--duration``, or the end of the bag) stops the
children in order -- player, retarget, recorder, sim -- with SIGINT, then SIGTERM / SIGKILL after a
timeout. At the end it prints the recorded bags and their metrics (from the recorder's stop
metadata, and with ``--replay`` from replaying the bag offline through IK + Hybrid PSO); with ``--pictures``
it writes beside each bag its video (:func:`~hand_retarget_ros.viz.bag_video.write_bag_video`) and its plot
over time (:func:`~hand_retarget_ros.viz.plots.plot_bag`) and prints their paths last.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

import yaml

from hand_pose_estimator.noise_registry import NOISE_NAMES, noise_arg
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.cli.arguments import OBJECT_SHAPES
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, ConfigError, load_scene
from hand_retarget_ros.launcher import (
    CLEAN_EXIT,
    GRAPH,
    GT_TOPIC,
    SOURCES,
    Teleop,
    TeleopError,
    TeleopOptions,
    analyse_bag,
    live_retarget_config,
    pin,
)
from hand_retarget_ros.viz.bag_video import BagVideoOptions, default_out, write_bag_video
from hand_retarget_ros.viz.plots import plot_bag


def parse_param(text: str) -> tuple[str, str, Any]:
    """``NODE:NAME:=VALUE`` (VALUE as YAML) -> (node, name, value)."""
    try:
        target, value = text.split(":=", 1)
        node, name = target.split(":", 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NODE:NAME:=VALUE, got {text!r}") from None
    if node not in GRAPH:
        raise argparse.ArgumentTypeError(f"unknown node {node!r} (one of {', '.join(GRAPH.names)})")
    return node, name, yaml.safe_load(value) if value else ""


def add_teleop_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--source",
        choices=SOURCES,
        default=None,
        help="what feeds the graph: synthetic = camera_node rendering the synthetic operator as a depth "
        "camera sees it, then hpe_node (the default; the camera also publishes the ground truth and "
        "the HPE error is reported); file = camera_node playing --input, then hpe_node; realsense = "
        "a RealSense, then hpe_node; skeleton = skeleton_player playing --bag or a synthesised "
        "skeleton bag (no camera, no HPE; implied by --bag); policy = policy_node, the trained grasp policy "
        "(--checkpoint), drives the sim for --episodes episodes, each from a start state it publishes on "
        "/sim/initial_state (no retargeting; docs/imitation.md)",
    )
    p.add_argument(
        "--bag",
        default=None,
        help="skeleton bag to play (source skeleton; default: synthesise an "
        "operator with the --noise model into a temporary directory)",
    )
    p.add_argument(
        "--input",
        default=None,
        metavar="PATH",
        help="source file: a folder of 16-bit PNG depth frames (+ intrinsics.yaml) or a bag with "
        "/camera/depth/image_raw",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop S seconds after the first skeleton frame (default: at the end of the bag, or Ctrl-C)",
    )
    p.add_argument("--record", action="store_true", help="run recorder_node: one bag per episode under --output-dir")
    p.add_argument(
        "--loop",
        action="store_true",
        help="start the stream again at its end (a new episode per pass; the synthetic camera uses the next "
        "seed each pass, camera_node loop_seed_step): runs until --duration or Ctrl-C",
    )
    p.add_argument(
        "--record-depth",
        action="store_true",
        help="the recorder also records /camera/depth/image_raw and camera_info (large bags)",
    )
    p.add_argument(
        "--method",
        choices=["ik", "pso", "hybrid"],
        default=None,
        help="retarget method (default: config/retarget_node.yaml's)",
    )
    p.add_argument(
        "--eval",
        choices=["kinematic", "physics"],
        default=None,
        dest="eval_mode",
        help="PSO particle evaluation (default: config/retarget_node.yaml's)",
    )
    p.add_argument(
        "--param",
        action="append",
        type=parse_param,
        default=[],
        metavar="NODE:NAME:=VALUE",
        help="a parameter override, e.g. retarget_node:swarm:=10 (repeatable)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="synthetic operator seed: object placement, motion and (source synthetic) hand shape; source "
        "policy: the episodes' start states, as `hand-retarget policy eval --seed` chooses them",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=1,
        help="source policy: episodes to run (default 1), each the checkpoint environment's episode length",
    )
    p.add_argument(
        "--checkpoint",
        default=None,
        help="source policy: policy checkpoint (default: the shipped models/grasp_policy.pt); its "
        "heldout_initial_states are the episodes' start states",
    )
    p.add_argument(
        "--sigma",
        type=float,
        default=0.0,
        help="source policy: std of the uniform noise on each start state (hand joints and object x, y, in m / rad; "
        "GraspEnv.perturb, as `policy eval --sigma`; default 0)",
    )
    p.add_argument(
        "--episode-s",
        type=float,
        default=None,
        help="source policy: episode length in s of simulated time (default: the checkpoint environment's "
        "max_steps control steps, 5.1 s for the shipped policy)",
    )
    p.add_argument(
        "--object",
        choices=OBJECT_SHAPES,
        default=None,
        help="object (synthetic operator and sim; default: the scene's)",
    )
    p.add_argument(
        "--hand",
        default=None,
        help="hand-mapping YAML of the simulated hand (path, or relative to config/; default "
        f"{DEFAULT_HAND}): sim_node and retarget_node model it, the skeleton source's synthetic operator "
        "grasps with it; the synthetic depth camera still renders the default hand's human operator",
    )
    p.add_argument(
        "--noise",
        type=noise_arg,
        default="hpe",
        help="source skeleton: the noise model on the synthetic skeleton, NAME or NAME:key=value,... "
        f"({', '.join(NOISE_NAMES)}; hpe: ~17 mm; docs/noise_models.md); source synthetic: none = a clean depth "
        "image, any other = the depth sensor noise model",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        help="stream rate in Hz (default: 60 for the skeleton source, camera_node.yaml's 30 for a camera)",
    )
    p.add_argument("--output-dir", default="bags", help="where the recorder writes its bags (default bags/)")
    p.add_argument(
        "--replay", action="store_true", help="at the end, also replay each recorded bag offline and print its metrics"
    )
    p.add_argument(
        "--pictures",
        action="store_true",
        help="at the end, write beside each recorded bag BAG.mp4 (the simulated episode rendered offscreen beside "
        "the depth image -- with --record-depth -- and the HPE skeleton) and BAG.png (object height and lifting, "
        "HPE error, latency, rates over time), and print their paths",
    )
    p.add_argument(
        "--foxglove",
        default=None,
        metavar="[HOST:]PORT",
        help="also run foxglove_node: a Foxglove WebSocket server at HOST:PORT (HOST default 127.0.0.1, this machine "
        "only; 0.0.0.0: every interface) serving the 3D scene, the frames, the depth image with the skeleton, the "
        "object height and the rates; the URL to open in the Foxglove app is printed at the start "
        "(config/foxglove_layout.json is a layout for it; docs/usage.md)",
    )
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or random)")
    p.add_argument(
        "--namespace",
        default="",
        help="ROS namespace of every node (e.g. left: /left/hand_pose/skeleton ...; /tf, /tf_static, /diagnostics "
        "and /clock stay global); the bags store the names without it (default: the root namespace)",
    )
    p.add_argument("--log-dir", default=None, help="the nodes' logs (default: a temporary directory, kept on error)")
    p.add_argument(
        "--status",
        choices=["auto", "line", "lines", "off"],
        default="auto",
        help="live status: line = one carriage-return-updated line, lines = a line every 2 s "
        "(auto: line on a terminal)",
    )
    p.add_argument("--startup-timeout", type=float, default=60.0, help="s to wait for the nodes to connect")
    p.add_argument(
        "--cpus",
        type=int,
        default=0,
        help="pin the whole graph (this command and every node) to the first N CPUs, as `taskset -c 0..N-1` does: "
        "what a loaded or slower computer looks like (default 0: no pinning)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on the last line")


def hpe_line(h: dict[str, Any], ms: float | None = None) -> str:
    """One line of an HPE accuracy summary (hand_pose_estimator.accuracy.summarize)."""
    if not h.get("detected"):
        return f"no hand found in {h['frames']} frames"
    fingers = ", ".join(f"{k} {v:.1f}" for k, v in h["per_finger_mm"].items())
    skipped = (
        f" ({h['unanswered']} of {h['camera_frames']} camera frames dropped while the HPE was busy)"
        if h.get("unanswered")
        else ""
    )
    return (
        f"mean joint error {h['mean_mm']:.1f} mm (median {h['median_mm']:.1f}; {fingers}), hand found in "
        f"{h['detected']}/{h['frames']} frames{skipped}; max error < 20 mm in {100 * h['frac_max_below_20mm']:.0f} %, "
        f"< 40 mm in {100 * h['frac_max_below_40mm']:.0f} %" + (f"; {ms:.1f} ms/frame" if ms else "")
    )


def write_pictures(bag: str, scene_yaml: str | None, hand: str | None) -> dict[str, Any]:
    """``--pictures`` of one recorded bag: ``{"video": BAG.mp4, "video_frames": n, "plot": BAG.png}``."""
    setup = load_scene(scene_yaml or DEFAULT_SCENE)
    opts = BagVideoOptions(hand=hand or DEFAULT_HAND, scene=setup.scene, camera=setup.camera)
    video = write_bag_video(bag, default_out(bag, ".mp4"), opts)
    plot = plot_bag(bag, default_out(bag, ".png"), setup.camera)
    return {"video": str(video.path), "video_frames": video.frames, "plot": str(plot.path)}


def cmd_teleop(a: argparse.Namespace) -> int:
    if a.pictures and not a.record:
        print("hand-retarget teleop: error: --pictures draws the recorded bags: add --record", file=sys.stderr)
        return 2
    params: dict[str, dict[str, Any]] = {}
    for node, name, value in a.param:
        params.setdefault(node, {})[name] = value
    opts = TeleopOptions(
        source=a.source,
        bag=a.bag,
        input=a.input,
        record_depth=a.record_depth,
        duration=a.duration,
        record=a.record,
        method=a.method,
        eval_mode=a.eval_mode,
        params=params,
        seed=a.seed,
        object=a.object,
        hand=a.hand,
        noise=a.noise,
        rate=a.rate,
        output_dir=a.output_dir,
        domain_id=a.domain_id,
        namespace=a.namespace,
        log_dir=a.log_dir,
        status=a.status,
        startup_timeout=a.startup_timeout,
        episodes=a.episodes,
        checkpoint=a.checkpoint,
        sigma=a.sigma,
        episode_s=a.episode_s,
        loop=a.loop,
        cpus=a.cpus,
        foxglove=a.foxglove,
    )
    try:
        pin(a.cpus)  # the whole command, as `taskset` would: the replay and pictures after the run too
        tele = Teleop(opts)
    except TeleopError as e:
        print(f"hand-retarget teleop: error: {e}", file=sys.stderr)
        return 2
    previous = {
        sig: signal.signal(sig, lambda *_, why=why: tele.request_stop(why))
        for sig, why in ((signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM"))
    }
    summary: dict[str, Any] = {}
    print(
        f"teleop: source {tele.source}, ROS_DOMAIN_ID={tele.domain_id}, config {tele.cfg}, logs {tele.log_dir}"
        f"{', recording into ' + str(tele.output_dir) if opts.record else ''}",
        flush=True,
    )
    if tele.foxglove_url:
        print(f"foxglove: open {tele.foxglove_url} (layout: {tele.cfg / 'foxglove_layout.json'})", flush=True)
    try:
        summary = tele.run()
        for s, h in previous.items():
            signal.signal(s, h)
        codes = summary["exit_codes"]
        print(
            f"stopped ({summary['stop_reason'] or 'error'}) after {summary['wall_s']:.1f} s; exit codes "
            + ", ".join(f"{k} {v}" for k, v in codes.items())
        )
        live = summary["live"]
        if live.get("hpe"):
            print("HPE (live, vs " + GT_TOPIC + "): " + hpe_line(live["hpe"], live.get("hpe_ms_mean")))
            if live.get("camera_rate_hz"):
                print(
                    f"camera {live['hpe']['camera_frames']} frames at {live['camera_rate_hz']:.1f} Hz, HPE answered "
                    f"{live['hpe']['frames']} at {live['hpe_rate_hz']:.1f} Hz"
                )
        if live:
            lat = live.get("latency_p50_ms")
            print(
                f"live: {live['actions']} actions ({live['action_names']} names) at {live['actions_rate_hz']:.1f} Hz"
                + (
                    f", latency of a frame's first actions p50 {live['frame_latency_p50_ms']:.1f} ms / p95 "
                    f"{live['frame_latency_p95_ms']:.1f} ms (all actions: p50 "
                    f"{lat:.1f} / p95 {live['latency_p95_ms']:.1f} ms)"
                    if lat is not None and live.get("frame_latency_p50_ms") is not None
                    else ""
                )
                + (f", retarget {live['pso_loop_hz_median']:.1f} actions/s" if live.get("pso_loop_hz_median") else "")
                + (
                    f", lifting ratio {live['lifting_ratio']:.3f}, success {live['success']}, max lift "
                    f"{100 * live['max_lift']:.1f} cm"
                    if "lifting_ratio" in live
                    else ""
                )
            )
        pol = summary.get("policy")
        if pol is not None:
            print(
                f"policy {pol['stage']} {pol['checkpoint']}: {pol['successes']}/{len(pol['episodes'])} episodes "
                f"successful (success rate {pol['success_rate']:.2f}), seed {pol['seed']}, sigma {pol['sigma']:g}, "
                f"{pol['episode_s']:g} s of simulated time each"
            )
        for e in summary.get("recorder_exits", []):
            print(
                f"recorder_node exited with code {e['code']} during the run"
                + (" and was restarted" if e["restarted"] else "; the run went on without recording")
            )
        if live.get("recorder_faults"):
            cut = live.get("cut_short", [])
            print(
                f"recorder disk fault(s): {'; '.join(live['recorder_faults'])}; {len(cut)} bag(s) cut short"
                + (
                    f" ({', '.join(cut)}: readable up to the fault, `hand-retarget bag recover BAG` completes them)"
                    if cut
                    else ""
                )
            )
        summary["recorded"] = []
        if opts.record and not summary["bags"]:
            print("no bag was recorded (see the recorder log)")
        rc = None
        if a.replay and summary["bags"]:
            over = dict(params.get("retarget_node", {}))
            over.update({k: v for k, v in (("method", a.method), ("eval_mode", a.eval_mode)) if v})
            rc = live_retarget_config(over, tele.cfg)
        for bag in summary["bags"]:
            try:
                res = analyse_bag(bag, replay=a.replay, retarget=rc, scene_yaml=tele.scene_yaml, hand=a.hand)
            except Exception as e:  # noqa: BLE001 - e.g. a bag cut short by a disk fault before its first chunk
                print(f"bag {bag}: cannot read it: {e}")
                continue
            summary["recorded"].append(res)
            counts = ", ".join(f"{k} {v}" for k, v in sorted(res["counts"].items()))
            print(f"bag {bag} ({res['duration_s']:.1f} s): {counts}")
            if res.get("hpe"):
                print(f"  HPE in the bag (vs {GT_TOPIC}): {hpe_line(res['hpe'])}")
            if res["live"]:
                m = res["live"]
                print(
                    f"  recorded episode {res['episode']}: lifting ratio {m['lifting_ratio']:.3f} "
                    f"({m['lifting_frames']}/{m['interest_frames']}), success {m['success']}, max lift "
                    f"{100 * m['max_lift']:.1f} cm"
                )
            if "replay" in res:
                m = res["replay"]
                print(
                    f"  offline replay ({m['method']}/{m['eval']}, the live node's parameters, {m['frames']} frames): "
                    f"lifting ratio {m['lifting_ratio']:.3f}, success {m['success']}, max lift "
                    f"{100 * m['max_lift']:.1f} cm"
                )
        pictures_failed = False
        for res in summary["recorded"] if a.pictures else []:
            try:
                res.update(write_pictures(res["bag"], tele.scene_yaml, tele.opts.hand))
            except (BagError, ConfigError, OSError, ValueError) as e:
                print(f"hand-retarget teleop: error: no pictures of {res['bag']}: {e}", file=sys.stderr)
                pictures_failed = True
                continue
            print(f"video of {Path(res['bag']).name} ({res['video_frames']} frames): {res['video']}")
            print(f"plot of {Path(res['bag']).name}: {res['plot']}")
        if summary["error"]:
            print(f"hand-retarget teleop: error: {summary['error']}", file=sys.stderr)
        if a.json:
            print(json.dumps(summary, default=str))
        bad = summary["error"] or pictures_failed or any(v not in CLEAN_EXIT for v in codes.values())
        return 1 if bad else 0
    finally:
        if a.log_dir is None and not summary.get("error"):
            tele.close()  # the temporary bag and logs; kept (and named above) when something failed
