"""One retargeting path: the live retarget_node (``sync: true``, one refine per skeleton, driven in-process over
a real rclpy context) and the offline replay give the same actions for the same skeletons and sim states.
Plus the Retargeter surface itself: E_task-only refinement without side effects, rebuild keeping the warm start."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hand_pose_estimator.operator.synth_bag import synthesize
from hand_pose_estimator.operator.synthetic_operator import OperatorConfig
from hand_retarget_ros.bags.read import read_skeleton_bag
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.episodes.replay import ReplayOptions, replay_bag
from hand_retarget_ros.method.pso import PSOConfig
from hand_retarget_ros.method.retarget import RetargetConfig, Retargeter
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATEST_QOS
from hand_retarget_ros.ros.nodes.retarget_node import RetargetNode
from ros_helpers import random_domain_id

HAND = "hands/mpl_right.yaml"
SWARM, ITERS, SEED = 6, 4, 0
FRAMES = (125, 145)  # the fingers close around the object: the gate opens on some frames


def config() -> RetargetConfig:
    """What the node builds from ``swarm``/``iterations``/``seed`` and its other defaults."""
    return RetargetConfig(
        method="hybrid", eval_mode="kinematic", pso=PSOConfig(swarm=SWARM, iterations=ITERS, seed=SEED)
    )


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A short noise-free grasp segment, skeletons in the world frame (no camera transform on either path)."""
    res = synthesize(HAND, SceneConfig(), OperatorConfig(seed=0), None, CameraExtrinsics())
    d, (a, b) = res.demo, FRAMES
    path = tmp_path_factory.mktemp("one_path") / "grasp.mcap"
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path) as w:
        w.write_pose_stamped("/object/pose", t0, d.object_pos, d.object_quat, "world")
        for k in range(a, b):
            w.write_pose_array(
                "/hand_pose/skeleton", t0 + int(d.stamps_ns[k] - d.stamps_ns[a]), d.skeleton_world[k], "world"
            )
    return path


@pytest.fixture(scope="module")
def offline(bag: Path):
    """replay_bag's actions, and the same loop with Retargeter.step recording the sim state each frame saw."""
    replayed = replay_bag(bag, None, ReplayOptions(hand=HAND, retarget=config(), progress=False)).actions
    sk_bag = read_skeleton_bag(bag, "/hand_pose/skeleton", "/object/pose")
    hand = HandModel(HAND, SceneConfig())
    cfg = config()
    sim, rt = Simulator(hand, cfg.weights), Retargeter(hand, cfg)
    obj_pos, obj_quat = sk_bag.object_pose
    stamps = [f.stamp_ns for f in sk_bag.frames]
    period = 1.0 / sk_bag.rate_hz
    states, actions, results = [], [], []
    for k, fr in enumerate(sk_bag.frames):  # replay_frames' loop, for valid frames only
        target = rt.prepare(fr.joints)
        if k == 0:
            sim.reset(obj_pos, obj_quat, actions=target.center)
        states.append(sim.get_state())
        res = rt.refine(target, states[-1])
        actions.append(res.actions)
        results.append(res)
        sim.apply(res.actions)
        dt = (stamps[k + 1] - stamps[k]) * 1e-9 if k + 1 < len(stamps) else period
        sim.step(float(np.clip(dt, 0.0, 10 * period)))
    rt.close()
    return sk_bag, replayed, np.array(states), np.array(actions), results, hand


def test_replay_is_retargeter_step(offline) -> None:
    _, replayed, _, actions, results, _ = offline
    np.testing.assert_array_equal(replayed, actions)
    # the comparison below is about the PSO, not IK alone: every frame ran a swarm, and it moved off the IK pose
    assert all(r.evaluations > 0 for r in results)
    assert any(not np.array_equal(r.actions, r.ik_actions) for r in results)
    assert any(not r.gated for r in results)


