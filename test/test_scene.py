"""One scene in one fixed frame (docs/contracts.md §2, §3): sim_node's collision-geom markers and frames, the
retarget target in world, a skeleton in an unknown frame rejected, and /tf + /tf_static in the recorded bags.

Real processes over loopback (sim_node, retarget_node, recorder_node), real MuJoCo, real bags read back with
rosbags. The closed loop on the synthetic camera (HPE skeleton -> TF -> sim keypoints) is checked in
test_teleop.py's closed-loop run, which records such a bag anyway.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray, TransformStamped  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from hand_pose_estimator.operator.synth_bag import synthesize  # noqa: E402
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig  # noqa: E402
from hand_retarget_ros.bags.typestore import TYPESTORE  # noqa: E402
from hand_retarget_ros.config import load_scene  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.sim import FULL_STATE  # noqa: E402
from hand_retarget_ros.ros import convert as rc  # noqa: E402
from hand_retarget_ros.ros.nodes.sim_node import STATIC_TRANSFORMS_QOS  # noqa: E402
from hand_retarget_ros.viz.frames import (
    HAND_BASE_FRAME,
    OBJECT_FRAME,
    TF_MESSAGE,
    WORLD_FRAME,
    hand_base_body,
    lookup,
    scene_transforms,
    transforms_from_tf_cdr,
)
from hand_retarget_ros.viz.markers import CYLINDER, SPHERE, SceneMarkers  # noqa: E402
from ros_helpers import CONFIG, GraphProbe, NodeProcess, ros_env, wait_until, write_params  # noqa: E402
from test_recorder import read_with_rosbags  # noqa: E402

HAND = "hands/mpl_right.yaml"
FRAME = "camera_depth_optical_frame"


@pytest.fixture(scope="module")
def scene_graph(tmp_path_factory):
    """sim_node (markers 15 Hz, frames 30 Hz), retarget_node (IK only: cheap), recorder_node (autostart)."""
    tmp: Path = tmp_path_factory.mktemp("scene")
    env = ros_env()
    setup = load_scene()
    hand = HandModel(HAND, setup.scene)
    demo = synthesize(HAND, setup.scene, OperatorConfig(seed=0), None, setup.camera).demo
    sim = NodeProcess(
        "hand_retarget_ros.ros.nodes.sim_node",
        env,
        tmp / "sim.log",
        write_params(tmp / "sim.yaml", "sim_node", marker_rate_hz=15.0, tf_rate_hz=30.0),
    ).start()
    rt = NodeProcess(
        "hand_retarget_ros.ros.nodes.retarget_node",
        env,
        tmp / "rt.log",
        write_params(tmp / "rt.yaml", "retarget_node", method="ik"),
    ).start()
    rec = NodeProcess(
        "hand_retarget_ros.ros.nodes.recorder_node",
        env,
        tmp / "rec.log",
        write_params(
            tmp / "rec.yaml",
            "recorder_node",
            base=CONFIG / "recorder_node.yaml",
            output_dir=str(tmp / "bags"),
            discard_idle_episodes=False,
        ),
    ).start()
    probe = GraphProbe(env)
    g = SimpleNamespace(
        tmp=tmp,
        sim=sim,
        rt=rt,
        rec=rec,
        probe=probe,
        setup=setup,
        hand=hand,
        still=setup.camera.to_camera(demo.skeleton_world[240]),  # a still hand in the air, camera frame
        markers=probe.collect("/sim/markers", MarkerArray),
        transforms=probe.collect("/sim/transforms", TransformStamped, 50),
        static=probe.collect("/sim/transforms_static", TransformStamped, STATIC_TRANSFORMS_QOS),
        state=probe.collect("/sim/state", Float64MultiArray),
        targets=probe.collect("/retarget/target_markers", MarkerArray),
        skel_pub=probe.publisher("/hand_pose/skeleton", PoseArray),
    )
    try:
        g.markers.wait_for(2, timeout=40)
        probe.wait_for_topic("/hand_pose/skeleton", publishers=1, subscribers=2, timeout=30)  # rt + recorder
        rec.wait_for_output("subscribed /sim/markers", timeout=30)
        yield g
    finally:
        for n in (rec, rt, sim):
            n.stop()
        probe.close()


def local_data(g, state: Float64MultiArray) -> mujoco.MjData:
    """This test's own MjData at a /sim/state (full physics state), forward kinematics done."""
    m = g.hand.model
    d = mujoco.MjData(m)
    s = np.asarray(state.data)[: mujoco.mj_stateSize(m, FULL_STATE)]
    mujoco.mj_setState(m, d, s, FULL_STATE)
    mujoco.mj_forward(m, d)
    return d


