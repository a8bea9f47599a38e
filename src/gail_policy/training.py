"""Training and evaluation behind ``hand-retarget train-policy`` / ``policy eval`` (:mod:`gail_policy.cli_policy`).

Training writes ``--out`` (the shipped policy, :mod:`gail_policy.checkpoint`), ``<out>.train.pt`` (the resumable
state: TRPO, discriminator, optimisers, BC weights, histories, the environments' unfinished episodes and the random
generators, so that ``--resume`` continues exactly where an uninterrupted run would be), ``<out>.json`` (command,
dataset hash, stage times, results) and the curves ``<out stem>_bc.csv|png`` and ``<out stem>_gail.csv|png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from gail_policy import ENV_ID
from gail_policy.bc import split_episodes, train_bc, write_bc_curves
from gail_policy.checkpoint import (
    CheckpointError,
    PolicyMeta,
    load_policy,
    read_checkpoint,
    save_policy,
    torch_load_error,
    train_state_path,
    versions,
)
from gail_policy.corrective import corrective_transitions
from gail_policy.curves import plot_png, write_csv
from gail_policy.demo_data import load_transitions
from gail_policy.env import GraspEnv
from gail_policy.episodes import Rollout
from gail_policy.evaluate import EvalResult, eval_episodes, evaluate, summarize
from gail_policy.gail import GailHistory, GailRun, make_env
from gail_policy.networks import ObsNorm, PolicyNet
from gail_policy.train_config import BCConfig, CorrectiveConfig, GailConfig
from hand_retarget_ros.batch.runner import RunConfig, map_tasks


def env_meta(env_id: str, max_episode_steps: int | None, env_kwargs: dict) -> tuple[int, int, str, str]:
    """(obs_dim, act_dim, hand YAML, global-action convention) of the environment (the last two: grasp env only)."""
    env = make_env(env_id, {}, None, max_episode_steps, **env_kwargs)
    try:
        cfg = getattr(env.unwrapped, "config", None)  # GraspEnvConfig
        return (
            int(env.observation_space.shape[0]),
            int(env.action_space.shape[0]),
            str(getattr(cfg, "hand", "")),
            str(getattr(cfg, "global_action", "")),
        )
    finally:
        env.close()


def gail_curves(h: GailHistory, stem: Path) -> tuple[Path, Path]:
    it = list(range(1, len(h.disc_acc) + 1))
    cols = ["disc_loss", "disc_acc", "disc_reward", "success", "select_success", "episodes", "seconds"]
    padded = {c: list(getattr(h, c)) + [math.nan] * (len(it) - len(getattr(h, c))) for c in cols}  # older states
    rows = [[i, *(padded[c][i - 1] for c in cols)] for i in it]
    csv_path = write_csv(stem.with_name(stem.name + "_gail.csv"), ["iteration", *cols], rows)
    png = plot_png(
        stem.with_name(stem.name + "_gail.png"),
        "GAIL iteration",
        it,
        {
            "D accuracy": h.disc_acc,
            "D loss": h.disc_loss,
            "success (train)": h.success,
            "success (selection)": padded["select_success"],
        },
        "GAIL (TRPO generator)",
    )
    return csv_path, png


def finite(x: float) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else x


def corrective_data(a: argparse.Namespace, demos, bc_cfg: BCConfig, cfg: CorrectiveConfig):
    """Noisy replays of BC's training demonstrations with corrective labels (the validation ones stay clean)."""
    train_m, _ = split_episodes(demos.episode, bc_cfg.val_fraction, bc_cfg.seed)
    ids = np.unique(demos.episode[train_m])
    kwargs = dict(demos.env_kwargs)
    if a.max_episode_steps is not None:
        kwargs["max_steps"] = a.max_episode_steps
    env = GraspEnv(**kwargs)
    try:
        actions = [demos.act[demos.episode == e] for e in ids]
        return corrective_transitions(env, demos.initial_states[ids], actions, ids, cfg, progress=not a.no_progress)
    finally:
        env.close()


