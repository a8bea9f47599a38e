"""Process supervision of the graph's nodes: their environment and command lines, start, watch, stop in order.

Every node runs as ``python -m <module> --ros-args --params-file <config>/<node>.yaml -p ...`` in its own
session, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a ``ROS_DOMAIN_ID``,
``FASTRTPS_DEFAULT_PROFILES_FILE=<config>/fastdds_profile.xml`` and ``AMENT_PREFIX_PATH``. A node also gets
SIGTERM when the launcher dies (``PR_SET_PDEATHSIG``), so nothing is left behind.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from ament_index_python.packages import get_package_share_directory

from hand_retarget_ros.launcher.graph import GRAPH, NodeSpec
from hand_retarget_ros.launcher.options import TeleopError

#: a child's exit code after a clean stop: 0, or killed by the very SIGINT it was sent (a node that was
#: already on its way out, e.g. the player at the end of its bag, has no handler left)
CLEAN_EXIT = (0, -signal.SIGINT, None)

# Run a node module so that it gets SIGTERM when the launcher goes away (PR_SET_PDEATHSIG = 1); set in
# the child itself, not with preexec_fn (unsafe once DDS threads run in the launcher).
CHILD_STUB = (
    "import ctypes, os, runpy, signal, sys\n"
    "ppid = int(sys.argv[1])\n"
    "try:\n"
    "    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)\n"
    "except Exception:\n"
    "    pass\n"
    "if os.getppid() != ppid:\n"
    "    sys.exit(143)\n"
    "module = sys.argv[2]\n"
    "sys.argv = [module] + sys.argv[3:]\n"
    "runpy.run_module(module, run_name='__main__', alter_sys=True)\n"
)


def config_dir() -> Path:
    """The package's config/: the source tree's when running from a checkout (as ``config.find_config`` looks
    first), else the ament share (installed)."""
    checkout = Path(__file__).resolve().parents[3] / "config"
    if (checkout / "sim_node.yaml").is_file():
        return checkout
    try:
        d = Path(get_package_share_directory("hand_retarget_ros")) / "config"
        if (d / "sim_node.yaml").is_file():
            return d
    except Exception:  # noqa: BLE001 - no ament index: fall back to the checkout
        pass
    return checkout


def ros_env(
    domain_id: int | None = None, cfg: Path | None = None, base: dict[str, str] | None = None
) -> dict[str, str]:
    """Environment of the children: loopback discovery, a domain id, the Fast DDS profile, the ament prefix."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    cfg = cfg or config_dir()
    profile = cfg / "fastdds_profile.xml"
    if profile.is_file() and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def pick_domain_id() -> int:
    """``$ROS_DOMAIN_ID`` if set, else a random id in [10, 100] (so parallel runs do not meet)."""
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env:
        return int(env)
    return random.randint(10, 100)


def param_arg(name: str, value: Any) -> list[str]:
    """``-p name:=value`` with the value as a YAML (JSON) scalar or list: a string is always quoted, so
    a JSON text or a number-like name stays a string."""
    if isinstance(value, float) and not np.isfinite(value):
        text = ".nan" if np.isnan(value) else (".inf" if value > 0 else "-.inf")
    else:
        text = json.dumps(value)
    return ["-p", f"{name}:={text}"]


def normalize_namespace(namespace: str) -> str:
    """``left`` / ``/left/`` -> ``/left``; ``""`` / ``/`` -> ``""`` (the root namespace)."""
    ns = "/" + namespace.strip().strip("/")
    return "" if ns == "/" else ns


