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
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE, load_scene
from hand_retarget_ros.method.budget import BudgetConfig, Deadline, Lateness
from hand_retarget_ros.method.pso import PSOConfig
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter, Target
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.energies import EnergyWeights
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.sim import FULL_STATE
from hand_retarget_ros.model.skeleton import WORLD_FRAMES
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATEST_QOS, ConfigError, LogLimiter, declare, run_node
from hand_retarget_ros.validation import MAX_TIMESTEP, RATE_RANGE_HZ, reason_key, stamp_error

EMPTY_BEHAVIORS = ("task_only", "hold")
#: bounds of the energy weights
WEIGHT_RANGE = (0.0, 1e6)
DEFAULTS = RetargetConfig()  # the parameters' defaults (written once, in the core's dataclasses)
PARAMETERS = (
    "method",
    "eval_mode",
    "swarm",
    "iterations",
    "w_task",
    "w_pose",
    "horizon",
    "threads",
    "gating",
    "grip_offset",
    "w_smooth",
    "seed",
    "carry_held",
    "verify_horizon",
    "verify_timestep",
    "verify_disturb",
    "verify_margin",
    "hold",
    "release_distance",
    "release_frames",
    "empty_behavior",
    "skeleton_timeout_s",
    "state_timeout_s",
    "diagnostics_rate_hz",
    "camera_frame_id",
    "camera_position",
    "camera_quat_wxyz",
    "sync",
    "budget_ms",
    "budget_fraction",
    "lookahead",
)
# parameters whose change rebuilds the optimiser; the node's own ones are read on use
REBUILD = frozenset(PARAMETERS) - {
    "empty_behavior", "skeleton_timeout_s", "state_timeout_s", "diagnostics_rate_hz",
    "camera_frame_id", "camera_position", "camera_quat_wxyz", "sync", "budget_ms", "budget_fraction", "lookahead",
}  # fmt: skip
BUDGET = BudgetConfig()


def check_parameters(p: dict) -> str | None:
    """Why this parameter set cannot run, or None: the core configs' own checks (RetargetConfig and
    the configs in it, CameraExtrinsics) plus the node-only parameters'."""
    if p["empty_behavior"] not in EMPTY_BEHAVIORS:
        return f"empty_behavior must be one of {'|'.join(EMPTY_BEHAVIORS)}, got {p['empty_behavior']!r}"
    for k in ("skeleton_timeout_s", "state_timeout_s", "diagnostics_rate_hz"):
        if not (np.isfinite(p[k]) and p[k] > 0):
            return f"{k} must be > 0, got {p[k]}"
    try:
        budget_config(p)
    except ValueError as e:
        return str(e)
    try:
        retarget_config(p)
    except ValueError as e:
        return str(e)
    try:
        sk.CameraExtrinsics(np.asarray(p["camera_position"], float), np.asarray(p["camera_quat_wxyz"], float))
    except ValueError as e:  # its messages name `position` / `quat_wxyz`: the parameters are camera_*
        return f"camera_{e}"
    return None


def retarget_config(p: dict) -> RetargetConfig:
    pso = PSOConfig(swarm=p["swarm"], iterations=p["iterations"], gating=p["gating"], seed=p["seed"])
    w = EnergyWeights(w_pose=p["w_pose"], w_task=p["w_task"], w_smooth=p["w_smooth"])
    grip = None if p["grip_offset"] < 0 else p["grip_offset"]  # None: RetargetConfig's default (NaN: rejected)
    return RetargetConfig(
        method=p["method"],
        eval_mode=p["eval_mode"],
        horizon=p["horizon"],
        threads=p["threads"],
        pso=pso,
        weights=w,
        grip_offset=grip,
        carry_held=p["carry_held"],
        verify_horizon=p["verify_horizon"],
        verify_timestep=None if p["verify_timestep"] <= 0 else p["verify_timestep"],
        verify_disturb=p["verify_disturb"],
        verify_margin=p["verify_margin"],
        hold=p["hold"],
        release_distance=p["release_distance"],
        release_frames=p["release_frames"],
    )


def budget_config(p: dict) -> BudgetConfig:
    return BudgetConfig(budget_ms=p["budget_ms"], fraction=p["budget_fraction"])


