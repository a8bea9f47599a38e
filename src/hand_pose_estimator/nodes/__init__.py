"""rclpy nodes of the depth front end (docs/hpe.md): ``camera_node`` (depth camera driver) and ``hpe_node``.

They follow the live graph's node conventions (docs/live_graph.md) and reuse its helpers: every
parameter declared with a description, one ``cannot start: <reason>`` line and an exit code instead of
a traceback, rate-limited logs for bad input.
"""

from __future__ import annotations

from rclpy.qos import qos_profile_sensor_data

from hand_retarget_ros.ros.nodes import LATCHED_QOS, ConfigError, LogLimiter, declare, run_node

#: depth images and camera info (best effort, keep last 5, volatile), as camera drivers publish them
SENSOR_QOS = qos_profile_sensor_data

__all__ = ["SENSOR_QOS", "LATCHED_QOS", "ConfigError", "LogLimiter", "declare", "run_node"]
