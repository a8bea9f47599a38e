"""rosbag2 (MCAP) reading for demonstrations, replays and metrics.

Part of the algorithmic core: this module never imports rclpy. Messages are (de)serialised
with the ``rosbags`` library and its ROS 2 Jazzy typestore, so bags written here open in
``ros2 bag``, Foxglove and the ``mcap`` tools, and bags recorded by ``ros2 bag record`` or the
recorder node read back here.

Topic contracts it speaks (docs/contracts.md §2; every name is an argument, these are the defaults):

==================================  ================================  ==========================================
topic                               type                              content
==================================  ================================  ==========================================
``/hand_pose/skeleton``             ``geometry_msgs/msg/PoseArray``   21 joints (MANO/MediaPipe order), metres,
                                                                      camera optical frame, orientation identity;
                                                                      an empty array means "no hand"
``/object/pose``                    ``geometry_msgs/msg/PoseStamped`` object pose in the world frame
``/hand_model/actions``             ``sensor_msgs/msg/JointState``    29 actuator names and targets; header stamp
                                                                      = stamp of the camera frame it came from
``/hand_model/joint_states``        ``sensor_msgs/msg/JointState``    simulated joint positions / velocities
``/hand_model/keypoints``           ``geometry_msgs/msg/PoseArray``   the model's 21 keypoints, world frame
``/hand_model/contact_distances``   ``std_msgs/msg/Float64MultiArray`` 6 values: palm, thumb..pinky tip
``/sim/state``                      ``std_msgs/msg/Float64MultiArray`` MuJoCo full physics state
==================================  ================================  ==========================================

Reading (:func:`read_skeleton_bag`, :func:`read_topic_arrays`, :func:`describe_bag`) accepts

* a rosbag2 directory (``metadata.yaml`` plus ``.mcap`` or ``.db3`` storage files), as written
  by ``ros2 bag record``, by rosbags or by :class:`~hand_retarget_ros.bags.write.BagWriter`;
* a bare ``.mcap`` file (what :class:`~hand_retarget_ros.bags.write.BagWriter` writes when its path
  ends in ``.mcap``) or a bare ``.db3`` file;
* an unfinished MCAP: a file cut mid-way (no footer, e.g. a killed recorder) or a bag directory
  whose ``metadata.yaml`` was never written. The complete records are recovered with mcap's
  ``StreamReader`` (:mod:`hand_retarget_ros.bags.mcap_stream`, CRCs checked) and a :class:`warnings.warn`
  says how many messages were recovered; when nothing at all can be recovered, :class:`BagError` is raised.

Every failure a caller can act on is a :class:`BagError` with the path and what is wrong; the
libraries' own exceptions are rewrapped (chained as ``__cause__``).

Timestamps: a message is written with bag log time = header stamp = ``stamp_ns``. When reading
skeleton frames, :attr:`SkeletonFrame.stamp_ns` is the header stamp (the camera frame's time),
or the bag log time if the header stamp is zero. :func:`read_topic_arrays` returns the bag log
time (messages such as ``Float64MultiArray`` have no header).

Note for live recording: the rosbags MCAP writer holds up to 1 MiB of messages in memory before
it writes a chunk, so a killed process loses that much; :meth:`~hand_retarget_ros.bags.write.BagWriter.close` is what
makes a bag complete and indexed.
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Message, Schema
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_idl, get_types_from_msg

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.mcap_stream import is_mcap, stream_records
from hand_retarget_ros.bags.typestore import MAX_ABS_COORD_M, NUM_JOINTS, POSE_ARRAY, POSE_STAMPED, TYPESTORE, BagError

__all__ = [
    "BagSummary",
    "SkeletonBag",
    "SkeletonFrame",
    "describe_bag",
    "read_skeleton_bag",
    "read_topic_arrays",
    "read_topics",
]

#: Frame rate assumed when a bag has fewer than two skeleton frames.
DEFAULT_RATE_HZ = 60.0
_NS = 1_000_000_000


@dataclass
class SkeletonFrame:
    """One ``/hand_pose/skeleton`` message.

    ``joints`` is ``None`` for an empty PoseArray (no hand in view; ``error`` is ``None`` then)
    and for a malformed frame, where ``error`` says what is wrong (wrong joint count, non-finite
    or absurd coordinates, undecodable message). Malformed frames are kept, not dropped, so the
    caller can log and skip them and frame indices stay aligned with the bag.
    """

    stamp_ns: int
    joints: np.ndarray | None  # (21, 3) float64, metres, camera optical frame
    frame_id: str
    error: str | None = None


@dataclass
class SkeletonBag:
    """The skeleton stream of a bag, plus the first object pose if the bag has one."""

    frames: list[SkeletonFrame]
    object_pose: tuple[np.ndarray, np.ndarray] | None  # (pos xyz (3,), quat wxyz (4,))
    rate_hz: float  # median of stamp differences; 60.0 with fewer than 2 frames
    topics: dict[str, str] = field(default_factory=dict)  # every topic in the bag -> msgtype


@dataclass
class BagSummary:
    """What :func:`describe_bag` reports."""

    path: Path
    topics: dict[str, str]  # topic -> msgtype
    counts: dict[str, int]  # topic -> message count
    start_ns: int | None  # first bag log time, None for an empty bag
    end_ns: int | None  # last bag log time
    recovered: bool  # True when read from an unfinished / corrupt file


# --------------------------------------------------------------------------------------------
# Loading the raw messages of any bag form
# --------------------------------------------------------------------------------------------


@dataclass
class _RawBag:
    """Undecoded content of a bag: the wanted topics' messages, in log-time order."""

    topics: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    msgdefs: dict[str, tuple[str, str]] = field(default_factory=dict)  # msgtype -> (text, 'msg'|'idl')
    messages: list[tuple[str, str, int, bytes]] = field(default_factory=list)  # topic, type, log ns, cdr
    start_ns: int | None = None
    end_ns: int | None = None
    problems: list[str] = field(default_factory=list)  # one line per unfinished / corrupt file
    recovered: int = 0  # wanted messages that came from unfinished / corrupt files

    def note_time(self, stamp: int) -> None:
        self.start_ns = stamp if self.start_ns is None else min(self.start_ns, stamp)
        self.end_ns = stamp if self.end_ns is None else max(self.end_ns, stamp)


