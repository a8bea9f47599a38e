"""`hand-retarget teleop`: the live graph as separate processes, for a pip-only world (no ``ros2 launch``).

Starts ``sim_node``, ``retarget_node``, optionally ``recorder_node`` (``--record``) and the front end of
``--source``, waits until they are connected, then the stream:

* ``synthetic`` (the default): ``hpe_node``, then ``camera_node`` rendering the synthetic operator (seed
  ``--seed``) with the depth sensor noise model; the camera also publishes the ground truth
  (``/hand_pose/skeleton_gt``), which the monitor compares with the HPE's ``/hand_pose/skeleton`` by stamp
  (and the recorder records, for the bag's analysis). The closed loop camera -> HPE -> retarget -> sim.
* ``file`` (``--input``: a PNG folder or a bag with depth images) or ``realsense``: ``hpe_node`` +
  ``camera_node`` with that source (no ground truth).
* ``skeleton`` (implied by ``--bag``): ``skeleton_player`` playing ``--bag`` or a freshly synthesised
  operator bag (the ``synth`` code with the ``--noise`` model on the ground-truth skeleton, written to a
  temporary directory); no camera, no HPE.

Every node runs as ``python -m <package>.nodes.<node> --ros-args --params-file <config>/<node>.yaml -p ...`` in
its own session, with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a random ``ROS_DOMAIN_ID`` (unless
one is set), ``FASTRTPS_DEFAULT_PROFILES_FILE=<config>/fastdds_profile.xml`` and ``AMENT_PREFIX_PATH``.
A node also gets SIGTERM when the launcher dies (``PR_SET_PDEATHSIG``), so nothing is left behind.

While it runs, a monitor node of its own prints one status line (carriage-return updated on a
terminal): actions rate, the retarget node's PSO loop rate (``/diagnostics``), latency (now minus the
actions' header stamp, which is the skeleton's publish time: the player restamps), object height
above rest and the lifting state. Ctrl-C (or ``--duration``, or the end of the bag) stops the
children in order -- player, retarget, recorder, sim -- with SIGINT, then SIGTERM / SIGKILL after a
timeout. At the end it prints the recorded bags and their metrics (from the recorder's stop
metadata, and with ``--replay`` from replaying the bag offline through IK + Hybrid PSO).

:class:`Teleop` is the same machinery as a Python API (``bench/bench_live.py`` uses it).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hand_pose_estimator.accuracy import joint_errors, match_by_stamp, summarize

NODE_MODULES = {
    'sim_node': 'hand_retarget_ros.nodes.sim_node',
    'retarget_node': 'hand_retarget_ros.nodes.retarget_node',
    'recorder_node': 'hand_retarget_ros.nodes.recorder_node',
    'skeleton_player': 'hand_retarget_ros.nodes.skeleton_player',
    'camera_node': 'hand_pose_estimator.nodes.camera_node',
    'hpe_node': 'hand_pose_estimator.nodes.hpe_node',
}
NODES = tuple(NODE_MODULES)
#: the nodes that feed the graph; their exit code 0 is the normal end of a finite stream
STREAM_NODES = ('skeleton_player', 'camera_node')
#: stop order: the stream first, the recorder after everything it records but the sim's last poses
STOP_ORDER = ('skeleton_player', 'camera_node', 'hpe_node', 'retarget_node', 'recorder_node', 'sim_node')
#: --source: camera_node's sources, and the skeleton player
SOURCES = ('synthetic', 'file', 'realsense', 'skeleton')
#: a child's exit code after a clean stop: 0, or killed by the very SIGINT it was sent (a node that was
#: already on its way out, e.g. the player at the end of its bag, has no handler left)
CLEAN_EXIT = (0, -signal.SIGINT, None)
RECORDED = ('/hand_pose/skeleton', '/hand_model/actions', '/hand_model/joint_states', '/hand_model/keypoints',
            '/object/pose', '/hand_model/contact_distances')
GT_TOPIC = '/hand_pose/skeleton_gt'
#: ground-truth frames kept for matching with the HPE's (a few seconds at 30 Hz)
GT_WINDOW = 256

# Run a node module so that it gets SIGTERM when the launcher goes away (PR_SET_PDEATHSIG = 1); set in
# the child itself, not with preexec_fn (unsafe once DDS threads run in the launcher).
_CHILD = (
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


class TeleopError(Exception):
    """The graph could not be started or a node failed; the message says which and why."""


def config_dir() -> Path:
    """The package's config/: the ament share (installed or linked by the Makefile), else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        d = Path(get_package_share_directory('hand_retarget_ros')) / 'config'
        if (d / 'sim_node.yaml').is_file():
            return d
    except Exception:  # noqa: BLE001 - no ament index: fall back to the checkout
        pass
    return Path(__file__).resolve().parents[2] / 'config'


def ros_env(domain_id: int | None = None, cfg: Path | None = None, base: dict[str, str] | None = None
            ) -> dict[str, str]:
    """Environment of the children: loopback discovery, a domain id, the Fast DDS profile, the ament prefix."""
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    cfg = cfg or config_dir()
    profile = cfg / 'fastdds_profile.xml'
    if profile.is_file() and not env.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


def pick_domain_id() -> int:
    """``$ROS_DOMAIN_ID`` if set, else a random id in [10, 100] (so parallel runs do not meet)."""
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if env:
        return int(env)
    return random.randint(10, 100)


def _param_arg(name: str, value: Any) -> list[str]:
    """``-p name:=value`` with the value as a YAML (JSON) scalar or list: a string is always quoted, so
    a JSON text or a number-like name stays a string."""
    if isinstance(value, float) and not np.isfinite(value):
        text = '.nan' if np.isnan(value) else ('.inf' if value > 0 else '-.inf')
    else:
        text = json.dumps(value)
    return ['-p', f'{name}:={text}']