def train_policy(a: argparse.Namespace) -> int:
    torch.set_num_threads(a.threads)
    words = getattr(a, "command_line", None)
    command = "hand-retarget " + shlex.join(words) if words else shlex.join(sys.argv)
    out = Path(a.out)
    stem = out.with_suffix("")
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    demos = load_transitions(a.demos)
    times["load_demos_s"] = time.perf_counter() - t0
    obs_dim, act_dim, hand, convention = env_meta(a.env, a.max_episode_steps, demos.env_kwargs)
    if demos.obs.shape[1] != obs_dim or demos.act.shape[1] != act_dim:
        raise ValueError(
            f"{a.demos}: observations/actions of size {demos.obs.shape[1]}/{demos.act.shape[1]}, "
            f"environment {a.env}: {obs_dim}/{act_dim}"
        )
    bc_cfg = BCConfig(epochs=a.bc_epochs, batch=a.bc_batch, lr=a.bc_lr, patience=a.bc_patience, seed=a.seed)
    corr_cfg = CorrectiveConfig(a.corrective_reps, a.corrective_sigma, *a.corrective_noise, seed=a.seed)
    gail_cfg = GailConfig(
        env_id=a.env,
        iterations=a.gail_iters,
        n_envs=a.n_envs,
        vec=a.vec,
        n_steps=a.n_steps,
        disc_steps=a.disc_steps,
        disc_actions=a.disc_input == "obs-action",
        eps=a.eps,
        sigma=a.sigma,
        max_episode_steps=a.max_episode_steps,
        seed=a.seed,
        select_every=a.select_every,
        select_episodes=a.select_episodes,
        select_sigmas=tuple(a.select_sigmas),
    )
    state_path = train_state_path(out)
    resumed = a.resume and state_path.is_file()
    if a.resume and not resumed:
        print(f"train-policy: no {state_path} to resume from; starting afresh", file=sys.stderr)
    bc_summary: dict = {}
    if resumed:
        try:
            st = torch.load(state_path, map_location="cpu", weights_only=True)
            norm = ObsNorm(np.asarray(st["obs_mean"], np.float32), np.asarray(st["obs_std"], np.float32))
            bc_net = PolicyNet(obs_dim, act_dim, bc_cfg.hidden)
            bc_net.load_state_dict(st["bc_policy"])
            bc_summary = dict(st["bc_summary"])
        except Exception as e:  # noqa: BLE001 - a corrupt or foreign file: torch's unpickler raises anything
            raise CheckpointError(
                f"training state {state_path}: not a resumable state ({torch_load_error(e)}); "
                "delete it or train without --resume"
            ) from None
    else:
        st = None
        obs, act, episode = demos.obs, demos.act, demos.episode
        corrective = None
        if corr_cfg.reps > 0 and (a.env != ENV_ID or demos.initial_states is None):
            why = f"they need {ENV_ID} and the demos' initial states"
            print(f"train-policy: no corrective replays ({why})", file=sys.stderr)
        elif corr_cfg.reps > 0:
            corrective = corrective_data(a, demos, bc_cfg, corr_cfg)
            times["corrective_s"] = corrective.seconds
            obs = np.concatenate([obs, corrective.obs])
            act = np.concatenate([act, corrective.act])
            episode = np.concatenate([episode, corrective.episode])
        res = train_bc(obs, act, episode, bc_cfg, progress=not a.no_progress)
        times["bc_s"] = res.seconds
        norm, bc_net = res.norm, res.policy
        bc_csv, bc_png = write_bc_curves(res, stem)
        bc_summary = {
            "epochs_run": len(res.train_loss),
            "best_epoch": res.best_epoch,
            "best_val_mse": min(res.val_loss),
            "first_train_mse": res.train_loss[0],
            "last_train_mse": res.train_loss[-1],
            "train_episodes": res.train_episodes,
            "val_episodes": res.val_episodes,
            "transitions": int(len(obs)),
            "corrective": None
            if corrective is None
            else {
                **dataclasses.asdict(corr_cfg),
                "transitions": int(len(corrective.obs)),
                "replays": corrective.replays,
                "replays_successful": corrective.successes,
            },
            "csv": str(bc_csv),
            "png": str(bc_png),
        }
    meta = PolicyMeta(obs_dim, act_dim, bc_cfg.hidden, hand, convention, a.env, "bc", versions(), demos.env_kwargs)
    # GAIL's expert data and start states: BC's training episodes; the validation ones are held out for eval
    train_m, _ = split_episodes(demos.episode, bc_cfg.val_fraction, bc_cfg.seed)
    train_eps = np.unique(demos.episode[train_m])
    held_eps = np.setdiff1d(np.unique(demos.episode), train_eps)
    env_kwargs = dict(demos.env_kwargs)
    held = None
    if demos.initial_states is not None:
        env_kwargs["initial_states"] = demos.initial_states[train_eps]
        held = demos.initial_states[held_eps]
    policy, history, gail_files, selection = bc_net, GailHistory(), {}, {}
    if a.gail_iters > 0:
        t1 = time.perf_counter()
        run = GailRun.create(gail_cfg, norm, demos.obs[train_m], demos.act[train_m], bc_net, env_kwargs)
        try:
            if st is not None and "gail" in st:
                run.load_state(st["gail"])
            history = run.train(a.gail_iters, progress=not a.no_progress)
            policy = run.policy()
            best = run.best_score if math.isfinite(run.best_score) else None
            selection = {"best_iteration": run.best_iteration, "best_score": best}
            gail_state = run.state()
        finally:
            run.close()
        times["gail_s"] = time.perf_counter() - t1
        meta = dataclasses.replace(meta, stage="bc+gail")
        c, p = gail_curves(history, stem)
        gail_files = {"csv": str(c), "png": str(p)}
    else:
        gail_state = None
    save_policy(out, meta, norm, policy, bc_net, held)
    state = {
        "obs_mean": torch.as_tensor(norm.mean),
        "obs_std": torch.as_tensor(norm.std),
        "bc_policy": bc_net.state_dict(),
        "bc_summary": bc_summary,
    }
    if gail_state is not None:
        state["gail"] = gail_state
    torch.save(state, state_path)
    times["total_s"] = time.perf_counter() - t0
    report = {
        "command": command,
        "resumed": resumed,
        "dataset": {
            "source": demos.source,
            "sha256": demos.sha256,
            "episodes": demos.episodes,
            "transitions": int(len(demos.obs)),
            "heldout_episodes": [int(e) for e in held_eps],
        },
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "hand": hand,
        "action_convention": convention,
        "bc_config": dataclasses.asdict(bc_cfg),
        "corrective_config": dataclasses.asdict(corr_cfg),
        "gail_config": dataclasses.asdict(gail_cfg),
        "times": times,
        "bc": bc_summary,
        "gail": {
            "iterations": len(history.disc_acc),
            "final_disc_acc": finite(history.disc_acc[-1]) if history.disc_acc else None,
            "final_train_success": finite(history.success[-1]) if history.success else None,
            "selected": selection,
            **gail_files,
        },
        "checkpoint": str(out),
        "checkpoint_bytes": out.stat().st_size,
        "train_state": str(state_path),
        "versions": meta.versions,
    }
    json_path = out.with_suffix(".json")
    json_path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"train-policy: wrote {out} ({meta.stage}), {json_path}; times {json.dumps(times)}")
    return 0


