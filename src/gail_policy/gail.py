"""GAIL (Ho & Ermon 2016) with the BC-initialised generator updated by TRPO from sb3-contrib.

Per iteration: one TRPO ``learn`` chunk of ``n_steps`` x ``n_envs`` transitions whose reward is the
discriminator's ``-log(1 - D(s, a))`` (:class:`DiscriminatorReward`, a VecEnv wrapper), then ``disc_steps``
discriminator updates on (expert batch, that chunk's transitions) with the logistic loss. Episodes start through
the environment's reset options (``eps``: probability of a randomised instead of a demonstrated initial state;
``sigma``: initial-state noise), injected into every reset including the VecEnv's automatic ones
(:class:`ResetOptions`). The discriminator is our own torch module (:mod:`gail_policy.networks`): the
``imitation`` package pins gymnasium 0.29 / stable-baselines3 2.2, so it cannot share this venv (1.4 / 2.9).

VecEnv: ``DummyVecEnv`` (default) beat ``SubprocVecEnv`` with n_envs=2 on the 2-core machine: one iteration of
2 x 512 steps with the paper's networks took 8.2 s vs 11.3 s on the grasp env (1.6 ms a step; TRPO's update
dominates and the second process only competes with it), 1.8 vs 2.2 s on Pendulum-v1 (2 x 256 steps).
"""

from __future__ import annotations

import functools
import math
import random
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import TRPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper
from torch import nn
from tqdm import tqdm

from gail_policy import ENV_ID
from gail_policy.episodes import rollout, success_of
from gail_policy.networks import Discriminator, ObsNorm, PolicyNet
from gail_policy.train_config import GailConfig


def make_env(
    env_id: str, options: dict[str, float], norm: ObsNorm | None, max_episode_steps: int | None, **kwargs: Any
) -> gym.Env:
    """One environment: reset options on every reset, observations standardised with ``norm``."""
    if env_id == ENV_ID and max_episode_steps is not None:  # its own episode end judges success (TimeLimit's not)
        kwargs, max_episode_steps = {**kwargs, "max_steps": max_episode_steps}, None
    env = gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
    env = ResetOptions(env, options)
    return Standardise(env, norm) if norm is not None else env


class ResetOptions(gym.Wrapper):
    """Merge fixed reset options (e.g. ``eps``, ``sigma``) into every ``reset``; explicit options win."""

    def __init__(self, env: gym.Env, options: dict[str, float]):
        super().__init__(env)
        self.options = dict(options)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.env.reset(seed=seed, options={**self.options, **(options or {})})


class Standardise(gym.ObservationWrapper):
    """``(obs - mean) / std`` with the demonstrations' statistics (the networks see standardised inputs)."""

    def __init__(self, env: gym.Env, norm: ObsNorm):
        super().__init__(env)
        self.norm = norm
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)

    def observation(self, obs: np.ndarray) -> np.ndarray:
        return self.norm.apply(obs)


class DiscriminatorReward(VecEnvWrapper):
    """Replace the environment reward by the discriminator's; keep the chunk's (obs, action) pairs and outcomes."""

    def __init__(self, venv: VecEnv, disc: Discriminator):
        super().__init__(venv)
        self.disc = disc
        self.last_obs: np.ndarray | None = None
        self.actions: np.ndarray | None = None
        self.clear()

    def clear(self) -> None:
        self.obs_buf: list[np.ndarray] = []
        self.act_buf: list[np.ndarray] = []
        self.successes: list[float] = []
        self.episodes = 0

    def reset(self) -> np.ndarray:
        self.last_obs = self.venv.reset()
        return self.last_obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float32)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, _task_reward, dones, infos = self.venv.step_wait()  # the task reward is for evaluation only
        assert self.last_obs is not None and self.actions is not None
        self.obs_buf.append(np.asarray(self.last_obs, np.float32))
        self.act_buf.append(self.actions)
        reward = self.disc.reward(self.last_obs, self.actions)
        for done, info in zip(dones, infos, strict=True):
            if done:
                self.episodes += 1
                s = success_of(info)
                if s is not None:
                    self.successes.append(s)
        self.last_obs = obs
        return obs, reward, dones, infos

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.obs_buf), np.concatenate(self.act_buf)


