"""End-to-end replay: synthetic bag -> IK / Hybrid PSO -> simulated hand -> output bag + metrics,
including bags written by other tools and bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Pose, PoseArray
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer

from hand_pose_estimator.noise import HPENoise
from hand_pose_estimator.operator.synth_bag import SynthResult, synthesize, write_synth_bag
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.bags.read import read_topic_arrays
from hand_retarget_ros.bags.typestore import TYPESTORE
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.episodes.replay import ReplayOptions, advance_with_delay, replay_bag
from hand_retarget_ros.method.pso import PSOConfig
from hand_retarget_ros.method.retarget import RetargetConfig
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics

HAND = "hands/mpl_right.yaml"
CAM = CameraExtrinsics()
FRAME = "camera_depth_optical_frame"
OUT_TOPICS = [
    "/hand_model/actions",
    "/hand_model/joint_states",
    "/hand_model/keypoints",
    "/object/pose",
    "/hand_model/contact_distances",
]


@pytest.fixture(scope="module")
def demo_clean() -> SynthResult:
    return synthesize(HAND, SceneConfig(), OperatorConfig(seed=0), None, CAM)


def sliced(res: SynthResult, a: int, b: int) -> SynthResult:
    d = res.demo
    demo = type(d)(
        d.stamps_ns[a:b] - d.stamps_ns[a], d.skeleton_world[a:b], d.intent[a:b], d.object_pos, d.object_quat, d.shape
    )
    return SynthResult(demo, res.noisy_cam[a:b], res.dropped[a:b])


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl")
    return subprocess.run(
        [sys.executable, "-m", "hand_retarget_ros.cli", *args], capture_output=True, text=True, env=env, timeout=300
    )


def test_clean_operator_grasps_with_ik(tmp_path: Path, demo_clean: SynthResult) -> None:
    """The noise-free operator's grasp, retargeted by IK, lifts the object (sanity of the scene)."""
    bag = tmp_path / "clean.mcap"
    write_synth_bag(bag, demo_clean, CAM, FRAME)
    res = replay_bag(bag, tmp_path / "out.mcap", ReplayOptions(retarget=RetargetConfig(method="ik"), progress=False))
    m = res.metrics
    assert m["frames"] == len(demo_clean.demo.stamps_ns)
    assert m["success"] and m["max_lift"] > 0.17
    assert m["lifting_ratio"] > 0.5


def test_replay_cli_hybrid_writes_all_topics(tmp_path: Path, demo_clean: SynthResult) -> None:
    """A real process: synthetic grasp segment with HPE noise through Hybrid PSO; output bag topics/counts."""
    noisy = synthesize(HAND, SceneConfig(), OperatorConfig(seed=3), HPENoise(), CAM)
    part = sliced(noisy, 120, 180)
    bag, out = tmp_path / "in.mcap", tmp_path / "out.mcap"
    write_synth_bag(bag, part, CAM, FRAME)
    p = run_cli(
        "replay",
        str(bag),
        str(out),
        "--method",
        "hybrid",
        "--eval",
        "kinematic",
        "--swarm",
        "8",
        "--iters",
        "5",
        "--json",
        "--no-progress",
    )
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout.strip().splitlines()[-1])
    assert m["frames"] == 60 and {"lifting_ratio", "success", "fps"} <= set(m)
    assert m["evaluations"] > 60  # the swarm ran
    n_in = int((~part.dropped).sum())
    acts = read_topic_arrays(out, "/hand_model/actions")
    assert len(acts) == 60
    stamps_in = [int(t) for t in part.demo.stamps_ns + 1_700_000_000_000_000_000]
    assert [st for st, _ in acts] == stamps_in
    msg = acts[0][1]
    assert len(msg.name) == 29 and list(msg.name[:3]) == ["base_x", "base_y", "base_z"] and len(msg.position) == 29
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamps_in[0]
    for t in OUT_TOPICS:
        assert len(read_topic_arrays(out, t)) == 60, t
    kp = read_topic_arrays(out, "/hand_model/keypoints")[10][1]
    assert len(kp.poses) == 21 and kp.header.frame_id == "world"
    assert len(read_topic_arrays(out, "/hand_model/contact_distances")[0][1].data) == 6
    assert n_in <= 60


def test_hybrid_is_deterministic_per_seed(tmp_path: Path, demo_clean: SynthResult) -> None:
    bag = tmp_path / "in.mcap"
    write_synth_bag(bag, sliced(demo_clean, 130, 150), CAM, FRAME)

    def opts(seed: int) -> ReplayOptions:
        return ReplayOptions(
            retarget=RetargetConfig(method="hybrid", pso=PSOConfig(swarm=6, iterations=4, seed=seed, gating=False)),
            progress=False,
        )

    a, b, c = (replay_bag(bag, None, opts(s)).actions for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bag_from_other_tools_replays(tmp_path: Path, demo_clean: SynthResult) -> None:
    """A sqlite3 rosbag2 written directly with rosbags (as ros2 bag's default storage), in world frame,
    without /object/pose, with a custom topic name; serialised by rclpy like `ros2 bag record` does."""
    path = tmp_path / "ros2bag"
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/hpe/joints", "geometry_msgs/msg/PoseArray", typestore=TYPESTORE)
        for k in range(100, 130):
            msg = PoseArray()
            st = int(1_000_000_000 + k * 16_666_667)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(st, 10**9)
            msg.header.frame_id = "world"
            for p in demo_clean.demo.skeleton_world[k]:
                pose = Pose()
                pose.position.x, pose.position.y, pose.position.z = map(float, p)
                pose.orientation.w = 1.0
                msg.poses.append(pose)
            w.write(conn, st, serialize_message(msg))
    p = run_cli(
        "replay",
        str(path),
        str(tmp_path / "o.mcap"),
        "--method",
        "ik",
        "--topic",
        "/hpe/joints",
        "--json",
        "--no-progress",
    )
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.strip().splitlines()[-1])["frames"] == 30


