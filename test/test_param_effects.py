"""Every writable parameter of every node, set at runtime, has an observable effect (issue 13 item 6); every
numeric parameter carries a range in its descriptor; the audit table in docs/live_graph.md matches the nodes.

One process per node with writable parameters (sim_node, retarget_node, hpe_node, policy_node), each in its own
domain so that the test owns its inputs; the cases of a node share its process. The effects are read from the
published output (actions and their stamps, joint trajectories, markers, fitness), the node's log, or the
diagnostics (retarget_node reports the configuration its rebuilt optimiser holds). Rates are never compared with a
constant: a stream that follows its input is checked one output per input (by stamp), and a rate parameter by two
settings measured in the same run, as a ratio.
"""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from gail_policy.checkpoint import load_policy
from gail_policy.nodes.policy_node import PolicyNode
from hand_pose_estimator.nodes.camera_node import CameraNode, camera_info_msg
from hand_pose_estimator.nodes.hpe_node import HPENode
from hand_retarget_ros.method.parameters import FROM_SCENE, TABLE
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes.foxglove_node import FoxgloveNode
from hand_retarget_ros.ros.nodes.recorder_node import RecorderNode
from hand_retarget_ros.ros.nodes.retarget_node import RetargetNode
from hand_retarget_ros.ros.nodes.sim_node import SimNode
from hand_retarget_ros.ros.nodes.skeleton_player import SkeletonPlayer
from ros_helpers import (
    CONFIG,
    REPO,
    GraphProbe,
    NodeProcess,
    Sent,
    assert_one_output_per_input,
    publish_until_answered,
    random_domain_id,
    ros_env,
    write_params,
)

HAND = "hands/mpl_right.yaml"
FRAME = "camera_depth_optical_frame"
SIM = "hand_retarget_ros.ros.nodes.sim_node"
RETARGET = "hand_retarget_ros.ros.nodes.retarget_node"
HPE = "hand_pose_estimator.nodes.hpe_node"
POLICY = "gail_policy.nodes.policy_node"
DOCS = REPO / "docs" / "live_graph.md"


@pytest.fixture(scope="module")
def g(tmp_path_factory, hand_frame):
    tmp: Path = tmp_path_factory.mktemp("param_effects")
    d0 = random_domain_id()
    env_s, env_r, env_h, env_p = (ros_env((d0 + i - 1) % 100 + 1) for i in range(4))
    procs = dict(
        sim=NodeProcess(SIM, env_s, tmp / "sim.log", write_params(tmp / "sim.yaml", "sim_node")),
        rt=NodeProcess(
            RETARGET,
            env_r,
            tmp / "rt.log",
            write_params(tmp / "rt.yaml", "retarget_node", diagnostics_rate_hz=10.0),
        ),
        hpe=NodeProcess(HPE, env_h, tmp / "hpe.log", write_params(tmp / "hpe.yaml", "hpe_node")),
        pol=NodeProcess(POLICY, env_p, tmp / "pol.log", write_params(tmp / "pol.yaml", "policy_node")),
    )
    for p in procs.values():
        p.start()
    probes = dict(ps=GraphProbe(env_s, "probe_sim"), pr=GraphProbe(env_r, "probe_rt"))
    probes.update(ph=GraphProbe(env_h, "probe_hpe"), pp=GraphProbe(env_p, "probe_pol"))
    hand = HandModel(HAND, SceneConfig())
    s = Simulator(hand)
    shipped = load_policy(REPO / "models" / "grasp_policy.pt")
    ps, pr, ph, pp = probes["ps"], probes["pr"], probes["ph"], probes["pp"]
    w = SimpleNamespace(
        **procs,
        **probes,
        hand=hand,
        state=np.concatenate([s.get_state(), np.zeros(hand.n_act)]),
        keypoints=s.keypoints(),
        depth=hand_frame[0],
        intr=hand_frame[1],
        policy_state=np.asarray(shipped.heldout_initial_states[0], float),
        joints=ps.collect("/hand_model/joint_states", JointState),
        sim_act=ps.publisher("/hand_model/actions", JointState),
        actions=pr.collect("/hand_model/actions", JointState),
        rt_diag=pr.collect("/diagnostics", DiagnosticArray),
        targets=pr.collect("/retarget/target_markers", MarkerArray),
        skel_pub=pr.publisher("/hand_pose/skeleton", PoseArray),
        state_pub=pr.publisher("/sim/state", Float64MultiArray),
        skel=ph.collect("/hand_pose/skeleton", PoseArray),
        markers=ph.collect("/hand_pose/markers", MarkerArray),
        hpe_diag=ph.collect("/diagnostics", DiagnosticArray),
        img_pub=ph.publisher("/camera/depth/image_raw", Image, qos_profile_sensor_data),
        info_pub=ph.publisher("/camera/depth/camera_info", CameraInfo, qos_profile_sensor_data),
        pol_actions=pp.collect("/hand_model/actions", JointState),
        pol_diag=pp.collect("/diagnostics", DiagnosticArray),
        pol_state_pub=pp.publisher("/sim/state", Float64MultiArray),
    )
    try:
        w.joints.wait_for(1, timeout=40)
        pr.wait_for_topic("/hand_pose/skeleton", publishers=1, subscribers=1, timeout=40)
        pr.wait_for_topic("/sim/state", publishers=1, subscribers=1, timeout=10)
        ph.wait_for_topic("/camera/depth/image_raw", publishers=1, subscribers=1, timeout=40)
        pp.wait_for_topic("/sim/state", publishers=1, subscribers=1, timeout=40)
        yield w
    finally:
        for p in procs.values():
            p.stop()
        for p in probes.values():
            p.close()


