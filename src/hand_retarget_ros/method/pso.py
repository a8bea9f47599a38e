"""Inertia-weight PSO (Shi & Eberhart 1998; paper eq. 1-2) and the Hybrid PSO of Algorithm 1.

The paper's eq. 2 prints p·v; the update is p + v.  Settings follow the authors' code: inertia 0.1,
φp 0.3, φg 0.7, particles in a box of ±20 % of each actuator's range around the IK solution,
clamped there, stop when the best fitness improves by less than 1e-4.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hand_retarget_ros.method.particles import Evaluator
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.energies import EnergyWeights, fitness
from hand_retarget_ros.model.hand_model import HandModel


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
    # 2 (the gate as before): 1 with gate_state lifted more offline but is not the default yet (docs/retargeting.md
    # "The gate")
    gate_tips: int = 2
    gated_swarm: int = 2
    gated_iterations: int = 3
    # the gate also counts the tips of the hand as it is (the sim state), not only of the IK answer: a noisy IK
    # that opens the fingers mid-grasp then does not shrink the swarm while the hand is at the object (off by default)
    gate_state: bool = False
    seed: int | None = 0

    def __post_init__(self):
        for name, low in (
            ("swarm", 1),
            ("iterations", 0),
            ("patience", 1),
            ("gate_tips", 0),
            ("gated_swarm", 1),
            ("gated_iterations", 0),
        ):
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
    evaluations: int = 0  # fitness evaluations (particles) spent
    best_aux: np.ndarray | None = None  # the best particle's Evaluation.aux, when ``f`` returns an Evaluation
    cut: bool = False  # stopped by the deadline before the iterations or the stall test ended it


@dataclass
class Evaluation:
    """A batched fitness with a per-particle by-product carried along with the best (Hybrid PSO: the
    signed distances of eq. 6 that E_task was computed from)."""

    fitness: np.ndarray  # (N,)
    aux: np.ndarray  # (N, ...)


def pso_minimize(
    f: Callable[[np.ndarray], np.ndarray | Evaluation],
    lower: np.ndarray,
    upper: np.ndarray,
    cfg: PSOConfig,
    rng: np.random.Generator,
    init: np.ndarray | None = None,
    swarm: int | None = None,
    iterations: int | None = None,
    deadline: float | None = None,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
) -> PSOResult:
    """Minimise a batched fitness ``f`` ((N, D) -> (N,), or -> Evaluation) over the box [lower, upper].

    ``init`` rows, if given, replace the first particles (Hybrid PSO seeds the IK solution there).
    When ``f`` returns an Evaluation, the result's ``best_aux`` is the aux row of the returned best.
    ``deadline`` (``time.perf_counter`` seconds; None = none): anytime -- no iteration starts that the mean
    swarm evaluation so far says would end after it; the best so far is returned (the initial swarm is always scored).
    ``project`` (None = none): maps each clamped particle onto the feasible set (a hand's joint couplings,
    ``HandModel.clip``), so that every particle scored is one the hand can take.
    """
    n = swarm or cfg.swarm
    iters = cfg.iterations if iterations is None else iterations
    span = upper - lower
    tick = time.perf_counter() if deadline is not None else 0.0
    p = lower + rng.random((n, lower.size)) * span
    if project is not None:
        p = project(p)
    if init is not None:
        k = min(len(init), n)
        p[:k] = init[:k]
    v = np.zeros_like(p)
    fp, aux = _split(f(p))
    pbest, pbest_f = p.copy(), fp.copy()
    pbest_aux = None if aux is None else aux.copy()
    g = int(np.argmin(fp))
    gbest, gbest_f = p[g].copy(), float(fp[g])
    gbest_aux = None if aux is None else aux[g].copy()
    history = [gbest_f]
    stall, t, done, cut = 0, 0, 0, False
    for t in range(1, iters + 1):  # noqa: B007 - t is the iteration count returned below
        if deadline is not None:
            now = time.perf_counter()
            if now + (now - tick) / t > deadline:  # one more swarm evaluation, at the mean so far, would overrun
                cut = True
                break
        rp, rg = rng.random(p.shape), rng.random(p.shape)
        v = cfg.inertia * v + cfg.phi_p * rp * (pbest - p) + cfg.phi_g * rg * (gbest - p)  # eq. 1
        p = np.clip(p + v, lower, upper)  # eq. 2 (p + v), clamped to the box
        if project is not None:
            p = project(p)
        fp, aux = _split(f(p))
        better = fp < pbest_f
        pbest[better], pbest_f[better] = p[better], fp[better]
        if aux is not None:
            pbest_aux[better] = aux[better]
        g = int(np.argmin(pbest_f))
        improvement = gbest_f - float(pbest_f[g])
        if improvement > 0:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
            gbest_aux = None if aux is None else pbest_aux[g].copy()
        history.append(gbest_f)
        stall = stall + 1 if improvement < cfg.tol else 0
        done = t
        if stall >= cfg.patience:
            break
    return PSOResult(gbest, gbest_f, done, history, n * (done + 1), gbest_aux, cut)


def _split(out: np.ndarray | Evaluation) -> tuple[np.ndarray, np.ndarray | None]:
    return (out.fitness, out.aux) if isinstance(out, Evaluation) else (out, None)


@dataclass
class HybridResult:
    actions: np.ndarray
    fitness: float
    fitness_ik: float  # E at the centre (the IK actions)
    iterations: int
    evaluations: int  # particles evaluated, the centre included
    gated: bool
    signed: np.ndarray  # (6,) signed distances (eq. 6) of palm, thumb..pinky tips to the object at ``actions``
    signed_ik: np.ndarray  # (6,) the same at the centre: what the gate counted
    cut: bool = False  # iterations cut by the deadline


@dataclass
class Objective:
    """E (eq. 3) of one frame as a batched function of the actions, against the evaluator's current state.

    Calling it gives E (N,); ``evaluate`` gives E with the signed distances it was computed from.  It keeps
    nothing between calls.  ``previous`` (the last frame's best) enters only the optional smoothness term.
    """

    hand: HandModel
    evaluator: Evaluator
    x_prime: np.ndarray  # rescaled skeleton (eq. 7)
    weights: EnergyWeights
    previous: np.ndarray | None = None
    theta_x: np.ndarray = field(init=False)

    def __post_init__(self):
        self.theta_x = sk.joint_angles(self.x_prime)

    def evaluate(self, actions: np.ndarray) -> Evaluation:
        h, w = self.hand, self.weights
        y, sd = self.evaluator.evaluate(actions)
        e = fitness(self.x_prime, self.theta_x, y, sd, w, h.joint_weights, h.angle_mask, h.task_mask)
        if w.w_smooth > 0 and self.previous is not None:
            e = e + w.w_smooth * np.mean(((actions - self.previous) * (1.0 / (h.upper - h.lower))) ** 2, axis=-1)
        return Evaluation(e, sd)

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        return self.evaluate(actions).fitness


class HybridPSO:
    """Algorithm 1: IK start, swarm in a clamped box around it, fitness E (eq. 3) from an evaluator.

    State kept between frames: the random generator and ``previous`` (the last best, seeded into the swarm).
    """

    def __init__(
        self,
        hand: HandModel,
        evaluator: Evaluator,
        weights: EnergyWeights | None = None,
        config: PSOConfig | None = None,
    ):
        self.hand = hand
        self.evaluator = evaluator
        self.w = weights or EnergyWeights()
        self.cfg = config or PSOConfig()
        self.rng = np.random.default_rng(self.cfg.seed)
        self.half = self.cfg.box_fraction * (hand.upper - hand.lower)
        for name, v in hand.mapping.pso_box.items():
            self.half[hand.actuator_names.index(name)] = v
        self.previous: np.ndarray | None = None

    def objective(self, x_prime: np.ndarray, weights: EnergyWeights | None = None) -> Objective:
        """E (eq. 3) for this frame's rescaled skeleton; ``weights`` default to this optimiser's."""
        return Objective(self.hand, self.evaluator, x_prime, weights or self.w, self.previous)

    def refine(
        self,
        x_prime: np.ndarray,
        center: np.ndarray,
        state: np.ndarray,
        weights: EnergyWeights | None = None,
        half: np.ndarray | None = None,
        hold: bool = False,
        deadline: float | None = None,
    ) -> HybridResult:
        """Optimise around ``center`` (the IK actions) from sim ``state``; x_prime is the rescaled skeleton.

        ``weights`` and ``half`` (the box half-width per actuator) override this optimiser's for this call
        only (the retargeter's E_task-only mode); nothing shared is changed.  ``hold`` (a grip to keep,
        held_object.GraspLatch): no gating, and the finger joints' box is centred on the previous best.
        ``deadline`` (``time.perf_counter`` seconds): the anytime form, see ``pso_minimize``.
        """
        h, cfg = self.hand, self.cfg
        half = self.half if half is None else half
        self.evaluator.set_state(state)
        f = self.objective(x_prime, weights)
        center = h.clip(center)
        at_center = f.evaluate(center[None])
        sd = at_center.aux[0]
        tips = h.task_mask[1:] > 0
        near_tips = int((sd[1:][tips] < f.weights.d_max).sum())
        if cfg.gate_state and hasattr(self.evaluator, "state_distances"):
            near_tips = max(near_tips, int((self.evaluator.state_distances()[1:][tips] < f.weights.d_max).sum()))
        gated = cfg.gating and near_tips <= cfg.gate_tips and not hold
        if hold and self.previous is not None:
            center = np.where(h.is_base, center, self.previous)
        swarm, iters = (cfg.gated_swarm, cfg.gated_iterations) if gated else (cfg.swarm, cfg.iterations)
        lo, hi = np.maximum(center - half, h.lower), np.minimum(center + half, h.upper)
        init = center[None]
        if cfg.seed_previous and self.previous is not None:
            init = np.stack([center, h.clip(np.clip(self.previous, lo, hi))])
        project = h.clip if len(h.couplings) else None
        res = pso_minimize(f.evaluate, lo, hi, cfg, self.rng, init, swarm, iters, deadline, project)
        self.previous = res.best.copy()
        return HybridResult(
            res.best,
            res.best_fitness,
            float(at_center.fitness[0]),
            res.iterations,
            1 + res.evaluations,
            gated,
            res.best_aux,
            sd.copy(),
            res.cut,
        )
