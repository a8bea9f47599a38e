"""Helpers for integration tests that run real nodes in real processes over Fast DDS (no mocks).

Typical use::

    env = ros_env()                                   # random ROS_DOMAIN_ID, loopback discovery, profile
    params = write_params(tmp_path / "sim.yaml", "sim_node", publish_rate_hz=30.0)
    with NodeProcess("hand_retarget_ros.ros.nodes.sim_node", env, tmp_path / "sim.log", params) as sim, \\
            GraphProbe(env) as probe:
        joints = probe.collect("/hand_model/joint_states", JointState)
        joints.wait_for(5, timeout=20)
        sim.wait_for_output("29 actuators", timeout=5)

``NodeProcess`` runs ``python -m MODULE --ros-args --params-file FILE`` with stdout and stderr in one
log file (read it while the node runs); ``GraphProbe`` is the test's own rclpy node, spun in a
background thread, with collectors, publishers, service and parameter calls. Waits are bounded:
a timeout fails the test with the node's log tail in the message.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
FASTDDS_PROFILE = CONFIG / "fastdds_profile.xml"


_DRAWN_DOMAINS: set[int] = set()


def random_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..100 (ports stay valid on Linux), drawn so that concurrent test runs rarely meet, and
    without replacement within this process: a module's shared graph and a test's own graph beside it never share a
    domain (two sim_nodes on one domain mix their /sim/episode and /diagnostics)."""
    free = [d for d in range(1, 101) if d not in _DRAWN_DOMAINS]
    if not free:
        _DRAWN_DOMAINS.clear()
        free = list(range(1, 101))
    d = random.Random(os.getpid() ^ time.time_ns()).choice(free)
    _DRAWN_DOMAINS.add(d)
    return d


def ros_env(domain_id: int | None = None, **extra: str) -> dict[str, str]:
    """Environment for the nodes of one test graph and for the probe.

    ``os.environ`` plus: ``AMENT_PREFIX_PATH`` = this venv, a random ``ROS_DOMAIN_ID``,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``FASTRTPS_DEFAULT_PROFILES_FILE`` = config/fastdds_profile.xml,
    ``MUJOCO_GL=egl``, unbuffered Python, uncoloured and unbuffered ROS logging, ``PYTHONPATH`` with src/.
    """
    if domain_id is None:
        domain_id = random_domain_id()
    _DRAWN_DOMAINS.add(domain_id)  # a later draw avoids it too
    env = dict(os.environ)
    env.update(
        AMENT_PREFIX_PATH=sys.prefix,
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        FASTRTPS_DEFAULT_PROFILES_FILE=str(FASTDDS_PROFILE),
        MUJOCO_GL="egl",
        PYTHONUNBUFFERED="1",
        RCUTILS_COLORIZED_OUTPUT="0",
        RCUTILS_LOGGING_BUFFERED_STREAM="0",
        PYTHONPATH=os.pathsep.join(p for p in (str(REPO / "src"), env.get("PYTHONPATH", "")) if p),
    )
    env.update(extra)
    return env


def write_params(path: Path, node_name: str, base: Path | str | None = "default", **overrides: Any) -> Path:
    """Write a ``--params-file``: ``base`` (default ``config/<node_name>.yaml``; None = empty) updated with
    ``overrides``, under ``<node_name>: ros__parameters:``."""
    params: dict[str, Any] = {}
    if base == "default":
        base = CONFIG / f"{node_name}.yaml"
        base = base if base.is_file() else None
    if base is not None:
        with open(base) as f:
            params = dict((yaml.safe_load(f) or {}).get(node_name, {}).get("ros__parameters", {}))
    params.update(overrides)
    path = Path(path)
    path.write_text(yaml.safe_dump({node_name: {"ros__parameters": params}}, sort_keys=False))
    return path


