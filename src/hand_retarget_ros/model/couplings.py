"""Linear couplings between a hand's actuated joints, and the projection of actions onto them.

A hand file may tie joints together: a limited fixed tendon (the Shadow's and the Adroit's distal joints,
``0.00705 J0 - 0.00805 J1`` within ±1 mm, so J0 ≈ 1.14 J1), a tendon equality, or a joint equality (what MuJoCo
makes of a URDF ``<mimic>``).  The simulator enforces them; a kinematic reading of the actions (IK, the swarm's
fitness) does not, and then puts fingertips where the physics cannot (on the Shadow 4–6 mm off at the median,
14 mm at p95).  Each coupling is a row ``lower <= c·a <= upper`` on the action vector; ``Couplings.project``
moves actions onto all rows and the joint box at once, in the servos' stiffness metric, which is where
position servos with those gains come to rest against the constraint (min ½ (q - a)ᵀ K (q - a) subject to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import mujoco
import numpy as np

#: a candidate point counts as feasible within this (units of the constraint rows)
FEASIBLE_TOL = 1e-9
#: a row counts as met within this, as a joint angle (its violation over the row's norm, rad)
TOL = 1e-5


@dataclass(frozen=True)
class CouplingRow:
    """One row ``lower <= coef · actions <= upper`` (``lower == upper``: an equality)."""

    name: str
    source: str  # "tendon" (a limited fixed tendon), "tendon equality" or "joint equality"
    coef: np.ndarray  # (n_act,)
    lower: float
    upper: float

    def as_dict(self, actuator_names: list[str]) -> dict:
        return {
            "name": self.name,
            "source": self.source,
            "terms": {actuator_names[k]: float(self.coef[k]) for k in np.flatnonzero(self.coef)},
            "lower": self.lower,
            "upper": self.upper,
        }


def _fixed_tendon_joints(model: mujoco.MjModel, t: int) -> list[tuple[int, float]] | None:
    """(joint id, coef) of fixed tendon ``t``, or None for a spatial tendon."""
    adr, n = model.tendon_adr[t], model.tendon_num[t]
    out = []
    for i in range(adr, adr + n):
        if model.wrap_type[i] != mujoco.mjtWrap.mjWRAP_JOINT:
            return None
        out.append((int(model.wrap_objid[i]), float(model.wrap_prm[i])))
    return out


def find_couplings(
    model: mujoco.MjModel, act_joint_ids: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> list[CouplingRow]:
    """The couplings of ``model`` among the actuated joints (``act_joint_ids``, one per action) that can bind
    inside the joint box [lower, upper]: a row the box already keeps within its bounds is left out, and so is a
    coupling that involves an unactuated joint (the simulator alone handles it)."""
    col = {int(j): k for k, j in enumerate(act_joint_ids)}
    n = len(act_joint_ids)
    rows: list[CouplingRow] = []

    def add(name, source, terms, lo, hi):
        if any(j not in col for j, _ in terms):
            return
        c = np.zeros(n)
        for j, v in terms:
            c[col[j]] += v
        if not c.any():
            return
        reach_lo = float(np.where(c > 0, c * lower, c * upper).sum())
        reach_hi = float(np.where(c > 0, c * upper, c * lower).sum())
        if reach_lo >= lo - TOL * np.linalg.norm(c) and reach_hi <= hi + TOL * np.linalg.norm(c):
            return  # the box alone keeps it
        rows.append(CouplingRow(name, source, c, float(lo), float(hi)))

    def name_of(kind, i, fallback):
        return mujoco.mj_id2name(model, kind, i) or f"{fallback}{i}"

    for t in range(model.ntendon):
        terms = _fixed_tendon_joints(model, t)
        if terms is None or not model.tendon_limited[t]:
            continue
        lo, hi = model.tendon_range[t]
        add(name_of(mujoco.mjtObj.mjOBJ_TENDON, t, "tendon"), "tendon", terms, lo, hi)
    for e in range(model.neq):
        if not model.eq_active0[e]:
            continue
        data = model.eq_data[e]
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and not data[2:5].any():  # linear: q1 = c0 + c1 q2
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            terms = [(j1, 1.0)] + ([(j2, -float(data[1]))] if j2 >= 0 else [])
            add(name_of(mujoco.mjtObj.mjOBJ_EQUALITY, e, "equality"), "joint equality", terms, data[0], data[0])
        elif model.eq_type[e] == mujoco.mjtEq.mjEQ_TENDON and model.eq_obj2id[e] < 0:
            t = int(model.eq_obj1id[e])
            terms = _fixed_tendon_joints(model, t)
            if terms is not None:  # one tendon: length = length0 + c0 (the other coefficients apply to a second)
                length = float(model.tendon_length0[t] + data[0])
                add(name_of(mujoco.mjtObj.mjOBJ_EQUALITY, e, "equality"), "tendon equality", terms, length, length)
    return rows


@dataclass(frozen=True)
class MimicJoints:
    """Unactuated joints that follow an actuated one by a linear joint equality: q = offset + multiplier · a[source]
    (MuJoCo's reading of a URDF ``<mimic>``)."""

    joint_ids: np.ndarray  # (m,) the following joints
    qposadr: np.ndarray  # (m,)
    source: np.ndarray  # (m,) the action index each follows
    offset: np.ndarray  # (m,)
    multiplier: np.ndarray  # (m,)


def find_mimic_joints(model: mujoco.MjModel, act_joint_ids: np.ndarray) -> MimicJoints | None:
    """The joints of ``model`` outside ``act_joint_ids`` that a linear joint equality ties to one of them (None when
    there are none): what a kinematic reading of the actions must move along with them."""
    col = {int(j): k for k, j in enumerate(act_joint_ids)}
    found = []
    for e in range(model.neq):
        data = model.eq_data[e]
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e] or data[2:5].any():
            continue
        j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        if j1 not in col and j2 in col:
            found.append((j1, col[j2], float(data[0]), float(data[1])))
    if not found:
        return None
    j, src, off, mul = (np.array(v) for v in zip(*found))
    return MimicJoints(j.astype(int), model.jnt_qposadr[j.astype(int)], src.astype(int), off, mul)