def node_command(node: str, cfg: Path, params: dict[str, Any] | None = None) -> list[str]:
    """``python -m <package>.nodes.<node> --ros-args --params-file <cfg>/<node>.yaml -p k:=v ...``."""
    cmd = [sys.executable, '-m', NODE_MODULES[node], '--ros-args', '--params-file',
           str(cfg / f'{node}.yaml')]
    for k, v in (params or {}).items():
        cmd += _param_arg(k, v)
    return cmd


# --------------------------------------------------------------------------------------------
# processes
# --------------------------------------------------------------------------------------------


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path
    started: float

    def tail(self, n: int = 15) -> str:
        try:
            lines = self.log.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(f'    {line}' for line in lines[-n:])


class Processes:
    """The graph's node processes: start, watch, stop in order."""

    def __init__(self, cfg: Path, env: dict[str, str], log_dir: Path) -> None:
        self.cfg, self.env, self.log_dir = cfg, env, log_dir
        self.children: dict[str, Child] = {}

    def start(self, node: str, params: dict[str, Any] | None = None) -> Child:
        cmd = node_command(node, self.cfg, params)
        wrapped = [cmd[0], '-c', _CHILD, str(os.getpid()), cmd[2], *cmd[3:]]
        log = self.log_dir / f'{node}.log'
        with log.open('w') as f:
            # own session: a terminal's Ctrl-C reaches the launcher only; cwd = the log dir (MUJOCO_LOG.TXT)
            proc = subprocess.Popen(wrapped, env=self.env, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                    start_new_session=True, cwd=self.log_dir)
        child = Child(node, proc, log, time.monotonic())
        self.children[node] = child
        return child

    def failed(self) -> Child | None:
        """A child that exited on its own (the normal end of a finite stream excepted)."""
        for c in self.children.values():
            rc = c.proc.poll()
            if rc is not None and not (c.name in STREAM_NODES and rc == 0):
                return c
        return None

    def stop(self, names: tuple[str, ...] | None = None, timeout: float = 8.0) -> dict[str, int | None]:
        """SIGINT each (in ``STOP_ORDER``), wait ``timeout``, then SIGTERM, then SIGKILL; exit codes."""
        order = [n for n in (names or STOP_ORDER) if n in self.children]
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


# --------------------------------------------------------------------------------------------
# monitor
# --------------------------------------------------------------------------------------------


@dataclass
class LiveStats:
    """What the monitor saw (all episodes of the run)."""

    actions: int = 0
    action_names: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    latency_t: list[float] = field(default_factory=list)  # monotonic receipt time of each latency sample
    frame_latencies_ms: list[float] = field(default_factory=list)  # first actions of each skeleton stamp only
    loop_rates: list[float] = field(default_factory=list)
    object_z: list[float] = field(default_factory=list)  # one per contact message (current episode)
    contact: list[np.ndarray] = field(default_factory=list)
    contact_t: list[float] = field(default_factory=list)  # monotonic receipt time of each contact sample
    last_skeleton_t: float | None = None
    rest_z: float | None = None
    episode: int | None = None
    first_action_t: float | None = None
    skeletons: int = 0
    first_skeleton_t: float | None = None  # --duration counts from here
    last_action_t: float | None = None
    hpe_errors_mm: list[np.ndarray] = field(default_factory=list)  # (21,) per HPE frame matched to its truth
    gt_frames: int = 0  # ground-truth frames seen (the HPE's frames to answer)
    first_gt_t: float | None = None  # monotonic receipt times of the first and the last ground truth
    last_gt_t: float | None = None
    no_hand: int = 0  # ground-truth frames the HPE answered with "no hand"
    hpe_ms: list[float] = field(default_factory=list)  # hpe_node's /diagnostics total_ms (mean per period)