def test_sim_markers_are_the_collision_geoms_in_world(scene_graph) -> None:
    """/sim/markers: one marker per primitive with stable ids, spheres and capsules where MuJoCo has the geoms."""
    g = scene_graph
    layout = SceneMarkers(g.hand.model, g.hand.object_body)
    # the idle scene (no actions: the hand is held at neutral) settles; then markers and state agree
    time.sleep(1.0)
    t = time.monotonic()
    msg = g.markers.wait_for(1, timeout=5, since=t)
    state = g.state.wait_for(1, timeout=5, since=t)
    d = local_data(g, state)
    ms = msg.markers
    assert len(ms) == len(layout) > 20
    assert all(m.header.frame_id == WORLD_FRAME and m.action == Marker.ADD for m in ms)
    assert [m.id for m in ms] == list(range(len(ms)))
    assert {m.ns for m in ms} == {"sim_hand", "sim_object", "sim_table"}
    prev = g.markers.msgs[-2].markers
    assert [(m.ns, m.id, m.type) for m in prev] == [(m.ns, m.id, m.type) for m in ms]  # stable layout
    pos = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in ms])
    model = g.hand.model
    checked = {"sphere": 0, "capsule": 0}
    for i, gid in enumerate(layout.geom):
        gt = int(model.geom_type[gid])
        if gt == mujoco.mjtGeom.mjGEOM_SPHERE:
            assert ms[i].type == Marker.SPHERE and layout.kind[i] == SPHERE
            assert np.linalg.norm(pos[i] - d.geom_xpos[gid]) < 2e-3, (i, pos[i], d.geom_xpos[gid])
            assert ms[i].scale.x == pytest.approx(2 * model.geom_size[gid, 0])
            checked["sphere"] += 1
        elif gt == mujoco.mjtGeom.mjGEOM_CAPSULE and layout.kind[i] == CYLINDER:
            r, hl = model.geom_size[gid, :2]
            axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
            assert ms[i].type == Marker.CYLINDER and ms[i].scale.z == pytest.approx(2 * hl)
            assert np.linalg.norm(pos[i] - d.geom_xpos[gid]) < 2e-3
            # the two end spheres follow the cylinder, on the capsule's axis
            ends = sorted(pos[i + 1 : i + 3].tolist())
            want = sorted([(d.geom_xpos[gid] + hl * axis).tolist(), (d.geom_xpos[gid] - hl * axis).tolist()])
            assert np.abs(np.array(ends) - np.array(want)).max() < 2e-3
            assert ms[i + 1].type == ms[i + 2].type == Marker.SPHERE and ms[i + 1].scale.x == pytest.approx(2 * r)
            checked["capsule"] += 1
    assert checked["sphere"] >= 1 and checked["capsule"] >= 10, checked  # the ball; the MPL's finger capsules
    obj = [m for m in ms if m.ns == "sim_object"]
    assert len(obj) == 1 and obj[0].scale.x == pytest.approx(0.07)


def test_sim_frames_and_static_camera(scene_graph) -> None:
    """/sim/transforms: hand_base_link and object where MuJoCo has them; /sim/transforms_static: the scene YAML's
    camera extrinsics (latched: a late subscriber gets it)."""
    g = scene_graph
    static = g.static.wait_for(1, timeout=10)
    assert static.header.frame_id == WORLD_FRAME and static.child_frame_id == FRAME
    tr, q = static.transform.translation, static.transform.rotation
    cam = g.setup.camera
    assert np.allclose([tr.x, tr.y, tr.z], cam.position)
    assert np.allclose(np.abs(np.dot([q.w, q.x, q.y, q.z], cam.quat_wxyz)), 1.0, atol=1e-9)
    time.sleep(0.5)
    t = time.monotonic()
    state = g.state.wait_for(1, timeout=5, since=t)
    g.transforms.wait_for(4, timeout=5, since=t)
    d = local_data(g, state)
    want = scene_transforms(g.hand, d)
    recent = g.transforms.since(t)
    assert {m.child_frame_id for m in recent} == {HAND_BASE_FRAME, OBJECT_FRAME}
    for w in want:
        m = [x for x in recent if x.child_frame_id == w.child][-1]
        got = m.transform.translation
        assert m.header.frame_id == WORLD_FRAME
        assert np.linalg.norm([got.x - w.translation[0], got.y - w.translation[1], got.z - w.translation[2]]) < 2e-3
    assert g.hand.model.body(hand_base_body(g.hand)).name == "forearm"  # the body of base_rx (contracts §5)


