"""Behavioural cloning of the generator on the demonstrations (the paper pre-trains GAIL's generator this way).

Loss: mean squared error between the policy's mean action and the demonstrated action on standardised
observations; Adam with the learning rate cosine-annealed to 0 over the epochs. Train/validation split by whole
episodes (consecutive frames of one episode are nearly identical, so a per-frame split would validate on the
training set). With ``patience`` > 0, early stopping keeps the weights of the best validation epoch; by default
the last epoch's are kept (docs/imitation.md: the validation loss of these noisy labels flattens within a few
epochs and picks an under-trained policy). Deterministic for a seed (one torch thread, seeded initialisation and
batch order).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from gail_policy.curves import plot_png, write_csv
from gail_policy.networks import ObsNorm, PolicyNet
from gail_policy.train_config import BCConfig


@dataclass
class BCResult:
    policy: PolicyNet
    norm: ObsNorm
    train_loss: list[float] = field(default_factory=list)  # per epoch
    val_loss: list[float] = field(default_factory=list)  # per epoch
    best_epoch: int = 0
    train_episodes: int = 0
    val_episodes: int = 0
    seconds: float = 0.0


def split_episodes(episode: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (train, val) over transitions, whole episodes on one side."""
    ids = np.unique(episode)
    rng = np.random.default_rng(seed)
    rng.shuffle(ids)
    n_val = int(round(val_fraction * len(ids)))
    n_val = min(max(n_val, 1 if len(ids) >= 2 else 0), len(ids) - 1)
    val_ids = ids[:n_val]
    val = np.isin(episode, val_ids)
    return ~val, val


def train_bc(
    obs: np.ndarray, act: np.ndarray, episode: np.ndarray, cfg: BCConfig | None = None, progress: bool = False
) -> BCResult:
    cfg = cfg or BCConfig()
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    train_m, val_m = split_episodes(episode, cfg.val_fraction, cfg.seed)
    norm = ObsNorm.fit(obs[train_m])
    x = torch.as_tensor(norm.apply(obs))
    y = torch.as_tensor(np.asarray(act, dtype=np.float32))
    xt, yt, xv, yv = x[train_m], y[train_m], x[val_m], y[val_m]
    policy = PolicyNet(obs.shape[1], act.shape[1], cfg.hidden)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(1, cfg.epochs * -(-len(xt) // cfg.batch)))
    gen = torch.Generator().manual_seed(cfg.seed)
    res = BCResult(
        policy, norm, train_episodes=len(np.unique(episode[train_m])), val_episodes=len(np.unique(episode[val_m]))
    )
    best, best_state, stale = float("inf"), None, 0
    bar = tqdm(range(cfg.epochs), desc="BC", unit="epoch", disable=not progress)
    for epoch in bar:
        policy.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), cfg.batch):
            idx = perm[i : i + cfg.batch]
            loss = torch.nn.functional.mse_loss(policy(xt[idx]), yt[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        res.train_loss.append(total / len(xt))
        policy.eval()
        with torch.no_grad():
            v = float(torch.nn.functional.mse_loss(policy(xv), yv)) if len(xv) else res.train_loss[-1]
        res.val_loss.append(v)
        bar.set_postfix(train=f"{res.train_loss[-1]:.4f}", val=f"{v:.4f}")
        if cfg.patience <= 0:
            res.best_epoch = epoch
        elif v < best - 1e-7:
            best, stale, res.best_epoch = v, 0, epoch
            best_state = {k: t.clone() for k, t in policy.state_dict().items()}
        else:
            stale += 1
            if stale >= cfg.patience:
                break
    if best_state is not None:
        policy.load_state_dict(best_state)
    policy.eval()
    res.seconds = time.perf_counter() - t0
    return res


def write_bc_curves(res: BCResult, stem: str | Path) -> tuple[Path, Path]:
    """``<stem>_bc.csv`` (epoch, train_loss, val_loss) and ``<stem>_bc.png``."""
    stem = Path(stem)
    epochs = list(range(len(res.train_loss)))
    csv_path = write_csv(
        stem.with_name(stem.name + "_bc.csv"),
        ["epoch", "train_loss", "val_loss"],
        list(zip(epochs, res.train_loss, res.val_loss, strict=True)),
    )
    png = plot_png(
        stem.with_name(stem.name + "_bc.png"),
        "epoch",
        epochs,
        {"train MSE": res.train_loss, "val MSE": res.val_loss},
        f"behavioural cloning (weights of epoch {res.best_epoch})",
    )
    return csv_path, png