def set_ok(probe: GraphProbe, node: str, **params: Any) -> float:
    """Set parameters one request each (in order); all must succeed. Returns the monotonic time after."""
    for k, v in params.items():
        res = probe.set_parameters(node, **{k: v})
        assert res[0].successful, (k, v, res[0].reason)
    return time.monotonic()


def diag(collector, name: str, since: float, predicate=lambda v: True, timeout: float = 15.0) -> dict[str, str]:
    """Values of the first ``name`` diagnostics status received after ``since`` that satisfies ``predicate``
    (on its values, with the status message under ``"_message"``)."""

    def vals(st) -> dict[str, str]:
        return {**{kv.key: kv.value for kv in st.values}, "_message": st.message}

    try:
        msg = collector.wait_for(
            1,
            timeout=timeout,
            since=since,
            predicate=lambda a: any(s.name == name and predicate(vals(s)) for s in a.status),
        )
    except AssertionError as e:  # say what the node did report instead
        seen = [
            vals(s) for m, t in zip(collector.msgs, collector.times) if t >= since for s in m.status if s.name == name
        ]
        raise AssertionError(f"{e}; the last {name} status since then: {seen[-1] if seen else None}") from None
    return next(vals(s) for s in msg.status if s.name == name)


def _now(probe: GraphProbe) -> int:
    return probe.node.get_clock().now().nanoseconds


def rate_over(collector, seconds: float, settle: float = 0.4) -> float:
    time.sleep(settle)
    t0 = time.monotonic()
    time.sleep(seconds)
    return collector.rate(t0, time.monotonic())


# --- retarget_node ---------------------------------------------------------------------------------


class Streams:
    """Skeletons (world frame, or empty = no hand) and /sim/state into retarget_node on probe timers."""

    def __init__(self, w, skeleton_hz: float = 10.0, state_hz: float = 30.0):
        self.w, self.empty, self.sent = w, False, Sent()
        self.skel = w.pr.timer(1.0 / skeleton_hz, self._skeleton)
        self.state = w.pr.timer(1.0 / state_hz, lambda: w.state_pub.publish(rc.float_array(w.state)))

    def _skeleton(self) -> None:
        pts = np.zeros((0, 3)) if self.empty else self.w.keypoints
        self.sent.publish(self.w.skel_pub, rc.points_to_pose_array(pts, _now(self.w.pr), "world"))

    def interval_s(self) -> float:
        """The median interval of the skeletons sent so far (s): the stream's rate as this run gives it."""
        return float(np.median(np.diff([s for _, s in self.sent.since(0)]))) * 1e-9

    def one_per_skeleton(self, what: str, seconds: float = 3.0, settle: float = 0.4) -> float:
        """Over ``seconds`` (after ``settle``): one action per skeleton sent, with its stamp."""
        time.sleep(settle)
        t0 = time.monotonic()
        time.sleep(seconds)
        return assert_one_output_per_input(self.w.actions, lambda: self.sent.since(0), t0, time.monotonic(), what=what)

    def stop(self) -> None:
        self.skel.cancel()
        self.state.cancel()


