"""The pictures of a recorded episode: the side-by-side video (hand_retarget_ros.viz.bag_video, replay --video) and
the plot over time (hand_retarget_ros.viz.plots), from a tiny bag written here with the recorder's topics."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from hand_pose_estimator.operator.synth_bag import synthesize, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.bags.typestore import BagError, msg_class
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.cli import main
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.viz.bag_video import BagVideoOptions, default_out, write_bag_video
from hand_retarget_ros.viz.episode_video import put_text
from hand_retarget_ros.viz.plots import PANELS, plot_bag, sliding_rate

CAM = CameraExtrinsics()
FRAME = "camera_depth_optical_frame"
T0 = 1_700_000_000_000_000_000
STATES = 20  # at 60 Hz: 10 video frames at the 30 fps cap
LATENCY_NS = 40_000_000


def header(stamp: int, frame_id: str = FRAME):
    time = msg_class("builtin_interfaces/msg/Time")(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
    return msg_class("std_msgs/msg/Header")(stamp=time, frame_id=frame_id)


def depth_image(stamp: int, w: int = 320, h: int = 240):
    """A table-like gradient with a near blob (the hand), 16UC1 mm."""
    d = np.tile(np.linspace(600, 1200, h, dtype=np.uint16)[:, None], (1, w))
    d[80:160, 120:200] = 450
    d[:4] = 0  # invalid
    img = msg_class("sensor_msgs/msg/Image")
    return img(header(stamp), h, w, "16UC1", 0, 2 * w, d.astype("<u2").view(np.uint8).reshape(-1))


def camera_info(stamp: int, p: Intrinsics):
    k = np.array([p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1], float)
    roi = msg_class("sensor_msgs/msg/RegionOfInterest")(0, 0, 0, 0, False)
    return msg_class("sensor_msgs/msg/CameraInfo")(
        header(stamp), p.height, p.width, "plumb_bob", np.zeros(5), k, np.eye(3).reshape(-1),
        np.hstack([k.reshape(3, 3), np.zeros((3, 1))]).reshape(-1), 0, 0, roi,
    )  # fmt: skip


def write_episode(path: Path, hand, with_state: bool = True) -> None:
    """STATES sim states at 60 Hz, half as many camera frames (depth, camera_info, skeleton + truth, actions
    received LATENCY_NS after their stamp), object pose and contact distances -- the recorder's layout."""
    sim = Simulator(hand)
    p = Intrinsics()
    js = msg_class("sensor_msgs/msg/JointState")
    with BagWriter(path) as w:
        for k in range(STATES):
            t = T0 + k * 16_666_667
            sim.step(1 / 60)
            if with_state:
                w.write_float_array("/sim/state", t, np.concatenate([sim.get_state(), sim.data.ctrl[hand.act_ids]]))
            else:
                q, qd = sim.joint_state()
                w.write_joint_state("/hand_model/joint_states", t, hand.actuator_names, q, qd)
            pos, quat = sim.object_pose()
            w.write_pose_stamped("/object/pose", t, pos + [0, 0, 0.002 * k], quat, "world")
            w.write_float_array("/hand_model/contact_distances", t, sim.contact_distances())
            if k % 2 == 0:
                w.write("/camera/depth/image_raw", "sensor_msgs/msg/Image", t, depth_image(t))
                w.write("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", t, camera_info(t, p))
                truth = CAM.to_camera(sim.keypoints())
                w.write_pose_array("/hand_pose/skeleton_gt", t, truth, FRAME)
                est = w.write_pose_array
                est("/hand_pose/skeleton", t, truth + 0.005, FRAME)  # log time = stamp: received at once
                a = js(
                    header(t, ""),
                    list(hand.actuator_names),
                    sim.data.ctrl[hand.act_ids].copy(),
                    np.zeros(0),
                    np.zeros(0),
                )
                w.write("/hand_model/actions", "sensor_msgs/msg/JointState", t + LATENCY_NS, a)


@pytest.fixture(scope="module")
def episode(tmp_path_factory, hand) -> Path:
    path = tmp_path_factory.mktemp("pictures") / "teleop_ep001"
    write_episode(path, hand)
    return path


def read_video(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), f"opencv cannot open {path}"
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            return frames
        frames.append(img)


