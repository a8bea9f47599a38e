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
    """When a frame's refinement must be done (``time.perf_counter`` seconds), and what it cut to get there."""

    at: float
    start: float = field(default_factory=time.perf_counter)
    cut: list[str] = field(default_factory=list)

    @classmethod
    def after(cls, seconds: float, start: float | None = None) -> Deadline:
        t0 = time.perf_counter() if start is None else start
        return cls(t0 + seconds, t0)

    def left(self) -> float:
        """Seconds left (negative: overrun)."""
        return self.at - time.perf_counter()

    def used(self) -> float:
        """Share of the budget spent so far (1 = all of it)."""
        total = self.at - self.start
        return (time.perf_counter() - self.start) / total if total > 0 else float("inf")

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
    window: int = 30
    default_period_s: float = 1.0 / 30.0  # before two skeletons have been seen

    def __post_init__(self):
        if not (self.budget_ms >= 0 and self.budget_ms < float("inf")):
            raise ValueError(f"budget_ms must be >= 0 (0 = from the skeleton rate), got {self.budget_ms}")
        if not 0 <= self.fraction <= 1:
            raise ValueError(f"budget_fraction must be in [0, 1] (0 = by the CPUs), got {self.fraction}")

    def share(self) -> float:
        """The share of the interval the automatic budget takes (``fraction``, or :func:`auto_fraction`)."""
        return self.fraction if self.fraction > 0 else auto_fraction()

    def seconds(self, period_s: float | None, scale: float = 1.0) -> float:
        """The budget for a frame of a stream whose median interval is ``period_s`` (None: not known yet), times
        ``scale`` (:class:`Lateness`'s backing off; a fixed ``budget_ms`` is not scaled)."""
        if self.budget_ms > 0:
            return self.budget_ms * 1e-3
        return scale * self.share() * (period_s if period_s and period_s > 0 else self.default_period_s)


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
    recent: deque = field(default_factory=deque)

    def update(self, lateness_s: float, period_s: float | None) -> float:
        if period_s and period_s > 0 and np.isfinite(lateness_s):
            self.recent.append(lateness_s)
            while len(self.recent) > self.window:
                self.recent.popleft()
            lateness_s -= min(self.recent)
            if lateness_s > self.late * period_s:
                self.scale = max(self.floor, self.scale * self.decrease)
            elif lateness_s < self.early * period_s:
                self.scale = min(1.0, self.scale + self.increase)
        return self.scale
