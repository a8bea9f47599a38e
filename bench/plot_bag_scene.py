"""Draw snapshots of a recorded episode bag's scene from its markers and TF alone (docs/contracts.md §2, §3).

    python bench/plot_bag_scene.py BAG OUT.png [--snapshots 4]

Reads only ``/sim/markers`` (the hand's, object's and table's collision geoms, in world), ``/hand_pose/markers``
(the HPE skeleton, in the camera's optical frame), ``/retarget/target_markers`` (the retarget target, in world),
``/tf_static`` and ``/tf``. The HPE skeleton is moved into world with the bag's own ``world ->
camera_depth_optical_frame`` transform; where it lands on the simulated hand shows that the bag carries one
coherent scene. Each snapshot is a 3D view; the object and hand-base frames from ``/tf`` are drawn as axes.
Headless (matplotlib Agg).
"""

from __future__ import annotations

import argparse
import sys
from bisect import bisect_right
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from hand_retarget_ros.bags.typestore import TYPESTORE  # noqa: E402
from hand_retarget_ros.model.skeleton import PARENT  # noqa: E402

TOPICS = ("/sim/markers", "/hand_pose/markers", "/retarget/target_markers", "/tf", "/tf_static")
SPHERE, CUBE, CYLINDER, SPHERE_LIST, LINE_LIST = 2, 1, 3, 7, 5
COLOURS = {"sim_hand": "#8a8f99", "sim_object": "#2f7fe0", "sim_table": "#8b6b4a"}


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def rotation(q) -> np.ndarray:
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


def read(bag: Path) -> dict[str, list[tuple[int, object]]]:
    out: dict[str, list[tuple[int, object]]] = {t: [] for t in TOPICS}
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic in TOPICS]
        for conn, t, data in r.messages(connections=conns):
            out[conn.topic].append((t, TYPESTORE.deserialize_cdr(data, conn.msgtype)))
    for v in out.values():
        v.sort(key=lambda x: x[0])
    return out


