"""camera_node in real processes over Fast DDS (loopback, random domain): the synthetic source with
ground truth, a PNG folder with bad frames, the realsense source without a driver or device; plus the
bag image conversion in-process."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from hand_pose_estimator.frame_sources import BagCameraSource, check_frame
from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.bags.typestore import TYPESTORE
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS
from ros_helpers import GraphProbe, NodeProcess, ros_env, wait_until, write_params

NODE = "hand_pose_estimator.nodes.camera_node"
FRAME = "camera_depth_optical_frame"


def _stamp(msg) -> int:
    return rc.stamp_to_ns(msg.header.stamp)


def test_synthetic_source_publishes_depth_info_and_ground_truth(tmp_path: Path) -> None:
    env = ros_env()
    params = write_params(
        tmp_path / "cam.yaml",
        "camera_node",
        source="synthetic",
        rate_hz=15.0,
        width=160,
        height=120,
        start_delay_s=0.5,
        seed=2,
    )
    with GraphProbe(env) as probe:
        imgs = probe.collect("/camera/depth/image_raw", Image, qos_profile_sensor_data)
        infos = probe.collect("/camera/depth/camera_info", CameraInfo, qos_profile_sensor_data)
        gts = probe.collect("/hand_pose/skeleton_gt", PoseArray)
        init = probe.collect("/object/initial_pose", PoseStamped, LATCHED_QOS)
        with NodeProcess(NODE, env, tmp_path / "cam.log", params) as node:
            imgs.wait_for(6, timeout=45)
            node.wait_for_output("synthetic operator seed 2", timeout=10)
            assert node.alive
        log = node.output()
    assert "Traceback" not in log
    pose = init.wait_for(1, timeout=10)
    assert pose.header.frame_id == "world" and abs(pose.pose.position.z - 0.035) < 1e-6
    info_by_stamp = {_stamp(m): m for m in infos.msgs}
    gt_by_stamp = {_stamp(m): m for m in gts.msgs}
    k = Intrinsics().scaled(160, 120)
    for img in imgs.msgs[1:5]:  # the first pair may race the subscription matching
        assert (img.encoding, img.height, img.width, img.step) == ("16UC1", 120, 160, 320)
        assert img.header.frame_id == FRAME and len(img.data) == 120 * 320
        depth = rc.image_to_numpy(img, np.uint16)
        assert 0.2 < (depth > 0).mean() < 1.0 and depth.max() <= 1500
        info = info_by_stamp[_stamp(img)]
        assert (info.width, info.height, info.header.frame_id) == (160, 120, FRAME)
        np.testing.assert_allclose(np.asarray(info.k).reshape(3, 3), k.K)
        assert info.distortion_model == "plumb_bob" and not np.any(info.d)
        gt = gt_by_stamp[_stamp(img)]
        pts = rc.pose_array_to_points(gt)
        assert gt.header.frame_id == FRAME and pts.shape == (21, 3) and (pts[:, 2] > 0.3).all()
        # the hand is where its ground truth projects: the middle MCP's pixel is on the hand's skin
        u, v = np.rint(k.project(pts[9])).astype(int)
        patch = depth[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2].astype(float)
        patch = patch[patch > 0]
        assert patch.size and abs(np.median(patch) / 1000.0 - pts[9, 2]) < 0.03


def _write_png(path: Path, img: np.ndarray) -> None:
    assert cv2.imwrite(str(path), img)


def test_file_source_skips_bad_frames(tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    good = [np.full((240, 320), 400 + 100 * i, np.uint16) for i in range(3)]
    for g in good:
        g[:10] = 0  # some invalid pixels
    _write_png(folder / "000.png", good[0])
    (folder / "001.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not a png")
    _write_png(folder / "002.png", good[1])
    _write_png(folder / "003.png", np.full((120, 160), 500, np.uint16))  # wrong size
    _write_png(folder / "004.png", np.zeros((240, 320), np.uint16))  # all invalid
    _write_png(folder / "005.png", np.full((240, 320), 50, np.uint8))  # 8-bit
    _write_png(folder / "006.png", good[2])
    (folder / "notes.txt").write_text("ignored")
    Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5).to_yaml(folder / "intrinsics.yaml")
    env = ros_env()
    params = write_params(
        tmp_path / "cam.yaml",
        "camera_node",
        source="file",
        input_path=str(folder),
        rate_hz=20.0,
        start_delay_s=0.3,
        wait_for_subscribers=1,
    )
    with GraphProbe(env) as probe:
        imgs = probe.collect("/camera/depth/image_raw", Image, qos_profile_sensor_data)
        infos = probe.collect("/camera/depth/camera_info", CameraInfo, qos_profile_sensor_data)
        node = NodeProcess(NODE, env, tmp_path / "cam.log", params).start()
        rc_ = node.wait(20)
        node.stop()
        wait_until(lambda: len(imgs) >= 3, 10, "3 good frames")
    log = node.output()
    assert rc_ == 0 and "Traceback" not in log, log
    for reason in (
        "001.png: unreadable PNG",
        "003.png: wrong size 160x120 (expected 320x240)",
        "004.png: all pixels invalid",
        "005.png: not a 16-bit depth image",
    ):
        assert f"skipping bad frame {reason}" in log, log
    assert "published 3 frames, skipped 4 bad ones of 7" in log
    got = [rc.image_to_numpy(m, np.uint16) for m in imgs.msgs]
    assert len(got) == 3 and all(np.array_equal(a, b) for a, b in zip(got, good))
    assert infos.msgs[0].k[0] == 300.0 and infos.msgs[0].k[2] == 159.5


def test_realsense_without_driver_or_device_or_bad_parameters_exit_2(tmp_path: Path) -> None:
    env = ros_env()
    params = write_params(tmp_path / "cam.yaml", "camera_node", source="realsense")
    bad = write_params(tmp_path / "bad.yaml", "camera_node", source="file")
    stub = tmp_path / "stub"
    stub.mkdir()
    (stub / "pyrealsense2.py").write_text("class context:\n    def query_devices(self):\n        return []\n")
    stub_env = dict(env, PYTHONPATH=f"{stub}:{env['PYTHONPATH']}")
    runs = [
        NodeProcess(NODE, e, tmp_path / f"rs{i}.log", p).start()
        for i, (e, p) in enumerate(((env, params), (stub_env, params), (env, bad)))
    ]  # concurrently
    (code_a, code_b, code_c) = (n.wait(30) for n in runs)
    out_a, out_b, out_c = (n.output() for n in runs)
    for n in runs:
        n.stop()
    # this venv has no pyrealsense2; with it installed but no camera, the same exit code
    assert code_a == 2 and "cannot start:" in out_a and "Traceback" not in out_a, out_a
    assert "pyrealsense2 is not installed" in out_a or "no RealSense device found" in out_a
    assert code_b == 2 and "cannot start: no RealSense device found" in out_b and "Traceback" not in out_b, out_b
    assert code_c == 2 and "cannot start: source 'file' needs parameter 'input_path'" in out_c, out_c
    assert "Traceback" not in out_c


# --- in-process: bag images ------------------------------------------------------------------------------
def _ros_image(arr: np.ndarray, encoding: str, stamp: int):
    Img = TYPESTORE.types["sensor_msgs/msg/Image"]
    Hdr = TYPESTORE.types["std_msgs/msg/Header"]
    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    a = np.ascontiguousarray(arr)
    return Img(
        header=Hdr(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=FRAME),
        height=a.shape[0],
        width=a.shape[1],
        encoding=encoding,
        is_bigendian=0,
        step=a.strides[0],
        data=a.reshape(-1).view(np.uint8),
    )


def test_bag_images_and_intrinsics(tmp_path: Path) -> None:
    mm = np.full((24, 32), 600, np.uint16)
    metres = np.full((24, 32), 0.6, np.float32)
    metres[0, 0] = np.nan
    k = Intrinsics(32, 24, 30.0, 31.0, 15.5, 11.5)
    Info = TYPESTORE.types["sensor_msgs/msg/CameraInfo"]
    bag = tmp_path / "bag"
    t0 = 1_700_000_000_000_000_000
    with BagWriter(bag) as w:
        w.write("/camera/depth/image_raw", "sensor_msgs/msg/Image", t0, _ros_image(mm, "16UC1", t0))
        w.write("/camera/depth/image_raw", "sensor_msgs/msg/Image", t0 + 1, _ros_image(metres, "32FC1", t0 + 1))
        w.write(
            "/camera/depth/image_raw", "sensor_msgs/msg/Image", t0 + 2, _ros_image(mm.astype(np.uint8), "rgb8", t0 + 2)
        )
        ci = _ros_image(mm, "16UC1", t0)  # borrow its header
        d = k.to_camera_info_dict()
        w.write(
            "/camera/depth/camera_info",
            "sensor_msgs/msg/CameraInfo",
            t0,
            Info(
                header=ci.header,
                height=24,
                width=32,
                distortion_model="plumb_bob",
                d=np.zeros(5),
                k=np.array(d["k"]),
                r=np.array(d["r"]),
                p=np.array(d["p"]),
                binning_x=0,
                binning_y=0,
                roi=TYPESTORE.types["sensor_msgs/msg/RegionOfInterest"](
                    x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                ),
            ),
        )
    src = BagCameraSource(bag, "/camera/depth/image_raw", "/camera/depth/camera_info", Intrinsics())
    assert src.length == 3 and src.intrinsics == k
    f0, f1, f2 = (src.frame(i) for i in range(3))
    assert np.array_equal(f0.depth_mm, mm) and check_frame(f0.depth_mm, 32, 24) is None
    assert f1.depth_mm[0, 0] == 0 and (f1.depth_mm.reshape(-1)[1:] == 600).all()
    assert f2.depth_mm is None and "unsupported encoding 'rgb8'" in f2.error
    assert check_frame(mm, 64, 48).startswith("wrong size")
    big = _ros_image(mm.byteswap(), "16UC1", t0)
    big.is_bigendian = 1
    assert np.array_equal(depth_image_to_mm(big), mm)
    with pytest.raises(ValueError, match="inconsistent"):
        bad = _ros_image(mm, "16UC1", t0)
        bad.height = 100
        depth_image_to_mm(bad)