def _wants(wanted: Collection[str] | None, topic: str) -> bool:
    return wanted is None or topic in wanted


def _read_with_rosbags(path: Path, wanted: Collection[str] | None, raw: _RawBag) -> None:
    """Read a complete bag (directory, .mcap or .db3) with rosbags; library errors propagate."""
    with Reader(path) as reader:
        conns = list(reader.connections)
        for conn in conns:
            raw.topics.setdefault(conn.topic, conn.msgtype)
            raw.counts[conn.topic] = raw.counts.get(conn.topic, 0) + conn.msgcount
            if conn.msgdef.data and conn.msgtype not in raw.msgdefs:
                fmt = "idl" if conn.msgdef.format.name == "IDL" else "msg"
                raw.msgdefs[conn.msgtype] = (conn.msgdef.data, fmt)
        if reader.message_count:
            raw.note_time(reader.start_time)
            raw.note_time(reader.end_time - 1)
        selected = [c for c in conns if _wants(wanted, c.topic)]
        if not selected:  # Reader.messages(()) would mean "all connections"
            return
        for conn, stamp, data in reader.messages(connections=selected):
            raw.messages.append((conn.topic, conn.msgtype, stamp, bytes(data)))


def _stream_mcap(path: Path, wanted: Collection[str] | None, raw: _RawBag) -> str | None:
    """Read an MCAP file sequentially (:func:`mcap_stream.stream_records`), keeping every complete record.

    Returns ``None`` when the file reads to its footer, else a description of why it stopped: a file
    cut mid-way gives the messages of every chunk written before the cut.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str]] = {}
    seen_counts: dict[str, int] = {}
    messages: list[tuple[str, str, int, bytes]] = []

    def on_record(record: Any) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = schemas.get(record.schema_id)
            msgtype = schema.name if schema else ""
            channels[record.id] = (record.topic, msgtype)
            if schema and schema.data and msgtype not in raw.msgdefs:
                fmt = "idl" if schema.encoding == "ros2idl" else "msg"
                raw.msgdefs[msgtype] = (schema.data.decode("utf-8", "replace"), fmt)
        elif isinstance(record, Message):
            topic, msgtype = channels.get(record.channel_id, ("", ""))
            if not topic:
                return
            seen_counts[topic] = seen_counts.get(topic, 0) + 1
            raw.note_time(record.log_time)
            if _wants(wanted, topic):
                messages.append((topic, msgtype, record.log_time, bytes(record.data)))

    problem = stream_records(path, on_record)
    for topic, msgtype in channels.values():
        raw.topics.setdefault(topic, msgtype)
        raw.counts.setdefault(topic, 0)
    for topic, count in seen_counts.items():
        raw.counts[topic] += count
    raw.messages.extend(messages)
    if problem is not None:
        raw.recovered += len(messages)
    return problem


def _read_mcap_file(path: Path, wanted: Collection[str] | None, raw: _RawBag) -> None:
    """Read one MCAP file: indexed with rosbags when it is complete, else by streaming."""
    if path.suffix == ".mcap":
        part = _RawBag()
        try:
            _read_with_rosbags(path, wanted, part)
        except Exception:  # noqa: BLE001 - unfinished or damaged: fall back to streaming
            pass
        else:
            _merge(raw, part)
            return
    problem = _stream_mcap(path, wanted, raw)
    if problem is not None:
        raw.problems.append(f"{path.name}: {problem}")


def _merge(into: _RawBag, part: _RawBag) -> None:
    for topic, msgtype in part.topics.items():
        into.topics.setdefault(topic, msgtype)
    for topic, count in part.counts.items():
        into.counts[topic] = into.counts.get(topic, 0) + count
    for msgtype, msgdef in part.msgdefs.items():
        into.msgdefs.setdefault(msgtype, msgdef)
    into.messages.extend(part.messages)
    for stamp in (part.start_ns, part.end_ns):
        if stamp is not None:
            into.note_time(stamp)


def _read_raw(path: str | Path, wanted: Collection[str] | None) -> _RawBag:
    """Load the messages of ``wanted`` topics (all when ``None``) from any supported bag form."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such file or directory")
    raw = _RawBag()
    try:
        if p.is_dir():
            mcaps = sorted(x for x in p.glob("*.mcap") if x.is_file())
            if (p / "metadata.yaml").exists():
                try:
                    _read_with_rosbags(p, wanted, raw)
                except Exception as err:
                    if not mcaps:
                        raise BagError(f"{p}: cannot read rosbag2 directory: {err}") from err
                    raw = _RawBag(problems=[f"rosbags cannot open the directory ({err})"])
                    for mcap in mcaps:
                        _read_mcap_file(mcap, wanted, raw)
            elif mcaps:
                raw.problems.append("metadata.yaml is missing (recording not closed?)")
                for mcap in mcaps:
                    _read_mcap_file(mcap, wanted, raw)
            else:
                db3s = sorted(p.glob("*.db3"))
                if len(db3s) == 1:
                    _read_with_rosbags(db3s[0], wanted, raw)
                else:
                    content = sorted(x.name for x in p.iterdir())[:10]
                    raise BagError(
                        f"{p}: not a rosbag2 directory: no metadata.yaml and no .mcap file"
                        f" (contains: {', '.join(content) or 'nothing'})"
                    )
        elif p.suffix == ".db3":
            _read_with_rosbags(p, wanted, raw)
        elif p.suffix == ".mcap" or is_mcap(p):
            _read_mcap_file(p, wanted, raw)
        else:
            raise BagError(
                f"{p}: not a rosbag2 bag: expected a bag directory with metadata.yaml, an .mcap file or a .db3 file"
            )
    except BagError:
        raise
    except Exception as err:
        raise BagError(f"{p}: cannot read bag: {type(err).__name__}: {err}") from err

    if raw.problems:
        if not raw.topics and not raw.messages:
            raise BagError(
                f"{p}: corrupt or truncated bag, no complete message could be recovered ({'; '.join(raw.problems)})"
            )
        total = sum(raw.counts.values())
        warnings.warn(
            f"{p}: unfinished or corrupt bag ({'; '.join(raw.problems)}); recovered"
            f" {raw.recovered} messages of the requested topics ({total} in all)",
            stacklevel=3,
        )
    raw.messages.sort(key=lambda m: m[2])  # stable: file order for equal stamps
    return raw


