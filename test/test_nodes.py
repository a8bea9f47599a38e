"""The live graph in real processes over Fast DDS (loopback, random domain): skeleton_player ->
retarget_node -> sim_node observed by the test's own rclpy node; bad input, bad parameters,
a killed and restarted retarget node. Plus the ros.convert message conversions."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from hand_pose_estimator.noise import HPENoise
from hand_pose_estimator.operator.synth_bag import synthesize
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros import topics
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.config import ConfigError
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import EXECUTOR_ENV, LATCHED_QOS, make_executor
from hand_retarget_ros.ros.nodes.sim_node import SimNode
from ros_helpers import (
    GraphProbe,
    NodeProcess,
    Sent,
    assert_one_output_per_input,
    random_domain_id,
    received_stamps,
    ros_env,
    wait_until,
    write_params,
)

DEFAULT_SWARM = RetargetConfig().pso.swarm  # the node default (config/retarget_node.yaml)

HAND = "hands/mpl_right.yaml"
FRAME = "camera_depth_optical_frame"
SIM = "hand_retarget_ros.ros.nodes.sim_node"
RETARGET = "hand_retarget_ros.ros.nodes.retarget_node"
PLAYER = "hand_retarget_ros.ros.nodes.skeleton_player"


# --- ros.convert ---------------------------------------------------------------------------------
def test_ros_conv_round_trips() -> None:
    pts = np.random.default_rng(0).normal(size=(21, 3))
    msg = rc.points_to_pose_array(pts, 1_700_000_000_123_456_789, FRAME)
    assert msg.header.frame_id == FRAME and rc.stamp_to_ns(msg.header.stamp) == 1_700_000_000_123_456_789
    assert np.array_equal(rc.pose_array_to_points(msg), pts) and msg.poses[0].orientation.w == 1.0
    assert rc.pose_array_to_points(PoseArray()).shape == (0, 3)
    js = rc.joint_state(["a", "b"], np.array([1.0, 2.0]), 5, velocity=np.array([3.0, 4.0]))
    names, pos = rc.joint_state_positions(js)
    assert names == ["a", "b"] and pos.tolist() == [1.0, 2.0] and list(js.velocity) == [3.0, 4.0]
    ps = rc.pose_stamped([1, 2, 3], [0.5, 0.5, 0.5, 0.5], 7)
    p, q = rc.pose_stamped_to_numpy(ps)
    assert p.tolist() == [1, 2, 3] and q.tolist() == [0.5] * 4 and ps.header.frame_id == "world"
    fa = rc.float_array(np.arange(5.0), "x")
    assert rc.float_array_to_numpy(fa).tolist() == list(range(5)) and fa.layout.dim[0].size == 5
    with pytest.raises(ValueError):
        rc.ns_to_stamp(-1)


def test_ros_conv_image_is_filled_without_an_element_walk() -> None:
    depth = (np.arange(480 * 640) % 65536).astype(np.uint16).reshape(480, 640)
    fast = []
    for _ in range(3):  # the best of three: one descheduling does not decide it
        t = time.perf_counter()
        img = rc.image(depth, "16UC1", 1, "cam")
        fast.append(time.perf_counter() - t)
    assert (img.height, img.width, img.step, len(img.data)) == (480, 640, 1280, 480 * 640 * 2)
    assert np.array_equal(rc.image_to_numpy(img, np.uint16), depth)
    # relative, in this run: the element walk (assigning the array to msg.data) is ~300x slower than frombytes
    walk = Image()
    t = time.perf_counter()
    walk.data = depth.reshape(-1).view(np.uint8)
    slow = time.perf_counter() - t
    assert bytes(walk.data) == bytes(img.data)
    assert min(fast) < 0.1 * slow, (min(fast), slow)
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[1, 2] = 7
    assert np.array_equal(rc.image_to_numpy(rc.image(rgb, "rgb8", 1, "c"), np.uint8, 3), rgb)


# --- the graph -----------------------------------------------------------------------------------
def names_of(msg: JointState) -> list[str]:
    return list(msg.name)


def ctrl_of(state: Float64MultiArray, n_act: int) -> np.ndarray:
    return np.asarray(state.data[-n_act:])


def retarget_diag(msg: DiagnosticArray) -> dict | None:
    for s in msg.status:
        if s.name == "retarget_node":
            return {"message": s.message, **{kv.key: kv.value for kv in s.values}}
    return None


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """sim_node + retarget_node (default parameters) running; a probe with collectors; a short bag."""
    tmp: Path = tmp_path_factory.mktemp("graph")
    cam = CameraExtrinsics()
    noisy = synthesize(HAND, SceneConfig(), OperatorConfig(seed=0), HPENoise(), cam)
    d, a, b = noisy.demo, 90, 210  # 2 s around the grasp: descend, close, squeeze, start of the lift
    bag = tmp / "short.mcap"
    t0 = 1_700_000_000_000_000_000
    with BagWriter(bag) as w:  # what write_synth_bag writes, plus two malformed frames (5 joints, NaN)
        w.write_pose_stamped("/object/pose", t0, d.object_pos, d.object_quat, "world")
        for k in range(a, b):
            pts = np.empty((0, 3)) if noisy.dropped[k] else noisy.noisy_cam[k]
            if k == a + 30:
                pts = pts[:5] if len(pts) else noisy.noisy_cam[k, :5]
            elif k == a + 31:
                pts = np.full((21, 3), np.nan)
            w.write_pose_array("/hand_pose/skeleton", t0 + int(d.stamps_ns[k] - d.stamps_ns[a]), pts, FRAME)
    env = ros_env()
    sim_params = write_params(tmp / "sim.yaml", "sim_node")
    rt_params = write_params(tmp / "rt.yaml", "retarget_node")
    sim = NodeProcess(SIM, env, tmp / "sim.log", sim_params).start()
    rt = NodeProcess(RETARGET, env, tmp / "rt.log", rt_params).start()
    probe = GraphProbe(env)
    g = SimpleNamespace(
        tmp=tmp,
        env=env,
        bag=bag,
        sim=sim,
        rt=rt,
        rt_params=rt_params,
        probe=probe,
        hand=HandModel(HAND, SceneConfig()),
        # a still hand in the air, fingers closed (late lift, noise-free), camera frame
        still=cam.to_camera(d.skeleton_world[240]),
        actions=probe.collect("/hand_model/actions", JointState),
        joints=probe.collect("/hand_model/joint_states", JointState),
        state=probe.collect("/sim/state", Float64MultiArray),
        diag=probe.collect("/diagnostics", DiagnosticArray),
        skel_pub=probe.publisher("/hand_pose/skeleton", PoseArray),
        skeletons=probe.collect("/hand_pose/skeleton", PoseArray),  # what the player (or the probe) sends
        sent=Sent(),  # skeletons the probe itself published
        act_pub=probe.publisher("/hand_model/actions", JointState),
    )
    try:
        g.joints.wait_for(1, timeout=30)
        g.diag.wait_for(
            1,
            timeout=30,
            predicate=lambda m: (r := retarget_diag(m)) is not None and "state from sim: yes" in r["message"],
        )
        g.probe.wait_for_topic("/hand_pose/skeleton", publishers=1, subscribers=1, timeout=10)  # probe <-> rt
        g.probe.wait_for_topic("/hand_model/actions", publishers=1, subscribers=1, timeout=10)  # probe <-> sim
        yield g
    finally:
        for n in (rt, sim):
            n.stop()
        probe.close()


def now_ns(g) -> int:
    return g.probe.node.get_clock().now().nanoseconds


def wait_quiet(c, seconds: float, timeout: float = 10.0) -> None:
    """Wait until collector ``c`` received nothing for ``seconds``."""
    wait_until(lambda: not c.times or time.monotonic() - c.times[-1] > seconds, timeout, "a quiet topic")


def stream_still_hand(g, hz: float = 30.0):
    """Publish the still hand skeleton at ``hz`` from the probe (restamped, logged in ``g.sent``); returns the
    timer."""
    return g.probe.timer(
        1.0 / hz, lambda: g.sent.publish(g.skel_pub, rc.points_to_pose_array(g.still, now_ns(g), FRAME))
    )


def test_player_drives_retarget_and_sim(graph) -> None:
    """skeleton_player -> retarget_node (hybrid PSO, 25x50) -> sim_node, seen by an independent subscriber."""
    g = graph
    params = write_params(
        g.tmp / "player.yaml", "skeleton_player", bag=str(g.bag), start_delay_s=0.3, wait_for_subscribers=1
    )
    t_start, start_ns = time.monotonic(), now_ns(g)
    player = NodeProcess(PLAYER, g.env, g.tmp / "player.log", params).start()
    try:
        first = g.actions.wait_for(1, timeout=30, since=t_start)
        t0 = time.monotonic()
        time.sleep(1.2)
        t1 = time.monotonic()
        assert player.wait(60) == 0, player.tail()
    finally:
        player.stop()
    assert names_of(first) == g.hand.actuator_names and len(first.position) == 29
    rate, skel_rate = g.actions.rate(t0, t1), g.skeletons.rate(t0, t1)
    diags = [r for m in g.diag.since(t0) if (r := retarget_diag(m))]
    print(f"actions at the subscriber: {rate:.1f} Hz for {skel_rate:.1f} Hz of skeletons; diagnostics: {diags[-1]}")
    # one action per skeleton (empty ones included: task_only), each stamped with its skeleton's stamp
    assert_one_output_per_input(g.actions, lambda: received_stamps(g.skeletons), t0, t1)
    # those stamps are the (restamped) source skeletons': of this run, not the bag's 2023 stamps
    stamps = [rc.stamp_to_ns(m.header.stamp) for m in g.actions.since(t0)]
    assert start_ns <= min(stamps) and max(stamps) <= now_ns(g)
    js = g.joints.since(t0)
    assert len(js) > 30 and names_of(js[-1]) == g.hand.actuator_names and len(js[-1].velocity) == 29
    assert "new /object/initial_pose" in g.sim.output()
    assert "published 118 frames, skipped 2 malformed" in player.output()
    assert "skipping frame 30" in player.output() and "skipping frame 31" in player.output()
    assert any(float(r["loop_rate_hz"]) > 0 for r in diags)


def test_retarget_node_survives_bad_skeletons(graph) -> None:
    g = graph
    good = g.still
    nonfinite, big = good.copy(), good.copy()
    nonfinite[3, 1], nonfinite[7, 2], big[0, 0] = np.nan, np.inf, 1e6
    cases = [(good[:5], "expected 21 joints"), (nonfinite, "NaN or inf"), (big, "exceed 10")]
    for pts, expect in cases:
        mark = len(g.rt.output())
        g.skel_pub.publish(rc.points_to_pose_array(pts, now_ns(g), FRAME))
        g.rt.wait_for_output(f"skipping /hand_pose/skeleton.*{expect}", timeout=5, after=mark)
    assert g.rt.alive
    stamp = now_ns(g)
    t = time.monotonic()
    g.skel_pub.publish(rc.points_to_pose_array(good, stamp, FRAME))
    msg = g.actions.wait_for(1, timeout=5, since=t, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) == stamp)
    assert np.isfinite(msg.position).all() and len(msg.position) == 29


def test_sim_node_survives_bad_actions(graph) -> None:
    g = graph
    wait_quiet(g.actions, 0.7)  # the retarget node has stopped publishing (no skeletons)
    h = g.hand
    names = list(h.actuator_names)
    a = h.neutral_actions.copy()
    k = names.index("index_MCP")
    a[k] = 1.2
    bad = [
        (names[:-1] + ["bogus_joint"], a, "unknown actuator names"),
        (names, a[:-1], "29 names but 28 positions"),
        (names, np.where(np.arange(29) == 10, np.nan, a), "non-finite positions"),
    ]
    for n, pos, expect in bad:
        mark = len(g.sim.output())
        g.act_pub.publish(rc.joint_state(n, pos, now_ns(g)))
        g.sim.wait_for_output(f"ignoring /hand_model/actions: {expect}", timeout=5, after=mark)
    assert g.sim.alive
    t = time.monotonic()
    g.act_pub.publish(rc.joint_state(names, a, now_ns(g)))
    g.state.wait_for(1, timeout=5, since=t, predicate=lambda m: abs(ctrl_of(m, 29)[k] - 1.2) < 1e-9)


def test_bad_parameters_at_startup(graph, tmp_path) -> None:
    """A clear one-line error and a non-zero exit code, no traceback (each in its own domain)."""
    env = ros_env()
    cases = [
        (RETARGET, {"method": "bogus"}, 2, "method must be one of ik|pso|hybrid"),
        (RETARGET, {"swarm": 0}, 2, "swarm out of range. Min: 1"),
        (RETARGET, {"budget_ms": -5.0}, 2, "budget_ms out of range"),
        (RETARGET, {"budget_fraction": -0.5}, 2, "budget_fraction out of range"),
        (SIM, {"publish_rate_hz": -1.0}, 2, "publish_rate_hz out of range Min: 0.1"),
        (PLAYER, {"bag": str(tmp_path / "missing.mcap")}, 2, "missing.mcap"),
    ]
    procs = []
    for i, (mod, over, code, expect) in enumerate(cases):
        name = mod.rsplit(".", 1)[1]
        params = write_params(tmp_path / f"p{i}.yaml", name, **over)
        procs.append((NodeProcess(mod, env, tmp_path / f"p{i}.log", params).start(), code, expect))
    for p, code, expect in procs:
        rc_ = p.wait(30)
        out = p.output()
        p.stop()
        assert rc_ == code and expect in out and "cannot start" in out, out
        assert "Traceback" not in out, out


def test_runtime_parameters(graph) -> None:
    """Invalid values are rejected with a reason and the node keeps running; valid ones apply live."""
    g = graph
    for params, reason in (
        ({"method": "bogus"}, "method must be one of"),
        ({"swarm": 0}, "swarm out of range. Min: 1"),
        ({"budget_ms": -1.0}, "budget_ms out of range"),
        ({"budget_fraction": 1.5}, "budget_fraction out of range"),
        ({"hand_yaml": "x.yaml"}, "read-only"),
    ):
        res = g.probe.set_parameters("retarget_node", **params)
        assert not res[0].successful and reason in res[0].reason, res[0].reason
    assert g.probe.get_parameters("retarget_node", ["method", "swarm"]) == {"method": "hybrid", "swarm": DEFAULT_SWARM}
    timer = stream_still_hand(g)
    try:
        res = g.probe.set_parameters("retarget_node", budget_ms=5.0, swarm=10)
        assert all(r.successful for r in res)
        assert g.probe.get_parameters("retarget_node", ["swarm", "budget_ms"]) == {"swarm": 10, "budget_ms": 5.0}
        g.actions.wait_for(1, timeout=10, since=time.monotonic())
        # the fixed budget is the one the frames get (the diagnostics report it)
        g.diag.wait_for(
            1,
            timeout=10,
            since=time.monotonic(),
            predicate=lambda m: (r := retarget_diag(m)) is not None and abs(float(r["budget_ms"]) - 5.0) < 1e-6,
        )
        # whatever the method or the budget: one action per skeleton, with its stamp
        for method in ("hybrid", "ik"):
            assert g.probe.set_parameters("retarget_node", method=method)[0].successful
            time.sleep(0.3)
            t0 = time.monotonic()
            time.sleep(1.5)
            assert_one_output_per_input(g.actions, lambda: g.sent.since(0), t0, time.monotonic(), what=method)
    finally:
        timer.cancel()
        g.probe.set_parameters("retarget_node", budget_ms=0.0, swarm=DEFAULT_SWARM, method="hybrid")
    assert g.rt.alive


def test_no_hand_task_only_and_hold(graph) -> None:
    """Empty skeletons: task_only refines around the last actions with the base held, one action per empty
    skeleton (stamped with it); hold publishes nothing."""
    g = graph
    stamps: list[int] = []
    sent = Sent()

    def empty() -> None:
        stamps.append(now_ns(g))
        sent.publish(g.skel_pub, rc.points_to_pose_array(np.empty((0, 3)), stamps[-1], FRAME))

    timer = stream_still_hand(g)
    try:
        g.actions.wait_for(5, timeout=10, since=time.monotonic())
    finally:
        timer.cancel()
    last_hand = np.asarray(g.actions.last().position)
    timer = g.probe.timer(1 / 30, empty)
    try:
        t = time.monotonic()
        msgs = [
            g.actions.wait_for(k, timeout=5, since=t, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) in stamps)
            for k in (1, 10)
        ]
        base = g.hand.is_base
        for m in msgs:
            assert np.allclose(np.asarray(m.position)[base], last_hand[base])
        t0 = time.monotonic()
        time.sleep(1.5)
        assert_one_output_per_input(g.actions, lambda: sent.since(0), t0, time.monotonic(), what="no-hand actions")
        assert g.probe.set_parameters("retarget_node", empty_behavior="hold")[0].successful
        t = time.monotonic()  # every empty skeleton sent from here on meets 'hold'
        time.sleep(1.0)
        held = {s for _, s in sent.since(t)}
        assert len(held) >= 3 and not [m for m in g.actions.since(t) if rc.stamp_to_ns(m.header.stamp) in held]
    finally:
        timer.cancel()
        g.probe.set_parameters("retarget_node", empty_behavior="task_only")


def test_killed_retarget_node_watchdog_and_restart(graph) -> None:
    """SIGKILL the retarget node mid-stream: the sim relaxes the fingers; a restarted node takes over."""
    g = graph
    h, n = g.hand, 29
    timer = stream_still_hand(g)
    try:
        g.actions.wait_for(10, timeout=20, since=time.monotonic())
        mark = len(g.sim.output())
        g.rt.kill()
        g.rt.proc.wait(5)
        last_action = g.actions.times[-1]  # what the sim's watchdog counts from (the probe got it too)
        g.sim.wait_for_output("fingers relaxed", timeout=15, after=mark)
        fingers = ~h.is_base
        relaxed = g.state.wait_for(
            1,
            timeout=10,
            since=last_action,
            predicate=lambda m: np.allclose(ctrl_of(m, n)[fingers], h.neutral_actions[fingers]),
        )
        ctrl = ctrl_of(relaxed, n)
        assert np.allclose(ctrl[fingers], h.neutral_actions[fingers])
        # not before the watchdog timeout (0.5 s): a lower bound, which a slower machine only makes later; half of
        # it leaves room for the probe receiving the last action later than the sim did
        t_relaxed = next(t for t, m in g.state.received() if t >= last_action and m is relaxed)
        assert t_relaxed - last_action > 0.25, t_relaxed - last_action

        t_restart = time.monotonic()
        g.rt.start()
        first = g.actions.wait_for(1, timeout=60, since=t_restart)
        q0 = np.asarray(g.joints.wait_for(1, timeout=10, since=time.monotonic()).position)
        g.sim.wait_for_output("actions resumed", timeout=15, after=mark)
        before = np.linalg.norm((q0 - np.asarray(first.position))[fingers])
        assert before > 0.3, "the still hand's fingers should be far from neutral"

        def converged() -> bool:  # the hand follows the restarted node's actions (a give-up limit, not a speed)
            target = np.asarray(g.actions.last().position)
            return np.linalg.norm((np.asarray(g.joints.last().position) - target)[fingers]) < 0.5 * before

        wait_until(converged, 20, "the fingers to close on the restarted node's actions")
        assert names_of(first) == h.actuator_names
    finally:
        timer.cancel()


def test_sim_reset_service_and_episode(graph) -> None:
    g = graph
    episodes = g.probe.collect("/sim/episode", Int32, LATCHED_QOS)
    before = episodes.wait_for(1, timeout=5).data  # transient local: the current episode at once
    res = g.probe.call(Trigger, "/sim/reset", Trigger.Request())
    assert res.success and res.message == f"episode {before + 1}"
    episodes.wait_for(1, timeout=5, predicate=lambda m: m.data == before + 1)
    g.sim.wait_for_output(f"scene reset \\(/sim/reset\\); episode {before + 1}", timeout=2)


def test_sim_node_resets_on_instability() -> None:
    """In-process: a NaN in the physics state resets the scene and starts a new episode; the node lives on."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=random_domain_id())
    try:
        node = SimNode(context=ctx)
        try:
            time.sleep(0.02)
            node._tick()
            assert node.episode == 0 and node.instabilities == 0
            node.sim.data.qpos[node.hand.act_qposadr[7]] = np.nan
            time.sleep(0.02)
            node._tick()
            assert node.episode == 1 and node.instabilities == 1
            assert np.isfinite(node.sim.data.qpos).all()
            time.sleep(0.02)
            node._tick()
            assert node.episode == 1
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_sim_node_display_topics_are_lazy() -> None:
    """In-process: /sim/markers and /hand_model/keypoints are built only while somebody subscribes (they cost more
    than the physics step); a subscriber then receives them, and /sim/state goes out either way."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=random_domain_id())
    try:
        node = SimNode(context=ctx)
        try:
            got: dict[str, list] = {"kp": [], "markers": [], "state": []}
            sub_state = node.create_subscription(Float64MultiArray, topics.SIM_STATE, got["state"].append, 10)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            node.scene_outputs.publish_markers()
            node._publish()
            for _ in range(20):
                ex.spin_once(timeout_sec=0.05)
            assert node.scene_outputs.marker_msg is None and not got["kp"]
            assert got["state"], "/sim/state is published without a display subscriber"
            node.create_subscription(PoseArray, topics.KEYPOINTS, got["kp"].append, 10)
            node.create_subscription(MarkerArray, topics.SIM_MARKERS, got["markers"].append, 10)
            deadline = time.monotonic() + 10
            while (not got["kp"] or not got["markers"]) and time.monotonic() < deadline:
                node.scene_outputs.publish_markers()
                node._publish()
                ex.spin_once(timeout_sec=0.05)
            assert got["markers"] and len(got["markers"][-1].markers) > 10
            assert got["kp"] and len(got["kp"][-1].poses) == 21
            node.destroy_subscription(sub_state)
            ex.shutdown(timeout_sec=0.5)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_executor_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    """The nodes' executor: the events executor by default, the single-threaded one by the environment or by
    name (the recorder's), and a clear error for an unknown one; a node spun in it serves its subscriptions."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=random_domain_id())
    try:
        monkeypatch.delenv(EXECUTOR_ENV, raising=False)
        events = make_executor(ctx)
        assert not isinstance(events, SingleThreadedExecutor)
        assert isinstance(make_executor(ctx, "single"), SingleThreadedExecutor)
        monkeypatch.setenv(EXECUTOR_ENV, "single")
        assert isinstance(make_executor(ctx), SingleThreadedExecutor)
        monkeypatch.setenv(EXECUTOR_ENV, "multi")
        with pytest.raises(ConfigError, match="expected one of events, single"):
            make_executor(ctx)
        node = rclpy.create_node("executor_probe", context=ctx)
        got: list[int] = []
        node.create_subscription(Int32, "executor_probe", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(Int32, "executor_probe", 10)
        events.add_node(node)
        end = time.monotonic() + 20.0
        while len(got) < 5 and time.monotonic() < end:
            pub.publish(Int32(data=len(got)))
            events.spin_once(timeout_sec=0.05)
        assert len(got) >= 5
        events.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