OPTIMISER_CASES = [  # (parameter, value, the diagnostics' value of the rebuilt optimiser)
    ("swarm", 6, "6"),
    ("iterations", 2, "2"),
    ("gating", False, "False"),
    ("w_pose", 0.5, "0.5"),
    ("w_task", 0.5, "0.5"),
    ("w_smooth", 0.1, "0.1"),
    ("grip_offset", 0.01, "0.01"),
    ("seed", 7, "7"),
    ("carry_held", False, "False"),
    ("verify_horizon", 0.05, "0.05"),
    ("verify_timestep", 0.0, "0"),
    ("verify_disturb", 0.0, "0"),
    ("verify_margin", 0.5, "0.5"),
    ("hold", True, "True"),
    ("release_distance", 0.08, "0.08"),
    ("release_frames", 5, "5"),
    ("horizon", 0.05, "0.05"),
    ("threads", 2, "2"),
    ("eval_mode", "physics", "physics"),
    ("method", "pso", "pso"),
]


def test_retarget_optimiser_parameters(g) -> None:
    """Each optimiser parameter rebuilds the Retargeter (its config in the diagnostics); swarm, iterations,
    gating, the weights and the physics check change what the PSO does."""
    w = g
    streams = Streams(w)
    try:
        for name, value, shown in OPTIMISER_CASES:
            since = set_ok(w.pr, "retarget_node", **{name: value})
            diag(w.rt_diag, "retarget_node", since, lambda v, n=name, s=shown: v.get(n) == s)
        # back to a cheap kinematic PSO, then the behaviour:
        # evaluations = swarm x (iterations + 1) + 1 (+ up to 4 checked)
        # sync: the full work on every frame, whatever the machine's speed (no budget cuts the counts below)
        set_ok(w.pr, "retarget_node", method="hybrid", eval_mode="kinematic", hold=False, w_smooth=0.0, sync=True)
        since = set_ok(w.pr, "retarget_node", verify_horizon=0.0) + 0.3
        v = diag(w.rt_diag, "retarget_node", since, lambda v: v["evaluations"] == "19")
        assert v["pso_iterations"] == "2" and v["gated"] == "False", v
        since = set_ok(w.pr, "retarget_node", swarm=10, iterations=1) + 0.3
        diag(w.rt_diag, "retarget_node", since, lambda v: v["evaluations"] == "21" and v["pso_iterations"] == "1")
        since = set_ok(w.pr, "retarget_node", verify_horizon=0.1, verify_margin=10.0) + 0.3  # checked however far
        diag(w.rt_diag, "retarget_node", since, lambda v: 21 < int(v["evaluations"]) <= 25)  # distinct candidates
        since = set_ok(w.pr, "retarget_node", verify_margin=0.001) + 0.3  # the neutral hand is far: not checked
        diag(w.rt_diag, "retarget_node", since, lambda v: v["evaluations"] == "21")
        # gating: the sim's own neutral hand has no fingertip near the object -> the gated (small) swarm
        since = set_ok(w.pr, "retarget_node", gating=True) + 0.3
        v = diag(w.rt_diag, "retarget_node", since, lambda v: v["gated"] == "True")
        assert int(v["evaluations"]) < 21, v
        # the weights: the skeleton is the sim's own keypoints (E_pose ~ 0), the hand is far from the object
        # (E_task = 1): E ~ 0 without w_task, > 0 with it
        set_ok(w.pr, "retarget_node", gating=False, verify_horizon=0.0, w_pose=1.0)
        since = set_ok(w.pr, "retarget_node", w_task=0.0) + 0.3
        diag(w.rt_diag, "retarget_node", since, lambda v: float(v["best_fitness"]) < 1e-6)
        since = set_ok(w.pr, "retarget_node", w_task=1.0) + 0.3
        diag(w.rt_diag, "retarget_node", since, lambda v: float(v["best_fitness"]) > 0.2)
    finally:
        streams.stop()
        set_ok(w.pr, "retarget_node", w_pose=0.2, w_task=0.8, swarm=5, iterations=1, verify_horizon=0.0, sync=False)
    assert w.rt.alive and "Traceback" not in w.rt.output()