class Monitor:
    """The launcher's own rclpy node: graph checks for start-up and the live status line."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node('teleop_monitor', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.stats = LiveStats()
        self._action_times: deque[float] = deque()
        self._recent_latency: deque[tuple[float, float]] = deque()
        self.loop_rate = float('nan')
        self.rtf = float('nan')
        self.recorder: dict[str, str] | None = None  # the recorder's latest /diagnostics values
        self._z: float | None = None
        self._last_stamp = -1
        self._gt: dict[int, np.ndarray] = {}  # unmatched ground truth by stamp (insertion order = age)
        self._est: dict[int, np.ndarray] = {}  # unmatched HPE skeletons by stamp
        self.hpe_ms = float('nan')
        self._need_rest = True
        self._thread: threading.Thread | None = None
        self._subscribe()

    def _subscribe(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray, PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, Int32

        from .nodes import LATCHED_QOS

        n = self.node
        n.create_subscription(JointState, '/hand_model/actions', self._on_actions, 50)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 20)
        n.create_subscription(PoseStamped, '/object/pose', self._on_pose, 20)
        n.create_subscription(Float64MultiArray, '/hand_model/contact_distances', self._on_contact, 20)
        n.create_subscription(Int32, '/sim/episode', self._on_episode, LATCHED_QOS)
        n.create_subscription(PoseArray, '/hand_pose/skeleton', self._on_skeleton, 50)
        n.create_subscription(PoseArray, GT_TOPIC, self._on_gt, 50)

    def _on_skeleton(self, msg: Any) -> None:
        from .ros_conv import pose_array_to_points, stamp_to_ns

        pts = pose_array_to_points(msg)
        with self.lock:
            self.stats.skeletons += 1
            self.stats.last_skeleton_t = time.monotonic()
            if self.stats.first_skeleton_t is None:
                self.stats.first_skeleton_t = self.stats.last_skeleton_t
            self._match(stamp_to_ns(msg.header.stamp), est=pts)

    def _on_gt(self, msg: Any) -> None:
        from .ros_conv import pose_array_to_points, stamp_to_ns

        pts = pose_array_to_points(msg)
        if len(pts) == 21:
            with self.lock:
                s = self.stats
                s.gt_frames += 1
                s.last_gt_t = time.monotonic()
                s.first_gt_t = s.first_gt_t or s.last_gt_t
                self._match(stamp_to_ns(msg.header.stamp), gt=pts)

    def _match(self, stamp: int, est: np.ndarray | None = None, gt: np.ndarray | None = None) -> None:
        """Pair an HPE skeleton with the ground truth of the same image stamp (either may come first; the
        one that waits is kept, the oldest forgotten beyond GT_WINDOW)."""
        est = self._est.pop(stamp, None) if est is None else est
        gt = self._gt.pop(stamp, None) if gt is None else gt
        if est is None or gt is None:
            waiting, value = (self._gt, gt) if est is None else (self._est, est)
            waiting[stamp] = value
            while len(waiting) > GT_WINDOW:
                waiting.pop(next(iter(waiting)))
        elif len(est) == 21:
            self.stats.hpe_errors_mm.append(joint_errors(est, gt))
        else:
            self.stats.no_hand += 1

    # callbacks (executor thread)
    def _on_actions(self, msg: Any) -> None:
        now_ns = time.time_ns()
        t = time.monotonic()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            s = self.stats
            s.actions += 1
            s.action_names = len(msg.name)
            s.first_action_t = s.first_action_t or t
            s.last_action_t = t
            self._action_times.append(t)
            if stamp > 0:
                lat = (now_ns - stamp) * 1e-6
                s.latencies_ms.append(lat)
                s.latency_t.append(t)
                self._recent_latency.append((t, lat))
                if stamp != self._last_stamp:  # the first actions computed from this skeleton frame
                    s.frame_latencies_ms.append(lat)
                    self._last_stamp = stamp

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            try:
                if st.name == 'retarget_node' and 'loop_rate_hz' in values:
                    rate = float(values['loop_rate_hz'])
                    with self.lock:
                        self.loop_rate = rate
                        if self.stats.actions:
                            self.stats.loop_rates.append(rate)
                elif st.name == 'hpe_node' and 'total_ms' in values:
                    ms = float(values['total_ms'])
                    with self.lock:
                        self.hpe_ms = ms
                        if np.isfinite(ms):
                            self.stats.hpe_ms.append(ms)
                elif st.name == 'sim_node' and 'rtf' in values:
                    self.rtf = float(values['rtf'])
                elif st.name == 'recorder_node':
                    with self.lock:
                        self.recorder = values
            except ValueError:
                continue

    def _on_pose(self, msg: Any) -> None:
        z = float(msg.pose.position.z)
        with self.lock:
            self._z = z
            if self._need_rest:
                self.stats.rest_z = z
                self._need_rest = False

    def _on_contact(self, msg: Any) -> None:
        d = np.asarray(msg.data, dtype=np.float64)
        with self.lock:
            if self._z is not None and d.size == 6:
                self.stats.object_z.append(self._z)
                self.stats.contact.append(d)
                self.stats.contact_t.append(time.monotonic())

    def _on_episode(self, msg: Any) -> None:
        with self.lock:
            if self.stats.episode is not None and msg.data != self.stats.episode:
                self.stats.object_z.clear()  # live metrics are per episode, like the recorder's bags
                self.stats.contact.clear()
                self.stats.contact_t.clear()
                self._need_rest = True
            self.stats.episode = int(msg.data)

    # graph queries (any thread)
    def node_names(self) -> set[str]:
        return set(self.node.get_node_names())

    def subscribers_of(self, topic: str) -> set[str]:
        return {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (rem := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(rem, 0.05))

    def start_thread(self) -> None:
        def spin() -> None:
            try:
                self.executor.spin()
            except Exception:  # noqa: BLE001 - shutdown
                pass

        self._thread = threading.Thread(target=spin, name='teleop-monitor', daemon=True)
        self._thread.start()

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # status
    def status_line(self, elapsed: float) -> str:
        from .metrics import MetricsConfig

        cfg = MetricsConfig()
        now = time.monotonic()
        with self.lock:
            while self._action_times and now - self._action_times[0] > 1.0:
                self._action_times.popleft()
            while self._recent_latency and now - self._recent_latency[0][0] > 2.0:
                self._recent_latency.popleft()
            rate = len(self._action_times)
            lat = float(np.median([x for _, x in self._recent_latency])) if self._recent_latency else float('nan')
            s = self.stats
            dz = (s.object_z[-1] - s.rest_z) if s.object_z and s.rest_z is not None else float('nan')
            c = s.contact[-1] if s.contact else None
            loop, names, ep = self.loop_rate, s.action_names, s.episode
            rec = self.recorder
            recent = s.hpe_errors_mm[-30:]
            hpe_err = float(np.mean(recent)) if recent else None
            hpe_ms = self.hpe_ms
        if c is None or not np.isfinite(dz):
            state = '-'
        else:
            touching = int((c < cfg.touch).sum())
            if dz > cfg.lifted and c[0] < cfg.palm_max and touching:
                state = 'LIFTING'
            elif touching >= cfg.interest_points:
                state = 'grasp'
            elif touching:
                state = 'touch'
            else:
                state = 'free'
        line = f'[{elapsed:5.1f} s] '
        if np.isfinite(hpe_ms):
            line += f'HPE {hpe_ms:4.1f} ms' + (f' err {hpe_err:5.1f} mm' if hpe_err is not None else '') + ' | '
        line += (f'actions {rate:3d} Hz ({names} names) | PSO loop {loop:5.1f} Hz | '
                 f'latency p50 {lat:6.1f} ms | object {dz * 100:+6.1f} cm {state:<7s} | episode {ep}')
        if rec is not None:
            line += (f" | rec {rec.get('messages', '?')} msgs" if rec.get('recording') == 'true' else ' | rec off')
            if float(rec.get('max_lag_ms', 0) or 0) > 250:
                line += f" (lag {float(rec['max_lag_ms']):.0f} ms)"
        return line

    def live_metrics(self) -> dict[str, Any]:
        from .metrics import episode_metrics, scored_frames

        with self.lock:
            s = self.stats
            lat = np.asarray(s.latencies_ms)
            # steady state: without the first second of the stream (cold-start IK, DDS warm-up)
            steady = lat[np.asarray(s.latency_t) >= s.latency_t[0] + 1.0] if lat.size else lat
            span = (s.last_action_t - s.first_action_t) if s.actions > 1 else 0.0
            out: dict[str, Any] = {
                'actions': s.actions,
                'action_names': s.action_names,
                'actions_rate_hz': (s.actions - 1) / span if span > 0 else 0.0,
                'latency_p50_ms': float(np.percentile(lat, 50)) if lat.size else None,
                'latency_p95_ms': float(np.percentile(lat, 95)) if lat.size else None,
                'steady_latency_p50_ms': float(np.percentile(steady, 50)) if steady.size else None,
                'steady_latency_p95_ms': float(np.percentile(steady, 95)) if steady.size else None,
                # a new skeleton frame -> its first actions (the PSO timer republishes the latest target
                # between frames, so the all-actions numbers include the age of the frame)
                'frame_latency_p50_ms': float(np.percentile(s.frame_latencies_ms, 50)) if s.frame_latencies_ms
                else None,
                'frame_latency_p95_ms': float(np.percentile(s.frame_latencies_ms, 95)) if s.frame_latencies_ms
                else None,
                'frames_with_actions': len(s.frame_latencies_ms),
                'pso_loop_hz_median': float(np.median(s.loop_rates)) if s.loop_rates else None,
                'episode': s.episode,
                'skeletons': s.skeletons,
            }
            if s.gt_frames:
                # the HPE against the camera's ground truth, by image stamp, over the frames it answered (a
                # "no hand" answer counts as undetected); "unanswered" frames were dropped by its
                # newest-image-only queue while it was busy
                err = np.asarray(s.hpe_errors_mm).reshape(-1, 21)
                out['hpe'] = summarize(err, len(err) + s.no_hand)
                out['hpe'].update(camera_frames=s.gt_frames, unanswered=s.gt_frames - len(err) - s.no_hand)
                span = s.last_gt_t - s.first_gt_t
                if span > 0:
                    out['camera_rate_hz'] = (s.gt_frames - 1) / span
                    out['hpe_rate_hz'] = (len(err) + s.no_hand - 1) / span
            if s.hpe_ms:
                out['hpe_ms_mean'] = float(np.mean(s.hpe_ms))
            # scored like the recorder's episodes: not the hand relaxing once the stream has stopped
            n = scored_frames(s.contact_t, s.last_skeleton_t)
            if n and s.rest_z is not None:
                m = episode_metrics(np.asarray(s.object_z[:n]), s.rest_z, np.vstack(s.contact[:n]))
                out.update({k: m[k] for k in ('lifting_ratio', 'success', 'max_lift', 'interest_frames')})
                out['unscored_tail_frames'] = len(s.contact) - n
        return out


# --------------------------------------------------------------------------------------------
# the launcher
# --------------------------------------------------------------------------------------------


@dataclass
class TeleopOptions:
    source: str | None = None  # one of SOURCES; None = 'skeleton' with a bag, else 'synthetic'
    bag: str | None = None  # skeleton bag to play; None = synthesise one
    input: str | None = None  # source 'file': a PNG folder or a bag with depth images
    record_depth: bool = False  # the recorder also records the depth image and camera_info
    duration: float | None = None  # s of streaming; None = until the player ends
    record: bool = False
    method: str | None = None
    eval_mode: str | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)  # node -> overrides
    seed: int = 0
    object: str | None = None  # synth / scene object shape; None = the scene's
    noise: str = 'hpe'  # skeleton: the skeleton noise model; synthetic: 'none' = a clean depth image
    rate: float | None = None  # stream rate in Hz; None = 60 (skeleton) or camera_node.yaml's (camera)
    output_dir: str = 'bags'
    domain_id: int | None = None
    log_dir: str | None = None
    status: str = 'auto'  # auto | line | lines | off
    startup_timeout: float = 60.0
    grace_s: float = 1.0  # after the player ends, before stopping


class Teleop:
    """Start the graph, stream, stop; ``run()`` returns the summary dict (see :func:`run_teleop`)."""

    def __init__(self, opts: TeleopOptions) -> None:
        self.opts = opts
        self.source = opts.source or ('skeleton' if opts.bag else 'synthetic')
        if self.source not in SOURCES:
            raise TeleopError(f'source must be one of {", ".join(SOURCES)}, got {self.source!r}')
        if opts.bag and self.source != 'skeleton':
            raise TeleopError(f'--bag plays a skeleton bag (source skeleton), not with source {self.source}')
        if (self.source == 'file') != bool(opts.input):
            raise TeleopError('source file needs --input (a PNG folder or a bag of depth images)'
                              if self.source == 'file' else '--input is for source file')
        #: the node that feeds the graph
        self.stream = 'skeleton_player' if self.source == 'skeleton' else 'camera_node'
        self.cfg = config_dir()
        self.domain_id = opts.domain_id if opts.domain_id is not None else pick_domain_id()
        self._tmp = tempfile.TemporaryDirectory(prefix='hand_retarget_teleop_')
        self.tmp = Path(self._tmp.name)
        self.log_dir = Path(opts.log_dir) if opts.log_dir else self.tmp / 'logs'
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.output_dir = Path(opts.output_dir).resolve()
        self.env = ros_env(self.domain_id, self.cfg)
        # the monitor runs in this process: same discovery range and (read once per process) DDS profile
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        for key in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'AMENT_PREFIX_PATH'):
            if key in self.env:
                os.environ.setdefault(key, self.env[key])
        self.procs = Processes(self.cfg, self.env, self.log_dir)
        self.monitor: Monitor | None = None
        self.scene_yaml: str | None = None
        self.bag: str | None = opts.bag
        self._stop = threading.Event()
        self.stop_reason = ''
        self.exit_codes: dict[str, int | None] = {}

    def request_stop(self, reason: str = 'Ctrl-C') -> None:
        self.stop_reason = self.stop_reason or reason
        self._stop.set()

    # -- set-up ------------------------------------------------------------------------------

    def _scene(self) -> None:
        """A scene YAML with ``--object`` (written to the temp dir) for the sim and retarget nodes."""
        if self.opts.object is None:
            return
        import yaml

        from hand_pose_estimator.synth_bag import scene_for_object

        from .hand_model import find_config
        from .scene import SceneConfig

        with open(find_config('scene.yaml')) as f:
            d = yaml.safe_load(f) or {}
        scene = SceneConfig.from_dict(d.get('scene', {}))
        if scene.object.shape == self.opts.object:
            return
        d['scene'] = scene_for_object(scene, self.opts.object).to_dict()
        path = self.tmp / 'scene.yaml'
        path.write_text(yaml.safe_dump(d, sort_keys=False))
        self.scene_yaml = str(path)

    def _synth(self) -> None:
        """The synthetic operator's bag (``hand-retarget synth`` with the chosen noise model)."""
        from hand_pose_estimator.noise import HPENoise
        from hand_pose_estimator.synth_bag import scene_for_object, synthesize, write_synth_bag
        from hand_pose_estimator.synthetic_operator import OperatorConfig

        from .cli import DEFAULT_HAND, _load_scene

        scene, camera, frame_id = _load_scene(self.scene_yaml or 'scene.yaml')
        if self.opts.object is not None:
            scene = scene_for_object(scene, self.opts.object)
        res = synthesize(DEFAULT_HAND, scene, OperatorConfig(seed=self.opts.seed, rate_hz=self.opts.rate or 60.0),
                         HPENoise.preset(self.opts.noise), camera)
        path = self.tmp / f'operator_seed{self.opts.seed}.mcap'
        write_synth_bag(path, res, camera, frame_id)
        self.bag = str(path)

    def _node_params(self, node: str) -> dict[str, Any]:
        p: dict[str, Any] = {}
        o = self.opts
        if node in ('sim_node', 'retarget_node', 'camera_node') and self.scene_yaml:
            p['scene_yaml'] = self.scene_yaml
        if node == 'retarget_node':
            if self.opts.method:
                p['method'] = self.opts.method
            if self.opts.eval_mode:
                p['eval_mode'] = self.opts.eval_mode
        if node == 'recorder_node':
            p['output_dir'] = str(self.output_dir)
            rate = f'{o.rate:g} Hz' if o.rate else 'default rate'
            info = {'source': self.source,
                    'operator': f'bag {o.bag}' if o.bag else f'input {o.input}' if o.input
                    else 'realsense' if self.source == 'realsense' else f'synthetic seed {o.seed} noise {o.noise} {rate}'}
            if o.object:
                info['object'] = o.object
            p['episode_info'] = json.dumps(info)
            if self.source == 'synthetic':
                p['topics'] = list(RECORDED) + [GT_TOPIC]
            if o.record_depth:
                p['record_depth'] = True
        if node == 'skeleton_player':
            p['bag'] = str(self.bag)
        if node == 'camera_node':
            p['source'] = self.source
            if o.rate:
                p['rate_hz'] = float(o.rate)
            if self.source == 'synthetic':
                p['seed'] = int(o.seed)
                if o.noise == 'none':
                    p['noise_scale'] = 0.0
            if self.source == 'file':
                p['input_path'] = str(Path(o.input).resolve())  # the nodes run in the log directory
        p.update(self.opts.params.get(node, {}))
        return p

    def _wait_ready(self, record: bool) -> None:
        """Until the nodes exist and are wired: sim <- actions, retarget <- skeleton, recorder <- all, and the
        HPE <- depth when a camera feeds the graph."""
        assert self.monitor is not None
        t0 = time.monotonic()
        camera = self.stream == 'camera_node'
        want_nodes = {'sim_node', 'retarget_node'} | ({'recorder_node'} if record else set()) \
            | ({'hpe_node'} if camera else set())
        recorded = list(RECORDED) + ([GT_TOPIC] if self.source == 'synthetic' else [])
        while True:
            self._check_children()
            if self._stop.is_set():
                raise KeyboardInterrupt
            m = self.monitor
            ok = want_nodes <= m.node_names()
            ok = ok and 'sim_node' in m.subscribers_of('/hand_model/actions')
            ok = ok and 'retarget_node' in m.subscribers_of('/hand_pose/skeleton')
            if ok and camera:
                ok = 'hpe_node' in m.subscribers_of('/camera/depth/image_raw')
            if ok and record:
                ok = all('recorder_node' in m.subscribers_of(t) for t in recorded)
            if ok:
                return
            if time.monotonic() - t0 > self.opts.startup_timeout:
                missing = sorted(want_nodes - m.node_names())
                raise TeleopError(f'the graph did not come up within {self.opts.startup_timeout:g} s'
                                  + (f' (missing nodes: {", ".join(missing)})' if missing else ' (not connected)')
                                  + f'; logs in {self.log_dir}')
            m.spin_for(0.1)

    def _check_children(self) -> None:
        c = self.procs.failed()
        if c is not None:
            raise TeleopError(f'{c.name} exited with code {c.proc.returncode}; the end of {c.log}:\n{c.tail()}')

    # -- run ---------------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        o = self.opts
        before = set(self.output_dir.iterdir()) if self.output_dir.is_dir() else set()
        t_start = time.monotonic()
        error: str | None = None
        try:
            self._scene()
            if self.source != 'skeleton':
                if self.source == 'file' and not Path(o.input).exists():
                    raise TeleopError(f'{o.input}: no such file or folder')
            elif self.bag is None:
                self._synth()
            elif not Path(self.bag).exists():
                raise TeleopError(f'{self.bag}: no such bag')
            else:
                self.bag = str(Path(self.bag).resolve())  # the nodes run in the log directory
            self.monitor = Monitor(self.domain_id)
            self.procs.start('sim_node', self._node_params('sim_node'))
            if o.record:
                self.procs.start('recorder_node', self._node_params('recorder_node'))
            self.procs.start('retarget_node', self._node_params('retarget_node'))
            if self.stream == 'camera_node':
                self.procs.start('hpe_node', self._node_params('hpe_node'))
            self._wait_ready(o.record)
            self.procs.start(self.stream, self._node_params(self.stream))
            self.monitor.start_thread()
            self._stream()
        except KeyboardInterrupt:
            self.stop_reason = self.stop_reason or 'Ctrl-C'
        except TeleopError as e:
            error = str(e)
        finally:
            self._end_status()
            self.exit_codes = self.procs.stop()
            live = self.monitor.live_metrics() if self.monitor else {}
            if self.monitor is not None:
                self.monitor.close()
        after = set(self.output_dir.iterdir()) if self.output_dir.is_dir() else set()
        bags = sorted(p for p in after - before if p.is_dir())
        return {
            'error': error,
            'stop_reason': self.stop_reason,
            'domain_id': self.domain_id,
            'source': self.source,
            'input_bag': self.bag if o.bag else None,
            'input': o.input,
            'synthetic': self.source in ('synthetic', 'skeleton') and o.bag is None,
            'wall_s': time.monotonic() - t_start,
            'exit_codes': self.exit_codes,
            'logs': str(self.log_dir),
            'live': live,
            'bags': [str(b) for b in bags],
        }

    def _stream(self) -> None:
        assert self.monitor is not None
        o = self.opts
        tty = sys.stdout.isatty()
        mode = o.status if o.status != 'auto' else ('line' if tty else 'lines')
        t0 = time.monotonic()
        last_line = 0.0
        player_done: float | None = None
        self._line_len = 0
        while not self._stop.wait(0.1):
            now = time.monotonic()
            self._check_children()
            player = self.procs.children[self.stream].proc
            if player.poll() is not None and player_done is None:
                player_done = now
            if player_done is not None and now - player_done >= o.grace_s:
                self.stop_reason = 'end of the bag' if self.stream == 'skeleton_player' else 'end of the camera stream'
                break
            if o.duration is not None:
                with self.monitor.lock:
                    first = self.monitor.stats.first_skeleton_t
                # the duration counts from the first skeleton (the player's start-up is not part of it)
                if (first is not None and now - first >= o.duration) or now - t0 >= o.duration + 20.0:
                    self.stop_reason = f'--duration {o.duration:g} s'
                    break
            if mode == 'line' and now - last_line >= 0.25:
                text = self.monitor.status_line(now - t0)
                sys.stdout.write('\r' + text.ljust(self._line_len))
                sys.stdout.flush()
                self._line_len = len(text)
                last_line = now
            elif mode == 'lines' and now - last_line >= 2.0:
                print(self.monitor.status_line(now - t0), flush=True)
                last_line = now
        if self._stop.is_set():
            self.stop_reason = self.stop_reason or 'Ctrl-C'

    def _end_status(self) -> None:
        if getattr(self, '_line_len', 0):
            sys.stdout.write('\n')
            sys.stdout.flush()
            self._line_len = 0

    def close(self) -> None:
        self._tmp.cleanup()


