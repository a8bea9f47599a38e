"""rclpy nodes of the live graph (docs/live_graph.md) and the few helpers they share.

Each node is a thin shell: messages -> numpy (``hand_retarget_ros.ros.convert``) -> core -> messages.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from hand_retarget_ros.config import ConfigError

#: /object/initial_pose, /sim/episode: the last value reaches late subscribers.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /sim/state: only the newest state matters.
LATEST_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
#: exit code of a node that cannot start with its configuration (the CLI's for a bad argument or file too)
CONFIG_ERROR_EXIT = 2


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    read_only: bool = False,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
) -> Any:
    """Declare one parameter with a description and return its value (override or default).

    ``float_range`` / ``int_range`` (inclusive bounds) go into the descriptor (``FloatingPointRange`` /
    ``IntegerRange``): rclpy then refuses a value outside them, at runtime with the reason and at start-up
    (an override) with a ``ParameterException`` that :func:`run_node` turns into one line and exit code 2.
    A NaN or infinite value is outside every range.
    """
    d = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]))]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]), step=1)]
    return node.declare_parameter(name, default, d).value


class LogLimiter:
    """Log each distinct problem at once, then at most once per ``period`` s with a count of repeats,
    so that a bad 60 Hz stream names every reason without flooding the log."""

    def __init__(self, logger: Any, period: float = 1.0):
        self.logger = logger
        self.period = period
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def __call__(self, key: str, msg: str, level: str = "error") -> None:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        n = self._suppressed.pop(key, 0)
        self._last[key] = now
        text = msg + (f" ({n} more like it in the last {self.period:g} s)" if n else "")
        # one call site per severity: rclpy refuses a second severity from the same line
        if level == "warning":
            self.logger.warning(text)
        elif level == "info":
            self.logger.info(text)
        else:
            self.logger.error(text)


#: which executor the nodes spin in: ``events`` (rclpy.experimental.EventsExecutor: callbacks dispatched from C++, about
#: a third of the CPU per message) or ``single`` (rclpy's SingleThreadedExecutor, which rebuilds its wait set in
#: Python for every callback). A node whose callbacks take a MessageInfo needs ``single``: the events executor
#: passes none.
EXECUTOR_ENV = "HAND_RETARGET_EXECUTOR"
EXECUTORS = ("events", "single")


def make_executor(context: Any = None, kind: str | None = None) -> Any:
    """An executor on ``context`` (None: the default): ``kind``, else ``$HAND_RETARGET_EXECUTOR``, else ``events``."""
    kind = kind or os.environ.get(EXECUTOR_ENV) or "events"
    if kind == "events":
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ConfigError(f"{EXECUTOR_ENV}={kind!r}: expected one of {', '.join(EXECUTORS)}")


def spin_node(node: Node, kind: str | None = None) -> None:
    """Spin ``node`` in :func:`make_executor`'s executor until its context shuts down."""
    executor = make_executor(node.context, kind)
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown(timeout_sec=0.5)


def _half_built_node(exc: BaseException) -> Node | None:
    """The node whose ``__init__`` raised ``exc`` (found in its traceback), to destroy while its context is up.

    Left to the garbage collector, its DDS participant goes down during interpreter exit instead, after the
    context; a node process that had printed ``cannot start`` once failed to exit there.
    """
    tb = exc.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, Node):
            return obj
        tb = tb.tb_next
    return None


def run_node(
    factory: Callable[[], Node],
    name: str,
    args: list[str] | None = None,
    spin: Callable[[Node], int | None] | None = None,
    fatal: dict[type[BaseException], int] | None = None,
) -> int:
    """init, build the node, spin it until shutdown; returns the process exit code.

    A ``ConfigError`` (a bad parameter, or a config file's mistake naming file and key), a parameter of
    the wrong type, a missing or invalid file while building is logged as one line and gives exit code
    ``CONFIG_ERROR_EXIT`` (2, no traceback); ``fatal`` maps further exception types to exit codes.
    ``spin`` replaces :func:`spin_node` and may return the exit code.
    """
    codes: dict[type[BaseException], int] = {
        **(fatal or {}),
        ConfigError: CONFIG_ERROR_EXIT,
        ParameterException: CONFIG_ERROR_EXIT,
        FileNotFoundError: CONFIG_ERROR_EXIT,
        ValueError: CONFIG_ERROR_EXIT,
    }
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # the Python stacks of a hung node, on demand
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except tuple(codes) as e:
            code = next(c for t, c in codes.items() if isinstance(e, t))
            rclpy.logging.get_logger(name).error(f"cannot start: {e}")
            half = _half_built_node(e)
            if half is not None:
                # rclpy's own destroy only: a subclass's (closing a bag, stopping a worker) expects a whole node
                with contextlib.suppress(Exception):  # a node whose Node.__init__ itself failed has nothing to destroy
                    Node.destroy_node(half)
            return code
        try:
            rc = (spin or spin_node)(node)
        except Exception as e:
            if rclpy.ok():
                raise
            # shutdown (SIGINT / SIGTERM) under way: the executor can still take a message from a subscription the
            # shutdown is invalidating, and rclpy raises from it (RuntimeError "Unable to convert call argument")
            rclpy.logging.get_logger(name).debug(f"exception while shutting down, ignored: {e!r}")
            return 0
        return int(rc or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
