"""BC + GAIL training, the policy checkpoint and `policy eval` (issue 11), on tiny configurations.

Until the grasp environment lands these run on gymnasium's Pendulum-v1 (a real Box env) with a Minari dataset
of a scripted controller's episodes.
"""

from __future__ import annotations

import json

import gymnasium as gym
import minari
import numpy as np
import pytest
import torch
from minari.data_collector import EpisodeBuffer

from gail_policy.bc import train_bc
from gail_policy.checkpoint import CheckpointError, PolicyMeta, load_policy, save_policy
from gail_policy.demo_data import load_transitions
from gail_policy.gail import GailRun, copy_policy_into_trpo, make_trpo, make_vec
from gail_policy.networks import ObsNorm, PolicyNet
from gail_policy.train_config import BCConfig, GailConfig
from hand_retarget_ros.cli import main

ENV = "Pendulum-v1"
STEPS = 16  # episode length of the tiny dataset and runs
SMALL = (32, 16)  # hidden widths for the quick tests (the CLI and checkpoint test use the paper's)


def expert(obs: np.ndarray) -> np.ndarray:
    """A scripted swing controller on the pendulum (cos, sin, angular velocity) -> torque in [-2, 2]."""
    return np.clip([-2.0 * obs[1] - 0.5 * obs[2]], -2.0, 2.0).astype(np.float32)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    mp = pytest.MonkeyPatch()
    mp.setenv("MINARI_DATASETS_PATH", str(root))
    env = gym.make(ENV, max_episode_steps=STEPS)
    episodes = []
    for k in range(6):
        obs, _ = env.reset(seed=k)
        o, a, r = [obs], [], []
        done = False
        while not done:
            a.append(expert(obs))
            obs, rew, term, trunc, _ = env.step(a[-1])
            o.append(obs)
            r.append(rew)
            done = term or trunc
        episodes.append(
            EpisodeBuffer(id=k, seed=k, observations=np.array(o), actions=np.array(a), rewards=r,
                          terminations=[False] * STEPS, truncations=[False] * (STEPS - 1) + [True])
        )  # fmt: skip
    minari.create_dataset_from_buffers("test/pendulum-v0", episodes, env=env, algorithm_name="scripted")
    env.close()
    yield root / "test" / "pendulum-v0"
    mp.undo()


def test_bc_loss_decreases_and_is_deterministic(dataset):
    d = load_transitions(dataset)
    assert d.episodes == 6 and d.obs.shape == (6 * STEPS, 3) and d.act.shape == (6 * STEPS, 1)
    cfg = BCConfig(epochs=30, batch=32, patience=30, seed=3, hidden=SMALL)
    r = train_bc(d.obs, d.act, d.episode, cfg)
    assert r.train_episodes == 5 and r.val_episodes == 1  # split by whole episodes
    assert r.train_loss[-1] < 0.5 * r.train_loss[0]
    assert min(r.val_loss) < r.val_loss[0]
    r2 = train_bc(d.obs, d.act, d.episode, cfg)
    assert r2.train_loss == r.train_loss


def test_bc_weights_copied_into_trpo_give_the_same_mean_action():
    cfg = GailConfig(env_id=ENV, n_envs=1, n_steps=8, max_episode_steps=STEPS)
    norm = ObsNorm.identity(3)
    venv = make_vec(cfg, norm)
    try:
        model = make_trpo(cfg, venv)  # the paper's 1024/512 tanh actor
        bc = PolicyNet(3, 1)
        obs = torch.tensor([[0.3, -0.9, 1.5], [1.0, 0.0, -2.0]])
        before = model.policy.get_distribution(obs).distribution.mean
        copy_policy_into_trpo(bc, model)
        mean = model.policy.get_distribution(obs).distribution.mean
        assert not torch.allclose(before, bc(obs))
        torch.testing.assert_close(mean, bc(obs))
    finally:
        venv.close()


def test_one_gail_iteration_updates_discriminator_and_policy(dataset):
    d = load_transitions(dataset)
    norm = ObsNorm.fit(d.obs)
    cfg = GailConfig(
        env_id=ENV, iterations=1, n_envs=2, n_steps=16, disc_steps=2, disc_batch=32, trpo_batch=16,
        n_critic_updates=1, max_episode_steps=STEPS, hidden=SMALL, vf_hidden=(16,), seed=1, target_kl=0.05,
    )  # fmt: skip
    bc = PolicyNet(3, 1, SMALL)
    run = GailRun.create(cfg, norm, d.obs, d.act, bc)
    try:
        disc0 = [p.detach().clone() for p in run.disc.parameters()]
        pol0 = [p.detach().clone() for p in run.policy().parameters()]
        run.train(1)
        assert run.iteration == 1 and len(run.history.disc_acc) == 1
        assert 0.0 <= run.history.disc_acc[0] <= 1.0
        assert run.history.episodes[0] == 2  # 2 envs x 16 steps = one 16-step episode each
        assert any(not torch.equal(a, b) for a, b in zip(disc0, run.disc.parameters(), strict=True))
        assert any(not torch.equal(a, b) for a, b in zip(pol0, run.policy().parameters(), strict=True))
        state = run.state()
    finally:
        run.close()
    # resumable: a fresh run loaded from the state continues at iteration 1 with the same weights
    run2 = GailRun.create(cfg, norm, d.obs, d.act, bc)
    try:
        run2.load_state(state)
        assert run2.iteration == 1
        for a, b in zip(run2.disc.parameters(), state["discriminator"].values(), strict=True):
            assert torch.equal(a, b)
    finally:
        run2.close()


def test_checkpoint_weights_only_and_refusals(tmp_path):
    net = PolicyNet(3, 1)
    meta = PolicyMeta(obs_dim=3, act_dim=1, hidden=(1024, 512), env_id=ENV, stage="bc")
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


def test_train_policy_and_policy_eval_cli(dataset, tmp_path, capsys):
    out = tmp_path / "models" / "grasp_policy.pt"
    argv = ["train-policy", "--demos", str(dataset), "--out", str(out), "--env", ENV, "--bc-epochs", "3",
            "--gail-iters", "1", "--n-steps", "16", "--max-episode-steps", str(STEPS), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["dataset"]["episodes"] == 6 and len(rep["dataset"]["sha256"]) == 64
    assert rep["gail"]["iterations"] == 1 and {"bc_s", "gail_s"} <= set(rep["times"])
    for suffix in ("_bc.csv", "_bc.png", "_gail.csv", "_gail.png"):
        assert (out.parent / ("grasp_policy" + suffix)).stat().st_size > 0
    assert torch.load(out, weights_only=True)["stage"] == "bc+gail"
    capsys.readouterr()
    eval_argv = ["policy", "eval", "--checkpoint", str(out), "--episodes", "2", "--sigma", "0.01",
                 "--max-episode-steps", "8", "--json"]  # fmt: skip
    assert main(eval_argv) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["episodes"] == 2 and last["sigma"] == 0.01 and last["env_id"] == ENV
    assert last["success_rate"] is None  # Pendulum reports no success flag
    assert last["mean_length"] == 8
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert main(["policy", "eval", "--checkpoint", str(bad), "--env", ENV, "--episodes", "1"]) == 2
    assert "bad.pt: not a readable torch file" in capsys.readouterr().err