def run_live(opts: TeleopOptions) -> dict[str, Any]:
    """One run of the graph (start, stream, stop, clean up); the monitor's live metrics
    (:meth:`Monitor.live_metrics`) plus ``load`` (the 1-min load average at the end). Raises
    :class:`TeleopError` when the run failed. For benchmarks: no status line unless ``opts.status`` asks."""
    tele = Teleop(opts)
    try:
        summary = tele.run()
    finally:
        tele.close()
    if summary['error']:
        raise TeleopError(summary['error'])
    return {**summary['live'], 'load': os.getloadavg()[0]}


# --------------------------------------------------------------------------------------------
# analysis of the recorded bags, CLI
# --------------------------------------------------------------------------------------------


def live_retarget_config(overrides: dict[str, Any] | None = None, cfg: Path | None = None) -> Any:
    """The RetargetConfig the live retarget node runs: config/retarget_node.yaml plus ``overrides``,
    through the node's own ``retarget_config`` (so an offline replay optimises exactly the same way)."""
    import yaml

    from .nodes.retarget_node import retarget_config

    path = (cfg or config_dir()) / 'retarget_node.yaml'
    p = dict((yaml.safe_load(path.read_text()) or {}).get('retarget_node', {}).get('ros__parameters', {}))
    p.update(overrides or {})
    return retarget_config(p)


