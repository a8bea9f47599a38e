"""BC + GAIL training, the policy checkpoint and `policy eval` (issue 11), on tiny configurations.

GAIL, the CLI and `policy eval` run on the grasp environment (``HandRetarget/Grasp-v0``, 4-step episodes) with the
session's one-demonstration dataset (conftest ``grasp_demo``); the BC-loss and checkpoint tests use arrays.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gail_policy import ENV_ID
from gail_policy.bc import train_bc
from gail_policy.checkpoint import CheckpointError, PolicyMeta, load_policy, save_policy
from gail_policy.demo_data import load_transitions
from gail_policy.gail import GailRun, copy_policy_into_trpo, make_trpo, make_vec
from gail_policy.networks import ObsNorm, PolicyNet
from gail_policy.train_config import BCConfig, GailConfig
from hand_retarget_ros.cli import main

STEPS = 4  # episode length of the tiny GAIL / eval runs (the grasp env's own episode end)
SMALL = (32, 16)  # hidden widths for the quick tests (the CLI and checkpoint test use the paper's)
OBS, ACT = 63, 29  # MPL: the authors' 63-value state (GraspEnv's default), 29 actuators
DEMO_OBS = 46  # `demos build`'s default state for MPL: 29 joint angles (base included), no velocities, 12 + 5


def array_episodes(episodes: int = 6, steps: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(obs, act, episode) of a smooth expert ``act = tanh(obs @ W)`` on random walks."""
    rng = np.random.default_rng(0)
    w = rng.normal(0, 0.5, (3, 1))
    obs = np.cumsum(rng.normal(0, 0.3, (episodes, steps, 3)), axis=1).reshape(-1, 3).astype(np.float32)
    return obs, np.tanh(obs @ w).astype(np.float32), np.repeat(np.arange(episodes), steps)


@pytest.fixture(scope="module")
def two_episodes(grasp_demo, tmp_path_factory):
    """The session's demonstration built twice into one dataset: one episode to train on, one held out."""
    out = tmp_path_factory.mktemp("two") / "dataset"
    assert main(["demos", "build", str(grasp_demo.bag), str(grasp_demo.bag), "--out", str(out)]) == 0
    return out


def test_bc_loss_decreases_and_is_deterministic():
    obs, act, episode = array_episodes()
    cfg = BCConfig(epochs=30, batch=32, patience=30, seed=3, hidden=SMALL)
    r = train_bc(obs, act, episode, cfg)
    assert r.train_episodes == 5 and r.val_episodes == 1  # split by whole episodes
    assert r.train_loss[-1] < 0.5 * r.train_loss[0]
    assert min(r.val_loss) < r.val_loss[0]
    r2 = train_bc(obs, act, episode, cfg)
    assert r2.train_loss == r.train_loss


def test_bc_weights_copied_into_trpo_give_the_same_mean_action():
    cfg = GailConfig(n_envs=1, n_steps=8, max_episode_steps=STEPS)
    norm = ObsNorm.identity(OBS)
    venv = make_vec(cfg, norm)
    try:
        model = make_trpo(cfg, venv)  # the paper's 1024/512 tanh actor
        bc = PolicyNet(OBS, ACT)
        obs = torch.as_tensor(np.random.default_rng(1).normal(0, 1, (2, OBS)).astype(np.float32))
        before = model.policy.get_distribution(obs).distribution.mean
        copy_policy_into_trpo(bc, model)
        mean = model.policy.get_distribution(obs).distribution.mean
        assert not torch.allclose(before, bc(obs))
        torch.testing.assert_close(mean, bc(obs))
    finally:
        venv.close()