def test_bad_frames_are_logged_and_skipped(tmp_path: Path, demo_clean: SynthResult) -> None:
    bag = tmp_path / "bad.mcap"
    skel = CAM.to_camera(demo_clean.demo.skeleton_world[100:120])
    with BagWriter(bag) as w:
        for k, pts in enumerate(skel):
            st = 10**9 + k * 16_666_667
            if k == 3:
                pts = pts.copy()
                pts[5, 1] = np.nan
            elif k == 6:
                pts = pts[:20]
            elif k == 9:
                pts = pts * 1e4
            elif k == 12:
                pts = np.empty((0, 3))
            w.write_pose_array("/hand_pose/skeleton", st, pts, FRAME)
    p = run_cli("replay", str(bag), "--method", "hybrid", "--swarm", "4", "--iters", "2", "--json", "--no-progress")
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout.strip().splitlines()[-1])
    assert m["frames"] == 20 and m["skipped_frames"] == 3 and m["empty_frames"] == 1
    assert "non-finite" in p.stderr and "frame 6" in p.stderr and "frame 9" in p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("case", ["no_topic", "not_a_bag", "missing", "truncated"])
def test_unusable_bags_give_clear_errors(tmp_path: Path, demo_clean: SynthResult, case: str) -> None:
    bag = tmp_path / "x.mcap"
    if case == "no_topic":
        with BagWriter(bag) as w:
            w.write_pose_stamped("/object/pose", 10**9, [0, 0, 0.035], [1, 0, 0, 0], "world")
    elif case == "not_a_bag":
        bag.write_text("this is not a bag\n")
    elif case == "truncated":
        write_synth_bag(bag, sliced(demo_clean, 0, 40), CAM, FRAME)
        data = bag.read_bytes()
        bag.write_bytes(data[: len(data) // 2])
    p = run_cli("replay", str(bag), "--method", "ik", "--json", "--no-progress")
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    assert "hand-retarget replay: error:" in p.stderr
    if case == "no_topic":
        assert "/hand_pose/skeleton" in p.stderr and "/object/pose" in p.stderr


def test_bad_parameters_are_rejected() -> None:
    p = run_cli("replay", "nothing.mcap", "--swarm", "0")
    assert p.returncode == 2 and "swarm" in p.stderr and "Traceback" not in p.stderr
    p = run_cli("replay", "nothing.mcap", "--method", "magic")
    assert p.returncode == 2 and "invalid choice" in p.stderr


def test_info_lists_model(tmp_path: Path) -> None:
    p = run_cli("info", "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert len(info["actuators"]) == 29 and info["actuators"][6]["name"] == "wrist_PRO"
    assert len(info["keypoints"]) == 21 and len(info["task_points"]) == 6
    assert {o["geom"] for o in info["objects"]} == {"table", "object_geom"}


def test_a_delayed_answer_is_applied_when_it_lands(hand) -> None:
    sim = Simulator(hand)
    sim.reset()
    a0 = hand.neutral_actions.copy()
    a1 = hand.clip(a0 + 0.1)
    pending, steps = deque([(0.005, a1)]), [0]
    assert advance_with_delay(sim, pending, 0.0, 0.004, steps)  # before it lands, the previous command holds
    assert np.allclose(sim.data.ctrl[hand.act_ids], a0) and steps == [2] and pending
    period = 1 / 60
    assert advance_with_delay(sim, pending, 0.004, period, steps)
    assert np.allclose(sim.data.ctrl[hand.act_ids], a1) and not pending
    # whole steps to the frame's end, counted from the start: 8.33 steps a 60 Hz frame is 8 here, 17 after two
    assert steps == [8] and sim.data.time == pytest.approx(8 * sim.dt)
    assert advance_with_delay(sim, pending, period, 2 * period, steps) and steps == [17]
    # one landing at the frame's end is applied by then: the next state's ctrl holds it (InFlight.schedule's rule)
    pending.append((3 * period, a0))
    assert advance_with_delay(sim, pending, 2 * period, 3 * period, steps)
    assert np.allclose(sim.data.ctrl[hand.act_ids], a0) and not pending and steps == [25]


def test_replay_with_a_delay_and_its_lookahead(tmp_path: Path, demo_clean: SynthResult) -> None:
    bag = tmp_path / "in.mcap"
    write_synth_bag(bag, sliced(demo_clean, 130, 150), CAM, FRAME)

    def run(delay: float, lookahead: bool = True) -> np.ndarray:
        cfg = RetargetConfig(method="hybrid", pso=PSOConfig(swarm=6, iterations=4, seed=1, gating=False))
        return replay_bag(bag, None, ReplayOptions(retarget=cfg, progress=False, delay_ms=delay, lookahead=lookahead))

    plain = run(0.0)
    np.testing.assert_array_equal(run(0.0, lookahead=False).actions, plain.actions)  # no delay: nothing to look ahead
    late, compensated = run(25.0, lookahead=False), run(25.0)
    assert late.metrics["delay_ms"] == 25.0 and np.isfinite(late.actions).all()
    assert not np.array_equal(late.actions, plain.actions)  # the answers were refined against other states
    assert not np.array_equal(compensated.actions, late.actions)  # ... and the lookahead rolled them forward
    p = run_cli("replay", "nothing.mcap", "--delay-ms", "-1")
    assert p.returncode == 2 and "--delay-ms" in p.stderr and "Traceback" not in p.stderr