def test_bag_video_frames_size_and_panels(episode: Path, tmp_path: Path) -> None:
    out = tmp_path / "ep.mp4"
    r = write_bag_video(episode, out, BagVideoOptions(progress=False))
    assert (r.frames, r.frame_size, r.states_from, r.depth_images) == (10, (1280, 480), "/sim/state", 10)
    assert r.fps == pytest.approx(30.0, rel=0.01)
    frames = read_video(out)
    assert len(frames) == 10 and frames[0].shape == (480, 1280, 3)
    scene, camera = frames[-1][:, :640].astype(float), frames[-1][:, 640:].astype(float)
    assert scene.std() > 10, "the scene panel shows a rendered scene"
    assert (scene.max(axis=2) < 8).mean() < 0.01, "no black void around the scene (the backdrop)"
    # the camera panel: the colour-mapped depth (the near blob red, the far rows dark blue) with the skeleton drawn
    blob, far = camera[200:280, 260:380].mean(axis=(0, 1)), camera[450:470, 20:200].mean(axis=(0, 1))
    assert blob[2] > blob[0] + 60 and far[0] > far[2] and blob[2] > far[2] + 50, (blob, far)
    assert camera[:3].max() < 30, "invalid depth (0) is black (the label's box starts below)"
    assert (camera.min(axis=2) > 200).sum() > 20, "the estimate's white bones are drawn"


def test_bag_video_from_joint_states_and_bad_states(hand, tmp_path: Path) -> None:
    """A replay's output bag (joint states + object pose, no /sim/state) renders; states of another model do not."""
    bag = tmp_path / "replayed"
    write_episode(bag, hand, with_state=False)
    r = write_bag_video(bag, tmp_path / "r.mp4", BagVideoOptions(progress=False))
    assert (r.frames, r.states_from) == (10, "/hand_model/joint_states")
    bad = tmp_path / "bad"
    with BagWriter(bad) as w:
        w.write_float_array("/sim/state", T0, np.zeros(7))
    with pytest.raises(BagError, match=r"/sim/state has \[7\] values"):
        write_bag_video(bad, tmp_path / "b.mp4", BagVideoOptions(progress=False))


def test_plot_writes_the_four_panels(episode: Path, tmp_path: Path) -> None:
    out = tmp_path / "ep.png"
    r = plot_bag(episode, out)
    assert r.panels == PANELS and all(r.has_data.values()), r.has_data
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (900, 900, 3)
    assert img.std() > 20 and (img < 128).mean() > 0.01, "not a blank image"
    assert sliding_rate(np.arange(0, 3, 0.1))[-1] == pytest.approx(10.0)


def test_cli_bag_plot_video_and_errors(episode: Path, tmp_path: Path, capsys) -> None:
    png, mp4 = tmp_path / "cli.png", tmp_path / "cli.mp4"
    assert main(["bag", "plot", str(episode), str(png)]) == 0 and cv2.imread(str(png)) is not None
    assert main(["bag", "video", str(episode), str(mp4), "--no-progress", "--max-fps", "60"]) == 0
    assert len(read_video(mp4)) == STATES
    assert main(["bag", "plot", str(tmp_path / "missing"), str(png)]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["teleop", "--pictures"]) == 2 and "add --record" in capsys.readouterr().err
    assert default_out(episode, ".mp4") == episode.parent / "teleop_ep001.mp4"
    assert default_out(tmp_path / "x.mcap", ".png") == tmp_path / "x.png"


def test_replay_video_is_side_by_side(tmp_path: Path) -> None:
    res = synthesize("hands/mpl_right.yaml", SceneConfig(), OperatorConfig(seed=0), None, CAM)
    n = 20
    demo = type(res.demo)(
        res.demo.stamps_ns[:n], res.demo.skeleton_world[:n], res.demo.intent[:n], res.demo.object_pos,
        res.demo.object_quat, res.demo.shape,
    )  # fmt: skip
    bag = tmp_path / "in.mcap"
    write_synth_bag(bag, type(res)(demo, res.noisy_cam[:n], res.dropped[:n]), CAM, FRAME)
    out = tmp_path / "replay.mp4"
    replay_bag(bag, None, ReplayOptions(retarget=RetargetConfig(method="ik"), progress=False, video=str(out)))
    frames = read_video(out)
    assert len(frames) == n // 2 and frames[0].shape == (480, 1280, 3)
    camera = frames[0][:, 640:].astype(float)
    assert (camera.min(axis=2) > 200).sum() > 20, "the input skeleton is drawn in the camera panel"


def test_labels_are_drawn_clean_on_each_frame() -> None:
    """A label is white text in a darkened box: no outline glyph wider than the text shows past it (the old
    outline, drawn thicker, advanced further and left "mmn"-like ghosts), and the frame outside the box is as it was."""
    img = np.full((480, 640, 3), 120, np.uint8)
    put_text(img, "t 12.34 s  object +3.1 cm  err 10.0 mm")
    changed = np.argwhere((img != 120).any(axis=2))
    (y0, x0), (y1, x1) = changed.min(axis=0), changed.max(axis=0)
    box = img[y0 : y1 + 1, x0 : x1 + 1]
    assert box.min() >= 120 * 2 // 7 - 1, "nothing darker than the box's own background: no black glyphs"
    assert (box.min(axis=2) > 200).sum() > 100, "the white text is there"
    assert y1 < 60 and x1 < 600, (y1, x1)
