"""Crash-safe rosbag2 (MCAP) episode recording and recovery.

Part of the algorithmic core: no rclpy here. The recorder node (``nodes/recorder_node.py``) hands
serialised CDR bytes straight to :class:`EpisodeWriter`; ``hand-retarget bag recover`` calls
:func:`recover_bag`.

Why not the rosbags writer: it keeps up to 1 MiB of messages in memory (one chunk) and writes
``metadata.yaml`` only at close, so a killed recorder loses up to a megabyte of the newest
messages (docs/contracts.md §6). :class:`EpisodeWriter` writes the MCAP itself with the ``mcap`` library:

* chunked like rosbags / rosbag2 (``ros2`` profile, ``ros2msg`` schemas generated from the
  ROS 2 Jazzy typestore, channel metadata ``offered_qos_profiles`` + ``topic_type_hash``, no
  compression), but the pending chunk is closed and pushed to the OS at least every
  ``flush_interval_s`` (default 0.25 s). A SIGKILL then loses at most that much plus what sits
  in the DDS queue: the OS page cache keeps what was written (an fsync happens at close only);
* the summary, a ``rosbag2`` metadata record and ``metadata.yaml`` (rosbag2 format version 9,
  the same layout rosbags writes: ``<bag>/<bag>.mcap``) are written on :meth:`EpisodeWriter.close`.

An unfinished bag (no footer, no ``metadata.yaml``) reads back through ``bag_io`` already (with a
warning); :func:`recover_bag` turns it into a complete, indexed bag that ``ros2 bag play``,
rosbags and the ``mcap`` tools open: every complete record is streamed out of the damaged file
(mcap's ``StreamReader``), rewritten, and ``metadata.yaml`` is rebuilt. Episode metadata (a
``std_msgs/String`` JSON on ``/episode/metadata``, see :func:`episode_metadata_json`) is carried
into ``custom_data``; when the recording never reached its stop, the episode's metrics are
recomputed from the recorded ``/object/pose`` and ``/hand_model/contact_distances`` and a final
metadata message with ``"phase": "recovered"`` is appended.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .bag_io import TYPESTORE
from .metrics import SCORE_TAIL_S, MetricsConfig, episode_metrics, scored_frames

__all__ = [
    'DEFAULT_FLUSH_INTERVAL_S',
    'EPISODE_METADATA_TOPIC',
    'EpisodeStats',
    'EpisodeWriter',
    'RecordingError',
    'RecoveryReport',
    'STRING_TYPE',
    'episode_metadata_json',
    'qos_profile_dict',
    'read_episode_metadata',
    'recover_bag',
]

#: Upper bound on the age of the oldest message not yet handed to the OS.
DEFAULT_FLUSH_INTERVAL_S = 0.25
#: Topic of the per-episode metadata (``std_msgs/msg/String`` holding one JSON object).
EPISODE_METADATA_TOPIC = '/episode/metadata'
STRING_TYPE = 'std_msgs/msg/String'
OBJECT_TOPIC = '/object/pose'
SKELETON_TOPIC = '/hand_pose/skeleton'
CONTACT_TOPIC = '/hand_model/contact_distances'

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_CHUNK_SIZE = 768 * 1024  # rosbag2's default mcap chunk size; time-based flushes usually come first
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}  # how rosbag2 writes an infinite QoS duration


class RecordingError(Exception):
    """A bag cannot be written or recovered as asked; the message names the path and the problem."""


def qos_profile_dict(
    reliability: str = 'reliable',
    durability: str = 'volatile',
    history: str = 'keep_last',
    depth: int = 10,
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = 'automatic',
    liveliness_lease_ns: int | None = None,
) -> dict[str, Any]:
    """One offered QoS profile in rosbag2 v9 ``metadata.yaml`` form (policy names lower case).

    A duration of ``None`` (or beyond rosbag2's infinity) is written as rosbag2's infinite value.
    """

    def dur(ns: int | None) -> dict[str, int]:
        if ns is None or ns <= 0 or ns >= _INFINITE['sec'] * 10**9:
            return dict(_INFINITE)
        sec, nsec = divmod(int(ns), 10**9)
        return {'sec': sec, 'nsec': nsec}

    return {
        'history': history.lower(),
        'depth': int(depth),
        'reliability': reliability.lower(),
        'durability': durability.lower(),
        'deadline': dur(deadline_ns),
        'lifespan': dur(lifespan_ns),
        'liveliness': liveliness.lower(),
        'liveliness_lease_duration': dur(liveliness_lease_ns),
        'avoid_ros_namespace_conventions': False,
    }


def _msgdef(msgtype: str) -> tuple[str, str]:
    """(ros2msg text with dependencies, RIHS01 hash) of a ROS 2 Jazzy message type."""
    try:
        text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
        return text, TYPESTORE.hash_rihs01(msgtype)
    except Exception as err:  # noqa: BLE001 - the typestore raises several kinds
        raise RecordingError(f'unknown message type {msgtype!r} (not in the ROS 2 Jazzy typestore): {err}') from None


def _dump_qos(profiles: Sequence[Mapping[str, Any]]) -> str:
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip() \
        if profiles else ''


@dataclass
class _Topic:
    topic: str
    msgtype: str
    channel_id: int
    rihs01: str
    qos: list[dict[str, Any]]
    serialization_format: str = 'cdr'
    count: int = 0


class EpisodeWriter:
    """Write one rosbag2 bag directory (MCAP storage, format version 9), crash-safe.

    ``path`` is the bag directory to create; the storage file is ``<path>/<storage_name>`` (default
    ``<dirname>.mcap``, as rosbags names it). Nothing of a message is held back for longer than
    ``flush_interval_s``, provided :meth:`write` or :meth:`maybe_flush` is called regularly (the
    recorder node calls :meth:`maybe_flush` from a 0.1 s timer). Not thread-safe: call it from one
    thread (an rclpy single-threaded executor is one).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
        storage_name: str | None = None,
        overwrite: bool = False,
        clock: Callable[[], float] = time.monotonic,
        library: str = 'hand_retarget_ros recording',
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise RecordingError(f'{self.path}: already exists')
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        self.storage_path = self.path / (storage_name or f'{self.path.name}.mcap')
        self.flush_interval_s = float(flush_interval_s)
        self.custom_data: dict[str, str] = {}
        self._clock = clock
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.message_count = 0
        self._pending = 0  # messages written since the last flush
        self._last_flush = clock()
        try:
            self.path.mkdir(parents=True)
            self._stream = self.storage_path.open('xb')
        except OSError as err:
            raise RecordingError(f'{self.path}: cannot create bag: {err}') from err
        self._mcap = Writer(self._stream, chunk_size=_CHUNK_SIZE, compression=CompressionType.NONE)
        self._mcap.start(profile='ros2', library=library)
        self._stream.flush()
        self._closed = False

    # -- topics ------------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        return not self._closed

    @property
    def topics(self) -> dict[str, str]:
        """topic -> message type of every topic added so far."""
        return {t.topic: t.msgtype for t in self._topics.values()}

    @property
    def counts(self) -> dict[str, int]:
        return {t.topic: t.count for t in self._topics.values()}

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        offered_qos: Sequence[Mapping[str, Any]] = (),
        *,
        msgdef: tuple[str, str] | None = None,
        rihs01: str | None = None,
        serialization_format: str = 'cdr',
    ) -> None:
        """Add a channel for ``topic`` (``msgtype`` like ``'sensor_msgs/msg/JointState'``).

        The schema comes from the ROS 2 Jazzy typestore unless ``msgdef`` = (text, encoding
        ``'ros2msg'`` | ``'ros2idl'``) is given (recovery passes the original file's schema).
        Adding a topic twice with the same type is a no-op; with another type, an error.
        """
        self._check_open()
        known = self._topics.get(topic)
        if known is not None:
            if known.msgtype != msgtype:
                raise RecordingError(f'{self.path}: topic {topic!r} already has type {known.msgtype!r}, not {msgtype!r}')
            return
        if msgdef is None:
            text, digest = _msgdef(msgtype)
            msgdef = (text, 'ros2msg')
            rihs01 = rihs01 or digest
        elif rihs01 is None:
            try:
                rihs01 = TYPESTORE.hash_rihs01(msgtype)
            except Exception:  # noqa: BLE001 - a type this typestore lacks keeps an empty hash
                rihs01 = ''
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = self._mcap.register_schema(msgtype, msgdef[1], msgdef[0].encode())
            self._schemas[msgtype] = schema_id
        qos = [dict(p) for p in offered_qos]
        meta = {'offered_qos_profiles': _dump_qos(qos), 'topic_type_hash': rihs01 or ''}
        cid = self._mcap.register_channel(topic, serialization_format, schema_id, meta)
        self._topics[topic] = _Topic(topic, msgtype, cid, rihs01 or '', qos, serialization_format)

    def rename(self, path: str | Path) -> None:
        """Move the open bag to the directory ``path`` (storage file renamed to ``<name>.mcap`` too,
        when it had the default name). The open file stays valid (POSIX rename)."""
        self._check_open()
        new = Path(path)
        if new.exists():
            raise RecordingError(f'{new}: already exists')
        default_name = self.storage_path.name == f'{self.path.name}.mcap'
        self.path.rename(new)
        self.storage_path = new / self.storage_path.name
        self.path = new
        if default_name:
            target = new / f'{new.name}.mcap'
            self.storage_path.rename(target)
            self.storage_path = target

    # -- writing -----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f'{self.path}: bag is closed')

    def write(self, topic: str, data: bytes | memoryview, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int = 0) -> None:
        """Write one serialised message of an added topic; flushes when the interval has passed."""
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise RecordingError(f'{self.path}: topic {topic!r} was not added')
        log = int(log_time_ns)
        self._mcap.add_message(t.channel_id, log, bytes(data), int(publish_time_ns if publish_time_ns else log),
                               sequence)
        t.count += 1
        self.message_count += 1
        self._pending += 1
        self.start_ns = log if self.start_ns is None else min(self.start_ns, log)
        self.end_ns = log if self.end_ns is None else max(self.end_ns, log)
        self.maybe_flush()

    def write_msg(self, topic: str, msgtype: str, msg: Any, log_time_ns: int) -> None:
        """Serialise a rosbags message object (:data:`bag_io.TYPESTORE`) and write it, adding the topic."""
        if not self.has_topic(topic):
            self.add_topic(topic, msgtype)
        self.write(topic, TYPESTORE.serialize_cdr(msg, msgtype), log_time_ns)

    def write_string(self, topic: str, text: str, log_time_ns: int) -> None:
        """Write a ``std_msgs/msg/String`` (used for ``/episode/metadata``)."""
        self.write_msg(topic, STRING_TYPE, TYPESTORE.types[STRING_TYPE](data=text), log_time_ns)

    def flush(self) -> None:
        """Close the pending chunk and hand everything written so far to the OS (no fsync)."""
        if self._closed:
            return
        self._mcap.flush()
        self._pending = 0
        self._last_flush = self._clock()

    def maybe_flush(self) -> bool:
        """Flush if messages are pending and ``flush_interval_s`` has passed since the last flush."""
        if self._pending and self._clock() - self._last_flush >= self.flush_interval_s:
            self.flush()
            return True
        return False

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of ``metadata.yaml`` (strings only, as rosbag2 requires)."""
        if not isinstance(value, str):
            raise RecordingError(f'custom_data values must be strings, got {type(value).__name__} for {key!r}')
        self.custom_data[str(key)] = value

    # -- closing -----------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 v9 ``rosbag2_bagfile_information`` of what was written so far."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        return {
            'version': 9,
            'storage_identifier': 'mcap',
            'relative_file_paths': [self.storage_path.name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.topic,
                        'type': t.msgtype,
                        'serialization_format': t.serialization_format,
                        'offered_qos_profiles': t.qos,
                        'type_description_hash': t.rihs01,
                    },
                    'message_count': t.count,
                }
                for t in self._topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'files': [{
                'path': self.storage_path.name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self.message_count,
            }],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }

    def close(self) -> Path:
        """Write the summary (indexes, statistics), the rosbag2 metadata record and ``metadata.yaml``.

        Idempotent; returns the bag directory.
        """
        if self._closed:
            return self.path
        info = self.metadata()
        try:
            self._mcap.add_metadata('rosbag2', {
                'serialized_metadata': yaml.safe_dump(info, default_flow_style=False, sort_keys=False),
                'ROS_DISTRO': 'jazzy',
            })
            self._mcap.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False,
                                          sort_keys=False), encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
        except OSError as err:
            raise RecordingError(f'{self.path}: cannot finish bag: {err}') from err
        finally:
            self._closed = True
        return self.path

    def abort(self) -> None:
        """Stop without summary or ``metadata.yaml`` (what was flushed stays: recoverable)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.flush()
        finally:
            self._stream.close()

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# --------------------------------------------------------------------------------------------
# Episode statistics and metadata
# --------------------------------------------------------------------------------------------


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

    def __init__(self, object_topic: str = OBJECT_TOPIC, contact_topic: str = CONTACT_TOPIC,
                 rest_z: float | None = None, config: MetricsConfig | None = None,
                 activity_topic: str = SKELETON_TOPIC, tail_s: float = SCORE_TAIL_S) -> None:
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
            if topic == self.object_topic and msgtype == 'geometry_msgs/msg/PoseStamped':
                z = float(TYPESTORE.deserialize_cdr(bytes(data), msgtype).pose.position.z)
                self._z = z
                if self._first_z is None:
                    self._first_z = z
            elif topic == self.contact_topic and msgtype == 'std_msgs/msg/Float64MultiArray':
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
        m['rest_z'] = rest
        m['unscored_tail_frames'] = len(self.contact) - n
        return m