def test_live_node_sync_matches_replay(offline) -> None:
    """The node, fed each frame's sim state then its skeleton, publishes what the replay computed."""
    sk_bag, _, states, actions, _, hand = offline
    ctx = Context()
    rclpy.init(context=ctx, domain_id=random_domain_id())
    node = probe = executor = None
    try:
        node = RetargetNode(
            context=ctx,
            parameter_overrides=[
                Parameter("sync", value=True),
                Parameter("method", value="hybrid"),
                Parameter("swarm", value=SWARM),
                Parameter("iterations", value=ITERS),
                Parameter("seed", value=SEED),
            ],
        )
        probe = rclpy.create_node("one_path_probe", context=ctx)
        state_pub = probe.create_publisher(Float64MultiArray, "/sim/state", LATEST_QOS)
        skel_pub = probe.create_publisher(PoseArray, "/hand_pose/skeleton", LATEST_QOS)
        got: list[JointState] = []
        probe.create_subscription(JointState, "/hand_model/actions", got.append, 10)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.add_node(probe)

        def spin_until(pred, what: str, timeout: float = 20.0) -> None:
            end = time.monotonic() + timeout
            while not pred():
                assert time.monotonic() < end, f"timed out waiting for {what}"
                executor.spin_once(timeout_sec=0.01)

        spin_until(
            lambda: (
                state_pub.get_subscription_count() > 0
                and skel_pub.get_subscription_count() > 0
                and node.pub.get_subscription_count() > 0
            ),
            "discovery",
        )
        ctrl = np.zeros(hand.n_act)  # the sim's ctrl tail of /sim/state; the node ignores it
        for k, fr in enumerate(sk_bag.frames):
            state_pub.publish(rc.float_array(np.concatenate([states[k], ctrl])))
            spin_until(lambda k=k: node.state is not None and np.array_equal(node.state, states[k]), f"state {k}")
            skel_pub.publish(rc.points_to_pose_array(fr.joints, fr.stamp_ns, "world"))
            spin_until(lambda k=k: len(got) == k + 1, f"actions {k}")
            assert rc.stamp_to_ns(got[k].header.stamp) == fr.stamp_ns
        live = np.array([np.asarray(m.position) for m in got])
        assert node.stats["evaluations"] > 0  # the node's own PSO ran (sync mode), not just IK
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (node, probe):
            if n is not None:
                n.destroy_node()
        if node is not None:
            node.rt.close()
        rclpy.shutdown(context=ctx)
    np.testing.assert_allclose(live, actions, rtol=0, atol=1e-12)


def test_task_only_holds_base_and_changes_nothing_shared(offline) -> None:
    sk_bag, _, states, _, _, hand = offline
    rt = Retargeter(hand, config())
    target = rt.prepare(sk_bag.frames[-1].joints)
    first = rt.refine(target, states[-1])
    w, half = rt.pso.w.w_pose, rt.pso.half.copy()
    r = rt.refine(target, states[-1], task_only=True)
    assert rt.pso.w.w_pose == w and np.array_equal(rt.pso.half, half)
    np.testing.assert_array_equal(r.actions[hand.is_base], first.actions[hand.is_base])  # centred on the last
    assert not np.array_equal(r.actions, first.actions)
    np.testing.assert_array_equal(rt.last, r.actions)
    # no state to evaluate against: the centre, unrefined
    r0 = rt.refine(target, None)
    np.testing.assert_array_equal(r0.actions, target.center)
    assert r0.evaluations == 0


def test_rebuild_keeps_the_warm_start(offline) -> None:
    sk_bag, _, states, _, _, hand = offline
    rt = Retargeter(hand, config())
    res = rt.step(sk_bag.frames[0].joints, states[0])
    new = rt.rebuild(RetargetConfig(method="hybrid", pso=PSOConfig(swarm=3, iterations=2, seed=1)))
    assert new.cfg.pso.swarm == 3 and new.pso is not rt.pso
    assert new.ik is rt.ik  # the same IKConfig: the solver (and its previous solution) carries over
    np.testing.assert_array_equal(new.pso.previous, res.actions)
    np.testing.assert_array_equal(new.last, res.actions)
    pso_only = new.rebuild(RetargetConfig(method="pso", pso=PSOConfig(swarm=3, iterations=2)))
    np.testing.assert_array_equal(pso_only.prepare(sk_bag.frames[1].joints).center, res.actions)
    pso_only.close()
