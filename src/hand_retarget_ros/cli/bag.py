"""`hand-retarget bag info | recover | video | plot`.

``bag info BAG [--json]``: what a bag holds, in the spirit of ``ros2 bag info``.

Path, storage, whether it is complete (``metadata.yaml`` and every MCAP file closed with its footer) or needs
``hand-retarget bag recover``, duration, start and end time, message count, the topics with their types and
counts, and the episode metadata the recorder writes (``/episode/metadata`` and ``metadata.yaml``
``custom_data``, docs/live_graph.md). A bag that cannot be read at all raises
:class:`~hand_retarget_ros.bags.typestore.BagError` (one ``error:`` line, exit code 2, from ``cli.main``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import re
import sys
import warnings
from pathlib import Path
from typing import Any

import yaml

from hand_pose_estimator.operator.synth_bag import scene_for_object
from hand_retarget_ros.bags.crash_safe_writer import RecordingError
from hand_retarget_ros.bags.mcap_stream import is_complete_mcap, is_mcap
from hand_retarget_ros.bags.read import describe_bag
from hand_retarget_ros.bags.recovery import recover_bag
from hand_retarget_ros.cli.arguments import OBJECT_SHAPES, add_hand_scene_arguments, parse_size
from hand_retarget_ros.config import DEFAULT_SCENE, load_scene
from hand_retarget_ros.episodes.metadata import read_episode_metadata
from hand_retarget_ros.viz.bag_video import BagVideoOptions, bag_object, write_bag_video
from hand_retarget_ros.viz.episode_video import PANEL_SIZE
from hand_retarget_ros.viz.plots import plot_bag

__all__ = ["add_bag_arguments", "bag_info", "cmd_bag_info", "cmd_bag_plot", "cmd_bag_recover", "cmd_bag_video"]

#: episode metadata fields shown (the last /episode/metadata message's)
EPISODE_FIELDS = ("episode", "phase", "object", "method", "eval", "success", "stop_reason", "namespace")


def add_bag_info_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="a bag: a rosbag2 directory (metadata.yaml + .mcap or .db3) or a bare .mcap/.db3 file")
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (path, storage, complete, problems, duration_s, start_ns, end_ns, messages, "
        "topics [{name, type, count}], episode, episode_metadata, custom_data) instead of the text report",
    )
    p.set_defaults(func=cmd_bag_info)


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    return _dt.datetime.fromtimestamp(ns * 1e-9, tz=_dt.timezone.utc).isoformat(timespec="milliseconds")


def _bagfile_info(p: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a directory's metadata.yaml ({} when missing or unreadable)."""
    try:
        info = yaml.safe_load((p / "metadata.yaml").read_text()) if p.is_dir() else None
    except (OSError, ValueError, yaml.YAMLError):
        return {}
    info = info.get("rosbag2_bagfile_information") if isinstance(info, dict) else None
    return info if isinstance(info, dict) else {}


def _storage(p: Path, info: dict[str, Any]) -> tuple[str, list[Path]]:
    """(storage id, storage files)."""
    if p.is_dir():
        files = sorted(x for x in p.iterdir() if x.is_file() and x.suffix in (".mcap", ".db3"))
        sid = info.get("storage_identifier")
        if not isinstance(sid, str) or not sid:
            sid = "mcap" if any(x.suffix == ".mcap" for x in files) else "sqlite3" if files else "unknown"
        return sid, files
    return ("sqlite3" if p.suffix == ".db3" else "mcap" if p.suffix == ".mcap" or is_mcap(p) else "unknown"), [p]


def _problem(warning: str) -> str:
    """What bags.read's warning says is wrong (``PATH: unfinished or corrupt bag (WHAT); recovered ...``)."""
    warning = " ".join(warning.split())
    m = re.search(r"unfinished or corrupt bag \((.*)\); recovered", warning)
    return m.group(1) if m else warning