@dataclass
class GailHistory:
    disc_loss: list[float] = field(default_factory=list)
    disc_acc: list[float] = field(default_factory=list)
    disc_reward: list[float] = field(default_factory=list)  # mean -log(1 - D) of the chunk
    success: list[float] = field(default_factory=list)  # NaN: no finished episode with a success flag
    select_success: list[float] = field(default_factory=list)  # deterministic policy, training starts; NaN: not run
    episodes: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, list]:
        return {k: list(v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict[str, list]) -> GailHistory:
        return cls(**{k: list(d.get(k, [])) for k in cls().__dict__})


def make_vec(cfg: GailConfig, norm: ObsNorm, env_kwargs: dict[str, Any] | None = None) -> VecEnv:
    """``cfg.n_envs`` environments; ``env_kwargs`` go to ``gym.make`` (e.g. the grasp env's ``initial_states``)."""
    options = {"eps": cfg.eps, "sigma": cfg.sigma}
    kw = env_kwargs or {}
    fns = [
        functools.partial(make_env, cfg.env_id, options, norm, cfg.max_episode_steps, **kw) for _ in range(cfg.n_envs)
    ]
    venv = SubprocVecEnv(fns) if cfg.vec == "subproc" else DummyVecEnv(fns)
    venv.seed(cfg.seed)
    return venv


def make_trpo(cfg: GailConfig, venv: VecEnv) -> TRPO:
    kwargs = dict(
        net_arch=dict(pi=list(cfg.hidden), vf=list(cfg.vf_hidden)), activation_fn=nn.Tanh, log_std_init=cfg.log_std_init
    )
    model = TRPO(
        "MlpPolicy",
        venv,
        n_steps=cfg.n_steps,
        batch_size=min(cfg.trpo_batch, cfg.n_steps * cfg.n_envs),
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        target_kl=cfg.target_kl,
        n_critic_updates=cfg.n_critic_updates,
        policy_kwargs=kwargs,
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    # without a logger of its own, every learn() makes an empty /tmp/SB3-<date> folder for sb3's default one
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def actor_layers(model: TRPO) -> list[nn.Linear]:
    """The TRPO actor's linear layers in order (hidden layers of the policy MLP, then the action head)."""
    hidden = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    return [*hidden, model.policy.action_net]


def copy_policy_into_trpo(policy: PolicyNet, model: TRPO) -> None:
    """BC weights -> the TRPO Gaussian's mean network (same layout: Linear-tanh-Linear-tanh-Linear)."""
    src = [m for m in policy.net if isinstance(m, nn.Linear)]
    dst = actor_layers(model)
    if [tuple(m.weight.shape) for m in src] != [tuple(m.weight.shape) for m in dst]:
        raise ValueError("BC policy and TRPO actor have different layer shapes")
    with torch.no_grad():
        for s, d in zip(src, dst, strict=True):
            d.weight.copy_(s.weight)
            d.bias.copy_(s.bias)


def policy_from_trpo(model: TRPO, hidden: tuple[int, ...]) -> PolicyNet:
    obs_dim = model.observation_space.shape[0]
    act_dim = model.action_space.shape[0]
    net = PolicyNet(obs_dim, act_dim, hidden)
    with torch.no_grad():
        for d, s in zip([m for m in net.net if isinstance(m, nn.Linear)], actor_layers(model), strict=True):
            d.weight.copy_(s.weight)
            d.bias.copy_(s.bias)
    return net.eval()


def discriminator_step(
    disc: Discriminator,
    opt: torch.optim.Optimizer,
    expert: tuple[torch.Tensor, torch.Tensor],
    agent: tuple[torch.Tensor, torch.Tensor],
) -> tuple[float, float]:
    """One logistic-regression step (expert = 1, policy = 0); returns (loss, accuracy on the batch)."""
    le = disc(*expert)
    la = disc(*agent)
    bce = nn.functional.binary_cross_entropy_with_logits
    loss = bce(le, torch.ones_like(le)) + bce(la, torch.zeros_like(la))
    opt.zero_grad()
    loss.backward()
    opt.step()
    acc = 0.5 * (float((le > 0).float().mean()) + float((la < 0).float().mean()))
    return float(loss.detach()), acc


@dataclass
class GailRun:
    """Everything a GAIL run needs and produces; :meth:`state` / :meth:`load_state` make it resumable."""

    cfg: GailConfig
    norm: ObsNorm
    model: TRPO
    venv: DiscriminatorReward
    disc: Discriminator
    disc_opt: torch.optim.Optimizer
    expert_obs: torch.Tensor  # standardised
    expert_act: torch.Tensor
    history: GailHistory = field(default_factory=GailHistory)
    iteration: int = 0
    select_env: gym.Env | None = None  # the selection's environment (training starts, standardised observations)
    best_policy: dict[str, torch.Tensor] | None = None  # PolicyNet weights of the best selection so far
    best_score: float = -math.inf
    best_iteration: int = 0

    @classmethod
    def create(
        cls,
        cfg: GailConfig,
        norm: ObsNorm,
        expert_obs: np.ndarray,
        expert_act: np.ndarray,
        bc: PolicyNet | None,
        env_kwargs: dict[str, Any] | None = None,
    ) -> GailRun:
        torch.manual_seed(cfg.seed)
        disc = Discriminator(expert_obs.shape[1], expert_act.shape[1] if cfg.disc_actions else 0, cfg.hidden)
        venv = DiscriminatorReward(make_vec(cfg, norm, env_kwargs), disc)
        model = make_trpo(cfg, venv)
        if bc is not None:
            copy_policy_into_trpo(bc, model)
        opt = torch.optim.Adam(disc.parameters(), lr=cfg.disc_lr)
        xo = torch.as_tensor(norm.apply(expert_obs))
        xa = torch.as_tensor(np.asarray(expert_act, np.float32))
        select = None
        if cfg.select_every > 0 and cfg.env_id == ENV_ID:  # the selection needs the grasp env's success flag
            select = make_env(cfg.env_id, {"eps": 0.0}, norm, cfg.max_episode_steps, **(env_kwargs or {}))
        return cls(cfg, norm, model, venv, disc, opt, xo, xa, select_env=select)

    def step(self) -> None:
        """One GAIL iteration: a TRPO chunk on the discriminator's reward, then ``disc_steps`` D updates."""
        t0 = time.perf_counter()
        cfg = self.cfg
        self.venv.clear()
        chunk = cfg.n_steps * cfg.n_envs
        self.model.learn(total_timesteps=chunk, reset_num_timesteps=self.model.num_timesteps == 0)
        obs, act = self.venv.transitions()
        rew = float(self.disc.reward(obs, act).mean())
        gen = torch.Generator().manual_seed(cfg.seed * 100_003 + self.iteration)
        ao, aa = torch.as_tensor(obs), torch.as_tensor(act)
        losses, accs = [], []
        for _ in range(cfg.disc_steps):
            ie = torch.randint(len(self.expert_obs), (cfg.disc_batch,), generator=gen)
            ia = torch.randint(len(ao), (cfg.disc_batch,), generator=gen)
            loss, acc = discriminator_step(
                self.disc, self.disc_opt, (self.expert_obs[ie], self.expert_act[ie]), (ao[ia], aa[ia])
            )
            losses.append(loss)
            accs.append(acc)
        h = self.history
        h.disc_loss.append(float(np.mean(losses)) if losses else math.nan)
        h.disc_acc.append(float(np.mean(accs)) if accs else math.nan)
        h.disc_reward.append(rew)
        h.success.append(float(np.mean(self.venv.successes)) if self.venv.successes else math.nan)
        h.episodes.append(self.venv.episodes)
        h.seconds.append(time.perf_counter() - t0)
        self.iteration += 1

    def train(self, iterations: int, progress: bool = False) -> GailHistory:
        """Run until ``iterations`` in total (a resumed run continues from :attr:`iteration`)."""
        bar = tqdm(total=iterations, initial=self.iteration, desc="GAIL", unit="iter", disable=not progress)
        while self.iteration < iterations:
            self.step()
            h = self.history
            select = self.select_env is not None and self.iteration % self.cfg.select_every == 0
            h.select_success.append(self.select() if select else math.nan)
            bar.update(1)
            best = f"{self.best_score:.2f}"
            bar.set_postfix(d_acc=f"{h.disc_acc[-1]:.2f}", success=f"{h.success[-1]:.2f}", best=best)
        bar.close()
        return self.history

    def select(self) -> float:
        """Mean success of the deterministic generator from the training starts (``select_episodes`` per sigma);
        keeps its weights if it beats the best so far."""
        cfg, env, net = self.cfg, self.select_env, self.last_policy()
        assert env is not None

        @torch.no_grad()
        def act(obs: np.ndarray) -> np.ndarray:
            return net(torch.as_tensor(obs[None], dtype=torch.float32))[0].numpy()

        wins = []
        for j, sigma in enumerate(cfg.select_sigmas):
            for k in range(cfg.select_episodes):
                seed = cfg.seed * 1_000_003 + 7_919 * (j + 1) + k
                wins.append(float(bool(rollout(env, act, seed, {"sigma": sigma}).success)))
        score = float(np.mean(wins)) if wins else math.nan
        if score > self.best_score:
            self.best_score, self.best_iteration = score, self.iteration
            self.best_policy = {k: t.clone() for k, t in net.state_dict().items()}
        return score

    def last_policy(self) -> PolicyNet:
        """The generator as it is now."""
        return policy_from_trpo(self.model, self.cfg.hidden)

    def policy(self) -> PolicyNet:
        """The run's result: the best selected generator, or the last one when nothing was selected."""
        net = self.last_policy()
        if self.best_policy is not None:
            net.load_state_dict(self.best_policy)
        return net

    def state(self) -> dict[str, Any]:
        """Tensors and plain values only (loadable with ``torch.load(weights_only=True)``).

        Besides the networks and optimisers: the environments' unfinished episodes (``GraspEnv.snapshot``), the
        observations TRPO continues from, and the torch, numpy and Python generators (TRPO's minibatches are
        numpy permutations), so that a resumed run repeats an uninterrupted one exactly."""
        np_state = np.random.get_state()
        st = {
            "iteration": self.iteration,
            "num_timesteps": int(self.model.num_timesteps),
            "trpo_policy": self.model.policy.state_dict(),
            "trpo_value_optimizer": self.model.policy.optimizer.state_dict(),
            "discriminator": self.disc.state_dict(),
            "disc_optimizer": self.disc_opt.state_dict(),
            "history": self.history.as_dict(),
            "best_score": self.best_score,
            "best_iteration": self.best_iteration,
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": {"keys": torch.as_tensor(np_state[1].astype(np.int64)), "rest": list(np_state[2:])},
            "python_rng": torch.tensor(random.getstate()[1], dtype=torch.int64),
        }
        if self.best_policy is not None:
            st["best_policy"] = self.best_policy
        if self.model._last_obs is not None:  # episodes under way (none before the first iteration)
            st["envs"] = [_tensors(s) for s in self.venv.env_method("snapshot")]
            st["last_obs"] = torch.as_tensor(self.model._last_obs)
            st["last_episode_starts"] = torch.as_tensor(self.model._last_episode_starts)
        return st

    def load_state(self, st: dict[str, Any]) -> None:
        self.iteration = int(st["iteration"])
        self.model.num_timesteps = int(st["num_timesteps"])
        self.model.policy.load_state_dict(st["trpo_policy"])
        self.model.policy.optimizer.load_state_dict(st["trpo_value_optimizer"])
        self.disc.load_state_dict(st["discriminator"])
        self.disc_opt.load_state_dict(st["disc_optimizer"])
        self.history = GailHistory.from_dict(st["history"])
        self.best_score = float(st.get("best_score", -math.inf))
        self.best_iteration = int(st.get("best_iteration", 0))
        self.best_policy = st.get("best_policy")
        torch.set_rng_state(st["torch_rng"])
        if "envs" in st:  # (a state without them, or saved before any iteration: the environments start afresh)
            if len(st["envs"]) != self.cfg.n_envs:
                raise ValueError(f"GAIL state of {len(st['envs'])} environments, this run has {self.cfg.n_envs}")
            self.venv.reset()  # uses up the seeds make_vec set, which the saved run spent at its first reset
            for i, snap in enumerate(st["envs"]):
                self.venv.env_method("restore", _arrays(snap), indices=[i])
            self.model._last_obs = self.venv.last_obs = st["last_obs"].numpy().copy()
            self.model._last_episode_starts = st["last_episode_starts"].numpy().copy()
        if "numpy_rng" in st:
            rest = st["numpy_rng"]["rest"]
            np.random.set_state(("MT19937", st["numpy_rng"]["keys"].numpy().astype(np.uint32), *rest))
            random.setstate((3, tuple(int(x) for x in st["python_rng"].tolist()), None))

    def close(self) -> None:
        self.venv.close()
        if self.select_env is not None:
            self.select_env.close()


def _tensors(snap: dict[str, Any]) -> dict[str, Any]:
    """An environment snapshot with its numpy arrays as tensors (``torch.load(weights_only=True)`` reads those)."""
    return {k: torch.as_tensor(v) if isinstance(v, np.ndarray) else v for k, v in snap.items()}


def _arrays(snap: dict[str, Any]) -> dict[str, Any]:
    return {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in snap.items()}