def test_retarget_schedule_parameters(g) -> None:
    """budget_fraction, check_latency_ms, budget_ms, sync, method ik, diagnostics_rate_hz, empty_behavior,
    skeleton_timeout_s, state_timeout_s. retarget_node answers every skeleton once, in its callback, whatever the
    method, the budget or sync; the budget decides how much refinement fits, not how many actions come."""
    w = g
    keep = w.pr.get_parameters("retarget_node", ["swarm", "iterations", "gating", "hold", "verify_horizon"])
    streams = Streams(w, skeleton_hz=5.0)
    try:
        # the automatic budget: budget_fraction x the measured skeleton interval (two fractions, compared)
        set_ok(w.pr, "retarget_node", method="hybrid", budget_ms=0.0, budget_fraction=0.6, sync=False)
        streams.one_per_skeleton("hybrid, automatic budget")
        auto = float(diag(w.rt_diag, "retarget_node", time.monotonic(), lambda v: v["budget_ms"] != "nan")["budget_ms"])
        assert 0.8 <= auto / (0.6 * 1e3 * streams.interval_s()) <= 1.25, (auto, streams.interval_s())
        since = set_ok(w.pr, "retarget_node", budget_fraction=0.3)
        half = float(diag(w.rt_diag, "retarget_node", since, lambda v: float(v["budget_ms"]) < 0.8 * auto)["budget_ms"])
        assert 1.5 <= auto / half <= 2.5, (auto, half)
        # check_latency_ms: the check's own window past the budget (0 = none: the check fits the budget)
        since = set_ok(w.pr, "retarget_node", check_latency_ms=0.0)
        diag(w.rt_diag, "retarget_node", since, lambda v: float(v["check_window_ms"]) == 0.0)
        since = set_ok(w.pr, "retarget_node", check_latency_ms=28.0)
        diag(w.rt_diag, "retarget_node", since, lambda v: float(v["check_window_ms"]) >= 28.0)
        # budget_ms fixes it: a generous one cuts nothing, a tiny one cuts the refinement -- and every skeleton is
        # still answered; sync does the full work even under the tiny one. Evaluations = swarm x (iterations + 1) + 1
        set_ok(w.pr, "retarget_node", budget_fraction=0.6, swarm=5, iterations=3, gating=False, hold=False)
        since = set_ok(w.pr, "retarget_node", verify_horizon=0.0, budget_ms=1000.0) + 0.5
        big = diag(w.rt_diag, "retarget_node", since, lambda v: float(v["budget_ms"]) == 1000.0)
        assert big["cut"] == "none" and big["evaluations"] == "21", big
        since = set_ok(w.pr, "retarget_node", budget_ms=0.1)
        tiny = diag(w.rt_diag, "retarget_node", since, lambda v: float(v["budget_ms"]) == 0.1)
        assert tiny["cut"] != "none" and float(tiny["budget_used"]) > float(big["budget_used"]), (tiny, big)
        streams.one_per_skeleton("a tiny budget")
        t = set_ok(w.pr, "retarget_node", sync=True, swarm=6)  # 6 x 4 + 1: a full refinement of the new swarm
        diag(w.rt_diag, "retarget_node", t, lambda v: v["evaluations"] == "25")
        streams.one_per_skeleton("sync")
        set_ok(w.pr, "retarget_node", sync=False, budget_ms=0.0, method="ik")  # IK: no refinement at all
        streams.one_per_skeleton("ik")
        # diagnostics_rate_hz: two settings in this run, compared (10 Hz vs 2.5 Hz: 4x)
        set_ok(w.pr, "retarget_node", method="hybrid", diagnostics_rate_hz=10.0)
        fast = rate_over(w.rt_diag, 2.5)
        set_ok(w.pr, "retarget_node", diagnostics_rate_hz=2.5)
        slow = rate_over(w.rt_diag, 2.5)
        assert slow > 0 and 2.0 <= fast / slow <= 6.0, (fast, slow)
        set_ok(w.pr, "retarget_node", diagnostics_rate_hz=10.0)
        # empty skeletons: task_only answers each around the last actions, hold answers none
        streams.empty = True
        streams.one_per_skeleton("no hand, task_only")
        t = set_ok(w.pr, "retarget_node", empty_behavior="hold")
        time.sleep(1.5)
        held = {s for _, s in streams.sent.since(t)}
        assert len(held) >= 3 and not [m for m in w.actions.since(t) if rc.stamp_to_ns(m.header.stamp) in held]
        set_ok(w.pr, "retarget_node", empty_behavior="task_only")
        streams.one_per_skeleton("no hand, task_only again")
        streams.empty = False
        # skeleton_timeout_s: no skeleton for that long -> "skeleton stream stopped"; a lone skeleton gets exactly
        # one action (no timer goes on refining it)
        streams.skel.cancel()
        since = set_ok(w.pr, "retarget_node", skeleton_timeout_s=0.3)
        diag(w.rt_diag, "retarget_node", since, lambda v: v["_message"].startswith("skeleton stream stopped"))
        since = set_ok(w.pr, "retarget_node", skeleton_timeout_s=30.0)
        streams._skeleton()
        lone = streams.sent.since(0)[-1][1]
        w.actions.wait_for(1, timeout=15, since=since, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) == lone)
        v = diag(w.rt_diag, "retarget_node", time.monotonic() + 0.5)
        assert not v["_message"].startswith("skeleton stream stopped"), v["_message"]
        time.sleep(1.0)
        assert [rc.stamp_to_ns(m.header.stamp) for m in w.actions.since(since)] == [lone]
        streams.skel = w.pr.timer(0.2, streams._skeleton)
        # state_timeout_s: no more /sim/state -> stale after it; a long one: still tracking
        streams.state.cancel()
        since = set_ok(w.pr, "retarget_node", state_timeout_s=0.2)
        v = diag(w.rt_diag, "retarget_node", since + 0.5, lambda v: "stale" in v["_message"])
        set_ok(w.pr, "retarget_node", state_timeout_s=30.0)
        v = diag(w.rt_diag, "retarget_node", time.monotonic() + 0.3)
        assert "tracking" in v["_message"], v["_message"]
    finally:
        streams.stop()
        set_ok(w.pr, "retarget_node", state_timeout_s=0.5, skeleton_timeout_s=0.5, budget_ms=0.0, sync=False)
        set_ok(w.pr, "retarget_node", method="hybrid", budget_fraction=0.6, diagnostics_rate_hz=10.0, **keep)
    assert w.rt.alive


