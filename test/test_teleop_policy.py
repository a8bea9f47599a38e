"""`hand-retarget teleop --source policy` end to end (real processes: sim_node + policy_node + recorder_node, real
MuJoCo, the shipped checkpoint): one short episode from the seeded held-out start state, scored and recorded, and
the recorded bag accepted by `hand-retarget demos build` like any demonstration."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from hand_retarget_ros.bags.read import read_topic_arrays  # noqa: E402
from hand_retarget_ros.launcher import Teleop, TeleopError, TeleopOptions  # noqa: E402
from hand_retarget_ros.launcher.policy_episodes import PolicyEpisodes  # noqa: E402
from ros_helpers import ros_env  # noqa: E402
from test_teleop import finish, teleop  # noqa: E402

EPISODE_S = 2.0  # simulated seconds: short, the recording's format is what matters here


def test_policy_episode_recorded_and_built_into_a_dataset(tmp_path: Path) -> None:
    env = ros_env()
    proc = teleop(tmp_path, env, "--source", "policy", "--episodes", "1", "--record", "--episode-s", str(EPISODE_S))
    code, out, summary = finish(proc, 300)
    assert code == 0, out
    assert summary["error"] is None and summary["stop_reason"] == "1 episode", out
    assert set(summary["exit_codes"]) == {"sim_node", "policy_node", "recorder_node"}, summary["exit_codes"]
    pol = summary["policy"]
    (ep,) = pol["episodes"]
    start = PolicyEpisodes(seed=0).episode(0)
    assert ep["start"] == start.start and pol["episode_s"] == EPISODE_S
    # scored over the episode's sim frames (counted against the recorded states below): at most one per sim_node
    # tick (60 Hz), fewer on a loaded machine whose ticks run long
    assert 0 < ep["frames"] <= 1.2 * 60 * EPISODE_S + 2, ep
    assert f"episode 1/1 ({start.start}, sigma 0" in out and "episodes successful" in out, out
    assert summary["live"]["action_names"] == 29

    (bag,) = [Path(b) for b in summary["bags"]]
    assert bag.name.endswith("_ep001"), bag
    states = read_topic_arrays(bag, "/sim/state")
    actions = read_topic_arrays(bag, "/hand_model/actions")
    # the bag starts with the episode's start state itself (sim_node publishes it on /sim/initial_state) ...
    np.testing.assert_allclose(np.asarray(states[0][1].data), start.state, atol=1e-9)
    # ... and ends with the episode: the policy acted every 17 physics steps (GraspEnv's 1/30 s) of simulated time
    t = np.array([m.data[0] for _, m in states])
    assert t[-1] - t[0] < EPISODE_S + 0.2, (t[0], t[-1])
    # every sim frame is scored: one per recorded state
    assert 0.9 * len(states) - 2 <= ep["frames"] <= len(states) + 2, (ep, len(states))
    # one action per 34 ms of simulated time, at most one per sim_node tick: a loaded machine's tick may span a
    # whole control step (catch-up), and a policy_node short of CPU takes the newest state only (depth 1), which
    # leaves that step without its own action -- so the actions are counted against the control steps the recorded
    # states reached: never more than one each, and a share of them that a machine at half speed still acts on (with
    # a busy core and a second background job, one run here acted on 43 of 63)
    steps = len({int((x - t[0]) // 0.034) for x in t})
    assert 0.4 * steps <= len(actions) <= min(steps, len(states)) + 4, (len(actions), steps, len(states))
    assert len(actions) <= EPISODE_S / 0.034 + 4, len(actions)

    dataset = tmp_path / "dataset"
    r = subprocess.run(
        [sys.executable, "-m", "hand_retarget_ros.cli", "demos", "build", str(bag), "--out", str(dataset), "--all"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "skipped" not in r.stdout and ": 1 episodes, " in r.stdout, r.stdout


def test_policy_options_are_checked(tmp_path: Path) -> None:
    with pytest.raises(TeleopError, match="for source policy"):
        Teleop(TeleopOptions(source="skeleton", episodes=3))
    with pytest.raises(TeleopError, match=r"policy checkpoint .*nope.pt: no such file"):
        Teleop(TeleopOptions(source="policy", checkpoint=str(tmp_path / "nope.pt")))
    with pytest.raises(TeleopError, match="--episodes must be >= 1"):
        Teleop(TeleopOptions(source="policy", episodes=0))
