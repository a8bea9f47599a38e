"""Bad-input campaign (docs/robustness.md): malformed messages, parameters and files against the live nodes and
the CLI. Every case asserts that the error was reported (a log line from the process, a refused parameter
with its reason, diagnostics, or an ``error:`` line) and that the node is still alive and serving afterwards.

Processes are shared: hpe_node, retarget_node and sim_node + recorder_node run once each, in three domains
(retarget_node alone, so that the test owns its /sim/state), and all start together. The start-up cases run
their processes in parallel.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from hand_pose_estimator.nodes.camera_node import camera_info_msg
from hand_retarget_ros import validation as va
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.model.storm import StormGuard
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS
from ros_helpers import (
    CONFIG,
    REPO,
    GraphProbe,
    NodeProcess,
    Sent,
    assert_one_output_per_input,
    publish_until_answered,
    ros_env,
    write_params,
)

HAND = "hands/mpl_right.yaml"
FRAME = "camera_depth_optical_frame"
HPE = "hand_pose_estimator.nodes.hpe_node"
CAMERA = "hand_pose_estimator.nodes.camera_node"
SIM = "hand_retarget_ros.ros.nodes.sim_node"
RETARGET = "hand_retarget_ros.ros.nodes.retarget_node"
RECORDER = "hand_retarget_ros.ros.nodes.recorder_node"
PLAYER = "hand_retarget_ros.ros.nodes.skeleton_player"


# --- core checks (no ROS) --------------------------------------------------------------------------


def test_validation_helpers() -> None:
    assert va.image_layout_error(320, 240, 640, 640 * 240, 2) is None
    assert "bytes of data but step x height" in va.image_layout_error(320, 240, 640, 640 * 240 + 2, 2)
    assert "truncated" in va.image_layout_error(320, 240, 641, 640 * 240, 2)
    assert va.image_layout_error(320, 240, 641, 641 * 240, 2) is None  # odd row padding is legal
    assert "absurd" in va.image_layout_error(10**6, 240, 2 * 10**6, 0, 2)
    assert va.intrinsics_error(320, 240, 285, 285, 160, 120) is None
    assert va.intrinsics_error(848, 480, 421, 421, 424, 240) is None  # a RealSense D435 depth stream
    for bad, why in (
        ((math.inf, 285, 160, 120), "fx must be finite"),
        ((1e9, 285, 160, 120), "implausible"),
        ((1e-6, 285, 160, 120), "implausible"),
        ((285, 285, 1e9, 120), "cx"),
        ((285, 60, 160, 120), "fx / fy"),
    ):
        assert why in va.intrinsics_error(320, 240, *bad), bad
    line = np.c_[np.linspace(0, 0.2, 21), np.zeros(21), np.zeros(21)]
    assert "collinear" in va.skeleton_shape_error(line)
    assert "stamp is 0" in va.stamp_error(0, None, 10**18)
    assert "backwards" in va.stamp_error(5, 6, 10)
    assert "future" in va.stamp_error(10**18 + 3600 * 10**9, None, 10**18)
    assert va.stamp_error(10**18, 10**18, 10**18) is None  # a repeated stamp is not out of order
    assert "below the table" in va.object_pose_error([0, 0, -0.5], [1, 0, 0, 0], 0.0, 0.035)
    assert "from the origin" in va.object_pose_error([1e6, 0, 0.035], [1, 0, 0, 0], 0.0, 0.035)
    assert va.timestep_error(-0.002) and va.timestep_error(5.0) and va.timestep_error(0.002) is None
    assert va.reason_key("fx 1e+09 px bad") == va.reason_key("fx 3 px bad") != va.reason_key("fy 3 px bad")


# --- the shared processes -------------------------------------------------------------------------


def _camera_info(intr, stamp: int, **change) -> CameraInfo:
    msg = camera_info_msg(intr, FRAME)
    msg.header = rc.header(stamp, FRAME)
    kk = list(msg.k)
    for name, idx in (("fx", 0), ("fy", 4), ("cx", 2), ("cy", 5)):
        if name in change:
            kk[idx] = change.pop(name)
    msg.k = kk
    for name, v in change.items():
        setattr(msg, name, v)
    return msg


@pytest.fixture(scope="module")
def world(tmp_path_factory, hand_frame):
    tmp: Path = tmp_path_factory.mktemp("bad_input")
    env_h, env_r, env_s = ros_env(), ros_env(), ros_env()  # three domains (drawn without replacement)
    hpe = NodeProcess(HPE, env_h, tmp / "hpe.log", write_params(tmp / "hpe.yaml", "hpe_node")).start()
    rt = NodeProcess(RETARGET, env_r, tmp / "rt.log", write_params(tmp / "rt.yaml", "retarget_node")).start()
    sim = NodeProcess(SIM, env_s, tmp / "sim.log", write_params(tmp / "sim.yaml", "sim_node")).start()
    rec_params = write_params(tmp / "rec.yaml", "recorder_node", output_dir=str(tmp / "bags"))
    rec = NodeProcess(RECORDER, env_s, tmp / "rec.log", rec_params).start()
    hand = HandModel(HAND, SceneConfig())
    s = Simulator(hand)
    ph, pr, ps = (GraphProbe(e, f"probe_{n}") for e, n in ((env_h, "hpe"), (env_r, "rt"), (env_s, "sim")))
    w = SimpleNamespace(
        tmp=tmp,
        depth=hand_frame[0],
        intr=hand_frame[1],
        hpe=hpe,
        rt=rt,
        sim=sim,
        rec=rec,
        ph=ph,
        pr=pr,
        ps=ps,
        hand=hand,
        state=np.concatenate([s.get_state(), np.zeros(hand.n_act)]),
        keypoints=s.keypoints(),  # a valid 21-joint skeleton in the world frame
        skel=ph.collect("/hand_pose/skeleton", PoseArray),
        markers=ph.collect("/hand_pose/markers", MarkerArray),
        hpe_diag=ph.collect("/diagnostics", DiagnosticArray),
        img_pub=ph.publisher("/camera/depth/image_raw", Image, qos_profile_sensor_data),
        info_pub=ph.publisher("/camera/depth/camera_info", CameraInfo, qos_profile_sensor_data),
        actions=pr.collect("/hand_model/actions", JointState),
        rt_diag=pr.collect("/diagnostics", DiagnosticArray),
        skel_pub=pr.publisher("/hand_pose/skeleton", PoseArray),
        state_pub=pr.publisher("/sim/state", Float64MultiArray),
        joints=ps.collect("/hand_model/joint_states", JointState),
        episode=ps.collect("/sim/episode", Int32, LATCHED_QOS),
        pose_pub=ps.publisher("/object/initial_pose", PoseStamped, LATCHED_QOS),
    )
    try:
        ph.wait_for_topic("/camera/depth/image_raw", publishers=1, subscribers=1, timeout=40)
        ph.wait_for_topic("/camera/depth/camera_info", publishers=1, subscribers=1, timeout=10)
        pr.wait_for_topic("/hand_pose/skeleton", publishers=1, subscribers=1, timeout=30)
        pr.wait_for_topic("/sim/state", publishers=1, subscribers=1, timeout=10)
        w.joints.wait_for(1, timeout=30)
        ps.wait_for_topic("/object/initial_pose", publishers=1, subscribers=1, timeout=10)
        yield w
    finally:
        for n in (hpe, rt, sim, rec):
            n.stop()
        for p in (ph, pr, ps):
            p.close()


def expect_log(node: NodeProcess, pattern: str, send, tries: int = 12, wait: float = 0.4) -> None:
    """Call ``send()`` until ``node`` logs ``pattern`` (best-effort topics drop; the log limiter holds a
    repeated reason back for up to 1 s)."""
    mark = len(node.output())
    for _ in range(tries):
        send()
        try:
            node.wait_for_output(pattern, timeout=wait, after=mark)
            return
        except AssertionError:
            if not node.alive:
                raise
    raise AssertionError(f"no log line {pattern!r}:\n{node.tail()}")


def refused(probe: GraphProbe, node: str, why: str, **param) -> None:
    res = probe.set_parameters(node, **param)
    assert not res[0].successful and why in res[0].reason, (param, res[0].reason)


def diag_of(collector, name: str, since: float, predicate=lambda s: True, timeout: float = 15.0):
    msg = collector.wait_for(
        1,
        timeout=timeout,
        since=since,
        predicate=lambda a: any(s.name == name and predicate(s) for s in a.status),
    )
    return next(s for s in msg.status if s.name == name)


def values(st) -> dict[str, str]:
    return {kv.key: kv.value for kv in st.values}


def rate_over(collector, seconds: float, settle: float = 0.5) -> float:
    """Messages per second received over ``seconds``, after ``settle`` s for a change to apply."""
    time.sleep(settle)
    t0 = time.monotonic()
    time.sleep(seconds)
    return collector.rate(t0, time.monotonic())


# --- hpe_node: images and camera_info ------------------------------------------------------------


def _image(depth: np.ndarray, stamp: int, **change) -> Image:
    msg = rc.image(depth, "16UC1", stamp, FRAME)
    for k, v in change.items():
        if k == "extra":
            msg.data.frombytes(b"\0" * v)
        elif k == "cut":
            msg.data = msg.data[:-v]
        else:
            setattr(msg, k, v)
    return msg


IMAGE_CASES = [
    ("data longer than step x height", dict(extra=2), "bytes of data but step x height"),
    ("data shorter than step x height", dict(cut=2), "truncated buffer"),
    (
        "step not a multiple of the pixel size",
        dict(step=641),
        "truncated buffer, 153600 bytes for 240 rows of step",
    ),
    ("step shorter than a row", dict(step=638), "step 638 < 320 x 2"),
    ("width 0", dict(width=0), "image is 0x240 but camera_info says 320x240"),
    ("height 100000", dict(height=100000), "image is 320x100000 but camera_info says"),
    ("encoding bgr8", dict(encoding="bgr8"), "unsupported encoding 'bgr8'"),
    ("encoding empty", dict(encoding=""), "unsupported encoding ''"),
    ("encoding 32FC1 with 16-bit data", dict(encoding="32FC1"), "step 640 < 320 x 4"),
]

INFO_CASES = [
    ("fx inf", dict(fx=math.inf), "fx must be finite, got inf"),
    ("fx NaN", dict(fx=math.nan), "fx must be finite, got nan"),
    ("fy NaN", dict(fy=math.nan), "fy must be finite, got nan"),
    ("fx 0", dict(fx=0.0), "fx 0 px is implausible"),
    ("fx negative", dict(fx=-285.0), "fx -285 px is implausible"),
    ("fx 1e9", dict(fx=1e9), "fx 1e\\+09 px is implausible"),
    ("fx 1e-6", dict(fx=1e-6), "fx 1e-06 px is implausible"),
    ("cx 1e9", dict(cx=1e9), "cx 1e\\+09 px lies far outside"),
    ("cy -1e4", dict(cy=-1e4), "cy -10000 px lies far outside"),
    ("fx / fy 10", dict(fx=285.0, fy=28.5), "fx / fy = 10 is implausible"),
    ("width 0", dict(width=0), "image size 0x240 outside"),
    ("size 10^6 px", dict(width=10**6, height=10**6), "image size 1000000x1000000 outside"),
    ("K all zeros", dict(k=[0.0] * 9), "fx 0 px is implausible"),
    ("lens distortion", dict(d=[0.1, 0, 0, 0, 0]), "lens distortion"),
]


def _good_skeleton(w, stamp: int) -> PoseArray:
    """Publish a good frame until its skeleton comes back: the node still serves."""
    info, img = _camera_info(w.intr, stamp), _image(w.depth, stamp)
    return publish_until_answered(
        lambda: (w.info_pub.publish(info), w.img_pub.publish(img)),
        w.skel,
        stamp,
        f"hpe_node no longer answers:\n{w.hpe.tail()}",
    )


def test_hpe_node_bad_images_and_camera_info(world) -> None:
    w = world
    t = int(2e18)
    _good_skeleton(w, t)
    for i, (_case, change, why) in enumerate(IMAGE_CASES):
        msg = _image(w.depth, t + i + 1, **change)
        expect_log(w.hpe, f"skipping depth frame \\(stamp {t + i + 1}\\): .*{why}", lambda m=msg: w.img_pub.publish(m))
    for i, (_case, change, why) in enumerate(INFO_CASES):
        msg = _camera_info(w.intr, t + 100 + i, **change)
        expect_log(w.hpe, f"ignoring /camera/depth/camera_info: .*{why}", lambda m=msg: w.info_pub.publish(m))
    assert w.hpe.alive
    since = time.monotonic()
    _good_skeleton(w, t + 1000)  # the last good camera_info still holds
    st = diag_of(w.hpe_diag, "hpe_node", since)
    v = values(st)
    assert int(v["skipped_frames"]) >= len(IMAGE_CASES) and int(v["rejected_camera_info"]) >= len(INFO_CASES), v
    assert v["last_error"].startswith("camera_info: ") and "lens distortion" in v["last_error"], v
    assert "Traceback" not in w.hpe.output()


def test_hpe_node_runtime_parameters(world) -> None:
    """Each writable parameter applies at once; out-of-range and read-only ones are refused with the reason."""
    w = world
    refused(w.ph, "hpe_node", "marker_radius out of range", marker_radius=0.0)
    refused(w.ph, "hpe_node", "marker_radius out of range", marker_radius=math.nan)
    refused(w.ph, "hpe_node", "diagnostics_rate_hz out of range", diagnostics_rate_hz=1e-12)
    refused(w.ph, "hpe_node", "read-only", checkpoint="x.pt")
    refused(w.ph, "hpe_node", "read-only", threads=4)
    t = int(2.1e18)
    assert all(r.successful for r in w.ph.set_parameters("hpe_node", marker_radius=0.02))
    _good_skeleton(w, t)
    m = w.markers.wait_for(1, timeout=3, predicate=lambda a: rc.stamp_to_ns(a.markers[0].header.stamp) == t)
    assert {mk.scale.x for mk in m.markers if mk.type == Marker.SPHERE_LIST} == {0.04}
    assert w.ph.set_parameters("hpe_node", publish_markers=False)[0].successful
    _good_skeleton(w, t + 1)
    time.sleep(0.3)
    assert not [a for a in w.markers.msgs if rc.stamp_to_ns(a.markers[0].header.stamp) == t + 1]
    assert w.ph.set_parameters("hpe_node", publish_markers=True, marker_radius=0.007)[0].successful
    # diagnostics_rate_hz: two settings in this run, compared (10 Hz vs 2.5 Hz: 4x)
    assert w.ph.set_parameters("hpe_node", diagnostics_rate_hz=10.0)[0].successful
    fast = rate_over(w.hpe_diag, 2.5)
    assert w.ph.set_parameters("hpe_node", diagnostics_rate_hz=2.5)[0].successful
    slow = rate_over(w.hpe_diag, 2.5)
    assert slow > 0 and 2.0 <= fast / slow <= 6.0, (fast, slow)
    assert w.ph.set_parameters("hpe_node", diagnostics_rate_hz=1.0)[0].successful
    assert w.hpe.alive


# --- retarget_node: skeletons, stamps, /sim/state, parameters ------------------------------------


def _now(probe: GraphProbe) -> int:
    return probe.node.get_clock().now().nanoseconds


def _skeleton(w, stamp: int, pts: np.ndarray | None = None) -> PoseArray:
    return rc.points_to_pose_array(w.keypoints if pts is None else pts, stamp, "world")


def _actions_for(w, stamp: int, timeout: float = 5.0) -> JointState:
    t = time.monotonic()
    for _ in range(int(timeout / 0.5)):
        w.skel_pub.publish(_skeleton(w, stamp))
        try:
            return w.actions.wait_for(
                1, timeout=0.5, since=t, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) == stamp
            )
        except AssertionError:
            continue
    raise AssertionError(f"retarget_node no longer answers:\n{w.rt.tail()}")


def test_retarget_node_bad_skeletons_and_stamps(world) -> None:
    w = world
    _actions_for(w, _now(w.pr))
    line = np.c_[np.linspace(0, 0.2, 21), np.zeros(21), np.full(21, 0.2)]
    same = np.tile([0.0, 0.0, 0.2], (21, 1))
    nan = w.keypoints.copy()
    nan[4, 2] = np.nan
    cases = [
        ("21 collinear joints", lambda: _skeleton(w, _now(w.pr), line), "collinear"),
        ("21 coincident joints", lambda: _skeleton(w, _now(w.pr), same), "coincident joints"),
        ("a NaN joint", lambda: _skeleton(w, _now(w.pr), nan), "NaN or inf"),
        ("joints 1 km away", lambda: _skeleton(w, _now(w.pr), w.keypoints + 1000.0), "exceed 10"),
        ("20 joints", lambda: _skeleton(w, _now(w.pr), w.keypoints[:20]), "expected 21 joints"),
        ("stamp 0", lambda: _skeleton(w, 0), "stamp is 0"),
        ("stamp an hour ahead", lambda: _skeleton(w, _now(w.pr) + 3600 * 10**9), "in the future"),
    ]
    for _case, make, why in cases:
        expect_log(w.rt, f"skipping /hand_pose/skeleton .*{why}", lambda make=make: w.skel_pub.publish(make()))
    # going backwards: a good frame, then one 1 s older
    now = _now(w.pr)
    _actions_for(w, now)
    time.sleep(1.1)  # past the log limiter's period for the "backwards" reason the future stamp caused
    # once: a repeat would be in order after it (the previous stamp received is the reference)
    expect_log(
        w.rt,
        "skipping /hand_pose/skeleton .*goes backwards by 1 s",
        lambda: w.skel_pub.publish(_skeleton(w, now - 10**9)),
        tries=1,
        wait=3.0,
    )
    time.sleep(0.2)
    assert not [m for m in w.actions.msgs if rc.stamp_to_ns(m.header.stamp) in (0, now - 10**9)]
    since = time.monotonic()
    _actions_for(w, _now(w.pr))
    v = values(diag_of(w.rt_diag, "retarget_node", since))
    assert int(v["dropped_skeletons"]) >= len(cases) + 1 and "backwards" in v["last_error"], v
    assert w.rt.alive and "Traceback" not in w.rt.output()


def test_retarget_node_bad_and_stale_sim_state(world) -> None:
    w = world
    expect_log(w.rt, "ignoring /sim/state of 5 values", lambda: w.state_pub.publish(rc.float_array(np.zeros(5))))
    bad = w.state.copy()
    bad[3] = np.inf
    expect_log(w.rt, "ignoring /sim/state with non-finite", lambda: w.state_pub.publish(rc.float_array(bad)))
    # one good state, then none: stale after state_timeout_s (0.5 s); warned once; never "tracking"
    stream = w.pr.timer(1 / 30, lambda: w.skel_pub.publish(_skeleton(w, _now(w.pr))))
    try:
        w.state_pub.publish(rc.float_array(w.state))
        w.rt.wait_for_output("/sim/state is stale", timeout=5)
        since = time.monotonic()
        st = diag_of(w.rt_diag, "retarget_node", since)
        assert "stale" in st.message and "tracking" not in st.message, st.message
        assert float(values(st)["sim_state_age_s"]) > 0.5
        # fresh states again: tracking
        feed = w.pr.timer(1 / 30, lambda: w.state_pub.publish(rc.float_array(w.state)))
        try:
            w.rt.wait_for_output("/sim/state is fresh again", timeout=5)
            st = diag_of(w.rt_diag, "retarget_node", time.monotonic(), lambda s: "tracking" in s.message)
            assert "state from sim: yes" in st.message
            # a longer state_timeout_s applies at once (writable, read on use)
            assert w.pr.set_parameters("retarget_node", state_timeout_s=30.0)[0].successful
        finally:
            feed.cancel()
        time.sleep(1.5)
        st = diag_of(w.rt_diag, "retarget_node", time.monotonic())
        assert "tracking" in st.message, st.message
        assert w.rt.output().count("/sim/state is stale") == 1  # once, not per tick
    finally:
        stream.cancel()
        w.pr.set_parameters("retarget_node", state_timeout_s=0.5)
    assert w.rt.alive


def test_retarget_node_runtime_parameters(world) -> None:
    w = world
    for param, why in (
        ({"budget_ms": -1.0}, "budget_ms out of range"),
        ({"budget_ms": math.inf}, "budget_ms out of range"),
        ({"budget_ms": math.nan}, "budget_ms out of range"),
        ({"budget_fraction": -0.1}, "budget_fraction out of range"),
        ({"budget_fraction": math.nan}, "budget_fraction out of range"),
        ({"diagnostics_rate_hz": 1e6}, "diagnostics_rate_hz out of range"),
        ({"swarm": 10**6}, "swarm out of range"),
        ({"horizon": -1.0}, "horizon out of range"),
        ({"state_timeout_s": 0.0}, "state_timeout_s out of range"),
        ({"camera_position": [0.0, math.nan, 0.4]}, "camera_position must be 3 finite values"),
        ({"scene_yaml": "other.yaml"}, "read-only"),
    ):
        refused(w.pr, "retarget_node", why, **param)
    # effects: the budget, the method, the diagnostics rate, the camera transform
    sent = Sent()
    stream = w.pr.timer(1 / 30, lambda: sent.publish(w.skel_pub, _skeleton(w, _now(w.pr))))
    try:
        # a fixed budget applies (the diagnostics report it) and the actions still answer every skeleton
        assert w.pr.set_parameters("retarget_node", budget_ms=8.0)[0].successful
        v = values(
            diag_of(
                w.rt_diag, "retarget_node", time.monotonic(), lambda s: float(values(s).get("budget_ms", "nan")) == 8.0
            )
        )
        assert float(v["budget_used"]) >= 0 and v["cut"], v
        t0 = time.monotonic()
        time.sleep(1.5)
        assert_one_output_per_input(w.actions, lambda: sent.since(0), t0, time.monotonic())
        # diagnostics_rate_hz: two settings in this run, compared (8 Hz vs 2 Hz: 4x); the method applies
        assert w.pr.set_parameters("retarget_node", method="ik", diagnostics_rate_hz=8.0)[0].successful
        fast = rate_over(w.rt_diag, 2.5)
        assert values(w.rt_diag.last().status[0])["method"] == "ik"
        assert w.pr.set_parameters("retarget_node", diagnostics_rate_hz=2.0)[0].successful
        slow = rate_over(w.rt_diag, 2.5)
        assert slow > 0 and 2.0 <= fast / slow <= 6.0, (fast, slow)
    finally:
        stream.cancel()
    base = np.asarray(_actions_for(w, _now(w.pr)).position)  # world-frame skeleton: the camera does not apply
    got = w.pr.get_parameters("retarget_node", ["camera_position", "camera_quat_wxyz"])
    pos, quat = got["camera_position"], got["camera_quat_wxyz"]
    # the same points in the camera frame: shifting the camera by dx shifts the world skeleton by dx
    cam_pts = CameraExtrinsics(np.asarray(pos), np.asarray(quat) / np.linalg.norm(quat)).to_camera(w.keypoints)
    cam = rc.points_to_pose_array(cam_pts, 0, FRAME)

    def base_x(shift: float) -> float:
        assert w.pr.set_parameters("retarget_node", camera_position=[pos[0] + shift, pos[1], pos[2]])[0].successful
        stamp = _now(w.pr)
        cam.header.stamp = rc.ns_to_stamp(stamp)
        t = time.monotonic()
        w.skel_pub.publish(cam)
        m = w.actions.wait_for(1, timeout=5, since=t, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) == stamp)
        return float(m.position[0])

    moved = base_x(0.1) - base_x(0.0)
    assert abs(moved - 0.1) < 0.02, moved  # base_x follows the camera's shift
    assert np.isfinite(base).all()
    w.pr.set_parameters("retarget_node", camera_position=list(pos), method="hybrid", budget_ms=0.0)
    w.pr.set_parameters("retarget_node", diagnostics_rate_hz=1.0)
    assert w.rt.alive


# --- sim_node and recorder_node -------------------------------------------------------------------


def test_sim_node_bad_initial_poses_and_parameters(world) -> None:
    w = world
    ep0 = w.episode.wait_for(1, timeout=5).data

    def pose(pos, quat=(1.0, 0.0, 0.0, 0.0)):
        return rc.pose_stamped(np.asarray(pos, float), np.asarray(quat, float), _now(w.ps), "world")

    for _case, msg, why in (
        ("x = 1e6 m", pose([1e6, 0, 0.035]), "from the origin"),
        ("below the table", pose([0, 0, -0.5]), "below the table top"),
        ("NaN position", pose([math.nan, 0, 0.035]), "position must be 3 finite values"),
        ("zero quaternion", pose([0, 0, 0.035], (0, 0, 0, 0)), "quaternion must be 4 finite values"),
    ):
        expect_log(w.sim, f"ignoring /object/initial_pose: .*{why}", lambda m=msg: w.pose_pub.publish(m))
    time.sleep(0.3)
    assert w.episode.last().data == ep0  # no reset for a refused pose
    w.pose_pub.publish(pose([0.05, 0.0, 0.035]))
    w.episode.wait_for(1, timeout=5, predicate=lambda m: m.data > ep0)
    for param, why in (
        ({"watchdog_timeout_s": -1.0}, "watchdog_timeout_s out of range"),
        ({"watchdog_timeout_s": math.nan}, "watchdog_timeout_s out of range"),
        ({"publish_rate_hz": 30.0}, "read-only"),
    ):
        refused(w.ps, "sim_node", why, **param)
    # watchdog_timeout_s applies at once: one action, then the fingers relax after 0.2 s
    assert w.ps.set_parameters("sim_node", watchdog_timeout_s=0.2, snap_first_command=False)[0].successful
    act = w.ps.publisher("/hand_model/actions", JointState)
    mark = len(w.sim.output())
    act.publish(rc.joint_state(w.hand.actuator_names, w.hand.neutral_actions, _now(w.ps)))
    m = w.sim.wait_for_output(r"relax", timeout=5, after=mark)
    assert m is not None
    t = time.monotonic()
    w.joints.wait_for(3, timeout=5, since=t)
    w.ps.set_parameters("sim_node", watchdog_timeout_s=0.5, snap_first_command=True)
    assert w.sim.alive and "Traceback" not in w.sim.output()


# --- round two: absurd magnitudes and reset storms (issue 28) --------------------------------------

F1_QUAT = (1e200, 1e200, 0.0, 0.0)  # finite and non-zero, but its plain norm overflows to inf
#: sim_node whose physics blows up (a NaN joint before every step) while the file $SIM_FAULT_FILE exists: a start
#: that no reset cures, which the input checks cannot produce any more
FAULTY_SIM = """import os
import sys