def test_retarget_camera_transform(g) -> None:
    """camera_position and camera_quat_wxyz move a camera-frame skeleton in the world (/retarget/target_markers)."""
    w = g
    got = w.pr.get_parameters("retarget_node", ["camera_position", "camera_quat_wxyz"])
    pos, quat = np.asarray(got["camera_position"]), np.asarray(got["camera_quat_wxyz"])
    cam_pts = CameraExtrinsics(pos, quat / np.linalg.norm(quat)).to_camera(w.keypoints)

    def world_points() -> np.ndarray:
        stamp = _now(w.pr)
        t = time.monotonic()
        w.skel_pub.publish(rc.points_to_pose_array(cam_pts, stamp, FRAME))
        m = w.targets.wait_for(
            1, timeout=5, since=t, predicate=lambda a: rc.stamp_to_ns(a.markers[0].header.stamp) == stamp
        )
        joints = next(mk for mk in m.markers if mk.type == Marker.SPHERE_LIST)
        return np.array([[p.x, p.y, p.z] for p in joints.points])

    try:
        assert np.allclose(world_points(), w.keypoints, atol=1e-6)
        set_ok(w.pr, "retarget_node", camera_position=(pos + [0.1, 0.0, -0.05]).tolist())
        assert np.allclose(world_points(), w.keypoints + [0.1, 0.0, -0.05], atol=1e-6)
        q2 = np.array([np.cos(0.2), 0.0, 0.0, np.sin(0.2)])  # 0.4 rad about world z, then the camera's
        q2 = np.array(
            [
                q2[0] * quat[0] - q2[3] * quat[3],
                q2[0] * quat[1] - q2[3] * quat[2],
                q2[0] * quat[2] + q2[3] * quat[1],
                q2[0] * quat[3] + q2[3] * quat[0],
            ]
        )
        set_ok(w.pr, "retarget_node", camera_position=pos.tolist(), camera_quat_wxyz=q2.tolist())
        want = CameraExtrinsics(pos, q2 / np.linalg.norm(q2)).to_world(cam_pts)
        assert np.allclose(world_points(), want, atol=1e-6)
        assert not np.allclose(want, w.keypoints, atol=1e-3)
    finally:
        set_ok(w.pr, "retarget_node", camera_position=pos.tolist(), camera_quat_wxyz=quat.tolist())


