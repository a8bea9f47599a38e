"""The shipped grasp policy live (sim_node + policy_node, real processes) beside ``policy eval`` offline (GraspEnv),
from the same held-out initial states of the checkpoint, deterministic actions.

Episode k starts from ``heldout_initial_states[k % N]``: offline ``GraspEnv.reset(options={"demo": i})`` and
``max_steps`` steps; live, the state goes out on ``/sim/initial_state`` (sim_node restores it, a new episode), the
policy acts for ``max_steps / control_hz`` s of wall clock, and the episode is scored by
``metrics.episode_metrics`` on the sim's ``/object/pose`` z and ``/hand_model/contact_distances``. Also: the
policy's forward pass in ms (one torch thread, in-process over the offline episodes' observations, and the node's
``/diagnostics`` ``inference_ms``) and the actions rate seen by a subscriber.

Usage: .venv/bin/python bench/bench_policy_live.py [--episodes 20] [--checkpoint models/grasp_policy.pt]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
import torch  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32  # noqa: E402

from gail_policy.checkpoint import SHIPPED_CHECKPOINT, load_policy  # noqa: E402
from gail_policy.env import GraspEnv  # noqa: E402
from hand_retarget_ros import ros_conv as rc  # noqa: E402
from hand_retarget_ros.launcher import GRAPH, node_command, ros_env  # noqa: E402
from hand_retarget_ros.launcher.processes import pick_domain_id  # noqa: E402
from hand_retarget_ros.metrics import episode_metrics  # noqa: E402
from hand_retarget_ros.nodes import LATCHED_QOS  # noqa: E402


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of k successes in n."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


def env_for(policy) -> GraspEnv:
    kw = dict(policy.meta.env_kwargs)
    kw["max_base_step"] = tuple(kw.get("max_base_step", (0.04, 0.2)))
    return GraspEnv(initial_states=policy.heldout_initial_states, **kw)


def offline(policy, starts: list[int]) -> tuple[list[bool], list[float]]:
    """(success per episode, forward-pass ms per step)."""
    env = env_for(policy)
    ok, ms = [], []
    for i in starts:
        obs, _ = env.reset(seed=0, options={"demo": i})
        done, info = False, {}
        while not done:
            t0 = time.perf_counter()
            a = policy.act(obs)
            ms.append((time.perf_counter() - t0) * 1e3)
            obs, _, term, trunc, info = env.step(a.astype(np.float64))
            done = term or trunc
        ok.append(bool(info["success"]))
    return ok, ms


class Probe:
    def __init__(self) -> None:
        self.node = rclpy.create_node("bench_policy_live")
        self.lock = threading.Lock()
        self.z: list[tuple[float, float]] = []
        self.contact: list[tuple[float, np.ndarray]] = []
        self.actions: list[float] = []
        self.infer: list[float] = []
        self.episode = -1
        n = self.node
        n.create_subscription(PoseStamped, "/object/pose", self._pose, 10)
        n.create_subscription(Float64MultiArray, "/hand_model/contact_distances", self._contact, 10)
        n.create_subscription(JointState, "/hand_model/actions", self._act, 10)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 10)
        n.create_subscription(Int32, "/sim/episode", self._ep, LATCHED_QOS)
        self.pub = n.create_publisher(Float64MultiArray, "/sim/initial_state", LATCHED_QOS)
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(n)
        threading.Thread(target=self.ex.spin, daemon=True).start()

    def _pose(self, m) -> None:
        with self.lock:
            self.z.append((time.monotonic(), m.pose.position.z))

    def _contact(self, m) -> None:
        with self.lock:
            self.contact.append((time.monotonic(), np.array(m.data)))

    def _act(self, m) -> None:
        with self.lock:
            self.actions.append(time.monotonic())

    def _diag(self, m) -> None:
        for s in m.status:
            if s.name == "policy_node":
                v = {k.key: k.value for k in s.values}.get("inference_ms", "nan")
                if v != "nan":
                    self.infer.append(float(v))

    def _ep(self, m) -> None:
        self.episode = m.data

    def episode_from(self, state: np.ndarray, seconds: float) -> dict:
        before = self.episode
        self.pub.publish(rc.float_array(state))
        deadline = time.monotonic() + 10
        while self.episode == before:
            if time.monotonic() > deadline:
                raise SystemExit("bench_policy_live: sim_node did not start an episode from /sim/initial_state")
            time.sleep(0.01)
        t0 = time.monotonic()
        time.sleep(seconds)
        with self.lock:
            z = np.array([v for t, v in self.z if t >= t0])
            c = np.array([v for t, v in self.contact if t >= t0])
        n = min(len(z), len(c))
        return episode_metrics(z[:n], float(z[0]), c[:n])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="episodes live and offline (default 20)")
    ap.add_argument("--checkpoint", type=Path, default=SHIPPED_CHECKPOINT, help="policy checkpoint")
    a = ap.parse_args()
    torch.set_num_threads(1)
    policy = load_policy(a.checkpoint)
    starts = [k % len(policy.heldout_initial_states) for k in range(a.episodes)]
    off_ok, off_ms = offline(policy, starts)
    seconds = env_for(policy).config.max_steps / policy.meta.env_kwargs.get("control_hz", 30.0)

    domain = pick_domain_id()
    cfg = Path(__file__).resolve().parents[1] / "config"  # this checkout's (the venv share may be another's)
    env = ros_env(domain, cfg)
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", env.get("FASTRTPS_DEFAULT_PROFILES_FILE", ""))
    logs = Path("/tmp") / f"bench_policy_live_{os.getpid()}"
    logs.mkdir(exist_ok=True)
    procs = []
    for name, params in (("sim_node", {}), ("policy_node", {"checkpoint": str(a.checkpoint.resolve())})):
        log = (logs / f"{name}.log").open("w")
        procs.append(
            subprocess.Popen(node_command(GRAPH[name], cfg, params), env=env, stdout=log, stderr=subprocess.STDOUT)
        )
    rclpy.init()
    probe = Probe()
    try:
        t_wait = time.monotonic()
        while not probe.actions:
            if time.monotonic() - t_wait > 60 or any(p.poll() is not None for p in procs):
                raise SystemExit(f"bench_policy_live: the graph did not come up; logs in {logs}")
            time.sleep(0.1)
        live_ok, lr = [], []
        t_live = time.monotonic()
        for k, i in enumerate(starts):
            m = probe.episode_from(policy.heldout_initial_states[i], seconds)
            live_ok.append(bool(m["success"]))
            lr.append(m["lifting_ratio"])
            print(f"episode {k + 1}: held-out state {i}: offline {off_ok[k]}, live {live_ok[-1]}", flush=True)
        t_end = time.monotonic()
        with probe.lock:
            rate = sum(t_live <= t <= t_end for t in probe.actions) / (t_end - t_live)
        infer = np.array(probe.infer)
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        probe.ex.shutdown()  # stop the spin thread before the node goes
        probe.node.destroy_node()
        rclpy.try_shutdown()

    n = len(starts)
    print(f"\n{policy.meta.stage} policy {a.checkpoint.name}, {n} episodes from held-out states, deterministic, "
          f"{seconds:g} s each")  # fmt: skip
    print("| run | success | 95 % Wilson |")
    print("| --- | --- | --- |")
    for label, ok in (("offline (policy eval, GraspEnv)", off_ok), ("live (sim_node + policy_node)", live_ok)):
        lo, hi = wilson(sum(ok), n)
        print(f"| {label} | {sum(ok)}/{n} = {sum(ok) / n:.2f} | [{lo:.2f}, {hi:.2f}] |")
    agree = sum(x == y for x, y in zip(off_ok, live_ok))
    print(f"per-episode agreement live vs offline: {agree}/{n}; live mean lifting ratio {np.mean(lr):.3f}")
    ms = np.array(off_ms)
    print(
        f"forward pass (1 thread): median {np.median(ms):.3f} ms, p95 {np.percentile(ms, 95):.3f} ms over "
        f"{len(ms)} steps in-process; node diagnostics inference_ms median {np.median(infer):.3f}, p95 "
        f"{np.percentile(infer, 95):.3f} ({len(infer)} samples)"
    )
    print(f"actions rate seen by a subscriber: {rate:.1f} Hz (configured {policy.meta.env_kwargs.get('control_hz')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
