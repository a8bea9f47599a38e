"""``hand-retarget train-policy`` and ``hand-retarget policy eval``: argument parsers (torch-free) and entry points.

The work is in :mod:`gail_policy.training` (imported when a command runs, so other ``hand-retarget`` commands
start without torch / stable-baselines3).
"""

from __future__ import annotations

import argparse

from gail_policy import ENV_ID
from gail_policy.train_config import BCConfig, CorrectiveConfig, GailConfig
from hand_retarget_ros.batch.flags import add_where_flags

DEFAULT_CHECKPOINT = "models/grasp_policy.pt"
BC_DEFAULTS = BCConfig()
CORRECTIVE_DEFAULTS = CorrectiveConfig()
GAIL_DEFAULTS = GailConfig()


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--demos", required=True, help="Minari dataset (its directory, or an id under MINARI_DATASETS_PATH)")
    p.add_argument(
        "--out", default=DEFAULT_CHECKPOINT, help=f"policy checkpoint to write (default {DEFAULT_CHECKPOINT})"
    )
    p.add_argument(
        "--corrective-reps",
        type=int,
        default=CORRECTIVE_DEFAULTS.reps,
        help=f"noisy replays per training demonstration whose states BC also learns, labelled with the action back "
        f"onto the demonstration (DART; 0 = BC on the demonstrations alone; default {CORRECTIVE_DEFAULTS.reps})",
    )
    p.add_argument(
        "--corrective-sigma",
        type=float,
        default=CORRECTIVE_DEFAULTS.sigma,
        help=f"initial-state noise of those replays (m / rad; default {CORRECTIVE_DEFAULTS.sigma})",
    )
    p.add_argument(
        "--corrective-noise",
        type=float,
        nargs=2,
        metavar=("BASE", "FINGERS"),
        default=(CORRECTIVE_DEFAULTS.base_noise, CORRECTIVE_DEFAULTS.finger_noise),
        help="std of the noise on their executed base / finger actions, in normalised action units "
        f"(default {CORRECTIVE_DEFAULTS.base_noise} {CORRECTIVE_DEFAULTS.finger_noise})",
    )
    p.add_argument("--bc-epochs", type=int, default=BC_DEFAULTS.epochs, help="BC epochs (the learning rate's cosine)")
    p.add_argument(
        "--bc-patience",
        type=int,
        default=BC_DEFAULTS.patience,
        help="> 0: stop BC after this many epochs without a better val loss and keep the best (default 0: keep the "
        "last epoch)",
    )
    p.add_argument("--bc-batch", type=int, default=BC_DEFAULTS.batch, help="BC batch size")
    p.add_argument("--bc-lr", type=float, default=BC_DEFAULTS.lr, help="BC Adam learning rate")
    p.add_argument("--gail-iters", type=int, default=GAIL_DEFAULTS.iterations, help="GAIL iterations (0 = BC only)")
    p.add_argument(
        "--select-every",
        type=int,
        default=GAIL_DEFAULTS.select_every,
        help="every N GAIL iterations, run the deterministic generator from the training starts and keep the best "
        f"(0 = keep the last; default {GAIL_DEFAULTS.select_every})",
    )
    p.add_argument(
        "--select-episodes",
        type=int,
        default=GAIL_DEFAULTS.select_episodes,
        help=f"episodes per sigma of each selection (default {GAIL_DEFAULTS.select_episodes})",
    )
    p.add_argument(
        "--select-sigmas",
        type=float,
        nargs="+",
        default=list(GAIL_DEFAULTS.select_sigmas),
        help="initial-state noise of the selection's episodes (default "
        + " ".join(map(str, GAIL_DEFAULTS.select_sigmas))
        + ")",
    )
    p.add_argument("--n-steps", type=int, default=GAIL_DEFAULTS.n_steps, help="TRPO steps per env per iteration")
    p.add_argument("--disc-steps", type=int, default=GAIL_DEFAULTS.disc_steps, help="discriminator updates/iteration")
    p.add_argument(
        "--disc-input",
        choices=["obs-action", "obs"],
        default="obs-action" if GAIL_DEFAULTS.disc_actions else "obs",
        help="what the discriminator judges: (observation, action) pairs (GAIL) or observations alone",
    )
    p.add_argument("--n-envs", type=int, default=GAIL_DEFAULTS.n_envs, help="parallel environments")
    p.add_argument(
        "--vec", choices=["dummy", "subproc"], default=GAIL_DEFAULTS.vec, help="VecEnv: in-process or one process each"
    )
    p.add_argument(
        "--eps",
        type=float,
        default=GAIL_DEFAULTS.eps,
        help="probability of a randomised instead of a demonstrated initial state (env reset option)",
    )
    p.add_argument("--sigma", type=float, default=GAIL_DEFAULTS.sigma, help="initial-state noise during training")
    p.add_argument("--env", default=ENV_ID, help=f"gymnasium id (default {ENV_ID})")
    p.add_argument("--max-episode-steps", type=int, default=None, help="episode length cap (default: the env's)")
    p.add_argument("--seed", type=int, default=0, help="seeds BC, the discriminator, TRPO and the environments")
    p.add_argument("--resume", action="store_true", help="continue from <out>.train.pt (skips BC) up to --gail-iters")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def add_eval_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", default=DEFAULT_CHECKPOINT, help=f"policy checkpoint (default {DEFAULT_CHECKPOINT})")
    p.add_argument("--bc", action="store_true", help="evaluate the checkpoint's BC network instead of its policy")
    p.add_argument("--episodes", type=int, default=20, help="episodes (default 20)")
    p.add_argument("--sigma", type=float, default=0.0, help="initial-state noise std (m / rad), the paper's σ")
    p.add_argument("--eps", type=float, default=0.0, help="probability of a randomised initial state (default 0)")
    p.add_argument("--seed", type=int, default=0, help="episode seeds are seed + 1000003 + k (apart from training's)")
    p.add_argument("--env", default=None, help="gymnasium id (default: the checkpoint's)")
    p.add_argument("--max-episode-steps", type=int, default=None, help="episode length cap (default: the env's)")
    p.add_argument("--video", default=None, metavar="OUT.mp4", help="render the episodes to this mp4 (MUJOCO_GL=egl)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on the last line")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    add_where_flags(
        p,
        workers_help="episodes at once on this machine: 1 (default) in this process; N > 1 on a local Ray instance "
        "of N CPUs (the same episodes and result as serial)",
        ray_help="run the episodes on an existing Ray cluster (IP:PORT, auto, ray://HOST:10001; docs/scale_out.md); "
        "the checkpoint must be readable at the same path on every node",
    )


def cmd_train_policy(a: argparse.Namespace) -> int:
    from gail_policy.training import train_policy  # torch, stable-baselines3: only when the command runs

    return train_policy(a)


def cmd_policy_eval(a: argparse.Namespace) -> int:
    from gail_policy.training import eval_policy  # torch, stable-baselines3: only when the command runs

    return eval_policy(a)
