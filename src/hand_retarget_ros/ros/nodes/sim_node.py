"""sim_node: steps the MuJoCo scene in real time and applies the latest hand_model/actions.

A wall-clock (steady) timer at ``publish_rate_hz`` advances the physics by the elapsed time (whole
``physics_dt`` steps) and publishes the joint states, keypoints, object pose, contact distances and
the full state, and ``/clock`` with the simulated time (``publish_clock``) for nodes on ``use_sim_time``.
The last command is held; when actions stop for ``watchdog_timeout_s`` the fingers relax to the neutral pose
with the base held where it is. An unstable step resets the scene; ``storm_resets`` of them within ``storm_window_s``
hold the scene's default start, unstepped, until a new start (docs/robustness.md). Repeated log lines are rate-limited.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from typing import Any

# Offscreen rendering backend, set before mujoco is imported (docs/contracts.md §6). `import mujoco` raises on a
# MUJOCO_GL it does not know or whose library is missing (osmesa without libOSMesa): then the node runs
# with rendering disabled instead of dying.
_GL = os.environ.setdefault("MUJOCO_GL", "egl")
_GL_ERROR = None
try:
    import mujoco
except Exception as _e:  # noqa: BLE001
    _GL_ERROR = f"MUJOCO_GL={_GL!r}: {type(_e).__name__}: {_e}"
    for _m in [m for m in sys.modules if m.split(".")[0] in ("mujoco", "OpenGL")]:
        del sys.modules[_m]
    os.environ["MUJOCO_GL"] = "disable"
    import mujoco

import numpy as np  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import PoseArray, PoseStamped  # noqa: E402
from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock as ClockMsg  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from hand_retarget_ros import topics  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.sim import Simulator  # noqa: E402
from hand_retarget_ros.model.skeleton import WORLD_FRAMES  # noqa: E402
from hand_retarget_ros.model.storm import RESUME_HINT, StormGuard  # noqa: E402
from hand_retarget_ros.ros import convert as rc  # noqa: E402
from hand_retarget_ros.ros.nodes import LATCHED_QOS, LATEST_QOS, LogLimiter, run_node  # noqa: E402
from hand_retarget_ros.ros.nodes.sim_params import declare_sim_params  # noqa: E402
from hand_retarget_ros.ros.nodes.sim_scene import (  # noqa: E402
    STATIC_TRANSFORMS_QOS,  # noqa: F401 - re-exported: sim_node's QoS of /sim/transforms_static
    TF_QOS,  # noqa: F401 - re-exported
    SceneOutputs,
)
from hand_retarget_ros.validation import (  # noqa: E402
    action_range_error,
    full_state_error,
    joint_command_error,
    object_pose_error,
    reason_key,
    unit_quaternion,
)
from hand_retarget_ros.viz.sim_render import RenderWorker  # noqa: E402

CONTACT_LABEL = "palm,thumb,index,middle,ring,pinky"
MAX_CATCH_UP_S = 0.1  # physics skipped rather than run faster than real time after a stall
BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


class SimNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("sim_node", **node_kwargs)
        prm = declare_sim_params(self)
        self.watchdog_s, self.snap = prm.watchdog_timeout_s, prm.snap_first_command
        self.frame_id, self.render_camera = prm.frame_id, prm.render_camera
        self.add_on_set_parameters_callback(self._on_set_parameters)

        setup = load_scene(prm.scene_yaml)
        scene = self.scene = setup.scene
        if prm.physics_dt > 0:
            scene.timestep = prm.physics_dt
        self.hand = HandModel(prm.hand_yaml, scene)
        self.sim = Simulator(self.hand)
        self.state_bounds = self.sim.state_bounds()
        self.errors = LogLimiter(self.get_logger())
        # MuJoCo's warnings (e.g. "Nan, Inf or huge value in QPOS") into the node's log, not MUJOCO_LOG.TXT
        self._prev_mj_warning = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda msg: self.errors(reason_key(msg), f"MuJoCo: {msg.strip()}", "warning"))
        # the scene's default start: what a reset storm falls back to
        self.default_pos, self.default_quat = scene.object_pos(), unit_quaternion(scene.object.quat)
        self.init_pos, self.init_quat = self.default_pos.copy(), self.default_quat.copy()
        self.index = {n: i for i, n in enumerate(self.hand.actuator_names)}
        self.storm = StormGuard(prm.storm_resets, prm.storm_window_s)
        self.episode = 0
        self.instabilities = 0
        self._reset_state()

        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, 10)
        self.pub_kp = self.create_publisher(PoseArray, topics.KEYPOINTS, 10)
        self.pub_obj = self.create_publisher(PoseStamped, topics.OBJECT_POSE, 10)
        self.pub_contact = self.create_publisher(Float64MultiArray, topics.CONTACT_DISTANCES, 10)
        self.pub_state = self.create_publisher(Float64MultiArray, topics.SIM_STATE, LATEST_QOS)
        self.pub_episode = self.create_publisher(Int32, topics.SIM_EPISODE, LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(JointState, topics.ACTIONS, self._on_actions, 10)
        self.create_subscription(PoseStamped, topics.OBJECT_INITIAL_POSE, self._on_initial_pose, LATCHED_QOS)
        self.create_subscription(Float64MultiArray, topics.SIM_INITIAL_STATE, self._on_initial_state, LATCHED_QOS)
        self.create_service(Trigger, topics.SIM_RESET, self._on_reset)
        self.pub_episode.publish(Int32(data=self.episode))

        self.wall_last = time.monotonic()
        self.debt = 0.0
        self._stepped = 0  # physics steps since the last tick (the ticks' and the commands' catch-up)
        self.rtf_window: deque[tuple[float, float]] = deque()  # (wall, sim time advanced)
        self.sim_time = 0.0
        # /clock: absolute by ROS convention (a use_sim_time node of any namespace listens to /clock)
        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, 10) if prm.publish_clock else None
        # The physics runs on a steady clock, never on ROS time: under use_sim_time this node's ROS clock
        # follows the /clock it publishes itself, so a sim-time timer would wait for a tick that never comes.
        self.create_timer(1.0 / prm.publish_rate_hz, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0 / prm.diagnostics_rate_hz, self._publish_diagnostics)
        self.scene_outputs = SceneOutputs(
            self, self.hand, self.sim, setup, prm.marker_rate_hz, prm.tf_rate_hz, self.frame_id, self._now_ns
        )
        self.renderer = None
        if prm.render_rate_hz > 0:
            self._start_renderer(prm.render_width, prm.render_height, prm.render_rate_hz)
        self.get_logger().info(
            f"{self.hand.mapping.name}: {self.hand.n_act} actuators, dt {self.sim.dt * 1e3:g} ms, "
            f"publishing at {prm.publish_rate_hz:g} Hz, watchdog {self.watchdog_s:g} s"
        )

    # --- commands ---------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.cmd = self.hand.neutral_actions.copy()
        self.sim.reset(self.init_pos, self.init_quat)
        self.last_action_t: float | None = None  # watchdog disarmed until the next command
        self.relaxed = False
        self.await_first = True

    def _reset(self, why: str, log: bool = True) -> None:
        self._reset_state()
        self.episode += 1
        self.pub_episode.publish(Int32(data=self.episode))
        if log:
            self.errors(f"reset {why}", f"scene reset ({why}); episode {self.episode}", "info")

    def _hold(self) -> None:
        """A reset storm: the scene's default start, not stepped until :meth:`_resume` (a /sim/reset starts there)."""
        self.init_pos, self.init_quat = self.default_pos.copy(), self.default_quat.copy()
        self._reset("reset storm", log=False)
        self.get_logger().error(
            f"reset storm: {self.storm.reason}; holding the scene's default start (hand neutral, object at its "
            f"initial pose), not stepping: {RESUME_HINT}"
        )

    def _resume(self, why: str) -> None:
        if self.storm.release():
            self.get_logger().info(f"resuming after the reset storm: {why}")

    def _on_actions(self, msg: JointState) -> None:
        names, pos = rc.joint_state_positions(msg)
        err = joint_command_error(names, pos, self.index)
        if err is not None:
            self.errors(err, f"ignoring /hand_model/actions: {err}")
            return
        if self.storm.held:  # said once and in /diagnostics; commands wait for a new start
            return
        idx = [self.index[n] for n in names]
        lo, hi = self.hand.lower[idx], self.hand.upper[idx]
        if (clipped := action_range_error(pos, lo, hi, names)) is not None:
            self.errors("clipped", f"/hand_model/actions clipped to the ctrl range: {clipped}", "warning")
            pos = np.clip(pos, lo, hi)
        # the physics up to now under the previous command first: a command takes effect when it arrives, not at
        # the next publishing tick (up to 1 / publish_rate_hz later)
        self._advance(time.monotonic())
        self.cmd[idx] = pos
        if self.await_first and self.snap and len(idx) == self.hand.n_act:
            self.sim.reset(*self.sim.object_pose(), actions=self.hand.clip(self.cmd))
        self.await_first = False
        self.sim.apply(self.cmd)
        if self.relaxed:
            self.errors("resumed", "actions resumed", "info")
            self.relaxed = False
        # the watchdog measures a silent publisher (a process), so wall time whatever use_sim_time says
        self.last_action_t = time.monotonic()

    def _relax(self) -> None:
        q, _ = self.sim.joint_state()
        h = self.hand
        self.cmd = np.where(h.is_base, q, h.neutral_actions)
        self.sim.apply(self.cmd)
        self.relaxed = True
        self.errors(
            "relaxed",
            f"no /hand_model/actions for {self.watchdog_s:g} s: fingers relaxed to the neutral pose, base held",
            "warning",
        )

    def _on_initial_pose(self, msg: PoseStamped) -> None:
        pos, quat = rc.pose_stamped_to_numpy(msg)
        err = object_pose_error(pos, quat, self.scene.table_height, self.scene.object.rest_height)
        if err is not None:
            self.errors(reason_key(err), f"ignoring /object/initial_pose: {err}")
            return
        if msg.header.frame_id and msg.header.frame_id not in WORLD_FRAMES:
            self.errors("frame", f"/object/initial_pose in frame {msg.header.frame_id!r}: used as world", "warning")
        self._resume("new /object/initial_pose")
        self.init_pos, self.init_quat = pos, unit_quaternion(quat)
        self._reset("new /object/initial_pose")

    def _on_initial_state(self, msg: Float64MultiArray) -> None:
        """A new episode from a full state in the /sim/state layout (a demonstration's ``/sim/initial_state``)."""
        state = rc.float_array_to_numpy(msg)
        if (err := full_state_error(state, self.state_bounds)) is not None:
            self.errors(reason_key(err), f"ignoring /sim/initial_state: {err}")
            return
        self._resume("new /sim/initial_state")
        self._reset("new /sim/initial_state")
        self.cmd = self.sim.set_full_state(state)
        self.init_pos, self.init_quat = self.sim.object_pose()  # a later /sim/reset restarts the object there
        self.await_first = False  # the state holds the hand already: no snap to the first command
        self._publish()  # the start state itself, at once: a policy acts on it before the next physics tick

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._resume(topics.bag(topics.SIM_RESET))
        self._reset(topics.bag(topics.SIM_RESET))
        response.success, response.message = True, f"episode {self.episode}"
        return response

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            if p.name == "watchdog_timeout_s" and not p.value >= 0:
                return SetParametersResult(successful=False, reason="watchdog_timeout_s must be >= 0")
        for p in params:
            if p.name == "watchdog_timeout_s":
                self.watchdog_s = float(p.value)
            elif p.name == "snap_first_command":
                self.snap = bool(p.value)
        return SetParametersResult(successful=True)

    # --- stepping and publishing ------------------------------------------------------------------
    def _tick(self) -> None:
        now = time.monotonic()
        self._advance(now)
        if self.pub_clock is not None:
            self.pub_clock.publish(ClockMsg(clock=rc.ns_to_stamp(self._sim_time_ns())))
        n, self._stepped = self._stepped, 0  # this tick's steps and those the commands took since the last
        self.rtf_window.append((now, n * self.sim.dt))
        while self.rtf_window and now - self.rtf_window[0][0] > 1.0:
            self.rtf_window.popleft()
        if (
            self.watchdog_s > 0
            and self.last_action_t is not None
            and not self.relaxed
            and not self.storm.held
            and now - self.last_action_t > self.watchdog_s
        ):
            self._relax()
        self._publish()

    def _advance(self, now: float) -> None:
        """Step the physics up to wall time ``now`` (whole steps; the rest carried as debt); none while held."""
        if self.storm.held:
            self.wall_last, self.debt = now, 0.0
            return
        self.debt = min(self.debt + now - self.wall_last, MAX_CATCH_UP_S)
        self.wall_last = now
        dt = self.sim.dt
        n = int(self.debt / dt + 1e-9)
        if n > 0:
            self.debt -= n * dt
            warned = self._bad_state_warnings()
            try:
                ok = self.sim.step(n * dt)
            except Exception as e:  # noqa: BLE001 - the node must survive anything the physics raises
                ok = False
                self.errors(f"raised {type(e).__name__}", f"physics step raised {type(e).__name__}: {e}")
            # MuJoCo resets the data itself on a NaN / huge qpos or qvel (Simulator.step then sees a
            # finite state): its warning counters tell
            if not ok or self._bad_state_warnings() > warned:
                self.instabilities += 1
                if self.storm.unstable(now):
                    self._hold()
                else:
                    self.errors(
                        "unstable",
                        "simulation became unstable (NaN, huge position / velocity or bad acceleration); resetting",
                    )
                    self._reset("instability")
            self.sim_time += n * dt
        self._stepped += n

    def _bad_state_warnings(self) -> int:
        w = self.sim.data.warning
        return sum(int(w[k].number) for k in BAD_STATE_WARNINGS)

    def _sim_time_ns(self) -> int:
        return round(self.sim_time * 1e9)

    def _now_ns(self) -> int:
        """Stamp of what is published now: the simulated time on use_sim_time (exactly the /clock just sent,
        not the node clock's copy of it, which lags by a callback), else the wall clock."""
        if self.pub_clock is not None and self.get_clock().ros_time_is_active:
            return self._sim_time_ns()
        return self.get_clock().now().nanoseconds

    def _publish(self) -> None:
        stamp = self._now_ns()
        sim, h = self.sim, self.hand
        q, qd = sim.joint_state()
        self.pub_joints.publish(rc.joint_state(h.actuator_names, q, stamp, qd))
        if self.pub_kp.get_subscription_count():  # lazy: a PoseArray costs more to build than the physics step
            self.pub_kp.publish(rc.points_to_pose_array(sim.keypoints(), stamp, self.frame_id))
        self.pub_obj.publish(rc.pose_stamped(*sim.object_pose(), stamp, self.frame_id))
        self.pub_contact.publish(rc.float_array(sim.contact_distances(), CONTACT_LABEL))
        self.pub_state.publish(rc.float_array(sim.full_state(), sim.full_state_label))

    def _rtf(self) -> float:
        w = self.rtf_window
        if len(w) < 2:
            return float("nan")
        span = w[-1][0] - w[0][0]
        return sum(s for _, s in list(w)[1:]) / span if span > 0 else float("nan")

    def _publish_diagnostics(self) -> None:
        rtf = self._rtf()
        watchdog = "relaxed" if self.relaxed else ("idle" if self.last_action_t is None else "ok")
        st = DiagnosticStatus(name="sim_node", hardware_id="mujoco")
        st.level = DiagnosticStatus.WARN if self.relaxed or rtf < 0.9 else DiagnosticStatus.OK
        st.message = f"rtf {rtf:.2f}, watchdog {watchdog}"
        if self.storm.held:
            st.level, st.message = (
                DiagnosticStatus.ERROR,
                f"held after a reset storm ({self.storm.reason}): {RESUME_HINT}",
            )
        st.values = [
            KeyValue(key=k, value=str(v))
            for k, v in (
                ("rtf", f"{rtf:.3f}"),
                ("resets", self.instabilities),
                ("held", self.storm.held),
                ("storms", self.storm.trips),
                ("episode", self.episode),
                ("sim_time", f"{self.sim_time:.3f}"),
                ("watchdog", watchdog),
                ("rendering", self.renderer is not None),
            )
        ]
        arr = DiagnosticArray(header=rc.header(self.get_clock().now().nanoseconds))
        arr.status = [st]
        self.pub_diag.publish(arr)

    # --- optional offscreen camera ----------------------------------------------------------------
    def _start_renderer(self, width: int, height: int, rate: float) -> None:
        if _GL_ERROR is not None:
            self.get_logger().error(f"offscreen rendering disabled: {_GL_ERROR}")
            return
        pub = self.create_publisher(Image, topics.SIM_IMAGE, 2)

        def publish(rgb: np.ndarray) -> None:
            pub.publish(rc.image(rgb, "rgb8", self.get_clock().now().nanoseconds, self.render_camera))

        self.renderer = RenderWorker(self.hand.model, width, height, self.render_camera, publish, self.get_logger())
        self.render_timer = self.create_timer(1.0 / rate, self._render_tick)

    def _render_tick(self) -> None:
        if not self.renderer.is_alive():  # failed: it logged why
            self.destroy_timer(self.render_timer)
            self.renderer = None
            return
        self.renderer.offer(self.sim.data)

    def destroy_node(self) -> None:
        if self.renderer is not None:
            self.renderer.stop()
        mujoco.set_mju_user_warning(self._prev_mj_warning)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
