"""rosbag2 (MCAP) writing with the rosbags library: :class:`BagWriter`.

Part of the algorithmic core: no rclpy. Bags written here open in ``ros2 bag``, Foxglove and the ``mcap``
tools and read back with :mod:`hand_retarget_ros.bags.read` (topic contracts in its docstring).

Timestamps: a message is written with bag log time = header stamp = ``stamp_ns``.

Note for live recording: the rosbags MCAP writer holds up to 1 MiB of messages in memory before
it writes a chunk, so a killed process loses that much; :meth:`BagWriter.close` is what makes a
bag complete and indexed (the recorder node uses :class:`~hand_retarget_ros.bags.crash_safe_writer.EpisodeWriter`).
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from hand_retarget_ros.bags.typestore import (
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    POSE_ARRAY,
    POSE_STAMPED,
    TYPESTORE,
    BagError,
    msg_class,
)

__all__ = ["BagWriter"]

_NS = 1_000_000_000


def _header(stamp_ns: int, frame_id: str) -> Any:
    sec, nanosec = divmod(stamp_ns, _NS)
    return msg_class("std_msgs/msg/Header")(
        stamp=msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec),
        frame_id=frame_id,
    )


def _float_vector(values: Any, what: str) -> np.ndarray:
    arr = np.asarray(values if values is not None else (), dtype=np.float64)
    if arr.ndim != 1:
        raise BagError(f"{what} must be one-dimensional, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def _looks_like_bag_dir(path: Path) -> bool:
    if (path / "metadata.yaml").exists():
        return True
    entries = list(path.iterdir())
    return bool(entries) and all(x.is_file() and x.suffix in {".mcap", ".db3", ".yaml", ".zstd"} for x in entries)


class BagWriter:
    """Write a rosbag2 bag (MCAP storage, rosbag2 format version 9) with the rosbags library.

    ``path`` is the bag directory to create (``metadata.yaml`` + ``<name>.mcap``), or, when it
    ends in ``.mcap``, a single bare MCAP file (written in a hidden sibling directory and moved
    into place on :meth:`close`; the rosbag2 metadata is embedded in the MCAP either way). Both
    forms read back with :func:`~hand_retarget_ros.bags.read.read_skeleton_bag` and open in ``ros2 bag`` / Foxglove.

    The bag is opened on construction; use it as a context manager (or call :meth:`close`).
    Leaving the ``with`` block by an exception aborts: the unfinished MCAP is kept (without
    index) where the complete one would have gone, readable by the recovery path.

    Connections are created lazily, one per topic, on the first write; a topic keeps its type.
    Every write takes ``stamp_ns`` (int nanoseconds): it is the bag log time and, for messages
    with a header, the header stamp (``sec``, ``nanosec``).
    """

    def __init__(self, path: str | Path, overwrite: bool = False) -> None:
        """Create the bag at ``path``; :class:`BagError` if it exists and ``overwrite`` is False.

        With ``overwrite=True`` an existing bag (file, or directory that holds only bag files) is
        removed first; any other existing directory is refused rather than deleted.
        """
        self.path = Path(path)
        self._single_file = self.path.suffix == ".mcap"
        self._connections: dict[str, tuple[str, Any]] = {}
        self._writer: Writer | None = None
        self.counts: dict[str, int] = {}
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise BagError(f"{self.path}: already exists (pass overwrite=True to replace it)")
            self._remove_existing()
        self._bag_dir = self.path.with_name(f".{self.path.name}.partial") if self._single_file else self.path
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self._single_file and self._bag_dir.exists():
                shutil.rmtree(self._bag_dir)
            writer = Writer(self._bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
            writer.open()
        except Exception as err:
            raise BagError(f"{self.path}: cannot create bag: {err}") from err
        self._writer = writer

    def _remove_existing(self) -> None:
        p = self.path
        try:
            if p.is_dir() and not p.is_symlink():
                if not _looks_like_bag_dir(p):
                    raise BagError(f"{p}: exists and is not a bag directory; refusing to delete it")
                shutil.rmtree(p)
            else:
                p.unlink()
        except BagError:
            raise
        except OSError as err:
            raise BagError(f"{p}: cannot remove existing bag: {err}") from err

    # -- lifecycle ---------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        """True until :meth:`close` or :meth:`abort`."""
        return self._writer is not None

    @property
    def storage_path(self) -> Path:
        """The MCAP file of this bag (``path`` itself for a bare ``.mcap``)."""
        if self._single_file:
            return self.path
        return self.path / f"{self.path.name}.mcap"

    def _partial_mcap(self) -> Path:
        return self._bag_dir / f"{self._bag_dir.name}.mcap"

    def _finish_single_file(self) -> None:
        if self._single_file:
            src = self._partial_mcap()
            if src.exists():
                src.replace(self.path)
            shutil.rmtree(self._bag_dir, ignore_errors=True)

    def close(self) -> None:
        """Write the index, footer and ``metadata.yaml``. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.close()
            self._finish_single_file()
        except Exception as err:
            raise BagError(f"{self.path}: cannot finish bag: {err}") from err

    def abort(self) -> None:
        """Stop without index or metadata; what was flushed stays on disk. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.abort()
        finally:
            self._finish_single_file()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:  # pragma: no cover - safety net for a forgotten close()
        if getattr(self, "_writer", None) is not None:
            try:
                self.close()
            except Exception:  # noqa: BLE001
                pass

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of ``metadata.yaml`` (strings only, as rosbag2 requires)."""
        if self._writer is None:
            raise BagError(f"{self.path}: bag is closed")
        if not isinstance(value, str):
            raise BagError(f"custom_data values must be strings, got {type(value).__name__} for {key!r}")
        self._writer.set_custom_data(str(key), value)

    # -- writing -----------------------------------------------------------------------------

    def _connection(self, topic: str, msgtype: str) -> Any:
        if self._writer is None:
            raise BagError(f"{self.path}: bag is closed")
        known = self._connections.get(topic)
        if known is not None:
            if known[0] != msgtype:
                raise BagError(f"{self.path}: topic {topic!r} already has type {known[0]!r}, not {msgtype!r}")
            return known[1]
        msg_class(msgtype)  # clear error for unknown types
        try:
            conn = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        except Exception as err:
            raise BagError(f"{self.path}: cannot add topic {topic!r} [{msgtype}]: {err}") from err
        self._connections[topic] = (msgtype, conn)
        self.counts[topic] = 0
        return conn

    @staticmethod
    def _check_stamp(stamp_ns: int) -> int:
        stamp = int(stamp_ns)
        if stamp != stamp_ns or stamp < 0:
            raise BagError(f"stamp_ns must be a non-negative integer of nanoseconds, got {stamp_ns!r}")
        return stamp

    def write_serialized(self, topic: str, msgtype: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write an already CDR-serialised message (e.g. ``rclpy.serialization.serialize_message``)."""
        stamp = self._check_stamp(stamp_ns)
        conn = self._connection(topic, msgtype)
        assert self._writer is not None
        try:
            self._writer.write(conn, stamp, data)
        except Exception as err:
            raise BagError(f"{self.path}: cannot write to {topic!r}: {err}") from err
        self.counts[topic] += 1

    def write(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        """Write a rosbags message object of type ``msgtype`` (see :func:`msg_class`)."""
        msg_class(msgtype)  # clear error for unknown types
        try:
            data = TYPESTORE.serialize_cdr(msg, msgtype)
        except Exception as err:
            raise BagError(f"cannot serialise {type(msg).__name__} as {msgtype!r} for {topic!r}: {err}") from err
        self.write_serialized(topic, msgtype, stamp_ns, data)

    def write_pose_array(self, topic: str, stamp_ns: int, points: np.ndarray, frame_id: str) -> None:
        """``geometry_msgs/msg/PoseArray`` of ``points`` (N, 3) metres, identity orientations.

        ``N = 0`` writes an empty array ("no hand" on ``/hand_pose/skeleton``).
        """
        stamp = self._check_stamp(stamp_ns)
        pts = np.asarray(points, dtype=np.float64)
        if pts.size == 0:
            pts = pts.reshape(0, 3)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise BagError(f"points must have shape (N, 3), got {pts.shape}")
        pose_t = msg_class("geometry_msgs/msg/Pose")
        point_t = msg_class("geometry_msgs/msg/Point")
        quat_t = msg_class("geometry_msgs/msg/Quaternion")
        poses = [
            pose_t(
                position=point_t(x=float(x), y=float(y), z=float(z)),
                orientation=quat_t(x=0.0, y=0.0, z=0.0, w=1.0),
            )
            for x, y, z in pts.tolist()
        ]
        msg = msg_class(POSE_ARRAY)(header=_header(stamp, frame_id), poses=poses)
        self.write(topic, POSE_ARRAY, stamp, msg)

    def write_joint_state(
        self,
        topic: str,
        stamp_ns: int,
        names: Sequence[str],
        position: Any,
        velocity: Any = None,
        effort: Any = None,
        frame_id: str = "",
    ) -> None:
        """``sensor_msgs/msg/JointState``; ``velocity`` / ``effort`` ``None`` mean empty arrays.

        Each non-empty array must have one value per name.
        """
        stamp = self._check_stamp(stamp_ns)
        names = [str(n) for n in names]
        arrays = {
            "position": _float_vector(position, "position"),
            "velocity": _float_vector(velocity, "velocity"),
            "effort": _float_vector(effort, "effort"),
        }
        for key, arr in arrays.items():
            if arr.size and arr.size != len(names):
                raise BagError(f"{key} has {arr.size} values for {len(names)} joint names")
        msg = msg_class(JOINT_STATE)(header=_header(stamp, frame_id), name=names, **arrays)
        self.write(topic, JOINT_STATE, stamp, msg)

    def write_pose_stamped(self, topic: str, stamp_ns: int, pos: Any, quat_wxyz: Any, frame_id: str) -> None:
        """``geometry_msgs/msg/PoseStamped`` from a position (3,) and a quaternion (w, x, y, z)."""
        stamp = self._check_stamp(stamp_ns)
        p = np.asarray(pos, dtype=np.float64).reshape(-1)
        q = np.asarray(quat_wxyz, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or q.shape != (4,):
            raise BagError(f"pos must have 3 values and quat_wxyz 4, got {p.shape} and {q.shape}")
        pose = msg_class("geometry_msgs/msg/Pose")(
            position=msg_class("geometry_msgs/msg/Point")(x=p[0].item(), y=p[1].item(), z=p[2].item()),
            orientation=msg_class("geometry_msgs/msg/Quaternion")(
                x=q[1].item(), y=q[2].item(), z=q[3].item(), w=q[0].item()
            ),
        )
        msg = msg_class(POSE_STAMPED)(header=_header(stamp, frame_id), pose=pose)
        self.write(topic, POSE_STAMPED, stamp, msg)

    def write_float_array(self, topic: str, stamp_ns: int, values: Any, label: str | None = None) -> None:
        """``std_msgs/msg/Float64MultiArray`` of a 1-D ``values``.

        With ``label`` the layout has one dimension ``(label, size=len, stride=len)``; without,
        the layout is empty (plain vector). The message has no header: ``stamp_ns`` is the bag
        log time only.
        """
        stamp = self._check_stamp(stamp_ns)
        data = _float_vector(values, "values")
        dims = []
        if label is not None:
            dims.append(msg_class("std_msgs/msg/MultiArrayDimension")(label=label, size=data.size, stride=data.size))
        layout = msg_class("std_msgs/msg/MultiArrayLayout")(dim=dims, data_offset=0)
        msg = msg_class(FLOAT64_MULTI_ARRAY)(layout=layout, data=data)
        self.write(topic, FLOAT64_MULTI_ARRAY, stamp, msg)