def test_one_gail_iteration_updates_discriminator_and_policy(grasp_demo):
    d = load_transitions(grasp_demo.dataset)
    assert d.episodes == 1 and d.obs.shape[1] == DEMO_OBS and d.act.shape[1] == ACT and d.initial_states is not None
    norm = ObsNorm.fit(d.obs)
    cfg = GailConfig(
        iterations=1, n_envs=2, n_steps=STEPS, disc_steps=2, disc_batch=32, trpo_batch=8,
        n_critic_updates=1, max_episode_steps=STEPS, hidden=SMALL, vf_hidden=(16,), seed=1, target_kl=0.05,
    )  # fmt: skip
    bc = PolicyNet(DEMO_OBS, ACT, SMALL)
    kwargs = {**d.env_kwargs, "initial_states": d.initial_states}
    run = GailRun.create(cfg, norm, d.obs, d.act, bc, kwargs)
    try:
        disc0 = [p.detach().clone() for p in run.disc.parameters()]
        pol0 = [p.detach().clone() for p in run.policy().parameters()]
        run.train(1)
        assert run.iteration == 1 and len(run.history.disc_acc) == 1
        assert 0.0 <= run.history.disc_acc[0] <= 1.0
        assert run.history.episodes[0] == 2  # 2 envs x 4 steps = one 4-step episode each
        assert run.history.success[0] in (0.0, 1.0, 0.5)  # the grasp env's success flag at each episode end
        assert any(not torch.equal(a, b) for a, b in zip(disc0, run.disc.parameters(), strict=True))
        assert any(not torch.equal(a, b) for a, b in zip(pol0, run.policy().parameters(), strict=True))
        state = run.state()
    finally:
        run.close()
    # resumable: a fresh run loaded from the state continues at iteration 1 with the same weights
    run2 = GailRun.create(cfg, norm, d.obs, d.act, bc, kwargs)
    try:
        run2.load_state(state)
        assert run2.iteration == 1
        for a, b in zip(run2.disc.parameters(), state["discriminator"].values(), strict=True):
            assert torch.equal(a, b)
    finally:
        run2.close()


