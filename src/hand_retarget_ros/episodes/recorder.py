"""The episode-recording state machine of the recorder node, without rclpy (docs/live_graph.md).

:class:`EpisodeRecorder` owns the episode bags: one :class:`~hand_retarget_ros.bags.crash_safe_writer.EpisodeWriter`
per episode under ``output_dir``, opened by :meth:`~EpisodeRecorder.start`, closed with its stop metadata by
:meth:`~EpisodeRecorder.stop`, and split when the ``/sim/episode`` counter changes
(:meth:`~EpisodeRecorder.on_episode`). After a split, messages received before the change still go to the
old bag, which closes once every subscription delivered a message received after the change (its queue
holds nothing older) or after ``split_grace_s``. The node (``ros/nodes/recorder_node.py``) feeds it serialised
messages with their receipt times and supplies the episode description and a logger.

Disk faults (docs/live_graph.md "Disk faults"): when the file system refuses a write or a new bag
(:class:`~hand_retarget_ros.bags.crash_safe_writer.DiskFault`: ``ENOSPC``, ``EROFS``, ``EIO``, ...), every open bag is
closed as it stands -- *cut short*: what was flushed before the fault reads back through ``bags.read`` (with a
warning) and ``hand-retarget bag recover`` completes it -- one error is reported, and :attr:`EpisodeRecorder.fault`
holds the fault. Nothing is raised to the caller. While recording is wanted (started and not stopped),
:meth:`~EpisodeRecorder.retry` (the node's periodic check), the next episode change and
:meth:`~EpisodeRecorder.start` try a new bag; the first that succeeds clears the fault.
"""

from __future__ import annotations

import datetime as _dt
import shutil
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hand_retarget_ros import topics
from hand_retarget_ros.bags.crash_safe_writer import DiskFault, EpisodeWriter, RecordingError
from hand_retarget_ros.episodes.metadata import (
    EPISODE_METADATA_TOPIC,
    EpisodeStats,
    custom_data_from_metadata,
    episode_metadata_json,
)

__all__ = ["Episode", "EpisodeRecorder", "RecorderConfig"]


@dataclass
class RecorderConfig:
    """How episodes are recorded (the recorder node's parameters of the same names)."""

    output_dir: Path = Path("bags")
    bag_prefix: str = "teleop"  # bag names: <prefix>_<YYYYmmdd-HHMMSS>_ep<episode>
    split_on_episode: bool = True
    flush_interval_s: float = 0.25
    discard_idle_episodes: bool = True
    activity_topics: tuple[str, ...] = (topics.bag(topics.SKELETON), topics.bag(topics.ACTIONS))
    split_grace_s: float = 1.0
    metadata_topic: str = EPISODE_METADATA_TOPIC
    object_rest_z: float | None = None
    library: str = "hand_retarget_ros recorder_node"


@dataclass
class Episode:
    """One open episode bag."""

    writer: EpisodeWriter
    stats: EpisodeStats
    episode: int | None
    started_ns: int
    split_ns: int = 0  # set when split off: DDS receipt time of the /sim/episode change
    deadline: float = 0.0
    reason: str = ""
    caught_up: set[str] = field(default_factory=set)  # topics that delivered a message received after split_ns