class Frames:
    """world -> child transforms from /tf_static and /tf (direct edges; the scene's tree is one level deep)."""

    def __init__(self, msgs: dict[str, list[tuple[int, object]]]):
        self.static: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.dynamic: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        for _, m in msgs["/tf_static"]:
            for t in m.transforms:
                self.static[t.child_frame_id] = self._rt(t)
        for _, m in msgs["/tf"]:
            for t in m.transforms:
                self.dynamic.setdefault(t.child_frame_id, []).append((stamp_ns(t.header), *self._rt(t)))
        for v in self.dynamic.values():
            v.sort(key=lambda x: x[0])

    @staticmethod
    def _rt(t) -> tuple[np.ndarray, np.ndarray]:
        if t.header.frame_id != "world":
            raise SystemExit(f"error: transform {t.header.frame_id} -> {t.child_frame_id}: expected parent world")
        tr = t.transform.translation
        return rotation(t.transform.rotation), np.array([tr.x, tr.y, tr.z])

    def at(self, frame: str, t_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        if frame == "world":
            return np.eye(3), np.zeros(3)
        if frame in self.static:
            return self.static[frame]
        seq = self.dynamic.get(frame)
        if not seq:
            return None
        i = max(0, bisect_right([s for s, _, _ in seq], t_ns) - 1)
        return seq[i][1], seq[i][2]


def latest(seq: list[tuple[int, object]], t_ns: int) -> object | None:
    """The last message logged at or before ``t_ns``."""
    i = bisect_right([t for t, _ in seq], t_ns) - 1
    return seq[i][1] if i >= 0 else None


def box_edges(centre: np.ndarray, rot: np.ndarray, size: np.ndarray) -> list[np.ndarray]:
    h = size / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    world = corners @ rot.T + centre
    return [world[[a, b]] for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


def draw_sim(ax, arr) -> None:
    for m in arr.markers:
        if m.action != 0:
            continue
        c = COLOURS.get(m.ns, "#777777")
        p = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        rot = rotation(m.pose.orientation)
        s = np.array([m.scale.x, m.scale.y, m.scale.z])
        if m.type == SPHERE:
            ax.scatter(*p, s=max(4.0, (s[0] * 900) ** 2 / 10), color=c, alpha=0.6, depthshade=False)
        elif m.type == CYLINDER:
            axis = rot[:, 2] * s[2] / 2
            seg = np.array([p - axis, p + axis])
            ax.plot(*seg.T, color=c, linewidth=max(1.0, s[0] * 300), alpha=0.7, solid_capstyle="round")
        elif m.type == CUBE:
            for e in box_edges(p, rot, s):
                ax.plot(*e.T, color=c, linewidth=0.8, alpha=0.6)


def skeleton_points(arr, frames: Frames, t_ns: int) -> np.ndarray | None:
    """The SPHERE_LIST joints of a skeleton MarkerArray, in world through the bag's TF."""
    for m in arr.markers:
        if m.type == SPHERE_LIST and len(m.points) == 21:
            tf = frames.at(m.header.frame_id, t_ns)
            if tf is None:
                return None
            pts = np.array([[q.x, q.y, q.z] for q in m.points])
            return pts @ tf[0].T + tf[1]
    return None


def draw_skeleton(ax, pts: np.ndarray, colour: str, label: str) -> None:
    ax.scatter(*pts.T, s=10, color=colour, depthshade=False, label=label)
    for i in range(1, 21):
        seg = pts[[PARENT[i], i]]
        ax.plot(*seg.T, color=colour, linewidth=1.2)


def draw_axes(ax, tf: tuple[np.ndarray, np.ndarray], length: float, label: str) -> None:
    rot, t = tf
    for k, c in enumerate(("r", "g", "b")):
        seg = np.array([t, t + length * rot[:, k]])
        ax.plot(*seg.T, color=c, linewidth=1.5)
    ax.text(*t, f" {label}", fontsize=7)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="episode bag directory (recorder_node / hand-retarget teleop --record)")
    ap.add_argument("out", type=Path, help="PNG to write")
    ap.add_argument("--snapshots", type=int, default=4, help="number of snapshots, evenly spaced (default 4)")
    a = ap.parse_args(argv)
    if not a.bag.exists():
        ap.error(f"{a.bag}: no such bag")
    if a.snapshots < 1:
        ap.error("--snapshots must be >= 1")
    msgs = read(a.bag)
    missing = [t for t in ("/sim/markers", "/tf_static", "/tf") if not msgs[t]]
    if missing:
        print(f"error: {a.bag} has no {', '.join(missing)} (record with record_scene / record_tf)", file=sys.stderr)
        return 2
    frames = Frames(msgs)
    hpe = msgs["/hand_pose/markers"]
    with_hand = [t for t, m in hpe if any(x.type == SPHERE_LIST for x in m.markers)]
    span = with_hand or [t for t, _ in msgs["/sim/markers"]]
    times = np.linspace(span[0], span[-1], a.snapshots + 2)[1:-1].astype(np.int64)
    cols = min(a.snapshots, 2)
    rows = -(-a.snapshots // cols)
    fig = plt.figure(figsize=(6 * cols, 5 * rows))
    t0 = msgs["/sim/markers"][0][0]
    for k, t in enumerate(times):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        draw_sim(ax, latest(msgs["/sim/markers"], int(t)))
        h = latest(hpe, int(t))
        if h is not None and (pts := skeleton_points(h, frames, int(t))) is not None:
            draw_skeleton(ax, pts, "#ff8c1a", "HPE skeleton (camera frame -> world by /tf_static)")
        tg = latest(msgs["/retarget/target_markers"], int(t))
        if tg is not None and (pts := skeleton_points(tg, frames, int(t))) is not None:
            draw_skeleton(ax, pts, "#22bb55", "retarget target (world)")
        for frame in ("object", "hand_base_link"):
            tf = frames.at(frame, int(t))
            if tf is not None:
                draw_axes(ax, tf, 0.04, frame)
        ax.set_xlim(-0.2, 0.2)
        ax.set_ylim(-0.3, 0.1)
        ax.set_zlim(-0.02, 0.3)
        ax.set_box_aspect((0.4, 0.4, 0.32))
        ax.view_init(elev=22, azim=-60)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"t = {(t - t0) * 1e-9:.1f} s (world)", fontsize=10)
        if k == 0:
            ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{a.bag.name}: /sim/markers (hand grey, object blue), HPE skeleton via TF, target", fontsize=11)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
