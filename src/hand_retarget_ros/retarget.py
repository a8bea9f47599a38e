"""One retargeting step, shared by the replay CLI and the live retarget node: IK, then (optionally)
Hybrid PSO (Algorithm 1) or plain PSO around the previous solution."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import skeleton as sk
from .energies import EnergyWeights
from .evaluation import MODES, make_evaluator
from .hand_model import HandModel
from .ik import IKConfig, IKSolver
from .pso import HybridPSO, PSOConfig

METHODS = ("ik", "pso", "hybrid")


@dataclass
class RetargetConfig:
    method: str = "hybrid"
    eval_mode: str = "kinematic"  # kinematic | physics (see evaluation.py for what each ignores)
    horizon: float = 0.1  # s simulated per particle in physics mode (the authors' 0.1 s)
    threads: int = 1  # rollout threads in physics mode
    pso: PSOConfig = field(default_factory=PSOConfig)
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    ik: IKConfig = field(default_factory=IKConfig)
    # E_task's penetration optimum; None = the authors' 4 mm in both modes.  (A deeper 12 mm kinematic
    # target, meant to squeeze harder under position control, measured no better: bench_experiment.py.)
    grip_offset: float | None = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {'|'.join(METHODS)}, got {self.method!r}")
        if self.eval_mode not in MODES:
            raise ValueError(f"eval_mode must be one of {'|'.join(MODES)}, got {self.eval_mode!r}")
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"horizon must be > 0, got {self.horizon}")
        if not self.threads >= 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        if self.grip_offset is not None and not np.isfinite(self.grip_offset):
            raise ValueError(f"grip_offset must be finite, got {self.grip_offset}")
        if self.grip_offset is None:
            self.grip_offset = 0.004
        self.weights.grip_offset = self.grip_offset


@dataclass
class StepResult:
    actions: np.ndarray
    ik_actions: np.ndarray | None
    scale: float
    ik_error: float
    fitness: float = float("nan")
    fitness_ik: float = float("nan")
    iterations: int = 0
    evaluations: int = 0
    gated: bool = False


class Retargeter:
    def __init__(self, hand: HandModel, cfg: RetargetConfig | None = None):
        self.hand = hand
        self.cfg = cfg or RetargetConfig()
        self.ik = IKSolver(hand, self.cfg.ik)
        self.pso = None
        if self.cfg.method != "ik":
            ev = make_evaluator(self.cfg.eval_mode, hand, self.cfg.horizon, self.cfg.threads)
            self.pso = HybridPSO(hand, ev, self.cfg.weights, self.cfg.pso)
        self.last: np.ndarray | None = None

    def reset(self) -> None:
        self.ik.reset()
        self.last = None

    def step(self, x_world: np.ndarray, state: np.ndarray | None) -> StepResult:
        """Retarget one valid skeleton (21, 3), world frame; ``state`` is the sim's full state now."""
        cfg = self.cfg
        if cfg.method == "pso":
            s = sk.scale_factor(x_world, self.hand.bone_lengths, self.hand.bone_mask)
            xp = sk.rescale(x_world, s)
            center = self.last if self.last is not None else self.ik.solve(x_world).actions
            r = self.pso.refine(xp, center, state)
            res = StepResult(r.actions, None, s, float("nan"), r.fitness, r.fitness_ik, r.iterations, r.evaluations,
                             r.gated)
        else:
            ik = self.ik.solve(x_world)
            res = StepResult(ik.actions, ik.actions, ik.scale, ik.error)
            if cfg.method == "hybrid":
                r = self.pso.refine(ik.x_prime, ik.actions, state)
                res.actions, res.fitness, res.fitness_ik = r.actions, r.fitness, r.fitness_ik
                res.iterations, res.evaluations, res.gated = r.iterations, r.evaluations, r.gated
        self.last = res.actions.copy()
        return res
