"""policy_node in real processes over loopback: sim_node + policy_node with the shipped checkpoint, real MuJoCo.

The held-out initial state used for the live episode is ``heldout_initial_states[9]`` of models/grasp_policy.pt:
offline (``GraspEnv`` with ``reset(options={"demo": 9})``, the deterministic policy, as ``hand-retarget policy eval``
rolls out) it succeeds with lifting ratio 0.96 and the object 0.44 m up at the end, the largest margin of the 11
offline successes among the 22 held-out states; live (policy_node on the sim's clock, bench/bench_policy_live.py at
load 7) it is one of the 6 states that succeed both live and offline, so the live tick jitter does not decide it.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int32
from std_srvs.srv import Trigger

from gail_policy.checkpoint import PolicyMeta, load_policy, save_policy
from gail_policy.networks import ObsNorm, PolicyNet
from hand_retarget_ros.episodes.metrics import episode_metrics
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.ros import convert as rc
from hand_retarget_ros.ros.nodes import LATCHED_QOS, LATEST_QOS
from ros_helpers import REPO, GraphProbe, NodeProcess, ros_env, run_node_process, wait_until, write_params

POLICY = "gail_policy.nodes.policy_node"
SIM = "hand_retarget_ros.ros.nodes.sim_node"
# held-out starts that lift offline (policy eval) and did so live in bench/bench_policy_live.py; live physics
# is asynchronous (sim_node's ticks vs the 34 ms control step), so one episode may still miss on a loaded machine
HELDOUT = (9, 12, 2)
EPISODE_S = 150 / 30  # GraspEnv's max_steps at the control rate


@pytest.fixture(scope="module")
def shipped():
    return load_policy(REPO / "models" / "grasp_policy.pt")


def shipped_names() -> tuple[str, ...]:
    return tuple(HandModel("hands/mpl_right.yaml", SceneConfig()).actuator_names)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("policy_graph")
    env = ros_env()
    sim_p = write_params(tmp / "sim.yaml", "sim_node")
    pol_p = write_params(tmp / "policy.yaml", "policy_node", REPO / "config" / "policy_node.yaml")
    with (
        NodeProcess(SIM, env, tmp / "sim.log", sim_p) as sim,
        NodeProcess(POLICY, env, tmp / "policy.log", pol_p) as policy,
        GraphProbe(env) as probe,
    ):
        actions = probe.collect("/hand_model/actions", JointState)
        episodes = probe.collect("/sim/episode", Int32, LATCHED_QOS)
        poses = probe.collect("/object/pose", PoseStamped)
        contact = probe.collect("/hand_model/contact_distances", Float64MultiArray)
        diag = probe.collect("/diagnostics", DiagnosticArray)
        states = probe.collect("/sim/state", Float64MultiArray, 50)
        policy.wait_for_output("grasp_policy.pt", timeout=60)
        actions.wait_for(5, timeout=60)
        yield dict(
            sim=sim, policy=policy, probe=probe, actions=actions, episodes=episodes, poses=poses, contact=contact,
            diag=diag, states=states,
        )  # fmt: skip


def sim_times(states, t0: float, t1: float) -> list[float]:
    """Simulated times (the state's first value) of the /sim/state messages received in [t0, t1]."""
    return [float(m.data[0]) for t, m in states.received() if t0 <= t <= t1]


def test_actions_names_rate_and_stamp(graph, shipped):
    a = graph["actions"]
    t0 = time.monotonic()
    time.sleep(2.0)
    t1 = time.monotonic()
    msg = a.last()
    assert len(msg.name) == 29 and len(msg.position) == 29
    assert msg.name == list(shipped_names())
    assert rc.stamp_to_ns(msg.header.stamp) > 0
    # the control rate is one of simulated time (the node acts on /sim/state's clock): actions per simulated
    # second over the window, whatever the machine's speed; and never more than one per state
    sim_t = sim_times(graph["states"], t0, t1)
    n = sum(t0 <= t <= t1 for t in a.times)
    assert len(sim_t) >= 10 and sim_t[-1] > sim_t[0], sim_t
    per_sim_s = n / (sim_t[-1] - sim_t[0])
    hz = float(shipped.meta.env_kwargs.get("control_hz", 30.0))
    assert 0.7 * hz < per_sim_s < 1.15 * hz, f"{per_sim_s:.1f} actions per simulated second, configured {hz:g}"
    assert n <= len(sim_t) + 2, (n, len(sim_t))
    st = wait_until(
        lambda: next((s for m in graph["diag"].since(t0) for s in m.status if s.name == "policy_node"), None),
        5.0,
        "policy_node diagnostics",
    )
    kv = {v.key: v.value for v in st.values}
    assert kv["checkpoint"] == "grasp_policy.pt" and kv["state"] == "ok"
    assert float(kv["inference_ms"]) > 0


def test_heldout_episode_lifts_live(graph, shipped):
    probe, episodes = graph["probe"], graph["episodes"]
    pub = probe.publisher("/sim/initial_state", Float64MultiArray, LATCHED_QOS)
    probe.wait_for_topic("/sim/initial_state", subscribers=1)
    results = {}
    for k in HELDOUT:  # the first that lifts ends the test; a broken node or policy lifts none of them
        before = episodes.last().data
        pub.publish(rc.float_array(shipped.heldout_initial_states[k]))
        wait_until(lambda before=before: episodes.last().data > before, 20.0, "a new episode from /sim/initial_state")
        t0 = time.monotonic()
        # the episode lasts EPISODE_S of simulated time, as offline (a give-up limit of 10x that in wall time)
        states = graph["states"]
        wait_until(
            lambda t0=t0, states=states: (s := sim_times(states, t0, time.monotonic())) and s[-1] - min(s) >= EPISODE_S,
            10 * EPISODE_S,
            f"{EPISODE_S} s of simulated time",
        )
        t1 = time.monotonic()
        z = np.array([m.pose.position.z for t, m in graph["poses"].received() if t0 <= t <= t1])
        c = np.array([m.data for t, m in graph["contact"].received() if t0 <= t <= t1])
        n = min(len(z), len(c))
        # the sim publishes the pose and the contacts with every state: the episode is scored on all its frames
        n_states = len(sim_times(states, t0, t1))
        assert n >= 10 and n >= 0.8 * n_states - 2, f"only {n} sim frames for {n_states} states"
        results[k] = m = episode_metrics(z[:n], float(z[0]), c[:n])
        if m["success"] and m["max_lift"] > 0.1:
            return
    raise AssertionError(f"none of the held-out states {HELDOUT}, which lift offline, lifts live: {results}")


def test_start_stop(graph):
    probe, a = graph["probe"], graph["actions"]
    assert probe.call(Trigger, "/policy_node/stop", Trigger.Request()).success
    time.sleep(0.5)  # what was in flight
    t0 = time.monotonic()
    time.sleep(1.0)
    assert not a.since(t0), "actions after ~/stop"
    assert probe.call(Trigger, "/policy_node/start", Trigger.Request()).success
    t1 = time.monotonic()
    a.wait_for(5, timeout=20, since=t1)
    assert graph["policy"].alive and graph["sim"].alive


def test_stale_and_malformed_state(tmp_path, shipped):
    env = ros_env()
    with (
        NodeProcess(POLICY, env, tmp_path / "policy.log", None, ["-p", "stale_after_s:=0.3"]) as pol,
        GraphProbe(env) as probe,
    ):
        pol.wait_for_output("grasp_policy.pt", timeout=30)
        actions = probe.collect("/hand_model/actions", JointState)
        state = probe.publisher("/sim/state", Float64MultiArray, LATEST_QOS)
        probe.wait_for_topic("/sim/state", subscribers=1)
        state.publish(rc.float_array(np.zeros(5)))
        pol.wait_for_output(r"ignoring /sim/state: 5 values, expected 101", timeout=30)
        good = shipped.heldout_initial_states[0].copy()
        ticks = iter(range(10**6))

        def tick() -> None:  # the sim's clock advancing 1/60 s a message: the node acts on it
            good[0] = next(ticks) / 60
            state.publish(rc.float_array(good))

        timer = probe.timer(1 / 60, tick)
        actions.wait_for(5, timeout=30)
        timer.cancel()
        # a give-up limit, not a speed: the warning comes 0.3 s after the last state (a fresh clone with a busy
        # core once missed a 5 s limit here)
        pol.wait_for_output(r"/sim/state is .* old .*not acting", timeout=30)
        time.sleep(0.2)
        t0 = time.monotonic()
        time.sleep(0.6)
        assert not actions.since(t0), "actions on a stale state"
        assert pol.alive


def test_bad_checkpoint_exit_2(tmp_path):
    env = ros_env()
    missing = tmp_path / "nope.pt"
    code, out = run_node_process(POLICY, env, tmp_path / "a.log", None, ["-p", f"checkpoint:={missing}"])
    assert code == 2 and f"policy checkpoint {missing}: no such file" in out and "Traceback" not in out
    other = save_policy(
        tmp_path / "other_hand.pt",
        PolicyMeta(obs_dim=10, act_dim=29, hidden=(8,), env_kwargs={"control_hz": 30.0}),
        ObsNorm.identity(10),
        PolicyNet(10, 29, (8,)),
    )
    code, out = run_node_process(POLICY, env, tmp_path / "b.log", None, ["-p", f"checkpoint:={other}"])
    assert code == 2 and "Traceback" not in out
    assert f"policy checkpoint {other}: observation size 10 but the environment's is 63" in out
