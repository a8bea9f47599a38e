"""Limits on the recorder's episode splits, without rclpy (docs/live_graph.md "Recorder (recorder_node) and bags").

A reset storm (the sim reset many times a second) would otherwise open one bag directory per ``/sim/episode``
value. :class:`SplitLimiter` sits between the recorder node and
:class:`~hand_retarget_ros.episodes.recorder.EpisodeRecorder`: an episode change splits at once when the open bag's
episode lasted at least ``min_episode_s`` and fewer than ``max_per_min`` splits happened in the last minute.
Otherwise the change is *merged* into the open bag (``metadata.yaml`` ``custom_data`` ``merged_episodes`` says
how many changes, the first and the last value) and the split waits: :meth:`SplitLimiter.tick`, called
periodically, makes it once the latest value has lasted ``min_episode_s`` and the minute allows another split.
One warning per storm (the caller may rate-limit it further).
"""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable

from hand_retarget_ros.bags.crash_safe_writer import RecordingError
from hand_retarget_ros.episodes.recorder import EpisodeRecorder

__all__ = ["SplitLimiter"]


class SplitLimiter:
    """Episode splits of an :class:`EpisodeRecorder`, at most ``max_per_min`` a minute, none for an episode shorter
    than ``min_episode_s`` (0 turns either limit off). ``warn(text)`` reports the start of a merge."""

    def __init__(
        self,
        min_episode_s: float = 0.5,
        max_per_min: int = 20,
        warn: Callable[[str], None] = print,
        clock: Callable[[], float] = time.monotonic,
        window_s: float = 60.0,
    ) -> None:
        self.min_episode_s, self.max_per_min, self.window_s = float(min_episode_s), int(max_per_min), window_s
        self.warn, self.clock = warn, clock
        self.opened_at: float | None = None  # the open bag's start (its episode's, as far as the limits go)
        self.splits: deque[float] = deque()  # times of the splits in the last window_s
        self.pending: int | None = None  # the episode a merge deferred the split to
        self.changed_at = 0.0  # when the pending value came
        self.merged: dict[str, int] = {}  # the open bag's merges: changes, first, last
        self.merged_total = 0  # episode changes merged so far

    def opened(self) -> None:
        """A bag was opened by the caller (``/recorder/start``, autostart): its episode starts now."""
        self.opened_at, self.pending, self.merged = self.clock(), None, {}

    def reason(self, now: float) -> str | None:
        """Why a split now would break a limit, or None."""
        while self.splits and now - self.splits[0] >= self.window_s:
            self.splits.popleft()
        if self.max_per_min > 0 and len(self.splits) >= self.max_per_min:
            return f"{len(self.splits)} splits in the last minute, max_episodes_per_min {self.max_per_min}"
        if self.opened_at is not None and now - self.opened_at < self.min_episode_s:
            return f"the episode lasted {now - self.opened_at:.2f} s, min_episode_s {self.min_episode_s:g}"
        return None

    def on_episode(self, rec: EpisodeRecorder, value: int, split_ns: int) -> bool:
        """A ``/sim/episode`` value received at ``split_ns``; True when a new bag was started."""
        now = self.clock()
        cur = rec.current
        if cur is not None and cur.episode is not None and rec.config.split_on_episode:
            if value == rec.episode and self.pending is not None:  # a repeat of the value a merge deferred
                return False
            if value != rec.episode and not rec.discards(cur):  # an idle bag is deleted: no directory stays
                why = "before the previous change settled" if self.pending is not None else self.reason(now)
                if why is not None:
                    self._merge(rec, value, why, now)
                    return False
        return self._split(rec, value, split_ns, now)

    def tick(self, rec: EpisodeRecorder) -> bool:
        """Make the split a merge deferred, once it is due; True when a new bag was started."""
        if self.pending is None:
            return False
        now = self.clock()
        if now - self.changed_at < self.min_episode_s or self.reason(now) is not None:
            return False
        value, self.pending = self.pending, None
        if rec.current is None or rec.current.episode == value:  # stopped meanwhile, or back to the bag's episode
            return False
        return self._split(rec, value, time.time_ns(), now)

    def _split(self, rec: EpisodeRecorder, value: int, split_ns: int, now: float) -> bool:
        started = rec.on_episode(value, split_ns)
        if started:
            self.splits.append(now)
            self.opened_at, self.pending, self.merged = now, None, {}
        return started

    def _merge(self, rec: EpisodeRecorder, value: int, why: str, now: float) -> None:
        cur = rec.current
        assert cur is not None
        first = self.pending is None
        self.pending, self.changed_at = value, now
        rec.episode = value  # the number of the next bag
        self.merged_total += 1
        m = self.merged
        m.update(changes=m.get("changes", 0) + 1, first=m.get("first", value), last=value)
        try:
            cur.writer.set_custom_data("merged_episodes", json.dumps(m))
        except RecordingError:  # the writer is gone (a disk fault): nothing to note it in
            pass
        if first:
            self.warn(
                f"episode {cur.episode} -> {value} ({why}): merging the episode changes into {cur.writer.path} "
                f"until one lasts {self.min_episode_s:g} s"
            )
