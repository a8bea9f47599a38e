"""The launcher path end to end: `hand-retarget teleop` in a real process starts the graph -- the closed loop
(camera_node rendering the synthetic operator -> hpe_node -> retarget_node -> sim_node, recorder_node) and
the skeleton path (skeleton_player -> retarget_node -> ...) --, an independent subscriber of this test
watches /hand_model/actions, and the recorded bags are read back with rosbags and with mcap + mcap_ros2.
(The nodes' own behaviour is test_nodes.py's / test_*_node.py's; here: the launcher, the recorder in the
live graph, Ctrl-C.)"""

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
from scipy.spatial.transform import Rotation

pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseArray  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from gail_policy.demos import read_demo  # noqa: E402
from gail_policy.env import ActionCodec  # noqa: E402
from gail_policy.observation import Observer  # noqa: E402
from hand_retarget_ros.launcher import CLEAN_EXIT, Teleop, TeleopError, TeleopOptions  # noqa: E402
from hand_retarget_ros.method.retarget import RetargetConfig  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from ros_helpers import (  # noqa: E402
    GraphProbe,
    assert_one_output_per_input,
    header_ns,
    received_stamps,
    ros_env,
    wait_until,
)
from test_recorder import bag_mcap, read_with_mcap_ros2, read_with_rosbags  # noqa: E402

RECORDED = [
    "/hand_pose/skeleton",
    "/hand_model/actions",
    "/hand_model/joint_states",
    "/hand_model/keypoints",
    "/object/pose",
    "/hand_model/contact_distances",
    "/sim/state",
]
SCENE = {"/tf", "/tf_static", "/sim/markers", "/retarget/target_markers", "/hand_pose/markers"}
DURATION_S = 6.0


def teleop(tmp_path: Path, env: dict[str, str], *args: str) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "hand_retarget_ros.cli",
        "teleop",
        "--output-dir",
        str(tmp_path / "bags"),
        "--log-dir",
        str(tmp_path / "logs"),
        "--status",
        "lines",
        "--json",
        *args,
    ]
    return subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str, dict]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        raise AssertionError(f"teleop still running after {timeout} s:\n{out}") from None
    summary = json.loads(out.strip().splitlines()[-1])
    return proc.returncode, out, summary


def episode_log_lines(log_dir: Path) -> list[str]:
    """The nodes' log lines about episodes and resets (what starts a second episode bag), for a failure message."""
    keys = ("episode", "reset", "instab")
    return [
        f"{f.name}: {line.strip()}"
        for f in sorted(log_dir.rglob("*.log"))
        for line in f.read_text(errors="replace").splitlines()
        if any(k in line.lower() for k in keys)
    ][-40:]


def actions_window(probe_times: list[float]) -> tuple[float, float]:
    """The steady part of the stream: the first and last second of actions left out."""
    return probe_times[0] + 1.0, probe_times[-1] - 1.0