def _ensure_type(msgtype: str, raw: _RawBag) -> None:
    """Register a message type found in the bag but missing from the Jazzy typestore."""
    if msgtype in TYPESTORE.types or msgtype not in raw.msgdefs:
        return
    text, fmt = raw.msgdefs[msgtype]
    try:
        types = get_types_from_idl(text) if fmt == "idl" else get_types_from_msg(text, msgtype)
        TYPESTORE.register(types)
    except Exception:  # noqa: BLE001 - decoding then fails with a clear message
        pass


def _decode(raw: _RawBag, msgtype: str, data: bytes) -> Any:
    _ensure_type(msgtype, raw)
    return TYPESTORE.deserialize_cdr(data, msgtype)


def _require_topic(p: Path, raw: _RawBag, topic: str) -> str:
    if topic not in raw.topics:
        listing = ", ".join(f"{t} [{m}]" for t, m in sorted(raw.topics.items())) or "none"
        raise BagError(f"{p}: topic {topic!r} not in bag; topics: {listing}")
    return raw.topics[topic]


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def _skeleton_frame(msg: Any, log_ns: int) -> SkeletonFrame:
    stamp = _stamp_ns(msg.header) or log_ns
    frame_id = str(msg.header.frame_id)
    count = len(msg.poses)
    if count == 0:
        return SkeletonFrame(stamp, None, frame_id, None)
    if count != NUM_JOINTS:
        return SkeletonFrame(stamp, None, frame_id, f"expected {NUM_JOINTS} joints, got {count}")
    pts = np.array([(q.position.x, q.position.y, q.position.z) for q in msg.poses], dtype=np.float64)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite).tolist()
        return SkeletonFrame(stamp, None, frame_id, f"non-finite coordinates in joints {bad}")
    worst = float(np.abs(pts).max())
    if worst > MAX_ABS_COORD_M:
        bad = np.flatnonzero((np.abs(pts) > MAX_ABS_COORD_M).any(axis=1)).tolist()
        return SkeletonFrame(
            stamp,
            None,
            frame_id,
            f"absurd coordinates (|{worst:.3g}| m > {MAX_ABS_COORD_M:g} m) in joints {bad}",
        )
    return SkeletonFrame(stamp, pts, frame_id, None)


