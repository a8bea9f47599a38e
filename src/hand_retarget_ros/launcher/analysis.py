"""After a run: what the recorded bags hold, the HPE's accuracy in them, and the offline replay of their
skeleton stream with the live node's optimiser settings (``hand-retarget replay``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hand_pose_estimator.accuracy import match_by_stamp, summarize
from hand_retarget_ros.bags.read import describe_bag, read_skeleton_bag
from hand_retarget_ros.bags.typestore import bag_topic_name
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, load_scene
from hand_retarget_ros.episodes.metadata import read_episode_metadata
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.launcher.graph import GRAPH
from hand_retarget_ros.launcher.graph import GT_TOPIC as GT_GRAPH_TOPIC
from hand_retarget_ros.launcher.graph import SKELETON_TOPIC as SKELETON_GRAPH_TOPIC
from hand_retarget_ros.launcher.processes import config_dir
from hand_retarget_ros.method.parameters import check_yaml, retarget_config
from hand_retarget_ros.method.retarget import RetargetConfig

GT_TOPIC, SKELETON_TOPIC = bag_topic_name(GT_GRAPH_TOPIC), bag_topic_name(SKELETON_GRAPH_TOPIC)  # the bag's names

#: the offline replay's metrics kept in :func:`analyse_bag`'s ``replay``
REPLAY_KEYS = ("frames", "lifting_ratio", "success", "max_lift", "interest_frames", "fps", "method", "eval")


def live_retarget_config(overrides: dict[str, Any] | None = None, cfg: Path | None = None) -> RetargetConfig:
    """The RetargetConfig the live retarget node runs: config/retarget_node.yaml (checked against the parameter
    table) plus ``overrides``, through the node's own ``retarget_config`` (so an offline replay optimises exactly the
    same way). Raises ``ValueError`` naming the file for a YAML the node would refuse."""
    node = GRAPH["retarget_node"]
    p = check_yaml((cfg or config_dir()) / node.params_file, node.name)
    p.update(overrides or {})
    return retarget_config(p)


def analyse_bag(
    bag: str | Path,
    replay: bool = False,
    retarget: RetargetConfig | None = None,
    scene_yaml: str | None = None,
    hand: str | None = None,
) -> dict[str, Any]:
    """Counts and the recorder's stop metadata of a recorded bag; with ``replay``, the offline replay's
    metrics of its skeleton stream (``hand-retarget replay``: the same bag through IK + Hybrid PSO, with
    ``retarget`` (default: :func:`live_retarget_config`)) on ``hand`` (default: the scene file's operator hand))."""
    summary = describe_bag(bag)
    metas = read_episode_metadata(bag)
    stop = next((m for m in reversed(metas) if m.get("phase") in ("stop", "recovered")), None)
    out: dict[str, Any] = {
        "bag": str(bag),
        "counts": summary.counts,
        "duration_s": ((summary.end_ns or 0) - (summary.start_ns or 0)) * 1e-9,
        "episode": stop.get("episode") if stop else None,
        "live": stop.get("metrics") if stop else None,
    }
    if summary.counts.get(GT_TOPIC) and summary.counts.get(SKELETON_TOPIC):
        est = {
            f.stamp_ns: f.joints if f.joints is not None else np.empty((0, 3)) for f in read_skeleton_bag(bag).frames
        }
        gt = {f.stamp_ns: f.joints for f in read_skeleton_bag(bag, GT_TOPIC).frames if f.joints is not None}
        err, answered = match_by_stamp(est, gt)
        out["hpe"] = summarize(err, answered)
        out["hpe"].update(camera_frames=len(gt), unanswered=len(gt) - answered)
    if replay and summary.counts.get(SKELETON_TOPIC):
        s = load_scene(scene_yaml or DEFAULT_SCENE)
        opts = ReplayOptions(
            hand=hand or DEFAULT_HAND,
            scene=s.scene,
            camera=s.camera,
            retarget=retarget or live_retarget_config(),
            progress=False,
        )
        m = replay_bag(bag, None, opts).metrics
        out["replay"] = {k: m[k] for k in REPLAY_KEYS}
    return out
