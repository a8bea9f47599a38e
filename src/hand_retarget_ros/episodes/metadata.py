"""Episode metadata and statistics of a recorded bag (the recorder node and :func:`recover_bag` share them).

Part of the algorithmic core: no rclpy. Episode metadata is a ``std_msgs/String`` JSON on
``/episode/metadata`` (:func:`episode_metadata_json`), also carried into ``metadata.yaml`` ``custom_data``
(:func:`custom_data_from_metadata`); :class:`EpisodeStats` computes an episode's grasp metrics from the
recorded ``/object/pose`` and ``/hand_model/contact_distances``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hand_retarget_ros import topics
from hand_retarget_ros.bags.read import read_topic_arrays
from hand_retarget_ros.bags.typestore import TYPESTORE, BagError
from hand_retarget_ros.episodes.metrics import SCORE_TAIL_S, MetricsConfig, episode_metrics, scored_frames

__all__ = [
    "CONTACT_TOPIC",
    "EPISODE_METADATA_TOPIC",
    "EpisodeStats",
    "OBJECT_TOPIC",
    "SKELETON_TOPIC",
    "custom_data_from_metadata",
    "episode_metadata_json",
    "read_episode_metadata",
]

#: Topic of the per-episode metadata (``std_msgs/msg/String`` holding one JSON object).
EPISODE_METADATA_TOPIC = topics.EPISODE_METADATA
OBJECT_TOPIC = topics.bag(topics.OBJECT_POSE)
SKELETON_TOPIC = topics.bag(topics.SKELETON)
CONTACT_TOPIC = topics.bag(topics.CONTACT_DISTANCES)


class EpisodeStats:
    """Grasp metrics of an episode from its recorded ``/object/pose`` and contact distances.

    Feed every recorded message (:meth:`feed`); only the two topics are decoded (rosbags CDR).
    A frame is a contact-distances message, paired with the latest object pose at or before it.
    The object's rest height is ``rest_z`` if given, else the first recorded object height (the
    sim resets the object onto the table at the start of an episode).

    The metrics score the operator's demonstration: with receipt times (``log_ns``), the frames more than
    ``tail_s`` after the last message of ``activity_topic`` (the skeleton stream) are recorded but not
    scored -- after the stream ends, the retarget node stops publishing (its ``skeleton_timeout_s``, 0.5 s)
    and the sim's watchdog then relaxes the hand, which would otherwise count as dropping the object.
    """

    def __init__(
        self,
        object_topic: str = OBJECT_TOPIC,
        contact_topic: str = CONTACT_TOPIC,
        rest_z: float | None = None,
        config: MetricsConfig | None = None,
        activity_topic: str = SKELETON_TOPIC,
        tail_s: float = SCORE_TAIL_S,
    ) -> None:
        self.object_topic = object_topic
        self.contact_topic = contact_topic
        self.activity_topic, self.tail_ns = activity_topic, int(tail_s * 1e9)
        self.rest_z = rest_z
        self.config = config or MetricsConfig()
        self._z: float | None = None
        self._first_z: float | None = None
        self.object_z: list[float] = []
        self.contact: list[np.ndarray] = []
        self.frame_ns: list[int] = []  # receipt times; -1 = unknown (always scored)
        self.last_activity_ns: int | None = None
        self.decode_errors = 0

    def feed(self, topic: str, msgtype: str, data: bytes | memoryview, log_ns: int | None = None) -> None:
        if topic == self.activity_topic and log_ns is not None:
            self.last_activity_ns = max(log_ns, self.last_activity_ns or log_ns)
            return
        try:
            if topic == self.object_topic and msgtype == "geometry_msgs/msg/PoseStamped":
                z = float(TYPESTORE.deserialize_cdr(bytes(data), msgtype).pose.position.z)
                self._z = z
                if self._first_z is None:
                    self._first_z = z
            elif topic == self.contact_topic and msgtype == "std_msgs/msg/Float64MultiArray":
                values = np.asarray(TYPESTORE.deserialize_cdr(bytes(data), msgtype).data, dtype=np.float64)
                if self._z is not None and values.size == 6:
                    self.object_z.append(self._z)
                    self.contact.append(values)
                    self.frame_ns.append(-1 if log_ns is None else log_ns)
        except Exception:  # noqa: BLE001 - a bad message must not stop the recording
            self.decode_errors += 1

    def metrics(self) -> dict[str, Any]:
        """:func:`metrics.episode_metrics` of the scored frames seen so far, plus ``rest_z`` and
        ``unscored_tail_frames``."""
        rest = self.rest_z if self.rest_z is not None else self._first_z
        n = scored_frames(self.frame_ns, self.last_activity_ns, self.tail_ns)
        if rest is None or not n:
            m = episode_metrics(np.empty(0), 0.0, np.empty((0, 6)), self.config)
        else:
            m = episode_metrics(np.asarray(self.object_z[:n]), rest, np.vstack(self.contact[:n]), self.config)
        m["rest_z"] = rest
        m["unscored_tail_frames"] = len(self.contact) - n
        return m


def episode_metadata_json(phase: str, **fields: Any) -> str:
    """The JSON text of one ``/episode/metadata`` message: ``{"phase": phase, **fields}``.

    Conventional fields: ``episode`` (the ``/sim/episode`` number or null), ``bag``, ``object``,
    ``method``, ``eval``, ``parameters`` (node name -> parameter dict), ``info`` (free-form, from
    the recorder's ``episode_info`` parameter), and at stop ``success``, ``metrics``, ``counts``,
    ``stop_reason``. Values that JSON cannot hold are written with ``str``.
    """
    return json.dumps({"phase": phase, **fields}, default=_json_default, sort_keys=False)


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def custom_data_from_metadata(meta: Mapping[str, Any]) -> dict[str, str]:
    """``custom_data`` entries (strings) for ``metadata.yaml`` from an episode metadata dict."""
    out = {"episode_metadata": json.dumps(meta, default=_json_default)}
    for key in ("object", "method", "eval", "episode", "success", "phase"):
        if meta.get(key) is not None:
            value = meta[key]
            out[key] = json.dumps(value) if not isinstance(value, str) else value
    return out


def read_episode_metadata(path: str | Path) -> list[dict[str, Any]]:
    """Every ``/episode/metadata`` JSON object of a bag (complete or unfinished), in order."""
    try:
        msgs = read_topic_arrays(path, EPISODE_METADATA_TOPIC)
    except BagError:
        return []
    out = []
    for _stamp, msg in msgs:
        try:
            out.append(json.loads(msg.data))
        except (ValueError, TypeError):
            continue
    return out
