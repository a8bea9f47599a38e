"""The live view without a ROS install: live /tf from sim_node in the pip venv (tf2_msgs built by
scripts/build_tf2_msgs.sh), and foxglove_node's Foxglove WebSocket server seen by a client that subscribes as the
Foxglove app does (websockets, subprotocol foxglove.sdk.v1). Real nodes in real processes; no rate is asserted in
Hz: the served counts are compared with the counts of the source topics over the same window."""

from __future__ import annotations

import asyncio
import json
import struct
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import websockets
from geometry_msgs.msg import PoseArray, TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import MarkerArray

from hand_retarget_ros.bags.typestore import TYPESTORE
from hand_retarget_ros.launcher import Teleop, TeleopError, TeleopOptions
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS
from hand_retarget_ros.ros.nodes.sim_scene import TF_QOS
from hand_retarget_ros.viz.foxglove_scene import RateMeter, SceneConverter, app_url, parse_address
from ros_helpers import GraphProbe, NodeProcess, ros_env, write_params

try:  # a ROS install's, or the venv's (scripts/build_tf2_msgs.sh)
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

#: the venv's own stamp of scripts/build_tf2_msgs.sh: where it exists, tf2_msgs must import
TF2_BUILT = (Path(sys.prefix) / ".tf2_msgs.stamp").is_file()
HAS_TF2 = TFMessage is not None
CAMERA_FRAME = "camera_depth_optical_frame"
WINDOW_S = 4.0


def test_tf2_msgs_is_built_into_the_venv() -> None:
    if not TF2_BUILT:
        pytest.skip("this environment has no tf2_msgs build of scripts/build_tf2_msgs.sh (a ROS install has its own)")
    assert HAS_TF2, "scripts/build_tf2_msgs.sh stamped this venv, but tf2_msgs does not import"
    # the generated type hash is Jazzy's (rosbags' Jazzy typestore computes it from the same definition)
    generated = json.loads((Path(sys.prefix) / "share" / "tf2_msgs" / "msg" / "TFMessage.json").read_text())
    assert generated["type_hashes"][0]["hash_string"] == TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")


@pytest.mark.skipif(not HAS_TF2, reason="no tf2_msgs: sim_node publishes /sim/transforms only (guarded path)")
def test_sim_node_publishes_live_tf(tmp_path: Path) -> None:
    env = ros_env()
    params = write_params(tmp_path / "sim.yaml", "sim_node")
    with (
        NodeProcess("hand_retarget_ros.ros.nodes.sim_node", env, tmp_path / "sim.log", params) as sim,
        GraphProbe(env) as probe,
    ):
        tf = probe.collect("/tf", TFMessage, TF_QOS)
        static = probe.collect("/tf_static", TFMessage, LATCHED_QOS)
        tf.wait_for(10, timeout=60)
        static.wait_for(1, timeout=10)
        assert "tf2_msgs not importable" not in sim.output()
    frames = {(t.header.frame_id, t.child_frame_id) for m in tf.msgs for t in m.transforms}
    statics = [(t.header.frame_id, t.child_frame_id) for t in static.last().transforms]
    print(f"\n/tf frames ({len(tf.msgs)} messages): {sorted(frames)}; /tf_static: {statics}")
    assert frames == {("world", "hand_base_link"), ("world", "object")}, frames
    assert all(len(m.transforms) == 2 for m in tf.msgs)
    assert statics == [("world", CAMERA_FRAME)]


def test_sim_node_says_once_when_tf2_msgs_is_missing(tmp_path: Path) -> None:
    """The guarded path: with tf2_msgs hidden (a package on PYTHONPATH that refuses to import), one log line."""
    hide = tmp_path / "hide" / "tf2_msgs"
    hide.mkdir(parents=True)
    (hide / "__init__.py").write_text("raise ImportError('hidden by the test')\n")
    env = ros_env()
    env["PYTHONPATH"] = f"{hide.parent}:{env['PYTHONPATH']}"
    params = write_params(tmp_path / "sim.yaml", "sim_node")
    with (
        NodeProcess("hand_retarget_ros.ros.nodes.sim_node", env, tmp_path / "sim.log", params) as sim,
        GraphProbe(env) as probe,
    ):
        transforms = probe.collect("/sim/transforms", TransformStamped, 20)
        transforms.wait_for(4, timeout=60)
        out = sim.output()
    assert out.count("tf2_msgs not importable") == 1, out


# --- the Foxglove server --------------------------------------------------------------------------


