"""One episode of a policy in an environment and its success flag: shared by GAIL's generator selection
(:mod:`gail_policy.gail`) and the evaluation (:mod:`gail_policy.evaluate`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import gymnasium as gym
import numpy as np

SUCCESS_KEYS = ("success", "is_success")  # the grasp env's final-step info key, then sb3's convention


def success_of(info: dict) -> float | None:
    for k in SUCCESS_KEYS:
        if k in info:
            return float(bool(info[k]))
    return None


class StepRecorder(Protocol):
    def add(self, text: str) -> None: ...


@dataclass(frozen=True)
class Rollout:
    """One episode's outcome."""

    success: float | None  # 1.0 / 0.0; None if the environment reports no success flag
    lift: float | None  # m, the final step's ``info["lift"]``; None if absent
    ret: float  # the task reward's sum (evaluation only)
    length: int


def rollout(
    env: gym.Env,
    act: Callable[[np.ndarray], np.ndarray],
    seed: int,
    options: dict | None = None,
    recorder: StepRecorder | None = None,
    label: str = "",
) -> Rollout:
    """One episode from ``env.reset(seed=seed, options=options)`` with ``act(obs)`` until it ends."""
    obs, _ = env.reset(seed=seed, options=options)
    done, ret, n, info = False, 0.0, 0, {}
    while not done:
        obs, r, term, trunc, info = env.step(np.asarray(act(obs)).astype(env.action_space.dtype))
        ret, n, done = ret + float(r), n + 1, term or trunc
        if recorder is not None:
            recorder.add(f"{label}  step {n}")
    return Rollout(success_of(info), float(info["lift"]) if "lift" in info else None, ret, n)