def test_teleop_records_the_live_graph(tmp_path: Path) -> None:
    env = ros_env()
    names = HandModel("hands/mpl_right.yaml", SceneConfig()).actuator_names
    with GraphProbe(env) as probe:
        actions = probe.collect("/hand_model/actions", JointState, 50)
        skeletons = probe.collect("/hand_pose/skeleton", PoseArray, 50)
        proc = teleop(tmp_path, env, "--source", "skeleton", "--duration", f"{DURATION_S:g}", "--record")
        rc, out, summary = finish(proc, 240)
    assert rc == 0, out
    assert summary["error"] is None and summary["stop_reason"] == f"--duration {DURATION_S:g} s", out
    assert set(summary["exit_codes"]) == {"sim_node", "recorder_node", "retarget_node", "skeleton_player"}
    assert all(code in CLEAN_EXIT for code in summary["exit_codes"].values()), summary["exit_codes"]
    assert "recorded episode 1" in out and "bag " in out

    # the independent subscriber: 29 names in the model's order, one action per skeleton (in the steady part)
    assert len(skeletons) > 30 and len(actions) > 30, out
    assert all(list(m.name) == names and len(m.position) == 29 for m in actions.msgs)
    t0, t1 = actions_window(actions.times)
    rate, skel_rate = actions.rate(t0, t1), skeletons.rate(t0, t1)
    print(
        f"\nactions at an independent subscriber: {rate:.1f} Hz for {skel_rate:.1f} Hz of skeletons; live summary "
        f"{summary['live']}"
    )
    assert_one_output_per_input(actions, lambda: received_stamps(skeletons), t0, t1)
    # the latency is measured from the skeletons' own stamps: of this run (not a bag's), so shorter than the run
    lat = summary["live"]["latency_p50_ms"]
    assert summary["live"]["action_names"] == 29 and lat is not None and 0 <= lat < 1e3 * DURATION_S, lat

    # one episode bag (the idle moment before the player's initial pose is discarded), complete
    assert len(summary["bags"]) == 1, (summary["bags"], episode_log_lines(tmp_path / "logs"), out)
    (bag,) = [Path(b) for b in summary["bags"]]
    assert bag.name.endswith("_ep001") and (bag / "metadata.yaml").exists()
    rb, mc = read_with_rosbags(bag), read_with_mcap_ros2(bag_mcap(bag))
    for got in (rb, mc):
        # no HPE in the skeleton path: no /hand_pose/markers
        assert set(got) == set(RECORDED) | SCENE - {"/hand_pose/markers"} | {"/episode/metadata"}, sorted(got)
        assert len(got["/hand_model/actions"]) == len(rb["/hand_model/actions"])
        assert [json.loads(m.data)["phase"] for _, m in got["/episode/metadata"]] == ["start", "stop"]
    counts = {t: len(v) for t, v in rb.items()}
    # the recorder kept every message the test's subscriber saw within the recording, over the whole --duration
    # (counted from the first skeleton); compared by stamp, since on a loaded machine the test's own subscriber
    # is the one that drops messages (279 of the recorder's 326 actions once, with a busy core)
    for topic, seen in (("/hand_model/actions", actions), ("/hand_pose/skeleton", skeletons)):
        recorded = {header_ns(m) for _, m in rb[topic]}
        inside = {ns for ns in map(header_ns, seen.msgs) if min(recorded) <= ns <= max(recorded)}
        assert len(inside) > 30 and len(inside - recorded) <= 2, (topic, len(inside), len(inside - recorded))
    sk_ns = [header_ns(m) for _, m in rb["/hand_pose/skeleton"]]
    assert (max(sk_ns) - min(sk_ns)) * 1e-9 >= 0.8 * DURATION_S, (min(sk_ns), max(sk_ns))
    # the sim publishes both every tick (the recorder's shutdown may fall between the two)
    assert abs(counts["/object/pose"] - counts["/hand_model/contact_distances"]) <= 2, counts
    assert counts["/hand_model/contact_distances"] >= 100, counts
    assert all(list(m.name) == names for _, m in mc["/hand_model/actions"][:5])
    assert all(len(m.poses) in (0, 21) for _, m in rb["/hand_pose/skeleton"])
    stop = json.loads(rb["/episode/metadata"][-1][1].data)
    assert stop["episode"] == 1 and stop["method"] == "hybrid" and stop["eval"] == "kinematic"
    assert stop["object"] == "sphere" and stop["parameters"]["retarget_node"]["swarm"] == RetargetConfig().pso.swarm
    # a frame = a contact message with an object pose before it
    assert stop["stop_reason"] == "shutdown"
    # (frames after the last skeleton + 0.5 s, the stop sequence, are recorded but not scored)
    scored = stop["metrics"]["frames"] + stop["metrics"]["unscored_tail_frames"]
    assert 0 <= counts["/hand_model/contact_distances"] - scored <= 2, (stop["metrics"], counts)
    assert stop["metrics"]["frames"] >= 0.8 * counts["/hand_model/contact_distances"], (stop["metrics"], counts)
    assert summary["recorded"][0]["live"]["lifting_ratio"] == stop["metrics"]["lifting_ratio"]
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom["method"] == "hybrid" and custom["success"] in ("true", "false")
    rec_log = (tmp_path / "logs" / "recorder_node.log").read_text()
    assert "Traceback" not in rec_log and "discarded" in rec_log, rec_log  # the idle episode 0 bag
    # a live recording is a demonstration like a collected one: its start state is its first /sim/state
    hand = HandModel("hands/mpl_right.yaml", SceneConfig())
    demo = read_demo(bag, hand, Observer(hand), ActionCodec(hand))
    assert demo.observations.shape == (counts["/hand_model/actions"] + 1, 63)
    assert np.isfinite(demo.observations).all() and np.abs(demo.actions).max() <= 1.0