class _Block:
    """The joints one group of overlapping rows ties together, and the exact projection onto their rows and box.

    Each active set of the rows and joint bounds (the equalities always among them, at most as many as the joints)
    gives a candidate ``P a + r``: the nearest point in the stiffness metric with those constraints held as
    equalities. The nearest feasible candidate is the projection, since the solution's own active set is one of
    them. Blocks of the same shape are stacked (``P`` (B, S, d, d)), so a hand's fingers project in one call."""

    def __init__(self, cols: np.ndarray, g: np.ndarray, h: np.ndarray, n_eq: int, k: np.ndarray):
        self.cols = cols  # (B, d)
        self.g, self.h = g, h  # (B, m, d), (B, m): g q <= h, the first 2 n_eq rows two sides of the equalities
        d, m = cols.shape[1], g.shape[1]
        kinv = 1.0 / k  # (B, d)
        # one coupling row per block (the rows, then 2 d joint bounds): its own projection, where it lands inside the
        # joint box, is the answer, with no candidates to weigh (the shipped hands' case, most of the time)
        self.single = m == 2 + 2 * d
        if self.single:
            c = g[:, 0, :]
            self.c1, self.lo1, self.hi1 = c, -h[:, 1], h[:, 0]
            self.step1 = c * kinv / (c * c * kinv).sum(-1, keepdims=True)
            self.box_lo, self.box_hi = -h[:, 3::2], h[:, 2::2]
        eq = list(range(0, 2 * n_eq, 2))  # one side of each equality suffices as its active row
        free = range(2 * n_eq, m)
        subsets = [eq + list(c) for j in range(d - n_eq + 1) for c in combinations(free, j)]
        ps, rs = [], []
        for sub in subsets:
            gs, hs = g[:, sub, :], h[:, sub]  # (B, j, d), (B, j)
            if not sub:
                ps.append(np.broadcast_to(np.eye(d), (len(cols), d, d)))
                rs.append(np.zeros((len(cols), d)))
                continue
            kg = kinv[:, :, None] * np.swapaxes(gs, 1, 2)  # K^-1 G_s^T, (B, d, j)
            a = gs @ kg  # (B, j, j)
            ok = np.linalg.matrix_rank(a) == len(sub)
            inv = np.where(ok[:, None, None], np.linalg.pinv(a), np.nan)  # a dependent set: no candidate
            m_s = kg @ inv  # (B, d, j)
            ps.append(np.eye(d) - m_s @ gs)
            rs.append((m_s @ hs[:, :, None])[..., 0])
        p, r = np.stack(ps, 1), np.stack(rs, 1)  # (B, S, d, d), (B, S, d)
        # a vertex (as many active rows as joints) is one point: one that breaks another row is never the answer
        vertex = np.array([len(sub) == d for sub in subsets])
        outside = (np.einsum("bmd,bsd->bsm", g, r) > h[:, None, :] + FEASIBLE_TOL).any(-1)  # (B, S)
        bad = ~np.isfinite(r).all(-1) | (vertex[None] & outside)
        keep = ~bad.all(0)  # kept while any block of the stack may use it
        self.p, self.r = np.nan_to_num(p[:, keep], nan=0.0), np.where(bad[:, keep, None], np.nan, r[:, keep])
        self.k = k

    def project(self, a: np.ndarray) -> np.ndarray:
        """(N, B, d) -> (N, B, d)."""
        if self.single:
            v = (a * self.c1).sum(-1)
            q = a - (v - np.clip(v, self.lo1, self.hi1))[..., None] * self.step1
            inside = ((q >= self.box_lo - FEASIBLE_TOL) & (q <= self.box_hi + FEASIBLE_TOL)).all(-1).all(-1)
            if inside.all():
                return q
            q[~inside] = self._candidates(a[~inside])
            return q
        return self._candidates(a)

    def _candidates(self, a: np.ndarray) -> np.ndarray:
        # broadcast products, not matmul: numpy's batched matmul of 2 x 2 matrices costs more per matrix than this
        q = (a[:, :, None, None, :] * self.p).sum(-1) + self.r  # (N, B, S, d); nan: no candidate
        feasible = ((q[..., None, :] * self.g[:, None]).sum(-1) <= self.h[:, None, :] + FEASIBLE_TOL).all(-1)
        cost = ((q - a[:, :, None, :]) ** 2 * self.k[:, None, :]).sum(-1)
        cost = np.where(feasible & np.isfinite(cost), cost, np.inf)
        best = np.argmin(cost, axis=-1)  # (N, B)
        out = np.take_along_axis(q, best[..., None, None], axis=2)[:, :, 0, :]
        return np.where(np.isfinite(cost.min(-1))[..., None], out, a)  # no feasible point: left as it is