def episode_metadata_json(phase: str, **fields: Any) -> str:
    """The JSON text of one ``/episode/metadata`` message: ``{"phase": phase, **fields}``.

    Conventional fields: ``episode`` (the ``/sim/episode`` number or null), ``bag``, ``object``,
    ``method``, ``eval``, ``parameters`` (node name -> parameter dict), ``info`` (free-form, from
    the recorder's ``episode_info`` parameter), and at stop ``success``, ``metrics``, ``counts``,
    ``stop_reason``. Values that JSON cannot hold are written with ``str``.
    """
    return json.dumps({'phase': phase, **fields}, default=_json_default, sort_keys=False)


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def custom_data_from_metadata(meta: Mapping[str, Any]) -> dict[str, str]:
    """``custom_data`` entries (strings) for ``metadata.yaml`` from an episode metadata dict."""
    out = {'episode_metadata': json.dumps(meta, default=_json_default)}
    for key in ('object', 'method', 'eval', 'episode', 'success', 'phase'):
        if meta.get(key) is not None:
            value = meta[key]
            out[key] = json.dumps(value) if not isinstance(value, str) else value
    return out


def read_episode_metadata(path: str | Path) -> list[dict[str, Any]]:
    """Every ``/episode/metadata`` JSON object of a bag (complete or unfinished), in order."""
    from .bag_io import BagError, read_topic_arrays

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