def test_teleop_forwards_ctrl_c_and_leaves_nothing_behind(tmp_path: Path) -> None:
    env = ros_env()
    with GraphProbe(env) as probe:
        actions = probe.collect("/hand_model/actions", JointState, 50)
        # the closed loop, looping the camera's demonstration: every node has to stop on Ctrl-C
        proc = teleop(tmp_path, env, "--method", "ik", "--param", "camera_node:loop:=true")
        try:
            actions.wait_for(30, timeout=240)
        except AssertionError:
            proc.send_signal(signal.SIGKILL)
            raise AssertionError(proc.communicate()[0]) from None
        t_int = time.monotonic()
        proc.send_signal(signal.SIGINT)  # what a terminal's Ctrl-C sends to the launcher
        rc, out, summary = finish(proc, 120)  # a give-up limit; how long it took is reported, not asserted
        took = time.monotonic() - t_int
        assert rc == 0, out
        assert summary["stop_reason"] == "Ctrl-C" and summary["bags"] == []
        assert set(summary["exit_codes"]) == {"sim_node", "retarget_node", "hpe_node", "camera_node"}
        # every node ended on the forwarded SIGINT itself: none needed the launcher's SIGTERM / SIGKILL escalation
        assert all(code in CLEAN_EXIT for code in summary["exit_codes"].values()), summary["exit_codes"]
        print(f"\nCtrl-C to exit: {took:.1f} s")
        # the nodes are gone from the graph (clean DDS shutdown) and the stream has stopped
        wait_until(
            lambda: not {"sim_node", "retarget_node", "hpe_node", "camera_node"} & set(probe.node.get_node_names()),
            30,
            "the nodes to leave the graph",
        )
        n = len(actions)
        time.sleep(1.0)
        assert len(actions) == n