def analyse_bag(bag: str | Path, replay: bool = False, retarget: Any = None,
                scene_yaml: str | None = None) -> dict[str, Any]:
    """Counts and the recorder's stop metadata of a recorded bag; with ``replay``, the offline replay's
    metrics of its skeleton stream (``hand-retarget replay``: the same bag through IK + Hybrid PSO, with
    ``retarget`` (a RetargetConfig; default: :func:`live_retarget_config`))."""
    from .bag_read import describe_bag
    from .episode_metadata import read_episode_metadata

    summary = describe_bag(bag)
    metas = read_episode_metadata(bag)
    stop = next((m for m in reversed(metas) if m.get('phase') in ('stop', 'recovered')), None)
    out: dict[str, Any] = {'bag': str(bag), 'counts': summary.counts,
                           'duration_s': ((summary.end_ns or 0) - (summary.start_ns or 0)) * 1e-9,
                           'episode': stop.get('episode') if stop else None,
                           'live': stop.get('metrics') if stop else None}
    if summary.counts.get(GT_TOPIC) and summary.counts.get('/hand_pose/skeleton'):
        from .bag_read import read_skeleton_bag

        est = {f.stamp_ns: f.joints if f.joints is not None else np.empty((0, 3)) for f in read_skeleton_bag(bag).frames}
        gt = {f.stamp_ns: f.joints for f in read_skeleton_bag(bag, GT_TOPIC).frames if f.joints is not None}
        err, answered = match_by_stamp(est, gt)
        out['hpe'] = summarize(err, answered)
        out['hpe'].update(camera_frames=len(gt), unanswered=len(gt) - answered)
    if replay and summary.counts.get('/hand_pose/skeleton'):
        from .cli import _load_scene
        from .replay import ReplayOptions, replay_bag

        scene, camera, _ = _load_scene(scene_yaml or 'scene.yaml')
        opts = ReplayOptions(scene=scene, camera=camera, retarget=retarget or live_retarget_config(), progress=False)
        m = replay_bag(bag, None, opts).metrics
        out['replay'] = {k: m[k] for k in ('frames', 'lifting_ratio', 'success', 'max_lift', 'interest_frames', 'fps',
                                           'method', 'eval')}
    return out