# --- sim_node ---------------------------------------------------------------------------------------


def test_sim_watchdog_timeout(g) -> None:
    w = g
    cmd = rc.joint_state(w.hand.actuator_names, w.hand.neutral_actions, _now(w.ps))
    set_ok(w.ps, "sim_node", watchdog_timeout_s=0.3)
    mark = len(w.sim.output())
    w.sim_act.publish(cmd)
    w.sim.wait_for_output(r"no /hand_model/actions for 0\.3 s: fingers relaxed", timeout=5, after=mark)
    set_ok(w.ps, "sim_node", watchdog_timeout_s=0.0)  # off
    mark = len(w.sim.output())
    w.sim_act.publish(cmd)
    w.sim.wait_for_output("actions resumed", timeout=5, after=mark)
    time.sleep(1.5)
    assert "relaxed" not in w.sim.output()[mark:]


def test_sim_snap_first_command(g) -> None:
    """snap true: the first command after a reset places the hand (no joint state on the way); false: it drives."""
    w = g
    h = w.hand
    i = h.actuator_names.index("base_x")
    target = h.neutral_actions.copy()
    target[i] = h.neutral_actions[i] + 0.05
    assert h.clip(target)[i] == pytest.approx(target[i])
    set_ok(w.ps, "sim_node", watchdog_timeout_s=0.0)

    def trajectory(snap: bool) -> np.ndarray:
        set_ok(w.ps, "sim_node", snap_first_command=snap)
        assert w.ps.call(Trigger, "/sim/reset", Trigger.Request()).success
        time.sleep(0.3)
        t = time.monotonic()
        w.sim_act.publish(rc.joint_state(h.actuator_names, target, _now(w.ps)))
        time.sleep(0.8)
        x = np.array([m.position[i] for m in w.joints.since(t)])
        return (x - h.neutral_actions[i]) / 0.05  # 0 = neutral, 1 = at the command

    snapped, driven = trajectory(True), trajectory(False)
    for x in (snapped, driven):
        assert abs(x[-1] - 1.0) < 0.1, x
    assert not ((snapped > 0.1) & (snapped < 0.9)).any(), snapped
    assert ((driven > 0.1) & (driven < 0.9)).any(), driven
    set_ok(w.ps, "sim_node", watchdog_timeout_s=0.5, snap_first_command=True)


# --- hpe_node ---------------------------------------------------------------------------------------


def _frame(w, stamp: int) -> PoseArray:
    """Publish one depth frame until its skeleton comes back."""
    info = camera_info_msg(w.intr, FRAME)
    info.header = rc.header(stamp, FRAME)
    img = rc.image(w.depth, "16UC1", stamp, FRAME)
    return publish_until_answered(
        lambda: (w.info_pub.publish(info), w.img_pub.publish(img)),
        w.skel,
        stamp,
        f"hpe_node does not answer:\n{w.hpe.tail()}",
    )


