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
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from hand_pose_estimator.nodes.camera_node import camera_info_msg
from hand_retarget_ros import ros_conv as rc
from hand_retarget_ros import validation as va
from hand_retarget_ros.bag_write import BagWriter
from hand_retarget_ros.hand_model import HandModel
from hand_retarget_ros.nodes import LATCHED_QOS
from hand_retarget_ros.scene import SceneConfig
from hand_retarget_ros.sim import Simulator
from hand_retarget_ros.skeleton import CameraExtrinsics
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
SIM = "hand_retarget_ros.nodes.sim_node"
RETARGET = "hand_retarget_ros.nodes.retarget_node"
RECORDER = "hand_retarget_ros.nodes.recorder_node"
PLAYER = "hand_retarget_ros.nodes.skeleton_player"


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
    env_h, env_r, env_s = ros_env(), ros_env(), ros_env()
    for a, b in ((env_r, env_h), (env_s, env_h), (env_s, env_r)):
        if a["ROS_DOMAIN_ID"] == b["ROS_DOMAIN_ID"]:
            a["ROS_DOMAIN_ID"] = str(int(b["ROS_DOMAIN_ID"]) % 100 + 1 + (a is env_s))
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
        ({"budget_fraction": 0.0}, "budget_fraction out of range"),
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
