"""One retargeting path, shared by the replay CLI and the live retarget node: IK, then (optionally)
Hybrid PSO (Algorithm 1) or plain PSO around the previous solution (``Retargeter``)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from hand_retarget_ros.method.budget import CostModel, Deadline
from hand_retarget_ros.method.ik import IKConfig, IKSolver
from hand_retarget_ros.method.particles import MODES, KinematicEvaluator, PhysicsEvaluator, make_evaluator
from hand_retarget_ros.method.pso import HybridPSO, Objective, PSOConfig
from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.energies import EnergyWeights, disturbance_energy
from hand_retarget_ros.model.hand_model import HandModel
from hand_retarget_ros.model.held_object import ContactGroups, GraspLatch
from hand_retarget_ros.model.object_distance import ObjectSurface
from hand_retarget_ros.model.sim import FULL_STATE, STATE_QPOS, quat_to_mat

METHODS = ("ik", "pso", "hybrid")
#: the longest delay ``Retargeter.predict`` rolls a state forward over (s)
MAX_LOOKAHEAD_S = 0.2
#: the time kept for the check, as a multiple of its measured cost: room for the swarm's last iteration to overrun
#: and for the work around the rollouts (candidates, reach test), so the whole check fits when it can
CHECK_RESERVE = 1.25
#: a cut check shortens its horizon down to this share of ``verify_horizon`` before it drops candidates
MIN_HORIZON_FRACTION = 0.5
#: m, ``RetargetConfig.grip_offset``'s default in kinematic mode (the authors' 4 mm stays physics mode's)
KINEMATIC_GRIP_OFFSET = 0.012
#: the physics check's candidates, in the order a cut check keeps them
CHECK_PRIORITY = ("optimum", "grip", "ik", "previous")


def rollout_threads(threads: int) -> int:
    """``threads``, or for 0 one per CPU this process may use (its affinity: ``taskset`` counts), at most 4: the
    check has at most 4 candidates."""
    return threads if threads > 0 else max(1, min(4, len(os.sched_getaffinity(0))))


@dataclass
class RetargetConfig:
    method: str = "hybrid"
    eval_mode: str = "kinematic"  # kinematic | physics (see particles.py for what each ignores)
    horizon: float = 0.1  # s simulated per particle in physics mode (the authors' 0.1 s)
    threads: int = 0  # rollout threads of the physics evaluation and the check; 0 = rollout_threads()
    # the swarm smaller than the paper's 25 x 50 (PSOConfig's defaults): the physics check below picks the
    # answer, and 15 x 20 measured as well at a third of the cost (docs/retargeting.md "Grasps under noise")
    pso: PSOConfig = field(default_factory=lambda: PSOConfig(swarm=15, iterations=20))
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    ik: IKConfig = field(default_factory=IKConfig)
    # kinematic evaluation: a held object moves with the palm (held_object.py; not in the paper)
    carry_held: bool = True
    # hysteresis on the gate while the object is held (held_object.GraspLatch; not in the paper)
    hold: bool = False
    release_distance: float = 0.06  # m, every IK fingertip this far from the object ...
    release_frames: int = 10  # ... for this many frames lets the grip go
    # physics check of the kinematic optimiser's answer (not in the paper): the IK actions, this frame's
    # optimum, the previous answer and the previous grip on the IK's arm are each simulated for verify_horizon s
    # from the frame's state, and the one with the lowest E (+ the escape term below) after it is returned; 0 = off.
    # 0.15 s, not the authors' 0.1 s: it lifted more often under noise for 1.5x the check's cost (the tallies:
    # docs/retargeting.md "Grasps under noise"). 0.25 s lifted more of the larger hands' grasps offline but not
    # more live on one CPU, where its check is cut ("The check's horizon")
    verify_horizon: float = 0.15
    # s, the check's simulation step (None = the scene's): 8 ms lifted as 4 ms and 2 ms did at a fraction of the
    # cost, which is what lets the whole check fit a 60 Hz frame's budget; 12 ms lifted less (docs/retargeting.md
    # "per-frame budget")
    verify_timestep: float | None = 0.008
    # weight of the check's object-escape term (energies.disturbance_energy): a candidate whose rollout
    # pushes, rolls or drops the object away from the palm scores worse; 0 = the check ranks by E alone
    verify_disturb: float = 4.0
    # m: the check runs only while a task point (palm centre, fingertip) of the hand now or of a candidate is
    # this close to the object; farther, no candidate reaches it within the horizon and the swarm's answer stands
    verify_margin: float = 0.08
    # E_task's penetration optimum (m); None = 12 mm in kinematic mode, the authors' 4 mm in physics mode. Under
    # position control a target deeper in the object is a harder squeeze (fingertip stiffness times the depth);
    # with the physics check, 12 mm lifted as often on the default hand and more on every other one, under hpe
    # Shadow 19 against 15 of 24, Adroit 20 / 16, LEAP 15 / 14, clean Allegro 12 / 5 (docs/hands.md "Grip depth")
    grip_offset: float | None = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {'|'.join(METHODS)}, got {self.method!r}")
        if self.eval_mode not in MODES:
            raise ValueError(f"eval_mode must be one of {'|'.join(MODES)}, got {self.eval_mode!r}")
        if not (np.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"horizon must be > 0, got {self.horizon}")
        if not (np.isfinite(self.verify_horizon) and self.verify_horizon >= 0):
            raise ValueError(f"verify_horizon must be >= 0 (0 = off), got {self.verify_horizon}")
        if not (np.isfinite(self.verify_disturb) and self.verify_disturb >= 0):
            raise ValueError(f"verify_disturb must be >= 0, got {self.verify_disturb}")
        if not (np.isfinite(self.verify_margin) and self.verify_margin > 0):
            raise ValueError(f"verify_margin must be > 0, got {self.verify_margin}")
        if self.verify_timestep is not None and not (np.isfinite(self.verify_timestep) and self.verify_timestep > 0):
            raise ValueError(f"verify_timestep must be > 0, got {self.verify_timestep}")
        if not (np.isfinite(self.release_distance) and self.release_distance > 0):
            raise ValueError(f"release_distance must be > 0, got {self.release_distance}")
        if not self.release_frames >= 1:
            raise ValueError(f"release_frames must be >= 1, got {self.release_frames}")
        if not self.threads >= 0:
            raise ValueError(f"threads must be >= 0 (0 = one per CPU, at most 4), got {self.threads}")
        if self.grip_offset is not None and not np.isfinite(self.grip_offset):
            raise ValueError(f"grip_offset must be finite, got {self.grip_offset}")
        if self.grip_offset is None:
            self.grip_offset = KINEMATIC_GRIP_OFFSET if self.eval_mode == "kinematic" else 0.004
        self.weights.grip_offset = self.grip_offset


@dataclass
class Target:
    """One skeleton made ready for the optimiser (``Retargeter.prepare``)."""

    x_prime: np.ndarray  # (21, 3) rescaled skeleton (eq. 7), world frame
    center: np.ndarray  # where the swarm is centred: the IK actions (method pso: the previous solution)
    scale: float  # eq. 7's scale factor
    ik_error: float  # weighted RMS keypoint error of the IK solution (m); nan when IK did not run
    ik_actions: np.ndarray | None  # None when IK did not run (method pso after the first frame)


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
    signed: np.ndarray | None = None  # (6,) signed contact distances at ``actions`` (None without a PSO)
    checked: int = 0  # candidates the physics check simulated (0: no check)
    check_steps: int = 0  # the check's rollout length (steps)


class Retargeter:
    """The one retargeting path, used by the replay CLI and the live retarget node alike.

    Per valid skeleton: ``prepare`` (IK, or for method pso only eq. 7's rescale), then ``refine`` against the
    simulator's state (Algorithm 1: Hybrid PSO with fitness E of eq. 3, updates eq. 1-2); ``step`` is both.
    State kept between frames, the warm start: the IK solver's previous solution, the PSO's previous best
    and random generator, and the last returned actions.
    """

    def __init__(self, hand: HandModel, cfg: RetargetConfig | None = None):
        self.hand = hand
        self.cfg = cfg or RetargetConfig()
        self.ik = IKSolver(hand, self.cfg.ik)
        self.pso = None
        threads = rollout_threads(self.cfg.threads)
        if self.cfg.method != "ik":
            ev = make_evaluator(self.cfg.eval_mode, hand, self.cfg.horizon, threads, self.cfg.carry_held)
            self.pso = HybridPSO(hand, ev, self.cfg.weights, self.cfg.pso)
        self.verifier = None
        if self.pso is not None and self.cfg.verify_horizon > 0:
            self.verifier = PhysicsEvaluator(hand, self.cfg.verify_horizon, threads, self.cfg.verify_timestep)
            self._reach = KinematicEvaluator(hand)  # where the hand and the candidates are: does the check matter
        # s per candidate-step of the physics check, measured on the wall clock and in this thread's CPU time (the
        # CPU budget's unit; with rollout threads the calling thread only waits, and the wall clock governs)
        self.check_cost = CostModel()
        self.check_cpu_cost = CostModel()
        self._predictor: PhysicsEvaluator | None = None  # built on the first ``predict``
        self.last: np.ndarray | None = None
        self.latch = GraspLatch(self.cfg.release_distance, self.cfg.release_frames)
        self._groups = ContactGroups(hand) if self.cfg.hold else None
        self._contact_data = mujoco.MjData(hand.model) if self.cfg.hold else None
        self.holding = False

    def _touching(self, state: np.ndarray) -> np.ndarray:
        """(6,) palm, thumb..little touching the object in the sim ``state``."""
        m, d = self.hand.model, self._contact_data
        mujoco.mj_setState(m, d, np.asarray(state, float), FULL_STATE)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        return self._groups.in_contact(d)

    def reset(self) -> None:
        """Forget the warm start (a new episode)."""
        self.ik.reset()
        self.last = None
        self.latch.reset()
        if self.pso is not None:
            self.pso.previous = None

    def object_gap(self, x_world: np.ndarray, state: np.ndarray | None) -> float:
        """The skeleton's nearest fingertip to the object's bounding sphere in the sim ``state`` (m; inf without
        a state or an object): what the IK's ``angle_weights`` blend on."""
        return self._gap(x_world, self.object_surface(state))

    def _gap(self, x_world: np.ndarray, surface: ObjectSurface | None) -> float:
        if surface is None:
            return np.inf
        h = self.hand
        tips = x_world[sk.TIPS[h.kp_mask[sk.TIPS]]]
        return float(np.sqrt(((tips - surface.pos) ** 2).sum(-1)).min() - h.model.geom_rbound[h.object_geom])

    def object_surface(self, state: np.ndarray | None) -> ObjectSurface | None:
        """The object where the sim ``state`` has it (None without a state or an object): what the IK's
        ``contact_targets`` measure against."""
        h = self.hand
        if state is None or h.object_body < 0:
            return None
        a = STATE_QPOS + h.object_qposadr
        return ObjectSurface(h.object_shape, h.object_size, state[a : a + 3].copy(), quat_to_mat(state[a + 3 : a + 7]))

    def prepare(self, x_world: np.ndarray, state: np.ndarray | None = None) -> Target:
        """IK of one valid skeleton (21, 3), world frame, ``state`` the sim's (for :meth:`object_gap` and
        :meth:`object_surface`); method pso: eq. 7's targets as the IK computes them (``IKSolver.targets``) around
        the previous solution (IK only for the first frame).  Raises ValueError on a degenerate skeleton."""
        surface = self.object_surface(state)
        gap = self._gap(x_world, surface)
        if self.cfg.method == "pso":
            if self.last is None:
                ik = self.ik.solve(x_world, object_gap=gap, surface=surface)
                return Target(ik.x_prime, ik.actions, ik.scale, float("nan"), None)
            s, xp = self.ik.targets(x_world, gap, surface)  # eq. 7 as the IK's (its scale window, its centre)
            return Target(xp, self.last, s, float("nan"), None)
        ik = self.ik.solve(x_world, object_gap=gap, surface=surface)
        return Target(ik.x_prime, ik.actions, ik.scale, ik.error, ik.actions)

    def refine(
        self,
        target: Target,
        state: np.ndarray | None,
        task_only: bool = False,
        deadline: Deadline | None = None,
    ) -> StepResult:
        """Hybrid PSO (Algorithm 1) or PSO around ``target.center`` against the sim's full ``state``.

        Method ik, or no state to evaluate against: the centre itself.  ``task_only`` (no hand seen): E_task
        only (ω_pose = 0 in eq. 3) around the last returned actions, global (base) DoFs held.
        ``deadline`` (live): the anytime form.  Time for the physics check is kept first, at its measured cost;
        the swarm iterates in what is left; the check is then cut to what still fits (``_fit_check``).  The
        deadline records what was cut.  None: the full work (replay).
        """
        center = self.last if task_only and self.last is not None else target.center
        res = StepResult(center, target.ik_actions, target.scale, target.ik_error)
        if self.pso is not None and state is not None:
            weights = half = None
            if task_only:
                weights = replace(self.pso.w, w_pose=0.0)
                half = np.where(self.hand.is_base, 0.0, self.pso.half)
            hold = False
            if self.cfg.hold and not task_only:
                self.pso.evaluator.set_state(state)
                ik_sd = self.pso.objective(target.x_prime).evaluate(self.hand.clip(target.center)[None]).aux[0]
                hold = self.latch.update(self._touching(state), ik_sd, self.hand.task_mask[1:])
            self.holding = hold
            check = self.verifier is not None and not task_only
            pso_deadline, near = None, False
            if deadline is not None:
                wall, cpu = deadline.wall_left(), deadline.cpu_left()
                if check and self.check_cost.value is not None:
                    near = self._near(state, self._candidates(target)[0])
                    if near:
                        units = CHECK_RESERVE * self.verifier.nstep * 4
                        wall -= units * self.check_cost.value
                        cpu -= units * (self.check_cpu_cost.value or 0.0)
                pso_deadline = time.perf_counter() + min(wall, cpu)
            r = self.pso.refine(target.x_prime, center, state, weights, half, hold, pso_deadline)
            if r.cut and deadline is not None:
                deadline.note("iterations")
            res.actions, res.fitness, res.fitness_ik, res.signed = r.actions, r.fitness, r.fitness_ik, r.signed
            res.iterations, res.evaluations, res.gated = r.iterations, r.evaluations, r.gated
            if check:
                self._verify(res, target, state, weights, deadline, near)
        self.last = res.actions.copy()
        return res

    def _candidates(self, target: Target, optimum: np.ndarray | None = None) -> tuple[np.ndarray, list[str]]:
        """The physics check's candidates, each distinct one once, in this order: the IK actions, this frame's
        optimum, the previous answer (its global DoFs within the swarm's box around the IK), and the previous
        answer's fingers on the IK's global DoFs (a grip that follows the operator's arm)."""
        h = self.hand
        ik = h.clip(target.center)
        cands, names = [ik], ["ik"]
        if optimum is not None:
            cands, names = [ik, optimum], ["ik", "optimum"]
        if self.last is not None:
            # the previous answer's global DoFs kept within the swarm's box around this frame's IK: a previous
            # answer that keeps winning must not hold the hand where the operator's arm no longer is
            half = self.pso.half[h.is_base]
            base = np.clip(self.last[h.is_base], ik[h.is_base] - half, ik[h.is_base] + half)
            previous = self.last.copy()
            previous[h.is_base] = base
            cands += [previous, np.where(h.is_base, ik, self.last)]
            names += ["previous", "grip"]
        c = np.stack(cands)
        # the first of each group of equal rows, in order (np.unique(axis=0) sorts rows: 8x the time for 4 rows)
        same = (c[:, None, :] == c[None, :, :]).all(-1)
        keep = np.flatnonzero(~np.tril(same, -1).any(1))
        return c[keep], [names[i] for i in keep]

    def _near(self, state: np.ndarray, c: np.ndarray) -> bool:
        """Whether the check matters: the hand now, or a candidate, within ``verify_margin`` of the object."""
        self._reach.set_state(state)
        return min(self._reach.state_distances().min(), self._reach.evaluate(c)[1].min()) < self.cfg.verify_margin

    def _fit_check(
        self, c: np.ndarray, names: list[str], deadline: Deadline
    ) -> tuple[np.ndarray, list[str], int] | None:
        """The candidates and rollout length the time left affords, at the check's measured cost: the full check;
        else a shorter horizon (down to ``MIN_HORIZON_FRACTION``); else, at that horizon, the candidates in the
        order optimum, arm-following grip, IK, previous; None when fewer than two fit (no check)."""
        k = self.verifier.nstep
        if deadline.check_at is None:
            units = min(
                self.check_cost.affordable(deadline.wall_left()), self.check_cpu_cost.affordable(deadline.cpu_left())
            )
        else:  # the check's own window, on the wall clock (BudgetConfig.check_latency_ms)
            units = self.check_cost.affordable(deadline.check_left())
        if units >= len(c) * k:
            return c, names, k
        deadline.note("horizon")
        kmin = max(1, math.ceil(k * MIN_HORIZON_FRACTION))
        if units >= len(c) * kmin:
            return c, names, int(units // len(c))
        m = int(units // kmin)
        if m < 2:
            deadline.note("check")
            return None
        deadline.note("candidates")
        keep = sorted([names.index(n) for n in CHECK_PRIORITY if n in names][:m])
        return c[keep], [names[i] for i in keep], kmin

    def verify_scores(
        self,
        target: Target,
        state: np.ndarray,
        candidates: np.ndarray,
        weights: EnergyWeights | None = None,
        nstep: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """What the physics check ranks candidates (N, n_act) by: E (eq. 3) after ``verify_horizon`` s of
        simulation from ``state`` (``nstep`` steps: a cut horizon), plus ``verify_disturb`` times the escape term of
        how far the object got away from the palm in the rollout; and the signed distances (N, 6) after it."""
        self.verifier.set_state(state)
        w = weights or self.pso.w
        ev = Objective(self.hand, _Steps(self.verifier, nstep), target.x_prime, w, self.pso.previous)
        ev = ev.evaluate(candidates)
        score = ev.fitness
        if self.cfg.verify_disturb > 0:
            moved = self.verifier.object_disturbance(len(candidates))
            score = score + self.cfg.verify_disturb * disturbance_energy(moved, w)
        return score, ev.aux

    def _verify(
        self, res: StepResult, target: Target, state: np.ndarray, weights, deadline=None, near: bool = False
    ) -> None:
        """The candidate (``_candidates``) that scores lowest after a physics rollout; the swarm's optimum
        unchecked while the hand is beyond ``verify_margin`` of the object.  With a ``deadline``, what fits.
        ``near``: already known near (``refine`` tested the candidates without the optimum)."""
        c, names = self._candidates(target, res.actions)
        if not near and not self._near(state, c):
            return
        k = None
        if deadline is not None:
            fit = self._fit_check(c, names, deadline)
            if fit is None:
                return
            c, names, k = fit
        t0, c0 = time.perf_counter(), time.thread_time()
        score, signed = self.verify_scores(target, state, c, weights, k)
        steps = self.verifier.nstep if k is None else k
        self.check_cost.update(time.perf_counter() - t0, len(c) * steps)
        self.check_cpu_cost.update(time.thread_time() - c0, len(c) * steps)
        i = int(np.argmin(score))
        res.actions, res.signed = c[i].copy(), signed[i]
        res.evaluations += len(c)
        res.checked, res.check_steps = len(c), steps
        self.pso.previous = res.actions.copy()

    def predict(self, state: np.ndarray, schedule: Sequence[tuple[float, np.ndarray]]) -> np.ndarray:
        """The sim's full ``state`` rolled forward through ``schedule``, ``(seconds, actions)`` segments in order
        (in_flight.InFlight.schedule: the commands the sim follows until a live answer lands), at most
        ``MAX_LOOKAHEAD_S`` in all: what an answer computed now will meet (delay compensation, not in the paper)."""
        if self._predictor is None:
            self._predictor = PhysicsEvaluator(self.hand, MAX_LOOKAHEAD_S, 1, self.cfg.verify_timestep)
        p = self._predictor
        dt, most = p.model.opt.timestep, int(round(MAX_LOOKAHEAD_S / p.model.opt.timestep))
        end = done = 0
        for seconds, actions in schedule:  # each segment ends on the step nearest its end: no rounding drift
            end += seconds
            k = min(most, int(round(end / dt))) - done
            if k < 1:
                continue
            p.set_state(state)
            state = p.raw_rollout(self.hand.clip(np.asarray(actions, float))[None], k)[0]
            done += k
        return state

    def step(self, x_world: np.ndarray, state: np.ndarray | None) -> StepResult:
        """Retarget one valid skeleton (21, 3), world frame; ``state`` is the sim's full state now."""
        return self.refine(self.prepare(x_world, state), state)

    def rebuild(self, cfg: RetargetConfig) -> Retargeter:
        """A retargeter for a new configuration that keeps this one's warm start (IK solver state, PSO
        previous best, last actions); this one is closed."""
        new = Retargeter(self.hand, cfg)
        if cfg.ik == self.cfg.ik:
            new.ik = self.ik
        new.last = self.last
        new.check_cost, new.check_cpu_cost = self.check_cost, self.check_cpu_cost
        if new.pso is not None and self.pso is not None:
            new.pso.previous = self.pso.previous
        self.close()
        return new

    def close(self) -> None:
        """Release the evaluator's resources (physics mode: the rollout thread pool)."""
        for ev in (self.pso.evaluator if self.pso is not None else None, self.verifier, self._predictor):
            close = getattr(ev, "close", None)
            if close is not None:
                close()


class _Steps:
    """An evaluator whose rollouts run ``nstep`` steps (None: its horizon's): a cut physics check."""

    def __init__(self, ev: PhysicsEvaluator, nstep: int | None):
        self.ev, self.nstep = ev, nstep

    def evaluate(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.ev.evaluate(actions, self.nstep)