@dataclasses.dataclass(frozen=True)
class EvalTask:
    """A slice of a `policy eval` (episodes ``first .. first + count - 1``) for one worker: it loads the checkpoint
    itself (a path on shared storage or on the same machine)."""

    checkpoint: str
    which: str
    env_id: str
    max_episode_steps: int | None
    first: int
    count: int
    total: int
    sigma: float
    eps: float
    seed: int
    threads: int


def run_eval_task(t: EvalTask) -> list[Rollout]:
    """The rollouts of one :class:`EvalTask` (what the serial evaluation gives for those episodes)."""
    torch.set_num_threads(t.threads)
    kwargs = dict(read_checkpoint(t.checkpoint).get("env_kwargs", {}))
    obs_dim, act_dim, _, _ = env_meta(t.env_id, t.max_episode_steps, kwargs)
    pol = load_policy(t.checkpoint, obs_dim, act_dim, which=t.which)
    ks = range(t.first, t.first + t.count)
    return eval_episodes(pol, t.env_id, ks, t.sigma, t.eps, t.seed, t.max_episode_steps, total=t.total)


def eval_task_failed(t: EvalTask, message: str) -> str:
    return f"episodes {t.first + 1}..{t.first + t.count}: {message}"


def eval_parallel(a: argparse.Namespace, env_id: str, which: str, cfg: RunConfig) -> EvalResult:
    """`policy eval --workers N` / `--ray ADDRESS`: the episodes in contiguous slices (up to 4 per CPU asked for; on
    a cluster one episode each), one task each; the rollouts put back in episode order give the serial evaluation's
    result."""
    if a.video:
        raise ValueError("--video renders the episodes in one process: leave out --workers / --ray")
    parts = a.episodes if cfg.address is not None else min(a.episodes, 4 * a.workers)  # a cluster: one each
    slices = np.array_split(np.arange(a.episodes), parts)
    tasks = [
        EvalTask(str(Path(a.checkpoint).absolute()), which, env_id, a.max_episode_steps, int(s[0]), len(s),
                 a.episodes, a.sigma, a.eps, a.seed, a.threads)
        for s in slices if len(s)
    ]  # fmt: skip
    done = dict(map_tasks(run_eval_task, tasks, cfg, eval_task_failed, desc="policy eval"))
    bad = [v for v in done.values() if isinstance(v, str)]
    if bad:
        raise ValueError(f"policy eval failed in Ray: {bad[0]}")
    rolls = [r for i in range(len(tasks)) for r in done[i]]
    return summarize(rolls, a.sigma, a.eps, a.seed)