def _parse_param(text: str) -> tuple[str, str, Any]:
    """``NODE:NAME:=VALUE`` (VALUE as YAML) -> (node, name, value)."""
    import yaml

    try:
        target, value = text.split(':=', 1)
        node, name = target.split(':', 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected NODE:NAME:=VALUE, got {text!r}') from None
    if node not in NODES:
        raise argparse.ArgumentTypeError(f'unknown node {node!r} (one of {", ".join(NODES)})')
    return node, name, yaml.safe_load(value) if value else ''


def add_teleop_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--source', choices=SOURCES, default=None,
                   help='what feeds the graph: synthetic = camera_node rendering the synthetic operator as a depth '
                        'camera sees it, then hpe_node (the default; the camera also publishes the ground truth and '
                        'the HPE error is reported); file = camera_node playing --input, then hpe_node; realsense = '
                        'a RealSense, then hpe_node; skeleton = skeleton_player playing --bag or a synthesised '
                        'skeleton bag (no camera, no HPE; implied by --bag)')
    p.add_argument('--bag', default=None, help='skeleton bag to play (source skeleton; default: synthesise an '
                   'operator with the --noise model into a temporary directory)')
    p.add_argument('--input', default=None, metavar='PATH',
                   help='source file: a folder of 16-bit PNG depth frames (+ intrinsics.yaml) or a bag with '
                        '/camera/depth/image_raw')
    p.add_argument('--duration', type=float, default=None,
                   help='stop S seconds after the first skeleton frame (default: at the end of the bag, or Ctrl-C)')
    p.add_argument('--record', action='store_true', help='run recorder_node: one bag per episode under --output-dir')
    p.add_argument('--record-depth', action='store_true',
                   help='the recorder also records /camera/depth/image_raw and camera_info (large bags)')
    p.add_argument('--method', choices=['ik', 'pso', 'hybrid'], default=None,
                   help="retarget method (default: config/retarget_node.yaml's)")
    p.add_argument('--eval', choices=['kinematic', 'physics'], default=None, dest='eval_mode',
                   help="PSO particle evaluation (default: config/retarget_node.yaml's)")
    p.add_argument('--param', action='append', type=_parse_param, default=[], metavar='NODE:NAME:=VALUE',
                   help='a parameter override, e.g. retarget_node:swarm:=10 (repeatable)')
    p.add_argument('--seed', type=int, default=0,
                   help='synthetic operator seed: object placement, motion and (source synthetic) hand shape')
    p.add_argument('--object', choices=['sphere', 'cylinder', 'box'], default=None,
                   help="object (synthetic operator and sim; default: the scene's)")
    p.add_argument('--noise', choices=['none', 'hpe'], default='hpe',
                   help='source skeleton: noise model on the synthetic skeleton (hpe: ~17 mm, DESIGN §4); source '
                        'synthetic: none = a clean depth image, hpe = the depth sensor noise model')
    p.add_argument('--rate', type=float, default=None,
                   help="stream rate in Hz (default: 60 for the skeleton source, camera_node.yaml's 30 for a camera)")
    p.add_argument('--output-dir', default='bags', help='where the recorder writes its bags (default bags/)')
    p.add_argument('--replay', action='store_true',
                   help='at the end, also replay each recorded bag offline and print its metrics')
    p.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or random)')
    p.add_argument('--log-dir', default=None, help="the nodes' logs (default: a temporary directory, kept on error)")
    p.add_argument('--status', choices=['auto', 'line', 'lines', 'off'], default='auto',
                   help='live status: line = one carriage-return-updated line, lines = a line every 2 s '
                        '(auto: line on a terminal)')
    p.add_argument('--startup-timeout', type=float, default=60.0, help='s to wait for the nodes to connect')
    p.add_argument('--json', action='store_true', help='print the summary as one JSON object on the last line')