def test_teleop_closed_loop_camera_hpe_retarget_sim(tmp_path: Path) -> None:
    """The default source: a depth camera sees the synthetic operator, the HPE's skeletons drive the hand,
    and the HPE is scored against the camera's ground truth, live and again from the recorded bag."""
    env = ros_env()
    with GraphProbe(env) as probe:
        actions = probe.collect("/hand_model/actions", JointState, 50)
        skeletons = probe.collect("/hand_pose/skeleton", PoseArray, 50)
        proc = teleop(tmp_path, env, "--duration", "20", "--record")
        rc, out, summary = finish(proc, 300)
    assert rc == 0, out
    assert summary["source"] == "synthetic" and summary["stop_reason"] == "end of the camera stream", out
    assert set(summary["exit_codes"]) == {"sim_node", "recorder_node", "retarget_node", "hpe_node", "camera_node"}
    assert all(code in CLEAN_EXIT for code in summary["exit_codes"].values()), summary["exit_codes"]
    # the HPE's skeletons are in the camera's optical frame and drive the hand
    assert len(skeletons) > 30 and {m.header.frame_id for m in skeletons.msgs} == {"camera_depth_optical_frame"}
    assert len(actions) > 50 and all(len(m.position) == 29 for m in actions.msgs)
    live = summary["live"]
    hpe = live["hpe"]
    print(
        f"\nclosed loop: HPE {hpe}, actions {live['actions_rate_hz']:.1f} Hz, latency p50 "
        f"{live['latency_p50_ms']:.1f} ms"
    )
    # loose bounds (the held-out accuracy is bench_hpe's): a working HPE is ~5-10 mm on these frames, a broken
    # frame convention or a wrong camera transform is > 50 mm
    assert hpe["detected"] >= 30 and hpe["detection_rate"] > 0.8, hpe
    assert hpe["mean_mm"] < 25.0, hpe
    assert "HPE (live, vs hand_pose/skeleton_gt): mean joint error" in out

    (bag,) = [Path(b) for b in summary["bags"]]
    rb = read_with_rosbags(bag)
    assert set(rb) == set(RECORDED) | SCENE | {"/hand_pose/skeleton_gt", "/episode/metadata"}, sorted(rb)
    # the bag carries its frames: the HPE skeleton (camera frame) moved into world by the bag's /tf_static lands
    # on the simulated hand's keypoints a moment later (the retargeting's fit + the HPE error; the hand follows
    # with the graph's latency, so each skeleton is compared with the best keypoints of the next 0.6 s -- the
    # hand's own motion -- plus twice the latency this run measured). A wrong or missing transform is off by the
    # camera's 0.6 m.
    (cam,) = [t for _, m in rb["/tf_static"] for t in m.transforms]
    assert (cam.header.frame_id, cam.child_frame_id) == ("world", "camera_depth_optical_frame")
    assert {t.child_frame_id for _, m in rb["/tf"] for t in m.transforms} == {"hand_base_link", "object"}
    q, tr = cam.transform.rotation, cam.transform.translation
    rot = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    kp_t = np.array([t for t, _ in rb["/hand_model/keypoints"]])
    kps = np.array(
        [[[p.position.x, p.position.y, p.position.z] for p in m.poses] for _, m in rb["/hand_model/keypoints"]]
    )
    follow_ns = int(0.6e9 + 2e6 * (live["steady_latency_p50_ms"] or live["latency_p50_ms"] or 0.0))
    errs = []
    for t, m in rb["/hand_pose/skeleton"]:
        if len(m.poses) == 21:
            w = np.array([[p.position.x, p.position.y, p.position.z] for p in m.poses]) @ rot.T + [tr.x, tr.y, tr.z]
            near = kps[(kp_t >= t) & (kp_t <= t + follow_ns)]
            if len(near):
                errs.append(np.linalg.norm(near - w, axis=2).mean(axis=1).min())
    err = float(np.median(errs))
    print(
        f"HPE skeleton through the bag's TF vs the sim's keypoints (best of the next {follow_ns * 1e-9:.2f} s): "
        f"median {1e3 * err:.1f} mm"
    )
    assert len(errs) >= 30 and err < 0.03, err
    gt = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in rb["/hand_pose/skeleton_gt"]}
    est = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in rb["/hand_pose/skeleton"]}
    assert len(est) >= 30 and len(est & gt) >= 0.9 * len(est)  # each HPE output carries its image's stamp
    rec = summary["recorded"][0]
    assert rec["hpe"]["detected"] >= 30 and rec["hpe"]["mean_mm"] < 25.0, rec["hpe"]
    assert rec["live"] is not None and 0.0 <= rec["live"]["lifting_ratio"] <= 1.0
    assert json.loads(rb["/episode/metadata"][-1][1].data)["info"]["source"] == "synthetic"