def bag_info(path: str | Path) -> dict[str, Any]:
    """The report of :func:`cmd_bag_info` as a dict (the ``--json`` object); :class:`BagError` when unreadable."""
    p = Path(path)
    with warnings.catch_warnings(record=True) as caught:  # an unfinished bag's warning: reported as `problems`
        warnings.simplefilter("always")
        summary = describe_bag(p)
    problems = [_problem(str(w.message)) for w in caught if issubclass(w.category, UserWarning)]
    with warnings.catch_warnings():  # the same warning again
        warnings.simplefilter("ignore")
        episodes = read_episode_metadata(p)
    info = _bagfile_info(p)
    storage, files = _storage(p, info)
    missing_metadata = p.is_dir() and not (p / "metadata.yaml").is_file()
    unclosed = [f.name for f in files if f.suffix == ".mcap" and not is_complete_mcap(f)]
    if missing_metadata and not any("metadata.yaml" in x for x in problems):
        problems.append("metadata.yaml is missing (recording not closed?)")
    if unclosed and not summary.recovered:
        problems.append(f"no MCAP footer (summary) in {', '.join(unclosed)}")
    complete = not (summary.recovered or missing_metadata or unclosed)
    closed = not (missing_metadata or unclosed)
    custom = info.get("custom_data") if isinstance(info.get("custom_data"), dict) else {}
    custom = {str(k): str(v) for k, v in custom.items() if k != "episode_metadata"}  # that one is `episode`
    last = episodes[-1] if episodes else {}
    episode = {k: last.get(k) for k in EPISODE_FIELDS if k in last}
    if "merged_episodes" in custom:  # the recorder merged a reset storm into this bag
        try:
            episode["merged_episodes"] = json.loads(custom["merged_episodes"])
        except ValueError:
            episode["merged_episodes"] = custom["merged_episodes"]
    start, end = summary.start_ns, summary.end_ns
    return {
        "path": str(p),
        "storage": storage,
        "files": [f.name for f in files],
        "complete": complete,
        "problems": problems,
        # `bag recover` takes a bag with metadata.yaml and closed MCAP files for complete: --force rewrites it
        "recover": None if complete else f"hand-retarget bag recover {p}" + (" --force" if closed else ""),
        "duration_s": (end - start) * 1e-9 if start is not None and end is not None else 0.0,
        "start_ns": start,
        "end_ns": end,
        "start": _iso(start),
        "end": _iso(end),
        "messages": sum(summary.counts.values()),
        "topics": [{"name": t, "type": ty, "count": summary.counts.get(t, 0)} for t, ty in summary.topics.items()],
        "episode": episode,
        "episode_metadata": [m.get("phase") for m in episodes],
        "custom_data": custom,
    }


def cmd_bag_info(a: argparse.Namespace) -> int:
    r = bag_info(a.bag)
    if a.json:
        print(json.dumps(r))
        return 0
    state = "yes" if r["complete"] else f"no ({'; '.join(r['problems'])}); `{r['recover']}` rebuilds it"
    rows = [
        ("Path", r["path"]),
        ("Storage", f"{r['storage']} ({', '.join(r['files']) or 'no storage file'})"),
        ("Complete", state),
        ("Duration", f"{r['duration_s']:.3f} s"),
        ("Start", f"{r['start']} ({r['start_ns']} ns)" if r["start_ns"] is not None else "-"),
        ("End", f"{r['end']} ({r['end_ns']} ns)" if r["end_ns"] is not None else "-"),
        ("Messages", str(r["messages"])),
    ]
    for k, v in rows:
        print(f"{k + ':':<10s} {v}")
    width = max((len(t["name"]) for t in r["topics"]), default=0)
    print(f"Topics:    {len(r['topics'])}")
    for t in r["topics"]:
        print(f"  {t['name']:<{width}s}  {t['type']:<36s} {t['count']:>8d}")
    if r["episode"] or r["episode_metadata"]:
        fields = ", ".join(f"{k} {json.dumps(v) if not isinstance(v, str) else v}" for k, v in r["episode"].items())
        phases = ", ".join(map(str, r["episode_metadata"]))
        print(f"Episode:   {fields} ({len(r['episode_metadata'])} metadata messages: {phases})")
    else:
        print("Episode:   no /episode/metadata (not a recorder bag)")
    return 0


def add_bag_arguments(sub: argparse._SubParsersAction) -> None:
    """``bag info | recover | video | plot``."""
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
    bv.add_argument("--size", type=parse_size, default=PANEL_SIZE, help="one panel, WxH (default 640x480)")
    bv.add_argument(
        "--max-fps", type=float, default=30.0, help="every n-th recorded state so the video is at most this fast"
    )
    bv.add_argument(
        "--object",
        choices=OBJECT_SHAPES,
        default=None,
        help="the object (default: the bag's episode metadata, else the scene YAML's)",
    )
    bv.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_hand_scene_arguments(bv)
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
