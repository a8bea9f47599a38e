"""recorder_node: records the live graph's topics into rosbag2 (MCAP) episode bags.

A thin shell around :mod:`hand_retarget_ros.bags.crash_safe_writer` and :mod:`hand_retarget_ros.episodes.metadata`
(docs/live_graph.md):

* subscribes with ``raw=True`` to every topic of the ``topics`` parameter (relative names resolve in the
  recorder's namespace; the bag stores them without it, ``bags.typestore.bag_topic_name``) once it has a publisher
  (the type and the QoS come from the graph: reliable unless a publisher is best effort,
  transient local when every publisher is), so serialised CDR goes straight into the writer;
* one bag directory per episode under ``output_dir``: ``/recorder/start`` and ``/recorder/stop``
  (std_srvs/Trigger), ``autostart``, and a new bag whenever ``/sim/episode`` (std_msgs/Int32,
  transient local) changes -- at most ``max_episodes_per_min`` a minute and none for an episode shorter than
  ``min_episode_s``: a reset storm is merged into the open bag (``episodes.splits.SplitLimiter``, one warning);
* ``/episode/metadata`` (std_msgs/String, JSON) written at the start and the stop of each
  episode: object, method, evaluation mode, the parameters of ``parameter_nodes`` (fetched
  through their parameter services, resolved in the recorder's namespace), ``episode_info``, the
  recorder's ``namespace``, and at the stop the grasp metrics and
  ``success`` computed from the recorded ``/object/pose`` and ``/hand_model/contact_distances``;
  the same goes into ``metadata.yaml`` ``custom_data``;
* crash-safe: what was received is handed to the OS at least every ``flush_interval_s``; after a
  SIGKILL ``hand-retarget bag recover BAG`` rebuilds a complete bag;
* survives disk faults (a full disk, a read-only mount, an I/O error): the bag is cut short as it stands
  (readable up to the fault, ``bag recover`` completes it), one error is logged, ``/diagnostics`` turns ERROR
  with ``disk_fault``, ``/recorder/start`` refuses with the reason, ``/recorder/stop`` names the bag cut
  short; a new bag is tried every ``fault_retry_s``, on the next episode and on ``/recorder/start``.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.crash_safe_writer import EpisodeWriter, RecordingError, qos_profile_dict
from hand_retarget_ros.bags.typestore import TYPESTORE, bag_topic_name
from hand_retarget_ros.config import load_scene
from hand_retarget_ros.episodes.metadata import EPISODE_METADATA_TOPIC
from hand_retarget_ros.episodes.recorder import EpisodeRecorder, RecorderConfig
from hand_retarget_ros.episodes.splits import SplitLimiter
from hand_retarget_ros.ros.nodes import LATCHED_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros.viz.frames import TF_MESSAGE, TRANSFORM_STAMPED, transform_stamped_to_tf_cdr

NODE_NAME = "recorder_node"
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
#: sim_node's frames as geometry_msgs/TransformStamped (no tf2_msgs needed): record_tf writes them as /tf, /tf_static
TRANSFORM_TOPICS = (topic_names.SIM_TRANSFORMS, topic_names.SIM_TRANSFORMS_STATIC)
TF_QOS = qos_profile_dict(depth=100)
TF_STATIC_QOS = qos_profile_dict(durability="transient_local", depth=1)


def _msg_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _param_value(v: Any) -> Any:
    """Python value of an rcl_interfaces/ParameterValue."""
    t = v.type
    if t == ParameterType.PARAMETER_BOOL:
        return bool(v.bool_value)
    if t == ParameterType.PARAMETER_INTEGER:
        return int(v.integer_value)
    if t == ParameterType.PARAMETER_DOUBLE:
        return float(v.double_value)
    if t == ParameterType.PARAMETER_STRING:
        return str(v.string_value)
    if t == ParameterType.PARAMETER_BYTE_ARRAY:
        return [int(b) if not isinstance(b, bytes) else b[0] for b in v.byte_array_value]
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(b) for b in v.bool_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(b) for b in v.integer_array_value]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(b) for b in v.double_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return [str(b) for b in v.string_array_value]
    return None


def _scene_object(scene_yaml: str) -> str | None:
    """Object shape named by a scene YAML (as the sim node resolves it), or None."""
    try:
        return load_scene(scene_yaml).scene.object.shape
    except Exception:  # noqa: BLE001 - metadata only
        return None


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


class RecorderNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__(NODE_NAME, **node_kwargs)
        topics = list(
            declare(
                self,
                "topics",
                DEFAULT_TOPICS,
                "topics to record (relative names resolve in the namespace)",
                read_only=True,
            )
        )
        record_depth = declare(
            self,
            "record_depth",
            False,
            "also record /camera/depth/image_raw and /camera/depth/camera_info",
            read_only=True,
        )
        self.output_dir = Path(
            declare(self, "output_dir", "bags", "directory that receives one bag per episode", read_only=True)
        )
        self.prefix = declare(
            self, "bag_prefix", "teleop", "bag names: <prefix>_<YYYYmmdd-HHMMSS>_ep<episode>", read_only=True
        )
        autostart = declare(self, "autostart", True, "start recording an episode at once", read_only=True)
        self.split = declare(
            self, "split_on_episode", True, "start a new bag when /sim/episode changes", read_only=True
        )
        episode_topic = declare(
            self, "episode_topic", topic_names.SIM_EPISODE, "std_msgs/Int32 episode counter (latched)", read_only=True
        )
        self.flush_interval = declare(
            self,
            "flush_interval_s",
            0.25,
            "hand recorded data to the OS at least this often (s; bounds the loss on a crash)",
            read_only=True,
            float_range=(0.001, 1.0),
        )
        self.depth = declare(
            self,
            "queue_depth",
            1000,
            "subscription queue depth of every recorded topic (a starved recorder catches up instead of dropping)",
            read_only=True,
            int_range=(1, 100000),
        )
        discovery = declare(
            self,
            "discovery_period_s",
            0.25,
            "how often to look for recorded topics in the graph",
            read_only=True,
            float_range=(0.05, 60.0),
        )
        info = declare(
            self,
            "episode_info",
            "",
            'JSON object copied into every episode\'s metadata (e.g. {"object": "sphere", "method": "hybrid"})',
            read_only=True,
        )
        self.param_nodes = [
            n
            for n in declare(
                self,
                "parameter_nodes",
                ["retarget_node", "sim_node"],
                "nodes whose parameters go into the episode metadata (relative names resolve in the namespace)",
                read_only=True,
            )
            if n
        ]
        rest_z = declare(
            self,
            "object_rest_z",
            -1.0,
            "object rest height for the success metric (m); -1: the first recorded /object/pose z",
            read_only=True,
            float_range=(-1.0, 10.0),
        )
        self.discard_idle = declare(
            self,
            "discard_idle_episodes",
            True,
            "delete a bag ended by an episode change or shutdown that holds no message "
            "of activity_topics (e.g. the idle moment before the operator starts)",
            read_only=True,
        )
        self.activity_topics = list(
            declare(
                self,
                "activity_topics",
                [topic_names.SKELETON, topic_names.ACTIONS],
                "topics that make an episode worth keeping",
                read_only=True,
            )
        )
        self.split_grace = declare(
            self,
            "split_grace_s",
            1.0,
            "after an episode change, keep the old bag open this long at most for "
            "messages received before the change that are still queued",
            read_only=True,
            float_range=(0.0, 60.0),
        )
        self.metadata_topic = declare(
            self,
            "metadata_topic",
            EPISODE_METADATA_TOPIC,
            "std_msgs/String JSON episode metadata topic (in the bag)",
            read_only=True,
        )
        min_episode = declare(
            self,
            "min_episode_s",
            0.5,
            "an episode shorter than this (s) gets no bag of its own: the changes are merged into the open bag",
            read_only=True,
            float_range=(0.0, 60.0),
        )
        max_splits = declare(
            self,
            "max_episodes_per_min",
            20,
            "at most this many episode splits (new bags) a minute; more changes are merged; 0 = no limit",
            read_only=True,
            int_range=(0, 10000),
        )
        fault_retry = declare(
            self,
            "fault_retry_s",
            2.0,
            "after a disk fault (ENOSPC, EROFS, EIO, ...), try a new bag this often (s) while recording is wanted",
            read_only=True,
            float_range=(0.1, 3600.0),
        )
        record_scene = declare(
            self,
            "record_scene",
            True,
            "also record /sim/markers, /retarget/target_markers and /hand_pose/markers",
            read_only=True,
        )
        record_tf = declare(
            self,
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
        self.namespace = self.get_namespace()
        # graph name (resolved: namespace, remappings) -> the name in the bag (the namespace taken off)
        try:
            self.bag_names = {self.resolve_topic_name(t): None for t in topics if t}
            activity = [bag_topic_name(self.resolve_topic_name(t), self.namespace) for t in self.activity_topics if t]
        except Exception as e:  # noqa: BLE001 - rclpy's invalid-name errors have no common base
            raise ConfigError(f"invalid topic name: {e}") from None
        self.bag_names = {t: bag_topic_name(t, self.namespace) for t in self.bag_names}
        self.topics = list(self.bag_names)
        if not self.topics:
            raise ConfigError("topics is empty: nothing to record")
        if not 0.0 < self.flush_interval <= 1.0:
            raise ConfigError(f"flush_interval_s must be in (0, 1] s, got {self.flush_interval}")
        if not 0.1 <= fault_retry <= 3600.0:
            raise ConfigError(f"fault_retry_s must be in [0.1, 3600] s, got {fault_retry}")
        try:
            self.info = json.loads(info) if info.strip() else {}
        except ValueError as e:
            raise ConfigError(f"episode_info is not JSON: {e}") from None
        if not isinstance(self.info, dict):
            raise ConfigError("episode_info must be a JSON object")
        self.rest_z = None if rest_z == -1.0 else float(rest_z)
        self.rec = EpisodeRecorder(
            RecorderConfig(
                output_dir=self.output_dir,
                bag_prefix=self.prefix,
                split_on_episode=self.split,
                flush_interval_s=self.flush_interval,
                discard_idle_episodes=self.discard_idle,
                activity_topics=tuple(activity),
                split_grace_s=self.split_grace,
                metadata_topic=self.metadata_topic,
                object_rest_z=self.rest_z,
                library="hand_retarget_ros recorder_node",
            ),
            describe=self._describe,
            log=self._info,
            warn=lambda text: self.get_logger().warning(text),
            error=self._error,
        )

        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._qos: dict[str, list[dict[str, Any]]] = {}
        self._skipped: set[str] = set()
        self._classes: dict[str, Any] = {}
        self._sub_qos: dict[str, tuple[bool, bool]] = {}
        self.node_params: dict[str, dict[str, Any]] = {}
        self._param_clients: dict[str, tuple[Any, Any]] = {}
        self._param_pending: dict[str, tuple[str, Any, list[str], float]] = {}  # node -> (stage, future, names, t)
        self._last_fetch = 0.0

        self._episode_topic = episode_topic
        self.create_subscription(Int32, episode_topic, self._on_episode, LATCHED_QOS)  # (msg, info) callback
        self.create_service(Trigger, topic_names.RECORDER_START, self._srv_start)
        self.create_service(Trigger, topic_names.RECORDER_STOP, self._srv_stop)
        # Housekeeping on a steady clock also on use_sim_time: the crash-safety flush, discovery and the parameter
        # polling must go on when /clock stops (the sim gone). Bag log times are DDS receipt times (wall clock)
        # as ros2 bag record's; the messages' header stamps carry the simulated time.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(max(0.05, float(discovery)), self._discover, clock=steady)
        self.create_timer(0.1, self._flush_tick, clock=steady)
        self._pub_diag = self.create_publisher(DiagnosticArray, topic_names.DIAGNOSTICS, 10)
        self._window = {"messages": 0, "max_lag_ms": 0.0}
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)  # rate_hz: messages per wall second
        self.create_timer(0.25, self._poll_params, clock=steady)
        self.create_timer(float(fault_retry), self._retry, clock=steady)
        self.errors = LogLimiter(self.get_logger())
        split_log = LogLimiter(self.get_logger(), period=10.0)
        self.split_limit = SplitLimiter(min_episode, max_splits, lambda text: split_log("split", text, "warning"))
        if record_tf:
            self._start_tf()
        self._discover()
        self.get_logger().info(
            f"recording {', '.join(self.topics)}{', /tf, /tf_static' if record_tf else ''} into {self.output_dir}/ "
            f"(autostart {autostart}, split on {episode_topic} {self.split})"
        )
        if autostart:
            try:
                self.start()
            except RecordingError as e:  # a disk fault (reported): retried, the node serves on
                if self.rec.fault is None:
                    raise
                self.get_logger().warning(f"not recording yet: {e}")

    # -- graph discovery ---------------------------------------------------------------------

    def _discover(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self._skipped or topic not in graph:
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            if topic in self._subs:
                if topic not in self._qos and pubs:
                    self._adapt(topic, pubs)
                continue
            types = graph[topic]
            msgtype = types[0]
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {msgtype}")
            try:
                self._classes[topic] = _msg_class(msgtype)
            except (ImportError, AttributeError, ValueError) as e:
                self.get_logger().error(f"cannot record {topic}: message type {msgtype} unavailable ({e})")
                self._skipped.add(topic)
                continue
            self._types[topic] = msgtype
            if pubs:
                self._adapt(topic, pubs)
            else:  # known from a subscriber only: the graph's default QoS until a publisher shows up
                self._subscribe(topic, best_effort=False, latched=False)

    def _adapt(self, topic: str, pubs: list[Any]) -> None:
        """(Re)subscribe with the QoS the publishers offer (what ros2 bag record does)."""
        profiles = [p.qos_profile for p in pubs]
        best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in profiles)
        latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
        self._qos[topic] = [_qos_dict(p) for p in profiles]
        if topic in self._subs:
            if self._sub_qos[topic] == (best_effort, latched):
                return
            self.destroy_subscription(self._subs.pop(topic))
        self._subscribe(topic, best_effort, latched)

    def _subscribe(self, topic: str, best_effort: bool, latched: bool) -> None:
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=int(self.depth),
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        self._subs[topic] = self.create_subscription(
            self._classes[topic], topic, partial(self._on_message, topic), qos, raw=True
        )
        self._sub_qos[topic] = (best_effort, latched)
        self.get_logger().info(
            f"subscribed {topic} [{self._types[topic]}]"
            f"{' best effort' if best_effort else ''}{' transient local' if latched else ''}"
        )

    @property
    def subscribed(self) -> dict[str, str]:
        return dict(self._types)

    # -- recording ---------------------------------------------------------------------------

    @property
    def writer(self) -> EpisodeWriter | None:
        """The open episode's writer (None when not recording)."""
        return self.rec.writer

    @property
    def bags(self) -> list[Path]:
        """Closed bags, oldest first."""
        return self.rec.bags

    def _on_message(self, topic: str, data: bytes, info: Any) -> None:
        # two arguments after the topic: rclpy then passes the message info (receive / source stamps)
        now = time.time_ns()
        log_ns = pub_ns = now
        if isinstance(info, dict):
            log_ns = int(info.get("received_timestamp") or now)
            pub_ns = int(info.get("source_timestamp") or log_ns)
        win = self._window
        win["messages"] += 1
        win["max_lag_ms"] = max(win["max_lag_ms"], (now - log_ns) * 1e-6)  # DDS receipt -> this callback
        try:
            self.rec.record(
                self.bag_names[topic],
                self._types[topic],
                data,
                log_ns,
                pub_ns,
                partial(self._offered_qos, topic),
                self._subscribed_bag_topics(),
            )
        except RecordingError as e:
            self.get_logger().error(f"cannot record {topic}: {e}; topic dropped")
            self._skipped.add(topic)
            sub = self._subs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)

    # -- frames: /tf and /tf_static built from sim_node's TransformStamped topics ------------------------

    def _start_tf(self) -> None:
        depth = int(self.depth)
        dynamic = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        static = QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.create_subscription(TransformStamped, TRANSFORM_TOPICS[0], self._on_transform, dynamic, raw=True)
        self.create_subscription(TransformStamped, TRANSFORM_TOPICS[1], self._on_static_transform, static, raw=True)

    @staticmethod
    def _times(info: Any) -> tuple[int, int]:
        now = time.time_ns()
        if not isinstance(info, dict):
            return now, now
        log_ns = int(info.get("received_timestamp") or now)
        return log_ns, int(info.get("source_timestamp") or log_ns)

    def _on_transform(self, data: bytes, info: Any) -> None:
        log_ns, pub_ns = self._times(info)
        try:
            tf = transform_stamped_to_tf_cdr(data)
            self.rec.record(
                topic_names.TF, TF_MESSAGE, tf, log_ns, pub_ns, lambda: [TF_QOS], self._subscribed_bag_topics()
            )
        except Exception as e:  # noqa: BLE001 - a bad message must not stop the recording
            self.errors("tf", f"cannot record /tf: {e}")

    def _on_static_transform(self, data: bytes, info: Any) -> None:
        log_ns, _ = self._times(info)
        try:
            tf = transform_stamped_to_tf_cdr(data)
            child = TYPESTORE.deserialize_cdr(bytes(data), TRANSFORM_STAMPED).child_frame_id
            self.rec.latch(topic_names.TF_STATIC, child, TF_MESSAGE, tf, log_ns, [TF_STATIC_QOS])
        except Exception as e:  # noqa: BLE001 - a bad message must not stop the recording
            self.errors("tf_static", f"cannot record /tf_static: {e}")

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        if topic not in self._qos:  # a message came before the discovery tick saw its publisher
            self._qos[topic] = [_qos_dict(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
        return self._qos[topic]

    def _subscribed_bag_topics(self) -> list[str]:
        return [self.bag_names[t] for t in self._subs]

    def _flush_tick(self) -> None:
        self.rec.flush_tick(self._subscribed_bag_topics())
        if self.split_limit.tick(self.rec):  # the split a reset storm deferred
            self._fetch_params()

    def _retry(self) -> None:
        if self.rec.retry():
            self._fetch_params()

    def _describe(self) -> dict[str, Any]:
        """object / method / eval / parameters / info for the metadata (what is known now)."""
        # the sim and the retargeter by their parameters, so that renamed nodes (launch arguments) still count
        sim = next((p for p in self.node_params.values() if "physics_dt" in p), {})
        ret = next((p for p in self.node_params.values() if "eval_mode" in p), {})

        def pick(key: str, *cands: tuple[dict[str, Any], str]) -> Any:
            if key in self.info:
                return self.info[key]
            for params, name in cands:
                if name in params:
                    return params[name]
            return None

        obj = pick("object", (sim, "object"), (sim, "object_shape"), (ret, "object"))
        if obj is None and sim.get("scene_yaml"):
            obj = _scene_object(str(sim["scene_yaml"]))
        return {
            "object": obj,
            "method": pick("method", (ret, "method")),
            "eval": pick("eval", (ret, "eval"), (ret, "eval_mode")),
            "parameters": dict(self.node_params),
            "info": dict(self.info),
            "namespace": self.namespace,
        }

    def start(self, stamp_ns: int | None = None) -> Path:
        """Open a new episode bag (error if one is open)."""
        path = self.rec.start(stamp_ns)
        self.split_limit.opened()
        self._fetch_params()
        return path

    def stop(self, reason: str = "stop service", discard_idle: bool = False) -> tuple[Path, dict[str, Any]]:
        """Close the open bag with its stop metadata; (bag, metadata)."""
        return self.rec.stop(reason, discard_idle)

    def _on_episode(self, msg: Int32, info: Any) -> None:
        value = int(msg.data)
        split_ns = int(info.get("received_timestamp") or 0) if isinstance(info, dict) else 0
        first = self.rec.current is not None and self.rec.current.episode is None
        if self.split_limit.on_episode(self.rec, value, split_ns or time.time_ns()):
            self._fetch_params()
        elif first:
            self._info(f"episode {value} (from {self._episode_topic}): recording into {self.rec.writer.path}")

    def _srv_start(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            resp.message = str(self.start())
            resp.success = True
        except (RecordingError, OSError) as e:
            resp.success, resp.message = False, str(e)
        return resp

    def _srv_stop(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            path, meta = self.stop()
            resp.success = True
            answer = {"bag": str(path), "success": meta["success"], "metrics": meta["metrics"]}
            if meta.get("cut_short"):
                answer.update(
                    cut_short=True,
                    fault=meta["fault"],
                    note=f"the bag was cut short by the disk fault; `hand-retarget bag recover {path}` completes it",
                )
            resp.message = json.dumps(answer)
        except (RecordingError, OSError) as e:
            resp.success, resp.message = False, str(e)
        return resp

    # -- parameters of the other nodes -------------------------------------------------------

    def _fetch_params(self) -> None:
        """Ask every ``parameter_nodes`` node that is up for its parameters (list, then get); the answers
        are polled from the 0.25 s timer (no done-callbacks: no executor tasks to outlive a shutdown)."""
        for name in self.param_nodes:
            if name in self._param_pending:
                continue
            clients = self._param_clients.get(name)
            if clients is None:  # a relative node name resolves in this node's namespace
                clients = (
                    self.create_client(ListParameters, f"{name}/list_parameters"),
                    self.create_client(GetParameters, f"{name}/get_parameters"),
                )
                self._param_clients[name] = clients
            if not clients[0].service_is_ready():
                continue
            self._param_pending[name] = ("list", clients[0].call_async(ListParameters.Request()), [], time.monotonic())

    def _poll_params(self) -> None:
        now = time.monotonic()
        for name, (stage, fut, names, t0) in list(self._param_pending.items()):
            if not fut.done():
                if now - t0 > 5.0:  # the node went away mid-call
                    self._param_pending.pop(name)
                continue
            self._param_pending.pop(name)
            try:
                res = fut.result()
            except Exception:  # noqa: BLE001 - the node went away
                continue
            if stage == "list":
                names = [n for n in res.result.names if n != "use_sim_time"]
                req = GetParameters.Request(names=names)
                self._param_pending[name] = ("get", self._param_clients[name][1].call_async(req), names, now)
            else:
                self.node_params[name] = {n: _param_value(v) for n, v in zip(names, res.values)}
        if not self._param_pending and not all(n in self.node_params for n in self.param_nodes):
            if now - self._last_fetch >= 1.0:  # retry until every node answered once
                self._last_fetch = now
                self._fetch_params()

    def _publish_diagnostics(self) -> None:
        w, win, rec = self.writer, self._window, self.rec
        st = DiagnosticStatus(name=NODE_NAME, hardware_id="rosbag2_mcap")
        st.level = DiagnosticStatus.OK if w is not None else DiagnosticStatus.WARN
        st.message = f"recording {w.path.name}" if w is not None else "not recording"
        if rec.fault is not None:
            st.level = DiagnosticStatus.ERROR
            st.message = f"disk fault {rec.fault_text}: not recording" + (
                f", {rec.cut_bags[-1].name} cut short" if rec.cut_bags else ""
            )
        values = {
            "recording": str(w is not None).lower(),
            "bag": str(w.path) if w is not None else "",
            "episode": str(self.rec.bag_episode if w is not None else self.rec.episode),
            "messages": str(w.message_count if w is not None else 0),
            "rate_hz": f"{win['messages']:.0f}",
            "max_lag_ms": f"{win['max_lag_ms']:.1f}",
            "topics": str(len(self._subs)),
            "bags_closed": str(len(self.bags)),
            "episodes_merged": str(self.split_limit.merged_total),  # changes a reset storm merged (no bag each)
            "disk_fault": rec.fault_text,  # '' when none; e.g. 'ENOSPC (No space left on device)'
            "disk_faults": str(rec.faults),
            "cut_short": str(len(rec.cut_bags)),
            "last_cut_short": str(rec.cut_bags[-1]) if rec.cut_bags else "",
        }
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._pub_diag.publish(arr)
        self._window = {"messages": 0, "max_lag_ms": 0.0}

    def _info(self, text: str) -> None:
        """Log; after the context is shut down (Ctrl-C), to stderr (rosout is gone by then)."""
        if self.context.ok():
            self.get_logger().info(text)
        else:
            print(f"[INFO] [{NODE_NAME}]: {text}", file=sys.stderr, flush=True)

    def _error(self, text: str) -> None:
        if self.context.ok():
            self.get_logger().error(text)
        else:
            print(f"[ERROR] [{NODE_NAME}]: {text}", file=sys.stderr, flush=True)

    # -- shutdown ----------------------------------------------------------------------------

    def destroy_node(self) -> None:
        try:
            self.rec.shutdown()
        except Exception as e:  # noqa: BLE001 - leave the flushed data recoverable
            print(f"[ERROR] [{NODE_NAME}]: cannot close the bag: {e}", file=sys.stderr, flush=True)
        if self.rec.cut_bags:
            self._info(
                f"{len(self.rec.cut_bags)} bag(s) cut short by disk faults (hand-retarget bag recover BAG "
                f"completes them): {', '.join(map(str, self.rec.cut_bags))}"
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, NODE_NAME, args, fatal={RecordingError: 1})


if __name__ == "__main__":
    raise SystemExit(main())
