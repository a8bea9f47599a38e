"""hpe_node in a real process over Fast DDS (loopback, random domain), with the shipped checkpoint: the
test publishes rendered depth frames + camera_info and checks the skeletons (error, stamp, frame), the
markers and the diagnostics; bad frames are skipped with a reason; a broken checkpoint stops the node."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import Marker, MarkerArray

from hand_retarget_ros.ros import convert as rc
from render_helpers import operator_renderer
from ros_helpers import GraphProbe, NodeProcess, ros_env, run_node_process, write_params

NODE = "hand_pose_estimator.nodes.hpe_node"
FRAME = "camera_depth_optical_frame"
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def frames():
    """Four noisy renders of an operator and a hand shape not in the training data, and the intrinsics."""
    with operator_renderer(777) as (demo, r, poses, intr):
        idx = np.linspace(20, len(demo.intent) - 1, 4).astype(int)
        away = demo.intent[0].copy()
        away[r.actuator_names.index("base_z")] += 1.5  # the hand out of view: table and object only
        return [r.render(demo.intent[t], poses[t]) for t in idx], intr, r.render(away)[0]


def camera_info(intr, stamp: int) -> CameraInfo:
    d = intr.to_camera_info_dict()
    return CameraInfo(
        header=rc.header(stamp, FRAME),
        width=d["width"],
        height=d["height"],
        distortion_model=d["distortion_model"],
        d=d["d"],
        k=d["k"],
        r=d["r"],
        p=d["p"],
    )


def test_hpe_node_end_to_end(tmp_path: Path, frames) -> None:
    imgs, intr, no_hand = frames
    env = ros_env()
    params = write_params(tmp_path / "hpe.yaml", "hpe_node", diagnostics_rate_hz=4.0)
    with NodeProcess(NODE, env, tmp_path / "hpe.log", params) as node, GraphProbe(env) as probe:
        skel = probe.collect("/hand_pose/skeleton", PoseArray)
        markers = probe.collect("/hand_pose/markers", MarkerArray)
        diag = probe.collect("/diagnostics", DiagnosticArray)
        pub_img = probe.publisher("/camera/depth/image_raw", Image, qos_profile_sensor_data)
        pub_info = probe.publisher("/camera/depth/camera_info", CameraInfo, qos_profile_sensor_data)
        probe.wait_for_topic("/camera/depth/image_raw", publishers=1, subscribers=1, timeout=20)
        probe.wait_for_topic("/camera/depth/camera_info", publishers=1, subscribers=1, timeout=10)

        def send(depth, stamp, encoding="16UC1", info=True) -> None:
            if info:
                pub_info.publish(camera_info(intr, stamp))
            pub_img.publish(rc.image(depth, encoding, stamp, FRAME))

        def result(depth, stamp, encoding="16UC1") -> PoseArray:
            """Publish until the skeleton with this stamp comes back (best effort may drop one)."""
            for _ in range(10):
                send(depth, stamp, encoding)
                try:
                    return skel.wait_for(1, timeout=1.5, predicate=lambda m: rc.stamp_to_ns(m.header.stamp) == stamp)
                except AssertionError:
                    continue
            raise AssertionError(f"no skeleton for stamp {stamp}:\n{node.tail()}")

        def expect_skip(msg: Image, reason: str) -> None:
            """Publish a bad frame until the node logs that it skipped it (best effort may drop one)."""
            mark = len(node.output())
            for _ in range(10):
                pub_img.publish(msg)
                try:
                    node.wait_for_output(f"skipping depth frame.*{reason}", timeout=1.0, after=mark)
                    return
                except AssertionError:
                    continue
            raise AssertionError(f"no log line for {reason!r}:\n{node.tail()}")

        # a frame before any camera_info: skipped, with the reason
        expect_skip(rc.image(imgs[0][0], "16UC1", T0 - 1, FRAME), "no camera_info received yet")
        errs = []
        for k, (depth, gt) in enumerate(imgs):
            stamp = T0 + k * 33_000_000
            msg = result(depth, stamp)
            assert msg.header.frame_id == FRAME and len(msg.poses) == 21
            errs.append(np.linalg.norm(rc.pose_array_to_points(msg) - gt, axis=1).mean() * 1000)
        # 32FC1 metres are accepted too
        msg = result(imgs[1][0].astype(np.float32) / 1000.0, T0 + 10**9, "32FC1")
        assert np.linalg.norm(rc.pose_array_to_points(msg) - imgs[1][1], axis=1).mean() < 0.04
        # no hand in view (table and object): an empty skeleton, and DELETEALL markers
        empty = result(no_hand, T0 + 2 * 10**9)
        assert len(empty.poses) == 0

        print(f"hpe_node per-frame mean joint errors (mm): {np.round(errs, 1).tolist()}")
        assert np.mean(errs) < 40.0, errs
        m = markers.wait_for(1, timeout=5, predicate=lambda a: rc.stamp_to_ns(a.markers[0].header.stamp) == T0)
        kinds = {mk.type: mk for mk in m.markers}
        assert len(kinds[Marker.SPHERE_LIST].points) == 21 and len(kinds[Marker.LINE_LIST].points) == 40
        assert all(mk.header.frame_id == FRAME for mk in m.markers)
        gone = markers.wait_for(1, timeout=5, predicate=lambda a: a.markers[0].action == Marker.DELETEALL)
        assert rc.stamp_to_ns(gone.markers[0].header.stamp) == T0 + 2 * 10**9
        d = diag.wait_for(
            1,
            timeout=5,
            predicate=lambda a: any(s.name == "hpe_node" and s.values and s.values[1].value != "nan" for s in a.status),
        )
        vals = {kv.key: kv.value for s in d.status if s.name == "hpe_node" for kv in s.values}
        print(f"hpe_node diagnostics: {vals}")
        assert float(vals["total_ms"]) > 0 and "hpe_small.pt" in vals["checkpoint"]

        # bad frames: logged with the reason and skipped (no skeleton for their stamps); the node lives on
        depth = imgs[2][0]
        bad = [
            (rc.image(np.zeros((240, 320, 3), np.uint8), "rgb8", T0 + 3 * 10**9, FRAME), "unsupported encoding"),
            (rc.image(depth[:200], "16UC1", T0 + 3 * 10**9 + 1, FRAME), "camera_info says 320x240"),
            (rc.image(np.zeros_like(depth), "16UC1", T0 + 3 * 10**9 + 2, FRAME), "all pixels are 0"),
        ]
        for msg_bad, reason in bad:
            expect_skip(msg_bad, reason)
        time.sleep(0.3)
        stamps = {rc.stamp_to_ns(s.header.stamp) for s in skel.msgs}
        assert not stamps & {T0 + 3 * 10**9, T0 + 3 * 10**9 + 1, T0 + 3 * 10**9 + 2}
        assert node.alive
        ok = result(depth, T0 + 4 * 10**9)
        assert len(ok.poses) == 21


def test_hpe_node_with_a_broken_checkpoint_exits_2(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint" * 100)
    params = write_params(tmp_path / "hpe.yaml", "hpe_node", checkpoint=str(junk))
    rc_, out = run_node_process(NODE, ros_env(), tmp_path / "hpe.log", params, timeout=30)
    assert rc_ == 2, out
    assert "cannot start" in out and "junk.pt: not a readable torch checkpoint" in out
    assert "Traceback" not in out