class NodeProcess:
    """One node in its own process: ``python -m module --ros-args [--params-file F] [args...]``."""

    def __init__(
        self,
        module: str,
        env: dict[str, str],
        log_path: Path,
        params_file: Path | None = None,
        args: Sequence[str] = (),
    ):
        self.module = module
        self.env = env
        self.log_path = Path(log_path)
        self.cmd = [sys.executable, "-m", module, "--ros-args"]
        if params_file is not None:
            self.cmd += ["--params-file", str(params_file)]
        self.cmd += list(args)
        self.proc: subprocess.Popen | None = None

    def start(self) -> "NodeProcess":
        """Start it (again, after it ended: the log file is appended to)."""
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            self.cmd, env=self.env, stdout=self._log, stderr=subprocess.STDOUT, cwd=REPO, start_new_session=True
        )
        return self

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def output(self) -> str:
        """Everything the process wrote so far (stdout and stderr)."""
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def tail(self, n: int = 30) -> str:
        return "\n".join(self.output().splitlines()[-n:])

    def wait_for_output(self, pattern: str, timeout: float, after: int = 0) -> re.Match:
        """First match of the regex ``pattern`` in the output after character ``after``; fails on timeout
        or if the process ends without printing it. Use ``len(node.output())`` as ``after`` to wait for
        a new occurrence."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            m = rx.search(self.output(), after)
            if m:
                return m
            if not self.alive:
                raise AssertionError(
                    f"{self.module} exited ({self.returncode}) without printing {pattern!r}:\n{self.tail()}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.module}: no {pattern!r} within {timeout} s:\n{self.tail()}")
            time.sleep(0.05)

    def wait(self, timeout: float) -> int:
        """Exit code; fails if it still runs after ``timeout`` s (and kills it)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill(signal.SIGUSR1)  # run_node's faulthandler writes every thread's Python stack to the log
            time.sleep(1.0)
            self.kill()
            raise AssertionError(f"{self.module} still running after {timeout} s:\n{self.tail(80)}") from None

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.alive:
            self.proc.send_signal(sig)

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGINT (a clean rclpy shutdown), then SIGTERM, then SIGKILL; returns the exit code."""
        if self.proc is None:
            return None
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            self.proc.send_signal(sig)
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        return self.proc.poll()

    def __enter__(self) -> "NodeProcess":
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def run_node_process(
    module: str,
    env: dict[str, str],
    log_path: Path,
    params_file: Path | None = None,
    args: Sequence[str] = (),
    timeout: float = 30.0,
) -> tuple[int, str]:
    """Run a node that is expected to exit by itself: (exit code, output)."""
    n = NodeProcess(module, env, log_path, params_file, args).start()
    rc = n.wait(timeout)
    n.stop()
    return rc, n.output()


class Collector:
    """Messages of one topic as the probe receives them, with monotonic receipt times (thread safe)."""

    def __init__(self) -> None:
        self.msgs: list[Any] = []
        self.times: list[float] = []
        self._cv = threading.Condition()

    def _add(self, msg: Any) -> None:
        with self._cv:
            self.msgs.append(msg)
            self.times.append(time.monotonic())
            self._cv.notify_all()

    def __len__(self) -> int:
        with self._cv:
            return len(self.msgs)

    def wait_for(
        self,
        n: int = 1,
        timeout: float = 10.0,
        predicate: Callable[[Any], bool] | None = None,
        since: float | None = None,
    ) -> Any:
        """Wait until ``n`` messages (received after monotonic time ``since``, matching ``predicate``) are
        in; returns the n-th such message. Fails after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                hits = [
                    m
                    for m, t in zip(self.msgs, self.times)
                    if (since is None or t >= since) and (predicate is None or predicate(m))
                ]
                if len(hits) >= n:
                    return hits[n - 1]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"got {len(hits)} of {n} messages within {timeout} s")
                self._cv.wait(min(left, 0.1))

    def since(self, t: float) -> list[Any]:
        with self._cv:
            return [m for m, tt in zip(self.msgs, self.times) if tt >= t]

    def rate(self, t0: float, t1: float) -> float:
        """Messages per second received in the monotonic interval [t0, t1]."""
        with self._cv:
            n = sum(t0 <= t <= t1 for t in self.times)
        return n / (t1 - t0)

    def received(self) -> list[tuple[float, Any]]:
        """(monotonic receipt time, message) of everything so far."""
        with self._cv:
            return list(zip(self.times, self.msgs))

    def last(self) -> Any:
        with self._cv:
            return self.msgs[-1] if self.msgs else None

    def clear(self) -> None:
        with self._cv:
            self.msgs.clear()
            self.times.clear()


