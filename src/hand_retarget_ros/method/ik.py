"""IK baseline: 21-joint skeleton -> actions (joint targets) of a hand model.

Global pose from the wrist and palm (Kabsch on wrist + MCPs), then damped least squares on all
keypoints (weighted as in E_p, eq. 5), warm-started from the previous frame, clamped to the joint
limits.  Jacobians: :class:`~hand_retarget_ros.model.site_jacobian.SiteJacobian`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.linalg import lapack

from hand_retarget_ros.model import skeleton as sk
from hand_retarget_ros.model.hand_model import BASE_JOINTS, HandModel
from hand_retarget_ros.model.object_distance import ObjectSurface
from hand_retarget_ros.model.site_jacobian import SiteJacobian


@dataclass
class IKConfig:
    iterations: int = 3  # DLS iterations per frame when warm-started
    cold_iterations: int = 30  # first frame / after a jump
    damping: float = 1e-4
    tolerance: float = 2e-4  # stop when the largest step is below this (rad or m)
    jump_threshold: float = 0.05  # m of wrist motion that triggers a cold start
    restarts: int = 4  # on a cold start with error above restart_error: random restarts of the fingers
    restart_error: float = 0.002  # m
    bone_weight: float = 2.0  # weight of the bone-direction residuals relative to E_p's unit joint weight
    angle_weight: float = 1.0  # weight of the flexion-angle residuals (E_a-like, eq. 9); docs/retargeting.md
    # thumb-tip -> fingertip vectors of x' (eq. 7) as residuals (DexPilot-style), each weighted
    # pinch_weight * (1 - d / pinch_distance)^2 for the human's thumb-finger distance d < pinch_distance
    pinch_weight: float = 0.0
    pinch_distance: float = 0.1  # m
    # joints at a limit that the step pushes outwards are held there and the step re-solved for the others
    # (an active set), instead of clamping the full step: see IKSolver._bounded_step. It brings the IK's thumb to
    # the operator's on the Shadow and Adroit, and with the scene's contact model they grasp more (docs/hands.md)
    active_set: bool = True
    # the hand YAML's ik_angle_weights apply in full while the input's nearest fingertip is at least
    # angle_weights_far (m) from the object's bounding sphere, not at all within angle_weights_near: away from the
    # object the robot's fingers bend as the human's do, at the grasp they go where the human's tips are
    angle_weights_near: float = 0.10
    angle_weights_far: float = 0.20
    # near the object, a fingertip target that eq. 7's rescale puts farther from the object's surface than the
    # human's own tip is moved along the surface normal to the human's distance: in full while the human's tip is
    # within tip_contact_distance (m) of the surface, fading out at twice that; 0 = off (not in the paper)
    tip_contact_distance: float = 0.04
    # eq. 7's s is the median of the last scale_window frames' ratios, not the frame's own: the operator's bones keep
    # their lengths, but an HPE's do not (under the hpe noise model the per-frame s spans 0.77-1.13 on one grasp of
    # the default hand); 1 = the frame's own, as in the paper
    scale_window: int = 30
    # eq. 7's rescale of a hand larger than the operator's (s > 1) is about the object's centre instead of the wrist
    # while the input's nearest fingertip is within object_scale_near (m) of the object's bounding sphere, blended
    # back to the wrist by object_scale_far: the hand keeps its palm s times as far from the object as the human's,
    # with room for its longer fingers (not in the paper; docs/hands.md)
    object_scale: bool = True
    object_scale_near: float = 0.05
    object_scale_far: float = 0.15
    seed: int = 0

    def __post_init__(self):
        if not (isinstance(self.scale_window, (int, np.integer)) and self.scale_window >= 1):
            raise ValueError(f"scale_window must be an integer >= 1, got {self.scale_window}")
        for name in ("iterations", "cold_iterations", "restarts"):
            v = getattr(self, name)
            if not v >= 0:
                raise ValueError(f"{name} must be >= 0, got {v}")
        for name in ("damping", "tolerance", "restart_error", "bone_weight", "angle_weight", "pinch_weight"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not (np.isfinite(self.jump_threshold) and self.jump_threshold > 0):
            raise ValueError(f"jump_threshold must be > 0, got {self.jump_threshold}")
        if not (np.isfinite(self.tip_contact_distance) and self.tip_contact_distance >= 0):
            raise ValueError(f"tip_contact_distance must be finite and >= 0, got {self.tip_contact_distance}")
        if not (np.isfinite(self.pinch_distance) and self.pinch_distance > 0):
            raise ValueError(f"pinch_distance must be > 0, got {self.pinch_distance}")
        if not (0 <= self.object_scale_near < self.object_scale_far < np.inf):
            raise ValueError(
                "need 0 <= object_scale_near < object_scale_far (finite), got "
                f"{self.object_scale_near} and {self.object_scale_far}"
            )
        if not (0 <= self.angle_weights_near < self.angle_weights_far < np.inf):
            raise ValueError(
                "need 0 <= angle_weights_near < angle_weights_far (finite), got "
                f"{self.angle_weights_near} and {self.angle_weights_far}"
            )


@dataclass
class IKResult:
    actions: np.ndarray
    scale: float
    x_prime: np.ndarray  # rescaled input (eq. 7)
    keypoints: np.ndarray  # model keypoints at the solution
    error: float  # weighted RMS keypoint error (m)
    iterations: int


class IKSolver:
    """Stateful (warm-started) IK for one hand model; reuses one MjData."""

    def __init__(self, hand: HandModel, config: IKConfig | None = None):
        self.hand = hand
        self.cfg = config or IKConfig()
        m = hand.model
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = m.qpos0
        self._jac = SiteJacobian(hand, hand.kp_site_ids_filled)
        self.w = np.sqrt(hand.joint_weights)  # per-keypoint residual weights
        reg = np.zeros(hand.n_act)
        for n, v in hand.mapping.ik_regularize.items():
            reg[hand.actuator_names.index(n)] = v
        self.reg = reg
        self.has_base = all(n in hand.base_idx for n in BASE_JOINTS)
        if self.has_base:
            self.base_cols = np.array([hand.base_idx[n] for n in BASE_JOINTS])
            self.base_anchor_body = m.jnt_bodyid[hand.act_joint_ids[self.base_cols[3]]]
        self.palm_idx = sk.PALM_JOINTS[hand.kp_mask[sk.PALM_JOINTS]]
        self._palm: tuple[np.ndarray, np.ndarray] | None = None
        self.prev: np.ndarray | None = None
        self.prev_wrist: np.ndarray | None = None
        self._scales: deque[float] = deque(maxlen=self.cfg.scale_window)
        self.rng = np.random.default_rng(self.cfg.seed)
        self.keep = hand.is_base | (reg > 0)  # restarts re-seed the fingers only
        # E_p (eq. 5) and the bone-direction term are quadratic in the keypoints with a constant metric:
        # sum_k w_k |x'_k - y_k|^2 + bone_weight * sum_b |L_b x^_b - (y_child - y_parent)|^2; C1 is its 21 x 21
        # Hessian in the keypoints (the same for x, y and z)
        inc = np.zeros((sk.N_JOINTS - 1, sk.N_JOINTS))
        inc[np.arange(sk.N_JOINTS - 1), sk.BONE_CHILD] = 1.0
        inc[np.arange(sk.N_JOINTS - 1), sk.PARENT[sk.BONE_CHILD]] = -1.0
        self._bone_inc_w = self.cfg.bone_weight * hand.bone_mask[:, None] * inc  # (20, 21), weighted
        self._metric = np.diag(self.w**2) + inc.T @ self._bone_inc_w
        # the thumb-tip -> fingertip vectors (p_f - p_thumb) of the fingers the hand has: (n_pairs, 21) incidence
        fingers = sk.TIPS[1:][hand.kp_mask[sk.TIPS[1:]]] if hand.kp_mask[sk.TIPS[0]] else sk.TIPS[:0]
        self._pinch_inc = np.zeros((len(fingers), sk.N_JOINTS))
        self._pinch_inc[np.arange(len(fingers)), fingers] = 1.0
        self._pinch_inc[:, sk.TIPS[0]] = -1.0
        self._angle_len = float(hand.bone_lengths[hand.bone_mask].mean())  # turns angle residuals into metres
        self._angle_w2_near = self.cfg.angle_weight * hand.angle_mask
        self._angle_w2 = self._angle_w2_near.copy()  # away from the object
        for f, v in hand.mapping.ik_angle_weights.items():  # a robot thumb unlike the human's (docs/hands.md)
            self._angle_w2[sk.ANGLE_FINGER == sk.FINGERS.index(f)] *= v
        # d f / d keypoints as a (15, xyz · 21) matrix, filled through one flat index per iteration: angle k's
        # coefficients on its keypoints t0, t1, t2 (ANGLE_TRIPLETS), each for x, y, z
        tri = sk.ANGLE_TRIPLETS
        k, c = np.arange(sk.N_ANGLES)[:, None, None], np.arange(3)[None, None, :]
        self._angle_idx = (k * 3 * sk.N_JOINTS + c * sk.N_JOINTS + tri[:, :, None]).reshape(-1)
        self._angle_coef = np.zeros(sk.N_ANGLES * 3 * sk.N_JOINTS)

    def reset(self) -> None:
        self._palm = None
        self._scales.clear()
        self.prev = None
        self.prev_wrist = None

    def _fk(self, q: np.ndarray) -> np.ndarray:
        self.hand.set_actions_qpos(self.data.qpos, q)
        mujoco.mj_kinematics(self.hand.model, self.data)
        return self.data.site_xpos[self.hand.kp_site_ids_filled]

    def _jacobian(self, p: np.ndarray) -> np.ndarray:
        """(3·21, n_act) positional Jacobian of the keypoints, rows ordered (xyz, keypoint)."""
        return self._jac(self.data, p).reshape(3 * sk.N_JOINTS, -1)

    def _palm_local(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Palm points (wrist + MCPs) relative to the base hinge anchor, base unrotated, from the FK
        in ``self.data`` (computed at ``q``); and the anchor's offset from the base slides."""
        b = self.base_cols
        anchor = self.data.xanchor[self.hand.act_joint_ids[b[3]]]
        p = self.data.site_xpos[self.hand.kp_site_ids_filled[self.palm_idx]]
        return (p - anchor) @ euler_zyx_to_matrix(q[b[3:]]), anchor - q[b[:3]]

    def _init_base(self, q: np.ndarray, xp: np.ndarray) -> np.ndarray:
        """Rigidly align the model's palm (wrist + MCPs) to the target: Kabsch, then z-y-x Euler.
        The palm's local shape comes from the previous frame's FK when warm (it only changes with the
        wrist joints, and this is an initialiser that DLS refines)."""
        hand = self.hand
        if self._palm is None:
            self._fk(q)
            self._palm = self._palm_local(q)
        local, off = self._palm
        b = self.base_cols
        anchor = q[b[:3]] + off
        tgt = xp[self.palm_idx]
        lc, tc = local.mean(0), tgt.mean(0)
        h = (local - lc).T @ (tgt - tc)
        u, _, vt = np.linalg.svd(h)
        dfix = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
        r = vt.T @ dfix @ u.T
        q = q.copy()
        q[b[3:]] = matrix_to_euler_zyx(r)
        q[b[:3]] += (tc - r @ lc) - anchor
        return hand.clip(q)

    def scale(self, x: np.ndarray) -> float:
        """Eq. 7's scale factor for the skeleton ``x``: the median of the model-to-input bone length ratio
        (:func:`~hand_retarget_ros.model.skeleton.scale_factor`) over this and the previous frames, up to
        ``IKConfig.scale_window`` of them (since :meth:`reset`)."""
        self._scales.append(sk.scale_factor(x, self.hand.bone_lengths, self.hand.bone_mask))
        return float(np.median(self._scales))

    def angle_weights(self, object_gap: float = np.inf) -> np.ndarray:
        """(15,) weights of the flexion-angle terms when the input's nearest fingertip is ``object_gap`` (m) from
        the object's bounding sphere: the hand YAML's ``ik_angle_weights`` blended out between ``angle_weights_far``
        and ``angle_weights_near``."""
        t = _far_share(object_gap, self.cfg.angle_weights_near, self.cfg.angle_weights_far)
        return self._angle_w2_near + t * (self._angle_w2 - self._angle_w2_near)

    def rescale(self, x: np.ndarray, s: float, object_gap: float, surface: ObjectSurface | None) -> np.ndarray:
        """Eq. 7's x' = c + s·(x - c) of the input ``x`` (21, 3) for the scale factor ``s``. The centre c is the wrist
        (:func:`~hand_retarget_ros.model.skeleton.rescale`), except for a hand larger than the operator's (s > 1)
        near the ``surface``: with the input's nearest fingertip ``object_gap`` (m) from the object's bounding sphere,
        c moves from the wrist at ``IKConfig.object_scale_far`` to the object's centre at ``object_scale_near``.

        About the wrist, a larger hand's palm lands where the human's palm is, as close to the object, and its longer
        fingers cannot wrap it (on the Allegro, 1.24 times the operator's size, the index and middle tips stayed
        25-80 mm off a 35 mm ball). About the object the palm keeps s times the human's distance from it, in the
        human's direction. A smaller hand keeps the wrist: about the object its palm would be drawn into it."""
        cfg = self.cfg
        if not cfg.object_scale or surface is None or s <= 1.0:
            return sk.rescale(x, s)
        t = 1.0 - _far_share(object_gap, cfg.object_scale_near, cfg.object_scale_far)
        if t == 0.0:
            return sk.rescale(x, s)
        c = (1.0 - t) * x[0] + t * surface.pos
        return c + s * (x - c)

    def contact_targets(self, x: np.ndarray, xp: np.ndarray, surface: ObjectSurface | None) -> np.ndarray:
        """``xp``, eq. 7's rescale of the input ``x``, with each fingertip no farther from the object's ``surface``
        than the input's own tip (``IKConfig.tip_contact_distance``). Eq. 7 scales about the wrist, so a hand larger
        than the operator's gets the tips of a grasp off the object; a smaller one gets them inside, and keeps them."""
        dc = self.cfg.tip_contact_distance
        if surface is None or dc <= 0:
            return xp
        tips = sk.TIPS
        human, scaled = surface.distance(x[tips]), surface.distance(xp[tips])
        shift = np.clip(scaled - human, 0.0, None) * np.clip(2.0 - human / dc, 0.0, 1.0)
        if not shift.any():
            return xp
        out = xp.copy()
        out[tips] -= shift[:, None] * surface.normal(xp[tips])
        return out

    def targets(
        self, x: np.ndarray, object_gap: float = np.inf, surface: ObjectSurface | None = None
    ) -> tuple[float, np.ndarray]:
        """Eq. 7 for the skeleton ``x`` (21, 3): its scale factor (:meth:`scale`, which counts this frame) and the
        rescaled keypoints x' (:meth:`rescale`, then :meth:`contact_targets`), which the IK and E_pose aim at."""
        s = self.scale(x)
        return s, self.contact_targets(x, self.rescale(x, s, object_gap, surface), surface)

    def solve(
        self,
        x: np.ndarray,
        warm: np.ndarray | None = None,
        object_gap: float = np.inf,
        surface: ObjectSurface | None = None,
    ) -> IKResult:
        """Retarget one skeleton ``x`` (21, 3), world frame, metres; ``object_gap``: see :meth:`angle_weights`
        (inf: no object known); ``surface``: the object now, for :meth:`contact_targets` (None: no object known)."""
        hand, cfg = self.hand, self.cfg
        aw2 = self.angle_weights(object_gap)
        s, xp = self.targets(x, object_gap, surface)
        q = warm if warm is not None else self.prev
        cold = q is None or self.prev_wrist is None or np.linalg.norm(xp[0] - self.prev_wrist) > cfg.jump_threshold
        if q is None:
            q = hand.neutral_actions.copy()
        q = np.array(q, dtype=float)
        q, p, err, it = self._descend(q, xp, cfg.cold_iterations if cold else cfg.iterations, aw2)
        if cold:  # a cold start may land in the wrong one of two thumb/finger solutions: restart
            for i in range(cfg.restarts):
                if err <= cfg.restart_error:
                    break
                frac = (0.02, 0.5, 0.98)[i] if i < 3 else self.rng.random(hand.n_act)  # low, mid, high, random
                q0 = hand.lower + frac * (hand.upper - hand.lower)
                q0[self.keep] = q[self.keep]
                cand = self._descend(q0, xp, cfg.cold_iterations, aw2)
                if cand[2] < err:
                    q, p, err, it = cand
        self.prev, self.prev_wrist = q.copy(), xp[0].copy()
        return IKResult(q, s, xp, p, err, it)

    def _bounded_step(self, H: np.ndarray, g: np.ndarray, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The Gauss-Newton step ``dq = H^-1 g`` with the joints that sit at a limit and that it pushes further out
        held fixed, re-solved on the others (up to three rounds: a re-solved step may push another joint out).
        Clamping the full step instead keeps the other joints' share of it, which was computed as if the held
        joints had moved: the iteration then stalls short of the constrained minimum. On the Shadow's thumb, with
        THJ3, THJ2, THJ1 and THJ0 at their limits at the grasp, it left THJ4 at -0.83 rad where the objective's
        minimum along THJ4 is at -0.3, with the thumb tip 35 mm from the input's instead of 11 mm (docs/hands.md).
        A projected Gauss-Newton step on E_p (eq. 5) and the IK's other terms, within the joint box."""
        hand = self.hand
        at_lo, at_hi = q <= hand.lower, q >= hand.upper
        fixed = np.zeros(q.shape, bool)
        for _ in range(3):
            out = ~fixed & ((at_lo & (dq < 0)) | (at_hi & (dq > 0)))
            if not out.any():
                break
            fixed |= out
            free = ~fixed
            dq = np.zeros_like(dq)
            if not free.any():  # every joint at a limit the step pushes against (a hand at rest on its limits)
                break
            dq[free] = lapack.dposv(H[np.ix_(free, free)], g[free])[1]
        return dq

    def pinch_weights(self, xp: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """Weights of the thumb-tip -> fingertip residuals for the rescaled input ``xp`` (eq. 7), one per finger
        the hand has: ``pinch_weight * (1 - d / pinch_distance)^2`` for the input's thumb-finger tip distance d,
        0 beyond ``pinch_distance``. As in DexPilot, a thumb the hand cannot place where the human's is (its
        base sits elsewhere, its links differ) is still placed against the fingertips the human's opposes, the
        more so the closer they are. ``v``: the input's thumb-to-fingertip vectors, when already computed."""
        v = self._pinch_inc @ xp if v is None else v
        d = np.sqrt((v * v).sum(-1))
        return self.cfg.pinch_weight * np.clip(1.0 - d / self.cfg.pinch_distance, 0.0, None) ** 2

    def _descend(
        self, q: np.ndarray, xp: np.ndarray, n_it: int, angle_w2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, int]:
        """Kabsch base alignment, then ``n_it`` damped Gauss-Newton steps on E_p (eq. 5) + the bone-direction
        and flexion-angle terms (``IKConfig.bone_weight``, ``angle_weight``) and the thumb-to-fingertip vectors
        (``pinch_weight``, :meth:`pinch_weights`)."""
        hand, cfg = self.hand, self.cfg
        if self.has_base:
            q = self._init_base(q, xp)
        q_ref = hand.neutral_actions
        w2 = self.w**2
        child, parent = sk.BONE_CHILD, sk.PARENT[sk.BONE_CHILD]
        # target bones: the input's directions at the model's lengths (scale-free, eq. 7 not needed)
        tb = xp[child] - xp[parent]
        tb *= (hand.bone_lengths / np.maximum(np.sqrt((tb * tb).sum(-1)), 1e-9))[:, None]
        use_angles = cfg.angle_weight > 0
        if use_angles:
            f_in = _chords(xp)[0]
        metric, pinch = self._metric, self._pinch_inc
        tv = pinch @ xp  # the human's thumb-to-fingertip vectors
        wp = self.pinch_weights(xp, tv)
        use_pinch = wp.any()
        if use_pinch:  # a quadratic term too: sum_f w_f |(p_f - p_thumb) - (x'_f - x'_thumb)|^2
            pinch_w = wp[:, None] * pinch
            metric = metric + pinch.T @ pinch_w
        diag = np.diag_indices(hand.n_act)
        it = 0
        for it in range(1, n_it + 1):  # noqa: B007 - it is the iteration count used after the loop
            p = self._fk(q)
            J = self._jacobian(p)
            # gradient of the quadratic terms in the keypoints, rows ordered (xyz, keypoint) like J
            r = w2[:, None] * (xp - p) + self._bone_inc_w.T @ (tb - (p[child] - p[parent]))
            if use_pinch:
                r += pinch_w.T @ (tv - pinch @ p)
            CJ = np.matmul(metric, J.reshape(3, sk.N_JOINTS, -1)).reshape(3 * sk.N_JOINTS, -1)
            H = J.T @ CJ
            g = J.T @ r.T.reshape(-1) - self.reg * (q - q_ref)
            if use_angles:
                f, G = _chords(p)
                A = self._angle_coef  # d f / d keypoints
                A[self._angle_idx] = (_BONES_TO_KEYPOINTS @ G).reshape(-1)
                Ja = self._angle_len * (A.reshape(sk.N_ANGLES, -1) @ J)
                Jat = Ja.T * angle_w2
                H += Jat @ Ja
                g += Jat @ (self._angle_len * (f_in - f))
            H[diag] += cfg.damping + self.reg
            dq = lapack.dposv(H, g)[1]  # H is SPD (damped normal equations)
            if cfg.active_set:
                dq = self._bounded_step(H, g, q, dq)
            q = hand.clip(q + dq)
            if np.abs(dq).max() < cfg.tolerance:
                break
        p = self._fk(q).copy()
        if self.has_base:
            self._palm = self._palm_local(q)
        err = float(np.sqrt(((xp - p) ** 2).sum(-1) @ hand.joint_weights / hand.joint_weights.sum()))
        return q, p, err, it


def _far_share(gap: float, near: float, far: float) -> float:
    """How far ``gap`` is along the blend from ``near`` (0) to ``far`` (1), clipped: the IK's terms that fade in or
    out with the input's distance from the object."""
    return float(np.clip((gap - near) / (far - near), 0.0, 1.0))


#: the angle's keypoints t0, t1, t2 from its bones a = t1 - t0 and b = t2 - t1: d/dt = M @ (d/da, d/db)
_BONES_TO_KEYPOINTS = np.array([[-1.0, 0.0], [1.0, -1.0], [0.0, 1.0]])


def _chords(p: np.ndarray, eps: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed chords f = sqrt(|b^ - a^|² + eps²) ≈ 2 sin(θ/2) of the 15 flexion angles θ between bones a and b
    of keypoints ``p`` (21, 3) (``ANGLE_TRIPLETS``), a measure that is smooth at θ = 0 where θ itself is not; and
    their gradients (15, 2, 3): d f / d a, d f / d b."""
    tri = sk.ANGLE_TRIPLETS
    d = p[tri[:, 1:]] - p[tri[:, :2]]  # (15, 2, 3): bones a and b
    # a missing keypoint repeats the wrist: a zero bone, whose angle the caller weights 0; keep it finite
    length = np.maximum(np.sqrt((d * d).sum(-1)), 1e-9)[..., None]
    u = d / length
    diff = u[:, 1] - u[:, 0]
    f = np.sqrt((diff * diff).sum(-1) + eps * eps)
    v = diff / f[:, None]
    # d f / d a = -(v - (v·â) â) / |a|, d f / d b = (v - (v·b̂) b̂) / |b|
    g = (v[:, None, :] - (u @ v[:, :, None]) * u) / length
    g[:, 0] *= -1.0
    return f, g


def euler_zyx_to_matrix(a: np.ndarray) -> np.ndarray:
    """R = Rz(a0)·Ry(a1)·Rx(a2): the base hinges z, y, x in chain order (scipy's 'ZYX', 20x faster here)."""
    cz, cy, cx = np.cos(a)
    sz, sy, sx = np.sin(a)
    return np.array(
        [
            [cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
            [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
            [-sy, cy * sx, cy * cx],
        ]
    )


def matrix_to_euler_zyx(r: np.ndarray) -> np.ndarray:
    """Inverse of :func:`euler_zyx_to_matrix` (y in [-π/2, π/2])."""
    return np.array([np.arctan2(r[1, 0], r[0, 0]), np.arcsin(np.clip(-r[2, 0], -1, 1)), np.arctan2(r[2, 1], r[2, 2])])