def _median_rate(stamps: Sequence[int]) -> float:
    if len(stamps) < 2:
        return DEFAULT_RATE_HZ
    diffs = np.diff(np.asarray(stamps, dtype=np.int64))
    diffs = diffs[diffs > 0]
    if diffs.size == 0:
        return DEFAULT_RATE_HZ
    return float(_NS / np.median(diffs))


def read_skeleton_bag(
    path: str | Path,
    topic: str = topic_names.bag(topic_names.SKELETON),
    object_topic: str = topic_names.bag(topic_names.OBJECT_POSE),
) -> SkeletonBag:
    """Read the skeleton stream (``PoseArray``, 21 joints) and the first object pose of a bag.

    Args:
        path: rosbag2 directory, bare ``.mcap`` / ``.db3`` file, or an unfinished MCAP.
        topic: skeleton topic; it must exist and be ``geometry_msgs/msg/PoseArray``.
        object_topic: optional ``geometry_msgs/msg/PoseStamped`` topic; its first message gives
            :attr:`SkeletonBag.object_pose` (``None`` when the topic is absent or empty).

    Returns:
        Frames in bag order, malformed ones flagged in :attr:`SkeletonFrame.error`.

    Raises:
        BagError: path missing, not a bag, unreadable / nothing recoverable, ``topic`` missing
            (the message lists the bag's topics), or a topic with the wrong message type.
    """
    p = Path(path)
    raw = _read_raw(p, {topic, object_topic})
    msgtype = _require_topic(p, raw, topic)
    if msgtype != POSE_ARRAY:
        raise BagError(f"{p}: topic {topic!r} has type {msgtype!r}, expected {POSE_ARRAY!r}")
    obj_type = raw.topics.get(object_topic)
    if obj_type is not None and obj_type != POSE_STAMPED:
        raise BagError(f"{p}: topic {object_topic!r} has type {obj_type!r}, expected {POSE_STAMPED!r}")

    frames: list[SkeletonFrame] = []
    object_pose: tuple[np.ndarray, np.ndarray] | None = None
    for msg_topic, msg_type, log_ns, data in raw.messages:
        if msg_topic == topic and msg_type == POSE_ARRAY:
            try:
                frames.append(_skeleton_frame(_decode(raw, msg_type, data), log_ns))
            except Exception as err:  # noqa: BLE001 - keep the frame, flag it
                frames.append(SkeletonFrame(log_ns, None, "", f"undecodable message: {err}"))
        elif msg_topic == object_topic and msg_type == POSE_STAMPED and object_pose is None:
            try:
                pose = _decode(raw, msg_type, data).pose
            except Exception as err:
                raise BagError(f"{p}: undecodable message on {object_topic!r}: {err}") from err
            object_pose = (
                np.array([pose.position.x, pose.position.y, pose.position.z], dtype=np.float64),
                np.array(
                    [pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z],
                    dtype=np.float64,
                ),
            )
    return SkeletonBag(
        frames=frames,
        object_pose=object_pose,
        rate_hz=_median_rate([f.stamp_ns for f in frames]),
        topics=dict(sorted(raw.topics.items())),
    )


