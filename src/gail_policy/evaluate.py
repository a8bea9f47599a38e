"""Roll a policy out in the grasp environment and count successes (the paper's Fig. 6 protocol per σ)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

from gail_policy import ENV_ID
from gail_policy.checkpoint import LoadedPolicy
from gail_policy.episodes import Rollout, rollout
from gail_policy.gail import make_env
from hand_retarget_ros.viz.episode_video import EpisodeVideo

EVAL_SEED_OFFSET = 1_000_003  # evaluation episodes are seeded apart from training's (seed, seed + 1, ...)


@dataclass(frozen=True)
class EvalResult:
    success_rate: float  # NaN if the environment reports no success flag
    episodes: int
    sigma: float
    eps: float
    mean_return: float  # the task reward (evaluation only)
    mean_lift: float  # m; NaN if the environment reports no "lift" in the final info
    mean_length: float
    seed: int


def open_loop(env: gym.Env, actions: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """An actor for one :func:`rollout` that ignores the observation and plays ``actions`` (a demonstration's, in
    the env's convention) in order; past their end it holds the current targets (:class:`GraspEnv`'s codec)."""
    grasp = env.unwrapped
    step = iter(np.asarray(actions))

    def act(_obs: np.ndarray) -> np.ndarray:
        a = next(step, None)
        return grasp.codec.encode(grasp.target, grasp.target) if a is None else a

    return act


def evaluate(
    policy: LoadedPolicy,
    env_id: str,
    episodes: int,
    sigma: float = 0.0,
    eps: float = 0.0,
    seed: int = 0,
    max_episode_steps: int | None = None,
    video: str | Path | None = None,
    fps: float = 30.0,
) -> EvalResult:
    """``episodes`` closed-loop rollouts with the deterministic (mean) action; ``video``: mp4 of all of them.

    The environment is built with the checkpoint's ``env_kwargs``; where the checkpoint holds held-out reset
    states (validation demonstrations), episodes start from those (with ``eps`` / ``sigma`` as reset options)."""
    rolls = eval_episodes(policy, env_id, range(episodes), sigma, eps, seed, max_episode_steps, video, fps)
    return summarize(rolls, sigma, eps, seed)


def eval_episodes(
    policy: LoadedPolicy,
    env_id: str,
    ks: range,
    sigma: float = 0.0,
    eps: float = 0.0,
    seed: int = 0,
    max_episode_steps: int | None = None,
    video: str | Path | None = None,
    fps: float = 30.0,
    total: int | None = None,
) -> list[Rollout]:
    """Episodes ``ks`` of an evaluation (episode k is seeded ``seed + EVAL_SEED_OFFSET + k``), in one environment:
    any slice of them gives the rollouts the whole evaluation gives for those k (a reset with a seed is the whole
    episode's randomness), so slices can run apart (``policy eval --workers``). ``total``: the label's count."""
    kwargs = dict(policy.meta.env_kwargs)
    if policy.heldout_initial_states is not None:
        kwargs["initial_states"] = policy.heldout_initial_states
    if video and env_id != ENV_ID:
        kwargs["render_mode"] = "rgb_array"  # other envs: gymnasium's renderer; the grasp env: EpisodeVideo
    env = make_env(env_id, {"eps": eps, "sigma": sigma}, None, max_episode_steps, **kwargs)
    recorder = Recorder(Path(video), env, fps) if video else None
    n = len(ks) if total is None else total
    try:
        return [
            rollout(env, policy.act, seed + EVAL_SEED_OFFSET + k, None, recorder, f"episode {k + 1}/{n}") for k in ks
        ]
    finally:
        env.close()
        if recorder is not None:
            recorder.close()


def summarize(rolls: list[Rollout], sigma: float, eps: float, seed: int) -> EvalResult:
    """The :class:`EvalResult` of an evaluation's rollouts, in episode order."""
    successes = [r.success for r in rolls if r.success is not None]
    lifts = [r.lift for r in rolls if r.lift is not None]
    returns = [r.ret for r in rolls]
    lengths = [r.length for r in rolls]
    nan = float("nan")
    return EvalResult(
        success_rate=float(np.mean(successes)) if successes else nan,
        episodes=len(rolls),
        sigma=sigma,
        eps=eps,
        mean_return=float(np.mean(returns)) if returns else nan,
        mean_lift=float(np.mean(lifts)) if lifts else nan,
        mean_length=float(np.mean(lengths)) if lengths else nan,
        seed=seed,
    )


class Recorder:
    """mp4 of the rollouts: the project's MuJoCo :class:`EpisodeVideo` where the env has a ``sim`` (the grasp
    env), else gymnasium's ``rgb_array`` frames."""

    def __init__(self, path: Path, env, fps: float):
        self.path, self.env, self.fps = path, env, fps
        self.sim = getattr(env.unwrapped, "sim", None)
        self.writer = None
        self.video = EpisodeVideo(path, self.sim.model, fps) if self.sim is not None else None

    def add(self, text: str) -> None:
        if self.video is not None:
            self.video.add(self.sim.data, text)
            return
        frame = self.env.render()
        if frame is None:
            return
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            h, w = frame.shape[:2]
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h))
            if not self.writer.isOpened():
                raise OSError(f"cannot open video file {self.path} for writing")
        self.writer.write(np.ascontiguousarray(frame[:, :, ::-1]))

    def close(self) -> None:
        if self.video is not None:
            self.video.close()
        if self.writer is not None:
            self.writer.release()