def config_values(cfg: RetargetConfig) -> list[tuple[str, str]]:
    """The optimiser parameters as the running ``Retargeter`` holds them (parameter name, value), for the
    diagnostics: a runtime change shows there once the optimiser has been rebuilt with it. ``grip_offset`` is
    the effective value (-1 shows the core's default), ``verify_timestep`` 0 = the scene's."""
    return [
        ("eval_mode", cfg.eval_mode),
        ("swarm", str(cfg.pso.swarm)),
        ("iterations", str(cfg.pso.iterations)),
        ("w_task", f"{cfg.weights.w_task:g}"),
        ("w_pose", f"{cfg.weights.w_pose:g}"),
        ("horizon", f"{cfg.horizon:g}"),
        ("threads", str(cfg.threads)),
        ("gating", str(cfg.pso.gating)),
        ("grip_offset", f"{cfg.grip_offset:g}"),
        ("w_smooth", f"{cfg.weights.w_smooth:g}"),
        ("seed", str(cfg.pso.seed)),
        ("carry_held", str(cfg.carry_held)),
        ("verify_horizon", f"{cfg.verify_horizon:g}"),
        ("verify_timestep", f"{cfg.verify_timestep or 0.0:g}"),
        ("verify_disturb", f"{cfg.verify_disturb:g}"),
        ("verify_margin", f"{cfg.verify_margin:g}"),
        ("hold", str(cfg.hold)),
        ("release_distance", f"{cfg.release_distance:g}"),
        ("release_frames", str(cfg.release_frames)),
    ]