def read_topic_arrays(path: str | Path, topic: str) -> list[tuple[int, Any]]:
    """All messages of ``topic`` as ``(bag log time ns, decoded rosbags message)``, in time order.

    The messages are :data:`TYPESTORE` dataclasses (``msg.position`` of a JointState is an
    ``np.ndarray``, ``msg.poses`` of a PoseArray a list of Pose, ...). For bags written by
    :class:`BagWriter` the log time equals the header stamp.

    Raises:
        BagError: as :func:`read_skeleton_bag`; also when a message cannot be decoded.
    """
    p = Path(path)
    raw = _read_raw(p, {topic})
    _require_topic(p, raw, topic)
    return _decode_all(p, raw)[topic]


def read_topics(path: str | Path, topics: Collection[str]) -> dict[str, list[tuple[int, Any]]]:
    """The messages of several topics in one pass over the bag: topic -> ``[(bag log time ns, decoded
    message), ...]`` in time order, as :func:`read_topic_arrays` gives them, for each of ``topics`` that the
    bag has (absent topics are left out, not an error: a caller's optional streams).

    Raises:
        BagError: as :func:`read_topic_arrays`, except for a missing topic.
    """
    p = Path(path)
    raw = _read_raw(p, set(topics))
    return {t: msgs for t, msgs in _decode_all(p, raw).items() if t in topics}


def _decode_all(p: Path, raw: _RawBag) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in raw.topics}
    for topic, msgtype, log_ns, data in raw.messages:
        try:
            out.setdefault(topic, []).append((log_ns, _decode(raw, msgtype, data)))
        except Exception as err:
            raise BagError(f"{p}: undecodable {msgtype!r} message on {topic!r} at {log_ns} ns: {err}") from err
    return out


def describe_bag(path: str | Path) -> BagSummary:
    """Topics, message types, message counts and time range of a bag (for ``hand-retarget info``).

    Reads no message payloads for complete bags; an unfinished MCAP is scanned (with a warning).
    """
    p = Path(path)
    raw = _read_raw(p, ())
    return BagSummary(
        path=p,
        topics=dict(sorted(raw.topics.items())),
        counts={t: raw.counts.get(t, 0) for t in sorted(raw.topics)},
        start_ns=raw.start_ns,
        end_ns=raw.end_ns,
        recovered=bool(raw.problems),
    )