def test_hpe_parameters(g) -> None:
    w = g
    t = int(2.1e18)

    def markers_of(stamp: int) -> list:
        return [a for a in w.markers.msgs if rc.stamp_to_ns(a.markers[0].header.stamp) == stamp]

    set_ok(w.ph, "hpe_node", marker_radius=0.02)
    _frame(w, t)
    m = w.markers.wait_for(1, timeout=3, predicate=lambda a: rc.stamp_to_ns(a.markers[0].header.stamp) == t)
    assert {mk.scale.x for mk in m.markers if mk.type == Marker.SPHERE_LIST} == {0.04}
    set_ok(w.ph, "hpe_node", publish_markers=False)
    _frame(w, t + 1)
    time.sleep(0.3)
    assert not markers_of(t + 1)
    set_ok(w.ph, "hpe_node", publish_markers=True, marker_radius=0.007)
    _frame(w, t + 2)
    w.markers.wait_for(1, timeout=3, predicate=lambda a: rc.stamp_to_ns(a.markers[0].header.stamp) == t + 2)
    # diagnostics_rate_hz: two settings in this run, compared (8 Hz vs 2 Hz: 4x)
    set_ok(w.ph, "hpe_node", diagnostics_rate_hz=8.0)
    fast = rate_over(w.hpe_diag, 2.5)
    set_ok(w.ph, "hpe_node", diagnostics_rate_hz=2.0)
    slow = rate_over(w.hpe_diag, 2.5)
    assert slow > 0 and 2.0 <= fast / slow <= 6.0, (fast, slow)
    set_ok(w.ph, "hpe_node", diagnostics_rate_hz=1.0)
    assert w.hpe.alive


# --- policy_node ------------------------------------------------------------------------------------


def test_policy_parameters(g) -> None:
    """deterministic / sample_std: the finger targets (absolute) for one repeated state are equal or spread;
    stale_after_s: a 10 Hz state stream is stale for 0.05 s, fresh for 5 s."""
    w = g
    s = w.policy_state.copy()
    finger = ~w.hand.is_base

    def feed() -> None:
        s[0] += 1.0 / 30  # the next control step on the sim clock, the same physics state
        w.pol_state_pub.publish(rc.float_array(s))

    def fingers(seconds: float = 1.0) -> np.ndarray:
        time.sleep(0.3)
        t = time.monotonic()
        time.sleep(seconds)
        a = np.array([m.position for m in w.pol_actions.since(t)])
        assert len(a) >= 4, len(a)
        return a[:, finger]

    timer = w.pp.timer(0.1, feed)
    try:
        assert np.ptp(fingers(), axis=0).max() < 1e-9  # deterministic: the mean action
        set_ok(w.pp, "policy_node", deterministic=False, sample_std=0.3)
        wide = np.ptp(fingers(), axis=0)
        set_ok(w.pp, "policy_node", sample_std=0.02)
        narrow = np.ptp(fingers(), axis=0)
        assert np.median(wide) > 4 * np.median(narrow) > 0, (np.median(wide), np.median(narrow))
        set_ok(w.pp, "policy_node", sample_std=0.0)
        assert np.ptp(fingers(), axis=0).max() < 1e-9
        set_ok(w.pp, "policy_node", deterministic=True, sample_std=0.22)
        mark = len(w.pol.output())
        set_ok(w.pp, "policy_node", stale_after_s=0.05)  # a 10 Hz stream: stale between two states
        w.pol.wait_for_output(r"stale_after_s 0\.05\): not acting", timeout=5, after=mark)
        set_ok(w.pp, "policy_node", stale_after_s=5.0)
        time.sleep(0.3)
        mark = len(w.pol.output())
        v = diag(w.pol_diag, "policy_node", time.monotonic())
        time.sleep(1.0)
        assert v["state"] == "ok" and "not acting" not in w.pol.output()[mark:], v
    finally:
        timer.cancel()
        set_ok(w.pp, "policy_node", stale_after_s=0.5)
    assert w.pol.alive and "Traceback" not in w.pol.output()


