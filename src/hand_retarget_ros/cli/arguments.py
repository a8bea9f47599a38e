"""Arguments more than one subcommand takes."""

from __future__ import annotations

import argparse

from hand_pose_estimator.operator.synth_bag import OBJECT_DEFAULTS
from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE

#: ``--object``: the shapes the synthetic operator knows how to grasp
OBJECT_SHAPES = tuple(OBJECT_DEFAULTS)


def add_hand_scene_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--hand", default=DEFAULT_HAND, help=f"hand-mapping YAML (path, or relative to config/; default {DEFAULT_HAND})"
    )
    p.add_argument(
        "--scene",
        default=DEFAULT_SCENE,
        help=f"scene YAML with the object, table and camera->world transform (default config/{DEFAULT_SCENE})",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log every skipped frame and debug details")


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` -> (width, height), each 32..1920."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 320x240, got {text!r}") from None
    if not (32 <= w <= 1920 and 32 <= h <= 1920):
        raise argparse.ArgumentTypeError(f"{text}: width and height must be within 32..1920")
    return w, h
