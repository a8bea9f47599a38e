"""Roll a policy out in the grasp environment and count successes (the paper's Fig. 6 protocol per σ)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .checkpoint import LoadedPolicy
from .gail import make_env, success_of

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
    kwargs = dict(policy.meta.env_kwargs)
    if policy.heldout_initial_states is not None:
        kwargs["initial_states"] = policy.heldout_initial_states
    if video:
        kwargs["render_mode"] = "rgb_array"
    env = make_env(env_id, {"eps": eps, "sigma": sigma}, None, max_episode_steps, **kwargs)
    writer = None
    successes, returns, lifts, lengths = [], [], [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + EVAL_SEED_OFFSET + k)
            done, ret, n, info = False, 0.0, 0, {}
            while not done:
                obs, r, term, trunc, info = env.step(policy.act(obs).astype(env.action_space.dtype))
                ret, n, done = ret + float(r), n + 1, term or trunc
                if video:
                    writer = write_frame(writer, env.render(), Path(video), fps)
            s = success_of(info)
            if s is not None:
                successes.append(s)
            if "lift" in info:
                lifts.append(float(info["lift"]))
            returns.append(ret)
            lengths.append(n)
    finally:
        env.close()
        if writer is not None:
            writer.release()
    nan = float("nan")
    return EvalResult(
        success_rate=float(np.mean(successes)) if successes else nan,
        episodes=episodes,
        sigma=sigma,
        eps=eps,
        mean_return=float(np.mean(returns)) if returns else nan,
        mean_lift=float(np.mean(lifts)) if lifts else nan,
        mean_length=float(np.mean(lengths)) if lengths else nan,
        seed=seed,
    )


def write_frame(writer, frame: np.ndarray | None, path: Path, fps: float):
    import cv2  # heavy optional dependency: only with --video

    if frame is None:
        return writer
    if writer is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        h, w = frame.shape[:2]
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not writer.isOpened():
            raise OSError(f"cannot open video file {path} for writing")
    writer.write(np.ascontiguousarray(frame[:, :, ::-1]))
    return writer
