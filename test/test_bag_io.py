"""Tests of hand_retarget_ros.bags.read / write / typestore: rosbag2 / MCAP round trips, flags, errors, recovery."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

with warnings.catch_warnings():  # mcap_ros2.reader warns on import that it is deprecated (naming mcap_ros1)
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

from hand_retarget_ros.bags.read import describe_bag, read_skeleton_bag, read_topic_arrays
from hand_retarget_ros.bags.typestore import TYPESTORE, BagError, msg_class
from hand_retarget_ros.bags.write import BagWriter

SKEL = "/hand_pose/skeleton"
T0 = 1_700_000_000_123_456_789  # sec and nanosec both non-trivial
DT = 16_666_667  # 60 Hz


def skeleton(i: int) -> np.ndarray:
    rng = np.random.default_rng(i)
    return rng.uniform(-0.1, 0.1, size=(21, 3)) + np.array([0.0, 0.0, 0.5])


@pytest.fixture(params=["dir", "file"])
def bag_path(request, tmp_path: Path) -> Path:
    """A bag directory or a bare .mcap path (both BagWriter forms)."""
    return tmp_path / ("bag" if request.param == "dir" else "bag.mcap")


def write_skeleton_bag(path: Path, n: int = 10, object_pose: bool = True) -> list[np.ndarray]:
    frames = [skeleton(i) for i in range(n)]
    with BagWriter(path) as w:
        if object_pose:
            w.write_pose_stamped("/object/pose", T0, [0.1, 0.2, 0.3], [0.5, 0.5, 0.5, 0.5], "world")
        for i, pts in enumerate(frames):
            w.write_pose_array(SKEL, T0 + i * DT, pts, "camera_depth_optical_frame")
    return frames


# ---------------------------------------------------------------------------- round trips


def test_skeleton_round_trip(bag_path: Path) -> None:
    frames = write_skeleton_bag(bag_path)
    bag = read_skeleton_bag(bag_path)
    assert len(bag.frames) == len(frames)
    for i, (frame, pts) in enumerate(zip(bag.frames, frames)):
        assert frame.error is None
        assert frame.stamp_ns == T0 + i * DT
        assert frame.frame_id == "camera_depth_optical_frame"
        assert frame.joints.shape == (21, 3) and frame.joints.dtype == np.float64
        np.testing.assert_array_equal(frame.joints, pts)
    assert bag.rate_hz == pytest.approx(60.0, rel=1e-6)
    pos, quat = bag.object_pose
    np.testing.assert_array_equal(pos, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(quat, [0.5, 0.5, 0.5, 0.5])
    assert bag.topics == {
        "/object/pose": "geometry_msgs/msg/PoseStamped",
        SKEL: "geometry_msgs/msg/PoseArray",
    }


def test_pose_array_header_and_identity_orientation(bag_path: Path) -> None:
    write_skeleton_bag(bag_path, n=2)
    msgs = read_topic_arrays(bag_path, SKEL)
    assert [t for t, _ in msgs] == [T0, T0 + DT]
    stamp, msg = msgs[1]
    assert msg.header.stamp.sec == (T0 + DT) // 10**9
    assert msg.header.stamp.nanosec == (T0 + DT) % 10**9
    assert len(msg.poses) == 21
    for pose in msg.poses:
        q = pose.orientation
        assert (q.w, q.x, q.y, q.z) == (1.0, 0.0, 0.0, 0.0)


def test_every_write_method_round_trips(bag_path: Path) -> None:
    names = [f"j{i}" for i in range(29)]
    pos = np.linspace(-1, 1, 29)
    vel = np.arange(29, dtype=float)
    string_t = msg_class("std_msgs/msg/String")
    pre = TYPESTORE.serialize_cdr(string_t(data="raw bytes"), "std_msgs/msg/String")
    with BagWriter(bag_path) as w:
        w.write_joint_state("/hand_model/actions", T0, names, pos, frame_id="hand")
        w.write_joint_state("/hand_model/joint_states", T0 + 1, names, pos, vel, -vel)
        w.write_pose_stamped("/object/pose", T0 + 2, np.array([1.0, 2.0, 3.0]), (0.0, 1.0, 0.0, 0.0), "world")
        w.write_float_array(
            "/hand_model/contact_distances", T0 + 3, [0.01] * 6, label="palm,thumb,index,middle,ring,pinky"
        )
        w.write_float_array("/sim/state", T0 + 4, np.arange(5.0))
        w.write_pose_array("/hand_model/keypoints", T0 + 5, np.zeros((21, 3)), "world")
        w.write("/note", "std_msgs/msg/String", T0 + 6, string_t(data="hello"))
        w.write_serialized("/note_raw", "std_msgs/msg/String", T0 + 7, pre)
        assert w.counts["/hand_model/actions"] == 1

    [(t, js)] = read_topic_arrays(bag_path, "/hand_model/actions")
    assert t == T0 and js.name == names and js.header.frame_id == "hand"
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == divmod(T0, 10**9)
    np.testing.assert_array_equal(js.position, pos)
    assert js.velocity.size == 0 and js.effort.size == 0

    [(_, js)] = read_topic_arrays(bag_path, "/hand_model/joint_states")
    np.testing.assert_array_equal(js.velocity, vel)
    np.testing.assert_array_equal(js.effort, -vel)

    [(t, ps)] = read_topic_arrays(bag_path, "/object/pose")
    assert t == T0 + 2 and ps.header.frame_id == "world"
    assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == (1.0, 2.0, 3.0)
    o = ps.pose.orientation
    assert (o.w, o.x, o.y, o.z) == (0.0, 1.0, 0.0, 0.0)

    [(_, fa)] = read_topic_arrays(bag_path, "/hand_model/contact_distances")
    np.testing.assert_array_equal(fa.data, [0.01] * 6)
    [dim] = fa.layout.dim
    assert (dim.label, dim.size, dim.stride) == ("palm,thumb,index,middle,ring,pinky", 6, 6)
    [(t, st)] = read_topic_arrays(bag_path, "/sim/state")
    assert t == T0 + 4 and st.layout.dim == []
    np.testing.assert_array_equal(st.data, np.arange(5.0))

    [(_, kp)] = read_topic_arrays(bag_path, "/hand_model/keypoints")
    assert len(kp.poses) == 21
    assert read_topic_arrays(bag_path, "/note")[0][1].data == "hello"
    assert read_topic_arrays(bag_path, "/note_raw")[0][1].data == "raw bytes"

    summary = describe_bag(bag_path)
    assert summary.counts == {t: 1 for t in summary.topics}
    assert len(summary.topics) == 8
    assert (summary.start_ns, summary.end_ns, summary.recovered) == (T0, T0 + 7, False)


def test_written_bag_is_readable_by_mcap_ros2(bag_path: Path) -> None:
    frames = write_skeleton_bag(bag_path, n=3)
    with BagWriter(bag_path.with_name("js"), overwrite=True) as w:
        w.write_joint_state("/hand_model/actions", T0, ["a", "b"], [0.5, -0.5])
    storage = bag_path if bag_path.suffix == ".mcap" else bag_path / f"{bag_path.name}.mcap"
    assert storage.is_file()
    msgs = list(read_ros2_messages(str(storage), topics=[SKEL]))
    assert len(msgs) == 3
    for i, m in enumerate(msgs):
        assert m.log_time_ns == T0 + i * DT
        assert m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec == T0 + i * DT
        pts = np.array([[p.position.x, p.position.y, p.position.z] for p in m.ros_msg.poses])
        np.testing.assert_array_equal(pts, frames[i])
    js_path = bag_path.with_name("js") / "js.mcap"
    [js] = list(read_ros2_messages(str(js_path)))
    assert list(js.ros_msg.name) == ["a", "b"] and list(js.ros_msg.position) == [0.5, -0.5]


def test_writer_storage_path_and_layout(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "rec") as w:
        w.write_float_array("/x", 1, [1.0])
    assert w.storage_path == tmp_path / "rec" / "rec.mcap"
    assert (tmp_path / "rec" / "metadata.yaml").is_file()
    with BagWriter(tmp_path / "one.mcap") as w:
        w.write_float_array("/x", 1, [1.0])
    assert w.storage_path == tmp_path / "one.mcap" and w.storage_path.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.mcap", "rec"]  # no leftovers


def test_reads_sqlite3_bag(tmp_path: Path) -> None:
    path = tmp_path / "sq"
    msg = msg_class("geometry_msgs/msg/PoseArray")(
        header=msg_class("std_msgs/msg/Header")(
            stamp=msg_class("builtin_interfaces/msg/Time")(sec=1, nanosec=0), frame_id="cam"
        ),
        poses=[],
    )
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection(SKEL, "geometry_msgs/msg/PoseArray", typestore=TYPESTORE)
        w.write(conn, 10**9, TYPESTORE.serialize_cdr(msg, "geometry_msgs/msg/PoseArray"))
    bag = read_skeleton_bag(path)
    assert len(bag.frames) == 1 and bag.frames[0].joints is None
    assert read_skeleton_bag(next(path.glob("*.db3"))).frames[0].stamp_ns == 10**9


# ------------------------------------------------------------------ frames and flags


def test_empty_pose_array_means_no_hand(bag_path: Path) -> None:
    with BagWriter(bag_path) as w:
        w.write_pose_array(SKEL, T0, np.zeros((0, 3)), "cam")
        w.write_pose_array(SKEL, T0 + DT, skeleton(0), "cam")
    bag = read_skeleton_bag(bag_path)
    assert bag.frames[0].joints is None and bag.frames[0].error is None
    assert bag.frames[1].joints is not None
    assert bag.object_pose is None


def test_bad_frames_are_flagged_not_dropped(bag_path: Path) -> None:
    nan = skeleton(1)
    nan[4, 2] = np.nan
    inf = skeleton(2)
    inf[0, 0] = np.inf
    far = skeleton(3)
    far[7, 1] = 42.0
    with BagWriter(bag_path) as w:
        for i, pts in enumerate([skeleton(0), nan, skeleton(0)[:20], inf, far, skeleton(4)]):
            w.write_pose_array(SKEL, T0 + i * DT, pts, "cam")
    frames = read_skeleton_bag(bag_path).frames
    assert len(frames) == 6
    assert frames[0].error is None and frames[5].error is None
    for f in frames[1:5]:
        assert f.joints is None and isinstance(f.error, str) and f.error
    assert "non-finite" in frames[1].error and "[4]" in frames[1].error
    assert "21" in frames[2].error and "20" in frames[2].error
    assert "non-finite" in frames[3].error
    assert "absurd" in frames[4].error and "[7]" in frames[4].error
    assert [f.stamp_ns for f in frames] == [T0 + i * DT for i in range(6)]


def test_rate(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "one") as w:
        w.write_pose_array(SKEL, T0, skeleton(0), "cam")
    assert read_skeleton_bag(tmp_path / "one").rate_hz == 60.0
    with BagWriter(tmp_path / "thirty") as w:
        for i in range(5):
            w.write_pose_array(SKEL, T0 + i * 33_333_333, skeleton(i), "cam")
    assert read_skeleton_bag(tmp_path / "thirty").rate_hz == pytest.approx(30.0, rel=1e-6)


# ------------------------------------------------------------------------------ errors


def test_missing_topic_lists_topics(bag_path: Path) -> None:
    write_skeleton_bag(bag_path, n=2)
    with pytest.raises(BagError) as err:
        read_skeleton_bag(bag_path, topic="/nope")
    text = str(err.value)
    assert "/nope" in text and SKEL in text and "/object/pose" in text and str(bag_path) in text
    with pytest.raises(BagError, match="/nope"):
        read_topic_arrays(bag_path, "/nope")


def test_wrong_message_type(bag_path: Path) -> None:
    with BagWriter(bag_path) as w:
        w.write_joint_state(SKEL, T0, ["a"], [0.0])
        w.write_float_array("/object/pose", T0, [1.0])
    with pytest.raises(BagError, match="PoseArray"):
        read_skeleton_bag(bag_path)
    with pytest.raises(BagError, match="PoseStamped"):
        read_skeleton_bag(_only_object(bag_path))


def _only_object(bag_path: Path) -> Path:
    """A bag with a good skeleton topic but a Float64MultiArray on /object/pose."""
    path = bag_path.with_name("obj_" + bag_path.name)
    with BagWriter(path) as w:
        w.write_pose_array(SKEL, T0, skeleton(0), "cam")
        w.write_float_array("/object/pose", T0, [1.0])
    return path


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        read_skeleton_bag(tmp_path / "missing")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="not a rosbag2"):
        read_skeleton_bag(tmp_path / "notes.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 directory"):
        read_skeleton_bag(tmp_path / "empty")
    (tmp_path / "garbage.mcap").write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(BagError, match="garbage.mcap"):
        read_skeleton_bag(tmp_path / "garbage.mcap")
    (tmp_path / "zero.mcap").write_bytes(b"")
    with pytest.raises(BagError):
        read_skeleton_bag(tmp_path / "zero.mcap")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    with pytest.raises(BagError, match="broken"):
        read_skeleton_bag(broken)


def test_writer_refuses_existing_unless_overwrite(bag_path: Path, tmp_path: Path) -> None:
    write_skeleton_bag(bag_path, n=1)
    with pytest.raises(BagError, match="exists"):
        BagWriter(bag_path)
    write_skeleton_bag_over = BagWriter(bag_path, overwrite=True)
    with write_skeleton_bag_over as w:
        w.write_pose_array(SKEL, T0, skeleton(9), "cam")
        w.write_pose_array(SKEL, T0 + DT, skeleton(9), "cam")
    assert len(read_skeleton_bag(bag_path, object_topic="/none").frames) == 2
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("...")
    with pytest.raises(BagError, match="refusing"):
        BagWriter(precious, overwrite=True)
    assert (precious / "thesis.tex").exists()


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "b") as w:
        with pytest.raises(BagError, match="shape"):
            w.write_pose_array(SKEL, T0, np.zeros((21, 2)), "cam")
        with pytest.raises(BagError, match="names"):
            w.write_joint_state("/js", T0, ["a", "b"], [1.0])
        with pytest.raises(BagError, match="stamp_ns"):
            w.write_float_array("/f", -1, [1.0])
        w.write_float_array("/f", T0, [1.0])
        with pytest.raises(BagError, match="already has type"):
            w.write_pose_array("/f", T0, np.zeros((21, 3)), "cam")
        with pytest.raises(BagError, match="unknown message type"):
            w.write("/x", "no_msgs/msg/Nope", T0, object())
    with pytest.raises(BagError, match="closed"):
        w.write_float_array("/f", T0, [1.0])


# ---------------------------------------------------------------------------- recovery


def _read_cut(path: Path) -> tuple[int | None, list[str]]:
    """Read a damaged bag: (frames recovered or None for BagError, warnings)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            bag = read_skeleton_bag(path)
        except BagError:
            return None, [str(w.message) for w in caught]
    return len(bag.frames), [str(w.message) for w in caught]


