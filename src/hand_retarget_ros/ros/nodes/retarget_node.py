"""retarget_node: /hand_pose/skeleton -> IK -> anytime Hybrid PSO -> /hand_model/actions, once per skeleton.

Each valid skeleton is moved camera -> world, prepared (IK) by ``Retargeter.prepare`` and refined by
``Retargeter.refine`` (Hybrid PSO and its physics check) against the latest ``/sim/state``, mirrored into this
node's own MuJoCo model, all in the subscription callback; the answer goes out with the skeleton's stamp. So
``/hand_model/actions`` follows the skeleton stream at its rate, whatever the machine: the refinement works to
a per-frame time budget (``budget_ms``; 0 = ``budget_fraction`` of the measured skeleton interval) and returns
the best answer found when it runs out, the IK answer being the floor (budget.py). ``sync: true``: the full work
on every frame, as the offline replay does. All retargeting is the Retargeter's; this node only schedules it.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import mujoco
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from hand_retarget_ros import topics
from hand_retarget_ros.config import SceneSetup, load_scene
from hand_retarget_ros.method.budget import BudgetConfig, Lateness
from hand_retarget_ros.method.in_flight import InFlight, StateClock
from hand_retarget_ros.method.parameters import (
    FROM_SCENE,
    NAMES,
    REBUILD,
    TABLE,
    budget_config,
    check_parameters,
    config_values,
    retarget_config,
)
from hand_retarget_ros.method.retarget import Retargeter, Target
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.sim import FULL_STATE
from hand_retarget_ros.model.skeleton import WORLD_FRAMES
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATEST_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros.validation import reason_key, stamp_error

BUDGET = BudgetConfig()


def declare_parameters(node: Node) -> tuple[dict[str, Any], SceneSetup]:
    """Declare every retarget parameter of ``TABLE`` on ``node``; name -> value, and the scene file's setup
    (``hand_yaml`` and ``scene_yaml`` come first: the camera parameters' defaults are the scene file's)."""
    values: dict[str, Any] = {}
    from_scene: dict[str, Any] = {}
    setup: SceneSetup | None = None
    for prm in TABLE:
        if prm.default is FROM_SCENE and setup is None:
            setup = load_scene(values["scene_yaml"])
            from_scene = {
                "camera_frame_id": setup.camera_frame_id,
                "camera_position": setup.camera.position.tolist(),
                "camera_quat_wxyz": setup.camera.quat_wxyz.tolist(),
            }
        default = from_scene[prm.name] if prm.default is FROM_SCENE else prm.default
        is_float = isinstance(default, float)
        is_int = isinstance(default, int) and not isinstance(default, bool)
        values[prm.name] = declare(
            node,
            prm.name,
            default,
            prm.description,
            prm.read_only,
            float_range=prm.range if is_float else None,
            int_range=prm.range if is_int else None,
        )
    assert setup is not None  # the table holds the camera parameters
    return values, setup


class RetargetNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("retarget_node", **node_kwargs)
        declared, setup = declare_parameters(self)
        hand_yaml, scene = declared["hand_yaml"], setup.scene
        p = self._params()
        err = check_parameters(p)
        if err is not None:
            raise ConfigError(err)

        self.hand = HandModel(hand_yaml, scene)
        self.nstate = int(mujoco.mj_stateSize(self.hand.model, FULL_STATE))
        self.errors = LogLimiter(self.get_logger())
        self.rt: Retargeter | None = None
        self._apply(p, set(p))

        self.target: Target | None = None  # the latest prepared skeleton
        self.hand_visible = False
        self.last_msg_t: float | None = None  # monotonic receipt time of the last skeleton (incl. empty)
        self.last_stamp = 0
        self.last_actions: np.ndarray | None = None
        self.state: np.ndarray | None = None
        self.state_t: float | None = None  # monotonic receipt time of the last usable /sim/state
        self.state_clock = StateClock()
        self.state_taken = 0.0  # when the sim took it (monotonic, from its simulated time)
        self.state_ctrl: np.ndarray | None = None  # the command the sim followed then
        self.in_flight = InFlight()  # the answers published since: what the sim follows until the next lands
        self.state_was_stale = False
        self.prev_stamp: int | None = None  # stamp of the previous skeleton received (usable or not)
        self.dropped = 0
        self.last_error = ""
        self.stats = {
            "ik_ms": float("nan"),
            "pso_ms": float("nan"),
            "pso_iterations": 0,
            "best_fitness": float("nan"),
            "evaluations": 0,
            "gated": False,
            "budget_ms": float("nan"),
            "budget_used": float("nan"),
            "cut": "none",
            "checked": 0,
            "check_steps": 0,
            "check_window_ms": float("nan"),
            "lookahead_ms": 0.0,
            "state_age_ms": float("nan"),
            "lateness_ms": float("nan"),
        }
        self.state_ages: deque[float] = deque(maxlen=60)  # age of the state each frame was refined against (ms)
        self.stamps: deque[int] = deque(maxlen=BUDGET.window)  # skeleton stamps (usable or empty): the stream's rate
        self.frame_log: deque[tuple[float, float, str]] = deque()  # (monotonic, budget share used, cuts)
        self.lateness = Lateness()  # backs the automatic budget off while frames start late (a loaded CPU)
        self.compute_s = 0.0  # running mean of the refinement's time (s): the lookahead's share of the delay
        self.pub_times: deque[float] = deque()
        self.latencies: deque[tuple[float, float]] = deque()  # (monotonic, ms)
        self.last_published_stamp: int | None = None
        self.skel_times: deque[float] = deque()

        self.pub = self.create_publisher(JointState, topics.ACTIONS, 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self._start_target_markers()
        # the state first: the executor serves ready subscriptions in the order they were created, so a state that
        # arrived while a frame was being refined is taken before the next skeleton, not one frame later
        self.create_subscription(Float64MultiArray, topics.SIM_STATE, self._on_state, LATEST_QOS)
        # depth 1: when the refinement keeps the node busy, the newest skeleton, not a queue of stale ones
        self.create_subscription(PoseArray, topics.SKELETON, self._on_skeleton, LATEST_QOS)
        self.diag_timer = self.create_timer(1.0 / p["diagnostics_rate_hz"], self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.get_logger().info(
            f"{self.hand.mapping.name}: method {p['method']}, eval {p['eval_mode']}, "
            f"swarm {p['swarm']}x{p['iterations']}, budget "
            + (
                f"{p['budget_ms']:g} ms"
                if p["budget_ms"] > 0
                else f"{budget_config(p).share():g} x the skeleton interval"
            )
            + (", sync (no budget)" if p["sync"] else "")
        )

    # --- parameters -------------------------------------------------------------------------------
    def _params(self, updates: list[Parameter] | None = None) -> dict:
        p = {k: self.get_parameter(k).value for k in NAMES}
        for u in updates or []:
            p[u.name] = u.value
        return p

    def _apply(self, p: dict, changed: set[str]) -> None:
        self.p = p
        self.camera = sk.CameraExtrinsics(
            np.asarray(p["camera_position"], float),
            np.asarray(p["camera_quat_wxyz"], float) / np.linalg.norm(p["camera_quat_wxyz"]),
        )
        if changed & REBUILD:
            cfg = retarget_config(p)
            self.rt = Retargeter(self.hand, cfg) if self.rt is None else self.rt.rebuild(cfg)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        err = check_parameters(self._params(params))
        return SetParametersResult(successful=err is None, reason=err or "")

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        changed = {p.name for p in params}
        self._apply(self._params(), changed)
        if "diagnostics_rate_hz" in changed:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(1.0 / self.p["diagnostics_rate_hz"], self._publish_diagnostics)
        self.get_logger().info("parameters changed: " + ", ".join(f"{p.name}={p.value}" for p in params))

    # --- inputs -----------------------------------------------------------------------------------
    def _on_state(self, msg: Float64MultiArray) -> None:
        s = rc.float_array_to_numpy(msg)
        if s.size != self.nstate + self.hand.n_act:
            self.errors(
                "state_size",
                f"ignoring /sim/state of {s.size} values: expected {self.nstate} state + "
                f"{self.hand.n_act} ctrl (does the sim run the same hand and scene?)",
            )
            return
        if not np.isfinite(s).all():
            self.errors("state_nan", "ignoring /sim/state with non-finite values")
            return
        self.state, self.state_ctrl = s[: self.nstate], s[self.nstate :]
        self.state_t = time.monotonic()
        self.state_taken = self.state_clock.update(float(s[0]), self.state_t)  # s[0]: FULLPHYSICS's time

    def _skip(self, stamp: int, err: str) -> None:
        self.dropped += 1
        self.last_error = err
        self.errors(reason_key(err), f"skipping /hand_pose/skeleton (stamp {stamp}): {err}")

    def _state_age(self) -> float | None:
        """Seconds since the last usable /sim/state (None: none yet); warns once when it turns stale."""
        if self.state_t is None:
            return None
        age = time.monotonic() - self.state_t
        stale = age > self.p["state_timeout_s"]
        if stale and not self.state_was_stale:
            self.get_logger().warning(
                f"/sim/state is stale ({age:.2f} s old > state_timeout_s {self.p['state_timeout_s']:g}): "
                "is sim_node running?"
            )
        elif self.state_was_stale and not stale:
            self.get_logger().info("/sim/state is fresh again")
        self.state_was_stale = stale
        return age

    def _stamp_clock_ns(self, stamp: int) -> int:
        """Now on the clock that stamped ``stamp``: the node's (sim time under ``use_sim_time``) or the wall clock,
        whichever is nearer -- a camera on wall time may feed a node on sim time (docs/robustness.md)."""
        node_now, wall_now = self.get_clock().now().nanoseconds, time.time_ns()
        return node_now if abs(stamp - node_now) < abs(stamp - wall_now) else wall_now

    def _on_skeleton(self, msg: PoseArray) -> None:
        now = time.monotonic()
        t0, c0 = time.perf_counter(), time.thread_time()
        stamp = rc.stamp_to_ns(msg.header.stamp)
        # how late this callback starts after the frame's stamp: transport, and the wait behind the previous
        # frame or for the CPU (Lateness discounts a constant clock offset); no MessageInfo: the events
        # executor does not pass one
        waited = (self._stamp_clock_ns(stamp) - stamp) * 1e-9
        prev, self.prev_stamp = self.prev_stamp, stamp
        # dropped, not restamped: the stamp is the frame's identity (latency, bags); see docs/robustness.md
        err = stamp_error(stamp, prev, self._stamp_clock_ns(stamp))
        if err is not None:
            self._skip(stamp, err)
            return
        frame = msg.header.frame_id
        if frame not in WORLD_FRAMES and frame != self.p["camera_frame_id"]:  # not transformed: rejected
            self.dropped += 1  # also an empty array ("no hand" would still drive the task-only refinement)
            self.last_error = f"frame {frame!r} is neither a world frame nor camera_frame_id"
            self.errors(
                f"frame {frame}",
                f"rejecting /hand_pose/skeleton (stamp {stamp}) in frame {frame!r}: neither a world frame "
                f"{'/'.join(WORLD_FRAMES)} nor camera_frame_id {self.p['camera_frame_id']!r}",
            )
            return
        pts = rc.pose_array_to_points(msg)
        if len(pts) == 0:
            self.stamps.append(stamp)
            self.hand_visible = False
            self.last_stamp = stamp
            self.last_msg_t = now
            if self.p["method"] != "ik" and self._task_only_ready():
                self._refine(stamp, t0, c0, waited, task_only=True)
            return
        err = sk.validate(pts)
        if err is not None:  # a malformed message does not keep the stream alive
            self._skip(stamp, err)
            return
        self.stamps.append(stamp)
        self.last_msg_t = now
        self.skel_times.append(now)
        x = pts if frame in WORLD_FRAMES else self.camera.to_world(pts)
        self._publish_target_markers(x, stamp)
        t_ik = time.perf_counter()
        try:
            target = self.rt.prepare(x, self.state)
        except ValueError as e:  # degenerate skeleton the validation let through
            self._skip(stamp, str(e))
            return
        self.stats["ik_ms"] = (time.perf_counter() - t_ik) * 1e3
        self.target = target
        self.hand_visible = True
        self.last_stamp = stamp
        self._refine(stamp, t0, c0, waited)

    def _period_s(self) -> float | None:
        """Median interval of the recent skeleton stamps (s): the stream's rate, whatever this node's speed."""
        if len(self.stamps) < 2:
            return None
        d = np.diff(np.asarray(self.stamps, np.int64))
        d = d[d > 0]
        return float(np.median(d)) * 1e-9 if d.size else None

    # --- the target in the world (docs/contracts.md §2) ---------------------------------------------
    def _start_target_markers(self) -> None:
        on = self.p["publish_target_markers"]
        self.pub_target = self.create_publisher(MarkerArray, topics.TARGET_MARKERS, 10) if on else None

    def _publish_target_markers(self, x: np.ndarray, stamp: int) -> None:
        # lazy: 1 ms a frame to build, most of it before the IK, with nobody to see it
        if self.pub_target is not None and self.pub_target.get_subscription_count():
            self.pub_target.publish(rc.skeleton_markers(x, stamp, "world", "target", rgba=(0.1, 0.8, 0.3, 1.0)))

    # --- refinement ------------------------------------------------------------------------------
    def _task_only_ready(self) -> bool:
        """On 'no hand': refine E_task-only around the last actions (needs a state, actions and a skeleton)."""
        return (
            self.p["empty_behavior"] == "task_only"
            and self.state is not None
            and self.last_actions is not None
            and self.target is not None
        )

    def _refine(self, stamp: int, t0: float, c0: float, waited: float = float("nan"), task_only: bool = False) -> None:
        """Refine the latest target against the latest state (without a state: its centre) within this frame's
        budget, counted from ``t0`` / ``c0`` (the callback's start on the wall and thread CPU clocks, IK included),
        and publish; ``waited``: how long the skeleton waited in this node before its callback (s), what backs the
        automatic budget off."""
        self._state_age()  # the stale warning, once, even without a diagnostics subscriber
        deadline = None
        if not self.p["sync"] and self.rt.cfg.method != "ik":
            period = self._period_s()
            self.stats["lateness_ms"] = waited * 1e3
            scale = self.lateness.update(waited, period)
            deadline = budget_config(self.p).deadline(period, scale, t0, c0, self.lateness.excess)
        state = self.state
        if state is not None:
            self.stats["state_age_ms"] = (time.monotonic() - self.state_taken) * 1e3
            self.state_ages.append(self.stats["state_age_ms"])
        if self.p["lookahead"] and not self.p["sync"] and state is not None and self.rt.pso is not None:
            land = time.monotonic() + self.compute_s
            state = self.rt.predict(state, self.in_flight.schedule(self.state_taken, self.state_ctrl, land))
            self.stats["lookahead_ms"] = (land - self.state_taken) * 1e3
        t_ref = time.perf_counter()
        r = self.rt.refine(self.target, state, task_only, deadline)
        done = time.perf_counter()
        self.compute_s = 0.8 * self.compute_s + 0.2 * (done - t_ref) if self.compute_s else done - t_ref
        if r.evaluations:
            self.stats.update(
                pso_ms=(done - t_ref) * 1e3,
                pso_iterations=r.iterations,
                best_fitness=r.fitness,
                evaluations=r.evaluations,
                gated=r.gated,
                checked=r.checked,
                check_steps=r.check_steps,
            )
        if deadline is not None:
            used = deadline.used()
            window = 0.0 if deadline.check_at is None else (deadline.check_at - deadline.start) * 1e3
            self.stats.update(
                budget_ms=deadline.seconds() * 1e3, budget_used=used, cut=deadline.cuts(), check_window_ms=window
            )
            self.frame_log.append((time.monotonic(), used, deadline.cuts()))
        self._publish_actions(r.actions, stamp)

    def _publish_actions(self, actions: np.ndarray, stamp: int) -> None:
        if not np.isfinite(actions).all():  # never drive the sim with NaN / inf (the last actions stand)
            self.last_error = f"non-finite actions for stamp {stamp}: not published"
            self.errors("actions_nan", f"not publishing /hand_model/actions (stamp {stamp}): non-finite values")
            return
        self.last_actions = actions.copy()
        now = time.monotonic()
        self.in_flight.add(now, actions)
        self.pub_times.append(now)
        self.pub.publish(rc.joint_state(self.hand.actuator_names, actions, stamp))
        if stamp != self.last_published_stamp:  # latency of a skeleton's first result, not of repeats
            self.latencies.append((now, (self._stamp_clock_ns(stamp) - stamp) * 1e-6))
            self.last_published_stamp = stamp

    # --- diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        for q in (self.pub_times, self.skel_times):
            while q and now - q[0] > 1.0:
                q.popleft()
        while self.latencies and now - self.latencies[0][0] > 1.0:
            self.latencies.popleft()
        while self.frame_log and now - self.frame_log[0][0] > 1.0:
            self.frame_log.popleft()
        used = [u for _, u, _ in self.frame_log]
        cuts = {}
        for _, _, c in self.frame_log:
            for what in c.split(","):
                cuts[what] = cuts.get(what, 0) + 1
        period = self._period_s()
        latency = float(np.mean([ms for _, ms in self.latencies])) if self.latencies else float("nan")
        if self.last_msg_t is None:
            state = "waiting for skeletons"
        elif now - self.last_msg_t > self.p["skeleton_timeout_s"]:
            state = "skeleton stream stopped"
        else:
            state = "tracking" if self.hand_visible else "no hand"
        age = self._state_age()
        stale = age is not None and age > self.p["state_timeout_s"]
        if stale and state in ("tracking", "no hand"):
            state = f"sim state stale ({age:.1f} s)"
        st = DiagnosticStatus(name="retarget_node", hardware_id=self.hand.mapping.name)
        st.level = DiagnosticStatus.OK if state == "tracking" else DiagnosticStatus.WARN
        sim = "no" if self.state is None else ("stale" if stale else "yes")
        st.message = f"{state}; state from sim: {sim}"
        s = self.stats
        st.values = [
            KeyValue(key=k, value=v)
            for k, v in (
                ("loop_rate_hz", f"{len(self.pub_times):.1f}"),
                ("skeleton_rate_hz", f"{len(self.skel_times):.1f}"),
                ("pso_iterations", str(s["pso_iterations"])),
                ("best_fitness", f"{s['best_fitness']:.6g}"),
                ("ik_ms", f"{s['ik_ms']:.3f}"),
                ("pso_ms", f"{s['pso_ms']:.3f}"),
                ("latency_ms", f"{latency:.3f}"),
                ("evaluations", str(s["evaluations"])),
                ("gated", str(s["gated"])),
                ("budget_ms", f"{s['budget_ms']:.3f}"),
                ("budget_used", f"{s['budget_used']:.3f}"),
                ("budget_used_p95", f"{np.percentile(used, 95):.3f}" if used else "nan"),
                ("cut", s["cut"]),
                ("cut_frames", " ".join(f"{k}:{v}" for k, v in sorted(cuts.items())) + f" of {len(used)}"),
                ("check_candidates", str(s["checked"])),
                ("check_steps", str(s["check_steps"])),
                ("check_window_ms", f"{s['check_window_ms']:.3f}"),  # the check's wall-clock window, 0 = none
                ("skeleton_interval_ms", "nan" if period is None else f"{period * 1e3:.3f}"),
                ("lookahead_ms", f"{s['lookahead_ms']:.3f}"),
                ("lateness_ms", f"{s['lateness_ms']:.3f}"),  # the last skeleton's wait in this node before its callback
                ("budget_scale", f"{self.lateness.scale:.3f}"),  # the automatic budget's backing off (1 = none)
                # the age of the mirrored /sim/state when each of the last 60 frames was refined against it
                ("state_age_ms_p50", f"{np.median(self.state_ages):.3f}" if self.state_ages else "nan"),
                ("method", self.rt.cfg.method),
                ("sim_state_age_s", "nan" if age is None else f"{age:.3f}"),
                ("dropped_skeletons", str(self.dropped)),
                ("last_error", self.last_error),
                *config_values(self.rt.cfg),
            )
        ]
        arr = DiagnosticArray(header=rc.header(self.get_clock().now().nanoseconds))
        arr.status = [st]
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(RetargetNode, "retarget_node", args)


if __name__ == "__main__":
    sys.exit(main())
