"""Reset-storm guard (core, no rclpy): sim_node resets the scene when the physics goes unstable, and a start state
that is itself unstable would make that a loop of resets, tick after tick. The guard counts the unstable resets
in a sliding window and trips at ``resets`` of them within ``window_s`` seconds; the node then holds a safe
state until it is released (docs/robustness.md, "Round two")."""

from __future__ import annotations

from collections import deque

#: what ends the hold, for the node's log line and /diagnostics
RESUME_HINT = "/sim/reset or a new valid /sim/initial_state or /object/initial_pose resumes"


class StormGuard:
    """Trips when ``resets`` unstable resets fall within ``window_s`` seconds (monotonic times)."""

    def __init__(self, resets: int, window_s: float) -> None:
        self.resets = int(resets)
        self.window_s = float(window_s)
        self.held = False
        self.trips = 0
        self.reason = ""
        self._times: deque[float] = deque()

    def unstable(self, now: float) -> bool:
        """Record an unstable reset at ``now``; True when it trips the guard (``held`` is then set)."""
        self._times.append(now)
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        if self.held or len(self._times) < self.resets:
            return False
        self.held = True
        self.trips += 1
        self.reason = f"{len(self._times)} unstable resets within {self.window_s:g} s"
        self._times.clear()
        return True

    def release(self) -> bool:
        """Stop holding (a new start: /sim/reset, a valid initial state or pose); True if it was held."""
        was = self.held
        self.held = False
        self._times.clear()
        return was