def test_target_markers_in_world_and_unknown_frame_rejected(scene_graph) -> None:
    """The retarget target is published in world (the camera->world transform applied); a skeleton stamped in a
    frame that is neither world nor the camera's is rejected with a log line and drives nothing."""
    g = scene_graph
    stamp = g.probe.node.get_clock().now().nanoseconds
    t = time.monotonic()
    g.skel_pub.publish(rc.points_to_pose_array(g.still, stamp, FRAME))
    msg = g.targets.wait_for(
        1, timeout=5, since=t, predicate=lambda m: rc.stamp_to_ns(m.markers[0].header.stamp) == stamp
    )
    joints = msg.markers[0]
    assert joints.header.frame_id == WORLD_FRAME and joints.type == Marker.SPHERE_LIST and len(joints.points) == 21
    pts = np.array([[p.x, p.y, p.z] for p in joints.points])
    assert np.abs(pts - g.setup.camera.to_world(g.still)).max() < 1e-9
    assert msg.markers[1].type == Marker.LINE_LIST and len(msg.markers[1].points) == 40

    mark = len(g.rt.output())
    bad = g.probe.node.get_clock().now().nanoseconds
    t = time.monotonic()
    for _ in range(3):  # rate-limited: one line for the burst
        g.skel_pub.publish(rc.points_to_pose_array(g.still, bad, "base_link"))
        time.sleep(0.05)
    g.rt.wait_for_output(r"rejecting /hand_pose/skeleton \(stamp \d+\) in frame 'base_link'", timeout=5, after=mark)
    time.sleep(0.5)
    assert not [m for m in g.targets.since(t) if rc.stamp_to_ns(m.markers[0].header.stamp) == bad]
    assert g.rt.output()[mark:].count("rejecting /hand_pose/skeleton") == 1
    assert g.rt.alive


def test_recorded_bags_carry_tf_and_the_scene(scene_graph) -> None:
    """Every episode bag (also the one after a split) holds /tf_static (camera) and /tf (hand base, object), the
    markers and the target; /tf_static applied to the recorded skeleton gives the recorded target, and lands
    within a few cm of the sim's keypoints."""
    g = scene_graph
    sent = [0]

    def send() -> None:
        g.skel_pub.publish(rc.points_to_pose_array(g.still, g.probe.node.get_clock().now().nanoseconds, FRAME))
        sent[0] += 1

    timer = g.probe.timer(1 / 30, send)
    try:  # counts of skeletons sent, not durations: the first bag holds > 30 of them on a machine of any speed
        wait_until(lambda: sent[0] >= 90, 60, "90 skeletons sent")
        g.probe.call(Trigger, "/sim/reset", Trigger.Request())  # a new episode: the recorder splits
        n = sent[0]
        wait_until(lambda: sent[0] >= n + 60, 60, "60 more skeletons sent")
    finally:
        g.probe.node.destroy_timer(timer)
    resp = g.probe.call(Trigger, "/recorder/stop", Trigger.Request(), timeout=20)
    assert resp.success, resp.message
    last = Path(json.loads(resp.message)["bag"])
    bags = sorted(p for p in (g.tmp / "bags").iterdir() if p.is_dir())
    wait_until(lambda: all((b / "metadata.yaml").is_file() for b in bags), 10, "the bags to close")
    assert last in bags and len(bags) >= 2, bags
    for bag in bags:
        rb = read_with_rosbags(bag)
        assert {"/tf", "/tf_static", "/sim/markers", "/retarget/target_markers"} <= set(rb), (bag, sorted(rb))
        statics = [t for _, m in rb["/tf_static"] for t in m.transforms]
        assert {(t.header.frame_id, t.child_frame_id) for t in statics} == {(WORLD_FRAME, FRAME)}
        children = {t.child_frame_id for _, m in rb["/tf"] for t in m.transforms}
        assert children == {HAND_BASE_FRAME, OBJECT_FRAME}, children
    # the first bag: compose the recorded camera frame with the recorded skeleton
    rb = read_with_rosbags(bags[0])
    raw = [bytes(TYPESTORE.serialize_cdr(m, TF_MESSAGE)) for _, m in rb["/tf_static"]]
    cam = lookup([t for data in raw for t in transforms_from_tf_cdr(data)], WORLD_FRAME, FRAME)
    skel = [m for _, m in rb["/hand_pose/skeleton"] if m.header.frame_id == FRAME and len(m.poses) == 21]
    assert len(skel) > 30
    targets = {
        rc_stamp(m.markers[0].header.stamp): m.markers[0] for _, m in rb["/retarget/target_markers"] if m.markers
    }
    # the newest skeleton that was retargeted before the bag closed (a loaded retarget_node skips stale ones)
    last = next(m for m in reversed(skel) if rc_stamp(m.header.stamp) in targets)
    world = cam.apply(np.array([[p.position.x, p.position.y, p.position.z] for p in last.poses]))
    tgt = targets[rc_stamp(last.header.stamp)]
    assert np.abs(world - np.array([[p.x, p.y, p.z] for p in tgt.points])).max() < 1e-6
    kp = rb["/hand_model/keypoints"][-1][1]
    kpw = np.array([[p.position.x, p.position.y, p.position.z] for p in kp.poses])
    err = np.linalg.norm(world - kpw, axis=1)
    print(f"\ncamera->world skeleton vs sim keypoints: mean {1e3 * err.mean():.1f} mm, max {1e3 * err.max():.1f} mm")
    assert err.mean() < 0.03, err


def rc_stamp(stamp) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)
