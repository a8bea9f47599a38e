"""A recorded episode bag over time, as one PNG (matplotlib, Agg): ``hand-retarget bag plot`` and ``hand-retarget
teleop --pictures`` (``make demo``) write it.

Four panels on one time axis (s since the bag's first message, receipt times at the recorder):

1. the object's height above rest (``/object/pose``; rest: the episode metadata's, else the first pose), the
   lifting frames shaded (:func:`~hand_retarget_ros.episodes.metrics.lifting_mask` with
   ``/hand_model/contact_distances``)
   and the success height dashed;
2. the HPE's mean joint error against the ground truth (``/hand_pose/skeleton`` vs ``/hand_pose/skeleton_gt``,
   matched by stamp), where the bag has both;
3. the latency camera -> actions: a ``/hand_model/actions`` message's receipt time minus its header stamp (the
   camera frame's time);
4. rates over a sliding 1 s window: the actions (one per skeleton from retarget_node) and the HPE's skeletons.

A panel whose topics the bag lacks (or whose latency is zero throughout: an offline replay's bag writes log time
= stamp) says so in place of a curve.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hand_retarget_ros import topics as topic_names
from hand_retarget_ros.bags.read import read_topics
from hand_retarget_ros.bags.typestore import BagError
from hand_retarget_ros.episodes.metrics import MetricsConfig, episode_metrics, lifting_mask
from hand_retarget_ros.model.skeleton import CameraExtrinsics
from hand_retarget_ros.viz.bag_video import (
    CONTACT_TOPIC,
    GT_TOPIC,
    OBJECT_TOPIC,
    SKELETON_TOPIC,
    Skeletons,
    bag_rest_z,
    stamp_ns,
    stop_metadata,
)

ACTIONS_TOPIC = topic_names.bag(topic_names.ACTIONS)
#: what :func:`plot_bag` reads
PLOT_TOPICS = (OBJECT_TOPIC, CONTACT_TOPIC, SKELETON_TOPIC, GT_TOPIC, ACTIONS_TOPIC)
#: the panels' y labels, top to bottom
PANELS = ("object height (cm)", "HPE error (mm)", "latency camera→actions (ms)", "rate (Hz)")
RATE_WINDOW_S = 1.0
_NS = 1_000_000_000


@dataclass
class BagPlotResult:
    """What :func:`plot_bag` drew: the PNG, the panels' y labels, and which panels have data."""

    path: Path
    panels: tuple[str, ...]
    has_data: dict[str, bool] = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)  # the recorder's stop metrics, else episode_metrics of the bag


def sliding_rate(t_s: np.ndarray, window: float = RATE_WINDOW_S) -> np.ndarray:
    """Messages per second in the ``window`` s ending at each of the ascending times ``t_s`` (the count in
    the window over its length: robust to bursts, low in the stream's first ``window`` s)."""
    t_s = np.asarray(t_s, float)
    start = np.searchsorted(t_s, t_s - window, side="right")
    return (np.arange(len(t_s)) - start + 1) / window


