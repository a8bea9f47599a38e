"""A per-frame time budget for the anytime refinement (not in the paper: the authors ran offline).

The live loop must answer every skeleton before the next one arrives, whatever the machine's speed. The
Hybrid PSO (Algorithm 1) and the physics check are therefore given a deadline instead of a fixed amount of
work: the swarm stops iterating when the next iteration would run past the time kept for the check, and the
check itself is cut (a shorter horizon, then fewer candidates) to what its measured cost lets fit. The IK
answer is the floor: it is always there, whatever was cut.
"""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: what a frame can have cut, in the order it is cut
CUTS = ("iterations", "horizon", "candidates", "check")


@dataclass
class Deadline:
    """When a frame's refinement must be done, and what it cut to get there.

    ``at`` is a wall-clock cap (``time.perf_counter`` s). ``cpu_at``, where set, is a budget of the calling thread's
    CPU time (``time.thread_time`` s): the frame may then spend that much CPU however the scheduler spreads it
    over the wall-clock time up to ``at``. On a CPU shared with the rest of the graph, a wall-clock budget alone
    is eaten by whatever the scheduler runs in the middle of the frame (measured with the graph on one CPU: the IK
    took 4.1 ms of wall time against 1.6 ms alone), and the frame then cut the check while the CPU went idle after it.
    """

    at: float
    start: float = field(default_factory=time.perf_counter)
    cut: list[str] = field(default_factory=list)
    cpu_at: float | None = None
    cpu_start: float | None = None
    #: wall-clock time (``time.perf_counter`` s) the physics check may run until, past ``at`` and the CPU budget;
    #: None: the check stays within the budget like the rest (``BudgetConfig.check_latency_ms``)
    check_at: float | None = None

    @classmethod
    def after(
        cls,
        seconds: float,
        start: float | None = None,
        cpu_seconds: float | None = None,
        cpu_start: float | None = None,
    ) -> Deadline:
        """``seconds`` of wall time from ``start``; with ``cpu_seconds``, also that much thread CPU time from
        ``cpu_start`` (both default to now)."""
        t0 = time.perf_counter() if start is None else start
        d = cls(t0 + seconds, t0)
        if cpu_seconds is not None:
            c0 = time.thread_time() if cpu_start is None else cpu_start
            d.cpu_at, d.cpu_start = c0 + cpu_seconds, c0
        return d

    def left(self) -> float:
        """Seconds left (negative: overrun): the less of the wall-clock time and the CPU time left."""
        return min(self.wall_left(), self.cpu_left())

    def wall_left(self) -> float:
        return self.at - time.perf_counter()

    def check_left(self) -> float:
        """Wall-clock seconds the physics check may still take: to ``check_at`` where set, else ``left()``."""
        return self.left() if self.check_at is None else max(self.left(), self.check_at - time.perf_counter())

    def cpu_left(self) -> float:
        """Thread CPU seconds left (inf without a CPU budget)."""
        return float("inf") if self.cpu_at is None else self.cpu_at - time.thread_time()

    def seconds(self) -> float:
        """The budget (s): the CPU budget where there is one, else the wall-clock one."""
        return (self.cpu_at - self.cpu_start) if self.cpu_at is not None else (self.at - self.start)

    def used(self) -> float:
        """Share of the budget spent so far (1 = all of it): of the CPU budget where there is one."""
        total = self.seconds()
        spent = time.thread_time() - self.cpu_start if self.cpu_at is not None else time.perf_counter() - self.start
        return spent / total if total > 0 else float("inf")

    def note(self, what: str) -> None:
        if what not in self.cut:
            self.cut.append(what)

    def cuts(self) -> str:
        return ",".join(self.cut) or "none"


@dataclass
class CostModel:
    """A running estimate of the cost of one unit of work (s): the median of the last ``window`` measurements.

    A median, not a mean: a measurement that the scheduler stretched (another process ran in the middle of it)
    should not make the next frames cut work they had time for. ``None`` until measured: a frame with no estimate
    yet does the full work once, and that measurement seeds the model.
    """

    window: int = 15
    samples: deque = field(default_factory=deque)
    value: float | None = None

    def update(self, seconds: float, units: float) -> None:
        if units <= 0 or not seconds >= 0:
            return
        self.samples.append(seconds / units)
        while len(self.samples) > self.window:
            self.samples.popleft()
        self.value = float(np.median(self.samples))

    def affordable(self, seconds: float) -> float:
        """How many units fit in ``seconds`` (inf while unmeasured)."""
        if self.value is None or self.value <= 0:
            return float("inf")
        return max(0.0, seconds) / self.value


#: the automatic budget's share of the skeleton interval (``fraction`` 0): with the graph on one CPU the other
#: nodes need about 40 % of it; with more than one CPU they run beside retarget_node, which can take more.
#: Measured live (`hpe` noise, 10 operators, 60 Hz skeletons): on two CPUs 0.85 lifted 13/20 against 7/20 for
#: 0.6; on one CPU 0.6 lifted 5/10 against 3/10 for 0.85.
AUTO_FRACTION_ONE_CPU = 0.6
AUTO_FRACTION_MORE_CPUS = 0.85
#: the automatic budget is of the thread's CPU time; the frame's wall-clock time is capped at this share of the
#: interval (times the same back-off), so that the node still answers each skeleton before the next one arrives
WALL_CAP_FRACTION = 0.95


