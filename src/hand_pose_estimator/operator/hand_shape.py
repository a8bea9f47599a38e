"""Human bone lengths on a robot hand's kinematics: :class:`HumanHandShape` (a global factor times per-finger,
per-segment factors, randomisable) and the specs built with it -- :func:`human_hand_spec` (the MPL hand's MJCF,
bodies, sites and capsules rescaled: the hand the depth renderer draws) and :func:`rescaled_hand_spec` (any hand's
kinematics rescaled). Not to be confused with ``human_hand`` (an independent numpy model of a human hand)."""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from hand_retarget_ros.model.hand_model import HandModel

FINGER_BODIES = {
    "thumb": ("thumb_prox", "thumb_dist", "kp_thumb_tip"),
    "index": ("index_mid", "index_dist", "kp_index_tip"),
    "middle": ("middle_mid", "middle_dist", "kp_middle_tip"),
    "ring": ("ring_mid", "ring_dist", "kp_ring_tip"),
    "pinky": ("pinky_mid", "pinky_dist", "kp_pinky_tip"),
}
MCP_BODIES = {
    "thumb": "thumb_meta",
    "index": "index_prox",
    "middle": "middle_prox",
    "ring": "ring_prox",
    "pinky": "pinky_prox",
}


@dataclass
class HumanHandShape:
    """Human bone lengths relative to the model: a global factor times per-finger, per-segment factors."""

    scale: float = 1.08
    palm_length: float = 1.0
    palm_width: float = 1.05
    finger: dict[str, list[float]] = field(
        default_factory=lambda: {
            "thumb": [1.05, 1.0, 0.95],
            "index": [0.95, 1.05, 1.0],
            "middle": [1.0, 1.05, 1.0],
            "ring": [0.97, 1.05, 1.0],
            "pinky": [1.0, 1.1, 1.05],
        }
    )

    @classmethod
    def random(cls, rng: np.random.Generator) -> "HumanHandShape":
        base = cls()
        return cls(
            scale=float(rng.uniform(1.02, 1.15)),
            palm_length=float(rng.uniform(0.95, 1.05)),
            palm_width=float(rng.uniform(0.95, 1.12)),
            finger={k: list(np.asarray(v) * rng.uniform(0.92, 1.08, 3)) for k, v in base.finger.items()},
        )


def human_hand_spec(mjcf: str, shape: HumanHandShape) -> mujoco.MjSpec:
    """The model's MJCF with human bone lengths (bodies, sites and capsules rescaled)."""
    spec = mujoco.MjSpec.from_file(mjcf)
    s = shape.scale
    for fname, bodies in FINGER_BODIES.items():
        mcp = spec.body(MCP_BODIES[fname])
        p = np.array(mcp.pos)
        mcp.pos = [p[0] * s, p[1] * s * shape.palm_width, p[2] * s * shape.palm_length]
        chain = [mcp] + [spec.body(b) for b in bodies[:2]]
        for seg, body in enumerate(chain):
            f = s * shape.finger[fname][seg]
            child = chain[seg + 1] if seg + 1 < len(chain) else None
            if child is not None:
                child.pos = list(np.array(child.pos) * f)
            else:
                tip = spec.site(bodies[2])
                tip.pos = list(np.array(tip.pos) * f)
            for g in body.geoms:
                if g.type == mujoco.mjtGeom.mjGEOM_CAPSULE:
                    g.fromto = list(np.array(g.fromto) * f)
    palm = spec.geom("palm")
    palm.size = list(np.array(palm.size) * [s, s * shape.palm_width, s * shape.palm_length])
    palm.pos = list(np.array(palm.pos) * [s, s * shape.palm_width, s * shape.palm_length])
    return spec


def rescaled_hand_spec(hand: HandModel, shape: HumanHandShape) -> mujoco.MjSpec:
    """Any hand's spec (a copy of ``hand.spec``) with human bone lengths: along each finger's keypoint chain
    the body offsets (and the keypoint sites' offsets) of segment k scale by ``scale * finger[k]``; the
    bodies between the wrist keypoint and a finger's first keypoint by ``scale`` times the palm factors'
    mean. Only kinematics: geoms keep their size."""
    m = hand.model
    spec = hand.spec.copy()
    s = shape.scale
    palm_f = s * 0.5 * (shape.palm_length + shape.palm_width)
    names = ["thumb", "index", "middle", "ring", "pinky"]

    def chain(body: int) -> list[int]:
        out = []
        while body > 0:
            out.append(int(body))
            body = m.body_parentid[body]
        return out

    wrist_body = m.site_bodyid[hand.kp_site_ids[0]]
    factor: dict[int, float] = {}
    site_factor: dict[int, float] = {}
    for f in range(5):
        ids = [1 + 4 * f + k for k in range(4)]
        if not hand.kp_mask[ids].all():
            continue
        bodies = [int(m.site_bodyid[hand.kp_site_ids[i]]) for i in ids]
        for seg in range(4):  # bodies above keypoint seg, below keypoint seg-1 (the wrist for seg 0)
            upper = wrist_body if seg == 0 else bodies[seg - 1]
            fac = palm_f if seg == 0 else s * shape.finger[names[f]][seg - 1]
            for b in chain(bodies[seg]):
                if b == upper or upper not in chain(b):
                    break
                factor.setdefault(b, fac)
            site_factor[hand.kp_site_ids[ids[seg]]] = palm_f if seg == 0 else s * shape.finger[names[f]][seg - 1]
        # the tip site's offset in its body belongs to the last segment
        site_factor[hand.kp_site_ids[ids[3]]] = s * shape.finger[names[f]][2]
    for b, fac in factor.items():
        body = spec.body(m.body(b).name)
        body.pos = list(np.array(body.pos) * fac)
    for sid, fac in site_factor.items():
        site = spec.site(m.site(sid).name)
        site.pos = list(np.array(site.pos) * fac)
    return spec