def namespaced_params_file(src: Path, node: str, namespace: str, out_dir: Path) -> Path:
    """A copy of a params file keyed ``<namespace>/<node>`` instead of ``<node>``: a key without a namespace
    matches the node in the root namespace only (rcl's rule), so a namespaced node would miss its file."""
    data = yaml.safe_load(src.read_text()) or {}
    if node not in data:
        raise ValueError(f"{src}: no top-level key {node!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / src.name
    out.write_text(yaml.safe_dump({f"{namespace}/{node}": data[node]}, sort_keys=False))
    return out


def node_command(
    node: NodeSpec, cfg: Path, params: dict[str, Any] | None = None, namespace: str = "", params_dir: Path | None = None
) -> list[str]:
    """``python -m <module> --ros-args [-r __ns:=NS] --params-file <cfg>/<node>.yaml -p k:=v ...``; in a
    namespace the params file is a re-keyed copy under ``params_dir``."""
    ns = normalize_namespace(namespace)
    params_file = cfg / node.params_file
    cmd = [sys.executable, "-m", node.module, "--ros-args"]
    if ns:
        params_file = namespaced_params_file(params_file, node.name, ns, params_dir or Path.cwd())
        cmd += ["-r", f"__ns:={ns}"]
    cmd += ["--params-file", str(params_file)]
    for k, v in as_file_types(cfg / node.params_file, node.name, params or {}).items():
        cmd += param_arg(k, v)
    return cmd


def as_file_types(params_file: Path, node: str, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with an integer given for a parameter that ``params_file`` holds as a float passed as that float:
    ROS 2 refuses to set a double parameter from an integer (``--param retarget_node:check_latency_ms:=50``)."""
    ints = {k for k, v in params.items() if type(v) is int}
    if not ints:
        return params
    try:
        shipped = (yaml.safe_load(params_file.read_text()) or {})[node]["ros__parameters"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return params  # the node reports a file it cannot read itself
    return {k: float(v) if k in ints and isinstance(shipped.get(k), float) else v for k, v in params.items()}


@dataclass
class Child:
    node: NodeSpec
    proc: subprocess.Popen
    log: Path
    started: float
    params: dict[str, Any] = field(default_factory=dict)  # its ``-p`` overrides (a restart reuses them)
    restarts: int = 0

    @property
    def name(self) -> str:
        return self.node.name

    def tail(self, n: int = 15) -> str:
        try:
            lines = self.log.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(f"    {line}" for line in lines[-n:])


class Processes:
    """The graph's node processes: start, watch, stop in order."""

    def __init__(self, cfg: Path, env: dict[str, str], log_dir: Path, namespace: str = "") -> None:
        self.cfg, self.env, self.log_dir, self.namespace = cfg, env, log_dir, namespace
        self.children: dict[str, Child] = {}

    def start(self, node: NodeSpec, params: dict[str, Any] | None = None, append: bool = False) -> Child:
        """Start ``node`` with its params file and ``params``; its log is ``<log_dir>/<node>.log`` (appended to
        with ``append``)."""
        cmd = node_command(node, self.cfg, params, self.namespace, self.log_dir / "params")
        wrapped = [cmd[0], "-c", CHILD_STUB, str(os.getpid()), cmd[2], *cmd[3:]]
        log = self.log_dir / f"{node.name}.log"
        with log.open("a" if append else "w") as f:
            # own session: a terminal's Ctrl-C reaches the launcher only; cwd = the log dir (MUJOCO_LOG.TXT)
            proc = subprocess.Popen(
                wrapped,
                env=self.env,
                stdin=subprocess.DEVNULL,
                stdout=f,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                cwd=self.log_dir,
            )
        child = Child(node, proc, log, time.monotonic(), dict(params or {}))
        self.children[node.name] = child
        return child

    def restart(self, name: str, sig: int | None = None, timeout: float = 5.0) -> Child:
        """Start the child ``name`` again with the same parameters (log appended to); a running one gets
        ``sig`` first (default SIGINT, then SIGKILL after ``timeout``)."""
        old = self.children[name]
        if old.proc.poll() is None:
            old.proc.send_signal(signal.SIGINT if sig is None else sig)
            try:
                old.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                old.proc.kill()
                old.proc.wait(timeout=3.0)
        child = self.start(old.node, old.params, append=True)
        child.restarts = old.restarts + 1
        return child

    def failed(self, ignore: Collection[str] = ()) -> Child | None:
        """A child that exited on its own (the normal end of a finite stream excepted), ``ignore`` left out."""
        for c in self.children.values():
            if c.name in ignore:
                continue
            rc = c.proc.poll()
            if rc is not None and not (c.node.stream and rc == 0):
                return c
        return None

    def stop(self, names: tuple[str, ...] | None = None, timeout: float = 8.0) -> dict[str, int | None]:
        """SIGINT each (in the graph's stop order), wait ``timeout``, then SIGTERM, then SIGKILL; exit codes."""
        order = [n for n in (names or GRAPH.stop_order()) if n in self.children]
        codes: dict[str, int | None] = {}
        for n in order:
            c = self.children[n]
            if c.proc.poll() is None:
                try:
                    c.proc.send_signal(signal.SIGINT)
                except ProcessLookupError:
                    pass
            for sig, wait in ((None, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
                if sig is not None and c.proc.poll() is None:
                    try:
                        c.proc.send_signal(sig)
                    except ProcessLookupError:
                        pass
                try:
                    c.proc.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
            codes[n] = c.proc.poll()
        return codes


def pin(cpus: int) -> set[int]:
    """Pin this thread (and every process and thread it starts from now on) to the first ``cpus`` CPUs of its
    affinity, as ``taskset -c`` does; 0 = unchanged. Returns the affinity before."""
    before = os.sched_getaffinity(0)
    if cpus > len(before):
        raise TeleopError(f"--cpus {cpus}: this process may use only {len(before)} CPUs ({sorted(before)})")
    if cpus > 0:
        os.sched_setaffinity(0, set(sorted(before)[:cpus]))
    return before


@contextmanager
def pinned(cpus: int) -> Iterator[None]:
    """The block (and every process it starts) on the first ``cpus`` CPUs (:func:`pin`); restored after."""
    before = pin(cpus)
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)