def test_foxglove_address_and_url() -> None:
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address(":0") == ("127.0.0.1", 0)
    for bad in ("", "host:", "x:70000", "a:b"):
        with pytest.raises(ValueError):
            parse_address(bad)
    assert app_url("0.0.0.0", 9) == "https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://localhost:9"
    meter = RateMeter(2.0)
    for k in range(21):
        meter.tick("a", now=k * 0.05)
    assert meter.rates(now=1.0)["a"] == pytest.approx(20.0)
    assert meter.rates(now=10.0)["a"] == 0.0


def test_scene_converter_deletes_what_an_array_lacks() -> None:
    conv = SceneConverter("hand_pose")
    full = conv.update(rc.skeleton_markers(np.random.default_rng(0).random((21, 3)), 5, CAMERA_FRAME, "hpe"))
    text = str(full)
    assert "hand_pose/hpe_joints" in text and "hand_pose/hpe_bones" in text and CAMERA_FRAME in text
    assert text.count("SpherePrimitive") == 21 and "LineList" in text
    gone = str(conv.update(rc.skeleton_markers(np.zeros((0, 3)), 6, CAMERA_FRAME, "hpe")))
    assert gone.count("MatchingId") == 2 and "entities=[]" in gone
    bad = SimpleNamespace(markers=[SimpleNamespace(action=0)])
    with pytest.raises(AttributeError):
        conv.update(bad)  # the node logs it and goes on


async def _client(port: int, seconds: float, started: list[float]) -> tuple[dict, dict, dict, list[bool]]:
    """Subscribe to every advertised channel as the Foxglove app does; count the messages for ``seconds``: the
    schemas, counts and first 20 payloads by topic, and for every /tf message whether it has the camera frame."""
    channels: dict[int, dict] = {}
    tf_has_camera: list[bool] = []
    counts: dict[str, int] = {}
    samples: dict[str, list[bytes]] = {}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        info = json.loads(await asyncio.wait_for(ws.recv(), 10))
        assert info["op"] == "serverInfo", info
        end = None
        while end is None or time.monotonic() < end:
            try:
                m = await asyncio.wait_for(ws.recv(), 0.5)
            except asyncio.TimeoutError:
                continue
            if isinstance(m, str):
                j = json.loads(m)
                if j["op"] == "advertise":
                    new = [c for c in j["channels"] if c["id"] not in channels]
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in new]
                    channels.update({c["id"]: c for c in new})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if end is None and any(c["topic"] == "/tf" for c in channels.values()):
                        started.append(time.monotonic())
                        end = time.monotonic() + seconds
                continue
            if end is None:
                continue
            assert m[0] == 1, m[:1]  # message data: op, subscription id (u32), log time (u64), payload
            (sub,) = struct.unpack_from("<I", m, 1)
            topic = channels[sub]["topic"]
            counts[topic] = counts.get(topic, 0) + 1
            if topic == "/tf":
                tf_has_camera.append(CAMERA_FRAME.encode() in m[13:])
            kept = samples.setdefault(topic, [])
            if len(kept) < 20:
                kept.append(m[13:])
    return {c["topic"]: c["schemaName"] for c in channels.values()}, counts, samples, tf_has_camera


