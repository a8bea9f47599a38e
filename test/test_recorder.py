"""Recorder: the crash-safe episode writer and its recovery (core, no ROS), then recorder_node in a real
process fed by a publisher of this test: SIGKILL loss bound (the flush interval plus the recorder's own measured
lag: no wall-clock constant), services, episode splits, metadata, Ctrl-C."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from hand_retarget_ros.bags.crash_safe_writer import EpisodeWriter, RecordingError, qos_profile_dict
from hand_retarget_ros.bags.read import describe_bag
from hand_retarget_ros.bags.recovery import recover_bag
from hand_retarget_ros.bags.typestore import TYPESTORE, BagError
from hand_retarget_ros.episodes.metadata import (
    EPISODE_METADATA_TOPIC,
    EpisodeStats,
    episode_metadata_json,
    read_episode_metadata,
)
from hand_retarget_ros.episodes.metrics import episode_metrics

PS = "geometry_msgs/msg/PoseStamped"
FMA = "std_msgs/msg/Float64MultiArray"
T = TYPESTORE.types


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def pose_cdr(seq: int, stamp_ns: int, z: float = 0.035) -> bytes:
    sec, nsec = divmod(stamp_ns, 10**9)
    msg = T[PS](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="world"
        ),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(seq), y=0.0, z=z),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    return bytes(TYPESTORE.serialize_cdr(msg, PS))


def contact_cdr(values) -> bytes:
    msg = T[FMA](
        layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0), data=np.asarray(values, dtype=np.float64)
    )
    return bytes(TYPESTORE.serialize_cdr(msg, FMA))


def read_with_rosbags(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with Reader(bag) as r:
        for conn, stamp, data in r.messages():
            out.setdefault(conn.topic, []).append((stamp, TYPESTORE.deserialize_cdr(data, conn.msgtype)))
    return out


def read_with_mcap_ros2(mcap: Path) -> dict[str, list]:
    """The independent decoder: mcap's indexed reader + mcap_ros2 (parses the ros2msg schemas)."""
    out: dict[str, list] = {}
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def bag_mcap(bag: Path) -> Path:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    (name,) = info["relative_file_paths"]
    return bag / name


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


# --------------------------------------------------------------------------------------------
# core: writer, statistics, recovery
# --------------------------------------------------------------------------------------------