def eval_policy(a: argparse.Namespace) -> int:
    torch.set_num_threads(a.threads)
    env_id = a.env or str(read_checkpoint(a.checkpoint).get("env_id") or ENV_ID)
    kwargs = dict(read_checkpoint(a.checkpoint).get("env_kwargs", {}))
    obs_dim, act_dim, _, _ = env_meta(env_id, a.max_episode_steps, kwargs)
    which = "bc_policy" if a.bc else "policy"
    pol = load_policy(a.checkpoint, obs_dim, act_dim, which=which)
    cfg = RunConfig(workers=a.workers, address=a.ray, max_retries=a.max_retries, progress=False)
    if cfg.uses_ray:
        r = eval_parallel(a, env_id, which, cfg)
    else:
        r = evaluate(pol, env_id, a.episodes, a.sigma, a.eps, a.seed, a.max_episode_steps, a.video)
    print(
        f"policy eval: {pol.meta.stage} policy {a.checkpoint} on {env_id}: success {r.success_rate:.3f} over "
        f"{r.episodes} episodes (σ={r.sigma:g}, ε={r.eps:g}), mean lift {r.mean_lift:.4f} m, "
        f"mean return {r.mean_return:.3f}"
    )
    if a.json:
        d = {k: finite(v) if isinstance(v, float) else v for k, v in dataclasses.asdict(r).items()}
        d.update(checkpoint=str(a.checkpoint), stage=pol.meta.stage, env_id=env_id, video=a.video)
        print(json.dumps(d))
    return 0