def test_foxglove_node_serves_the_live_scene(tmp_path: Path) -> None:
    env = ros_env()
    sim_params = write_params(tmp_path / "sim.yaml", "sim_node")
    fox_params = write_params(tmp_path / "fox.yaml", "foxglove_node", address="127.0.0.1:0", image_rate_hz=10.0)
    with (
        NodeProcess("hand_retarget_ros.ros.nodes.sim_node", env, tmp_path / "sim.log", sim_params) as sim,
        NodeProcess("hand_retarget_ros.ros.nodes.foxglove_node", env, tmp_path / "fox.log", fox_params) as fox,
        GraphProbe(env) as probe,
    ):
        port = int(fox.wait_for_output(r"ws://127\.0\.0\.1:(\d+)", timeout=60).group(1))
        assert "https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://127.0.0.1:" in fox.output()
        markers = probe.collect("sim/markers", MarkerArray)
        transforms = probe.collect("sim/transforms", TransformStamped, 20)
        transforms.wait_for(5, timeout=60)
        # the HPE's outputs and a depth frame, as hpe_node / camera_node publish them
        pub_img = probe.publisher("camera/depth/image_raw", Image)
        pub_info = probe.publisher("camera/depth/camera_info", CameraInfo)
        pub_sk = probe.publisher("hand_pose/skeleton", PoseArray)
        pub_mk = probe.publisher("hand_pose/markers", MarkerArray)
        w, h = 320, 240
        depth = np.full((h, w), 600, np.uint16)
        skeleton = np.column_stack([np.linspace(-0.05, 0.05, 21), np.zeros(21), np.full(21, 0.5)])

        def feed() -> None:
            now = time.time_ns()
            pub_img.publish(rc.image(depth, "16UC1", now, CAMERA_FRAME))
            info = CameraInfo(width=w, height=h)
            info.header.frame_id = CAMERA_FRAME
            info.k = [300.0, 0.0, w / 2, 0.0, 300.0, h / 2, 0.0, 0.0, 1.0]
            pub_info.publish(info)
            pub_sk.publish(rc.points_to_pose_array(skeleton, now, CAMERA_FRAME))
            pub_mk.publish(rc.skeleton_markers(skeleton, now, CAMERA_FRAME, "hpe"))

        feeder = probe.timer(1 / 15, feed)
        started: list[float] = []
        schemas, counts, samples, has = asyncio.run(_client(port, WINDOW_S, started))
        t0, t1 = started[0], started[0] + WINDOW_S
        src_markers = len(markers.since(t0)) - len(markers.since(t1))
        src_tf = len(transforms.since(t0)) - len(transforms.since(t1))
        feeder.cancel()
        assert sim.alive and fox.alive, fox.tail()
    print(f"\nchannels: {json.dumps(schemas, sort_keys=True)}")
    print(
        f"messages in {WINDOW_S:g} s: {json.dumps(counts, sort_keys=True)}; source /sim/markers {src_markers}, "
        f"/sim/transforms {src_tf}"
    )
    assert schemas["/scene/sim"] == "foxglove.SceneUpdate" and schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/camera/depth/skeleton"] == "foxglove.CompressedImage"
    assert {"/scene/hand_pose", "/scene/target"} <= set(schemas)
    assert (
        schemas["/object/height"] == "hand_retarget_ros.ObjectHeight" and schemas["/rates"] == "hand_retarget_ros.Rates"
    )
    # every source message is served (a few may fall at the window's edges)
    assert src_markers > 10 and counts.get("/scene/sim", 0) >= 0.5 * src_markers, (counts, src_markers)
    assert src_tf > 10 and counts.get("/tf", 0) >= 0.5 * src_tf, (counts, src_tf)
    scene, tf = b"".join(samples["/scene/sim"]), b"".join(samples["/tf"])
    assert b"sim/sim_hand" in scene and b"sim/sim_object" in scene and b"sim/sim_table" in scene and b"world" in scene
    assert b"hand_base_link" in tf and b"object" in tf
    # the static frame is latched: under load its first delivery may come after the first dynamic ones (after the
    # first 20 once, in a busy-core run); from then on every message carries it
    assert any(has) and all(has[has.index(True) :]), "the static camera frame goes with each message once it is in"
    assert counts.get("/scene/hand_pose", 0) > 0 and counts.get("/camera/depth/skeleton", 0) > 0, counts
    assert b"hand_pose/hpe_joints" in b"".join(samples["/scene/hand_pose"])
    assert b"\xff\xd8\xff" in samples["/camera/depth/skeleton"][0], "a JPEG"
    assert counts.get("/object/height", 0) > 0 and counts.get("/rates", 0) >= 2, counts
    assert set(json.loads(samples["/object/height"][0])) == {"z_m", "lift_cm"}
    rates = json.loads(samples["/rates"][-1])
    assert {f"{n}_hz" for n in ("camera", "skeleton", "actions", "sim", "markers", "transforms")} <= set(rates)
    assert rates["markers_hz"] > 0 and rates["camera_hz"] > 0 and "sim_rtf" in rates, rates


def test_teleop_foxglove_option() -> None:
    """`hand-retarget teleop --foxglove [HOST:]PORT` adds foxglove_node (its address a parameter) and the app URL."""
    tele = Teleop(TeleopOptions(foxglove="8765", domain_id=1))
    try:
        assert "foxglove_node" in [n.name for n in tele.nodes] and tele.nodes[-1].stream
        assert tele.node_params("foxglove_node") == {"address": "127.0.0.1:8765"}
        assert tele.foxglove_url == "https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://127.0.0.1:8765"
    finally:
        tele.close()
    plain = Teleop(TeleopOptions(domain_id=1))
    try:
        assert "foxglove_node" not in [n.name for n in plain.nodes] and plain.foxglove_url is None
    finally:
        plain.close()
    for bad in ("x:99999", "0", "host:"):
        with pytest.raises(TeleopError, match="--foxglove"):
            Teleop(TeleopOptions(foxglove=bad, domain_id=1))