# --------------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------------


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` did."""

    source: Path
    output: Path
    recovered: bool  # False: the bag was complete already and nothing was written
    messages: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    problems: list[str] = field(default_factory=list)  # per input file: why it was incomplete
    metadata: dict[str, Any] | None = None  # the last episode metadata (after recovery)
    appended_metadata: bool = False  # a 'recovered' /episode/metadata message was added (not in messages)


def _is_complete_mcap(path: Path) -> bool:
    """True when the file ends with a footer + magic (the summary was written)."""
    try:
        size = path.stat().st_size
        if size < 8 + 37:
            return False
        with path.open('rb') as f:
            if f.read(8) != _MCAP_MAGIC:
                return False
            f.seek(-37, 2)
            tail = f.read(37)
        return tail[-8:] == _MCAP_MAGIC and tail[0] == 0x02
    except OSError:
        return False


def _inputs(src: Path) -> tuple[list[Path], bool]:
    """(mcap files, whether the bag is complete) of a bag directory or bare file."""
    if src.is_dir():
        mcaps = sorted(p for p in src.glob('*.mcap') if p.is_file())
        if not mcaps:
            raise RecordingError(f'{src}: no .mcap file in the directory (only MCAP bags can be recovered)')
        complete = (src / 'metadata.yaml').exists() and all(_is_complete_mcap(p) for p in mcaps)
        return mcaps, complete
    if src.is_file():
        return [src], _is_complete_mcap(src)
    raise RecordingError(f'{src}: no such file or directory')


def _stream_records(path: Path, on_record: Callable[[Any], None]) -> str | None:
    """Feed every complete record of an MCAP file to ``on_record``; why it stopped early, or None."""
    from mcap.exceptions import McapError
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    footer = False
    try:
        with path.open('rb') as stream:
            for record in StreamReader(stream, validate_crcs=True, record_size_limit=1 << 31).records:
                if isinstance(record, Footer):
                    footer = True
                on_record(record)
    except (struct.error, EOFError, McapError) as err:
        return f'file ends mid-record ({type(err).__name__})'
    except Exception as err:  # noqa: BLE001 - corrupt data ends recovery at that point
        return f'{type(err).__name__}: {err}'
    return None if footer else 'no footer (recording not closed)'


def recover_bag(path: str | Path, out: str | Path | None = None, *, force: bool = False,
                flush_interval_s: float = 5.0) -> RecoveryReport:
    """Rebuild a complete rosbag2 (MCAP) bag from an unfinished or damaged recording.

    Args:
        path: a bag directory (``metadata.yaml`` may be missing) or a bare ``.mcap`` file.
        out: where to write the recovered bag (a directory; a name ending in ``.mcap`` gives a
            bare file). ``None``: in place (the storage file is replaced atomically by the
            recovered one, other ``.mcap`` files of the directory are merged into it and removed,
            ``metadata.yaml`` is (re)written).
        force: rewrite even when the bag is complete already (default: report and do nothing).

    Every complete message record is kept, in file order, with its log / publish time and
    sequence; schemas and channels (with their QoS metadata) come from the original. A partial
    trailing chunk or record (the last < ``flush_interval_s`` of a killed recording) is lost.

    Raises:
        RecordingError: no such path, no MCAP inside, nothing readable, or ``out`` exists.
    """
    from mcap.records import Channel, Message, Schema

    src = Path(path)
    files, complete = _inputs(src)
    if complete and not force and out is None:
        return RecoveryReport(src, src, recovered=False, metadata=(read_episode_metadata(src) or [None])[-1])

    in_place = out is None
    if in_place:
        bag_dir = src if src.is_dir() else src.parent / f'.{src.name}.recover'
        work = bag_dir / '.recover' if src.is_dir() else bag_dir
        if work.exists():
            shutil.rmtree(work)
        storage_name = f'{src.name}.mcap' if src.is_dir() else src.name
        final = src
    else:
        final = Path(out)
        if final.exists():
            raise RecordingError(f'{final}: already exists')
        if final.suffix == '.mcap':
            work = final.parent / f'.{final.name}.recover'
            if work.exists():
                shutil.rmtree(work)
            storage_name = final.name
        else:
            work = final
            storage_name = f'{final.name}.mcap'

    writer = EpisodeWriter(work, flush_interval_s=flush_interval_s, storage_name=storage_name,
                           library='hand_retarget_ros bag recover')
    stats = EpisodeStats()
    last_meta: dict[str, Any] | None = None
    problems: list[str] = []
    try:
        for f in files:
            schemas: dict[int, Schema] = {}
            channels: dict[int, tuple[str, str]] = {}  # channel id -> (topic, msgtype)

            def on_record(rec: Any, schemas=schemas, channels=channels) -> None:
                nonlocal last_meta
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    schema = schemas.get(rec.schema_id)
                    if schema is None:
                        return
                    msgtype = schema.name
                    channels[rec.id] = (rec.topic, msgtype)
                    if not writer.has_topic(rec.topic):
                        qos: list[dict[str, Any]] = []
                        raw_qos = rec.metadata.get('offered_qos_profiles', '')
                        if raw_qos:
                            try:
                                qos = list(yaml.safe_load(raw_qos) or [])
                            except yaml.YAMLError:
                                qos = []
                        writer.add_topic(
                            rec.topic, msgtype, qos,
                            msgdef=(schema.data.decode('utf-8', 'replace'), schema.encoding or 'ros2msg'),
                            rihs01=rec.metadata.get('topic_type_hash') or None,
                            serialization_format=rec.message_encoding or 'cdr',
                        )
                elif isinstance(rec, Message):
                    known = channels.get(rec.channel_id)
                    if known is None:
                        return
                    topic, msgtype = known
                    writer.write(topic, rec.data, rec.log_time, rec.publish_time, rec.sequence)
                    stats.feed(topic, msgtype, rec.data, rec.log_time)
                    if topic == EPISODE_METADATA_TOPIC and msgtype == STRING_TYPE:
                        try:
                            last_meta = json.loads(TYPESTORE.deserialize_cdr(bytes(rec.data), STRING_TYPE).data)
                        except Exception:  # noqa: BLE001 - a bad metadata message is skipped
                            pass

            problem = _stream_records(f, on_record)
            if problem is not None:
                problems.append(f'{f.name}: {problem}')
        if writer.message_count == 0:
            raise RecordingError(f'{src}: no complete message could be recovered ({"; ".join(problems) or "empty"})')
        meta = dict(last_meta) if isinstance(last_meta, dict) else {}
        recovered_count, recovered_counts = writer.message_count, writer.counts
        appended = meta.get('phase') not in ('stop', 'recovered')
        if appended:
            m = stats.metrics()
            meta.update({'phase': 'recovered', 'success': m['success'], 'metrics': m,
                         'counts': writer.counts, 'stop_reason': 'recovered after an unclean end'})
            writer.write_string(EPISODE_METADATA_TOPIC, episode_metadata_json(**meta), writer.end_ns or 0)
        for key, value in custom_data_from_metadata(meta).items():
            writer.set_custom_data(key, value)
        writer.close()
    except BaseException:
        writer.abort()
        shutil.rmtree(work, ignore_errors=True)
        raise

    report = RecoveryReport(src, final, recovered=True, messages=recovered_count, counts=recovered_counts,
                            start_ns=writer.start_ns, end_ns=writer.end_ns, problems=problems, metadata=meta,
                            appended_metadata=appended)
    # put the result in place
    if in_place and src.is_dir():
        (work / storage_name).replace(src / storage_name)
        for f in files:
            if f.name != storage_name and f.exists():
                f.unlink()
        (work / 'metadata.yaml').replace(src / 'metadata.yaml')
        shutil.rmtree(work, ignore_errors=True)
    elif work != final:  # a bare .mcap: in place, or an output name ending in .mcap
        (work / storage_name).replace(final)
        shutil.rmtree(work, ignore_errors=True)
    return report