def test_closed_bag_reads_with_rosbags_and_mcap_ros2(tmp_path: Path) -> None:
    bag = tmp_path / "ep"
    t0 = 1_700_000_000 * 10**9
    with EpisodeWriter(bag) as w:
        w.add_topic("/object/pose", PS, [qos_profile_dict(durability="transient_local", depth=1)])
        w.write_string(EPISODE_METADATA_TOPIC, episode_metadata_json("start", episode=3, object="sphere"), t0)
        for i in range(50):
            w.write("/object/pose", pose_cdr(i, t0 + i * 10**7), t0 + i * 10**7)
            w.write_msg(
                "/hand_model/contact_distances",
                FMA,
                TYPESTORE.deserialize_cdr(contact_cdr([0.01 * i] * 6), FMA),
                t0 + i * 10**7,
            )
        w.set_custom_data("success", "true")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 101 and info["custom_data"] == {"success": "true"}
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/object/pose": 50, "/hand_model/contact_distances": 50, EPISODE_METADATA_TOPIC: 1}
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in info["topics_with_message_count"]
    }
    assert qos["/object/pose"][0]["durability"] == "transient_local"
    assert all(
        t["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for t in info["topics_with_message_count"]
    )

    rb = read_with_rosbags(bag)
    mc = read_with_mcap_ros2(bag_mcap(bag))
    for got in (rb, mc):
        assert {k: len(v) for k, v in got.items()} == counts
        assert [m.pose.position.x for _, m in got["/object/pose"]] == [float(i) for i in range(50)]
        assert got["/hand_model/contact_distances"][7][1].data[0] == pytest.approx(0.07)
        assert json.loads(got[EPISODE_METADATA_TOPIC][0][1].data)["episode"] == 3
    assert [s for s, _ in rb["/object/pose"]] == [t0 + i * 10**7 for i in range(50)]
    summary = describe_bag(bag)
    assert not summary.recovered and summary.counts["/object/pose"] == 50
    # the rosbag2 metadata record inside the MCAP, as the rosbag2 mcap plugin writes it
    with bag_mcap(bag).open("rb") as f:
        (rec,) = list(make_reader(f).iter_metadata())
    assert rec.name == "rosbag2" and "serialized_metadata" in rec.metadata


def test_nothing_older_than_the_flush_interval_stays_in_memory(tmp_path: Path) -> None:
    clock = FakeClock()
    w = EpisodeWriter(tmp_path / "ep", flush_interval_s=0.25, clock=clock)
    w.add_topic("/object/pose", PS)
    for i in range(10):  # 10 messages within 0.09 s: held in the open chunk
        clock.t = i * 0.01
        w.write("/object/pose", pose_cdr(i, i), i + 1)
    with pytest.raises(BagError, match="no complete message"):  # nothing on disk yet
        describe_bag(tmp_path / "ep")
    clock.t = 0.25
    assert w.maybe_flush()  # the node's 0.1 s timer calls this
    assert not w.maybe_flush()  # nothing pending
    with pytest.warns(UserWarning, match="recovered"):
        assert describe_bag(tmp_path / "ep").counts["/object/pose"] == 10
    clock.t = 0.6
    w.write("/object/pose", pose_cdr(10, 10), 11)  # a write after the interval flushes by itself
    with pytest.warns(UserWarning):
        assert describe_bag(tmp_path / "ep").counts["/object/pose"] == 11
    w.abort()


def test_recover_a_cut_file_at_any_point(tmp_path: Path) -> None:
    """A recording cut anywhere (SIGKILL, full disk) recovers every chunk written before the cut."""
    src = tmp_path / "src"
    w = EpisodeWriter(src)
    w.write_string(EPISODE_METADATA_TOPIC, episode_metadata_json("start", episode=0), 1)
    w.add_topic("/object/pose", PS)
    w.add_topic("/hand_model/contact_distances", FMA)
    sizes = [w.storage_path.stat().st_size]
    for chunk in range(8):
        for i in range(10):
            k = chunk * 10 + i
            w.write("/object/pose", pose_cdr(k, k), 10 + k)
            w.write("/hand_model/contact_distances", contact_cdr([0.002] * 6), 10 + k)
        w.flush()
        sizes.append(w.storage_path.stat().st_size)
    w.abort()
    data = w.storage_path.read_bytes()
    mid = [(a + b) // 2 for a, b in zip(sizes, sizes[1:])]  # inside chunk k (+ its message indexes)
    case = tmp_path / "cut_first"
    case.mkdir()
    (case / "cut_first.mcap").write_bytes(data[: mid[0]])
    with pytest.raises(RecordingError, match="no complete message"):
        recover_bag(case)
    for complete_chunks, cut in ((1, mid[1]), (3, mid[3]), (8, len(data) - 1)):
        case = tmp_path / f"cut{cut}"
        case.mkdir()
        (case / f"{case.name}.mcap").write_bytes(data[:cut])
        rep = recover_bag(case)
        assert rep.recovered and rep.problems
        assert rep.counts["/object/pose"] == 10 * complete_chunks
        rb = read_with_rosbags(case)
        assert [m.pose.position.x for _, m in rb["/object/pose"]] == list(range(10 * complete_chunks))
        assert len(read_with_mcap_ros2(bag_mcap(case))[EPISODE_METADATA_TOPIC]) == 2  # start + recovered
        meta = read_episode_metadata(case)
        assert [m["phase"] for m in meta] == ["start", "recovered"] and meta[0]["episode"] == 0
        custom = yaml.safe_load((case / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
        assert custom["phase"] == "recovered" and json.loads(custom["episode_metadata"])["counts"]
        assert sorted(p.name for p in case.iterdir()) == sorted(["metadata.yaml", f"{case.name}.mcap"])
    assert not recover_bag(tmp_path / f"cut{len(data) - 1}").recovered  # complete now: nothing to do


def killed_bag(src: Path) -> EpisodeWriter:
    """A 5-message /object/pose bag whose writer died after a flush (no footer, no metadata.yaml)."""
    w = EpisodeWriter(src)
    w.add_topic("/object/pose", PS)
    for i in range(5):
        w.write("/object/pose", pose_cdr(i, i), i + 1)
    w.flush()
    w.abort()
    return w


def test_recover_to_another_path_and_bad_input(tmp_path: Path) -> None:
    src = tmp_path / "src"
    w = killed_bag(src)
    before = w.storage_path.read_bytes()
    rep = recover_bag(src, tmp_path / "fixed")
    assert rep.output == tmp_path / "fixed" and rep.counts["/object/pose"] == 5
    assert w.storage_path.read_bytes() == before  # the source is left alone
    assert len(read_with_rosbags(tmp_path / "fixed")["/object/pose"]) == 5
    recover_bag(src, tmp_path / "bare.mcap")  # bare MCAP output
    assert len(read_with_mcap_ros2(tmp_path / "bare.mcap")["/object/pose"]) == 5
    with pytest.raises(RecordingError, match="already exists"):
        recover_bag(src, tmp_path / "fixed")
    with pytest.raises(RecordingError, match="no such file"):
        recover_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no .mcap"):
        recover_bag(tmp_path / "empty")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="no complete message"):
        recover_bag(tmp_path / "junk")
    assert sorted(p.name for p in (tmp_path / "junk").iterdir()) == ["junk.mcap"]  # nothing half-written


def test_recover_cli(tmp_path: Path) -> None:
    src = tmp_path / "src"
    killed_bag(src)

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "hand_retarget_ros.cli", "bag", "recover", *args],
            capture_output=True,
            text=True,
            timeout=60,
        )

    r = cli(str(src), "-o", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "recovered 5 messages" in r.stdout and str(tmp_path / "out") in r.stdout
    r = cli(str(src))
    assert r.returncode == 0 and (src / "metadata.yaml").exists()
    r = cli(str(src))
    assert r.returncode == 0 and "complete" in r.stdout
    r = cli(str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such file" in r.stderr


def test_episode_stats_match_the_metrics_of_the_recorded_streams() -> None:
    stats = EpisodeStats()
    rng = np.random.default_rng(0)
    z = np.r_[np.full(40, 0.035), 0.035 + np.linspace(0, 0.2, 60)]
    contact = np.where(np.arange(100)[:, None] > 30, 0.003, 0.08) * np.ones((100, 6)) + rng.uniform(0, 1e-3, (100, 6))
    stats.feed("/hand_model/contact_distances", FMA, contact_cdr(contact[0]))  # before any pose: not a frame
    for k in range(100):
        stats.feed("/object/pose", PS, pose_cdr(k, k, float(z[k])))
        stats.feed("/hand_model/contact_distances", FMA, contact_cdr(contact[k]))
    stats.feed("/object/pose", PS, b"garbage")
    m = stats.metrics()
    ref = episode_metrics(z, 0.035, contact)
    assert m["rest_z"] == pytest.approx(0.035) and stats.decode_errors == 1
    assert {k: m[k] for k in ref} == ref and m["success"]
    assert not EpisodeStats().metrics()["success"]


def test_episode_stats_score_the_demonstration_not_the_hand_relaxing_after_it() -> None:
    """Frames more than tail_s after the last skeleton (the watchdog relaxing the hand) are not scored."""
    stats = EpisodeStats(tail_s=0.5)
    ms = 1_000_000
    z = np.r_[np.full(30, 0.035), 0.035 + np.linspace(0, 0.2, 50), np.full(40, 0.035)]  # lifted, then dropped
    contact = np.full((120, 6), 0.003)
    for k in range(120):
        t = k * 20 * ms  # 50 Hz
        if k < 80:
            stats.feed("/hand_pose/skeleton", "geometry_msgs/msg/PoseArray", b"", t)  # the stream ends at frame 79
        stats.feed("/object/pose", PS, pose_cdr(k, k, float(z[k])), t)
        stats.feed("/hand_model/contact_distances", FMA, contact_cdr(contact[k]), t)
    m = stats.metrics()
    # scored: frames up to 79 + 0.5 s / 20 ms = frame 104 (the object on the table again from frame 80)
    assert m["unscored_tail_frames"] == 120 - 105 and m["frames"] == 105
    assert m == {**episode_metrics(z[:105], 0.035, contact[:105]), "rest_z": m["rest_z"], "unscored_tail_frames": 15}
    lifted = EpisodeStats(tail_s=0.0)
    for k in range(80):
        lifted.feed("/hand_pose/skeleton", "geometry_msgs/msg/PoseArray", b"", k * 20 * ms)
        lifted.feed("/object/pose", PS, pose_cdr(k, k, float(z[k])), k * 20 * ms)
        lifted.feed("/hand_model/contact_distances", FMA, contact_cdr(contact[k]), k * 20 * ms)
    assert lifted.metrics()["success"] and lifted.metrics()["unscored_tail_frames"] == 0


# --------------------------------------------------------------------------------------------
# recorder_node in a real process
# --------------------------------------------------------------------------------------------

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from std_msgs.msg import Float64MultiArray, Int32  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from ros_helpers import GraphProbe, NodeProcess, ros_env, wait_until, write_params  # noqa: E402


def start_recorder(tmp_path: Path, env: dict[str, str], **params) -> NodeProcess:
    params.setdefault("output_dir", str(tmp_path / "bags"))
    params.setdefault("parameter_nodes", ["retarget_node"])
    pfile = write_params(tmp_path / "recorder.yaml", "recorder_node", **params)
    return NodeProcess("hand_retarget_ros.ros.nodes.recorder_node", env, tmp_path / "recorder.log", pfile).start()


@pytest.fixture
def graph(tmp_path: Path):
    """(env, probe): the probe is named like the retarget node and has its method parameters, so the
    recorder's parameter fetch has something to find; publishers of the sim's recorded topics."""
    env = ros_env()
    probe = GraphProbe(env, name="retarget_node")
    probe.node.declare_parameter("method", "hybrid")
    probe.node.declare_parameter("eval_mode", "kinematic")
    yield env, probe
    probe.close()


def publishers(probe: GraphProbe):
    return (
        probe.publisher("/object/pose", PoseStamped),
        probe.publisher("/hand_model/contact_distances", Float64MultiArray),
        probe.publisher("/sim/episode", Int32, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)),
    )


def trigger(probe: GraphProbe, name: str):
    return probe.call(Trigger, name, Trigger.Request())


def publish_pose(pub, seq: int, z: float) -> int:
    m = PoseStamped()
    now = time.time_ns()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(now, 10**9)
    m.header.frame_id = "world"
    m.pose.position.x = float(seq)
    m.pose.position.z = z
    m.pose.orientation.w = 1.0
    pub.publish(m)
    return now


def publish_contact(pub, d: float) -> None:
    pub.publish(Float64MultiArray(data=[d] * 6))


def subscribed(rec: NodeProcess, *pubs) -> None:
    wait_until(lambda: all(p.get_subscription_count() for p in pubs) or not rec.alive, 20, "the recorder to subscribe")
    assert rec.alive, rec.tail()
    time.sleep(0.3)  # let the match settle on the recorder's side too


FLUSH_S = 0.25  # the recorder's flush_interval_s in the SIGKILL test (the shipped config's)


def recorder_value(diag, key: str) -> str | None:
    """The newest value of ``key`` in the recorder's /diagnostics collected so far (None: not reported yet)."""
    for msg in reversed(list(diag.msgs)):
        for st in msg.status:
            if st.name == "recorder_node":
                for kv in st.values:
                    if kv.key == key:
                        return kv.value
    return None


def max_lag_s(diag) -> float:
    """The largest queueing lag (DDS receipt -> the recorder's callback) the recorder's /diagnostics reported so far:
    how far behind it ran on this machine, in this run (s)."""
    lags = [
        float(kv.value)
        for msg in diag.msgs
        for st in msg.status
        if st.name == "recorder_node"
        for kv in st.values
        if kv.key == "max_lag_ms"
    ]
    return max(lags, default=0.0) * 1e-3


def test_sigkill_loses_at_most_the_flush_interval_and_recovers(tmp_path: Path, graph) -> None:
    """~3 s of a 100 Hz stream, SIGKILL while it goes on, recover: no gap, and nothing lost but the last flush
    interval and what the recorder still had queued -- a bound from its parameter and its own measured lag, with
    room for the 0.1 s flush tick, that scales with the machine instead of a fixed second."""
    env, probe = graph
    pose, contact, episode = publishers(probe)
    diag = probe.collect("/diagnostics", DiagnosticArray, 50)
    episode.publish(Int32(data=4))
    rec = start_recorder(
        tmp_path, env, topics=["/object/pose", "/hand_model/contact_distances"], flush_interval_s=FLUSH_S
    )
    try:
        subscribed(rec, pose, contact)
        seq, t_start = 0, time.monotonic()
        stamps: list[int] = []
        kill_ns = None
        while time.monotonic() - t_start < 3.4:
            stamps.append(publish_pose(pose, seq, 0.035 + max(0, seq - 50) * 0.002))  # lifted after ~0.5 s
            publish_contact(contact, 0.003)
            seq += 1
            if kill_ns is None and time.monotonic() - t_start >= 3.0:
                kill_ns = time.time_ns()
                rec.kill(signal.SIGKILL)  # the stream goes on, as in a real crash
            time.sleep(0.01)
        assert rec.wait(10) == -signal.SIGKILL
    finally:
        rec.stop()
    (bag,) = list((tmp_path / "bags").iterdir())
    assert bag.name.endswith("_ep004") and not (bag / "metadata.yaml").exists()
    rep = recover_bag(bag)
    assert rep.recovered and rep.problems
    got = read_with_rosbags(bag)
    seqs = [int(m.pose.position.x) for _, m in got["/object/pose"]]
    assert seqs == list(range(seqs[0], seqs[-1] + 1)), "a gap in the recovered stream"
    assert seqs[0] < 30, f"the recording started late (first message {seqs[0]})"
    lost_s = (kill_ns - stamps[seqs[-1]]) * 1e-9
    sent = sum(1 for t in stamps if t <= kill_ns) - seqs[0]
    lag_s = max_lag_s(diag)
    bound_s = 3 * (FLUSH_S + 0.1) + 3 * lag_s
    print(
        f"\nSIGKILL data loss: last recovered message {lost_s * 1000:.0f} ms before the kill "
        f"({seqs[-1] - seqs[0] + 1} of the {sent} messages sent before it kept; recorder lag {lag_s * 1e3:.0f} ms, "
        f"bound {bound_s:.2f} s)"
    )
    assert lost_s <= bound_s, (lost_s, bound_s)
    assert len(read_with_mcap_ros2(bag_mcap(bag))["/object/pose"]) == len(seqs)
    meta = read_episode_metadata(bag)
    assert [m["phase"] for m in meta] == ["start", "recovered"]
    assert meta[-1]["success"] and meta[-1]["metrics"]["max_lift"] > 0.1


def test_services_episode_split_metadata_and_ctrl_c(tmp_path: Path, graph) -> None:
    env, probe = graph
    pose, contact, episode = publishers(probe)
    episode.publish(Int32(data=5))
    rec = start_recorder(
        tmp_path,
        env,
        autostart=False,
        activity_topics=["/object/pose"],
        topics=["/object/pose", "/hand_model/contact_distances"],
        episode_info='{"object": "cylinder", "operator": "test"}',
    )
    bags = tmp_path / "bags"

    def stream(n: int, z0: float, dz: float, d: float, seq: int) -> int:
        for k in range(n):
            publish_pose(pose, seq, z0 + max(0, k - 20) * dz)
            publish_contact(contact, d)
            seq += 1
            time.sleep(0.01)
        time.sleep(0.2)
        return seq

    diag = probe.collect("/diagnostics", DiagnosticArray, 50)
    try:
        subscribed(rec, pose, contact, episode)
        # the latched episode reaches the recorder some time after the match (seen > 0.3 s with a busy core)
        wait_until(lambda: recorder_value(diag, "episode") == "5" or not rec.alive, 20, "the recorder's episode")
        assert not bags.exists() or not list(bags.iterdir())  # autostart false: nothing yet
        r = trigger(probe, "/recorder/start")
        assert r.success and r.message.endswith("_ep005"), r.message
        assert not trigger(probe, "/recorder/start").success  # one at a time
        seq = stream(60, 0.035, 0.004, 0.002, 0)  # contact, then a 16 cm lift
        episode.publish(Int32(data=6))  # a sim reset: a new bag
        wait_until(lambda: len(list(bags.iterdir())) == 2, 10, "the episode split")
        seq = stream(30, 0.035, 0.0, 0.08, seq)
        r = trigger(probe, "/recorder/stop")
        assert r.success, r.message
        stop = json.loads(r.message)
        assert stop["bag"].endswith("_ep006") and stop["success"] is False
        assert not trigger(probe, "/recorder/stop").success
        # an idle episode (nothing on activity_topics) is discarded at the next split; the one after it
        # is closed by Ctrl-C
        assert trigger(probe, "/recorder/start").success
        episode.publish(Int32(data=7))
        wait_until(lambda: any(p.name.endswith("_ep007") for p in bags.iterdir()), 10, "episode 7")
        stream(20, 0.035, 0.0, 0.08, seq)
        rec.kill(signal.SIGINT)
        assert rec.wait(15) == 0, rec.tail()
    finally:
        rec.stop()
    names = sorted(p.name for p in bags.iterdir())
    assert [n[-5:] for n in names] == ["ep005", "ep006", "ep007"], names
    expected = {
        "ep005": (60, True, "episode 5 -> 6"),
        "ep006": (30, False, "stop service"),
        "ep007": (20, False, "shutdown"),
    }
    for name in names:
        bag = bags / name
        n, success, reason = expected[name[-5:]]
        rb, mc = read_with_rosbags(bag), read_with_mcap_ros2(bag_mcap(bag))
        for got in (rb, mc):
            assert abs(len(got["/object/pose"]) - n) <= 2, (name, len(got["/object/pose"]))
            assert [json.loads(m.data)["phase"] for _, m in got[EPISODE_METADATA_TOPIC]] == ["start", "stop"]
        meta = json.loads(rb[EPISODE_METADATA_TOPIC][-1][1].data)
        assert meta["success"] is success and meta["stop_reason"] == reason
        assert meta["episode"] == int(name[-3:]) and meta["object"] == "cylinder"
        assert meta["info"]["operator"] == "test"
        assert meta["counts"]["/object/pose"] == len(rb["/object/pose"])
        if name.endswith("ep006") or name.endswith("ep007"):  # fetched from this test's 'retarget_node'
            assert meta["method"] == "hybrid" and meta["eval"] == "kinematic"
            assert meta["parameters"]["retarget_node"]["method"] == "hybrid"
        custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
        assert custom["success"] == json.dumps(success) and custom["object"] == "cylinder"
    text = rec.output()
    assert "discarded" in text and "Traceback" not in text
