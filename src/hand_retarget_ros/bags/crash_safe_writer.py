"""Crash-safe rosbag2 (MCAP) episode writing: :class:`EpisodeWriter`.

Part of the algorithmic core: no rclpy here. The recorder node (``ros/nodes/recorder_node.py``, through
:mod:`hand_retarget_ros.episodes.recorder`) hands serialised CDR bytes straight to :class:`EpisodeWriter`.

Why not the rosbags writer: it keeps up to 1 MiB of messages in memory (one chunk) and writes
``metadata.yaml`` only at close, so a killed recorder loses up to a megabyte of the newest
messages (docs/live_graph.md). :class:`EpisodeWriter` writes the MCAP itself with the ``mcap`` library:

* chunked like rosbags / rosbag2 (``ros2`` profile, ``ros2msg`` schemas generated from the
  ROS 2 Jazzy typestore, channel metadata ``offered_qos_profiles`` + ``topic_type_hash``, no
  compression), but the pending chunk is closed and pushed to the OS at least every
  ``flush_interval_s`` (default 0.25 s). A SIGKILL then loses at most that much plus what sits
  in the DDS queue: the OS page cache keeps what was written (an fsync happens at close only);
* the summary, a ``rosbag2`` metadata record and ``metadata.yaml`` (rosbag2 format version 9,
  the same layout rosbags writes: ``<bag>/<bag>.mcap``) are written on :meth:`EpisodeWriter.close`.

An unfinished bag (no footer, no ``metadata.yaml``) reads back through :mod:`.read` already (with a
warning); :func:`hand_retarget_ros.bags.recovery.recover_bag` turns it into a complete, indexed bag.

A file system that refuses a write (``ENOSPC``, ``EROFS``, ``EIO``, any ``OSError``) raises :class:`DiskFault`
(a :class:`RecordingError` that names the errno); the writer is then unusable, :meth:`EpisodeWriter.abort`
closes the file, and what was flushed before the fault stays readable / recoverable as after a SIGKILL.
"""

from __future__ import annotations

import errno
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer

from hand_retarget_ros.bags.typestore import STRING_TYPE, TYPESTORE, msg_class

__all__ = [
    "DEFAULT_FLUSH_INTERVAL_S",
    "DiskFault",
    "EpisodeWriter",
    "RecordingError",
    "qos_profile_dict",
]

#: Upper bound on the age of the oldest message not yet handed to the OS.
DEFAULT_FLUSH_INTERVAL_S = 0.25

_CHUNK_SIZE = 768 * 1024  # rosbag2's default mcap chunk size; time-based flushes usually come first
_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # how rosbag2 writes an infinite QoS duration


class RecordingError(Exception):
    """A bag cannot be written or recovered as asked; the message names the path and the problem."""


class DiskFault(RecordingError):
    """The file system refused to create or write a bag (a full disk, a read-only mount, an I/O error).

    ``code`` is the errno's name (``'ENOSPC'``, ``'EROFS'``, ``'EIO'``, ...; ``'OSError'`` without an errno),
    ``reason`` its text, ``path`` the bag.
    """

    def __init__(self, path: Path, what: str, err: OSError) -> None:
        self.path = Path(path)
        self.errno = err.errno
        self.code = errno.errorcode.get(err.errno, "OSError") if err.errno is not None else "OSError"
        self.reason = err.strerror or str(err)
        super().__init__(f"{self.path}: {what}: {self.code} ({self.reason})")


def qos_profile_dict(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
    deadline_ns: int | None = None,
    lifespan_ns: int | None = None,
    liveliness: str = "automatic",
    liveliness_lease_ns: int | None = None,
) -> dict[str, Any]:
    """One offered QoS profile in rosbag2 v9 ``metadata.yaml`` form (policy names lower case).

    A duration of ``None`` (or beyond rosbag2's infinity) is written as rosbag2's infinite value.
    """

    def dur(ns: int | None) -> dict[str, int]:
        if ns is None or ns <= 0 or ns >= _INFINITE["sec"] * 10**9:
            return dict(_INFINITE)
        sec, nsec = divmod(int(ns), 10**9)
        return {"sec": sec, "nsec": nsec}

    return {
        "history": history.lower(),
        "depth": int(depth),
        "reliability": reliability.lower(),
        "durability": durability.lower(),
        "deadline": dur(deadline_ns),
        "lifespan": dur(lifespan_ns),
        "liveliness": liveliness.lower(),
        "liveliness_lease_duration": dur(liveliness_lease_ns),
        "avoid_ros_namespace_conventions": False,
    }