def plot_bag(
    bag: str | Path,
    out: str | Path,
    camera: CameraExtrinsics | None = None,
    metrics: MetricsConfig | None = None,
    size_in: tuple[float, float] = (9.0, 9.0),
    dpi: int = 100,
) -> BagPlotResult:
    """Draw ``bag`` over time (module docstring) into the PNG ``out``; ``camera`` turns a skeleton published in
    ``world`` into the camera frame of its truth (default: the scene's default pose).

    Raises:
        BagError: the bag cannot be read or has none of the topics plotted.
    """
    from matplotlib.figure import Figure  # heavy optional: matplotlib (Agg, no pyplot), only when a plot is drawn

    bag, out = Path(bag), Path(out)
    cfg = metrics or MetricsConfig()
    topics = read_topics(bag, PLOT_TOPICS)
    if not any(topics.values()):
        raise BagError(f"{bag}: none of {', '.join(PLOT_TOPICS)} has a message: nothing to plot")
    t0 = min(msgs[0][0] for msgs in topics.values() if msgs)

    def secs(log_ns) -> np.ndarray:
        return (np.asarray(log_ns, np.int64) - t0) / _NS

    fig = Figure(figsize=size_in, dpi=dpi, layout="constrained")
    axes = fig.subplots(len(PANELS), 1, sharex=True)
    has: dict[str, bool] = {}

    def missing(ax, text: str) -> None:
        ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")

    # 1. object height, lifting shaded
    ax = axes[0]
    obj = topics.get(OBJECT_TOPIC, [])
    m: dict = {}
    has[PANELS[0]] = bool(obj)
    if obj:
        t_obj = secs([t for t, _ in obj])
        z = np.array([msg.pose.position.z for _, msg in obj])
        rest = bag_rest_z(bag)
        rest = float(z[0]) if rest is None else rest
        height = z - rest
        ax.plot(t_obj, 100 * height, color="C0", label="object height")
        ax.axhline(100 * cfg.success_height, color="0.5", ls="--", lw=0.8, label="success height")
        contact = topics.get(CONTACT_TOPIC, [])
        if contact:
            t_c = np.array([t for t, _ in contact], np.int64)
            c = np.stack([np.asarray(msg.data, float) for _, msg in contact])
            idx = np.clip(np.searchsorted(t_c, [t for t, _ in obj], side="right") - 1, 0, len(c) - 1)
            lifting = lifting_mask(height, c[idx], cfg)
            m = episode_metrics(z, rest, c[idx], cfg)
            ax.fill_between(
                t_obj, 0, 1, where=lifting, transform=ax.get_xaxis_transform(), color="C2", alpha=0.25, label="lifting"
            )
        ax.legend(loc="upper left", fontsize="small")
    else:
        missing(ax, f"no {OBJECT_TOPIC} in the bag")

    # 2. HPE error vs ground truth
    ax = axes[1]
    cam = camera or CameraExtrinsics()
    est = Skeletons.read(topics.get(SKELETON_TOPIC, []), cam)
    truth = Skeletons.read(topics.get(GT_TOPIC, []), cam).by_stamp()
    pairs = [
        (t, np.linalg.norm(x - truth[s], axis=1).mean() * 1000)
        for t, s, x in zip(est.log_ns, est.stamps.tolist(), est.joints)
        if x is not None and truth.get(s) is not None
    ]
    has[PANELS[1]] = bool(pairs)
    if pairs:
        t_e, e = secs([p[0] for p in pairs]), np.array([p[1] for p in pairs])
        ax.plot(t_e, e, ".-", color="C3", ms=3, lw=0.8, label=f"mean joint error (mean {e.mean():.1f} mm)")
        ax.set_ylim(bottom=0)
        ax.legend(loc="upper left", fontsize="small")
    else:
        missing(ax, f"no {GT_TOPIC} matching {SKELETON_TOPIC} in the bag" if est.joints else f"no {SKELETON_TOPIC}")

    # 3. latency camera -> actions
    ax = axes[2]
    actions = topics.get(ACTIONS_TOPIC, [])
    lat = np.array([(t - stamp_ns(msg.header)) / 1e6 for t, msg in actions])
    has[PANELS[2]] = bool(lat.size) and bool(np.any(lat != 0))
    if has[PANELS[2]]:
        ax.plot(secs([t for t, _ in actions]), lat, ".", color="C1", ms=3, label=f"p50 {np.median(lat):.0f} ms")
        ax.set_ylim(bottom=0)
        ax.legend(loc="upper left", fontsize="small")
    else:
        missing(ax, "no live latency (log time = stamp)" if lat.size else f"no {ACTIONS_TOPIC} in the bag")

    # 4. rates
    ax = axes[3]
    has[PANELS[3]] = bool(actions) or bool(est.joints)
    for msgs, label, colour in ((actions, "actions", "C4"), (topics.get(SKELETON_TOPIC, []), "HPE", "C5")):
        if len(msgs) > 1:
            t = secs([x for x, _ in msgs])
            ax.plot(t, sliding_rate(t), color=colour, label=label)
    if has[PANELS[3]]:
        ax.set_ylim(bottom=0)
        ax.legend(loc="upper left", fontsize="small")
    else:
        missing(ax, "no actions or skeletons in the bag")

    for a, label in zip(axes, PANELS):
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s, bag receipt time)")
    title = bag.name
    stop = stop_metadata(bag)
    if stop and isinstance(stop.get("metrics"), dict) and "lifting_ratio" in stop["metrics"]:
        m = stop["metrics"]  # the recorder's score (the demonstration's frames: docs/contracts.md §7)
    if m:
        title += (
            f"\nlifting ratio {m['lifting_ratio']:.2f}, success {m['success']}, max lift {100 * m['max_lift']:.1f} cm"
        )
    fig.suptitle(title, fontsize="medium")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return BagPlotResult(out, PANELS, has, m)