def hpe_line(h: dict[str, Any], ms: float | None = None) -> str:
    """One line of an HPE accuracy summary (hand_pose_estimator.accuracy.summarize)."""
    if not h.get('detected'):
        return f'no hand found in {h["frames"]} frames'
    fingers = ', '.join(f'{k} {v:.1f}' for k, v in h['per_finger_mm'].items())
    skipped = (f' ({h["unanswered"]} of {h["camera_frames"]} camera frames dropped while the HPE was busy)'
               if h.get('unanswered') else '')
    return (f'mean joint error {h["mean_mm"]:.1f} mm (median {h["median_mm"]:.1f}; {fingers}), hand found in '
            f'{h["detected"]}/{h["frames"]} frames{skipped}; max error < 20 mm in {100 * h["frac_max_below_20mm"]:.0f} %, '
            f'< 40 mm in {100 * h["frac_max_below_40mm"]:.0f} %' + (f'; {ms:.1f} ms/frame' if ms else ''))


def run_teleop(a: argparse.Namespace) -> int:
    params: dict[str, dict[str, Any]] = {}
    for node, name, value in a.param:
        params.setdefault(node, {})[name] = value
    opts = TeleopOptions(source=a.source, bag=a.bag, input=a.input, record_depth=a.record_depth, duration=a.duration, record=a.record, method=a.method, eval_mode=a.eval_mode,
                         params=params, seed=a.seed, object=a.object, noise=a.noise, rate=a.rate,
                         output_dir=a.output_dir, domain_id=a.domain_id, log_dir=a.log_dir, status=a.status,
                         startup_timeout=a.startup_timeout)
    try:
        tele = Teleop(opts)
    except TeleopError as e:
        print(f'hand-retarget teleop: error: {e}', file=sys.stderr)
        return 2
    previous = {sig: signal.signal(sig, lambda *_, why=why: tele.request_stop(why))
                for sig, why in ((signal.SIGINT, 'Ctrl-C'), (signal.SIGTERM, 'SIGTERM'))}
    summary: dict[str, Any] = {}
    print(f'teleop: source {tele.source}, ROS_DOMAIN_ID={tele.domain_id}, config {tele.cfg}, logs {tele.log_dir}'
          f'{", recording into " + str(tele.output_dir) if opts.record else ""}', flush=True)
    try:
        summary = tele.run()
        for s, h in previous.items():
            signal.signal(s, h)
        codes = summary['exit_codes']
        print(f'stopped ({summary["stop_reason"] or "error"}) after {summary["wall_s"]:.1f} s; exit codes '
              + ', '.join(f'{k} {v}' for k, v in codes.items()))
        live = summary['live']
        if live.get('hpe'):
            print('HPE (live, vs ' + GT_TOPIC + '): ' + hpe_line(live['hpe'], live.get('hpe_ms_mean')))
            if live.get('camera_rate_hz'):
                print(f'camera {live["hpe"]["camera_frames"]} frames at {live["camera_rate_hz"]:.1f} Hz, HPE answered '
                      f'{live["hpe"]["frames"]} at {live["hpe_rate_hz"]:.1f} Hz')
        if live:
            lat = live.get('latency_p50_ms')
            print(f'live: {live["actions"]} actions ({live["action_names"]} names) at {live["actions_rate_hz"]:.1f} Hz'
                  + (f', latency of a frame\'s first actions p50 {live["frame_latency_p50_ms"]:.1f} ms / p95 '
                     f'{live["frame_latency_p95_ms"]:.1f} ms (all actions, repeats between frames included: p50 '
                     f'{lat:.1f} / p95 {live["latency_p95_ms"]:.1f} ms)' if lat is not None and
                     live.get('frame_latency_p50_ms') is not None else '')
                  + (f', PSO loop {live["pso_loop_hz_median"]:.1f} Hz' if live.get('pso_loop_hz_median') else '')
                  + (f', lifting ratio {live["lifting_ratio"]:.3f}, success {live["success"]}, max lift '
                     f'{100 * live["max_lift"]:.1f} cm' if 'lifting_ratio' in live else ''))
        summary['recorded'] = []
        if opts.record and not summary['bags']:
            print('no bag was recorded (see the recorder log)')
        rc = None
        if a.replay and summary['bags']:
            over = dict(params.get('retarget_node', {}))
            over.update({k: v for k, v in (('method', a.method), ('eval_mode', a.eval_mode)) if v})
            rc = live_retarget_config(over, tele.cfg)
        for bag in summary['bags']:
            res = analyse_bag(bag, replay=a.replay, retarget=rc, scene_yaml=tele.scene_yaml)
            summary['recorded'].append(res)
            counts = ', '.join(f'{k} {v}' for k, v in sorted(res['counts'].items()))
            print(f'bag {bag} ({res["duration_s"]:.1f} s): {counts}')
            if res.get('hpe'):
                print(f'  HPE in the bag (vs {GT_TOPIC}): {hpe_line(res["hpe"])}')
            if res['live']:
                m = res['live']
                print(f'  recorded episode {res["episode"]}: lifting ratio {m["lifting_ratio"]:.3f} '
                      f'({m["lifting_frames"]}/{m["interest_frames"]}), success {m["success"]}, max lift '
                      f'{100 * m["max_lift"]:.1f} cm')
            if 'replay' in res:
                m = res['replay']
                print(f'  offline replay ({m["method"]}/{m["eval"]}, the live node\'s parameters, {m["frames"]} frames): '
                      f'lifting ratio {m["lifting_ratio"]:.3f}, success {m["success"]}, max lift '
                      f'{100 * m["max_lift"]:.1f} cm')
        if summary['error']:
            print(f'hand-retarget teleop: error: {summary["error"]}', file=sys.stderr)
        if a.json:
            print(json.dumps(summary, default=str))
        bad = summary['error'] or any(v not in CLEAN_EXIT for v in codes.values())
        return 1 if bad else 0
    finally:
        if a.log_dir is None and not summary.get('error'):
            tele.close()  # the temporary bag and logs; kept (and named above) when something failed