class EpisodeRecorder:
    """Episode bags: start / stop / split on an episode change / route each message to its bag.

    ``describe()`` gives the object / method / eval / parameters / info part of the metadata (what is known
    now); ``log(text)`` reports what happened, ``warn(text)`` what went wrong but does not stop it,
    ``error(text)`` a disk fault (once per fault). Not thread-safe (one executor thread calls it).
    """

    def __init__(
        self,
        config: RecorderConfig,
        describe: Callable[[], Mapping[str, Any]],
        log: Callable[[str], None],
        warn: Callable[[str], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        error: Callable[[str], None] | None = None,
    ) -> None:
        self.config = config
        self.describe = describe
        self.log = log
        self.warn = warn or log
        self.error = error or self.warn
        self.clock = clock
        self.current: Episode | None = None  # the open episode
        self.closing: list[Episode] = []  # split off, waiting for their last queued messages
        self.episode: int | None = None  # latest /sim/episode value
        self.bags: list[Path] = []  # closed bags, oldest first
        # (topic, key) -> (msgtype, data, qos): written into the open bag and again at the head of every new one
        self.latched: dict[tuple[str, str], tuple[str, bytes, list[dict[str, Any]]]] = {}
        self.fault: DiskFault | None = None  # the disk fault that stopped the recording, until a bag opens again
        self.fault_ns = 0  # wall time it happened
        self.faults = 0  # disk faults so far
        self.cut_bags: list[Path] = []  # bags cut short by a disk fault, oldest first (recoverable)
        self.wanted = False  # recording was started and not stopped: a disk fault is retried

    @property
    def fault_text(self) -> str:
        """``'ENOSPC (No space left on device)'`` of the current fault, or ``''``."""
        return f"{self.fault.code} ({self.fault.reason})" if self.fault is not None else ""

    def _fail(self, err: DiskFault, also: Sequence[Episode] = (), drop: Episode | None = None) -> None:
        """Cut every open bag (and ``also``) short -- closed as it stands --, report the fault once, stop
        recording. ``drop``: a bag that got no further than its header, deleted instead."""
        cut = []
        for ep in [*also, *self.closing, *([self.current] if self.current is not None else [])]:
            ep.writer.abort()
            if ep is drop:
                shutil.rmtree(ep.writer.path, ignore_errors=True)
                continue
            path = ep.writer.path
            if path.exists() and path not in self.cut_bags:
                self.cut_bags.append(path)
                cut.append(path)
        self.current, self.closing = None, []
        if self.fault is not None:  # the same fault again (e.g. a retry): reported already
            return
        self.fault, self.fault_ns = err, time.time_ns()
        self.faults += 1
        what = (
            f"bag {', '.join(map(str, cut))} cut short: readable up to the fault, "
            f"`hand-retarget bag recover {cut[-1]}` completes it"
            if cut
            else "no bag open"
        )
        self.error(
            f"disk fault {err.code} ({err.reason}) at {err.path}: {what}; recording paused until the disk "
            "takes writes again (retried periodically, on the next episode and on /recorder/start)"
        )

    def retry(self) -> bool:
        """After a disk fault, while recording is wanted: try a new bag; True when recording again."""
        if self.fault is None or not self.wanted or self.current is not None:
            return False
        try:
            self._open()
        except DiskFault:
            return False
        return True

    @property
    def writer(self) -> EpisodeWriter | None:
        """The open episode's writer (None when not recording)."""
        return self.current.writer if self.current is not None else None

    @property
    def bag_episode(self) -> int | None:
        return self.current.episode if self.current is not None else None

    # -- messages ----------------------------------------------------------------------------

    def record(
        self,
        topic: str,
        msgtype: str,
        data: bytes,
        log_ns: int,
        pub_ns: int,
        offered_qos: Callable[[], Sequence[Mapping[str, Any]]],
        subscribed: Collection[str],
    ) -> None:
        """Write one received message into the episode it belongs to (the old one after a split when it was
        received before the change). ``offered_qos()`` gives the topic's QoS profiles when its channel is
        added; ``subscribed`` are the recorded topics (for closing split-off episodes).

        Raises:
            RecordingError: the writer refuses the topic or the message.
        """
        ep = self.current
        for old in self.closing:  # received before the episode changed: the old episode's message
            if log_ns < old.split_ns:
                ep = old
                break
            old.caught_up.add(topic)
        if ep is None:
            return
        w = ep.writer
        try:
            if not w.has_topic(topic):
                w.add_topic(topic, msgtype, offered_qos())
            w.write(topic, data, log_ns, pub_ns)
        except DiskFault as e:
            self._fail(e)
            return
        ep.stats.feed(topic, msgtype, data, log_ns)
        if self.closing:
            self.close_caught_up(subscribed)

    def latch(
        self, topic: str, key: str, msgtype: str, data: bytes, log_ns: int, qos: Sequence[Mapping[str, Any]] = ()
    ) -> None:
        """A message every episode bag must hold (e.g. a ``/tf_static`` transform, ``key`` = its child frame):
        written into the open bag now and at the start of each later bag; a new one replaces the same key's."""
        self.latched[(topic, key)] = (msgtype, bytes(data), [dict(p) for p in qos])
        if self.current is not None:
            try:
                self._write_latched(self.current, [(topic, key)], log_ns)
            except DiskFault as e:
                self._fail(e)

    def _write_latched(self, ep: Episode, keys: Sequence[tuple[str, str]], log_ns: int) -> None:
        w = ep.writer
        for topic, key in keys:
            msgtype, data, qos = self.latched[(topic, key)]
            if not w.has_topic(topic):
                w.add_topic(topic, msgtype, qos)
            w.write(topic, data, log_ns, log_ns)

    def flush_tick(self, subscribed: Collection[str]) -> None:
        """Flush the open writers when their interval has passed; close caught-up split-off episodes."""
        try:
            if self.current is not None:
                self.current.writer.maybe_flush()
            for old in self.closing:
                old.writer.maybe_flush()
        except DiskFault as e:
            self._fail(e)
        if self.closing:
            self.close_caught_up(subscribed)

    def close_caught_up(self, subscribed: Collection[str]) -> None:
        """Close a split-off episode once every subscription delivered a message received after the split
        (the queues hold nothing older), or after split_grace_s."""
        now = self.clock()
        for old in list(self.closing):
            if set(subscribed) <= old.caught_up or now >= old.deadline:
                self.closing.remove(old)
                self._finish(old, old.reason, discard_idle=True)

    # -- episodes ----------------------------------------------------------------------------

    def bag_path(self, episode: int | None, stamp: str | None = None) -> Path:
        """``<output_dir>/<prefix>_<stamp>_ep<episode>``, with a ``_<n>`` suffix when that exists."""
        stamp = stamp or _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        ep = f"ep{episode:03d}" if episode is not None else "ep-"
        base = self.config.output_dir / f"{self.config.bag_prefix}_{stamp}_{ep}"
        path, i = base, 1
        while path.exists():
            path = base.with_name(f"{base.name}_{i}")
            i += 1
        return path

    def _write_metadata(self, ep: Episode, phase: str, stamp_ns: int, **extra: Any) -> dict[str, Any]:
        meta = {
            "phase": phase,
            "episode": ep.episode,
            "bag": ep.writer.path.name,
            "started_ns": ep.started_ns,
            **self.describe(),
            **extra,
        }
        ep.writer.write_string(self.config.metadata_topic, episode_metadata_json(**meta), stamp_ns)
        ep.writer.flush()
        return meta

    def start(self, stamp_ns: int | None = None) -> Path:
        """Open a new episode bag (error if one is open). A disk fault is reported (see the module
        docstring) and raised as :class:`RecordingError` with the reason; it is retried later."""
        if self.current is not None:
            raise RecordingError(f"already recording {self.current.writer.path}")
        self.wanted = True
        try:
            return self._open(stamp_ns)
        except DiskFault:
            raise RecordingError(
                f"disk fault {self.fault_text} at {self.config.output_dir}: not recording until the disk takes "
                f"writes again ({len(self.cut_bags)} bag(s) cut short so far)"
            ) from None

    def _open(self, stamp_ns: int | None = None) -> Path:
        try:
            self.config.output_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            self._fail(DiskFault(self.config.output_dir, "cannot create the output directory", err))
            raise self.fault from err
        path = self.bag_path(self.episode)
        try:
            writer = EpisodeWriter(path, flush_interval_s=self.config.flush_interval_s, library=self.config.library)
        except DiskFault as e:
            self._fail(e)
            raise
        stamp = stamp_ns or time.time_ns()
        self.current = Episode(writer, EpisodeStats(rest_z=self.config.object_rest_z), self.episode, stamp)
        try:
            self._write_metadata(self.current, "start", stamp)
        except DiskFault as e:
            self._fail(e, drop=self.current)
            raise
        try:
            self._write_latched(self.current, list(self.latched), stamp)
        except DiskFault as e:
            self._fail(e)
            raise
        if self.fault is not None:
            self.log(
                f"the disk takes writes again after {self.fault_text}: recording episode "
                f"{self.episode if self.episode is not None else '?'} into {path}"
            )
            self.fault = None
        else:
            self.log(f"recording episode {self.episode if self.episode is not None else '?'} into {path}")
        return path

    def discards(self, ep: Episode | None) -> bool:
        """Whether closing ``ep`` at a split or shutdown deletes its bag: nothing on the activity topics yet and
        ``discard_idle_episodes`` on."""
        counts = ep.writer.counts if ep is not None else {}
        return self.config.discard_idle_episodes and not any(counts.get(t, 0) for t in self.config.activity_topics)

    def stop(self, reason: str = "stop service", discard_idle: bool = False) -> tuple[Path, dict[str, Any]]:
        """Close the open bag with its stop metadata; (bag, metadata). With ``discard_idle`` (automatic
        splits and shutdown) a bag without activity is deleted (``discard_idle_episodes``). Paused by a disk
        fault: the retries end, and the metadata says which bag was cut short (``cut_short``, ``fault``)."""
        self.finish_closing()
        ep, self.current = self.current, None
        if ep is None:
            if self.fault is not None and self.wanted:
                self.wanted = False
                last = self.cut_bags[-1] if self.cut_bags else None
                return last or self.config.output_dir, {
                    "cut_short": last is not None,
                    "fault": self.fault_text,
                    "success": None,
                    "metrics": None,
                    "stop_reason": reason,
                }
            raise RecordingError("not recording")
        self.wanted = False
        return self._finish(ep, reason, discard_idle)

    def finish_closing(self) -> None:
        """Close every split-off episode now."""
        for old in list(self.closing):
            self.closing.remove(old)
            self._finish(old, old.reason, discard_idle=True)

    def _finish(
        self, ep: Episode, reason: str, discard_idle: bool, stamp_ns: int | None = None
    ) -> tuple[Path, dict[str, Any]]:
        w = ep.writer
        m = ep.stats.metrics()
        stamp = max(stamp_ns or time.time_ns(), w.end_ns or 0)
        try:
            meta = self._write_metadata(
                ep,
                "stop",
                stamp,
                stopped_ns=stamp,
                stop_reason=reason,
                success=m["success"],
                metrics=m,
                counts=w.counts,
            )
            for key, value in custom_data_from_metadata(meta).items():
                w.set_custom_data(key, value)
            path = w.close()
        except DiskFault as e:
            self._fail(e, also=[ep])
            return w.path, {"cut_short": True, "fault": self.fault_text, "success": None, "metrics": m}
        meta["cut_short"] = False
        if discard_idle and self.discards(ep):
            shutil.rmtree(path, ignore_errors=True)
            self.log(f"discarded {path}: no message on {', '.join(self.config.activity_topics)} ({reason})")
            return path, {**meta, "discarded": True}
        self.bags.append(path)
        self.log(
            f"closed {path}: {w.message_count} messages, success {m['success']}, lifting ratio "
            f"{m['lifting_ratio']:.3f} ({m['lifting_frames']}/{m['interest_frames']}), "
            f"max lift {100 * m['max_lift']:.1f} cm ({reason})"
        )
        return path, meta

    def on_episode(self, value: int, split_ns: int) -> bool:
        """A ``/sim/episode`` value received at ``split_ns``; True when a new episode bag was started."""
        self.episode = value
        ep = self.current
        if ep is None:
            return self.retry()  # after a disk fault: try again with the new episode
        if ep.episode is None:
            ep.episode = value  # first value since the start: this bag's episode
            try:
                ep.writer.rename(self.bag_path(value, ep.writer.path.name.split("_")[-2]))
            except (RecordingError, OSError, IndexError) as e:
                self.warn(f"cannot rename {ep.writer.path}: {e}")
            return False
        if self.config.split_on_episode and value != ep.episode:
            # messages received before the change still go to the old bag: it closes once every queue has
            # moved past the change (or after split_grace_s)
            ep.split_ns, ep.deadline = split_ns, self.clock() + self.config.split_grace_s
            ep.reason = f"episode {ep.episode} -> {value}"
            self.closing.append(ep)
            self.current = None
            try:
                self.start(stamp_ns=split_ns)
            except RecordingError:  # a disk fault: reported, retried
                return False
            return True
        return False

    def shutdown(self) -> None:
        """Close what is open (idle bags discarded), as at node shutdown."""
        if self.current is not None:
            self.stop(reason="shutdown", discard_idle=True)
        else:
            self.finish_closing()
