"""Namespaces and sim time (docs/contracts.md §2 "Namespaces", "Sim time"): one real `hand-retarget teleop
--namespace left` run of the skeleton path, with retarget_node and recorder_node on use_sim_time (one run for
both checks: the machine is shared). Every topic of the graph is under /left but the global ones, /clock
(sim_node's simulated time) advances while actions flow, the nodes on sim time stamp with it, and the episode
is recorded and lifts with the bag's names as without a namespace, readable by replay and demos build."""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from gail_policy.demos import read_demo  # noqa: E402
from gail_policy.env import ActionCodec  # noqa: E402
from gail_policy.observation import Observer  # noqa: E402
from hand_retarget_ros.bags.read import read_skeleton_bag  # noqa: E402
from hand_retarget_ros.bags.typestore import bag_topic_name  # noqa: E402
from hand_retarget_ros.launcher import TeleopError, TeleopOptions  # noqa: E402
from hand_retarget_ros.launcher.session import Teleop  # noqa: E402
from hand_retarget_ros.model.hand_model import HandModel  # noqa: E402
from hand_retarget_ros.model.scene import SceneConfig  # noqa: E402
from ros_helpers import GraphProbe, ros_env  # noqa: E402
from test_recorder import read_with_rosbags  # noqa: E402
from test_teleop import RECORDED, SCENE, finish, teleop  # noqa: E402

#: absolute by ROS convention: shared by every namespace (/rosout and /parameter_events are rclpy's own)
GLOBAL_TOPICS = {"/tf", "/tf_static", "/diagnostics", "/clock", "/rosout", "/parameter_events"}


def test_bag_topic_name_takes_the_namespace_off() -> None:
    assert bag_topic_name("/left/hand_pose/skeleton", "/left") == "/hand_pose/skeleton"
    assert bag_topic_name("/left/a/b", "/left/") == "/a/b"
    assert bag_topic_name("/tf", "/left") == "/tf" and bag_topic_name("/leftover/x", "/left") == "/leftover/x"
    assert bag_topic_name("/hand_pose/skeleton") == "/hand_pose/skeleton" == bag_topic_name("hand_pose/skeleton")


def test_invalid_namespace_is_a_clear_error() -> None:
    with pytest.raises(TeleopError, match="--namespace"):
        Teleop(TeleopOptions(source="skeleton", namespace="9left"))


def test_graph_runs_namespaced_on_sim_time(tmp_path: Path) -> None:
    env = ros_env()
    topics: set[str] = set()
    with GraphProbe(env) as probe:
        actions = probe.collect("/left/hand_model/actions", JointState, 50)
        skeletons = probe.collect("/left/hand_pose/skeleton", PoseArray, 50)
        clock = probe.collect("/clock", Clock, 50)
        diag = probe.collect("/diagnostics", DiagnosticArray, 50)
        root_actions = probe.collect("/hand_model/actions", JointState, 50)
        proc = teleop(
            tmp_path,
            env,
            "--source",
            "skeleton",
            "--namespace",
            "left",
            "--duration",
            "5",
            "--record",
            "--param",
            "retarget_node:use_sim_time:=true",
            "--param",
            "recorder_node:use_sim_time:=true",
        )
        while proc.poll() is None:  # the topics of the running graph, as any node of the domain sees them
            topics |= {name for name, _ in probe.node.get_topic_names_and_types()}
            time.sleep(0.5)
        rc, out, summary = finish(proc, 240)
    assert rc == 0 and summary["error"] is None, out
    # the probe's own subscription of the root name is the only thing there: nothing is published on it
    ours = topics - GLOBAL_TOPICS - {"/hand_model/actions"}
    print("\ntopics of the namespaced run:\n  " + "\n  ".join(sorted(topics)))
    assert ours and all(t.startswith("/left/") for t in ours), sorted(topics)
    assert len(root_actions) == 0, "nothing is published outside the namespace"
    for t in ("hand_pose/skeleton", "hand_model/actions", "sim/state", "sim/episode", "object/initial_pose"):
        assert f"/left/{t}" in topics, sorted(topics)
    assert {"/clock", "/diagnostics"} <= topics and "/left/sim/transforms" in topics
    if importlib.util.find_spec("tf2_msgs") is not None:  # live /tf only where tf2_msgs is installed
        assert "/tf" in topics and "/left/tf" not in topics

    # sim time: /clock advances with the simulation (sim_node steps in real time: about as much simulated time as
    # the probe saw pass while it listened), actions flow -- one per skeleton --, and the sim-time nodes stamp with it
    assert len(skeletons) > 30 and 0.7 * len(skeletons) <= len(actions) <= len(skeletons) + 5, (
        len(actions),
        len(skeletons),
        out,
    )
    sim_s = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock.msgs]
    wall_s = clock.times[-1] - clock.times[0] if len(clock.times) > 1 else 0.0
    assert len(sim_s) > 30 and np.all(np.diff(sim_s) >= 0), sim_s[::50]
    assert 0.5 * wall_s <= sim_s[-1] - sim_s[0] <= 1.1 * wall_s + 0.1, (sim_s[-1] - sim_s[0], wall_s)
    stamps = {st.name: msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 for msg in diag.msgs for st in msg.status}
    wall = time.time()
    for node in ("retarget_node", "recorder_node"):  # on use_sim_time: the simulated time, seconds since start
        assert 0 < stamps[node] <= sim_s[-1] + 1.0, (node, stamps)
    assert abs(stamps["sim_node"] - wall) < 120, stamps  # sim_node itself stays on the wall clock

    # the episode, recorded with the bag names as without a namespace, lifts; replay and demos build read it
    (bag,) = [Path(b) for b in summary["bags"]]
    rb = read_with_rosbags(bag)
    assert set(rb) == set(RECORDED) | SCENE - {"/hand_pose/markers"} | {"/episode/metadata"}, sorted(rb)
    stop = json.loads(rb["/episode/metadata"][-1][1].data)
    assert stop["namespace"] == "/left" and stop["method"] == "hybrid" and stop["object"] == "sphere", stop
    assert set(stop["parameters"]) == {"retarget_node", "sim_node"}, stop["parameters"].keys()
    # scored as without a namespace (test_teleop): the bag's metrics are the launcher's live ones (whether this
    # operator lifts depends on the PSO keeping up, i.e. on the machine's load: not asserted here)
    m = stop["metrics"]
    assert 0 <= len(rb["/hand_model/contact_distances"]) - m["frames"] - m["unscored_tail_frames"] <= 2, m
    # (whether the hand reaches the ball within 5 s depends on the machine's speed too: interest is only bounded)
    assert m["frames"] >= 0.8 * len(rb["/hand_model/contact_distances"]) > 0, m
    assert 0 <= m["interest_frames"] <= m["frames"], m
    assert summary["recorded"][0]["live"]["lifting_ratio"] == stop["metrics"]["lifting_ratio"]
    assert len(read_skeleton_bag(bag).frames) == len(rb["/hand_pose/skeleton"])
    hand = HandModel("hands/mpl_right.yaml", SceneConfig())
    demo = read_demo(bag, hand, Observer(hand), ActionCodec(hand))
    assert demo.observations.shape == (len(rb["/hand_model/actions"]) + 1, 63)
