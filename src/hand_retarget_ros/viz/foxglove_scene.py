"""The live graph's messages as Foxglove messages (foxglove-sdk), for ``foxglove_node``'s WebSocket server.

Part of the library: no rclpy, no ROS message package. The functions read ROS 2 message objects by their fields
only (``header.stamp.sec``, ``markers[i].pose.position.x``, ...), so an rclpy message and a rosbags one both do:

* :class:`SceneConverter` -- ``visualization_msgs/MarkerArray`` -> ``foxglove.SceneUpdate`` (one entity per marker
  namespace, in the marker's frame);
* :func:`frame_transforms` -- ``geometry_msgs/TransformStamped`` -> ``foxglove.FrameTransforms``;
* :func:`depth_view_jpeg` -- the depth image colour-mapped with the skeleton drawn on it, as JPEG bytes
  (:func:`~hand_retarget_ros.viz.episode_video.camera_panel`, as the episode videos draw it);
* :class:`RateMeter` -- message rates over a sliding window, for the plot-able ``/rates`` topic;
* :func:`parse_address` -- ``[HOST:]PORT`` of ``hand-retarget teleop --foxglove`` and the node's ``address``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from hand_retarget_ros.model.intrinsics import Intrinsics
from hand_retarget_ros.viz.episode_video import camera_panel

__all__ = [
    "DEFAULT_PORT",
    "DIAGNOSTIC_FIELDS",
    "RateMeter",
    "SceneConverter",
    "app_url",
    "depth_view_jpeg",
    "diagnostic_values",
    "frame_transforms",
    "parse_address",
    "timestamp",
]

#: the Foxglove WebSocket default port
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"

# visualization_msgs/Marker type and action constants
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST, POINTS, TEXT = range(10)
ADD, DELETE, DELETEALL = 0, 2, 3


def parse_address(text: str) -> tuple[str, int]:
    """``PORT``, ``HOST:PORT`` or ``:PORT`` -> (host, port); the host defaults to 127.0.0.1 (this machine only).

    Raises:
        ValueError: no port, a port outside 0..65535 (0: any free port), or an empty host before a ':'.
    """
    s = str(text).strip()
    host, sep, port = s.rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    elif not host:
        host = DEFAULT_HOST
    host = host.strip("[]")
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"expected [HOST:]PORT, got {text!r}") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"port must be in 0..65535, got {p}")
    return host, p


def app_url(host: str, port: int) -> str:
    """The Foxglove app URL that opens the WebSocket server at ``host:port`` as its data source (a server bound to
    every interface, 0.0.0.0, is reached at localhost from this machine)."""
    shown = "localhost" if host in ("0.0.0.0", "::", "") else host
    return f"https://app.foxglove.dev/?ds=foxglove-websocket&ds.url=ws://{shown}:{port}"


def timestamp(stamp: Any) -> Timestamp:
    """A ``builtin_interfaces/Time`` (``sec``, ``nanosec``) as a Foxglove timestamp."""
    return Timestamp(sec=int(stamp.sec), nsec=int(stamp.nanosec))


def _quaternion(q: Any) -> Quaternion:
    w, x, y, z = float(q.w), float(q.x), float(q.y), float(q.z)
    if w == x == y == z == 0.0:  # an unset orientation: identity, as RViz takes it
        w = 1.0
    return Quaternion(x=x, y=y, z=z, w=w)


def _pose(p: Any) -> Pose:
    return Pose(
        position=Vector3(x=float(p.position.x), y=float(p.position.y), z=float(p.position.z)),
        orientation=_quaternion(p.orientation),
    )


def _color(c: Any) -> Color:
    return Color(r=float(c.r), g=float(c.g), b=float(c.b), a=float(c.a))


def _rotate(q: Any, v: np.ndarray) -> np.ndarray:
    """Points (N, 3) rotated by the quaternion ``q`` (message fields w, x, y, z)."""
    w, u = float(q.w), np.array([float(q.x), float(q.y), float(q.z)])
    if w == 0.0 and not u.any():
        return v
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _points(m: Any) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in m.points], float).reshape(-1, 3)


@dataclass
class _Entity:
    frame_id: str
    stamp: Any
    lifetime_ns: int = 0
    cubes: list = field(default_factory=list)
    spheres: list = field(default_factory=list)
    cylinders: list = field(default_factory=list)
    lines: list = field(default_factory=list)
    texts: list = field(default_factory=list)


class SceneConverter:
    """MarkerArrays of one source (a topic) -> SceneUpdates: one entity per marker namespace, id
    ``<source>/<ns>``, in the marker's ``header.frame_id``.

    Each array is taken as the whole of its source, as the graph's publishers send them: an entity of the
    previous array that this one lacks is deleted, a ``DELETEALL`` marker deletes all of the source's. Sphere,
    cube, cylinder, line strip / list, sphere / cube list, points and text markers are drawn; other types (meshes,
    arrows, triangle lists) are counted in :attr:`skipped`."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.shown: set[str] = set()
        self.skipped = 0

    def update(self, array: Any) -> SceneUpdate:
        entities: dict[str, _Entity] = {}
        delete_all = False
        last_stamp = None
        for m in array.markers:
            last_stamp = m.header.stamp
            if int(m.action) == DELETEALL:
                delete_all = True
                entities.clear()
                continue
            if int(m.action) == DELETE:
                continue  # the array lacks it: deleted below with its entity, unless others share the namespace
            key = f"{self.source}/{m.ns}" if m.ns else self.source
            e = entities.get(key)
            if e is None:
                e = entities[key] = _Entity(str(m.header.frame_id), m.header.stamp)
            life = int(m.lifetime.sec) * 1_000_000_000 + int(m.lifetime.nanosec)
            e.lifetime_ns = max(e.lifetime_ns, life)
            self._add(e, m)
        out = [self._entity(k, e) for k, e in entities.items()]
        gone = self.shown if delete_all else self.shown - set(entities)
        deletions = [
            SceneEntityDeletion(
                timestamp=timestamp(last_stamp) if last_stamp is not None else None,
                type=SceneEntityDeletionType.MatchingId,
                id=k,
            )
            for k in sorted(gone)
        ]
        self.shown = set(entities)
        return SceneUpdate(deletions=deletions, entities=out)

    def _add(self, e: _Entity, m: Any) -> None:
        t = int(m.type)
        s = m.scale
        size = Vector3(x=float(s.x), y=float(s.y), z=float(s.z))
        col = _color(m.color)
        if t in (CUBE, SPHERE, CYLINDER):
            prim = {CUBE: CubePrimitive, SPHERE: SpherePrimitive, CYLINDER: CylinderPrimitive}[t]
            {CUBE: e.cubes, SPHERE: e.spheres, CYLINDER: e.cylinders}[t].append(
                prim(pose=_pose(m.pose), size=size, color=col)
            )
        elif t in (LINE_STRIP, LINE_LIST):
            pts = [Point3(x=x, y=y, z=z) for x, y, z in _points(m).tolist()]
            kind = LinePrimitiveLineType.LineList if t == LINE_LIST else LinePrimitiveLineType.LineStrip
            colors = [_color(c) for c in m.colors] if len(m.colors) == len(pts) and len(pts) else None
            e.lines.append(
                LinePrimitive(type=kind, pose=_pose(m.pose), thickness=float(s.x), points=pts, color=col, colors=colors)
            )
        elif t in (SPHERE_LIST, CUBE_LIST, POINTS):
            p = m.pose
            centres = _rotate(p.orientation, _points(m)) + [float(p.position.x), float(p.position.y), p.position.z]
            colors = list(m.colors) if len(m.colors) == len(centres) else None
            if t == POINTS:
                size = Vector3(x=float(s.x), y=float(s.y or s.x), z=float(s.x))
            prim = CubePrimitive if t == CUBE_LIST else SpherePrimitive
            bucket = e.cubes if t == CUBE_LIST else e.spheres
            q = _quaternion(p.orientation)
            for i, (x, y, z) in enumerate(centres.tolist()):
                pose = Pose(position=Vector3(x=x, y=y, z=z), orientation=q)
                bucket.append(prim(pose=pose, size=size, color=_color(colors[i]) if colors else col))
        elif t == TEXT:
            e.texts.append(
                TextPrimitive(pose=_pose(m.pose), billboard=True, font_size=float(s.z), color=col, text=str(m.text))
            )
        else:
            self.skipped += 1

    def _entity(self, key: str, e: _Entity) -> SceneEntity:
        life = (
            Duration(sec=e.lifetime_ns // 1_000_000_000, nsec=e.lifetime_ns % 1_000_000_000) if e.lifetime_ns else None
        )
        return SceneEntity(
            timestamp=timestamp(e.stamp),
            frame_id=e.frame_id,
            id=key,
            lifetime=life,
            cubes=e.cubes,
            spheres=e.spheres,
            cylinders=e.cylinders,
            lines=e.lines,
            texts=e.texts,
        )


def frame_transform(msg: Any) -> FrameTransform:
    """One ``geometry_msgs/TransformStamped`` as a Foxglove frame transform (parent = its ``header.frame_id``)."""
    t, r = msg.transform.translation, msg.transform.rotation
    return FrameTransform(
        timestamp=timestamp(msg.header.stamp),
        parent_frame_id=str(msg.header.frame_id),
        child_frame_id=str(msg.child_frame_id),
        translation=Vector3(x=float(t.x), y=float(t.y), z=float(t.z)),
        rotation=Quaternion(x=float(r.x), y=float(r.y), z=float(r.z), w=float(r.w)),
    )


def frame_transforms(msgs: Iterable[Any]) -> FrameTransforms:
    """``geometry_msgs/TransformStamped`` messages as one Foxglove ``FrameTransforms``."""
    return FrameTransforms(transforms=[frame_transform(m) for m in msgs])


def depth_view_jpeg(
    depth_mm: np.ndarray,
    pinhole: Intrinsics,
    skeleton_cam: np.ndarray | None,
    text: str = "",
    quality: int = 80,
) -> bytes:
    """The depth image (millimetres) colour-mapped at its own size with ``skeleton_cam`` ((21, 3) m, the camera's
    optical frame; ``None``: none drawn) projected through ``pinhole``, as JPEG bytes."""
    h, w = depth_mm.shape[:2]
    img = camera_panel(pinhole, (w, h), depth_mm, skeleton_cam, text=text)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


#: (status name, key) of /diagnostics -> the field of /rates that carries it
DIAGNOSTIC_FIELDS = {
    ("retarget_node", "loop_rate_hz"): "retarget_loop_hz",
    ("hpe_node", "total_ms"): "hpe_ms",
    ("sim_node", "rtf"): "sim_rtf",
}


def diagnostic_values(array: Any) -> dict[str, float]:
    """The :data:`DIAGNOSTIC_FIELDS` found in a ``diagnostic_msgs/DiagnosticArray`` (finite numbers only)."""
    out = {}
    for st in array.status:
        for kv in st.values:
            field_name = DIAGNOSTIC_FIELDS.get((str(st.name), str(kv.key)))
            if field_name is None:
                continue
            try:
                v = float(kv.value)
            except ValueError:
                continue
            if np.isfinite(v):
                out[field_name] = v
    return out


class RateMeter:
    """Arrival rates of named streams over the last ``window_s`` seconds (monotonic clock)."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = float(window_s)
        self.times: dict[str, deque[float]] = {}

    def tick(self, name: str, now: float | None = None) -> None:
        self.times.setdefault(name, deque()).append(time.monotonic() if now is None else now)

    def rates(self, now: float | None = None) -> dict[str, float]:
        """``{name: Hz}`` of every stream seen (0.0 once one has stopped for a window)."""
        now = time.monotonic() if now is None else now
        out = {}
        for name, q in self.times.items():
            while q and q[0] < now - self.window_s:
                q.popleft()
            out[name] = (len(q) - 1) / (q[-1] - q[0]) if len(q) > 1 and q[-1] > q[0] else 0.0
        return out
