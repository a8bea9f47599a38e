"""A Ray head on loopback for tests and benchmarks: ``ray start --head --block`` as a child process, stopped by id.

The head listens on 127.0.0.1 only, has no dashboard, and keeps its temp dir in a short fresh folder under /tmp
(Ray's unix sockets live there, and their paths are limited to about 107 characters). ``stop()`` sends SIGTERM to
the blocking ``ray start`` (which stops what it started), then kills what is left of its process group: no other
Ray instance on the machine is touched (``ray stop`` would stop them all).

Ray's token authentication is off for this head (``RAY_AUTH_MODE=disabled``): the shared ``~/.ray/auth_token``
that other Ray instances on the machine write must not decide whether a test's driver can connect. Ray 2.60
reports the head at the machine's own address even with ``--node-ip-address 127.0.0.1``: it is for a test or
benchmark machine, not one others can reach.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: what ``ray start --head`` prints once the head is up
READY = re.compile(r"Ray runtime started|ray start --address")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LoopbackCluster:
    """A 127.0.0.1 Ray head with ``cpus`` CPUs; ``address`` is what ``--ray`` / ``RunConfig.address`` takes.
    ``pythonpath``: folders the workers also import from (a test's or a benchmark's own helpers). A context
    manager; raises ``RuntimeError`` with the head's log when it does not come up in ``timeout`` s."""

    def __init__(self, cpus: int = 2, pythonpath: tuple[str, ...] = (), timeout: float = 60.0):
        self.temp = tempfile.mkdtemp(dir="/tmp", prefix="ray")
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="disabled")
        env["PYTHONPATH"] = os.pathsep.join(p for p in (*pythonpath, env.get("PYTHONPATH", "")) if p)
        ray = Path(sys.executable).with_name("ray")
        cmd = [str(ray), "start", "--head", "--block", "--node-ip-address", "127.0.0.1", "--port", str(self.port)]
        cmd += ["--num-cpus", str(cpus), "--include-dashboard", "false", "--temp-dir", self.temp]
        cmd += ["--disable-usage-stats"]
        self.log = Path(self.temp) / "ray_start.log"
        with self.log.open("w") as f:
            self.proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self._wait_ready(timeout)

    def _wait_ready(self, timeout: float) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self.proc.poll() is not None:
                text = self.log.read_text()[-3000:]
                self.stop()
                raise RuntimeError(f"ray start exited {self.proc.returncode}:\n{text}")
            if READY.search(self.log.read_text()):
                return
            time.sleep(0.2)
        text = self.log.read_text()[-3000:]
        self.stop()
        raise RuntimeError(f"ray start not ready in {timeout:g} s:\n{text}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # what is left of the head's own session
        except ProcessLookupError:
            pass
        self.proc.wait(10)
        shutil.rmtree(self.temp, ignore_errors=True)

    def __enter__(self) -> LoopbackCluster:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()
