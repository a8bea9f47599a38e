"""gail_policy's grasp environment, observation, demonstration bags and dataset (docs/imitation.md)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gail_policy import ENV_ID
from gail_policy.demo_data import BUILD_INDEX, load_demos
from gail_policy.demos import INITIAL_STATE_TOPIC, STATE_TOPIC, bag_success, read_demo
from gail_policy.env import GraspEnv
from hand_retarget_ros.bags.read import describe_bag
from hand_retarget_ros.bags.write import BagWriter
from hand_retarget_ros.cli import main
from hand_retarget_ros.config import ConfigError

# replaying a demonstration's actions from its recorded start state, measured: joints within 2e-7 rad (seed 3;
# 1e-14 for seeds 0, 100, 102), object height within 1e-16 m. The normalised actions' round-off (1e-17 rad on
# a target) is all that differs; a finger held against its joint limit amplifies it
REPLAY_TOL_Q = 1e-5  # rad or m, every actuated joint, every step
REPLAY_TOL_Z = 1e-6  # m, object height


@pytest.fixture(scope="module")
def env():
    return GraspEnv(max_steps=20)


def test_registered_and_check_env(env):
    assert ENV_ID in gym.registry
    check_env(env)
    assert env.observation_space.shape == (63,)  # MPL: 23 finger joints x 2 + 6 + 6 + 5 (the authors' 63)
    assert env.action_space.shape == (29,)
    names = env.observer.names
    assert names[0].startswith("q:") and names[23].startswith("qd:") and names[-1] == "tip_dist:pinky"
    assert not any(n.endswith(":base_x") for n in names)


def test_demo_bag_in_recorder_format(grasp_demo):
    bag = grasp_demo.bag
    topics = describe_bag(bag).topics
    for t in ("/hand_pose/skeleton", "/hand_model/actions", "/hand_model/joint_states", "/object/pose",
              "/hand_model/contact_distances", "/episode/metadata", STATE_TOPIC, INITIAL_STATE_TOPIC):  # fmt: skip
        assert t in topics, (t, topics)
    assert bag_success(bag) is True
    meta = (bag / "metadata.yaml").read_text()
    assert "episode_metadata" in meta and "success" in meta


def test_dataset_round_trip(grasp_demo):
    bag, ds = grasp_demo.bag, grasp_demo.dataset
    d = load_demos(ds)
    assert d.dataset.total_episodes == 1
    ep = next(d.dataset.iterate_episodes())
    # demos build's default state for MPL: the 29 joint angles (base included), no velocities, 6 + 6 + 5
    assert ep.observations.shape == (len(ep.actions) + 1, 46)
    assert d.env_kwargs["observation"] == {"include_base": True, "joint_velocities": False, "tip_clip": 0.04}
    assert len(ep.actions) >= 100 and np.abs(ep.actions).max() <= 1.0
    assert d.initial_states.shape == (1, 72 + 29)
    assert json.loads((ds / BUILD_INDEX).read_text())["bags"] == [str(bag)]


def test_absolute_dataset_observes_the_base(grasp_demo, tmp_path):
    """--global-action absolute: the base joints stay in the observation even with --no-observe-base (here with
    the joint velocities too: 75 for MPL), and the dataset's env_kwargs rebuild an environment that observes the
    same; --no-observe-base --joint-velocities with relative actions is the authors' 63-value state."""
    out, paper = tmp_path / "abs", tmp_path / "paper"
    flags = ["--no-observe-base", "--joint-velocities"]
    assert main(["demos", "build", str(grasp_demo.bag), "--out", str(out), "--global-action", "absolute", *flags]) == 0
    d = load_demos(out)
    assert d.env_kwargs["global_action"] == "absolute" and d.env_kwargs["observation"]["include_base"] is True
    ep = next(d.dataset.iterate_episodes())
    assert ep.observations.shape[1] == 75
    e = GraspEnv(**{k: v for k, v in d.env_kwargs.items() if k != "max_steps"}, max_steps=2)
    obs, _ = e.reset(seed=0)
    assert obs.shape == (75,) and "q:base_x" in e.observer.names and "qd:base_x" in e.observer.names
    assert main(["demos", "build", str(grasp_demo.bag), "--out", str(paper), *flags]) == 0
    assert next(load_demos(paper).dataset.iterate_episodes()).observations.shape[1] == 63