def test_resumed_gail_run_repeats_the_uninterrupted_one(grasp_demo, tmp_path):
    """2 iterations in one go == 1 iteration, its state through a file (weights_only), then 1 more: the same networks
    and curves.  Episodes (5 steps) outlast an iteration (3 steps per env), so the second iteration continues them."""
    d = load_transitions(grasp_demo.dataset)
    norm = ObsNorm.fit(d.obs)
    cfg = GailConfig(
        iterations=2, n_envs=2, n_steps=3, disc_steps=2, disc_batch=16, trpo_batch=3,
        n_critic_updates=1, max_episode_steps=5, hidden=SMALL, vf_hidden=(16,), seed=2, eps=0.5,
        select_every=1, select_episodes=1, select_sigmas=(0.0, 0.02),
    )  # fmt: skip
    bc = PolicyNet(DEMO_OBS, ACT, SMALL)
    kwargs = {**d.env_kwargs, "initial_states": d.initial_states}

    def run_for(iterations: int, state: dict | None = None) -> tuple[GailRun, dict]:
        run = GailRun.create(cfg, norm, d.obs, d.act, bc, kwargs)
        try:
            if state is not None:
                run.load_state(state)
            run.train(iterations)
            return run, run.state()
        finally:
            run.close()

    whole, end = run_for(2)
    _, half = run_for(1)
    torch.save(half, tmp_path / "state.pt")
    resumed, end2 = run_for(2, torch.load(tmp_path / "state.pt", weights_only=True))
    assert resumed.iteration == 2 and whole.history.episodes == resumed.history.episodes
    assert whole.history.disc_loss == resumed.history.disc_loss
    assert np.array_equal(whole.history.success, resumed.history.success, equal_nan=True)  # NaN: no episode ended
    assert whole.history.select_success == resumed.history.select_success and len(whole.history.select_success) == 2
    assert (whole.best_iteration, whole.best_score) == (resumed.best_iteration, resumed.best_score)
    # the result is the best selection (the earliest on ties), not necessarily the last generator
    scores = whole.history.select_success
    assert whole.best_score == max(scores) and whole.best_iteration == 1 + scores.index(max(scores))
    for a, b in zip(whole.policy().state_dict().values(), whole.best_policy.values(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(whole.policy().parameters(), resumed.policy().parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(whole.disc.parameters(), resumed.disc.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(end["envs"], end2["envs"], strict=True):  # the episodes under way, to the last value
        assert torch.equal(a["sim"], b["sim"]) and a["steps"] == b["steps"] and a["rng"] == b["rng"]


def test_checkpoint_weights_only_and_refusals(tmp_path):
    net = PolicyNet(3, 1)
    meta = PolicyMeta(obs_dim=3, act_dim=1, hidden=(1024, 512), env_id=ENV_ID, stage="bc")
    path = save_policy(tmp_path / "p.pt", meta, ObsNorm.identity(3), net, net)
    raw = torch.load(path, weights_only=True)
    assert raw["obs_dim"] == 3 and raw["stage"] == "bc"
    assert path.stat().st_size < 10e6
    pol = load_policy(path, obs_dim=3, act_dim=1)
    obs = np.array([0.1, 0.2, 0.3], np.float32)
    np.testing.assert_allclose(pol.act(obs), np.clip(net(torch.as_tensor(obs)).detach().numpy(), -1, 1), atol=1e-6)
    with pytest.raises(CheckpointError, match=r"p\.pt: observation size 3 but the environment's is 63"):
        load_policy(path, obs_dim=63)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(path.read_bytes()[:2000])
    with pytest.raises(CheckpointError, match=r"bad\.pt: not a readable torch file") as e:
        load_policy(bad)
    assert "\n" not in str(e.value)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(CheckpointError, match=r"other\.pt: not a hand_retarget_ros\.grasp_policy checkpoint"):
        load_policy(other)
    with pytest.raises(CheckpointError, match=r"missing\.pt: no such file"):
        load_policy(tmp_path / "missing.pt")


def test_train_policy_and_policy_eval_cli(two_episodes, tmp_path, capsys):
    out = tmp_path / "models" / "grasp_policy.pt"
    argv = ["train-policy", "--demos", str(two_episodes), "--out", str(out), "--bc-epochs", "3", "--gail-iters", "1",
            "--n-steps", str(STEPS), "--max-episode-steps", str(STEPS), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["dataset"]["episodes"] == 2 and len(rep["dataset"]["sha256"]) == 64
    assert len(rep["dataset"]["heldout_episodes"]) == 1 and rep["obs_dim"] == DEMO_OBS and rep["act_dim"] == ACT
    assert rep["gail"]["iterations"] == 1 and {"bc_s", "gail_s"} <= set(rep["times"])
    for suffix in ("_bc.csv", "_bc.png", "_gail.csv", "_gail.png"):
        assert (out.parent / ("grasp_policy" + suffix)).stat().st_size > 0
    raw = torch.load(out, weights_only=True)
    assert raw["stage"] == "bc+gail" and raw["env_id"] == ENV_ID and "bc_policy" in raw
    assert raw["heldout_initial_states"].shape == (1, 72 + 29)  # policy eval starts from the held-out episode
    capsys.readouterr()
    eval_argv = ["policy", "eval", "--checkpoint", str(out), "--episodes", "2", "--sigma", "0.01",
                 "--max-episode-steps", str(STEPS), "--json"]  # fmt: skip
    assert main(eval_argv) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["episodes"] == 2 and last["sigma"] == 0.01 and last["env_id"] == ENV_ID
    assert last["success_rate"] == 0.0  # 4 steps (0.13 s) cannot lift the object: the env's success flag, false
    assert last["mean_length"] == STEPS and last["mean_lift"] is not None
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["policy", "eval", "--checkpoint", str(bad), "--episodes", "1"]) == 2
    assert "bad.pt: not a readable torch file" in capsys.readouterr().err
