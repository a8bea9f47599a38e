"""Corrective demonstrations for behavioural cloning: noise-injected replays of the demonstrations, each visited
state labelled with the action that steers back onto the demonstration (DART, Laskey et al. 2017).

A demonstration visits only the states of its own trajectory; a cloned policy's small errors take it to states
no demonstration shows, where its actions are arbitrary and the errors compound. Here every training
demonstration is replayed ``reps`` times in the grasp environment from its initial state with the initial-state
noise ``sigma`` (as :meth:`GraspEnv.perturb`), while noise of std ``base_noise`` / ``finger_noise`` (in normalised
action units) is added to the actions that are executed. The label at each step is the action that puts the
targets on the demonstration's reference, the targets its own actions give step by step. The reference's
horizontal base slides are shifted by the object's offset from the demonstration's start, so that a label
for a displaced object leads to that object. The object stays where the physics puts it. Nothing here imitates
anything but the demonstrations; the environment only supplies the states the noise leads to.

A from-scratch loop rather than a library's: ``imitation``'s DAgger/DART helpers cannot share this venv
(gymnasium 0.29 / stable-baselines3 2.2 pins).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from gail_policy.env import GraspEnv
from gail_policy.train_config import CorrectiveConfig
from hand_retarget_ros.model.sim import STATE_QPOS

SHIFTED_SLIDES = ("base_x", "base_y")  # world-aligned base slides (HandModel's add_base) follow the object


@dataclass(frozen=True)
class CorrectiveData:
    obs: np.ndarray  # (N, obs_dim) float32
    act: np.ndarray  # (N, act_dim) float32: the corrective labels
    episode: np.ndarray  # (N,) the demonstration each transition was replayed from
    successes: int  # replays (with the executed, noisy actions) that still succeeded
    replays: int
    seconds: float


def reference_targets(env: GraspEnv, initial_state: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The joint targets (T, n_act) a demonstration's actions (env convention) give from its initial ctrl."""
    prev = np.asarray(initial_state[env.sim.nstate :], float).copy()
    out = np.empty((len(actions), env.hand.n_act))
    for t, a in enumerate(np.asarray(actions, float)):
        prev = out[t] = env.codec.decode(a, prev)
    return out


def corrective_replay(
    env: GraspEnv, initial_state: np.ndarray, reference: np.ndarray, cfg: CorrectiveConfig, seed: int
) -> tuple[np.ndarray, np.ndarray, bool]:
    """One noisy replay: (observations, corrective labels, success of the executed episode)."""
    obs, _ = env.reset(seed=seed, options={"initial_state": initial_state, "sigma": cfg.sigma})
    h = env.hand
    q0 = STATE_QPOS + h.object_qposadr
    offset = env.initial_state[q0 : q0 + 2] - np.asarray(initial_state, float)[q0 : q0 + 2]
    ref = np.array(reference, float)
    for k, name in enumerate(SHIFTED_SLIDES):
        if name in h.base_idx:
            ref[:, h.base_idx[name]] += offset[k]
    scale = np.where(h.is_base, cfg.base_noise, cfg.finger_noise)
    rng = np.random.default_rng(seed)
    observations, labels = [], []
    done, t, info = False, 0, {}
    while not done:
        label = env.codec.encode(ref[min(t, len(ref) - 1)], env.target)
        observations.append(obs)
        labels.append(label)
        executed = np.clip(label + scale * rng.standard_normal(h.n_act), -1.0, 1.0)
        obs, _, term, trunc, info = env.step(executed)
        done, t = term or trunc, t + 1
    return np.asarray(observations), np.asarray(labels), bool(info.get("success", False))


def corrective_transitions(
    env: GraspEnv,
    initial_states: np.ndarray,
    actions: list[np.ndarray],
    episode_ids: np.ndarray,
    cfg: CorrectiveConfig,
    progress: bool = False,
) -> CorrectiveData:
    """``cfg.reps`` noisy replays of each demonstration (``initial_states[i]``, ``actions[i]``); deterministic for
    ``cfg.seed``. ``episode_ids[i]`` labels replay i's transitions (a train/validation split keeps them with their
    demonstration)."""
    t0 = time.perf_counter()
    refs = [reference_targets(env, s, a) for s, a in zip(initial_states, actions, strict=True)]
    obs, act, ep = [], [], []
    wins = 0
    jobs = [(r, i) for r in range(cfg.reps) for i in range(len(refs))]
    for r, i in tqdm(jobs, desc="corrective replays", unit="replay", disable=not progress):
        o, a, ok = corrective_replay(env, initial_states[i], refs[i], cfg, cfg.seed * 1_000_003 + r * 10_007 + i)
        obs.append(o)
        act.append(a)
        ep.append(np.full(len(o), episode_ids[i]))
        wins += ok
    if not jobs:
        n, m = env.observation_space.shape[0], env.action_space.shape[0]
        return CorrectiveData(np.zeros((0, n), np.float32), np.zeros((0, m), np.float32), np.zeros(0, int), 0, 0, 0.0)
    return CorrectiveData(
        np.concatenate(obs).astype(np.float32),
        np.concatenate(act).astype(np.float32),
        np.concatenate(ep),
        wins,
        len(jobs),
        time.perf_counter() - t0,
    )