def test_replaying_a_demo_reproduces_it(grasp_demo):
    bag, ds = grasp_demo.bag, grasp_demo.dataset
    d = load_demos(ds)
    ep = next(d.dataset.iterate_episodes())
    kw = {k: v for k, v in d.env_kwargs.items() if k != "max_steps"}
    e = GraspEnv(initial_states=d.initial_states, **kw, max_steps=len(ep.actions))
    rec = read_demo(bag, e.hand, e.observer, e.codec)
    obs, info = e.reset(seed=0, options={"demo": 0})
    assert info["start"] == "demo 0"
    np.testing.assert_array_equal(obs, ep.observations[0])
    for k, a in enumerate(ep.actions):
        obs, _r, terminated, truncated, info = e.step(a)
        q, _ = e.sim.joint_state()
        assert np.abs(q - rec.joint_positions[k]).max() < REPLAY_TOL_Q, k
        assert abs(e.sim.object_pose()[0][2] - rec.object_z[k]) < REPLAY_TOL_Z, k
        assert not terminated
    assert truncated and info["success"] is True
    rest_z = d.initial_states[0][1 + e.hand.object_qposadr + 2]
    assert info["metrics"]["max_lift"] == pytest.approx(rec.object_z.max() - rest_z, abs=REPLAY_TOL_Z)
    assert info["metrics"]["max_lift"] > 0.1


def test_observation_identical_from_bag(env, tmp_path):
    """The converter's reconstruction (joint states + object pose + /sim/state) observes what the env observed."""
    rng = np.random.default_rng(0)
    obs0, _ = env.reset(seed=1, options={"eps": 1.0})
    h, sim = env.hand, env.sim
    seen, init = [obs0], np.concatenate([sim.get_state(), sim.data.ctrl[h.act_ids]])
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        w.write_float_array(INITIAL_STATE_TOPIC, 1, init)
        for k in range(8):
            obs, *_ = env.step(rng.uniform(-0.3, 0.3, h.n_act))
            seen.append(obs)
            stamp = 1 + (k + 1) * 33_333_333
            q, qd = sim.joint_state()
            pos, quat = sim.object_pose()
            w.write_joint_state("/hand_model/actions", stamp, h.actuator_names, env.target)
            w.write_joint_state("/hand_model/joint_states", stamp, h.actuator_names, q, qd)
            w.write_pose_stamped("/object/pose", stamp, pos, quat, "world")
            w.write_float_array(STATE_TOPIC, stamp, np.concatenate([sim.get_state(), sim.data.ctrl[h.act_ids]]))
    rec = read_demo(path, h, env.observer, env.codec)
    np.testing.assert_array_equal(rec.observations, np.array(seen))


def test_sigma_noise_magnitude(grasp_demo):
    d = load_demos(grasp_demo.dataset)
    e = GraspEnv(initial_states=d.initial_states, max_steps=5)
    h, base = e.hand, d.initial_states[0]
    qa = 1 + h.act_qposadr
    e.reset(seed=0, options={"demo": 0, "sigma": 0.0})
    np.testing.assert_array_equal(e.initial_state, base)
    sigma, dq, dobj = 0.01, [], []
    for s in range(60):
        e.reset(seed=s, options={"demo": 0, "sigma": sigma})
        inside = (base[qa] > h.lower + 0.02) & (base[qa] < h.upper - 0.02)  # not clipped at a joint limit
        dq.append((e.initial_state[qa] - base[qa])[inside])
        o = 1 + h.object_qposadr
        dobj.append(e.initial_state[o : o + 3] - base[o : o + 3])
    dq, dobj = np.concatenate(dq), np.array(dobj)
    assert np.abs(dq).max() <= sigma * np.sqrt(3) + 1e-12
    assert dq.std() == pytest.approx(sigma, rel=0.1)
    assert dobj[:, :2].std() == pytest.approx(sigma, rel=0.2) and np.all(dobj[:, 2] == 0)  # x, y on the table


def test_bad_configuration_errors(tmp_path, env):
    bad = tmp_path / "hand.yaml"
    bad.write_text("name: x\nmjcf: mpl_right.xml\nkeypoints: []\npalm_point: null\ntip_points: []\nbogus: 1\n")
    with pytest.raises(ConfigError, match="bogus"):
        GraspEnv(hand=str(bad))
    with pytest.raises(ValueError, match="global_action"):
        GraspEnv(global_action="sideways")
    with pytest.raises(ValueError, match="unknown option"):
        GraspEnv(speed=2)
    with pytest.raises(ValueError, match="initial states must have 101 values"):
        GraspEnv(initial_states=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(options={"noise": 0.1})
    with pytest.raises(ValueError, match="eps must be in"):
        env.reset(options={"eps": 2})
    with pytest.raises(ValueError, match="sigma must be"):
        env.reset(options={"sigma": -1})
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"demo": 3})
