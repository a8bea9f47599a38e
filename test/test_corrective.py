"""Corrective (DART) replays for behavioural cloning (gail_policy.corrective), on the session's one demonstration."""

from __future__ import annotations

import numpy as np

from gail_policy.corrective import corrective_transitions, reference_targets
from gail_policy.demo_data import load_transitions
from gail_policy.env import GraspEnv
from gail_policy.train_config import CorrectiveConfig

STEPS = 30  # the replays' episode length here (the demonstration has ~130 steps)


def demo_env(grasp_demo):
    d = load_transitions(grasp_demo.dataset)
    kw = {k: v for k, v in d.env_kwargs.items() if k != "max_steps"}
    return d, GraspEnv(**kw, max_steps=STEPS)


def test_a_noiseless_replay_is_the_demonstration(grasp_demo):
    """No noise: the replay follows the demonstration, so its labels are the demonstration's own actions and its
    states the demonstration's observations."""
    d, env = demo_env(grasp_demo)
    r = corrective_transitions(env, d.initial_states, [d.act], np.array([7]), CorrectiveConfig(1, 0.0, 0.0, 0.0))
    assert r.obs.shape == (STEPS, d.obs.shape[1]) and r.replays == 1 and set(r.episode) == {7}
    np.testing.assert_allclose(r.act, d.act[:STEPS], atol=1e-6)
    np.testing.assert_allclose(r.obs, d.obs[:STEPS], atol=1e-5)


def test_noisy_replays_are_deterministic_and_label_the_way_back(grasp_demo):
    d, env = demo_env(grasp_demo)
    cfg = CorrectiveConfig(reps=2, sigma=0.02, base_noise=0.3, finger_noise=0.1, seed=5)
    a = corrective_transitions(env, d.initial_states, [d.act], np.array([0]), cfg)
    b = corrective_transitions(env, d.initial_states, [d.act], np.array([0]), cfg)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.act, b.act)
    assert len(a.obs) == 2 * STEPS and np.abs(a.act).max() <= 1.0
    assert not np.allclose(a.obs[:STEPS], d.obs[:STEPS], atol=1e-3)  # the noise took it off the demonstration
    # the first label of a perturbed start: fingers to the demonstration's first targets, the base back onto
    # the first reference shifted by the object's displacement (the slides are world-aligned)
    obs, _ = env.reset(seed=cfg.seed * 1_000_003, options={"initial_state": d.initial_states[0], "sigma": cfg.sigma})
    np.testing.assert_allclose(obs, a.obs[0], atol=1e-6)  # (stored as float32)
    ref = reference_targets(env, d.initial_states[0], d.act)[0]
    q0 = 1 + env.hand.object_qposadr
    shift = env.initial_state[q0 : q0 + 2] - d.initial_states[0][q0 : q0 + 2]
    assert np.abs(shift).max() > 1e-4
    h = env.hand
    ref[[h.base_idx["base_x"], h.base_idx["base_y"]]] += shift
    np.testing.assert_allclose(env.codec.decode(a.act[0], env.target), ref, atol=1e-6)
