"""hand_retarget_ros.bags.depth_image.depth_image_to_mm: the one depth-image decoder (camera bag source, hpe_node)."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import Image

from hand_retarget_ros.bags.depth_image import depth_image_to_mm
from hand_retarget_ros.bags.typestore import TYPESTORE


def _msg(arr: np.ndarray, encoding: str, pad: int = 0, bigendian: bool = False) -> Image:
    """An rclpy Image of ``arr`` with ``pad`` junk bytes at the end of every row."""
    a = np.ascontiguousarray(arr.byteswap() if bigendian else arr)
    rows = a.reshape(a.shape[0], -1).view(np.uint8)
    rows = np.hstack([rows, np.full((a.shape[0], pad), 0xAB, np.uint8)])
    msg = Image(height=a.shape[0], width=a.shape[1], encoding=encoding, is_bigendian=int(bigendian), step=rows.shape[1])
    msg.data.frombytes(rows.reshape(-1).tobytes())
    return msg


MM = np.array([[0, 1, 600], [65535, 1234, 7]], np.uint16)


@pytest.mark.parametrize("encoding", ["16UC1", "16uc1", "mono16", "MONO16"])
def test_16bit_millimetres_pass_through_case_insensitive(encoding: str) -> None:
    out = depth_image_to_mm(_msg(MM, encoding))
    assert out.dtype == np.uint16 and out.shape == (2, 3)
    assert np.array_equal(out, MM)


def test_32fc1_metres_to_whole_millimetres_with_invalid_as_zero() -> None:
    m = np.array([[0.6, 0.0004, np.nan], [-1.0, np.inf, 1.2346]], np.float32)
    out = depth_image_to_mm(_msg(m, "32fc1"))
    assert out.dtype == np.uint16
    assert out.tolist() == [[600, 0, 0], [0, 0, 1235]]


def test_row_padding_and_big_endian() -> None:
    out = depth_image_to_mm(_msg(MM, "16UC1", pad=4))
    assert np.array_equal(out, MM)
    out = depth_image_to_mm(_msg(MM, "16UC1", pad=2, bigendian=True))
    assert np.array_equal(out, MM)
    m = np.array([[0.5, 2.0]], np.float32)
    assert depth_image_to_mm(_msg(m, "32FC1", pad=8, bigendian=True)).tolist() == [[500, 2000]]


def test_result_is_a_copy() -> None:
    msg = _msg(MM, "16UC1")
    out = depth_image_to_mm(msg)
    msg.data[0] = 0xFF
    assert np.array_equal(out, MM)


def test_rosbags_message_object() -> None:
    Img = TYPESTORE.types["sensor_msgs/msg/Image"]
    Hdr = TYPESTORE.types["std_msgs/msg/Header"]
    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    msg = Img(
        header=Hdr(stamp=Time(sec=0, nanosec=0), frame_id="c"),
        height=2,
        width=3,
        encoding="16UC1",
        is_bigendian=0,
        step=6,
        data=MM.reshape(-1).view(np.uint8),
    )
    assert np.array_equal(depth_image_to_mm(msg), MM)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(encoding="rgb8"), "unsupported encoding 'rgb8'"),
        (dict(encoding="32FC3"), "unsupported encoding"),
        (dict(height=3), "truncated buffer"),
        (dict(step=4), "step 4 < 3 x 2 bytes"),
        (dict(width=0), "empty"),
    ],
)
def test_bad_images_raise_value_error(change: dict, match: str) -> None:
    msg = _msg(MM, "16UC1")
    for k, v in change.items():
        setattr(msg, k, v)
    with pytest.raises(ValueError, match=match):
        depth_image_to_mm(msg)
