"""recorder_node's parameters: their declarations (name, default, description, range, read-only) and values."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.node import Node

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.config import ConfigError
from hand_retarget_ros.episodes.metadata import EPISODE_METADATA_TOPIC
from hand_retarget_ros.episodes.recorder import RecorderConfig
from hand_retarget_ros.ros.nodes import declare

#: relative names: they resolve in the recorder's namespace (docs/contracts.md §2 "Namespaces")
DEFAULT_TOPICS = [
    topic_names.SKELETON,
    topic_names.ACTIONS,
    topic_names.JOINT_STATES,
    topic_names.KEYPOINTS,
    topic_names.OBJECT_POSE,
    topic_names.CONTACT_DISTANCES,
    topic_names.SIM_STATE,  # full state + ctrl: the episode's start state, to reproduce it (gail_policy.demos)
]
DEPTH_TOPICS = [topic_names.DEPTH_IMAGE, topic_names.DEPTH_INFO]
#: the scene in `world` for Foxglove / RViz (docs/contracts.md §2): record_scene adds them to `topics`
SCENE_TOPICS = [topic_names.SIM_MARKERS, topic_names.TARGET_MARKERS, topic_names.SKELETON_MARKERS]


@dataclass(frozen=True)
class RecorderParams:
    """The values of recorder_node's parameters, by parameter name (``parameter_nodes`` without empty names).

    ``topics`` already holds the depth topics (``record_depth``) and the scene topics (``record_scene``).
    """

    topics: list[str]
    record_depth: bool
    output_dir: Path
    bag_prefix: str
    autostart: bool
    split_on_episode: bool
    episode_topic: str
    flush_interval_s: float
    queue_depth: int
    discovery_period_s: float
    episode_info: str
    parameter_nodes: list[str]
    object_rest_z: float
    discard_idle_episodes: bool
    activity_topics: list[str]
    split_grace_s: float
    metadata_topic: str
    min_episode_s: float
    max_episodes_per_min: int
    fault_retry_s: float
    record_scene: bool
    record_tf: bool

    def check(self) -> None:
        """ConfigError for a period out of bounds (the declared ranges refuse them first)."""
        if not 0.0 < self.flush_interval_s <= 1.0:
            raise ConfigError(f"flush_interval_s must be in (0, 1] s, got {self.flush_interval_s}")
        if not 0.1 <= self.fault_retry_s <= 3600.0:
            raise ConfigError(f"fault_retry_s must be in [0.1, 3600] s, got {self.fault_retry_s}")

    def info(self) -> dict[str, Any]:
        """``episode_info`` parsed: a JSON object ({} when blank); ConfigError otherwise."""
        try:
            info = json.loads(self.episode_info) if self.episode_info.strip() else {}
        except ValueError as e:
            raise ConfigError(f"episode_info is not JSON: {e}") from None
        if not isinstance(info, dict):
            raise ConfigError("episode_info must be a JSON object")
        return info

    @property
    def rest_z(self) -> float | None:
        """``object_rest_z``, None for -1 (the first recorded /object/pose z)."""
        return None if self.object_rest_z == -1.0 else float(self.object_rest_z)

    def recorder_config(self, activity_topics: tuple[str, ...]) -> RecorderConfig:
        """The core's configuration; ``activity_topics`` as named in the bag."""
        return RecorderConfig(
            output_dir=self.output_dir,
            bag_prefix=self.bag_prefix,
            split_on_episode=self.split_on_episode,
            flush_interval_s=self.flush_interval_s,
            discard_idle_episodes=self.discard_idle_episodes,
            activity_topics=activity_topics,
            split_grace_s=self.split_grace_s,
            metadata_topic=self.metadata_topic,
            object_rest_z=self.rest_z,
            library="hand_retarget_ros recorder_node",
        )