def auto_fraction(cpus: int | None = None) -> float:
    """The automatic budget share for a process that may run on ``cpus`` CPUs (None: its affinity's count)."""
    n = len(os.sched_getaffinity(0)) if cpus is None else cpus
    return AUTO_FRACTION_ONE_CPU if n <= 1 else AUTO_FRACTION_MORE_CPUS


@dataclass
class BudgetConfig:
    """How a live node sizes each frame's budget.

    ``budget_ms`` > 0 fixes it; 0 derives it from the skeleton stream: ``fraction`` of the median interval of
    the last ``window`` skeletons (the rest of the period is left to the node's other callbacks and the rest of
    the graph). ``fraction`` 0 (the default) picks it by the CPUs the process may use (:func:`auto_fraction`).
    """

    budget_ms: float = 0.0
    fraction: float = 0.0
    # ms after the frame arrived (its wait beyond the least of the recent frames' counted) the physics check may
    # still run, past the automatic budget, at most 2 intervals; 0 = none. The check is what makes grasps succeed
    # live: cut to fit the budget it lifted 4/20 on one CPU and 11/20 on two, in full (``sync``) 15/20 on both
    check_latency_ms: float = 28.0
    window: int = 30
    default_period_s: float = 1.0 / 30.0  # before two skeletons have been seen

    def __post_init__(self):
        if not (self.budget_ms >= 0 and self.budget_ms < float("inf")):
            raise ValueError(f"budget_ms must be >= 0 (0 = from the skeleton rate), got {self.budget_ms}")
        if not 0 <= self.fraction <= 1:
            raise ValueError(f"budget_fraction must be in [0, 1] (0 = by the CPUs), got {self.fraction}")
        if not (self.check_latency_ms >= 0 and self.check_latency_ms < float("inf")):
            raise ValueError(f"check_latency_ms must be >= 0 (0 = none), got {self.check_latency_ms}")

    def share(self) -> float:
        """The share of the interval the automatic budget takes (``fraction``, or :func:`auto_fraction`)."""
        return self.fraction if self.fraction > 0 else auto_fraction()

    def seconds(self, period_s: float | None, scale: float = 1.0) -> float:
        """The budget for a frame of a stream whose median interval is ``period_s`` (None: not known yet), times
        ``scale`` (:class:`Lateness`'s backing off; a fixed ``budget_ms`` is not scaled)."""
        if self.budget_ms > 0:
            return self.budget_ms * 1e-3
        return scale * self.share() * self._period(period_s)

    def _period(self, period_s: float | None) -> float:
        return period_s if period_s and period_s > 0 else self.default_period_s

    def deadline(
        self,
        period_s: float | None,
        scale: float = 1.0,
        start: float | None = None,
        cpu_start: float | None = None,
        waited_s: float = 0.0,
    ) -> Deadline:
        """A frame's :class:`Deadline` from ``start`` / ``cpu_start``: a fixed ``budget_ms`` of wall-clock time;
        the automatic budget (:meth:`seconds`) of the thread's CPU time, its wall-clock time capped at
        ``WALL_CAP_FRACTION`` of the interval (both times ``scale``), and the check's window ``check_latency_ms``
        from the frame's arrival, ``waited_s`` before ``start`` (:attr:`Lateness.excess`)."""
        if self.budget_ms > 0:
            return Deadline.after(self.budget_ms * 1e-3, start)
        cpu = self.seconds(period_s, scale)
        wall = max(cpu, scale * WALL_CAP_FRACTION * self._period(period_s))
        d = Deadline.after(wall, start, cpu, cpu_start)
        if self.check_latency_ms > 0:
            window = min(self.check_latency_ms * 1e-3, 2.0 * self._period(period_s))
            d.check_at = max(d.at, d.start - max(0.0, waited_s) + window)
        return d


@dataclass
class Lateness:
    """Backs the automatic budget off while frames start late, and restores it when they no longer do.

    A frame's lateness is how long after its stamp its callback started: transport, and the time the frame
    waited behind the node's previous frame or behind other processes sharing the CPU. On a machine that has
    the CPU to spare it stays a small share of the interval; on a loaded one (or the whole graph on one core)
    the other nodes need the time the budget would take. Multiplicative decrease when a frame starts later
    than ``late`` of the interval, additive increase when earlier than ``early`` (AIMD, as congestion control
    does), the scale kept within [``floor``, 1]. Lateness counts above the least of the last ``window`` frames', so
    that a constant offset between the source's clock and this one (a camera's own time base) is not taken
    for lateness.
    """

    late: float = 0.3
    early: float = 0.15
    decrease: float = 0.85
    increase: float = 0.02
    floor: float = 0.5
    window: int = 120
    scale: float = 1.0
    excess: float = 0.0  # the last frame's lateness above the least of the recent frames' (s)
    recent: deque = field(default_factory=deque)

    def update(self, lateness_s: float, period_s: float | None) -> float:
        if period_s and period_s > 0 and np.isfinite(lateness_s):
            self.recent.append(lateness_s)
            while len(self.recent) > self.window:
                self.recent.popleft()
            lateness_s -= min(self.recent)
            self.excess = lateness_s
            if lateness_s > self.late * period_s:
                self.scale = max(self.floor, self.scale * self.decrease)
            elif lateness_s < self.early * period_s:
                self.scale = min(1.0, self.scale + self.increase)
        return self.scale