import mujoco

_step = mujoco.mj_step


def mj_step(m, d, *args):
    if os.path.exists(os.environ["SIM_FAULT_FILE"]):
        d.qpos[0] = float("nan")
    _step(m, d, *args)


mujoco.mj_step = mj_step
from hand_retarget_ros.ros.nodes.sim_node import main  # noqa: E402

sys.exit(main())
"""


def test_magnitude_validation_helpers() -> None:
    r = math.sqrt(0.5)
    np.testing.assert_allclose(va.unit_quaternion(F1_QUAT), [r, r, 0, 0])
    np.testing.assert_allclose(va.unit_quaternion([1e-300, 0, 0, 0]), [1, 0, 0, 0])
    assert va.unit_quaternion([0, 0, 0, 0]) is None and va.unit_quaternion([math.inf, 0, 0, 0]) is None
    assert va.object_pose_error([0, 0, 0.035], F1_QUAT, 0.0, 0.035) is None  # normalisable: usable
    assert "from the origin" in va.object_pose_error([1e200, 0, 0.035], [1, 0, 0, 0])
    hand = HandModel(HAND, SceneConfig())
    sim = Simulator(hand)
    sim.reset(np.array([0, 0, 0.035]), np.array(F1_QUAT))
    assert np.isfinite(sim.data.qpos).all()
    bounds = sim.state_bounds()
    good = np.concatenate([sim.get_state(), sim.data.ctrl[hand.act_ids]])
    assert va.full_state_error(good, bounds) is None
    qa, nq, joint = 1 + hand.object_qposadr, hand.model.nq, hand.model.joint(int(hand.act_joint_ids[7])).name

    def changed(idx, v) -> np.ndarray:
        s = good.copy()
        s[idx] = v
        return s

    for state, why in (
        (np.full(sim.full_state_size, 1e308), "out of bounds (101 of 101 values): the first time = 1e+308"),
        (good[:-1], "100 values, expected 101"),
        (changed(5, math.nan), "non-finite (1 of 101 values)"),
        (changed(1 + hand.act_qposadr[7], 10.0), f"the first joint {joint} = 10 outside"),
        (changed(qa, 1e3), "the first object_free position x = 1000 outside [-5, 5]"),
        (changed(slice(qa + 3, qa + 7), 0.9), "object_free quaternion (from index 33) has norm 1.8"),
        (changed(1 + nq + 3, 1e6), "velocity base_rz [3] = 1e+06 outside [-100, 100]"),
        (changed(-1, 1e308), "the first ctrl pinky_DIP = 1e+308"),
    ):
        assert why in (va.full_state_error(state, bounds) or ""), (why, va.full_state_error(state, bounds))
    names, lo, hi = hand.actuator_names, hand.lower, hand.upper
    assert va.action_range_error(hand.neutral_actions, lo, hi, names) is None
    far = hand.neutral_actions.copy()
    far[3] = 1e308
    assert f"(1 of 29 values): the farthest {names[3]} = 1e+308" in va.action_range_error(far, lo, hi, names)
    assert "duplicate" in va.joint_command_error(["a", "a"], np.zeros(2), {"a"})
    assert "unknown" in va.joint_command_error(["b"], np.zeros(1), {"a"})
    assert "non-finite" in va.joint_command_error(["a"], np.array([math.inf]), {"a"})
    # the storm guard: 5 unstable resets within 2 s trip it, once; one a second never does
    g = StormGuard(5, 2.0)
    assert not any(g.unstable(float(t)) for t in range(10))
    assert [g.unstable(20 + 0.1 * i) for i in range(5)] == [False] * 4 + [True]
    assert g.held and g.reason == "5 unstable resets within 2 s" and not g.unstable(20.6) and g.trips == 1
    assert g.release() and not g.held and not g.release()
    assert not any(g.unstable(21 + 0.1 * i) for i in range(4))  # counting starts again after a release


def _lone_graph(tmp: Path, env: dict[str, str], module: str = SIM) -> tuple[NodeProcess, GraphProbe, SimpleNamespace]:
    """A sim_node of the test's own (not the shared world's, which a storm would spoil) and a probe on its domain."""
    params = write_params(tmp / "sim.yaml", "sim_node", marker_rate_hz=0.0, tf_rate_hz=0.0)
    sim = NodeProcess(module, env, tmp / "sim.log", params).start()
    p = GraphProbe(env, "probe_lone")
    c = SimpleNamespace(
        episode=p.collect("/sim/episode", Int32, LATCHED_QOS),
        states=p.collect("/sim/state", Float64MultiArray, 100),
        diag=p.collect("/diagnostics", DiagnosticArray),
        actions=p.collect("/hand_model/actions", JointState),
        pose_pub=p.publisher("/object/initial_pose", PoseStamped, LATCHED_QOS),
        state_pub=p.publisher("/sim/initial_state", Float64MultiArray, LATCHED_QOS),
    )
    return sim, p, c


def test_sim_and_policy_nodes_absurd_magnitudes(tmp_path: Path) -> None:
    """F1 (a pose whose quaternion is 1e200s) is normalised, F2 (101 x 1e308 as /sim/initial_state) is refused;
    no reset loop, a bounded log, every /sim/state in bounds; policy_node refuses the F2 vector as a /sim/state
    and publishes finite actions only."""
    env = ros_env()
    pol_params = write_params(tmp_path / "policy.yaml", "policy_node", REPO / "config" / "policy_node.yaml")
    pol = NodeProcess("gail_policy.nodes.policy_node", env, tmp_path / "policy.log", pol_params).start()
    sim, p, c = _lone_graph(tmp_path, env)
    intruder = GraphProbe(env, "probe_intruder")
    try:
        bad_state = intruder.publisher("/sim/state", Float64MultiArray)
        hand = HandModel(HAND, SceneConfig())
        bounds, qa = Simulator(hand).state_bounds(), 1 + hand.object_qposadr
        c.actions.wait_for(1, timeout=120)  # policy_node acting on the sim's states
        p.wait_for_topic("/object/initial_pose", publishers=1, subscribers=1, timeout=20)
        p.wait_for_topic("/sim/initial_state", publishers=1, subscribers=1, timeout=20)
        ep0 = c.episode.wait_for(1, timeout=10).data
        mark, t0 = len(sim.output()), time.monotonic()
        c.pose_pub.publish(rc.pose_stamped(np.array([0, 0, 0.035]), np.array(F1_QUAT), _now(p), "world"))
        c.episode.wait_for(1, timeout=10, predicate=lambda m: m.data == ep0 + 1)
        r = math.sqrt(0.5)
        c.states.wait_for(  # the object's quaternion: F1's, normalised
            1,
            timeout=10,
            since=t0,
            predicate=lambda m: np.allclose(np.abs(m.data[qa + 3 : qa + 7]), [r, r, 0, 0], atol=0.05),
        )
        c.state_pub.publish(rc.float_array(np.full(len(bounds.names), 1e308)))
        sim.wait_for_output(
            r"ignoring /sim/initial_state: out of bounds \(101 of 101 values\): the first time = 1e\+308",
            timeout=10,
            after=mark,
        )
        t_bad = time.monotonic()
        absurd = rc.float_array(np.full(len(bounds.names), 1e308))
        expect_log(pol, r"ignoring /sim/state: out of bounds \(101 of 101 values\)", lambda: bad_state.publish(absurd))
        time.sleep(max(0.0, t0 + 10.0 - time.monotonic()))
        lines = sim.output()[mark:].splitlines()
        assert c.episode.last().data == ep0 + 1, "F1: one reset; F2: none"
        assert len(lines) <= 6, lines
        states = [np.asarray(m.data) for m in c.states.since(t0) if m.data[0] != 1e308]
        assert len(states) >= 10
        assert all(va.full_state_error(s, bounds) is None for s in states)
        acts = [np.asarray(m.position) for m in c.actions.since(t0)]
        assert acts and all(np.isfinite(a).all() for a in acts)
        assert int(values(diag_of(c.diag, "policy_node", t_bad))["skipped"]) >= 1
        st = diag_of(c.diag, "sim_node", time.monotonic())
        assert st.level != DiagnosticStatus.ERROR and values(st)["held"] == "False", st.message
        assert sim.alive and pol.alive and "Traceback" not in sim.output() + pol.output()
    finally:
        intruder.close()
        p.close()
        for n in (pol, sim):
            n.stop()


def test_sim_node_reset_storm_holds_a_safe_state_and_resumes(tmp_path: Path) -> None:
    """Physics that blows up on every step (FAULTY_SIM): after storm_resets (5) unstable resets within
    storm_window_s (2 s) sim_node stops stepping and holds the scene's default start, says so once, publishes
    that finite state and /diagnostics ERROR; /sim/reset resumes. Before issue 28: ~60 resets and ~180 log lines a
    second, forever."""
    (tmp_path / "faulty_sim.py").write_text(FAULTY_SIM)
    fault = tmp_path / "blow_up"
    env = ros_env(SIM_FAULT_FILE=str(fault))
    env["PYTHONPATH"] = f"{tmp_path}:{env['PYTHONPATH']}"
    sim, p, c = _lone_graph(tmp_path, env, "faulty_sim")
    try:
        hand = HandModel(HAND, SceneConfig())
        qa = 1 + hand.object_qposadr
        c.states.wait_for(1, timeout=60)
        c.episode.wait_for(1, timeout=10)
        before = values(diag_of(c.diag, "sim_node", time.monotonic()))  # the episode and resets the fault starts at
        ep0, resets0 = int(before["episode"]), int(before["resets"])
        mark, t0 = len(sim.output()), time.monotonic()
        fault.touch()
        held = diag_of(c.diag, "sim_node", t0, lambda s: s.level == DiagnosticStatus.ERROR, timeout=30)
        assert "held after a reset storm (5 unstable resets within 2 s)" in held.message, held.message
        sim.wait_for_output("reset storm: 5 unstable resets within 2 s; holding the scene's default start", 10, mark)
        t_held = time.monotonic()
        time.sleep(max(1.0, t0 + 10.0 - time.monotonic()))
        out = sim.output()[mark:]
        ep_held, at_hold = c.episode.last().data, values(held)
        # one episode per unstable reset, the storm's own reset included; none while held. How many resets come
        # before the trip depends on the tick rate the machine gives the node (5 within 2 s trips it): only bounded
        assert ep_held == int(at_hold["episode"]) == ep0 + int(at_hold["resets"]) - resets0, (
            ep0,
            resets0,
            ep_held,
            at_hold,
        )
        assert 5 <= ep_held - ep0 <= 30, (ep0, ep_held)
        assert all(m.data == ep_held for m in c.episode.since(t_held)), "held: no resets"
        assert out.count("reset storm:") == 1 and len(out.splitlines()) <= 12, out
        still = [np.asarray(m.data) for m in c.states.since(t_held + 0.5)]
        assert len(still) >= 5 and all(np.isfinite(s).all() for s in still)
        assert len({s[0] for s in still}) == 1, "held: the simulated time stands still"
        np.testing.assert_allclose(still[-1][qa : qa + 3], SceneConfig().object_pos(), atol=1e-9)
        np.testing.assert_allclose(still[-1][1 + hand.act_qposadr], hand.neutral_actions, atol=1e-9)
        assert diag_of(c.diag, "sim_node", time.monotonic()).level == DiagnosticStatus.ERROR
        # /sim/reset resumes: one new episode, the physics steps again, diagnostics no longer ERROR
        fault.unlink()
        mark = len(sim.output())
        res = p.call(Trigger, "/sim/reset", Trigger.Request())
        t_res = time.monotonic()
        assert res.success and res.message == f"episode {ep_held + 1}", res.message
        sim.wait_for_output("resuming after the reset storm: /sim/reset", 5, mark)
        c.states.wait_for(1, timeout=15, since=t_res, predicate=lambda m: m.data[0] > 0.2)
        st = diag_of(c.diag, "sim_node", t_res, lambda s: s.level != DiagnosticStatus.ERROR)
        assert values(st)["held"] == "False" and values(st)["storms"] == "1", values(st)
        assert c.episode.last().data == ep_held + 1
        assert all(np.isfinite(np.asarray(m.data)).all() for m in c.states.since(t_res))
        assert sim.alive and "Traceback" not in sim.output()
    finally:
        p.close()
        sim.stop()


def test_recorder_parameters_are_read_only(world) -> None:
    w = world
    for name, value in (
        ("output_dir", "/tmp/elsewhere"),
        ("bag_prefix", "x"),
        ("flush_interval_s", 0.5),
        ("split_on_episode", False),
        ("topics", ["/a"]),
    ):
        refused(w.ps, "recorder_node", "read-only", **{name: value})
    res = w.ps.call(Trigger, "/recorder/stop", Trigger.Request())  # still serving
    assert res.success, res.message
    assert w.rec.alive


# --- start-up: one line, exit code 2, no traceback ------------------------------------------------


def _scene(tmp: Path, name: str, old: str, new: str) -> str:
    text = (CONFIG / "scene.yaml").read_text()
    assert old in text
    p = tmp / f"{name}.yaml"
    p.write_text(text.replace(old, new))
    return str(p)


def _hand(tmp: Path, name: str, old: str, new: str) -> str:
    d = (CONFIG / "hands" / "mpl_right.yaml").read_text()
    mjcf = REPO / "src" / "hand_retarget_ros" / "models" / "mpl_right.xml"
    d = d.replace("mjcf: mpl_right.xml", f"mjcf: {mjcf}")
    assert old in d
    p = tmp / f"{name}.yaml"
    p.write_text(d.replace(old, new))
    return str(p)


def test_bad_startup_values_and_files(tmp_path: Path) -> None:
    t = tmp_path
    far = _scene(t, "far", "# pos: [0, 0, 0.035]", "pos: [1000000.0, 0, 0.035]")
    below = _scene(t, "below", "# pos: [0, 0, 0.035]", "pos: [0, 0, -0.5]")
    neg_dt = _scene(t, "negdt", "timestep: 0.002", "timestep: -0.002")
    obj_typo = _scene(t, "objtypo", "mass: 0.1", "mas: 0.1")
    cam_typo = _scene(t, "camtypo", "look_at:", "lookat:")
    no_cam_pos = _scene(t, "nocampos", "  position: [0.0, 0.45, 0.45]\n", "")
    py_tag = _scene(t, "pytag", "table_height: 0.0", "table_height: !!python/object/apply:os.getpid []")
    hand_typo = _hand(t, "htypo", "palm_point:", "palm_pont:")
    no_mjcf = _hand(t, "hnomjcf", "mjcf: ", "# mjcf: ")
    hand_py = _hand(t, "hpy", "name: mpl_right", "name: !!python/object/apply:os.getpid []")
    cases = [
        (RETARGET, "retarget_node", {"budget_ms": -1.0}, "budget_ms out of range"),
        (RETARGET, "retarget_node", {"scene_yaml": py_tag}, "could not determine a constructor"),
        (RETARGET, "retarget_node", {"scene_yaml": no_cam_pos}, "camera.position: position is required"),
        (SIM, "sim_node", {"publish_rate_hz": 1e9}, "publish_rate_hz out of range"),
        (SIM, "sim_node", {"physics_dt": 1e-9}, "physics_dt must be in"),
        (SIM, "sim_node", {"scene_yaml": far}, "scene.object: object position"),
        (SIM, "sim_node", {"scene_yaml": below}, "below the table top"),
        (SIM, "sim_node", {"scene_yaml": neg_dt}, "scene.timestep: timestep must be in"),
        (SIM, "sim_node", {"scene_yaml": obj_typo}, "scene.object.mas: unknown key"),
        (SIM, "sim_node", {"hand_yaml": hand_typo}, "palm_pont: unknown key"),
        (SIM, "sim_node", {"hand_yaml": no_mjcf}, "mjcf: missing required key"),
        (SIM, "sim_node", {"hand_yaml": hand_py}, "could not determine a constructor"),
        (CAMERA, "camera_node", {"rate_hz": 0.0}, "rate_hz out of range"),
        (CAMERA, "camera_node", {"scene_yaml": cam_typo}, "camera.lookat: unknown key"),
        (PLAYER, "skeleton_player", {"rate_scale": 0.0}, "rate_scale out of range"),
        (RECORDER, "recorder_node", {"flush_interval_s": 5.0}, "flush_interval_s out of range"),
    ]
    env = ros_env()
    procs = []
    for i, (mod, name, over, expect) in enumerate(cases):
        params = write_params(t / f"p{i}.yaml", name, **over)
        procs.append((NodeProcess(mod, env, t / f"p{i}.log", params).start(), expect))
    for p, expect in procs:
        code = p.wait(60)
        out = p.output()
        p.stop()
        assert code == 2 and expect in out and "cannot start" in out, (p.module, out)
        assert "Traceback" not in out and len([ln for ln in out.splitlines() if "ERROR" in ln]) == 1, out
    # the CLI: one `error:` line and exit code 2 for the same files (replay opens the bag before the hand)
    bag = t / "one.mcap"
    with BagWriter(bag) as bw:
        bw.write_pose_array("/hand_pose/skeleton", 10**18, np.zeros((21, 3)), FRAME)
    for flag, path, expect in (
        ("--scene", obj_typo, "scene.object.mas: unknown key"),
        ("--scene", py_tag, "not valid YAML"),
        ("--scene", far, "from the origin"),
        ("--hand", no_mjcf, "mjcf: missing required key"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "hand_retarget_ros.cli", "replay", str(bag), flag, path],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )
        assert r.returncode == 2 and "error:" in r.stderr and expect in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


# --- round two: recorder splits, CLI errors, unknown frames (issue 28) --------------------------------------------

import json  # noqa: E402

from hand_retarget_ros.bags.crash_safe_writer import EpisodeWriter  # noqa: E402
from hand_retarget_ros.bags.read import read_topic_arrays  # noqa: E402
from hand_retarget_ros.bags.typestore import POSE_ARRAY, STRING_TYPE, TYPESTORE  # noqa: E402
from hand_retarget_ros.episodes.recorder import EpisodeRecorder, RecorderConfig  # noqa: E402
from hand_retarget_ros.episodes.splits import SplitLimiter  # noqa: E402

CLI = [sys.executable, "-m", "hand_retarget_ros.cli"]


def _cli_all(commands: list[list[str]], env: dict[str, str]) -> list[tuple[int, str, str]]:
    """Run the CLI commands in parallel: (exit code, stdout, stderr) of each."""
    procs = [subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for args in commands]  # fmt: skip
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=180)
        out.append((p.returncode, stdout, stderr))
    return out


def _string(text: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[STRING_TYPE](data=text), STRING_TYPE))


def test_round_two_split_limiter_and_bag_info(tmp_path: Path) -> None:
    """A reset storm (30 changes at 10 Hz) gives one merged bag and one warning, not a bag per reset; more than
    max_episodes_per_min splits wait for the minute; `bag info` reports the bag, its episode and the merge."""
    now = [100.0]
    clock = lambda: now[0]  # noqa: E731
    rec = EpisodeRecorder(
        RecorderConfig(output_dir=tmp_path / "bags", discard_idle_episodes=False),
        describe=lambda: {"object": "sphere", "method": "hybrid"},
        log=lambda _text: None,
        clock=clock,
    )
    warned: list[str] = []
    lim = SplitLimiter(min_episode_s=0.5, max_per_min=4, warn=warned.append, clock=clock)
    rec.start()
    lim.opened()
    lim.on_episode(rec, 0, time.time_ns())  # the first value names the bag
    msg = _string("x")

    def step(dt: float, value: int | None = None) -> None:
        now[0] += dt
        if value is not None:
            lim.on_episode(rec, value, time.time_ns())
        rec.record("/chatter", STRING_TYPE, msg, time.time_ns(), time.time_ns(), lambda: [], ["/chatter"])
        lim.tick(rec)
        rec.flush_tick([])

    step(1.0, 1)  # episode 0 lasted 1 s: split
    for ep in range(2, 31):
        step(0.1, ep)  # each lasted 0.1 s: merged into episode 1's bag
    assert rec.current.episode == 1 and len(warned) == 1 and "min_episode_s 0.5" in warned[0], warned
    step(0.3)
    assert rec.current.episode == 1  # 30 has not lasted 0.5 s yet
    step(0.3)
    assert rec.current.episode == 30  # now it has: its own bag
    for ep in (31, 32, 33):  # 1 s apart: split, split, then the 5th split of the minute waits
        step(1.0, ep)
    assert rec.current.episode == 32 and len(warned) == 2 and "max_episodes_per_min 4" in warned[1], warned
    step(60.0)
    assert rec.current.episode == 33
    rec.shutdown()
    bags = sorted((tmp_path / "bags").iterdir(), key=lambda p: p.name[-3:])
    assert [p.name[-5:] for p in bags] == ["ep000", "ep001", "ep030", "ep031", "ep032", "ep033"], bags
    (r1, text, err1), (r2, js, err2) = _cli_all(
        [["bag", "info", str(bags[1])], ["bag", "info", str(bags[1]), "--json"]], ros_env()
    )
    assert r1 == 0 and r2 == 0 and not err1 and not err2, (err1, err2)
    for label in ("Path:", "Storage:", "Complete:  yes", "Duration:", "Start:", "End:", "Messages:", "Topics:"):
        assert label in text, text
    assert "/episode/metadata" in text and "merged_episodes" in text, text
    info = json.loads(js)
    assert info["complete"] and info["recover"] is None and info["storage"] == "mcap", info
    assert info["messages"] == sum(t["count"] for t in info["topics"]) and info["duration_s"] >= 0
    assert {t["name"]: t["type"] for t in info["topics"]} == {"/chatter": STRING_TYPE, "/episode/metadata": STRING_TYPE}
    assert info["episode"]["episode"] == 1 and info["episode"]["object"] == "sphere", info["episode"]
    assert info["episode"]["merged_episodes"] == {"changes": 29, "first": 2, "last": 30}, info["episode"]
    assert info["episode_metadata"] == ["start", "stop"] and info["start_ns"] <= info["end_ns"]


def test_round_two_recorder_reset_storm(tmp_path: Path) -> None:
    """recorder_node driven with 30 rapid /sim/episode increments: a few bag directories, not 31; one warning."""
    env = ros_env()
    out = tmp_path / "bags"
    params = write_params(
        tmp_path / "rec.yaml",
        "recorder_node",
        output_dir=str(out),
        discard_idle_episodes=False,  # every bag the recorder opens stays: the count is the number of splits
        record_scene=False,
        record_tf=False,
        parameter_nodes=[""],
    )
    with NodeProcess(RECORDER, env, tmp_path / "rec.log", params) as rec, GraphProbe(env, "probe_storm") as probe:
        rec.wait_for_output("recording episode \\? into", timeout=30)
        pub = probe.publisher("/sim/episode", Int32, LATCHED_QOS)
        probe.wait_for_topic("/sim/episode", publishers=1, subscribers=1, timeout=20)
        pub.publish(Int32(data=0))
        rec.wait_for_output("episode 0 \\(from sim/episode\\)", timeout=10)
        time.sleep(0.7)
        for ep in range(1, 31):
            pub.publish(Int32(data=ep))
            time.sleep(0.1)
        rec.wait_for_output("recording episode 30 into", timeout=20)
        time.sleep(0.3)
    dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    log = rec.output()
    print(f"reset storm: {len(dirs)} bag directories for 31 episodes: {dirs}")
    assert 2 <= len(dirs) <= 8, dirs  # without the limit: 31
    assert any(d.endswith("_ep030") for d in dirs), dirs
    assert log.count("merging the episode changes") == 1, log
    assert any("merged_episodes" in (out / d / "metadata.yaml").read_text() for d in dirs), dirs
    assert "Traceback" not in log


def test_round_two_cli_errors_are_one_line(tmp_path: Path) -> None:
    """Checkpoints, bags and YAMLs of every kind of wrong: exit code 2 and one `error:` line each; a truncated
    bag replays with one `warning:` line."""
    t = tmp_path
    # checkpoints: a text file, a zip of something else, a pickle of an object, zero bytes, torch files of the
    # wrong content
    (t / "notes.txt").write_text("some notes\nline two\n")
    subprocess.run(
        [sys.executable, "-c", "import zipfile, pickle, types, torch, sys; d = sys.argv[1]\n"
         "with zipfile.ZipFile(d + '/other.zip', 'w') as z: z.writestr('a.txt', 'hi')\n"
         "pickle.dump(types.SimpleNamespace(a=1), open(d + '/obj.pkl', 'wb'))\n"
         "torch.save({'weights': torch.zeros(2)}, d + '/foreign.pt')\n"
         "torch.save({'format': 'hand_retarget_ros.grasp_policy', 'format_version': 1, 'obs_dim': 'x', "
         "'act_dim': 1, 'hidden': [4], 'obs_mean': torch.zeros(3), 'obs_std': torch.ones(3), 'policy': {}}, "
         "d + '/wrong.pt')", str(t)],
        check=True,
        timeout=120,
    )  # fmt: skip
    (t / "zero.pt").write_bytes(b"")
    ckpt = {
        "notes.txt": "not a readable torch file",
        "other.zip": "not a readable torch file",
        "obj.pkl": "not a readable torch file",
        "zero.pt": "not a readable torch file",
        "foreign.pt": "not a hand_retarget_ros.grasp_policy checkpoint",
        "wrong.pt": "wrong type of obs_dim (str)",
    }
    # bags: corrupt, truncated to nothing, not a bag, missing; and one cut short that still reads (a warning)
    (t / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(1000))
    (t / "notabag.txt").write_text("hello")
    with BagWriter(t / "good.mcap") as bw:
        for i in range(20):
            bw.write_pose_array("/hand_pose/skeleton", 10**18 + i * 16_666_667, np.zeros((21, 3)), FRAME)
    (t / "cut.mcap").write_bytes((t / "good.mcap").read_bytes()[:300])
    kp = Simulator(HandModel(HAND, SceneConfig())).keypoints()
    killed = EpisodeWriter(t / "killed", flush_interval_s=0.001)
    with BagWriter(t / "kp.mcap") as bw:
        for i in range(15):
            bw.write_pose_array("/hand_pose/skeleton", 10**18 + i * 16_666_667, kp, "world")
    for stamp, m in read_topic_arrays(t / "kp.mcap", "/hand_pose/skeleton"):
        killed.write_msg("/hand_pose/skeleton", POSE_ARRAY, m, stamp)
    killed.abort()  # no metadata.yaml, no footer: as a killed recorder leaves it
    # YAMLs: bad syntax, wrong type, unknown key; a missing MJCF named with the YAML that points to it
    syntax = _hand(t, "hsyntax", "name: mpl_right", "name: [a, b")
    wrong_type = _scene(t, "stype", "table_height: 0.0", "table_height: abc")
    unknown = _scene(t, "sunknown", "timestep: 0.002", "timestep: 0.002\n  bogus: 1")
    no_model = _hand(t, "hnomodel", "mpl_right.xml", "no_such_model.xml")
    binary = t / "binary.yaml"
    binary.write_bytes(bytes(range(128, 256)))  # not UTF-8 text
    cases = [(["policy", "eval", "--checkpoint", str(t / f), "--episodes", "1"], why) for f, why in ckpt.items()]
    cases += [
        (["bag", "info", str(t / "junk.mcap")], "corrupt or truncated bag"),
        (["bag", "info", str(t / "cut.mcap")], "corrupt or truncated bag"),
        (["bag", "info", str(t / "notabag.txt")], "not a rosbag2 bag"),
        (["bag", "info", str(t / "missing.mcap")], "no such file or directory"),
        (["replay", str(t / "junk.mcap")], "corrupt or truncated bag"),
        (["info", "--hand", syntax], f"{syntax}: not valid YAML"),
        (["info", "--scene", wrong_type], f"{wrong_type}: scene.table_height: expected a number"),
        (["info", "--scene", unknown], f"{unknown}: scene.bogus: unknown key"),
        (["info", "--scene", str(binary)], f"{binary}: not a text file"),
        (["info", "--hand", no_model], f"{no_model}: mjcf: model file "),
    ]
    replay = ["replay", str(t / "killed"), "--method", "ik", "--no-progress"]
    runs = _cli_all([args for args, _ in cases] + [replay], ros_env())
    for (args, why), (code, _stdout, err) in zip(cases, runs, strict=False):
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "error:" in lines[0] and why in lines[0], (args, code, err)
    assert "no_such_model.xml not found" in runs[len(cases) - 1][2]
    code, stdout, err = runs[-1]
    lines = err.strip().splitlines()
    assert code == 0 and "15 frames" in stdout, (code, stdout, err)
    assert len(lines) == 1 and lines[0].startswith("hand-retarget replay: warning: "), err
    assert "metadata.yaml is missing" in lines[0] and "UserWarning" not in err


def test_round_two_retarget_node_unknown_frame(world) -> None:
    """A skeleton (or an empty array) in a frame that is neither world nor the camera's is dropped with a
    rate-limited reason and counted in `dropped_skeletons`; the node still serves."""
    w = world
    _actions_for(w, _now(w.pr))
    v0 = int(values(diag_of(w.rt_diag, "retarget_node", time.monotonic()))["dropped_skeletons"])
    bad: list[int] = []

    def send(pts: np.ndarray) -> None:
        bad.append(_now(w.pr))
        w.skel_pub.publish(rc.points_to_pose_array(pts, bad[-1], "no_such_frame"))

    expect_log(w.rt, r"rejecting /hand_pose/skeleton \(stamp \d+\) in frame 'no_such_frame'", lambda: send(w.keypoints))
    for _ in range(3):
        send(np.zeros((0, 3)))  # "no hand" in that frame: not an answer either
        time.sleep(0.05)
    since = time.monotonic()
    _actions_for(w, _now(w.pr))
    assert not [m for m in w.actions.msgs if rc.stamp_to_ns(m.header.stamp) in bad]
    v = values(diag_of(w.rt_diag, "retarget_node", since))
    assert int(v["dropped_skeletons"]) >= v0 + 2 and "no_such_frame" in v["last_error"], v
    assert w.rt.alive and "Traceback" not in w.rt.output()
