"""Policy and discriminator networks of the GAIL agent (paper: 2 hidden layers of 1024 and 512 units, tanh).

Observations are standardised with the demonstration dataset's per-slot mean and standard deviation
(:class:`ObsNorm`); the statistics travel with the checkpoint, so a policy is used on raw observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from gail_policy.train_config import HIDDEN

STD_FLOOR = 1e-3  # slots that are (nearly) constant in the demonstrations are divided by this, not by ~0


@dataclass(frozen=True)
class ObsNorm:
    """Per-slot standardisation ``(obs - mean) / std`` from the demonstrations."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, obs: np.ndarray) -> ObsNorm:
        obs = np.asarray(obs, dtype=np.float64)
        return cls(obs.mean(axis=0).astype(np.float32), np.maximum(obs.std(axis=0), STD_FLOOR).astype(np.float32))

    @classmethod
    def identity(cls, dim: int) -> ObsNorm:
        return cls(np.zeros(dim, np.float32), np.ones(dim, np.float32))

    def apply(self, obs: np.ndarray) -> np.ndarray:
        return ((np.asarray(obs, dtype=np.float32) - self.mean) / self.std).astype(np.float32)


def mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...] = HIDDEN) -> nn.Sequential:
    """Linear-tanh stack with a linear output: the layout of sb3's ``MlpPolicy`` actor with ``nn.Tanh``."""
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), nn.Tanh()]
        last = h
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class PolicyNet(nn.Module):
    """Deterministic generator: normalised observation -> mean action (the TRPO Gaussian's mean)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = HIDDEN):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.net = mlp(obs_dim, act_dim, self.hidden)

    def forward(self, obs_normed: torch.Tensor) -> torch.Tensor:
        return self.net(obs_normed)


class Discriminator(nn.Module):
    """D(s, a): logit of the probability that a (normalised observation, action) pair is the expert's; with
    ``act_dim`` 0, D(s) on the observation alone (the action passed in is ignored).

    The generator's reward is ``-log(1 - D) = softplus(logit)`` (:meth:`reward`). A torch module of our own: the
    ``imitation`` package's GAIL pins gymnasium 0.29 / stable-baselines3 2.2 and cannot share this venv (1.4 / 2.9).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = HIDDEN):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.net = mlp(obs_dim + act_dim, 1, self.hidden)

    def forward(self, obs_normed: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        x = obs_normed if self.act_dim == 0 else torch.cat([obs_normed, act], dim=-1)
        return self.net(x).squeeze(-1)

    @torch.no_grad()
    def reward(self, obs_normed: np.ndarray, act: np.ndarray) -> np.ndarray:
        logit = self(torch.as_tensor(obs_normed, dtype=torch.float32), torch.as_tensor(act, dtype=torch.float32))
        return nn.functional.softplus(logit).numpy().astype(np.float32)
