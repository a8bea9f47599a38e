"""sim_node's parameters: their declarations (names, defaults, descriptions, ranges) and start-up checks."""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node

from hand_retarget_ros.config import DEFAULT_HAND, DEFAULT_SCENE
from hand_retarget_ros.ros.nodes import ConfigError, declare
from hand_retarget_ros.validation import MAX_TIMESTEP, RATE_RANGE_HZ, timestep_error


@dataclass(frozen=True)
class SimParams:
    """The values sim_node starts with (overrides or defaults), checked."""

    hand_yaml: str
    scene_yaml: str
    physics_dt: float
    publish_rate_hz: float
    watchdog_timeout_s: float
    snap_first_command: bool
    frame_id: str
    render_rate_hz: float
    render_width: int
    render_height: int
    render_camera: str
    diagnostics_rate_hz: float
    marker_rate_hz: float
    tf_rate_hz: float
    publish_clock: bool
    storm_resets: int
    storm_window_s: float


def declare_sim_params(node: Node) -> SimParams:
    """Declare sim_node's parameters on ``node`` and return their values; a bad value raises ``ConfigError``."""
    hand_yaml = declare(node, "hand_yaml", DEFAULT_HAND, "hand-mapping YAML (path or relative to config/)", True)
    scene_yaml = declare(node, "scene_yaml", DEFAULT_SCENE, "scene YAML: object, table, timestep", True)
    physics_dt = declare(
        node, "physics_dt", 0.0, "MuJoCo timestep in s; 0 = the scene YAML's", True, float_range=(0.0, MAX_TIMESTEP)
    )
    rate = declare(
        node,
        "publish_rate_hz",
        60.0,
        "physics catch-up + publishing rate (wall clock)",
        True,
        float_range=RATE_RANGE_HZ,
    )
    watchdog_s = declare(
        node,
        "watchdog_timeout_s",
        0.5,
        "relax the fingers when no action arrived for this long (s; 0 = off)",
        float_range=(0.0, 60.0),
    )
    snap = declare(
        node,
        "snap_first_command",
        True,
        "after a reset, place the hand at the first command instead of driving it there",
    )
    frame_id = declare(node, "frame_id", "world", "frame of keypoints and object pose", True)
    render_hz = declare(
        node, "render_rate_hz", 0.0, "offscreen camera image rate; 0 = off", True, float_range=(0.0, 240.0)
    )
    width = declare(node, "render_width", 320, "offscreen image width (px)", True, int_range=(1, 4096))
    height = declare(node, "render_height", 240, "offscreen image height (px)", True, int_range=(1, 4096))
    render_camera = declare(node, "render_camera", "overview", "MuJoCo camera to render", True)
    diag_hz = declare(node, "diagnostics_rate_hz", 1.0, "/diagnostics rate", True, float_range=RATE_RANGE_HZ)
    marker_hz = declare(
        node,
        "marker_rate_hz",
        15.0,
        "/sim/markers rate (collision geoms of hand, object, table); 0 = off",
        True,
        float_range=(0.0, 240.0),
    )
    tf_hz = declare(
        node,
        "tf_rate_hz",
        30.0,
        "/sim/transforms (and /tf) rate: hand base and object frames; 0 = off",
        True,
        float_range=(0.0, 1000.0),
    )
    publish_clock = declare(
        node, "publish_clock", True, "publish /clock (rosgraph_msgs/Clock): the simulated time at each tick", True
    )
    storm_resets = declare(
        node,
        "storm_resets",
        5,
        "unstable resets within storm_window_s that hold the scene",
        True,
        int_range=(1, 1000),
    )
    storm_window_s = declare(node, "storm_window_s", 2.0, "window of storm_resets (s)", True, float_range=(0.1, 600.0))
    for name, v in (("publish_rate_hz", rate), ("diagnostics_rate_hz", diag_hz)):
        if not v > 0:
            raise ConfigError(f"{name} must be > 0, got {v}")
    for name, v in (
        ("physics_dt", physics_dt),
        ("render_rate_hz", render_hz),
        ("watchdog_timeout_s", watchdog_s),
        ("marker_rate_hz", marker_hz),
        ("tf_rate_hz", tf_hz),
    ):
        if not v >= 0:
            raise ConfigError(f"{name} must be >= 0, got {v}")
    if physics_dt > 0 and (err := timestep_error(physics_dt, "physics_dt")) is not None:
        raise ConfigError(err)
    if render_hz > 0 and (width < 1 or height < 1):
        raise ConfigError(f"render size must be positive, got {width}x{height}")
    return SimParams(
        hand_yaml=hand_yaml,
        scene_yaml=scene_yaml,
        physics_dt=physics_dt,
        publish_rate_hz=rate,
        watchdog_timeout_s=watchdog_s,
        snap_first_command=snap,
        frame_id=frame_id,
        render_rate_hz=render_hz,
        render_width=width,
        render_height=height,
        render_camera=render_camera,
        diagnostics_rate_hz=diag_hz,
        marker_rate_hz=marker_hz,
        tf_rate_hz=tf_hz,
        publish_clock=publish_clock,
        storm_resets=storm_resets,
        storm_window_s=storm_window_s,
    )
