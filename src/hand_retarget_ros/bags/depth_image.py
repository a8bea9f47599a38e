"""Depth images (``sensor_msgs/Image`` fields) -> millimetres: the one decoder of the package (core, no ROS
imports). Camera bag sources, hpe_node and the tests use it on rclpy and rosbags messages alike; the units and
encodings are those of docs/contracts.md §2 (``16UC1`` millimetres, 0 = invalid, REP 118; ``32FC1`` metres).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hand_retarget_ros.validation import image_layout_error

#: Depth encodings :func:`depth_image_to_mm` accepts (lower case; matched case-insensitively) and their pixel type.
DEPTH_ENCODINGS = {"16uc1": np.uint16, "mono16": np.uint16, "32fc1": np.float32}


def depth_image_to_mm(msg: Any) -> np.ndarray:
    """(H, W) ``uint16`` millimetres, 0 = invalid (REP 118), of a depth ``sensor_msgs/Image``.

    ``msg`` is an rclpy or a rosbags message object (only its fields are read; ``data`` may be bytes, an
    ``array.array`` or an ``np.ndarray``). Encodings, case-insensitive: ``16UC1`` / ``mono16`` (millimetres,
    returned as they are) and ``32FC1`` (metres: rounded to whole millimetres, clipped to 65535; NaN, inf and
    values <= 0 become 0). Big-endian data is byte-swapped; row padding (``step`` beyond ``width`` pixels) is
    dropped. The result is a copy, independent of the message.

    Raises:
        ValueError: another encoding, or a layout :func:`~hand_retarget_ros.validation.image_layout_error`
            refuses: an empty or absurdly large image, ``step`` shorter than a row (or padding it by more than
            4 KiB), a data length other than ``height * step`` (longer data is refused, not cut).
    """
    enc = str(msg.encoding).lower()
    dtype = DEPTH_ENCODINGS.get(enc)
    if dtype is None:
        raise ValueError(f"unsupported encoding {msg.encoding!r} (expected 16UC1, mono16 or 32FC1)")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    try:  # bytes, array.array (rclpy), np.ndarray (rosbags): all expose a buffer
        buf = np.frombuffer(msg.data, np.uint8)
    except (TypeError, ValueError):
        buf = np.asarray(msg.data, np.uint8).reshape(-1)
    err = image_layout_error(w, h, step, buf.size, item)
    if err is not None:
        raise ValueError(err)
    order = ">" if msg.is_bigendian else "<"
    a = buf[: h * step].reshape(h, step)[:, : w * item].copy().view(np.dtype(dtype).newbyteorder(order))
    if dtype is np.float32:
        a = a.astype(np.float32)
        ok = np.isfinite(a) & (a > 0)
        return np.where(ok, np.clip(np.rint(a * 1000.0), 0, 65535), 0).astype(np.uint16)
    return a.astype(np.uint16)