def test_read_only_parameters_are_refused(g) -> None:
    w = g
    for probe, node, param in (
        (w.ps, "sim_node", {"publish_rate_hz": 30.0}),
        (w.pr, "retarget_node", {"publish_target_markers": False}),
        (w.ph, "hpe_node", {"refine": False}),
        (w.pp, "policy_node", {"seed": 3}),
    ):
        res = probe.set_parameters(node, **param)
        assert not res[0].successful and "read-only" in res[0].reason, (node, res[0].reason)


# --- descriptors and the audit table (no processes) -------------------------------------------------


def declared(cls: type[Node], **overrides: Any) -> dict[str, tuple[Any, Any]]:
    """name -> (default, descriptor) of every parameter the node class declares (built in-process in its own
    context; a class that then refuses the ``overrides`` counts: its declarations came first)."""
    seen: dict[str, tuple[Any, Any]] = {}

    class Spy(cls):
        def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
            if name not in RCLPY_PARAMETERS:
                seen[name] = (value, descriptor)
            return super().declare_parameter(name, value, descriptor, ignore_override)

    ctx = Context()
    rclpy.init(context=ctx, domain_id=random_domain_id())
    try:
        kwargs = {"parameter_overrides": [Parameter(k, value=v) for k, v in overrides.items()]} if overrides else {}
        node = Spy(context=ctx, **kwargs)
        node.destroy_node()
    except Exception as e:  # noqa: BLE001 - the refused overrides (ConfigError, BagError) end the build
        assert seen, f"{cls.__name__}: {e}"
    finally:
        rclpy.try_shutdown(context=ctx)
    return seen


def audit_table() -> dict[tuple[str, str], str]:
    """(node, parameter) -> writable column of the docs/live_graph.md audit table."""
    rows = {}
    for line in DOCS.read_text().splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[2] in ("yes", "no") and cells[0].endswith(("_node", "_player")):
            rows[(cells[0], cells[1])] = cells[2]
    return rows


#: declared by rclpy's Node itself
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
NODE_CLASSES = {
    "sim_node": (SimNode, {}),
    "retarget_node": (RetargetNode, {}),
    "recorder_node": (RecorderNode, {"topics": [""], "record_scene": False}),
    "skeleton_player": (SkeletonPlayer, {}),
    "camera_node": (CameraNode, {"source": "none-such"}),
    "hpe_node": (HPENode, {}),
    "policy_node": (PolicyNode, {}),
    "foxglove_node": (FoxgloveNode, {"address": "127.0.0.1:0"}),
}


def test_numeric_parameters_have_ranges_and_the_audit_table_is_complete() -> None:
    table = audit_table()
    missing = []
    for node, (cls, overrides) in NODE_CLASSES.items():
        params = declared(cls, **overrides)
        listed = set((yaml.safe_load((CONFIG / f"{node}.yaml").read_text())[node]["ros__parameters"]))
        assert listed <= set(params), (node, listed - set(params))
        for name, (default, d) in params.items():
            assert d is not None and d.description, (node, name)
            if isinstance(default, (int, float)) and not isinstance(default, bool):
                rng = d.floating_point_range if isinstance(default, float) else d.integer_range
                if len(rng) != 1:
                    missing.append(f"{node}.{name}")
            row = table.get((node, name))
            assert row is not None, f"{node}.{name} is not in the docs/live_graph.md parameter table"
            assert row == ("no" if d.read_only else "yes"), (node, name, row, d.read_only)
        assert {p for n, p in table if n == node} == set(params), node
    assert not missing, f"numeric parameters without a range: {missing}"


def test_retarget_node_declares_the_parameter_table() -> None:
    """One table (method/parameters.py) generates the node's declarations: names, defaults, ranges, read-only."""
    params = declared(RetargetNode)
    assert list(params) == [prm.name for prm in TABLE]
    for prm in TABLE:
        default, d = params[prm.name]
        assert d.description == prm.description and d.read_only == prm.read_only, prm.name
        if prm.default is not FROM_SCENE:
            assert default == prm.default, prm.name
        rng = [(r.from_value, r.to_value) for r in (*d.floating_point_range, *d.integer_range)]
        assert rng == ([] if prm.range is None else [prm.range]), prm.name
