"""Inertia-weight PSO (Shi & Eberhart 1998; paper eq. 1-2) and the Hybrid PSO of Algorithm 1.

The paper's eq. 2 prints p·v; the update is p + v.  Settings follow the authors' code: inertia 0.1,
φp 0.3, φg 0.7, particles in a box of ±20 % of each actuator's range around the IK solution,
clamped there, stop when the best fitness improves by less than 1e-4.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import skeleton as sk
from .energies import EnergyWeights, fitness
from .evaluation import Evaluator
from .hand_model import HandModel


@dataclass
class PSOConfig:
    swarm: int = 25
    iterations: int = 50
    inertia: float = 0.1
    phi_p: float = 0.3
    phi_g: float = 0.7
    box_fraction: float = 0.2  # half-width of the search box, fraction of each actuator's range
    # (the hand YAML's pso_box overrides it per actuator: global DoFs have workspace, not joint, ranges)
    seed_previous: bool = True  # also seed the swarm with the previous frame's best (temporal coherence)
    tol: float = 1e-4  # minimum improvement of the global best ...
    patience: int = 5  # ... over this many consecutive iterations, else stop (1 = stop at the first stall)
    gating: bool = True  # full swarm only when > gate_tips fingertips are within d_max
    gate_tips: int = 2
    gated_swarm: int = 2
    gated_iterations: int = 3
    seed: int | None = 0

    def __post_init__(self):
        for name, low in (("swarm", 1), ("iterations", 0), ("patience", 1), ("gate_tips", 0), ("gated_swarm", 1),
                          ("gated_iterations", 0)):
            v = getattr(self, name)
            if not v >= low:
                raise ValueError(f"{name} must be >= {low}, got {v}")
        for name in ("inertia", "phi_p", "phi_g", "tol"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.box_fraction <= 1.0:
            raise ValueError(f"box_fraction must be in (0, 1], got {self.box_fraction}")


@dataclass
class PSOResult:
    best: np.ndarray
    best_fitness: float
    iterations: int
    history: list[float] = field(default_factory=list)


def pso_minimize(
    f: Callable[[np.ndarray], np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
    cfg: PSOConfig,
    rng: np.random.Generator,
    init: np.ndarray | None = None,
    swarm: int | None = None,
    iterations: int | None = None,
) -> PSOResult:
    """Minimise a batched fitness ``f`` ((N, D) -> (N,)) over the box [lower, upper].

    ``init`` rows, if given, replace the first particles (Hybrid PSO seeds the IK solution there).
    """
    n = swarm or cfg.swarm
    iters = cfg.iterations if iterations is None else iterations
    span = upper - lower
    p = lower + rng.random((n, lower.size)) * span
    if init is not None:
        k = min(len(init), n)
        p[:k] = init[:k]
    v = np.zeros_like(p)
    fp = f(p)
    pbest, pbest_f = p.copy(), fp.copy()
    g = int(np.argmin(fp))
    gbest, gbest_f = p[g].copy(), float(fp[g])
    history = [gbest_f]
    stall, t = 0, 0
    for t in range(1, iters + 1):
        rp, rg = rng.random(p.shape), rng.random(p.shape)
        v = cfg.inertia * v + cfg.phi_p * rp * (pbest - p) + cfg.phi_g * rg * (gbest - p)  # eq. 1
        p = np.clip(p + v, lower, upper)  # eq. 2 (p + v), clamped to the box
        fp = f(p)
        better = fp < pbest_f
        pbest[better], pbest_f[better] = p[better], fp[better]
        g = int(np.argmin(pbest_f))
        improvement = gbest_f - float(pbest_f[g])
        if improvement > 0:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
        history.append(gbest_f)
        stall = stall + 1 if improvement < cfg.tol else 0
        if stall >= cfg.patience:
            break
    return PSOResult(gbest, gbest_f, t, history)


@dataclass
class HybridResult:
    actions: np.ndarray
    fitness: float
    fitness_ik: float
    iterations: int
    evaluations: int
    gated: bool


class HybridPSO:
    """Algorithm 1: IK start, swarm in a clamped box around it, fitness E (eq. 3) from an evaluator."""

    def __init__(self, hand: HandModel, evaluator: Evaluator, weights: EnergyWeights | None = None,
                 config: PSOConfig | None = None):
        self.hand = hand
        self.evaluator = evaluator
        self.w = weights or EnergyWeights()
        self.cfg = config or PSOConfig()
        self.rng = np.random.default_rng(self.cfg.seed)
        self.half = self.cfg.box_fraction * (hand.upper - hand.lower)
        for name, v in hand.mapping.pso_box.items():
            self.half[hand.actuator_names.index(name)] = v
        self.evaluations = 0
        self.previous: np.ndarray | None = None

    def objective(self, x_prime: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        theta_x = sk.joint_angles(x_prime)
        h = self.hand

        prev = self.previous
        inv_range = 1.0 / (h.upper - h.lower)

        def f(actions: np.ndarray) -> np.ndarray:
            y, sd = self.evaluator.evaluate(actions)
            self.evaluations += len(actions)
            self.last_signed = sd
            e = fitness(x_prime, theta_x, y, sd, self.w, h.joint_weights, h.angle_mask, h.task_mask)
            if self.w.w_smooth > 0 and prev is not None:
                e = e + self.w.w_smooth * np.mean(((actions - prev) * inv_range) ** 2, axis=-1)
            return e

        return f

    def refine(self, x_prime: np.ndarray, center: np.ndarray, state: np.ndarray) -> HybridResult:
        """Optimise around ``center`` (the IK actions) from sim ``state``; x_prime is the rescaled skeleton."""
        h, cfg = self.hand, self.cfg
        self.evaluator.set_state(state)
        self.evaluations = 0
        f = self.objective(x_prime)
        center = h.clip(center)
        f_center = f(center[None])
        sd = self.last_signed
        near_tips = int((sd[0, 1:][h.task_mask[1:] > 0] < self.w.d_max).sum())
        gated = cfg.gating and near_tips <= cfg.gate_tips
        swarm, iters = (cfg.gated_swarm, cfg.gated_iterations) if gated else (cfg.swarm, cfg.iterations)
        lo, hi = np.maximum(center - self.half, h.lower), np.minimum(center + self.half, h.upper)
        init = center[None]
        if cfg.seed_previous and self.previous is not None:
            init = np.stack([center, np.clip(self.previous, lo, hi)])
        res = pso_minimize(f, lo, hi, cfg, self.rng, init=init, swarm=swarm, iterations=iters)
        self.previous = res.best.copy()
        return HybridResult(res.best, res.best_fitness, float(f_center[0]), res.iterations, self.evaluations, gated)
