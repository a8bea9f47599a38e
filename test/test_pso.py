"""Tests of hand_retarget_ros.method.pso: the inertia-weight PSO on test functions, its determinism, box
clamping and early stop, and the Hybrid PSO (Algorithm 1) on our hand."""

from __future__ import annotations

import numpy as np
import pytest

from hand_retarget_ros.method.ik import IKSolver
from hand_retarget_ros.method.particles import KinematicEvaluator, PhysicsEvaluator
from hand_retarget_ros.method.pso import HybridPSO, PSOConfig, pso_minimize
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.energies import EnergyWeights

CENTER5 = np.array([0.3, -0.2, 0.5, -0.4, 0.1])


def shifted_sphere(p: np.ndarray) -> np.ndarray:
    return ((p - CENTER5) ** 2).sum(-1)


def rosenbrock(p: np.ndarray) -> np.ndarray:
    x, y = p[:, 0], p[:, 1]
    return (1.0 - x) ** 2 + 100.0 * (y - x * x) ** 2


def standard(**kw) -> PSOConfig:
    """Standard PSO settings (inertia 0.7, φp = φg = 1.5), no premature stop."""
    base = dict(swarm=30, iterations=200, inertia=0.7, phi_p=1.5, phi_g=1.5, tol=1e-12, patience=30)
    base.update(kw)
    return PSOConfig(**base)


