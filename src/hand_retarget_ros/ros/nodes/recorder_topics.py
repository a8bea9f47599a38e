"""recorder_node's subscriptions: recorded topics resolved to bag names, found in the graph, subscribed raw."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from functools import partial
from typing import Any

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.crash_safe_writer import qos_profile_dict
from hand_retarget_ros.bags.typestore import bag_topic_name
from hand_retarget_ros.config import ConfigError

#: sim_node's frames as geometry_msgs/TransformStamped (no tf2_msgs needed): record_tf writes them as /tf, /tf_static
TRANSFORM_TOPICS = (topic_names.SIM_TRANSFORMS, topic_names.SIM_TRANSFORMS_STATIC)
TF_QOS = qos_profile_dict(depth=100)
TF_STATIC_QOS = qos_profile_dict(durability="transient_local", depth=1)


def _msg_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos_dict(qos: QoSProfile) -> dict[str, Any]:
    return qos_profile_dict(
        reliability=qos.reliability.name,
        durability=qos.durability.name,
        history=qos.history.name,
        depth=int(qos.depth),
        deadline_ns=qos.deadline.nanoseconds,
        lifespan_ns=qos.lifespan.nanoseconds,
        liveliness=qos.liveliness.name,
        liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
    )


def resolve_topics(node: Node, topics: list[str], activity_topics: list[str]) -> tuple[dict[str, str], tuple[str, ...]]:
    """(graph name -> bag name of every recorded topic, the activity topics' bag names); empty names are left out.

    Graph names are resolved (namespace, remappings); the bag names have the node's namespace taken off.
    ConfigError for an invalid name or when no topic is left.
    """
    namespace = node.get_namespace()
    try:
        graph = [node.resolve_topic_name(t) for t in topics if t]
        activity = [bag_topic_name(node.resolve_topic_name(t), namespace) for t in activity_topics if t]
    except Exception as e:  # noqa: BLE001 - rclpy's invalid-name errors have no common base
        raise ConfigError(f"invalid topic name: {e}") from None
    bag_names = {t: bag_topic_name(t, namespace) for t in dict.fromkeys(graph)}
    if not bag_names:
        raise ConfigError("topics is empty: nothing to record")
    return bag_names, tuple(activity)


def subscribe_transforms(
    node: Node,
    depth: int,
    on_transform: Callable[[bytes, Any], None],
    on_static_transform: Callable[[bytes, Any], None],
) -> None:
    """Raw subscriptions to sim_node's /sim/transforms (``depth`` deep) and /sim/transforms_static (latched)."""
    dynamic = QoSProfile(depth=int(depth), reliability=ReliabilityPolicy.RELIABLE)
    static = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(TransformStamped, TRANSFORM_TOPICS[0], on_transform, dynamic, raw=True)
    node.create_subscription(TransformStamped, TRANSFORM_TOPICS[1], on_static_transform, static, raw=True)


class RecordedTopics:
    """Raw subscriptions to the recorded topics, made once a topic shows up in the graph.

    The type and the QoS come from the graph: reliable unless a publisher is best effort, transient local when
    every publisher is (what ros2 bag record does); a topic is subscribed again when its publishers change that.
    ``callback(topic, data, info)`` receives the serialised CDR and the message info of every message.
    """

    def __init__(self, node: Node, topics: list[str], depth: int, callback: Callable[[str, bytes, Any], None]) -> None:
        self.node = node
        self.topics = topics
        self.depth = int(depth)
        self.callback = callback
        self.subs: dict[str, Any] = {}  # graph name -> subscription
        self.types: dict[str, str] = {}  # graph name -> message type
        self.qos: dict[str, list[dict[str, Any]]] = {}  # graph name -> the publishers' QoS (bag metadata)
        self.skipped: set[str] = set()  # not recorded: type unavailable, or dropped after an error
        self._classes: dict[str, Any] = {}
        self._sub_qos: dict[str, tuple[bool, bool]] = {}

    def discover(self) -> None:
        """Subscribe to the recorded topics that appeared in the graph; adapt to new publishers' QoS."""
        graph = dict(self.node.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self.skipped or topic not in graph:
                continue
            pubs = self.node.get_publishers_info_by_topic(topic)
            if topic in self.subs:
                if topic not in self.qos and pubs:
                    self._adapt(topic, pubs)
                continue
            types = graph[topic]
            msgtype = types[0]
            if len(types) > 1:
                self.node.get_logger().warning(f"{topic} has several types {types}; recording {msgtype}")
            try:
                self._classes[topic] = _msg_class(msgtype)
            except (ImportError, AttributeError, ValueError) as e:
                self.node.get_logger().error(f"cannot record {topic}: message type {msgtype} unavailable ({e})")
                self.skipped.add(topic)
                continue
            self.types[topic] = msgtype
            if pubs:
                self._adapt(topic, pubs)
            else:  # known from a subscriber only: the graph's default QoS until a publisher shows up
                self._subscribe(topic, best_effort=False, latched=False)

    def _adapt(self, topic: str, pubs: list[Any]) -> None:
        """(Re)subscribe with the QoS the publishers offer (what ros2 bag record does)."""
        profiles = [p.qos_profile for p in pubs]
        best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles)
        latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        self.qos[topic] = [_qos_dict(p) for p in profiles]
        if topic in self.subs:
            if self._sub_qos[topic] == (best_effort, latched):
                return
            self.node.destroy_subscription(self.subs.pop(topic))
        self._subscribe(topic, best_effort, latched)

    def _subscribe(self, topic: str, best_effort: bool, latched: bool) -> None:
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        # two arguments after the topic: rclpy then passes the message info (receive / source stamps)
        self.subs[topic] = self.node.create_subscription(
            self._classes[topic], topic, partial(self.callback, topic), qos, raw=True
        )
        self._sub_qos[topic] = (best_effort, latched)
        self.node.get_logger().info(
            f"subscribed {topic} [{self.types[topic]}]"
            f"{' best effort' if best_effort else ''}{' transient local' if latched else ''}"
        )

    def drop(self, topic: str) -> None:
        """Stop recording ``topic`` (e.g. after a message the bag cannot take)."""
        self.skipped.add(topic)
        sub = self.subs.pop(topic, None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The QoS profiles ``topic``'s publishers offer, as the bag's metadata stores them."""
        if topic not in self.qos:  # a message came before the discovery tick saw its publisher
            self.qos[topic] = [_qos_dict(p.qos_profile) for p in self.node.get_publishers_info_by_topic(topic)]
        return self.qos[topic]
