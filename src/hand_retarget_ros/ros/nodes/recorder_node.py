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

The parameters are declared in :mod:`.recorder_params`, the recorded topics' subscriptions are made in
:mod:`.recorder_topics`, the other nodes' parameters are fetched in :mod:`.peer_parameters`.
"""

from __future__ import annotations

import json
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Int32
from std_srvs.srv import Trigger

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.crash_safe_writer import EpisodeWriter, RecordingError
from hand_retarget_ros.bags.typestore import TYPESTORE
from hand_retarget_ros.episodes.recorder import EpisodeRecorder
from hand_retarget_ros.episodes.splits import SplitLimiter
from hand_retarget_ros.ros.nodes import LATCHED_QOS, LogLimiter, run_node, spin_node
from hand_retarget_ros.ros.nodes.peer_parameters import ParameterFetcher, describe_run
from hand_retarget_ros.ros.nodes.recorder_params import (
    DEFAULT_TOPICS,
    DEPTH_TOPICS,
    SCENE_TOPICS,
    RecorderParams,
    declare_recorder_parameters,
)
from hand_retarget_ros.ros.nodes.recorder_topics import (
    TF_QOS,
    TF_STATIC_QOS,
    TRANSFORM_TOPICS,
    RecordedTopics,
    resolve_topics,
    subscribe_transforms,
)
from hand_retarget_ros.viz.frames import TF_MESSAGE, TRANSFORM_STAMPED, transform_stamped_to_tf_cdr

__all__ = [
    "DEFAULT_TOPICS",
    "DEPTH_TOPICS",
    "NODE_NAME",
    "SCENE_TOPICS",
    "TF_QOS",
    "TF_STATIC_QOS",
    "TRANSFORM_TOPICS",
    "RecorderNode",
    "main",
]

NODE_NAME = "recorder_node"


class RecorderNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = p = declare_recorder_parameters(self)
        self.namespace = self.get_namespace()
        # graph name (resolved: namespace, remappings) -> the name in the bag (the namespace taken off)
        self.bag_names, activity = resolve_topics(self, p.topics, p.activity_topics)
        self.topics = list(self.bag_names)
        p.check()
        self.info = p.info()
        self.rec = self._episode_recorder(p, activity)
        self._recorded = RecordedTopics(self, self.topics, p.queue_depth, self._on_message)
        self._peers = ParameterFetcher(self, p.parameter_nodes)
        self._create_interfaces(p)
        self.errors = LogLimiter(self.get_logger())
        self.split_limit = self._split_limiter(p)
        if p.record_tf:
            subscribe_transforms(self, p.queue_depth, self._on_transform, self._on_static_transform)
        self._recorded.discover()
        self.get_logger().info(
            f"recording {', '.join(self.topics)}{', /tf, /tf_static' if p.record_tf else ''} into {p.output_dir}/ "
            f"(autostart {p.autostart}, split on {p.episode_topic} {p.split_on_episode})"
        )
        if p.autostart:
            self._autostart()

    def _episode_recorder(self, p: RecorderParams, activity: tuple[str, ...]) -> EpisodeRecorder:
        """The core's episode state machine, reporting through this node's log."""
        return EpisodeRecorder(
            p.recorder_config(activity),
            describe=self._describe,
            log=self._info,
            warn=lambda text: self.get_logger().warning(text),
            error=self._error,
        )

    def _split_limiter(self, p: RecorderParams) -> SplitLimiter:
        """``min_episode_s`` / ``max_episodes_per_min``: one warning per 10 s for a reset storm."""
        split_log = LogLimiter(self.get_logger(), period=10.0)
        return SplitLimiter(p.min_episode_s, p.max_episodes_per_min, lambda text: split_log("split", text, "warning"))

    def _create_interfaces(self, p: RecorderParams) -> None:
        """/sim/episode, the start / stop services, the housekeeping timers and /diagnostics."""
        self.create_subscription(Int32, p.episode_topic, self._on_episode, LATCHED_QOS)  # (msg, info) callback
        self.create_service(Trigger, topic_names.RECORDER_START, self._srv_start)
        self.create_service(Trigger, topic_names.RECORDER_STOP, self._srv_stop)
        # Housekeeping on a steady clock also on use_sim_time: the crash-safety flush, discovery and the parameter
        # polling must go on when /clock stops (the sim gone). Bag log times are DDS receipt times (wall clock)
        # as ros2 bag record's; the messages' header stamps carry the simulated time.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(max(0.05, float(p.discovery_period_s)), self._recorded.discover, clock=steady)
        self.create_timer(0.1, self._flush_tick, clock=steady)
        self._pub_diag = self.create_publisher(DiagnosticArray, topic_names.DIAGNOSTICS, 10)
        self._window = {"messages": 0, "max_lag_ms": 0.0}
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)  # rate_hz: messages per wall second
        self.create_timer(0.25, self._peers.poll, clock=steady)
        self.create_timer(float(p.fault_retry_s), self._retry, clock=steady)

    def _autostart(self) -> None:
        try:
            self.start()
        except RecordingError as e:  # a disk fault (reported): retried, the node serves on
            if self.rec.fault is None:
                raise
            self.get_logger().warning(f"not recording yet: {e}")

    @property
    def subscribed(self) -> dict[str, str]:
        return dict(self._recorded.types)

    @property
    def node_params(self) -> dict[str, dict[str, Any]]:
        """node name -> parameters of the ``parameter_nodes`` that answered."""
        return self._peers.params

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
                self._recorded.types[topic],
                data,
                log_ns,
                pub_ns,
                partial(self._recorded.offered_qos, topic),
                self._subscribed_bag_topics(),
            )
        except RecordingError as e:
            self.get_logger().error(f"cannot record {topic}: {e}; topic dropped")
            self._recorded.drop(topic)

    # -- frames: /tf and /tf_static built from sim_node's TransformStamped topics ------------------------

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

    def _subscribed_bag_topics(self) -> list[str]:
        return [self.bag_names[t] for t in self._recorded.subs]

    def _flush_tick(self) -> None:
        self.rec.flush_tick(self._subscribed_bag_topics())
        if self.split_limit.tick(self.rec):  # the split a reset storm deferred
            self._peers.fetch()

    def _retry(self) -> None:
        if self.rec.retry():
            self._peers.fetch()

    def _describe(self) -> dict[str, Any]:
        """object / method / eval / parameters / info for the metadata (what is known now)."""
        return describe_run(self.node_params, self.info, self.namespace)

    def start(self, stamp_ns: int | None = None) -> Path:
        """Open a new episode bag (error if one is open)."""
        path = self.rec.start(stamp_ns)
        self.split_limit.opened()
        self._peers.fetch()
        return path

    def stop(self, reason: str = "stop service", discard_idle: bool = False) -> tuple[Path, dict[str, Any]]:
        """Close the open bag with its stop metadata; (bag, metadata)."""
        return self.rec.stop(reason, discard_idle)

    def _on_episode(self, msg: Int32, info: Any) -> None:
        value = int(msg.data)
        split_ns = int(info.get("received_timestamp") or 0) if isinstance(info, dict) else 0
        first = self.rec.current is not None and self.rec.current.episode is None
        if self.split_limit.on_episode(self.rec, value, split_ns or time.time_ns()):
            self._peers.fetch()
        elif first:
            self._info(f"episode {value} (from {self.params.episode_topic}): recording into {self.rec.writer.path}")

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
            "topics": str(len(self._recorded.subs)),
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
    # the single-threaded executor: the bag's receive times come from each message's MessageInfo
    return run_node(RecorderNode, NODE_NAME, args, spin=lambda n: spin_node(n, "single"), fatal={RecordingError: 1})


if __name__ == "__main__":
    raise SystemExit(main())