class RetargetNode(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (context, parameter_overrides, ...)."""
        super().__init__("retarget_node", **node_kwargs)
        hand_yaml = declare(self, "hand_yaml", DEFAULT_HAND, "hand-mapping YAML (path or relative to config/)", True)
        scene_yaml = declare(
            self, "scene_yaml", DEFAULT_SCENE, "scene YAML: object, table, timestep, camera->world transform", True
        )
        setup = load_scene(scene_yaml)
        scene, camera, cam_frame = setup.scene, setup.camera, setup.camera_frame_id
        d = DEFAULTS
        declare(self, "method", d.method, "ik | pso (around the previous solution) | hybrid (IK + PSO, Algorithm 1)")
        declare(self, "eval_mode", d.eval_mode, "particle evaluation: kinematic (FK only) | physics (rollouts)")
        declare(self, "swarm", d.pso.swarm, "PSO swarm size", int_range=(1, 10000))
        declare(
            self,
            "iterations",
            d.pso.iterations,
            "PSO iterations (upper bound; stops on a 1e-4 stall)",
            int_range=(0, 10000),
        )
        declare(self, "w_task", d.weights.w_task, "ω_task (eq. 3)", float_range=WEIGHT_RANGE)
        declare(self, "w_pose", d.weights.w_pose, "ω_pose (eq. 3)", float_range=WEIGHT_RANGE)
        declare(self, "horizon", d.horizon, "s simulated per particle in physics mode", float_range=(1e-3, 2.0))
        declare(
            self,
            "threads",
            d.threads,
            "native rollout threads of the physics evaluation and the physics check; 0 = one per CPU this process may "
            "use (taskset counts), at most 4",
            int_range=(0, 256),
        )
        declare(self, "gating", d.pso.gating, "full swarm only when > 2 fingertips are near the object")
        declare(
            self,
            "grip_offset",
            -1.0,
            "E_task optimum penetration (m); < 0: the core's default for "
            "eval_mode (RetargetConfig: the authors' 0.004)",
            float_range=(-1.0, 0.05),
        )
        declare(
            self,
            "w_smooth",
            d.weights.w_smooth,
            "temporal smoothness weight (not in the paper; 0 = off)",
            float_range=WEIGHT_RANGE,
        )
        declare(self, "seed", d.pso.seed, "PSO random seed", int_range=(0, 2**31 - 1))
        declare(
            self,
            "carry_held",
            d.carry_held,
            "kinematic evaluation: an object the hand holds (thumb + another digit or the palm touching) moves "
            "with the palm, so E_task does not hold the hand back while the operator lifts (not in the paper)",
        )
        declare(
            self,
            "verify_horizon",
            d.verify_horizon,
            "physics check (s): the IK actions, the PSO's optimum, the previous answer and the previous grip on the "
            "IK's arm are simulated this long from the sim's state and the lowest E after it is published; 0 = off "
            "(not in the paper)",
            float_range=(0.0, 2.0),
        )
        declare(
            self,
            "verify_timestep",
            d.verify_timestep or 0.0,
            "physics check's simulation step (s); 0 = the scene's timestep",
            float_range=(0.0, MAX_TIMESTEP),
        )
        declare(
            self,
            "verify_disturb",
            d.verify_disturb,
            "physics check: weight of the object-escape term (a candidate whose rollout pushes, rolls or drops the "
            "object away from the palm scores worse); 0 = rank by E alone (not in the paper)",
            float_range=WEIGHT_RANGE,
        )
        declare(
            self,
            "verify_margin",
            d.verify_margin,
            "physics check only while a palm or fingertip point, now or of a candidate, is this close to the "
            "object (m); farther, the swarm's answer is published unchecked",
            float_range=(0.001, 10.0),
        )
        declare(
            self,
            "hold",
            d.hold,
            "grasp latch: while the object is held, no gating and the fingers' PSO box centred on the grip "
            "(not in the paper)",
        )
        declare(
            self,
            "release_distance",
            d.release_distance,
            "grasp latch: an open hand has every IK tip this far (m)",
            float_range=(1e-3, 1.0),
        )
        declare(
            self,
            "release_frames",
            d.release_frames,
            "grasp latch: open for this many frames lets the grip go",
            int_range=(1, 100000),
        )
        declare(
            self,
            "empty_behavior",
            "task_only",
            "on 'no hand' (empty skeleton): task_only = E_task-only PSO around the last actions, "
            "base held; hold = publish nothing",
        )
        declare(
            self,
            "skeleton_timeout_s",
            0.5,
            "stop publishing when no skeleton arrived for this long (s)",
            float_range=(0.01, 60.0),
        )
        declare(
            self,
            "state_timeout_s",
            0.5,
            "a /sim/state older than this is stale: warned once, diagnostics say so (s)",
            float_range=(0.01, 60.0),
        )
        declare(self, "diagnostics_rate_hz", 1.0, "/diagnostics rate", float_range=RATE_RANGE_HZ)
        declare(
            self,
            "sync",
            False,
            "the full work on every skeleton, no time budget (as the offline replay does): actions then come at the "
            "optimiser's rate when it is slower than the skeletons",
        )
        declare(
            self,
            "budget_ms",
            BUDGET.budget_ms,
            "per-skeleton time budget for IK + refinement (ms); 0 = budget_fraction of the measured skeleton interval",
            float_range=(0.0, 10000.0),
        )
        declare(
            self,
            "budget_fraction",
            BUDGET.fraction,
            "automatic budget: this share of the skeleton interval (the rest is left to the other callbacks and nodes)",
            float_range=(0.01, 1.0),
        )
        declare(
            self,
            "lookahead",
            False,
            "delay compensation: roll the mirrored /sim/state forward by its age plus the expected compute time, "
            "holding the last actions, before refining against it (not in the paper)",
        )
        declare(self, "camera_frame_id", cam_frame, "skeleton frame the camera->world transform applies to", True)
        declare(
            self,
            "camera_position",
            camera.position.tolist(),
            "camera optical frame origin in the world (m); default from scene_yaml",
        )
        declare(
            self,
            "camera_quat_wxyz",
            camera.quat_wxyz.tolist(),
            "camera optical frame orientation in the world (w, x, y, z); default from scene_yaml",
        )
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
            "lookahead_ms": 0.0,
            "state_age_ms": float("nan"),
            "lateness_ms": float("nan"),
        }
        self.state_ages: deque[float] = deque(maxlen=60)  # age of the state each frame was refined against (ms)
        self.stamps: deque[int] = deque(maxlen=BUDGET.window)  # skeleton stamps (usable or empty): the stream's rate
        self.frame_log: deque[tuple[float, float, str]] = deque()  # (monotonic, budget share used, cuts)
        self.lateness = Lateness()  # backs the automatic budget off while frames start late (a loaded CPU)
        self.compute_s = 0.0  # running mean of a frame's compute time (s): the lookahead's share of the delay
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
            + (f"{p['budget_ms']:g} ms" if p["budget_ms"] > 0 else f"{p['budget_fraction']:g} x the skeleton interval")
            + (", sync (no budget)" if p["sync"] else "")
        )

    # --- parameters -------------------------------------------------------------------------------
    def _params(self, updates: list[Parameter] | None = None) -> dict:
        p = {k: self.get_parameter(k).value for k in PARAMETERS}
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
        self.state = s[: self.nstate]
        self.state_t = time.monotonic()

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

    def _on_skeleton(self, msg: PoseArray, info: Any) -> None:
        now = time.monotonic()
        t0 = time.perf_counter()
        # how long the message waited here before this callback (behind the previous frame, or for the CPU)
        received = int(info.get("received_timestamp") or 0) if isinstance(info, dict) else 0
        waited = (time.time_ns() - received) * 1e-9 if received else float("nan")
        stamp = rc.stamp_to_ns(msg.header.stamp)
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
                self._refine(stamp, t0, waited, task_only=True)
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
            target = self.rt.prepare(x)
        except ValueError as e:  # degenerate skeleton the validation let through
            self._skip(stamp, str(e))
            return
        self.stats["ik_ms"] = (time.perf_counter() - t_ik) * 1e3
        self.target = target
        self.hand_visible = True
        self.last_stamp = stamp
        self._refine(stamp, t0, waited)

    def _period_s(self) -> float | None:
        """Median interval of the recent skeleton stamps (s): the stream's rate, whatever this node's speed."""
        if len(self.stamps) < 2:
            return None
        d = np.diff(np.asarray(self.stamps, np.int64))
        d = d[d > 0]
        return float(np.median(d)) * 1e-9 if d.size else None

    # --- the target in the world (docs/contracts.md §2) ---------------------------------------------
    def _start_target_markers(self) -> None:
        on = declare(
            self,
            "publish_target_markers",
            True,
            "publish /retarget/target_markers: each skeleton as retargeted, in world (after camera->world)",
            True,
        )
        self.pub_target = self.create_publisher(MarkerArray, topics.TARGET_MARKERS, 10) if on else None

    def _publish_target_markers(self, x: np.ndarray, stamp: int) -> None:
        if self.pub_target is not None:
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

    def _refine(self, stamp: int, t0: float, waited: float = float("nan"), task_only: bool = False) -> None:
        """Refine the latest target against the latest state (without a state: its centre) within this frame's
        budget, counted from ``t0`` (the callback's start, IK included), and publish; ``waited``: how long the
        skeleton waited in this node before its callback (s), what backs the automatic budget off."""
        self._state_age()  # the stale warning, once, even without a diagnostics subscriber
        deadline = None
        if not self.p["sync"] and self.rt.cfg.method != "ik":
            period = self._period_s()
            self.stats["lateness_ms"] = waited * 1e3
            scale = self.lateness.update(waited, period)
            deadline = Deadline.after(budget_config(self.p).seconds(period, scale), t0)
        state = self.state
        if state is not None:
            self.stats["state_age_ms"] = (time.monotonic() - self.state_t) * 1e3
            self.state_ages.append(self.stats["state_age_ms"])
        if self.p["lookahead"] and state is not None and self.rt.pso is not None:
            ahead = time.monotonic() - self.state_t + self.compute_s
            state = self.rt.predict(state, self.last_actions, ahead)
            self.stats["lookahead_ms"] = ahead * 1e3
        t_ref = time.perf_counter()
        r = self.rt.refine(self.target, state, task_only, deadline)
        done = time.perf_counter()
        self.compute_s = 0.8 * self.compute_s + 0.2 * (done - t0) if self.compute_s else done - t0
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
            self.stats.update(budget_ms=(deadline.at - deadline.start) * 1e3, budget_used=used, cut=deadline.cuts())
            self.frame_log.append((time.monotonic(), used, deadline.cuts()))
        self._publish_actions(r.actions, stamp)

    def _publish_actions(self, actions: np.ndarray, stamp: int) -> None:
        if not np.isfinite(actions).all():  # never drive the sim with NaN / inf (the last actions stand)
            self.last_error = f"non-finite actions for stamp {stamp}: not published"
            self.errors("actions_nan", f"not publishing /hand_model/actions (stamp {stamp}): non-finite values")
            return
        self.last_actions = actions.copy()
        now = time.monotonic()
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