def test_teleop_sources_and_their_parameters(tmp_path: Path) -> None:
    """--source picks the front end and passes it on; contradictory options are refused before anything starts."""
    frames = tmp_path / "frames"
    frames.mkdir()
    t = Teleop(TeleopOptions(source="file", input=str(frames), rate=15.0, domain_id=0))
    try:
        assert t.stream == "camera_node"
        p = t.node_params("camera_node")
        assert p["source"] == "file" and p["input_path"] == str(frames.resolve()) and p["rate_hz"] == 15.0
        assert "topics" not in t.node_params("recorder_node")  # no ground truth to record from a file
    finally:
        t.close()
    t = Teleop(TeleopOptions(seed=4, noise="none", domain_id=0))  # the default: the synthetic camera
    try:
        p = t.node_params("camera_node")
        assert t.source == "synthetic" and p == {"source": "synthetic", "seed": 4, "noise_scale": 0.0}
        assert "hand_pose/skeleton_gt" in t.node_params("recorder_node")["topics"]
    finally:
        t.close()
    t = Teleop(TeleopOptions(bag=str(tmp_path / "x.mcap"), domain_id=0))
    try:
        assert (t.source, t.stream) == ("skeleton", "skeleton_player")
    finally:
        t.close()
    t = Teleop(TeleopOptions(source="skeleton", hand="hands/adroit_right.yaml", domain_id=0))
    try:  # --hand: the sim and the retarget node model it; the renderer's operator is not asked to
        assert t.node_params("sim_node")["hand_yaml"] == "hands/adroit_right.yaml"
        assert t.node_params("retarget_node")["hand_yaml"] == "hands/adroit_right.yaml"
        assert "hand_yaml" not in t.node_params("skeleton_player")
    finally:
        t.close()
    for bad, why in (
        (TeleopOptions(hand="hands/no_such_hand.yaml"), "--hand: config file"),
        (TeleopOptions(source="file"), "needs --input"),
        (TeleopOptions(source="synthetic", input="x"), "for source file"),
        (TeleopOptions(source="synthetic", bag="x.mcap"), "plays a skeleton bag"),
        (TeleopOptions(source="kinect"), "source must be one of"),
    ):
        with pytest.raises(TeleopError, match=why):
            Teleop(bad)


def test_teleop_realsense_without_a_device_fails_clearly(tmp_path: Path) -> None:
    """No pyrealsense2 / no device: camera_node exits 2 with its reason, the launcher says which node failed and
    stops the rest."""
    env = ros_env()
    proc = teleop(tmp_path, env, "--source", "realsense")
    rc, out, summary = finish(proc, 240)
    assert rc == 1, out
    assert "camera_node exited with code 2" in summary["error"] and "cannot start" in summary["error"], summary["error"]
    assert "realsense" in summary["error"].lower()
    assert all(code in CLEAN_EXIT for n, code in summary["exit_codes"].items() if n != "camera_node"), summary


def test_teleop_with_a_third_party_hand(tmp_path: Path) -> None:
    """--hand: the Adroit hand of gymnasium-robotics (mapped by YAML only) retargets and lifts live."""
    pytest.importorskip("gymnasium_robotics")
    adroit = HandModel("hands/adroit_right.yaml", SceneConfig())
    proc = teleop(
        tmp_path,
        ros_env(),
        "--source",
        "skeleton",
        "--hand",
        "hands/adroit_right.yaml",
        "--noise",
        "none",
        "--duration",
        "8",
    )
    code, out, summary = finish(proc, 240)
    assert code == 0, out
    assert summary["error"] is None and all(c in CLEAN_EXIT for c in summary["exit_codes"].values()), out
    live = summary["live"]
    # one action per skeleton: as many as the launcher's monitor saw skeletons (its subscriptions start together)
    assert live["action_names"] == adroit.n_act == 30 and live["skeletons"] > 30, live
    assert 0.7 * live["skeletons"] <= live["actions"] <= live["skeletons"] + 5, live
    assert live["max_lift"] > 0.03, live  # the clean synthetic grasp lifts the ball with the Adroit hand