def _msgdef(msgtype: str) -> tuple[str, str]:
    """(ros2msg text with dependencies, RIHS01 hash) of a ROS 2 Jazzy message type."""
    try:
        text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
        return text, TYPESTORE.hash_rihs01(msgtype)
    except Exception as err:  # noqa: BLE001 - the typestore raises several kinds
        raise RecordingError(f"unknown message type {msgtype!r} (not in the ROS 2 Jazzy typestore): {err}") from None


def _dump_qos(profiles: Sequence[Mapping[str, Any]]) -> str:
    return (
        yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip()
        if profiles
        else ""
    )


@dataclass
class _Topic:
    topic: str
    msgtype: str
    channel_id: int
    rihs01: str
    qos: list[dict[str, Any]]
    serialization_format: str = "cdr"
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
        library: str = "hand_retarget_ros recording",
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise RecordingError(f"{self.path}: already exists")
            if self.path.is_dir():
                shutil.rmtree(self.path)
            else:
                self.path.unlink()
        self.storage_path = self.path / (storage_name or f"{self.path.name}.mcap")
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
        self.fault: DiskFault | None = None  # set when the file system refused a write
        created = False
        try:
            self.path.mkdir(parents=True)
            created = True
            self._stream = self.storage_path.open("xb")
            self._mcap = Writer(self._stream, chunk_size=_CHUNK_SIZE, compression=CompressionType.NONE)
            self._mcap.start(profile="ros2", library=library)
            self._stream.flush()
        except OSError as err:
            stream = getattr(self, "_stream", None)
            if stream is not None:
                _close_quietly(stream)
            if created:  # nothing worth keeping: not even the header went out
                shutil.rmtree(self.path, ignore_errors=True)
            raise DiskFault(self.path, "cannot create bag", err) from err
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
        serialization_format: str = "cdr",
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
                raise RecordingError(
                    f"{self.path}: topic {topic!r} already has type {known.msgtype!r}, not {msgtype!r}"
                )
            return
        if msgdef is None:
            text, digest = _msgdef(msgtype)
            msgdef = (text, "ros2msg")
            rihs01 = rihs01 or digest
        elif rihs01 is None:
            try:
                rihs01 = TYPESTORE.hash_rihs01(msgtype)
            except Exception:  # noqa: BLE001 - a type this typestore lacks keeps an empty hash
                rihs01 = ""
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            schema_id = self._mcap.register_schema(msgtype, msgdef[1], msgdef[0].encode())
            self._schemas[msgtype] = schema_id
        qos = [dict(p) for p in offered_qos]
        meta = {"offered_qos_profiles": _dump_qos(qos), "topic_type_hash": rihs01 or ""}
        cid = self._mcap.register_channel(topic, serialization_format, schema_id, meta)
        self._topics[topic] = _Topic(topic, msgtype, cid, rihs01 or "", qos, serialization_format)

    def rename(self, path: str | Path) -> None:
        """Move the open bag to the directory ``path`` (storage file renamed to ``<name>.mcap`` too,
        when it had the default name). The open file stays valid (POSIX rename)."""
        self._check_open()
        new = Path(path)
        if new.exists():
            raise RecordingError(f"{new}: already exists")
        default_name = self.storage_path.name == f"{self.path.name}.mcap"
        self.path.rename(new)
        self.storage_path = new / self.storage_path.name
        self.path = new
        if default_name:
            target = new / f"{new.name}.mcap"
            self.storage_path.rename(target)
            self.storage_path = target

    # -- writing -----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self.fault is not None:
            raise self.fault
        if self._closed:
            raise RecordingError(f"{self.path}: bag is closed")

    def _failed(self, what: str, err: OSError) -> DiskFault:
        self.fault = DiskFault(self.path, what, err)
        return self.fault

    def write(
        self,
        topic: str,
        data: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Write one serialised message of an added topic; flushes when the interval has passed."""
        self._check_open()
        t = self._topics.get(topic)
        if t is None:
            raise RecordingError(f"{self.path}: topic {topic!r} was not added")
        log = int(log_time_ns)
        try:  # a full chunk is written out here
            self._mcap.add_message(
                t.channel_id, log, bytes(data), int(publish_time_ns if publish_time_ns else log), sequence
            )
        except OSError as err:
            raise self._failed("cannot write", err) from err
        t.count += 1
        self.message_count += 1
        self._pending += 1
        self.start_ns = log if self.start_ns is None else min(self.start_ns, log)
        self.end_ns = log if self.end_ns is None else max(self.end_ns, log)
        self.maybe_flush()

    def write_msg(self, topic: str, msgtype: str, msg: Any, log_time_ns: int) -> None:
        """Serialise a rosbags message object (:data:`.typestore.TYPESTORE`) and write it, adding the topic."""
        if not self.has_topic(topic):
            self.add_topic(topic, msgtype)
        self.write(topic, TYPESTORE.serialize_cdr(msg, msgtype), log_time_ns)

    def write_string(self, topic: str, text: str, log_time_ns: int) -> None:
        """Write a ``std_msgs/msg/String`` (used for ``/episode/metadata``)."""
        self.write_msg(topic, STRING_TYPE, msg_class(STRING_TYPE)(data=text), log_time_ns)

    def flush(self) -> None:
        """Close the pending chunk and hand everything written so far to the OS (no fsync)."""
        if self._closed:
            return
        self._check_open()
        try:
            self._mcap.flush()
        except OSError as err:
            raise self._failed("cannot write", err) from err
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
            raise RecordingError(f"custom_data values must be strings, got {type(value).__name__} for {key!r}")
        self.custom_data[str(key)] = value

    # -- closing -----------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The rosbag2 v9 ``rosbag2_bagfile_information`` of what was written so far."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.storage_path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.topic,
                        "type": t.msgtype,
                        "serialization_format": t.serialization_format,
                        "offered_qos_profiles": t.qos,
                        "type_description_hash": t.rihs01,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.storage_path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self.message_count,
                }
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": "jazzy",
        }

    def close(self) -> Path:
        """Write the summary (indexes, statistics), the rosbag2 metadata record and ``metadata.yaml``.

        Idempotent; returns the bag directory.
        """
        if self._closed:
            return self.path
        self._check_open()
        info = self.metadata()
        try:
            self._mcap.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": yaml.safe_dump(info, default_flow_style=False, sort_keys=False),
                    "ROS_DISTRO": "jazzy",
                },
            )
            self._mcap.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            tmp = self.path / "metadata.yaml.tmp"
            tmp.write_text(
                yaml.safe_dump({"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False),
                encoding="utf-8",
            )
            tmp.replace(self.path / "metadata.yaml")
        except OSError as err:
            _close_quietly(self._stream)
            raise self._failed("cannot finish bag", err) from err
        finally:
            self._closed = True
        return self.path

    def abort(self) -> None:
        """Stop without summary or ``metadata.yaml`` (what was flushed stays: recoverable). Never raises
        ``OSError``: a file system that refuses the last flush leaves :attr:`fault` set; after a
        :class:`DiskFault` it only closes the file."""
        if self._closed:
            return
        self._closed = True
        if self.fault is None:
            try:
                self._mcap.flush()
                self._stream.close()
                return
            except OSError as err:
                self._failed("cannot write", err)
        _close_quietly(self._stream)

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _close_quietly(stream: Any) -> None:
    """Close a file whose buffered tail the file system refuses (the descriptor is released all the same)."""
    try:
        stream.close()
    except OSError:
        pass
