"""The episodes of ``hand-retarget teleop --source policy``: start states and episode length from the policy
checkpoint, the same as ``hand-retarget policy eval`` rolls out offline (docs/imitation.md "The policy node").

Episode ``k`` of a run with ``--seed K --sigma S`` starts from the state ``GraspEnv.reset(seed=K + EVAL_SEED_OFFSET
+ k, options={"sigma": S, "eps": 0})`` restores: a seeded choice among the checkpoint's ``heldout_initial_states``,
then ``GraspEnv.perturb``'s seeded noise of std S -- exactly episode ``k + 1`` of ``policy eval --seed K --sigma S``.
An episode lasts the environment's ``max_steps`` control steps of simulated time (:func:`control_period` each), and
is scored with ``metrics.episode_metrics`` against the start state's object height, as ``GraspEnv.step`` scores it.
Imports torch (the checkpoint): the launcher imports this module only for the policy source.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gail_policy.checkpoint import SHIPPED_CHECKPOINT, CheckpointError, load_policy
from gail_policy.env import GraspEnv, control_period
from gail_policy.evaluate import EVAL_SEED_OFFSET
from hand_retarget_ros.episodes.metrics import MetricsConfig


@dataclass(frozen=True)
class PolicyEpisode:
    """One episode's start."""

    index: int  # 0-based, in the run
    start: str  # "demo i": which held-out state
    state: np.ndarray  # /sim/state layout (physics state, then ctrl), perturbed
    rest_z: float  # the object's height in that state (m)
    t0: float  # its simulated time (s)


class PolicyEpisodes:
    """Episode starts and length of a policy run (see the module docstring)."""

    def __init__(self, checkpoint: str | Path | None = None, seed: int = 0, sigma: float = 0.0) -> None:
        self.path = Path(checkpoint) if checkpoint else SHIPPED_CHECKPOINT
        policy = load_policy(self.path)
        if policy.heldout_initial_states is None or not len(policy.heldout_initial_states):
            raise CheckpointError(f"policy checkpoint {self.path}: no heldout_initial_states to start episodes from")
        if not sigma >= 0:
            raise ValueError(f"--sigma must be >= 0, got {sigma}")
        kwargs = dict(policy.meta.env_kwargs)
        if "max_base_step" in kwargs:
            kwargs["max_base_step"] = tuple(kwargs["max_base_step"])
        self.env = GraspEnv(initial_states=policy.heldout_initial_states, **kwargs)
        self.seed, self.sigma = seed, sigma
        self.stage = policy.meta.stage
        #: simulated seconds of one control step and of an episode (GraspEnv's max_steps of them)
        self.period = control_period(self.env.config.control_hz, self.env.sim.dt)
        self.seconds = self.env.config.max_steps * self.period
        self.physics_dt = self.env.sim.dt
        self.metrics: MetricsConfig = self.env.config.metrics
        #: held-out state indices of the episodes in turn (episode k: ``demos[k % len]``); None: the seeded choice
        self.demos: list[int] | None = None

    def episode(self, k: int) -> PolicyEpisode:
        opts = {"sigma": self.sigma, "eps": 0.0}
        if self.demos:
            opts["demo"] = self.demos[k % len(self.demos)]
        _, info = self.env.reset(seed=self.seed + EVAL_SEED_OFFSET + k, options=opts)
        state = self.env.initial_state.copy()
        return PolicyEpisode(k, str(info["start"]), state, float(self.env.rest_z), float(state[0]))
