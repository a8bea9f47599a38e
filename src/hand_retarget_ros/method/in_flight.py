"""Delay compensation for the live loop (not in the paper): what the simulator follows between the moment a
mirrored state was taken and the moment this frame's answer reaches it.

A live answer is computed against a ``/sim/state`` that is already some milliseconds old, and it lands some
milliseconds after the computation started.  Meanwhile the simulator keeps following the commands already sent:
the state's own ``ctrl`` first, then each answer published since, from the moment it was published.
``InFlight`` keeps those answers by wall time and turns them into the piecewise-constant command schedule that
``Retargeter.predict`` rolls the state through, so that the physics check scores its candidates from the state
they will meet.  ``StateClock`` dates each state on this process's clock from its simulated time.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class InFlight:
    """The answers published recently, by wall time (s, any clock the caller uses consistently)."""

    def __init__(self, keep_s: float = 0.5) -> None:
        self.keep_s = keep_s
        self.sent: deque[tuple[float, np.ndarray]] = deque()

    def add(self, t: float, actions: np.ndarray) -> None:
        """Record ``actions`` as published at ``t``; forget what is older than ``keep_s``."""
        self.sent.append((t, np.array(actions, float)))
        while self.sent and t - self.sent[0][0] > self.keep_s:
            self.sent.popleft()

    def schedule(self, t_state: float, ctrl: np.ndarray, t_land: float) -> list[tuple[float, np.ndarray]]:
        """The commands the simulator follows from ``t_state`` (the state's time; ``ctrl`` its command then) to
        ``t_land`` (when the answer being computed will arrive), as ``(seconds, actions)`` segments in order;
        [] when ``t_land`` is not after ``t_state``."""
        out: list[tuple[float, np.ndarray]] = []
        t, cur = t_state, np.asarray(ctrl, float)
        for ts, a in self.sent:
            if ts <= t_state:
                continue
            if ts >= t_land:
                break
            out.append((ts - t, cur))
            t, cur = ts, a
        if t_land > t:
            out.append((t_land - t, cur))
        return [(d, a) for d, a in out if d > 0]


class StateClock:
    """When a state was taken, on this process's clock, from its simulated time (FULLPHYSICS's first value).

    sim_node steps in real time, so receipt time minus simulated time is a constant plus the delivery delay,
    which includes any wait for a busy callback; the least of it over the last ``window_s`` is the constant.
    A sim slower than real time makes that least value up to ``window_s`` x (1 - its real-time factor) too old,
    hence a short window.  Simulated time running backwards (a reset) starts over.  (rclpy's EventsExecutor,
    which the nodes use, does not hand callbacks DDS's source timestamp.)
    """

    def __init__(self, window_s: float = 0.5) -> None:
        self.window_s = window_s
        self.offsets: deque[tuple[float, float]] = deque()  # (receipt, receipt - sim time), increasing offsets
        self.last_sim_t = -np.inf

    def update(self, sim_t: float, received: float) -> float:
        """Record a state of simulated time ``sim_t`` received at ``received``; its estimated time taken."""
        if sim_t < self.last_sim_t:
            self.offsets.clear()
        self.last_sim_t = sim_t
        off = received - sim_t
        while self.offsets and self.offsets[-1][1] >= off:  # a monotonic queue: the window's minimum first
            self.offsets.pop()
        self.offsets.append((received, off))
        while received - self.offsets[0][0] > self.window_s:
            self.offsets.popleft()
        return sim_t + self.offsets[0][1]