class Couplings:
    """The rows of ``find_couplings`` and the projection of actions onto them (batched over any leading axes)."""

    def __init__(self, rows: list[CouplingRow], lower: np.ndarray, upper: np.ndarray, stiffness: np.ndarray):
        self.rows = rows
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        n = len(self.lower)
        self.c = np.array([r.coef for r in rows]).reshape(len(rows), n)
        self.lo = np.array([r.lower for r in rows])
        self.hi = np.array([r.upper for r in rows])
        self._norm = np.maximum(np.linalg.norm(self.c, axis=1), 1e-300)
        k = np.maximum(np.asarray(stiffness, float), 1e-12)
        # connected groups of rows (rows that share a joint), each with its joints, by shape for stacking
        groups: list[tuple[set[int], list[int]]] = []
        for i in range(len(rows)):
            cols = set(np.flatnonzero(self.c[i]).tolist())
            touching = [g for g in groups if g[0] & cols]
            for g in touching:
                groups.remove(g)
                cols |= g[0]
            groups.append((cols, sorted(sum((g[1] for g in touching), [])) + [i]))
        by_shape: dict[tuple, list] = {}
        for cols, idx in groups:
            cols = np.array(sorted(cols))
            eq = [i for i in idx if self.lo[i] == self.hi[i]]
            ineq = [i for i in idx if self.lo[i] != self.hi[i]]
            g = []
            h = []
            for i in eq + ineq:  # each row as two one-sided rows: c q <= hi and -c q <= -lo
                g += [self.c[i, cols], -self.c[i, cols]]
                h += [self.hi[i], -self.lo[i]]
            for j, col in enumerate(cols):  # the joints' own bounds
                e = np.zeros(len(cols))
                e[j] = 1.0
                g += [e, -e]
                h += [self.upper[col], -self.lower[col]]
            by_shape.setdefault((len(cols), len(eq), len(g)), []).append((cols, np.array(g), np.array(h)))
        self._blocks = [
            _Block(
                np.stack([b[0] for b in bs]),
                np.stack([b[1] for b in bs]),
                np.stack([b[2] for b in bs]),
                n_eq,
                np.stack([k[b[0]] for b in bs]),
            )
            for (_, n_eq, _), bs in by_shape.items()
        ]

    def __len__(self) -> int:
        return len(self.rows)

    def violation(self, actions: np.ndarray) -> np.ndarray:
        """(..., n_rows) how far each row is outside its bounds, over the row's norm (rad; 0 where met)."""
        v = np.asarray(actions, float) @ self.c.T
        return (np.maximum(self.lo - v, 0.0) + np.maximum(v - self.hi, 0.0)) / self._norm

    def project(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` (..., n_act) moved onto every row and the joint box, exactly where servos of the given
        stiffness come to rest (a joint no row names is only clipped to its range)."""
        raw = np.asarray(actions, float)
        a = np.clip(raw, self.lower, self.upper)
        if not self.rows:
            return a
        flat = a.reshape(-1, a.shape[-1])
        if not (self.violation(flat) > TOL).any():
            return a
        raw = raw.reshape(flat.shape)  # the blocks project the unclipped actions: their box is among their rows
        for b in self._blocks:
            flat[:, b.cols] = b.project(raw[:, b.cols])
        return flat.reshape(a.shape)