class Recorder:
    """Wraps a batched function and keeps every batch it was asked to evaluate."""

    def __init__(self, f):
        self.f = f
        self.batches: list[np.ndarray] = []

    def __call__(self, p: np.ndarray) -> np.ndarray:
        self.batches.append(np.array(p, copy=True))
        return self.f(p)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shifted_sphere_5d(seed):
    r = pso_minimize(shifted_sphere, -np.ones(5), np.ones(5), standard(), np.random.default_rng(seed))
    np.testing.assert_allclose(r.best, CENTER5, atol=1e-3)
    assert r.best_fitness < 1e-6
    assert r.best_fitness == pytest.approx(float(shifted_sphere(r.best[None])[0]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rosenbrock_2d(seed):
    r = pso_minimize(rosenbrock, -2 * np.ones(2), 2 * np.ones(2), standard(), np.random.default_rng(seed))
    np.testing.assert_allclose(r.best, [1.0, 1.0], atol=0.05)
    assert r.best_fitness < 1e-3


def test_history_is_monotone_and_consistent():
    r = pso_minimize(
        rosenbrock, -2 * np.ones(2), 2 * np.ones(2), standard(iterations=40, patience=100), np.random.default_rng(3)
    )
    h = np.array(r.history)
    assert len(h) == r.iterations + 1 == 41  # initial swarm + one entry per iteration
    assert (np.diff(h) <= 0).all()
    assert h[-1] == r.best_fitness


def test_same_seed_is_identical_other_seed_differs():
    runs = []
    for seed in (11, 11, 12):
        rec = Recorder(shifted_sphere)
        r = pso_minimize(rec, -np.ones(5), np.ones(5), standard(swarm=8, iterations=10), np.random.default_rng(seed))
        runs.append((r, rec.batches))
    (a, pa), (b, pb), (c, pc) = runs
    np.testing.assert_array_equal(a.best, b.best)
    assert a.best_fitness == b.best_fitness and a.history == b.history and a.iterations == b.iterations
    assert len(pa) == len(pb) and all(np.array_equal(x, y) for x, y in zip(pa, pb))
    assert not np.allclose(pa[0], pc[0])  # the initial swarms differ
    assert not np.array_equal(a.best, c.best)


def test_all_evaluations_inside_the_box():
    # the unconstrained minimum (10, ..., 10) lies outside the box: the swarm is pushed against it
    lo = np.array([-1.0, -0.5, 0.0, -2.0])
    hi = np.array([1.0, 0.5, 0.3, -1.5])
    rec = Recorder(lambda p: ((p - 10.0) ** 2).sum(-1))
    r = pso_minimize(rec, lo, hi, standard(swarm=10, iterations=30, patience=100), np.random.default_rng(0))
    pts = np.concatenate(rec.batches)
    assert pts.shape == (10 * 31, 4)
    assert (pts >= lo).all() and (pts <= hi).all()
    np.testing.assert_allclose(r.best, hi, atol=1e-9)  # the corner nearest to the optimum
    assert ((pts == hi) | (pts == lo)).any()  # clamping actually happened


def test_init_row_seeds_the_swarm():
    rec = Recorder(shifted_sphere)
    r = pso_minimize(
        rec, -np.ones(5), np.ones(5), standard(swarm=6, iterations=5), np.random.default_rng(0), init=CENTER5[None]
    )
    np.testing.assert_array_equal(rec.batches[0][0], CENTER5)
    assert rec.batches[0].shape == (6, 5)
    np.testing.assert_array_equal(r.best, CENTER5)  # already optimal: never replaced
    assert r.best_fitness == 0.0


@pytest.mark.parametrize("patience", [1, 4])
def test_early_stop_on_constant_function(patience):
    rec = Recorder(lambda p: np.full(len(p), 3.0))
    cfg = PSOConfig(swarm=5, iterations=50, tol=1e-4, patience=patience)
    r = pso_minimize(rec, -np.ones(3), np.ones(3), cfg, np.random.default_rng(0))
    assert r.iterations == patience
    assert len(rec.batches) == 1 + patience
    assert r.history == [3.0] * (1 + patience)


def test_no_early_stop_with_zero_tolerance():
    cfg = PSOConfig(swarm=5, iterations=7, tol=0.0, patience=1)
    r = pso_minimize(lambda p: np.full(len(p), 3.0), -np.ones(3), np.ones(3), cfg, np.random.default_rng(0))
    assert r.iterations == 7


def test_swarm_and_iteration_overrides():
    rec = Recorder(shifted_sphere)
    r = pso_minimize(rec, -np.ones(5), np.ones(5), standard(), np.random.default_rng(0), swarm=3, iterations=2)
    assert [len(b) for b in rec.batches] == [3, 3, 3]
    assert r.iterations == 2


def test_config_validation():
    with pytest.raises(ValueError):
        PSOConfig(swarm=0)
    with pytest.raises(ValueError):
        PSOConfig(box_fraction=0.0)
    with pytest.raises(ValueError):
        PSOConfig(box_fraction=1.5)


# --- Hybrid PSO ----------------------------------------------------------------------------------

GRASP = dict(  # the thumb as before thumb_MCP's axis change: (ABD 1.0, old MCP 0.5) is (1.75, 0.0) now
    thumb_ABD=1.75,
    thumb_MCP=0.0,
    index_MCP=0.6,
    middle_MCP=0.6,
    ring_MCP=0.6,
    pinky_MCP=0.6,
    index_PIP=0.5,
    middle_PIP=0.5,
    ring_PIP=0.5,
    pinky_PIP=0.5,
)


@pytest.fixture(scope="module")
def grasp_frame(hand, fk):
    """A half-closed hand pose: its keypoints x, the IK result on them, and its task points."""
    q = hand.neutral_actions.copy()
    for n, v in GRASP.items():
        q[hand.actuator_names.index(n)] = v
    x, tp = fk(q)
    ik = IKSolver(hand).solve(x)
    return x, ik, tp


def state_with_object_at(state: np.ndarray, hand, pos) -> np.ndarray:
    s = state.copy()
    a = 1 + hand.object_qposadr  # FULLPHYSICS layout: time, qpos, ...
    s[a : a + 3] = pos
    return s


def tips_near(hand, tp: np.ndarray, obj: np.ndarray, d_max=0.04) -> int:
    r = hand.object_size[0]
    return int((np.linalg.norm(tp[1:] - obj, axis=1) - r < d_max).sum())


def object_with_near_tips(hand, tp: np.ndarray, k: int, d_max=0.04) -> np.ndarray:
    """A sphere position with exactly k fingertips within d_max of its surface (nearest the tip centroid)."""
    c = tp[1:].mean(0)
    g = np.linspace(-0.12, 0.12, 25)
    cand = c + np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    sd = np.linalg.norm(tp[None, 1:] - cand[:, None], axis=-1) - hand.object_size[0]
    # k tips near with a 3 mm margin either side of d_max, so that IK's µm errors can't flip the count
    ok = cand[((sd < d_max - 0.003).sum(1) == k) & ((sd < d_max + 0.003).sum(1) == k)]
    assert len(ok), f"no position with {k} tips near"
    best = ok[np.argmin(np.linalg.norm(ok - c, axis=1))]
    assert tips_near(hand, tp, best) == k
    return best


def hybrid(hand, gating=True, seed=0, **kw) -> HybridPSO:
    cfg = PSOConfig(swarm=4, iterations=3, gating=gating, seed=seed, **kw)
    return HybridPSO(hand, KinematicEvaluator(hand), EnergyWeights(), cfg)


def test_hybrid_not_worse_than_ik_and_consistent(hand, settled, grasp_frame):
    x, ik, tp = grasp_frame
    state = state_with_object_at(settled[0], hand, object_with_near_tips(hand, tp, 5))
    for gating in (True, False):
        hp = hybrid(hand, gating)
        res = hp.refine(ik.x_prime, ik.actions, state)
        assert res.fitness <= res.fitness_ik + 1e-12  # the IK centre is particle 0
        assert res.actions.shape == (29,)
        assert (res.actions >= hand.lower).all() and (res.actions <= hand.upper).all()
        assert (np.abs(res.actions - ik.actions) <= 0.2 * (hand.upper - hand.lower) + 1e-12).all()
        # the reported fitness is the objective at the returned actions
        f = hp.objective(ik.x_prime)
        assert float(f(res.actions[None])[0]) == pytest.approx(res.fitness, rel=1e-12, abs=1e-15)
        assert float(f(ik.actions[None])[0]) == pytest.approx(res.fitness_ik, rel=1e-12, abs=1e-15)
        # ... and the signed distances it returns are the evaluator's at the best and at the IK centre
        np.testing.assert_array_equal(res.signed, f.evaluate(res.actions[None]).aux[0])
        np.testing.assert_array_equal(res.signed_ik, f.evaluate(ik.actions[None]).aux[0])
        assert not hasattr(hp, "last_signed")


def test_hybrid_ik_fitness_far_from_object(hand, settled, grasp_frame):
    # IK keypoints reproduce x' and the hand is far from the object: E ≈ ω_task · 1 = 0.8
    x, ik, tp = grasp_frame
    assert tips_near(hand, tp, settled_obj(settled, hand)) == 0
    res = hybrid(hand).refine(ik.x_prime, ik.actions, settled[0])
    assert res.fitness_ik == pytest.approx(0.8, abs=1e-6)
    assert res.fitness <= res.fitness_ik


def settled_obj(settled, hand) -> np.ndarray:
    a = 1 + hand.object_qposadr
    return settled[0][a : a + 3]


def test_hybrid_gating(hand, settled, grasp_frame):
    x, ik, tp = grasp_frame
    far = settled[0]
    # evaluations: 1 (IK centre) + swarm (initial) + swarm · iterations
    gated = hybrid(hand).refine(ik.x_prime, ik.actions, far)
    assert gated.gated is True
    assert gated.evaluations == 1 + 2 + 2 * 3  # gated_swarm 2, gated_iterations 3
    full = hybrid(hand, gating=False).refine(ik.x_prime, ik.actions, far)
    assert full.gated is False
    assert full.evaluations == 1 + 4 + 4 * 3
    # the gate opens for more than gate_tips (default 2) tips of the IK pose within d_max, not for exactly 2
    two = state_with_object_at(far, hand, object_with_near_tips(hand, tp, 2))
    three = state_with_object_at(far, hand, object_with_near_tips(hand, tp, 3))
    assert hybrid(hand).refine(ik.x_prime, ik.actions, two).gated is True
    r3 = hybrid(hand).refine(ik.x_prime, ik.actions, three)
    assert r3.gated is False and r3.evaluations == 17
    # gate_tips is a setting: with 1, two near tips open it, one does not
    one = state_with_object_at(far, hand, object_with_near_tips(hand, tp, 1))
    assert hybrid(hand, gate_tips=1).refine(ik.x_prime, ik.actions, one).gated is True
    assert hybrid(hand, gate_tips=1).refine(ik.x_prime, ik.actions, two).gated is False


def test_hybrid_gate_counts_the_simulated_hand(hand, settled, grasp_frame, fk):
    """The gate also opens when the hand as simulated has tips at the object, though the IK pose's are far (a noisy
    frame mid-grasp)."""
    x, ik, _ = grasp_frame
    qpos = settled[0][1 : 1 + hand.model.nq]  # FULLPHYSICS layout: time, qpos, ...
    _, tp_state = fk(qpos[hand.act_qposadr], qpos)
    at_hand = state_with_object_at(settled[0], hand, object_with_near_tips(hand, tp_state, 3))
    away = ik.actions.copy()
    away[hand.base_idx["base_z"]] += 0.15  # the IK pose lifted 15 cm clear of the object
    away = hand.clip(away)
    assert hybrid(hand).refine(ik.x_prime, away, at_hand).gated is True
    assert hybrid(hand, gate_state=True).refine(ik.x_prime, away, at_hand).gated is False


def test_hybrid_deterministic(hand, settled, grasp_frame):
    x, ik, tp = grasp_frame
    a = hybrid(hand, gating=False, seed=5).refine(ik.x_prime, ik.actions, settled[0])
    b = hybrid(hand, gating=False, seed=5).refine(ik.x_prime, ik.actions, settled[0])
    np.testing.assert_array_equal(a.actions, b.actions)
    assert a.fitness == b.fitness
    c = hybrid(hand, gating=False, seed=6).refine(ik.x_prime, ik.actions, settled[0])
    assert not np.array_equal(a.actions, c.actions)


def test_hybrid_improves_task_energy_near_object(hand, settled, grasp_frame):
    """With the object among the fingers, a bigger swarm lowers E below the IK pose's."""
    x, ik, tp = grasp_frame
    obj = object_with_near_tips(hand, tp, 3)
    state = state_with_object_at(settled[0], hand, obj)
    res = HybridPSO(hand, KinematicEvaluator(hand), EnergyWeights(), PSOConfig(swarm=12, iterations=10, seed=0)).refine(
        ik.x_prime, ik.actions, state
    )
    assert not res.gated
    assert res.fitness < res.fitness_ik - 1e-3
    assert sk.scale_factor(x, hand.bone_lengths, hand.bone_mask) == pytest.approx(1.0, abs=1e-9)


def test_hybrid_physics_mode(hand, settled, grasp_frame):
    """Physics evaluation (short horizon): still never worse than the IK centre, and deterministic."""
    x, ik, tp = grasp_frame
    out = []
    for _ in range(2):
        hp = HybridPSO(
            hand,
            PhysicsEvaluator(hand, horizon=0.01),
            EnergyWeights(),
            PSOConfig(swarm=4, iterations=3, gating=False, seed=0),
        )
        out.append(hp.refine(ik.x_prime, ik.actions, settled[0]))
    a, b = out
    assert np.isfinite(a.fitness) and a.fitness <= a.fitness_ik + 1e-12
    assert a.evaluations == 17
    np.testing.assert_array_equal(a.actions, b.actions)
    assert a.fitness == b.fitness
    # the IK pose is reached only partly in 0.01 s from the settled neutral state: E_pose > 0 there
    k = HybridPSO(hand, KinematicEvaluator(hand), EnergyWeights(), PSOConfig(swarm=4, iterations=3, gating=False))
    assert a.fitness_ik > k.refine(ik.x_prime, ik.actions, settled[0]).fitness_ik + 1e-4