def _cut_copy(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.3, 0.6, 0.9, 0.999])
def test_truncated_small_mcap_recovers_or_bag_error(tmp_path: Path, fraction: float) -> None:
    write_skeleton_bag(tmp_path / "bag", n=30)
    cut = _cut_copy(tmp_path / "bag" / "bag.mcap", tmp_path / "cut.mcap", fraction)
    n, caught = _read_cut(cut)  # any exception other than BagError fails the test
    if n is not None:
        assert 0 < n <= 30
        assert any("recovered" in w for w in caught)


def test_truncated_multichunk_mcap_recovers_frames_with_warning(tmp_path: Path) -> None:
    # rosbags writes a chunk per MiB; 1800 skeletons (~2.3 MB) span 3 chunks.
    frames = write_skeleton_bag(tmp_path / "big.mcap", n=1800, object_pose=False)
    cut = _cut_copy(tmp_path / "big.mcap", tmp_path / "cut.mcap", 0.6)
    with pytest.warns(UserWarning, match=r"recovered \d+ messages"):
        bag = read_skeleton_bag(cut)
    assert 0 < len(bag.frames) < 1800
    for i, frame in enumerate(bag.frames):  # a prefix, intact
        assert frame.error is None and frame.stamp_ns == T0 + i * DT
        np.testing.assert_array_equal(frame.joints, frames[i])
    assert bag.rate_hz == pytest.approx(60.0, rel=1e-6)
    with pytest.warns(UserWarning):
        summary = describe_bag(cut)
    assert summary.recovered and summary.counts[SKEL] == len(bag.frames)


