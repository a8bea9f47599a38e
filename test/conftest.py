"""Shared fixtures of the retargeting-core tests: one compiled hand + scene per session, forward
kinematics on our own MjData, and a settled simulator state; one tiny demonstration dataset for the
gail_policy tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hand_retarget_ros.cli import main
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.scene import SceneConfig
from hand_retarget_ros.model.sim import Simulator
from render_helpers import operator_renderer


@pytest.fixture(scope="session")
def hand() -> HandModel:
    """Our MPL-like right hand with the default scene (table + 3.5 cm sphere at the origin)."""
    return HandModel("hands/mpl_right.yaml", SceneConfig())


@dataclass(frozen=True)
class GraspDemo:
    bag: Path  # the one kept demonstration bag
    dataset: Path  # `demos build --out` folder of that bag (1 episode, ~145 steps)


@pytest.fixture(scope="session")
def grasp_demo(tmp_path_factory) -> GraspDemo:
    """One clean synthetic operator (seed 3) collected and built through the CLI (~4 s)."""
    root = tmp_path_factory.mktemp("demos")
    bags, ds = root / "bags", root / "dataset"
    assert main(["demos", "collect", "--episodes", "1", "--out", str(bags), "--noise", "none", "--seed", "3"]) == 0
    kept = sorted(bags.iterdir())
    assert len(kept) == 1, "the clean operator of seed 3 grasps and lifts (yield 1/1)"
    assert main(["demos", "build", str(bags), "--out", str(ds)]) == 0
    return GraspDemo(kept[0], ds)


@pytest.fixture(scope="session")
def fk(hand):
    """fk(actions) -> (keypoints (21, 3), task points (6, 3)) by a direct mj_kinematics."""
    data = mujoco.MjData(hand.model)

    def _fk(actions: np.ndarray, qpos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        data.qpos[:] = hand.model.qpos0 if qpos is None else qpos
        data.qpos[hand.act_qposadr] = actions
        mujoco.mj_kinematics(hand.model, data)
        return data.site_xpos[hand.kp_site_ids_filled].copy(), data.site_xpos[hand.task_site_ids_filled].copy()

    return _fk


@pytest.fixture(scope="session")
def settled(hand):
    """(full physics state, ctrl) after 0.2 s at the neutral pose: hand and sphere at rest."""
    sim = Simulator(hand)
    assert sim.step(0.2)
    return sim.get_state(), sim.data.ctrl.copy()


@pytest.fixture
def random_actions(hand):
    """random_actions(rng): a feasible pose of our hand: every finger joint uniform in [10 %, 70 %] of
    its range, wrist joints 0, base within ±5 cm and ±0.4 rad of the model's home."""
    finger = ~hand.is_base
    for n in ("wrist_PRO", "wrist_UDEV", "wrist_FLEX"):
        finger[hand.actuator_names.index(n)] = False
    base = np.array([hand.base_idx[n] for n in ("base_x", "base_y", "base_z", "base_rz", "base_ry", "base_rx")])

    def _draw(rng: np.random.Generator) -> np.ndarray:
        q = np.zeros(hand.n_act)
        span = hand.upper - hand.lower
        q[finger] = hand.lower[finger] + rng.uniform(0.1, 0.7, finger.sum()) * span[finger]
        q[base[:3]] = rng.uniform(-0.05, 0.05, 3)
        q[base[3:]] = rng.uniform(-0.4, 0.4, 3)
        return q

    return _draw


@pytest.fixture(scope="session")
def hand_frame():
    """One rendered depth frame of the synthetic operator's hand above the table, and its intrinsics (the bad-input
    campaign and the parameter-effect tests feed it to hpe_node)."""
    with operator_renderer(777) as (demo, r, poses, intr):
        t = len(demo.intent) // 2
        return r.render(demo.intent[t], poses[t])[0], intr