class GraphProbe:
    """The test's own rclpy node on the graph's domain, spun in a background thread.

    It uses its own rclpy context, so several probes (and other rclpy users) can coexist in the
    pytest process. The first probe of a process sets the discovery range and the Fast DDS profile in
    ``os.environ`` (Fast DDS reads its profile once per process).
    """

    def __init__(self, env: dict[str, str], name: str = "test_probe"):
        for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE", "AMENT_PREFIX_PATH"):
            os.environ.setdefault(k, env[k])
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:
            if self.context.ok():
                raise
            # close() shut the context down while the executor was building its next wait set (a loaded
            # machine: the executor's shutdown timed out); rclpy raises RCLError "context is not valid" from it

    def collect(self, topic: str, msg_type: type, qos: Any = 10) -> Collector:
        c = Collector()
        self.node.create_subscription(msg_type, topic, c._add, qos)
        return c

    def publisher(self, topic: str, msg_type: type, qos: Any = 10) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def timer(self, period: float, callback: Callable[[], None]) -> Any:
        """A timer on the probe's executor (e.g. to stream messages); cancel it with ``.cancel()``."""
        return self.node.create_timer(period, callback)

    def wait_for_topic(self, topic: str, timeout: float = 10.0, publishers: int = 1, subscribers: int = 0) -> None:
        """Wait until ``topic`` has at least that many publishers and subscribers in the graph."""
        deadline = time.monotonic() + timeout
        while True:
            npub, nsub = self.node.count_publishers(topic), self.node.count_subscribers(topic)
            if npub >= publishers and nsub >= subscribers:
                return
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"{topic}: {npub} publishers, {nsub} subscribers after {timeout} s "
                    f"(want {publishers}, {subscribers})"
                )
            time.sleep(0.05)

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service and return its response; fails if the service or the answer does not come."""
        cli = self.node.create_client(srv_type, name)
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {name} not available within {timeout} s")
            fut = cli.call_async(request)
            deadline = time.monotonic() + timeout
            while not fut.done():
                if time.monotonic() > deadline:
                    raise AssertionError(f"service {name}: no response within {timeout} s")
                time.sleep(0.01)
            return fut.result()
        finally:
            self.node.destroy_client(cli)

    def set_parameters(self, node_name: str, timeout: float = 10.0, **params: Any) -> list[Any]:
        """``rcl_interfaces/srv/SetParameters`` on ``/<node_name>/set_parameters``; one
        ``SetParametersResult`` (successful, reason) per parameter, in order."""
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in params.items()])
        return list(self.call(SetParameters, f"/{node_name}/set_parameters", req, timeout).results)

    def get_parameters(self, node_name: str, names: Iterable[str], timeout: float = 10.0) -> dict[str, Any]:
        """Current values of a node's parameters via ``rcl_interfaces/srv/GetParameters``."""
        names = list(names)
        res = self.call(GetParameters, f"/{node_name}/get_parameters", GetParameters.Request(names=names), timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    def __enter__(self) -> "GraphProbe":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_until(predicate: Callable[[], Any], timeout: float, what: str, interval: float = 0.05) -> Any:
    """Poll ``predicate`` until it returns something truthy (returned); fails with ``what`` on timeout."""
    deadline = time.monotonic() + timeout
    while True:
        v = predicate()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)