def test_truncated_bag_directory_and_killed_recorder(tmp_path: Path) -> None:
    write_skeleton_bag(tmp_path / "big", n=1800, object_pose=False)
    # metadata.yaml present, storage file cut
    damaged = tmp_path / "damaged"
    shutil.copytree(tmp_path / "big", damaged)
    _cut_copy(tmp_path / "big" / "big.mcap", damaged / "big.mcap", 0.6)
    with pytest.warns(UserWarning, match="recovered"):
        assert 0 < len(read_skeleton_bag(damaged).frames) < 1800
    # recorder killed: no metadata.yaml, unfinished mcap
    killed = tmp_path / "killed"
    killed.mkdir()
    _cut_copy(tmp_path / "big" / "big.mcap", killed / "killed_0.mcap", 0.6)
    with pytest.warns(UserWarning, match="metadata.yaml is missing"):
        assert 0 < len(read_skeleton_bag(killed).frames) < 1800


def test_aborted_writer_leaves_recoverable_bag(tmp_path: Path) -> None:
    path = tmp_path / "aborted.mcap"
    with pytest.raises(RuntimeError):
        with BagWriter(path) as w:
            for i in range(1800):
                w.write_pose_array(SKEL, T0 + i * DT, skeleton(i % 7), "cam")
            raise RuntimeError("recorder crashed")
    assert path.is_file() and not any(p.name.startswith(".") for p in tmp_path.iterdir())
    n, caught = _read_cut(path)
    assert n is not None and 0 < n < 1800  # the chunks flushed before the crash
    assert any("recovered" in w for w in caught)
