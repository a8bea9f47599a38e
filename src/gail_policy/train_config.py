"""Training configurations of the grasp policy (torch-free, so the CLI builds its parser without importing torch)."""

from __future__ import annotations

from dataclasses import dataclass

from gail_policy import ENV_ID

HIDDEN = (1024, 512)  # the paper's generator and discriminator widths


@dataclass(frozen=True)
class BCConfig:
    epochs: int = 20
    batch: int = 256
    lr: float = 1e-3  # cosine-annealed to 0 over ``epochs``
    weight_decay: float = 0.0
    val_fraction: float = 0.15  # of the episodes (at least one episode each side when there are >= 2)
    patience: int = 0  # > 0: stop after this many epochs without a better validation loss and keep the best
    seed: int = 0
    hidden: tuple[int, ...] = HIDDEN


@dataclass(frozen=True)
class CorrectiveConfig:
    """Noise-injected replays of the demonstrations with corrective labels (:mod:`gail_policy.corrective`)."""

    reps: int = 3  # noisy replays per training demonstration (0: BC on the demonstrations alone)
    sigma: float = 0.01  # initial-state noise of each replay (as GraspEnv's sigma)
    base_noise: float = 0.1  # std of the noise on the executed base actions (normalised units; 0.1 = 4 mm a step)
    finger_noise: float = 0.05  # std of the noise on the executed finger actions (normalised units)
    seed: int = 0


@dataclass(frozen=True)
class GailConfig:
    env_id: str = ENV_ID
    iterations: int = 300  # the paper's GAIL iterations
    n_envs: int = 2
    vec: str = "dummy"  # "dummy" or "subproc": measured in gail_policy.gail's docstring
    n_steps: int = 512  # per env per iteration
    disc_steps: int = 5
    disc_actions: bool = True  # D(s, a) (Ho & Ermon); False: D(s) on the observation alone
    disc_batch: int = 256
    disc_lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    target_kl: float = 0.002  # TRPO's trust region (docs/imitation.md: 0.01 undoes BC within 10 iterations)
    trpo_batch: int = 128
    n_critic_updates: int = 10
    log_std_init: float = -3.0  # exploration noise of the BC-initialised Gaussian (std ~0.05 of the [-1, 1] range)
    vf_hidden: tuple[int, ...] = (256, 256)
    hidden: tuple[int, ...] = HIDDEN
    eps: float = 0.1
    sigma: float = 0.0
    max_episode_steps: int | None = None
    seed: int = 0
    # generator selection: every ``select_every`` iterations (0: never; the last one is kept) the deterministic
    # policy runs ``select_episodes`` episodes per sigma of ``select_sigmas`` from the training starts, and the
    # best-scoring one (mean success; the earliest on ties) is the run's result
    select_every: int = 5
    select_episodes: int = 20
    select_sigmas: tuple[float, ...] = (0.0, 0.02)
