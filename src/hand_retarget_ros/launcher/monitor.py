"""The launcher's monitor: its own rclpy node in the launcher process, for the start-up graph checks, the live
status line and the run's live metrics (:class:`LiveStats`). The launcher's only rclpy code."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger

from hand_pose_estimator.accuracy import joint_errors, summarize
from hand_retarget_ros import topics
from hand_retarget_ros.episodes.metrics import MetricsConfig, episode_metrics, scored_frames
from hand_retarget_ros.launcher.graph import ACTIONS_TOPIC, GT_TOPIC, SKELETON_TOPIC
from hand_retarget_ros.ros.convert import float_array, pose_array_to_points, stamp_to_ns
from hand_retarget_ros.ros.nodes import LATCHED_QOS, make_executor

#: ground-truth frames kept for matching with the HPE's (a few seconds at 30 Hz)
GT_WINDOW = 256
#: sim frames kept for scoring a policy episode by their receipt time (over a minute at 60 Hz)
FRAME_WINDOW = 4096


@dataclass
class LiveStats:
    """What the monitor saw (all episodes of the run)."""

    actions: int = 0
    action_names: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    latency_t: list[float] = field(default_factory=list)  # monotonic receipt time of each latency sample
    frame_latencies_ms: list[float] = field(default_factory=list)  # first actions of each skeleton stamp only
    loop_rates: list[float] = field(default_factory=list)
    budget_ms: list[float] = field(default_factory=list)  # retarget_node's per-frame budget, per diagnostics message
    budget_used_p95: list[float] = field(default_factory=list)
    cut_frames: dict[str, int] = field(default_factory=dict)  # what retarget_node cut, frames summed over the run
    budget_frames: int = 0
    state_age_ms: list[float] = field(default_factory=list)  # retarget_node's state_age_ms_p50, per message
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
    policy_ms: list[float] = field(default_factory=list)  # policy_node's /diagnostics inference_ms (latest step)
    frame_latency_t: list[float] = field(default_factory=list)  # monotonic receipt time of each frame latency
    recorder_faults: list[str] = field(default_factory=list)  # the recorder's distinct disk faults, in order
    cut_short: list[str] = field(default_factory=list)  # bags the recorder reported cut short by a fault


class Monitor:
    """The launcher's own rclpy node: graph checks for start-up and the live status line."""

    def __init__(self, domain_id: int, namespace: str = "") -> None:
        """``namespace``: the graph's (``/left``; "" = the root); the monitor's relative names resolve in it."""
        self.context = rclpy.Context()
        # args=[]: not sys.argv, whose `--param node:name:=value` rcl would read as (deprecated) remap rules
        rclpy.init(args=[], context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("teleop_monitor", namespace=namespace or None, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.stats = LiveStats()
        self._action_times: deque[float] = deque()
        self._recent_latency: deque[tuple[float, float]] = deque()
        self.loop_rate = float("nan")
        self.rtf = float("nan")
        self.recorder: dict[str, str] | None = None  # the recorder's latest /diagnostics values
        self._z: float | None = None
        self._last_stamp = -1
        self._gt: dict[int, np.ndarray] = {}  # unmatched ground truth by stamp (insertion order = age)
        self._est: dict[int, np.ndarray] = {}  # unmatched HPE skeletons by stamp
        self.hpe_ms = float("nan")
        self._need_rest = True
        self._thread: threading.Thread | None = None
        # by receipt time (wall clock): what belongs to which episode; the events executor serves the topics in
        # the order their messages arrived (it passes no MessageInfo: no DDS source timestamps)
        self.frames: deque[tuple[int, float, np.ndarray]] = deque(maxlen=FRAME_WINDOW)  # (ns, object z, contact)
        self.sim_times: deque[tuple[int, float]] = deque(maxlen=FRAME_WINDOW)  # (ns, /sim/state's simulated time)
        self.episode_ns: dict[int, int] = {}  # /sim/episode value -> its receipt time
        self._pub_initial: Any = None
        self._subscribe()

    def _subscribe(self) -> None:
        n = self.node
        n.create_subscription(JointState, ACTIONS_TOPIC, self._on_actions, 50)
        # /diagnostics is absolute by ROS convention: shared by every namespace (the statuses name their node)
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 20)
        n.create_subscription(PoseStamped, topics.OBJECT_POSE, self._on_pose, 20)
        n.create_subscription(Float64MultiArray, topics.CONTACT_DISTANCES, self._on_contact, 20)
        n.create_subscription(Int32, topics.SIM_EPISODE, self._on_episode, LATCHED_QOS)
        n.create_subscription(Float64MultiArray, topics.SIM_STATE, self._on_state, 20)
        n.create_subscription(PoseArray, SKELETON_TOPIC, self._on_skeleton, 50)
        n.create_subscription(PoseArray, GT_TOPIC, self._on_gt, 50)

    def _on_skeleton(self, msg: Any) -> None:
        pts = pose_array_to_points(msg)
        with self.lock:
            self.stats.skeletons += 1
            self.stats.last_skeleton_t = time.monotonic()
            if self.stats.first_skeleton_t is None:
                self.stats.first_skeleton_t = self.stats.last_skeleton_t
            self._match(stamp_to_ns(msg.header.stamp), est=pts)

    def _on_gt(self, msg: Any) -> None:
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
                    s.frame_latency_t.append(t)
                    self._last_stamp = stamp

    def _budget(self, values: dict[str, str]) -> None:
        """retarget_node's time budget (its diagnostics keys budget_ms, budget_used_p95, cut_frames), under the lock."""
        s = self.stats
        b, u = float(values.get("budget_ms", "nan")), float(values.get("budget_used_p95", "nan"))
        if np.isfinite(b):
            s.budget_ms.append(b)
        if np.isfinite(u):
            s.budget_used_p95.append(u)
        counts, _, total = values.get("cut_frames", "").partition(" of ")
        for item in counts.split():
            what, _, n = item.partition(":")
            s.cut_frames[what] = s.cut_frames.get(what, 0) + int(n)
        s.budget_frames += int(total) if total.strip().isdigit() else 0
        age = float(values.get("state_age_ms_p50", "nan"))
        if np.isfinite(age):
            s.state_age_ms.append(age)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            try:
                if st.name == "retarget_node" and "loop_rate_hz" in values:
                    rate = float(values["loop_rate_hz"])
                    with self.lock:
                        self.loop_rate = rate
                        if self.stats.actions:
                            self.stats.loop_rates.append(rate)
                            self._budget(values)
                elif st.name == "hpe_node" and "total_ms" in values:
                    ms = float(values["total_ms"])
                    with self.lock:
                        self.hpe_ms = ms
                        if np.isfinite(ms):
                            self.stats.hpe_ms.append(ms)
                elif st.name == "policy_node" and "inference_ms" in values:
                    ms = float(values["inference_ms"])
                    with self.lock:
                        if np.isfinite(ms):
                            self.stats.policy_ms.append(ms)
                elif st.name == "sim_node" and "rtf" in values:
                    self.rtf = float(values["rtf"])
                elif st.name == "recorder_node":
                    with self.lock:
                        self.recorder = values
                        fault, cut = values.get("disk_fault", ""), values.get("last_cut_short", "")
                        if fault and (not self.stats.recorder_faults or self.stats.recorder_faults[-1] != fault):
                            self.stats.recorder_faults.append(fault)
                        if cut and cut not in self.stats.cut_short:
                            self.stats.cut_short.append(cut)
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
        ns = time.time_ns()
        d = np.asarray(msg.data, dtype=np.float64)
        with self.lock:
            if self._z is not None and d.size == 6:
                self.stats.object_z.append(self._z)
                self.stats.contact.append(d)
                self.stats.contact_t.append(time.monotonic())
                self.frames.append((ns, self._z, d))

    def _on_state(self, msg: Any) -> None:
        ns = time.time_ns()
        if len(msg.data):
            with self.lock:
                self.sim_times.append((ns, float(msg.data[0])))

    def _on_episode(self, msg: Any) -> None:
        ns = time.time_ns()
        with self.lock:
            self.episode_ns.setdefault(int(msg.data), ns)
            if self.stats.episode is not None and msg.data != self.stats.episode:
                self.stats.object_z.clear()  # live metrics are per episode, like the recorder's bags
                self.stats.contact.clear()
                self.stats.contact_t.clear()
                self._need_rest = True
            self.stats.episode = int(msg.data)

    # a policy run's episodes (any thread)
    def publish_initial_state(self, state: np.ndarray) -> None:
        """``state`` on ``/sim/initial_state`` (latched): sim_node starts a new episode from it."""
        if self._pub_initial is None:
            self._pub_initial = self.node.create_publisher(Float64MultiArray, topics.SIM_INITIAL_STATE, LATCHED_QOS)
        self._pub_initial.publish(float_array(np.asarray(state, float)))

    def sim_time_since(self, after_ns: int) -> tuple[int, float] | None:
        """(receipt ns, simulated time) of the newest /sim/state received after ``after_ns``, or None."""
        with self.lock:
            if self.sim_times and self.sim_times[-1][0] > after_ns:
                return self.sim_times[-1]
        return None

    def frames_between(self, after_ns: int, until_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(object z (T,), contact distances (T, 6)) of the sim frames received in (after_ns, until_ns]."""
        with self.lock:
            sel = [(z, c) for ns, z, c in self.frames if after_ns < ns <= until_ns]
        return np.array([z for z, _ in sel]), np.array([c for _, c in sel]).reshape(-1, 6)

    def trigger(self, service: str, timeout: float = 10.0) -> str:
        """Call a std_srvs/Trigger service (the spin thread runs); its message. Raises RuntimeError."""
        client = self.node.create_client(Trigger, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise RuntimeError(f"{service}: no such service within {timeout:g} s")
            future = client.call_async(Trigger.Request())
            end = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > end:
                    raise RuntimeError(f"{service}: no answer within {timeout:g} s")
                time.sleep(0.01)
            res = future.result()
            if not res.success:
                raise RuntimeError(f"{service}: {res.message}")
            return str(res.message)
        finally:
            self.node.destroy_client(client)

    # graph queries (any thread)
    def node_names(self) -> set[str]:
        """The names of the nodes in the monitor's namespace."""
        ns = self.node.get_namespace()
        return {name for name, node_ns in self.node.get_node_names_and_namespaces() if node_ns == ns}

    def subscribers_of(self, topic: str) -> set[str]:
        """Names of the nodes (in the monitor's namespace) subscribed to ``topic`` (relative: in the namespace)."""
        ns = self.node.get_namespace()
        infos = self.node.get_subscriptions_info_by_topic(self.node.resolve_topic_name(topic))
        return {i.node_name for i in infos if i.node_namespace == ns}

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (rem := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(rem, 0.05))

    def start_thread(self) -> None:
        def spin() -> None:
            try:
                while self.context.ok():
                    self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - shutdown
                pass

        self._thread = threading.Thread(target=spin, name="teleop-monitor", daemon=True)
        self._thread.start()

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # status
    def status_line(self, elapsed: float) -> str:
        cfg = MetricsConfig()
        now = time.monotonic()
        with self.lock:
            while self._action_times and now - self._action_times[0] > 1.0:
                self._action_times.popleft()
            while self._recent_latency and now - self._recent_latency[0][0] > 2.0:
                self._recent_latency.popleft()
            rate = len(self._action_times)
            lat = float(np.median([x for _, x in self._recent_latency])) if self._recent_latency else float("nan")
            s = self.stats
            dz = (s.object_z[-1] - s.rest_z) if s.object_z and s.rest_z is not None else float("nan")
            c = s.contact[-1] if s.contact else None
            loop, names, ep = self.loop_rate, s.action_names, s.episode
            rec = self.recorder
            recent = s.hpe_errors_mm[-30:]
            hpe_err = float(np.mean(recent)) if recent else None
            hpe_ms = self.hpe_ms
        if c is None or not np.isfinite(dz):
            state = "-"
        else:
            touching = int((c < cfg.touch).sum())
            if dz > cfg.lifted and c[0] < cfg.palm_max and touching:
                state = "LIFTING"
            elif touching >= cfg.interest_points:
                state = "grasp"
            elif touching:
                state = "touch"
            else:
                state = "free"
        line = f"[{elapsed:5.1f} s] "
        if np.isfinite(hpe_ms):
            line += f"HPE {hpe_ms:4.1f} ms" + (f" err {hpe_err:5.1f} mm" if hpe_err is not None else "") + " | "
        line += (
            f"actions {rate:3d} Hz ({names} names) | retarget {loop:5.1f} Hz | "
            f"latency p50 {lat:6.1f} ms | object {dz * 100:+6.1f} cm {state:<7s} | episode {ep}"
        )
        if rec is not None and rec.get("disk_fault"):
            line += f" | rec DISK FAULT {rec['disk_fault']}"
        elif rec is not None:
            line += f" | rec {rec.get('messages', '?')} msgs" if rec.get("recording") == "true" else " | rec off"
            if float(rec.get("max_lag_ms", 0) or 0) > 250:
                line += f" (lag {float(rec['max_lag_ms']):.0f} ms)"
        return line

    def live_metrics(self) -> dict[str, Any]:
        with self.lock:
            s = self.stats
            lat = np.asarray(s.latencies_ms)
            # steady state: without the first second of the stream (cold-start IK, DDS warm-up)
            steady = lat[np.asarray(s.latency_t) >= s.latency_t[0] + 1.0] if lat.size else lat
            span = (s.last_action_t - s.first_action_t) if s.actions > 1 else 0.0
            out: dict[str, Any] = {
                "actions": s.actions,
                "action_names": s.action_names,
                "actions_rate_hz": (s.actions - 1) / span if span > 0 else 0.0,
                "latency_p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
                "latency_p95_ms": float(np.percentile(lat, 95)) if lat.size else None,
                "steady_latency_p50_ms": float(np.percentile(steady, 50)) if steady.size else None,
                "steady_latency_p95_ms": float(np.percentile(steady, 95)) if steady.size else None,
                # a new skeleton frame -> its first actions (retarget_node answers each skeleton once, so these
                # and the all-actions numbers differ only where something else publishes actions between frames)
                "frame_latency_p50_ms": float(np.percentile(s.frame_latencies_ms, 50))
                if s.frame_latencies_ms
                else None,
                "frame_latency_p95_ms": float(np.percentile(s.frame_latencies_ms, 95))
                if s.frame_latencies_ms
                else None,
                "frames_with_actions": len(s.frame_latencies_ms),
                "pso_loop_hz_median": float(np.median(s.loop_rates)) if s.loop_rates else None,
                "state_age_ms_median": float(np.median(s.state_age_ms)) if s.state_age_ms else None,
                "budget_ms_median": float(np.median(s.budget_ms)) if s.budget_ms else None,
                "budget_used_p95_median": float(np.median(s.budget_used_p95)) if s.budget_used_p95 else None,
                # share of the budgeted frames that cut each thing (budget.CUTS; "none": nothing cut)
                "cut_share": {k: v / s.budget_frames for k, v in sorted(s.cut_frames.items())}
                if s.budget_frames
                else {},
                "episode": s.episode,
                "skeletons": s.skeletons,
                "recorder_faults": list(s.recorder_faults),
                "cut_short": list(s.cut_short),
            }
            if s.gt_frames:
                # the HPE against the camera's ground truth, by image stamp, over the frames it answered (a
                # "no hand" answer counts as undetected); "unanswered" frames were dropped by its
                # newest-image-only queue while it was busy
                err = np.asarray(s.hpe_errors_mm).reshape(-1, 21)
                out["hpe"] = summarize(err, len(err) + s.no_hand)
                out["hpe"].update(camera_frames=s.gt_frames, unanswered=s.gt_frames - len(err) - s.no_hand)
                span = s.last_gt_t - s.first_gt_t
                if span > 0:
                    out["camera_rate_hz"] = (s.gt_frames - 1) / span
                    out["hpe_rate_hz"] = (len(err) + s.no_hand - 1) / span
            if s.hpe_ms:
                out["hpe_ms_mean"] = float(np.mean(s.hpe_ms))
            if s.policy_ms:
                out["policy_inference_ms"] = [float(x) for x in s.policy_ms]
            # scored like the recorder's episodes: not the hand relaxing once the stream has stopped
            n = scored_frames(s.contact_t, s.last_skeleton_t)
            if n and s.rest_z is not None:
                m = episode_metrics(np.asarray(s.object_z[:n]), s.rest_z, np.vstack(s.contact[:n]))
                out.update({k: m[k] for k in ("lifting_ratio", "success", "max_lift", "interest_frames")})
                out["unscored_tail_frames"] = len(s.contact) - n
        return out