def declare_recorder_parameters(node: Node) -> RecorderParams:
    """Declare every recorder_node parameter on ``node`` (all read-only) and return their values."""
    topics = list(
        declare(
            node,
            "topics",
            DEFAULT_TOPICS,
            "topics to record (relative names resolve in the namespace)",
            read_only=True,
        )
    )
    record_depth = declare(
        node,
        "record_depth",
        False,
        "also record /camera/depth/image_raw and /camera/depth/camera_info",
        read_only=True,
    )
    output_dir = Path(
        declare(node, "output_dir", "bags", "directory that receives one bag per episode", read_only=True)
    )
    prefix = declare(node, "bag_prefix", "teleop", "bag names: <prefix>_<YYYYmmdd-HHMMSS>_ep<episode>", read_only=True)
    autostart = declare(node, "autostart", True, "start recording an episode at once", read_only=True)
    split = declare(node, "split_on_episode", True, "start a new bag when /sim/episode changes", read_only=True)
    episode_topic = declare(
        node, "episode_topic", topic_names.SIM_EPISODE, "std_msgs/Int32 episode counter (latched)", read_only=True
    )
    flush_interval = declare(
        node,
        "flush_interval_s",
        0.25,
        "hand recorded data to the OS at least this often (s; bounds the loss on a crash)",
        read_only=True,
        float_range=(0.001, 1.0),
    )
    depth = declare(
        node,
        "queue_depth",
        1000,
        "subscription queue depth of every recorded topic (a starved recorder catches up instead of dropping)",
        read_only=True,
        int_range=(1, 100000),
    )
    discovery = declare(
        node,
        "discovery_period_s",
        0.25,
        "how often to look for recorded topics in the graph",
        read_only=True,
        float_range=(0.05, 60.0),
    )
    info = declare(
        node,
        "episode_info",
        "",
        'JSON object copied into every episode\'s metadata (e.g. {"object": "sphere", "method": "hybrid"})',
        read_only=True,
    )
    param_nodes = [
        n
        for n in declare(
            node,
            "parameter_nodes",
            ["retarget_node", "sim_node"],
            "nodes whose parameters go into the episode metadata (relative names resolve in the namespace)",
            read_only=True,
        )
        if n
    ]
    rest_z = declare(
        node,
        "object_rest_z",
        -1.0,
        "object rest height for the success metric (m); -1: the first recorded /object/pose z",
        read_only=True,
        float_range=(-1.0, 10.0),
    )
    discard_idle = declare(
        node,
        "discard_idle_episodes",
        True,
        "delete a bag ended by an episode change or shutdown that holds no message "
        "of activity_topics (e.g. the idle moment before the operator starts)",
        read_only=True,
    )
    activity_topics = list(
        declare(
            node,
            "activity_topics",
            [topic_names.SKELETON, topic_names.ACTIONS],
            "topics that make an episode worth keeping",
            read_only=True,
        )
    )
    split_grace = declare(
        node,
        "split_grace_s",
        1.0,
        "after an episode change, keep the old bag open this long at most for "
        "messages received before the change that are still queued",
        read_only=True,
        float_range=(0.0, 60.0),
    )
    metadata_topic = declare(
        node,
        "metadata_topic",
        EPISODE_METADATA_TOPIC,
        "std_msgs/String JSON episode metadata topic (in the bag)",
        read_only=True,
    )
    min_episode = declare(
        node,
        "min_episode_s",
        0.5,
        "an episode shorter than this (s) gets no bag of its own: the changes are merged into the open bag",
        read_only=True,
        float_range=(0.0, 60.0),
    )
    max_splits = declare(
        node,
        "max_episodes_per_min",
        20,
        "at most this many episode splits (new bags) a minute; more changes are merged; 0 = no limit",
        read_only=True,
        int_range=(0, 10000),
    )
    fault_retry = declare(
        node,
        "fault_retry_s",
        2.0,
        "after a disk fault (ENOSPC, EROFS, EIO, ...), try a new bag this often (s) while recording is wanted",
        read_only=True,
        float_range=(0.1, 3600.0),
    )
    record_scene = declare(
        node,
        "record_scene",
        True,
        "also record /sim/markers, /retarget/target_markers and /hand_pose/markers",
        read_only=True,
    )
    record_tf = declare(
        node,
        "record_tf",
        True,
        "write /tf and /tf_static (tf2_msgs/TFMessage) into every bag, from sim_node's /sim/transforms "
        "and /sim/transforms_static",
        read_only=True,
    )
    if record_depth:
        topics += [t for t in DEPTH_TOPICS if t not in topics]
    if record_scene:
        topics += [t for t in SCENE_TOPICS if t not in topics]
    return RecorderParams(
        topics=topics,
        record_depth=record_depth,
        output_dir=output_dir,
        bag_prefix=prefix,
        autostart=autostart,
        split_on_episode=split,
        episode_topic=episode_topic,
        flush_interval_s=flush_interval,
        queue_depth=depth,
        discovery_period_s=discovery,
        episode_info=info,
        parameter_nodes=param_nodes,
        object_rest_z=rest_z,
        discard_idle_episodes=discard_idle,
        activity_topics=activity_topics,
        split_grace_s=split_grace,
        metadata_topic=metadata_topic,
        min_episode_s=min_episode,
        max_episodes_per_min=max_splits,
        fault_retry_s=fault_retry,
        record_scene=record_scene,
        record_tf=record_tf,
    )