def publish_until_answered(publish: Callable[[], None], answers: Collector, stamp: int, what: str, tries: int = 12):
    """Call ``publish()`` (once a second, ``tries`` times at most) until ``answers`` holds a message whose header is
    stamped ``stamp`` (ns); returns that message, fails with ``what``."""
    for _ in range(tries):
        publish()
        try:
            return answers.wait_for(
                1, timeout=1.0, predicate=lambda m: m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp
            )
        except AssertionError:
            continue
    raise AssertionError(what)


# --- rates as ratios: one output per input, measured in the same run --------------------------------------------


def header_ns(msg: Any) -> int:
    """A message's header stamp in ns."""
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


class Sent:
    """What the test published, as (monotonic send time, header stamp) pairs (thread safe): the input side of
    :func:`answers` when the probe is the source."""

    def __init__(self) -> None:
        self.items: list[tuple[float, int]] = []
        self._lock = threading.Lock()

    def publish(self, pub: Any, msg: Any) -> None:
        with self._lock:
            self.items.append((time.monotonic(), header_ns(msg)))
        pub.publish(msg)

    def since(self, t0: float) -> list[tuple[float, int]]:
        with self._lock:
            return [x for x in self.items if x[0] >= t0]


def received_stamps(c: Collector) -> list[tuple[float, int]]:
    """(receipt time, header stamp) of a collector's messages: the input side of :func:`answers` when another
    node is the source and the probe listens to it."""
    return [(t, header_ns(m)) for t, m in c.received()]


def answers(
    outputs: Collector,
    inputs: Sequence[tuple[float, int]],
    t0: float,
    t1: float,
    settle: float = 10.0,
) -> tuple[int, int, list[int]]:
    """How a stream follows its input over the window [t0, t1], by header stamp, with no clock constant: the
    inputs of the window, those of them some output carries the stamp of, and the stamps of every output received
    from t0 on (repeats kept, arrival order).

    Waits (at most ``settle`` s, not an assertion) until an output stamped at or after the window's last input
    arrived, so that the window's answers still in flight are counted. Outputs whose stamp is not an input's are
    kept in the list too (the caller checks them against ``inputs``)."""
    window = [s for t, s in inputs if t0 <= t <= t1]
    if not window:
        return 0, 0, []
    last = max(window)
    deadline = time.monotonic() + settle
    while time.monotonic() < deadline and not any(header_ns(m) >= last for m in outputs.since(t0)):
        time.sleep(0.05)
    stamps = [header_ns(m) for m in outputs.since(t0)]
    got = set(stamps)
    return len(window), sum(s in got for s in window), stamps


def assert_one_output_per_input(
    outputs: Collector,
    inputs: Callable[[], Sequence[tuple[float, int]]],
    t0: float,
    t1: float,
    low: float = 0.7,
    what: str = "actions per skeleton",
) -> float:
    """The output stream follows its input one to one over [t0, t1]: at least ``low`` of the window's inputs are
    answered, no output repeats a stamp, and every output carries an input's stamp. ``inputs()`` gives the
    (time, stamp) pairs so far (:meth:`Sent.since`, :func:`received_stamps`). Returns the answered share.
    (A share, not a rate: it holds on a machine of any speed that keeps up with the input at all.)"""
    n_in, n_ans, stamps = answers(outputs, inputs(), t0, t1)
    every = {s for _, s in inputs()}
    assert n_in >= 3, f"{what}: only {n_in} inputs in the {t1 - t0:.1f} s window"
    share = n_ans / n_in
    assert share >= low, f"{what}: {n_ans} of {n_in} inputs answered ({share:.2f} < {low})"
    assert len(stamps) == len(set(stamps)), f"{what}: a stamp answered twice ({len(stamps) - len(set(stamps))} repeats)"
    stray = [s for s in stamps if s not in every]
    assert not stray, f"{what}: {len(stray)} outputs stamped with no input's stamp, e.g. {stray[:3]}"
    return share
