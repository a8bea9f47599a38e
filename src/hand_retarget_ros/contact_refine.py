"""Deterministic local minimisation of the Hybrid PSO's fitness E (eq. 3) around the IK solution.

The paper minimises E with a particle swarm (Algorithm 1).  In the kinematic evaluation E is a smooth
function of the actions wherever the set of fingertips within d_max (eq. 9) does not change, and its
terms are sums of squares: E_p (eq. 5) of keypoint residuals, E_a (eq. 9) of joint-angle residuals and
E_task (eq. 8) of the contact distances ``sd + grip_offset`` of the points within d_max.  So a
Levenberg-Marquardt step on those residuals, with the analytic site Jacobians, finds the minimum the swarm
samples for, at the cost of a few forward-kinematics calls and with no random seed.  Every step is
accepted only when it lowers E itself (:func:`hand_retarget_ros.energies.fitness`), so the result's E is
never above the IK solution's; it stays inside the same clamped box as the swarm.

What it cannot do is what the swarm can: jump a fingertip from outside d_max into it (E is flat outside),
or leave a basin.  ``RetargetConfig.optimizer`` selects ``pso`` (the paper), ``gn`` or ``gn+pso`` (the
swarm started from this result).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg import lapack

from . import skeleton as sk
from .energies import EnergyWeights, fitness
from .hand_model import HandModel
from .object_distance import signed_distance
from .sim import FULL_STATE, quat_to_mat
from .site_jacobian import SiteJacobian


@dataclass
class GNConfig:
    iterations: int = 8  # Levenberg-Marquardt steps (each one FK + Jacobians + one evaluation of E)
    damping: float = 1e-3  # initial λ, relative to the Gauss-Newton Hessian's diagonal
    tol: float = 1e-7  # stop when a step lowers E by less than this
    fd_step: float = 1e-4  # m, central differences of the signed distance (any object shape)
    move_base: bool = True  # also refine the global (base) DoFs

    def __post_init__(self):
        if not self.iterations >= 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        for name in ("damping", "tol", "fd_step"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")


@dataclass
class GNResult:
    actions: np.ndarray
    fitness: float
    fitness_start: float  # E at the start (the IK actions)
    iterations: int
    evaluations: int  # evaluations of E, the start included
    signed: np.ndarray  # (6,) signed distances of palm, thumb..pinky tips at ``actions``
    signed_start: np.ndarray


class ContactRefiner:
    """Levenberg-Marquardt on E (eq. 3) in the kinematic model, against the object where it is now."""

    def __init__(self, hand: HandModel, config: GNConfig | None = None):
        self.hand = hand
        self.cfg = config or GNConfig()
        self.data = mujoco.MjData(hand.model)
        self._jkp = SiteJacobian(hand, hand.kp_site_ids_filled)
        self._jtask = SiteJacobian(hand, hand.task_site_ids_filled)
        self._q0 = self.data.qpos.copy()
        self.obj_pos = np.zeros(3)
        self.obj_rot = np.eye(3)
        h = 0.5 * self.cfg.fd_step
        self._fd = np.concatenate([np.eye(3) * h, -np.eye(3) * h])  # (6, 3) probe offsets

    def set_state(self, state: np.ndarray) -> None:
        h = self.hand
        mujoco.mj_setState(h.model, self.data, np.asarray(state, float), FULL_STATE)
        self._q0 = self.data.qpos.copy()
        a = h.object_qposadr
        self.obj_pos = self._q0[a : a + 3].copy()
        self.obj_rot = quat_to_mat(self._q0[a + 3 : a + 7])

    def _fk(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h, d = self.hand, self.data
        d.qpos[:] = self._q0
        h.set_actions_qpos(d.qpos, actions)
        mujoco.mj_kinematics(h.model, d)
        return d.site_xpos[h.task_site_ids_filled].copy(), d.site_xpos[h.kp_site_ids_filled].copy()

    def signed_at(self, actions: np.ndarray) -> np.ndarray:
        """(6,) signed distances of palm, thumb..pinky tips at ``actions`` in the frame's state."""
        return self._signed(self._fk(actions)[0])

    def _signed(self, tp: np.ndarray) -> np.ndarray:
        h = self.hand
        return signed_distance(tp, h.object_shape, h.object_size, self.obj_pos, self.obj_rot)

    def _energy(self, x_prime, theta_x, y, sd, w, actions, previous) -> float:
        h = self.hand
        pen = self._signed(h.penetration.points(y))[None] if w.w_pen > 0 else None
        e = fitness(
            x_prime, theta_x, y[None], sd[None], w, h.joint_weights, h.angle_mask, h.task_mask, pen,
            h.penetration.clearance,
        )[0]
        if w.w_smooth > 0 and previous is not None:
            e += w.w_smooth * np.mean(((actions - previous) / (h.upper - h.lower)) ** 2)
        return float(e)

    def refine(
        self,
        x_prime: np.ndarray,
        start: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        weights: EnergyWeights,
        previous: np.ndarray | None = None,
        alternatives: tuple[np.ndarray, ...] = (),
    ) -> GNResult:
        """Minimise E from ``start`` inside [lower, upper] (call :meth:`set_state` first for the frame).

        ``alternatives`` (e.g. the previous frame's result) are evaluated too and the descent starts from the
        lowest E; ``previous`` enters only the optional smoothness term."""
        h, cfg, w = self.hand, self.cfg, weights
        theta_x = sk.joint_angles(x_prime)
        evals = 0
        best = None
        for k, cand in enumerate((start, *alternatives)):
            qc = np.clip(cand, lower, upper)
            tpc, yc = self._fk(qc)
            sdc = self._signed(tpc)
            ec = self._energy(x_prime, theta_x, yc, sdc, w, qc, previous)
            evals += 1
            if k == 0:
                e0, sd0 = ec, sdc.copy()
            if best is None or ec < best[0]:
                best = (ec, qc, tpc, yc, sdc)
        e, q, tp, y, sd = best
        free = upper > lower
        if not cfg.move_base:
            free &= ~h.is_base
        # constant residual scales (eq. 5, 8, 9): E ≈ |r|², hand extent frozen at the start
        ext = float(sk.hand_extent(x_prime) + sk.hand_extent(y))
        jw = h.joint_weights
        a_kp = np.sqrt(w.w_pose * w.w_p * jw / max(jw.sum(), 1e-12)) / ext  # (21,)
        am = h.angle_mask
        a_ang = np.sqrt(w.w_pose * w.w_a * am / max(am.sum(), 1.0)) / np.pi  # (15,)
        pw = np.array([w.w_palm] + [w.w_ee] * 5) * h.task_mask
        a_task = np.sqrt(w.w_task * pw / max(pw.sum(), 1e-12)) / (w.w_cost * w.d_max)  # (6,)
        a_smooth = np.sqrt(w.w_smooth / h.n_act) / (h.upper - h.lower) if previous is not None else None
        a_pen = np.sqrt(w.w_pen / max(len(h.penetration), 1)) / (w.w_cost * w.d_max)
        lam = cfg.damping
        it = 0
        for it in range(1, cfg.iterations + 1):  # noqa: B007 - it is the iteration count returned
            r, J = self._residuals(q, x_prime, theta_x, y, tp, sd, w, a_kp, a_ang, a_task, a_smooth, a_pen, previous)
            JtJ = J.T @ J
            g = J.T @ r
            improved = False
            for _ in range(4):  # raise λ until a step lowers E
                H = JtJ + lam * np.diag(np.diag(JtJ) + 1e-9)
                dq = lapack.dposv(H, g)[1]
                dq[~free] = 0.0
                q_new = np.clip(q + dq, lower, upper)
                tp_new, y_new = self._fk(q_new)
                sd_new = self._signed(tp_new)
                e_new = self._energy(x_prime, theta_x, y_new, sd_new, w, q_new, previous)
                evals += 1
                if e_new < e:
                    improved = e - e_new >= cfg.tol
                    q, tp, y, sd, e = q_new, tp_new, y_new, sd_new, e_new
                    lam = max(lam / 3.0, 1e-6)
                    break
                lam *= 4.0
            if not improved:
                break
        return GNResult(q, e, e0, it, evals, sd, sd0)

    def _residuals(self, q, x_prime, theta_x, y, tp, sd, w, a_kp, a_ang, a_task, a_smooth, a_pen, previous):
        """Residuals r (E ≈ |r|²) and dr/dq, rows: keypoints (21·3), angles (15), contacts (6), penetration,
        smoothness."""
        h, d = self.hand, self.data
        d.qpos[:] = self._q0  # FK of q: the data may hold a rejected trial step
        h.set_actions_qpos(d.qpos, q)
        mujoco.mj_kinematics(h.model, d)
        Jk = self._jkp(d, y)  # (3, 21, n)
        rows, jac = [], []
        # E_p: a_k (x'_k - y_k); d/dq = -a_k J_k, written as residual r with J = d(-r)/dq convention below
        rows.append((a_kp[:, None] * (x_prime - y)).T.reshape(-1))
        jac.append((Jk * a_kp[None, :, None]).reshape(3 * sk.N_JOINTS, -1))
        if w.w_a > 0 and w.w_pose > 0:
            theta_y = sk.joint_angles(y)
            g = _angle_gradient(y, theta_y)  # (15, 3 keypoints, 3)
            tri = sk.ANGLE_TRIPLETS
            # dθ/dq = sum over the angle's 3 keypoints of dθ/dp · J_p
            Jt = np.einsum("kic,ckin->kn", g, Jk[:, tri, :])
            rows.append(a_ang * (theta_x - theta_y))
            jac.append(a_ang[:, None] * Jt)
        if w.w_task > 0:
            active = (sd < w.d_max) & (a_task > 0)
            if w.one_sided:
                active &= sd + w.grip_offset > 0
            if active.any():
                grad = self._sd_gradient(tp)  # (6, 3)
                Jtask = self._jtask(d, tp)  # (3, 6, n)
                Js = np.einsum("ic,cin->in", grad, Jtask)
                scale = a_task * active
                rows.append(-scale * (sd + w.grip_offset))
                jac.append(scale[:, None] * Js)
        if w.w_pen > 0:
            pp = h.penetration
            pts = pp.points(y)
            spen = self._signed(pts)
            deep = spen < pp.clearance
            if deep.any():
                grad = self._sd_gradient(pts[deep])
                Jp = np.einsum("ic,cin->in", grad, pp.jacobian(Jk)[:, deep])
                rows.append(-a_pen * (pp.clearance[deep] - spen[deep]))
                jac.append(-a_pen * Jp)
        if a_smooth is not None and w.w_smooth > 0:
            rows.append(-a_smooth * (q - previous))
            jac.append(np.diag(a_smooth))
        # Gauss-Newton on |r - J dq|²: every block above is (target - model) with J = d(model)/dq
        return np.concatenate(rows), np.concatenate(jac, axis=0)

    def _sd_gradient(self, tp: np.ndarray) -> np.ndarray:
        """∇ of the signed distance at each point (K, 3), central differences (any shape)."""
        probes = tp[:, None, :] + self._fd[None]  # (K, 6, 3)
        s = self._signed(probes.reshape(-1, 3)).reshape(tp.shape[0], 6)
        return (s[:, :3] - s[:, 3:]) / self.cfg.fd_step


def _angle_gradient(p: np.ndarray, theta: np.ndarray, min_sin: float = 0.05) -> np.ndarray:
    """dθ/dp (15, 3, 3) of the joint angles θ (eq. 9) at their keypoints t0, t1, t2; θ is not differentiable
    at 0, where the gradient's 1/sin θ is capped (``min_sin``)."""
    tri = sk.ANGLE_TRIPLETS
    a = p[tri[:, 1]] - p[tri[:, 0]]
    b = p[tri[:, 2]] - p[tri[:, 1]]
    la = np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
    lb = np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-9)
    ua, ub = a / la, b / lb
    c = np.cos(theta)[:, None]
    s = np.maximum(np.sin(theta), min_sin)[:, None]
    # θ = arccos(ûa·ûb): dθ/da = -(ûb - c ûa) / (|a| s), dθ/db = -(ûa - c ûb) / (|b| s)
    da = -(ub - c * ua) / (la * s)
    db = -(ua - c * ub) / (lb * s)
    return np.stack([-da, da - db, db], axis=1)
