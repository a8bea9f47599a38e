"""policy_node: the trained grasp policy in the live graph (docs/imitation.md "The policy node").

It acts on the sim's clock, as the environment steps: a ``/sim/state`` whose simulated time (the state's first value,
mjData.time) has reached the next control step (every ``round(1 / rate_hz / physics_dt)`` physics steps from the
episode's first state, :func:`control_period`) is restored into the node's own copy of the grasp environment
(:meth:`Simulator.set_full_state`, the environment's restore), observed with the environment's
:class:`~gail_policy.observation.Observer` and answered at once with the policy's (torch, one thread) decoded joint
targets (:class:`~gail_policy.env.ActionCodec`) on ``/hand_model/actions``, as retarget_node does for teleoperation.
sim_node steps only on its timer, so an action that arrives before its next tick holds from the simulated time of
the state it answers, as in ``GraspEnv.step``. The relative base targets build on the node's previous targets; a new
episode (``/sim/episode`` changes, which ``/sim/reset`` and ``/sim/initial_state`` do, or the state's time jumps back)
starts them again from the state's ctrl. No state, no action: sim_node's watchdog then relaxes the hand. A state
out of bounds (``validation.full_state_error``: finite is not enough), or a non-finite observation or action, is
skipped with a rate-limited log line and counted (``skipped`` in /diagnostics): the node never publishes a non-finite
target.
"""

from __future__ import annotations

import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger

from gail_policy.checkpoint import SHIPPED_CHECKPOINT, load_policy, read_checkpoint
from gail_policy.env import GraspEnv, control_period
from gail_policy.nodes import LATCHED_QOS, LATEST_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros import topics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.validation import RATE_RANGE_HZ, full_state_error, reason_key

ACTIONS_TOPIC = topics.ACTIONS
STATE_TOPIC = topics.SIM_STATE
EPISODE_TOPIC = topics.SIM_EPISODE
DEFAULT_SAMPLE_STD = 0.22  # the training's initial exploration std, exp(log_std_init = -1.5); checkpoints hold none
TIME_JUMP_S = 1.0  # a /sim/state this far ahead of the previous one (or behind it) starts a new episode


class PolicyNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("policy_node", **node_kwargs)
        checkpoint = declare(
            self,
            "checkpoint",
            "",
            f"policy checkpoint (train-policy); '' = the shipped {SHIPPED_CHECKPOINT.name}",
            True,
        )
        hand_yaml = declare(self, "hand_yaml", "", "hand-mapping YAML; '' = the checkpoint's environment's", True)
        scene_yaml = declare(self, "scene_yaml", "", "scene YAML; '' = the checkpoint's environment's", True)
        rate = declare(
            self,
            "rate_hz",
            0.0,
            "actions per simulated second (sim clock); 0 = the checkpoint's control rate",
            True,
            float_range=(0.0, RATE_RANGE_HZ[1]),
        )
        self.deterministic = declare(
            self, "deterministic", True, "publish the policy's mean action; false: sample around it (sample_std)"
        )
        self.sample_std = declare(
            self,
            "sample_std",
            DEFAULT_SAMPLE_STD,
            "std of the Gaussian around the mean action (normalised units)",
            float_range=(0.0, 10.0),
        )
        seed = declare(self, "seed", 0, "seed of the sampled actions", True, int_range=(0, 2**31 - 1))
        self.stale_s = declare(
            self,
            "stale_after_s",
            0.5,
            "stop publishing when /sim/state is older than this (s)",
            float_range=(0.01, 60.0),
        )
        self.running = declare(self, "autostart", True, "act from the start; false: wait for ~/start", True)
        diag_hz = declare(self, "diagnostics_rate_hz", 1.0, "/diagnostics rate", True, float_range=RATE_RANGE_HZ)
        for name, v in (("diagnostics_rate_hz", diag_hz), ("stale_after_s", self.stale_s)):
            if not v > 0:
                raise ConfigError(f"{name} must be > 0, got {v}")
        for name, v in (("rate_hz", rate), ("sample_std", self.sample_std)):
            if not v >= 0:
                raise ConfigError(f"{name} must be >= 0, got {v}")
        self.add_on_set_parameters_callback(self._on_set_parameters)

        torch.set_num_threads(1)
        self.path = Path(checkpoint) if checkpoint else SHIPPED_CHECKPOINT
        kwargs = dict(read_checkpoint(self.path).get("env_kwargs", {}))
        kwargs.pop("max_steps", None)  # the episode length is the launcher's; the node acts until stopped
        if hand_yaml:
            kwargs["hand"] = hand_yaml
        if scene_yaml:
            kwargs["scene"] = scene_yaml
        if "max_base_step" in kwargs:
            kwargs["max_base_step"] = tuple(kwargs["max_base_step"])
        self.env = GraspEnv(**kwargs)
        self.hand = self.env.hand
        self.policy = load_policy(self.path, self.env.observer.size, self.hand.n_act)
        self.rate = rate if rate > 0 else float(self.env.config.control_hz)
        self.period = control_period(self.rate, self.env.sim.dt)
        self.rng = np.random.default_rng(seed)
        self.errors = LogLimiter(self.get_logger())
        self.state_bounds = self.env.sim.state_bounds()
        self.skipped = 0  # states, observations or actions refused as non-finite or out of bounds

        self.state: np.ndarray | None = None
        self.state_t = 0.0
        self.sim_t: float | None = None  # simulated time of the newest state
        self.next_t: float | None = None  # simulated time of the next control step; None: the next state's
        self.sim_dt = float("nan")  # simulated time between the last two states (sim_node's tick)
        self.episode_by_time = False  # a time jump started this episode before its /sim/episode arrived
        self.stale = False
        self.episode: int | None = None
        self.target: np.ndarray | None = None  # previous targets: what the relative base builds on
        self.steps = 0
        self.infer_ms = float("nan")
        self.step_ms = float("nan")
        self.sent: deque[float] = deque()

        self.pub_actions = self.create_publisher(JointState, ACTIONS_TOPIC, 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # the episode first: the executor serves ready subscriptions in creation order, and sim_node publishes a new
        # episode's number before its first state
        self.create_subscription(Int32, EPISODE_TOPIC, self._on_episode, LATCHED_QOS)
        self.create_subscription(Float64MultiArray, STATE_TOPIC, self._on_state, LATEST_QOS)
        self.create_service(Trigger, topics.PRIVATE_START, self._on_start)
        self.create_service(Trigger, topics.PRIVATE_STOP, self._on_stop)
        self.create_timer(min(1.0 / self.rate, 0.1), self._check_stale)
        self.create_timer(1.0 / diag_hz, self._publish_diagnostics)
        self.get_logger().info(
            f"{self.policy.meta.stage} policy {self.path.name} ({self.env.observer.size} observations, "
            f"{self.hand.n_act} actions, {self.env.config.global_action} base) every {self.period * 1e3:g} ms "
            f"of simulated time, "
            f"{'deterministic' if self.deterministic else f'sampled (std {self.sample_std:g})'}"
            f"{'' if self.running else ', waiting for ~/start'}"
        )

    # --- inputs -----------------------------------------------------------------------------------
    def _on_state(self, msg: Float64MultiArray) -> None:
        s = rc.float_array_to_numpy(msg)
        n = self.env.sim.full_state_size
        if s.shape != (n,):
            self.errors("size", f"ignoring /sim/state: {s.size} values, expected {n} (another hand or scene?)")
            return
        if not np.isfinite(s).all():
            self.skipped += 1
            self.errors("finite", "ignoring /sim/state: non-finite values")
            return
        if (err := full_state_error(s, self.state_bounds)) is not None:
            self.skipped += 1
            self.errors(reason_key(err), f"ignoring /sim/state: {err}")
            return
        now, t = time.monotonic(), float(s[0])
        if self.sim_t is not None:
            if not self.sim_t - 1e-9 <= t <= self.sim_t + TIME_JUMP_S:  # a reset whose /sim/episode is not here yet
                self._new_episode()
                self.episode_by_time = True
            else:
                self.sim_dt = t - self.sim_t
        self.state, self.state_t, self.sim_t = s, now, t
        if self.running and self._state_ok(now) and self._due(t):
            self._act_and_publish(now)

    def _due(self, t: float) -> bool:
        """Whether the state at simulated time ``t`` is the next control step's; advances the schedule. The step
        goes to the state nearest to it (within half a tick of sim_node), so that the actions hold one control
        period on average."""
        if self.next_t is None:
            self.next_t = t + self.period
            return True
        tick = self.sim_dt if np.isfinite(self.sim_dt) and self.sim_dt > 0 else self.env.sim.dt
        if t < self.next_t - min(0.5 * tick, 0.5 * self.period) + 1e-9:
            return False
        self.next_t += self.period
        if t >= self.next_t:  # sim_node jumped over whole periods (a stall): restart the grid here
            self.next_t = t + self.period
        return True

    def _on_episode(self, msg: Int32) -> None:
        if msg.data != self.episode:
            if self.episode is not None:
                self.get_logger().info(f"episode {msg.data}: policy state reset")
            first = self.episode is None
            self.episode = int(msg.data)
            if self.episode_by_time and not first:
                self.episode_by_time = False  # its first state came first and started it already
            else:
                self._new_episode()

    def _new_episode(self) -> None:
        self.target, self.steps = None, 0
        self.state, self.sim_t, self.next_t = None, None, None  # the next state is the new episode's
        self.sim_dt = float("nan")

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self.running:
            self.target = None  # the sim may have relaxed the hand meanwhile: build on its current ctrl
            self.next_t = None  # act on the next state
        self.running = True
        response.success, response.message = True, f"acting (episode {self.episode})"
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.running = False
        response.success, response.message = True, f"stopped after {self.steps} steps"
        return response

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            if p.name == "stale_after_s" and not p.value > 0:
                return SetParametersResult(successful=False, reason="stale_after_s must be > 0")
            if p.name == "sample_std" and not p.value >= 0:
                return SetParametersResult(successful=False, reason="sample_std must be >= 0")
        for p in params:
            if p.name == "deterministic":
                self.deterministic = bool(p.value)
            elif p.name == "sample_std":
                self.sample_std = float(p.value)
            elif p.name == "stale_after_s":
                self.stale_s = float(p.value)
        return SetParametersResult(successful=True)

    # --- acting -----------------------------------------------------------------------------------
    def _state_ok(self, now: float) -> bool:
        if self.state is None:
            return False
        age = now - self.state_t
        if age > self.stale_s:
            if not self.stale:
                self.stale = True
                self.get_logger().warning(f"/sim/state is {age:.2f} s old (stale_after_s {self.stale_s:g}): not acting")
            return False
        if self.stale:
            self.stale = False
            self.get_logger().info("/sim/state fresh again: acting")
        return True

    def act(self, state: np.ndarray) -> np.ndarray | None:
        """The joint targets for one /sim/state vector (updates the previous targets); None, logged and counted,
        when the observation or the targets are not finite (the previous targets then stay)."""
        t0 = time.perf_counter()
        ctrl = self.env.sim.set_full_state(state)
        obs = self.env.observer(self.env.sim.data)
        if not np.isfinite(obs).all():
            return self._skip("observation", obs)
        t1 = time.perf_counter()
        a = self.policy.act(obs)
        self.infer_ms = (time.perf_counter() - t1) * 1e3
        if not self.deterministic and self.sample_std > 0:
            a = np.clip(a + self.rng.normal(0.0, self.sample_std, a.shape), -1.0, 1.0)
        target = self.env.codec.decode(a.astype(np.float64), ctrl if self.target is None else self.target)
        if not np.isfinite(target).all():
            return self._skip("action", target)
        self.target = target
        self.step_ms = (time.perf_counter() - t0) * 1e3
        return self.target

    def _skip(self, what: str, values: np.ndarray) -> None:
        self.skipped += 1
        n = int((~np.isfinite(values)).sum())
        self.errors(what, f"not publishing /hand_model/actions: {n} non-finite values in the {what}")

    def _check_stale(self) -> None:
        self._state_ok(time.monotonic())

    def _act_and_publish(self, now: float) -> None:
        target = self.act(self.state)
        if target is None:
            return
        self.pub_actions.publish(rc.joint_state(self.hand.actuator_names, target, self.get_clock().now().nanoseconds))
        self.steps += 1
        self.sent.append(now)
        while self.sent and now - self.sent[0] > 1.0:
            self.sent.popleft()

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        while self.sent and now - self.sent[0] > 1.0:
            self.sent.popleft()
        state = "waiting" if self.state is None and not self.stale else ("stale" if self.stale else "ok")
        st = DiagnosticStatus(name="policy_node", hardware_id="policy")
        st.level = DiagnosticStatus.WARN if self.stale else DiagnosticStatus.OK
        st.message = f"state {state}, {'acting' if self.running else 'stopped'}, {len(self.sent)} Hz"
        st.values = [
            KeyValue(key=k, value=str(v))
            for k, v in (
                ("inference_ms", f"{self.infer_ms:.3f}"),
                ("step_ms", f"{self.step_ms:.3f}"),
                ("rate_hz", len(self.sent)),
                ("episode", self.episode),
                ("steps", self.steps),
                ("skipped", self.skipped),
                ("checkpoint", self.path.name),
                ("state", state),
                ("running", self.running),
            )
        ]
        arr = DiagnosticArray(header=rc.header(self.get_clock().now().nanoseconds))
        arr.status = [st]
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(PolicyNode, "policy_node", args)


if __name__ == "__main__":
    sys.exit(main())
